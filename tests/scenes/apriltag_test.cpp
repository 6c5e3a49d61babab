// TagPattern (scenes/apriltag.hpp) against the real libapriltag: its own renderer
// (apriltag_to_image) and its detector (apriltag_detector_detect).
//
// Pixel convention of libapriltag, which these tests rely on and check: pixel (i, j) (column i,
// row j) covers [i, i + 1) x [j, j + 1), its centre is at (i + 0.5, j + 0.5), and detections are
// reported in that continuous frame. Evidence in the upstream source: compute_lfps() in
// apriltag_quad_thresh.c converts its half-pixel edge points with "delta = 0.5; // adjust for pixel
// center bias", so a transition between pixels i and i + 1 lands at i + 1; in apriltag.c,
// quad_decode() reads the point (px, py) from pixel ((int) px, (int) py) ("don't round") and
// refine_edges() truncates its sample positions the same way. The installed 3.3.0 binary is checked
// numerically by DetectorFindsAntiAliasedTagAndPixelConvention (mean residual ~0 with this
// convention, (0.5, 0.5) with centres at integers).
#include "scenes/apriltag.hpp"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <apriltag/apriltag.h>
#include <apriltag/common/image_u8.h>
#include <apriltag/common/zarray.h>
#include <apriltag/tag36h11.h>

namespace {

using mastsim::scenes::TagPattern;
using Eigen::Matrix3d;
using Eigen::Vector2d;
using Eigen::Vector3d;

using ImagePtr = std::unique_ptr<image_u8_t, decltype(&image_u8_destroy)>;

struct Detection {
  int id = -1;
  int hamming = -1;
  std::array<Vector2d, 4> p;
};

// The real detector with the tag36h11 family, default parameters (quad_decimate 2, refine_edges on).
class Detector {
 public:
  Detector() : family_(tag36h11_create()), detector_(apriltag_detector_create()) {
    detector_->nthreads = 1;
    apriltag_detector_add_family(detector_, family_);
  }
  ~Detector() {
    apriltag_detector_destroy(detector_);  // first: it releases the decode tables it put in the family
    tag36h11_destroy(family_);
  }
  Detector(const Detector&) = delete;
  Detector& operator=(const Detector&) = delete;

  std::vector<Detection> detect(image_u8_t* image) {
    zarray_t* found = apriltag_detector_detect(detector_, image);
    std::vector<Detection> out;
    for (int i = 0; i < zarray_size(found); ++i) {
      apriltag_detection_t* det = nullptr;
      zarray_get(found, i, &det);
      Detection d;
      d.id = det->id;
      d.hamming = det->hamming;
      for (int k = 0; k < 4; ++k) d.p[static_cast<size_t>(k)] = Vector2d(det->p[k][0], det->p[k][1]);
      out.push_back(d);
    }
    apriltag_detections_destroy(found);
    return out;
  }

  apriltag_family_t* family() { return family_; }

 private:
  apriltag_family_t* family_;
  apriltag_detector_t* detector_;
};

// Homography taking from[k] to to[k] (k = 0..3), normalised with H(2, 2) = 1.
Matrix3d homography(const std::array<Vector2d, 4>& from, const std::array<Vector2d, 4>& to) {
  Eigen::Matrix<double, 8, 8> A;
  Eigen::Matrix<double, 8, 1> b;
  for (int k = 0; k < 4; ++k) {
    const double x = from[static_cast<size_t>(k)].x(), y = from[static_cast<size_t>(k)].y();
    const double u = to[static_cast<size_t>(k)].x(), v = to[static_cast<size_t>(k)].y();
    A.row(2 * k) << x, y, 1, 0, 0, 0, -u * x, -u * y;
    A.row(2 * k + 1) << 0, 0, 0, x, y, 1, -v * x, -v * y;
    b(2 * k) = u;
    b(2 * k + 1) = v;
  }
  const Eigen::Matrix<double, 8, 1> h = A.fullPivLu().solve(b);
  Matrix3d H;
  H << h(0), h(1), h(2), h(3), h(4), h(5), h(6), h(7), 1.0;
  return H;
}

Vector2d apply(const Matrix3d& H, const Vector2d& p) { return (H * p.homogeneous()).hnormalized(); }

constexpr int kSize = 400;
constexpr uint8_t kBlack = 0, kWhite = 255;

uint8_t grey(double black_fraction) {
  return static_cast<uint8_t>(std::lround(kWhite + (kBlack - kWhite) * black_fraction));
}

// Point sampling: each pixel takes black() exactly at its centre (i + 0.5, j + 0.5), mapped to the
// tag through H^-1 (H: tag (s, t) -> pixels). Background and the tag's white cells are white.
ImagePtr render_point(const TagPattern& tag, const Matrix3d& H) {
  ImagePtr image(image_u8_create(kSize, kSize), &image_u8_destroy);
  const Matrix3d Hinv = H.inverse();
  for (int j = 0; j < kSize; ++j) {
    for (int i = 0; i < kSize; ++i) {
      const Vector2d st = apply(Hinv, Vector2d(i + 0.5, j + 0.5));
      image->buf[j * image->stride + i] = tag.black(st.x(), st.y()) ? kBlack : kWhite;
    }
  }
  return image;
}

// Anti-aliased: the mean of n x n point samples on a regular grid over the pixel's square.
ImagePtr render_supersampled(const TagPattern& tag, const Matrix3d& H, int n = 8) {
  ImagePtr image(image_u8_create(kSize, kSize), &image_u8_destroy);
  const Matrix3d Hinv = H.inverse();
  for (int j = 0; j < kSize; ++j) {
    for (int i = 0; i < kSize; ++i) {
      int black = 0;
      for (int b = 0; b < n; ++b) {
        for (int a = 0; a < n; ++a) {
          const Vector2d st = apply(Hinv, Vector2d(i + (a + 0.5) / n, j + (b + 0.5) / n));
          black += tag.black(st.x(), st.y());
        }
      }
      image->buf[j * image->stride + i] = grey(static_cast<double>(black) / (n * n));
    }
  }
  return image;
}

// Exact box filter for an axis-aligned tag (s -> origin.x + size * s, t -> origin.y + size * t):
// each pixel's square maps to a rectangle in (s, t), and black_fraction() integrates it.
ImagePtr render_area(const TagPattern& tag, const Vector2d& origin, double size) {
  ImagePtr image(image_u8_create(kSize, kSize), &image_u8_destroy);
  for (int j = 0; j < kSize; ++j) {
    for (int i = 0; i < kSize; ++i) {
      const double f = tag.black_fraction((i - origin.x()) / size, (j - origin.y()) / size,
                                          (i + 1 - origin.x()) / size, (j + 1 - origin.y()) / size);
      image->buf[j * image->stride + i] = grey(f);
    }
  }
  return image;
}

struct Warp {
  std::string name;
  Matrix3d H;  // tag (s, t) -> pixels
};

// The homography sending the whole tag's corners (0,0), (1,0), (1,1), (0,1) (white border included)
// to `outer`.
Warp warp_to(std::string name, std::array<Vector2d, 4> outer) {
  const std::array<Vector2d, 4> unit{Vector2d(0, 0), Vector2d(1, 0), Vector2d(1, 1), Vector2d(0, 1)};
  return {std::move(name), homography(unit, outer)};
}

// Rotation by `degrees` (image frame, y down: positive turns +s towards +y) and scale about the
// tag centre, which goes to `centre`.
Warp similarity(std::string name, double degrees, double size, Vector2d centre) {
  const double a = degrees * M_PI / 180.0;
  Matrix3d H = Matrix3d::Identity();
  H.topLeftCorner<2, 2>() = size * Eigen::Rotation2Dd(a).toRotationMatrix();
  H.topRightCorner<2, 1>() = centre - H.topLeftCorner<2, 2>() * Vector2d(0.5, 0.5);
  return {std::move(name), H};
}

Warp axis_aligned(std::string name, Vector2d origin, double size) {
  Matrix3d H;
  H << size, 0, origin.x(), 0, size, origin.y(), 0, 0, 1;
  return {std::move(name), H};
}

// Every cell edge on a pixel boundary: cells of 32 or 30 px at integer offsets, and quarter turns.
std::vector<Warp> pixel_aligned_warps() {
  return {
      axis_aligned("aligned 32 px cells", Vector2d(40, 40), 320),
      axis_aligned("aligned 30 px cells, off-centre", Vector2d(57, 23), 300),
      similarity("aligned, rotated 90", 90, 320, Vector2d(200, 200)),
      similarity("aligned, rotated 180", 180, 300, Vector2d(213, 187)),
      similarity("aligned, rotated 270", 270, 320, Vector2d(200, 200)),
  };
}

// Generic projective views (edges slanted, off the pixel grid), one seen from "behind" its own
// corner order (rotated by about 100 degrees), strongly foreshortened.
std::vector<Warp> perspective_warps() {
  return {
      warp_to("perspective", {Vector2d(60.2, 50.7), Vector2d(352.4, 83.1), Vector2d(331.6, 338.9), Vector2d(41.3, 362.2)}),
      warp_to("perspective, rotated, foreshortened",
              {Vector2d(310.8, 60.4), Vector2d(352.9, 330.2), Vector2d(95.5, 371.7), Vector2d(70.1, 35.6)}),
      warp_to("perspective, upside down",
              {Vector2d(329.7, 351.2), Vector2d(88.4, 318.5), Vector2d(52.9, 61.3), Vector2d(341.1, 30.8)}),
  };
}

// Arbitrary sub-pixel placements, for anti-aliased rendering.
std::vector<Warp> general_warps() {
  std::vector<Warp> w = perspective_warps();
  w.push_back(axis_aligned("axis-aligned, 32.17 px cells, off-grid", Vector2d(37.3, 41.9), 321.7));
  w.push_back(similarity("rotated 90, off-grid", 90.0, 300.3, Vector2d(201.4, 198.7)));
  w.push_back(similarity("rotated -157", -157.0, 230.6, Vector2d(197.2, 203.9)));
  return w;
}

const std::vector<int> kIds{0, 1, 42, 137, 300, 586};

// Detects exactly one tag in `image` and checks id, hamming 0 and corner k against
// H(detector_corners()[k]) within `tol` px; returns the four residuals (detected - truth).
std::array<Vector2d, 4> expect_detection(Detector& detector, image_u8_t* image, const TagPattern& tag,
                                         const Matrix3d& H, double tol) {
  std::array<Vector2d, 4> residual{};
  const std::vector<Detection> found = detector.detect(image);
  EXPECT_EQ(found.size(), 1u);
  if (found.size() != 1) return residual;
  EXPECT_EQ(found[0].id, tag.id());
  EXPECT_EQ(found[0].hamming, 0);
  const auto truth = tag.detector_corners();
  for (size_t k = 0; k < 4; ++k) {
    const Vector2d expected = apply(H, truth[k]);
    residual[k] = found[0].p[k] - expected;
    EXPECT_LT(residual[k].norm(), tol) << "corner " << k << ": detected " << found[0].p[k].transpose()
                                       << ", truth " << expected.transpose();
  }
  return residual;
}

// ---------------------------------------------------------------------------------------------

TEST(TagPattern, Basics) {
  const TagPattern tag(7);
  EXPECT_EQ(tag.id(), 7);
  EXPECT_EQ(tag.cells(), 10);
  EXPECT_EQ(TagPattern::family_size(), 587);
  // Outer ring white, black border ring black, outside the tag white.
  for (int k = 0; k < 10; ++k) {
    EXPECT_FALSE(tag.cell_black(k, 0));
    EXPECT_FALSE(tag.cell_black(k, 9));
    EXPECT_FALSE(tag.cell_black(0, k));
    EXPECT_FALSE(tag.cell_black(9, k));
  }
  for (int k = 1; k < 9; ++k) {
    EXPECT_TRUE(tag.cell_black(k, 1));
    EXPECT_TRUE(tag.cell_black(k, 8));
    EXPECT_TRUE(tag.cell_black(1, k));
    EXPECT_TRUE(tag.cell_black(8, k));
  }
  EXPECT_FALSE(tag.black(-0.01, 0.5));
  EXPECT_FALSE(tag.black(0.5, 1.01));
  EXPECT_FALSE(tag.black(std::nan(""), 0.5));
  EXPECT_TRUE(tag.black(0.1, 0.5));    // a cell's left boundary belongs to it
  EXPECT_FALSE(tag.black(0.0999, 0.5));
  EXPECT_TRUE(tag.black(0.8999, 0.5));
  EXPECT_FALSE(tag.black(0.9, 0.5));

  const auto c = tag.detector_corners();
  EXPECT_EQ(c[0], Vector2d(0.1, 0.9));  // bottom-left
  EXPECT_EQ(c[1], Vector2d(0.9, 0.9));  // bottom-right
  EXPECT_EQ(c[2], Vector2d(0.9, 0.1));  // top-right
  EXPECT_EQ(c[3], Vector2d(0.1, 0.1));  // top-left
}

TEST(TagPattern, OutOfRangeIdThrows) {
  EXPECT_THROW(TagPattern(-1), std::invalid_argument);
  EXPECT_THROW(TagPattern(587), std::invalid_argument);
  EXPECT_THROW(TagPattern(100000), std::invalid_argument);
  EXPECT_NO_THROW(TagPattern(0));
  EXPECT_NO_THROW(TagPattern(586));
}

// Every id, cell by cell, equals the library's own renderer apriltag_to_image() (one pixel per cell).
TEST(TagPattern, MatchesLibraryRenderer) {
  apriltag_family_t* family = tag36h11_create();
  ASSERT_EQ(static_cast<int>(family->ncodes), TagPattern::family_size());
  for (int id = 0; id < TagPattern::family_size(); ++id) {
    const TagPattern tag(id);
    ImagePtr image(apriltag_to_image(family, id), &image_u8_destroy);
    ASSERT_EQ(image->width, tag.cells());
    ASSERT_EQ(image->height, tag.cells());
    int mismatches = 0;
    for (int y = 0; y < image->height; ++y) {
      for (int x = 0; x < image->width; ++x) {
        const bool lib_black = image->buf[y * image->stride + x] == 0;
        mismatches += lib_black != tag.black((x + 0.5) / tag.cells(), (y + 0.5) / tag.cells());
        mismatches += lib_black != tag.cell_black(x, y);
      }
    }
    EXPECT_EQ(mismatches, 0) << "id " << id;
  }
  tag36h11_destroy(family);
}

// The real detector finds the rendered tag, with the right id, no bit errors, and corners at the
// truth H(detector_corners()) in the order detector_corners() promises (a wrong order is off by the
// tag size; a wrong pixel convention, centres at integers, by (0.5, 0.5) = 0.71 px).
//
// Point sampling at pixel centres with every edge on a pixel boundary: the image is then the same
// for any truth within the sampling, and the only error left is the detector's own: refine_edges()
// searches each edge along its normal in 0.25 px steps from positions it truncates to pixels, which
// biases an axis-aligned edge by up to 0.125 px (0.18 px at a corner; measured 0.19). Tolerance 0.25.
TEST(TagPattern, DetectorFindsPixelCentreSampledTag) {
  Detector detector;
  for (const Warp& warp : pixel_aligned_warps()) {
    for (const int id : kIds) {
      SCOPED_TRACE(warp.name + ", id " + std::to_string(id));
      const TagPattern tag(id);
      ImagePtr image = render_point(tag, warp.H);
      expect_detection(detector, image.get(), tag, warp.H, 0.25);
    }
  }
}

// Point sampling at pixel centres through perspective homographies, edges off the pixel grid: one
// sample per pixel quantises every edge crossing to the pixel (up to 0.5 px across the edge per
// pixel); the detector's line fit over many pixels along each slanted edge averages most of it out,
// plus its 0.125 px refinement bias. Measured 0.27 px here; the worst case over 200 random views was
// 0.6 px (near-axis-aligned edges average less), hence 0.75 px. The anti-aliased test is tighter.
TEST(TagPattern, DetectorFindsPixelCentreSampledPerspectiveTag) {
  Detector detector;
  for (const Warp& warp : perspective_warps()) {
    for (const int id : kIds) {
      SCOPED_TRACE(warp.name + ", id " + std::to_string(id));
      const TagPattern tag(id);
      ImagePtr image = render_point(tag, warp.H);
      expect_detection(detector, image.get(), tag, warp.H, 0.75);
    }
  }
}

// Anti-aliased rendering (8 x 8 samples per pixel, or the exact box filter from black_fraction()
// for axis-aligned views) at arbitrary sub-pixel placements: edge positions are encoded in the grey
// levels, so the sampling quantisation is gone and what remains is the detector's edge refinement
// (0.25 px search steps, 8-bit grey levels). Measured max 0.22 px here and 0.28 px over 200 random
// views; tolerance 0.5 px.
//
// The same residuals pin the pixel convention: their mean is ~0 with pixel centres at +0.5, while
// truth computed with centres at integers would be off by (0.5, 0.5).
TEST(TagPattern, DetectorFindsAntiAliasedTagAndPixelConvention) {
  Detector detector;
  Vector2d sum = Vector2d::Zero();
  double max_err = 0.0;
  int n = 0;
  auto accumulate = [&](const std::array<Vector2d, 4>& residual) {
    for (const Vector2d& r : residual) {
      sum += r;
      max_err = std::max(max_err, r.norm());
      ++n;
    }
  };
  for (const Warp& warp : general_warps()) {
    for (const int id : {0, 137, 586}) {  // 64 samples per pixel: a few ids suffice
      SCOPED_TRACE(warp.name + ", id " + std::to_string(id) + ", supersampled");
      const TagPattern tag(id);
      ImagePtr image = render_supersampled(tag, warp.H);
      accumulate(expect_detection(detector, image.get(), tag, warp.H, 0.5));
    }
  }
  const Vector2d origin(37.3, 41.9);
  const double size = 321.7;
  const Warp box = axis_aligned("box filter", origin, size);
  for (const int id : kIds) {
    SCOPED_TRACE("box-filtered, id " + std::to_string(id));
    const TagPattern tag(id);
    ImagePtr image = render_area(tag, origin, size);
    accumulate(expect_detection(detector, image.get(), tag, box.H, 0.5));
  }
  ASSERT_GT(n, 0);
  const Vector2d mean = sum / n;
  std::printf("anti-aliased corner residuals over %d corners: mean (%.4f, %.4f) px, max %.4f px\n", n,
              mean.x(), mean.y(), max_err);
  EXPECT_LT(mean.norm(), 0.15);
  EXPECT_GT((mean + Vector2d(0.5, 0.5)).norm(), 0.5);  // residual if truth used centres at integers
}

// black_fraction is the exact area integral: equals dense sampling of black(), and is exact on
// cell-aligned rectangles.
TEST(TagPattern, BlackFractionMatchesSampling) {
  const TagPattern tag(42);
  const std::vector<std::array<double, 4>> boxes{
      {0.0, 0.0, 1.0, 1.0},       {0.123, 0.456, 0.789, 0.987}, {0.05, 0.05, 0.15, 0.15},
      {0.31, 0.42, 0.37, 0.61},   {0.6, 0.2, 0.95, 0.85},       {0.2012, 0.3013, 0.2113, 0.3114},
      {-0.2, -0.1, 0.4, 0.3},     {0.5, 0.5, 1.3, 1.2},         {0.77, 0.11, 0.34, 0.58} /* reversed s */,
  };
  const int n = 2000;  // midpoint rule: error <= (boundary length / cell) * ~1/n  << 1e-3
  for (const auto& b : boxes) {
    const double s0 = b[0], t0 = b[1], s1 = b[2], t1 = b[3];
    long count = 0;
    for (int j = 0; j < n; ++j) {
      for (int i = 0; i < n; ++i) {
        count += tag.black(s0 + (s1 - s0) * (i + 0.5) / n, t0 + (t1 - t0) * (j + 0.5) / n);
      }
    }
    const double sampled = static_cast<double>(count) / (static_cast<double>(n) * n);
    EXPECT_NEAR(tag.black_fraction(s0, t0, s1, t1), sampled, 1e-3)
        << "box " << s0 << " " << t0 << " " << s1 << " " << t1;
  }

  // Cell-aligned rectangles: the count of black cells over the count of cells.
  for (const int id : kIds) {
    const TagPattern t(id);
    const int N = t.cells();
    for (int y0 = 0; y0 < N; ++y0) {
      for (int x0 = 0; x0 < N; ++x0) {
        for (const auto& [x1, y1] : {std::pair{x0 + 1, y0 + 1}, std::pair{N, N}, std::pair{std::min(N, x0 + 3), std::min(N, y0 + 2)}}) {
          int black = 0;
          for (int y = y0; y < y1; ++y)
            for (int x = x0; x < x1; ++x) black += t.cell_black(x, y);
          const double exact = static_cast<double>(black) / ((x1 - x0) * (y1 - y0));
          EXPECT_NEAR(t.black_fraction(static_cast<double>(x0) / N, static_cast<double>(y0) / N,
                                       static_cast<double>(x1) / N, static_cast<double>(y1) / N),
                      exact, 1e-12);
        }
      }
    }
  }

  // Single cells inside the tag are exactly 0 or 1; outside the tag 0; degenerate = point value.
  EXPECT_EQ(tag.black_fraction(0.1, 0.1, 0.2, 0.2), 1.0);
  EXPECT_EQ(tag.black_fraction(0.0, 0.0, 0.1, 0.1), 0.0);
  EXPECT_EQ(tag.black_fraction(1.1, 1.1, 1.5, 1.5), 0.0);
  EXPECT_EQ(tag.black_fraction(0.15, 0.15, 0.15, 0.4), 1.0);
  // Half on the black border, half on the white outer border.
  EXPECT_NEAR(tag.black_fraction(0.05, 0.3, 0.15, 0.4), 0.5, 1e-12);
}

}  // namespace
