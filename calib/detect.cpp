#include "calib/detect.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <optional>
#include <stdexcept>

#include <apriltag/apriltag.h>
#include <apriltag/common/image_u8.h>
#include <apriltag/common/zarray.h>
#include <apriltag/tag36h11.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

namespace mastsim::calib {
namespace {

using Eigen::Matrix3d;
using Eigen::Vector2d;
using Eigen::Vector3d;

constexpr double kPi = 3.14159265358979323846;

Vector2d apply(const Matrix3d& H, const Vector2d& p) {
  const Vector3d q = H * Vector3d(p.x(), p.y(), 1.0);
  return q.head<2>() / q.z();
}

// d(image)/d(board) of H at p.
Eigen::Matrix2d jacobian(const Matrix3d& H, const Vector2d& p) {
  const Vector3d q = H * Vector3d(p.x(), p.y(), 1.0);
  Eigen::Matrix2d J;
  for (int i = 0; i < 2; ++i) {
    for (int j = 0; j < 2; ++j) J(i, j) = (H(i, j) * q.z() - q(i) * H(2, j)) / (q.z() * q.z());
  }
  return J;
}

// Least-squares homography src → dst (cv::findHomography, all points, no RANSAC).
std::optional<Matrix3d> fit_homography(const std::vector<Vector2d>& src, const std::vector<Vector2d>& dst) {
  if (src.size() < 4) return std::nullopt;
  std::vector<cv::Point2d> s, d;
  for (size_t i = 0; i < src.size(); ++i) {
    s.emplace_back(src[i].x(), src[i].y());
    d.emplace_back(dst[i].x(), dst[i].y());
  }
  const cv::Mat h = cv::findHomography(s, d, 0);
  if (h.empty()) return std::nullopt;
  Matrix3d H;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) H(i, j) = h.at<double>(i, j);
  }
  if (!H.allFinite() || std::abs(H.determinant()) < 1e-300) return std::nullopt;
  return H;
}

struct TagHit {
  int id;
  std::array<Vector2d, 4> p;
};

// One AprilTag detector per thread, kept for the thread's life: adding the family builds its
// decode table (tens of milliseconds, most of a small image's detection time), so it is done
// once per thread and per accepted Hamming distance, not once per image. The table covers only
// the distances accepted (a tag decoded at a larger one would be dropped anyway).
class TagDetector {
 public:
  explicit TagDetector(int bits) : family_(tag36h11_create()), det_(apriltag_detector_create()), bits_(bits) {
    det_->nthreads = 1;
    det_->refine_edges = true;
    apriltag_detector_add_family_bits(det_, family_, bits);
  }
  ~TagDetector() {
    apriltag_detector_destroy(det_);
    tag36h11_destroy(family_);
  }
  TagDetector(const TagDetector&) = delete;
  TagDetector& operator=(const TagDetector&) = delete;
  int bits() const { return bits_; }
  apriltag_detector_t* get(double decimate) {
    det_->quad_decimate = static_cast<float>(decimate);
    return det_;
  }

 private:
  apriltag_family_t* family_;
  apriltag_detector_t* det_;
  int bits_;
};

std::vector<TagHit> find_tags(const cv::Mat& u8, int max_hamming, double decimate) {
  // A view of a contiguous copy (the image_u8 helpers live in apriltag-utils, not libapriltag).
  cv::Mat copy = u8.clone();
  image_u8_t view{copy.cols, copy.rows, static_cast<int32_t>(copy.step[0]), copy.data};
  image_u8_t* im = &view;
  const int bits = std::clamp(max_hamming, 0, 3);
  thread_local std::unique_ptr<TagDetector> detector;
  if (!detector || detector->bits() != bits) detector = std::make_unique<TagDetector>(bits);
  apriltag_detector_t* det = detector->get(decimate);
  zarray_t* found = apriltag_detector_detect(det, im);
  std::vector<TagHit> out;
  for (int i = 0; i < zarray_size(found); ++i) {
    apriltag_detection_t* d = nullptr;
    zarray_get(found, i, &d);
    if (d->hamming > max_hamming) continue;
    TagHit t;
    t.id = d->id;
    // libapriltag: pixel centres at +0.5; mastsim: at integers.
    for (int k = 0; k < 4; ++k) t.p[static_cast<size_t>(k)] = Vector2d(d->p[k][0] - 0.5, d->p[k][1] - 0.5);
    out.push_back(t);
  }
  apriltag_detections_destroy(found);
  return out;
}

struct Measured {
  bool ok = false;
  bool located = false;  // the centroid converged (it may still be rejected: area, blur); good enough to grow the grid
  std::string reason;
  Vector2d centroid{0, 0};
  double area = 0;
};

class DotMeasurer {
 public:
  DotMeasurer(const cv::Mat& img, const BoardLayout& layout, const DetectOptions& opt)
      : img_(img), opt_(opt), r_(layout.dot_diameter / 2),
        rs_(std::min(layout.spacing / 2, 2.5 * layout.dot_diameter / 2)) {}

  // Measures the dot centred at board point `b` with homography H, starting at image point `start`.
  Measured measure(const Matrix3d& H, const Vector2d& b, Vector2d start) const {
    Measured m;
    const Matrix3d Hi = H.inverse();
    const Eigen::Matrix2d J = jacobian(H, b);
    const Eigen::JacobiSVD<Eigen::Matrix2d> svd(J);
    const double s_max = svd.singularValues()(0), s_min = svd.singularValues()(1);
    if (2 * r_ * s_min < opt_.min_dot_diameter_px) {
      m.reason = "too small in the image (" + fmt(2 * r_ * s_min) + " px across)";
      return m;
    }
    const double predicted_area = kPi * r_ * r_ * std::abs(J.determinant());
    Vector2d p = start;
    double L = 0, D = 0, area = 0;
    std::vector<double> ring, core;
    for (int it = 0; it < 6; ++it) {
      const Vector2d b0 = apply(Hi, p);
      // The support disc's image: its bounding box, padded by a pixel.
      double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
      for (int k = 0; k < 48; ++k) {
        const double a = 2 * kPi * k / 48;
        const Vector2d q = apply(H, b0 + rs_ * Vector2d(std::cos(a), std::sin(a)));
        x0 = std::min(x0, q.x());
        x1 = std::max(x1, q.x());
        y0 = std::min(y0, q.y());
        y1 = std::max(y1, q.y());
      }
      if (!(p.x() >= -0.5 && p.y() >= -0.5 && p.x() <= img_.cols - 0.5 && p.y() <= img_.rows - 0.5)) {
        m.reason = "outside the image";
        return m;
      }
      if (x0 < 0 || y0 < 0 || x1 > img_.cols - 1 || y1 > img_.rows - 1) {
        m.reason = "partly outside the image";
        return m;
      }
      const int ix0 = static_cast<int>(std::floor(x0)), ix1 = static_cast<int>(std::ceil(x1));
      const int iy0 = static_cast<int>(std::floor(y0)), iy1 = static_cast<int>(std::ceil(y1));
      // Pixels of the support disc with their board radius (in metres) from b0.
      px_.clear();
      ring.clear();
      core.clear();
      for (int y = iy0; y <= iy1; ++y) {
        const double* row = img_.ptr<double>(y);
        for (int x = ix0; x <= ix1; ++x) {
          const double d = (apply(Hi, Vector2d(x, y)) - b0).norm();
          if (d > rs_) continue;
          px_.push_back({x, y, row[x], d});
          if (d > r_ + 0.6 * (rs_ - r_)) ring.push_back(row[x]);
          if (d < 0.5 * r_) core.push_back(row[x]);
        }
      }
      if (ring.size() < 6) {
        m.reason = "too few light pixels around it";
        return m;
      }
      L = median(ring);
      if (core.empty()) {
        D = 1e300;
        for (const Px& q : px_) D = std::min(D, q.v);
      } else {
        D = median(core);
      }
      if (!(L > 0) || (L - D) / L < opt_.min_contrast) {
        m.reason = "no dark dot: occluded or too faint (contrast " + fmt(L > 0 ? (L - D) / L : 0) + ")";
        return m;
      }
      // The light ring must be even: a shadow or occluder edge across it biases the centroid.
      {
        std::vector<double> sorted = ring;
        std::sort(sorted.begin(), sorted.end());
        const double p10 = sorted[sorted.size() / 10], p90 = sorted[sorted.size() - 1 - sorted.size() / 10];
        if ((p90 - p10) / (L - D) > opt_.max_ring_spread) {
          m.reason = "uneven background (shadow or occluder edge; spread " + fmt((p90 - p10) / (L - D)) + ")";
          return m;
        }
      }
      double sw = 0, sx = 0, sy = 0, border = 0, brightest = 0;
      for (const Px& q : px_) {
        const double w = (L - q.v) / (L - D);
        sw += w;
        sx += w * q.x;
        sy += w * q.y;
        if (q.d > 0.85 * rs_) border = std::max(border, w);
        brightest = std::min(brightest, w);
      }
      if (brightest < -opt_.max_ring_spread) {
        m.reason = "uneven background (a pixel " + fmt(-brightest) + " of the contrast brighter than the light level)";
        return m;
      }
      if (border > 0.5) {
        m.reason = "touches the window border";
        return m;
      }
      if (!(sw > 0)) {
        m.reason = "no dark blob";
        return m;
      }
      area = sw;
      const Vector2d np(sx / sw, sy / sw);
      const double step = (np - p).norm();
      p = np;
      if (step < 1e-4) break;
    }
    m.located = true;
    m.centroid = p;
    m.area = area;
    const double ratio = area / predicted_area;
    if (ratio < opt_.min_area_ratio) {
      m.reason = "occluded or too small (area " + fmt(area) + " of " + fmt(predicted_area) + " px)";
      return m;
    }
    if (ratio > opt_.max_area_ratio) {
      m.reason = "too large (area " + fmt(area) + " of " + fmt(predicted_area) + " px)";
      return m;
    }
    // Edge width: pixels with partial coverage per unit of the ellipse perimeter.
    int partial = 0;
    for (const Px& q : px_) {
      const double w = (L - q.v) / (L - D);
      if (w > 0.15 && w < 0.85) ++partial;
    }
    const double a = r_ * s_max, c = r_ * s_min;
    const double hh = (a - c) * (a - c) / ((a + c) * (a + c));
    const double perimeter = kPi * (a + c) * (1 + 3 * hh / (10 + std::sqrt(4 - 3 * hh)));
    const double width = partial / perimeter;
    if (width > opt_.max_blur_px) {
      m.reason = "too blurred (edge width " + fmt(width) + " px)";
      return m;
    }
    m.ok = true;
    m.centroid = p;
    m.area = area;
    return m;
  }

 private:
  struct Px {
    int x, y;
    double v, d;
  };
  static double median(std::vector<double>& v) {
    const auto mid = v.begin() + static_cast<ptrdiff_t>(v.size() / 2);
    std::nth_element(v.begin(), mid, v.end());
    return *mid;
  }
  static std::string fmt(double v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.3g", v);
    return buf;
  }

  const cv::Mat& img_;  // CV_64F
  const DetectOptions& opt_;
  double r_, rs_;
  mutable std::vector<Px> px_;
};

}  // namespace

Vector2d conic_centre(const Matrix3d& H, const Vector2d& centre, double r) {
  Matrix3d Q;
  const double a0 = centre.x(), b0 = centre.y();
  Q << 1, 0, -a0, 0, 1, -b0, -a0, -b0, a0 * a0 + b0 * b0 - r * r;
  const Matrix3d Hi = H.inverse();
  const Matrix3d C = Hi.transpose() * Q * Hi;
  return -C.topLeftCorner<2, 2>().inverse() * C.block<2, 1>(0, 2);
}

std::vector<BoardDetection> detect_boards(const cv::Mat& image, const BoardLayout& layout, const DetectOptions& opt) {
  if (image.empty() || image.channels() != 1 || (image.depth() != CV_8U && image.depth() != CV_16U)) {
    throw std::invalid_argument("detect_boards: image must be CV_8UC1 or CV_16UC1");
  }
  if (layout.rows < 1 || layout.cols < 1 || !(layout.spacing > 0) || !(layout.dot_diameter > 0) ||
      !(layout.dot_diameter < layout.spacing) || !(layout.tag_size > 0) || !(layout.margin >= 0)) {
    throw std::invalid_argument("detect_boards: bad board layout");
  }
  cv::Mat u8, f64;
  if (image.depth() == CV_8U) {
    u8 = image;
  } else {
    double lo = 0, hi = 0;
    cv::minMaxLoc(image, &lo, &hi);
    image.convertTo(u8, CV_8U, hi > 0 ? 255.0 / hi : 1.0);
  }
  image.convertTo(f64, CV_64F);

  const DotMeasurer measurer(f64, layout, opt);
  const double hx = (layout.cols - 1) * layout.spacing / 2, hy = (layout.rows - 1) * layout.spacing / 2;
  const Vector2d tag_c(hx + layout.margin / 2, hy + layout.margin / 2);
  const double h = 0.4 * layout.tag_size;
  // libapriltag's corner order (scenes/apriltag.hpp): (s_lo, t_hi), (s_hi, t_hi), (s_hi, t_lo), (s_lo, t_lo).
  const std::array<Vector2d, 4> tag_board = {tag_c + Vector2d(-h, h), tag_c + Vector2d(h, h), tag_c + Vector2d(h, -h),
                                             tag_c + Vector2d(-h, -h)};
  auto dot_board = [&](int r, int c) { return Vector2d(c * layout.spacing - hx, r * layout.spacing - hy); };
  const int n = layout.rows * layout.cols;

  std::vector<BoardDetection> out;
  std::vector<TagHit> tags = find_tags(u8, opt.max_hamming, opt.tag_decimate);
  if (opt.tag_decimate > 1 && static_cast<int>(tags.size()) < opt.expected_tags) tags = find_tags(u8, opt.max_hamming, 1);
  for (const TagHit& tag : tags) {
    BoardDetection bd;
    bd.tag_id = tag.id;
    bd.tag_corners = tag.p;
    std::vector<Vector2d> src(tag_board.begin(), tag_board.end()), dst(tag.p.begin(), tag.p.end());
    std::optional<Matrix3d> H = fit_homography(src, dst);
    if (!H) continue;

    // Dots in order of board distance from the tag; grown in stages, refitting H each time.
    std::vector<Measured> meas(static_cast<size_t>(n));
    std::vector<double> dist(static_cast<size_t>(n));
    for (int r = 0; r < layout.rows; ++r) {
      for (int c = 0; c < layout.cols; ++c) dist[static_cast<size_t>(r * layout.cols + c)] = (dot_board(r, c) - tag_c).norm();
    }
    auto refit = [&](bool final_fit) {
      std::vector<Vector2d> s, d;
      for (int i = 0; i < n; ++i) {
        const Measured& m = meas[static_cast<size_t>(i)];
        if (final_fit ? !m.ok : !m.located) continue;
        s.push_back(dot_board(i / layout.cols, i % layout.cols));
        d.push_back(meas[static_cast<size_t>(i)].centroid);
      }
      if (s.size() < 8 && !final_fit) {  // few dots yet: keep the tag corners in the fit
        s.insert(s.end(), src.begin(), src.end());
        d.insert(d.end(), dst.begin(), dst.end());
      }
      if (s.size() >= 6) {
        if (auto Hn = fit_homography(s, d)) H = Hn;
      }
    };
    auto measure_all = [&](double max_dist, bool restart) {
      for (int i = 0; i < n; ++i) {
        if (dist[static_cast<size_t>(i)] > max_dist) continue;
        Measured& m = meas[static_cast<size_t>(i)];
        const Vector2d b = dot_board(i / layout.cols, i % layout.cols);
        const Vector2d start = (!restart && m.located) ? m.centroid : apply(*H, b);
        m = measurer.measure(*H, b, start);
      }
    };
    // Residuals against the current H: a dot more than a quarter pitch off is not this dot.
    auto reject_outliers = [&]() {
      for (int i = 0; i < n; ++i) {
        Measured& m = meas[static_cast<size_t>(i)];
        if (!m.located) continue;
        const Vector2d b = dot_board(i / layout.cols, i % layout.cols);
        const double pitch_px = (apply(*H, b + Vector2d(layout.spacing, 0)) - apply(*H, b)).norm();
        const double res = (m.centroid - apply(*H, b)).norm();
        if (res > 0.25 * pitch_px) {
          m.ok = m.located = false;
          char buf[80];
          std::snprintf(buf, sizeof buf, "off the grid (%.2f px from the homography prediction)", res);
          m.reason = buf;
        }
      }
    };
    const double grid = layout.spacing;
    for (double stage : {2.5 * grid, 5.0 * grid, 10.0 * grid, 1e300}) {
      measure_all(stage, true);
      refit(false);
      reject_outliers();
      refit(false);
    }
    // Final: refit on all good dots, remeasure once, drop outliers, refit again.
    reject_outliers();
    refit(true);
    measure_all(1e300, false);
    reject_outliers();
    refit(true);
    bd.board_to_image = *H;

    for (int i = 0; i < n; ++i) {
      const int r = i / layout.cols, c = i % layout.cols;
      const Measured& m = meas[static_cast<size_t>(i)];
      if (!m.ok) {
        bd.rejected.push_back("dot " + std::to_string(r) + "/" + std::to_string(c) + ": " + m.reason);
        continue;
      }
      const Vector2d b = dot_board(r, c);
      const Vector2d bias = conic_centre(*H, b, layout.dot_diameter / 2) - apply(*H, b);
      DotDetection d;
      d.row = r;
      d.col = c;
      d.centroid = m.centroid;
      d.uv = m.centroid - bias;
      d.area_px = m.area;
      bd.dots.push_back(d);
    }
    out.push_back(std::move(bd));
  }
  return out;
}

}  // namespace mastsim::calib
