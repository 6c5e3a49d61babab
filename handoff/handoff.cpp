#include "handoff/handoff.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Dense>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

#include "camera/warp.hpp"
#include "geometry/triangulate.hpp"

namespace mastsim::handoff {

namespace {

// SGBM's block side (StereoPatch), px: also the scale over which its disparity errors correlate
// (the curvature prior's count of independent points, refine_warped).
constexpr int kSgbmBlock = 5;

std::optional<Vec2d> proj(const CameraModel& m, const Vec3d& p) { return camera::project(m, p); }

}  // namespace

// ---- geometric ------------------------------------------------------------------------------

Triangulation triangulate_midpoint(const CameraModel& left, const CameraModel& right, const Vec2d& pl, const Vec2d& pr) {
  Triangulation t;
  const auto a = camera::unproject(left, pl), b = camera::unproject(right, pr);
  if (!a || !b) {
    t.reason = "a point has no ray in its camera";
    return t;
  }
  const auto m = geometry::triangulate_midpoint(a->origin, a->direction, b->origin, b->direction);
  if (!m) {
    t.reason = "the rays are parallel or meet behind a camera";
    return t;
  }
  t.ok = true;
  t.point = m->point;
  t.gap_m = m->gap;
  return t;
}

Triangulation triangulate_optimal(const CameraModel& left, const CameraModel& right, const Vec2d& pl, const Vec2d& pr,
                                  double sigma_px) {
  Triangulation t = triangulate_midpoint(left, right, pl, pr);
  if (!t.ok) return t;
  Vec3d x = t.point;
  auto residual = [&](const Vec3d& p, Eigen::Vector4d& r) {
    const auto a = proj(left, p), b = proj(right, p);
    if (!a || !b) return false;
    r << a->x() - pl.x(), a->y() - pl.y(), b->x() - pr.x(), b->y() - pr.y();
    return true;
  };
  Eigen::Matrix<double, 4, 3> J;
  Eigen::Vector4d r;
  for (int it = 0; it < 20; ++it) {
    if (!residual(x, r)) {
      t.ok = false;
      t.reason = "the point has no image in a camera";
      return t;
    }
    // Central differences: the models are smooth; a step of 1e-7 of the range leaves truncation
    // (~1e-14 relative) and rounding (~1e-9 px / 1e-7) far below a pixel's millionth.
    const double h = 1e-7 * std::max(1.0, (x - left.c()).norm());
    for (int k = 0; k < 3; ++k) {
      Vec3d dp = Vec3d::Zero();
      dp[k] = h;
      Eigen::Vector4d rp, rm;
      if (!residual(x + dp, rp) || !residual(x - dp, rm)) {
        t.ok = false;
        t.reason = "the point has no image in a camera";
        return t;
      }
      J.col(k) = (rp - rm) / (2 * h);
    }
    const Eigen::Matrix3d JtJ = J.transpose() * J;
    const Vec3d step = -JtJ.ldlt().solve(J.transpose() * r);
    if (!step.allFinite()) {
      t.ok = false;
      t.reason = "the triangulation is singular (parallel rays)";
      return t;
    }
    x += step;
    if (step.norm() < 1e-12 * std::max(1.0, x.norm())) break;
  }
  if (!residual(x, r)) {
    t.ok = false;
    t.reason = "the point has no image in a camera";
    return t;
  }
  const Eigen::Matrix3d JtJ = J.transpose() * J;
  t.point = x;
  t.rms_px = std::sqrt(r.squaredNorm() / 2);
  t.covariance = sigma_px * sigma_px * JtJ.inverse();
  if (!t.covariance.allFinite()) {
    t.ok = false;
    t.reason = "the triangulation is singular (parallel rays)";
  }
  return t;
}

// ---- dense stereo ---------------------------------------------------------------------------

StereoPatch::StereoPatch(const CameraModel& left, const CameraModel& right, const GreyWindow& li, const GreyWindow& ri,
                         const Vec3d& centre, int half)
    : StereoPatch(left, right, li, ri, centre, half, half, 0.3) {}

StereoPatch::StereoPatch(const CameraModel& left, const CameraModel& right, const GreyWindow& li, const GreyWindow& ri,
                         const Vec3d& centre, int half_x, int half_y, double disparity_spread, const Layout& layout)
    : left_(left), right_(right) {
  try {
    std::tie(rect_left_, rect_right_) = camera::rectify(left, right);
  } catch (const std::invalid_argument& e) {
    reason_ = std::string("rectification: ") + e.what();
    return;
  }
  {
    const Vec3d b = rect_right_.c() - rect_left_.c();
    const double tol = 1e-9 * b.norm();
    const bool shared = rect_left_.a() == rect_right_.a() && rect_left_.h() == rect_right_.h() && rect_left_.v() == rect_right_.v();
    if (shared && std::abs(b.dot(rect_left_.a())) <= tol * rect_left_.a().norm() &&
        std::abs(b.dot(rect_left_.v())) <= tol * rect_left_.v().norm())
      baseline_h_ = b.dot(rect_left_.h());
  }
  const auto cl = proj(rect_left_, centre), cr = proj(rect_right_, centre), cn = proj(left, centre);
  const auto ray = camera::unproject(left, cn ? *cn : Vec2d(0, 0));
  if (!cl || !cr || !cn || !ray) {
    reason_ = "the predicted point has no image in the rectified pair";
    return;
  }
  range_ = (centre - ray->origin).norm();
  // The region: the next-left template and its search, in rectified pixels (their scale may
  // differ from the camera's: a fish-eye's linearisation).
  const auto c1 = camera::unproject(left, *cn + Vec2d(1, 0));
  double scale = 1;
  if (c1) {
    const auto q1 = proj(rect_left_, c1->origin + range_ * c1->direction);
    if (q1) scale = std::max(0.25, (*q1 - *cl).norm());
  }
  const int hx = static_cast<int>(std::ceil(half_x * scale)) + 4, hy = static_cast<int>(std::ceil(half_y * scale)) + 4;
  const double d0 = cl->x() - cr->x();
  const double spread = std::max(16.0, disparity_spread * std::abs(d0));
  const int dmin = static_cast<int>(std::floor(d0 - spread));
  const int ndisp = 16 * static_cast<int>(std::ceil(2 * spread / 16));
  const int block = kSgbmBlock;
  const int xa = static_cast<int>(std::lround(cl->x())) - hx, xb = static_cast<int>(std::lround(cl->x())) + hx;
  const int ya = static_cast<int>(std::lround(cl->y())) - hy - block, yb = static_cast<int>(std::lround(cl->y())) + hy + block;
  // Both patches cover the columns [xa - dmax - 1, xb - dmin + 1] (the left region's matches,
  // and the right region's), rows [ya, yb]. Compact: the right patch is the left one's columns
  // shifted by dmin instead, and SGBM searches 0 to ndisp - 1 on them, so the patches need not
  // span the disparity itself. SGBM matches a left column only from ndisp - 1 on (its match must
  // be in the patch), and the mirrored right-referenced pass a right column only below
  // w - ndisp + 1: ndisp columns of margin either side.
  const bool compact = layout.compact && dmin > 0;
  const int dmax = dmin + ndisp - 1, shift = compact ? dmin : 0;
  x0_[0] = compact ? xa - ndisp - block : xa - std::max(dmax, 0) - block;
  x0_[1] = x0_[0] - shift;
  const int x1 = compact ? xb + ndisp + block : xb + std::max(-dmin, 0) + block;
  y0_ = ya;
  w_ = x1 - x0_[0] + 1;
  h_ = yb - ya + 1;
  if (w_ > 4096 || h_ > 4096 || w_ < 8 || h_ < 8) {
    reason_ = "the stereo region is implausible";
    return;
  }
  cv::Mat pl(h_, w_, CV_32F), pr(h_, w_, CV_32F);
  for (int side = 0; side < 2; ++side) {
    const CameraModel& rect = side == 0 ? rect_left_ : rect_right_;
    const CameraModel& cam = side == 0 ? left : right;
    const GreyWindow& im = side == 0 ? li : ri;
    cv::Mat& out = side == 0 ? pl : pr;
    // Where a rectified pixel is in the camera's image: exact on a grid every kStep pixels and
    // bilinear in between, where the cell's centre (a bilinear's worst point on a smooth map)
    // agrees with the exact map to 1e-3 px (elsewhere exact per pixel). Most of the
    // rectification's cost was the per-pixel projection.
    constexpr int kStep = 4;
    auto exact = [&](double x, double y) -> std::optional<Vec2d> {
      const auto r = camera::unproject(rect, Vec2d(x0_[side] + x, y0_ + y));
      if (!r) return std::nullopt;
      return proj(cam, r->origin + range_ * r->direction);
    };
    const int gw = (w_ - 1) / kStep + 2, gh = (h_ - 1) / kStep + 2;
    std::vector<std::optional<Vec2d>> node(static_cast<size_t>(gw) * gh);
    for (int j = 0; j < gh; ++j)
      for (int i = 0; i < gw; ++i) node[static_cast<size_t>(j) * gw + i] = exact(i * kStep, j * kStep);
    std::vector<uint8_t> smooth(static_cast<size_t>(gw) * gh, 0);
    for (int j = 0; j + 1 < gh; ++j)
      for (int i = 0; i + 1 < gw; ++i) {
        const auto& a = node[static_cast<size_t>(j) * gw + i];
        const auto& b = node[static_cast<size_t>(j) * gw + i + 1];
        const auto& c = node[static_cast<size_t>(j + 1) * gw + i];
        const auto& d = node[static_cast<size_t>(j + 1) * gw + i + 1];
        if (!a || !b || !c || !d) continue;
        const auto m = exact((i + 0.5) * kStep, (j + 0.5) * kStep);
        smooth[static_cast<size_t>(j) * gw + i] = m && (*m - 0.25 * (*a + *b + *c + *d)).norm() < 1e-3;
      }
    for (int y = 0; y < h_; ++y)
      for (int x = 0; x < w_; ++x) {
        float v = std::numeric_limits<float>::quiet_NaN();
        const int i = x / kStep, j = y / kStep;
        std::optional<Vec2d> q;
        if (smooth[static_cast<size_t>(j) * gw + i]) {
          const double fx = static_cast<double>(x - i * kStep) / kStep, fy = static_cast<double>(y - j * kStep) / kStep;
          const Vec2d& a = *node[static_cast<size_t>(j) * gw + i];
          const Vec2d& b = *node[static_cast<size_t>(j) * gw + i + 1];
          const Vec2d& c = *node[static_cast<size_t>(j + 1) * gw + i];
          const Vec2d& d = *node[static_cast<size_t>(j + 1) * gw + i + 1];
          q = (1 - fy) * ((1 - fx) * a + fx * b) + fy * ((1 - fx) * c + fx * d);
        } else {
          q = exact(x, y);
        }
        double sv;
        if (q && match::sample_bicubic(im, q->x(), q->y(), sv)) v = static_cast<float>(sv);
        out.at<float>(y, x) = v;
      }
  }
  // 8-bit for SGBM, over the two patches' joint range.
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (const cv::Mat* m : {&pl, &pr})
    for (int y = 0; y < h_; ++y)
      for (int x = 0; x < w_; ++x) {
        const float v = m->at<float>(y, x);
        if (std::isfinite(v)) {
          lo = std::min(lo, static_cast<double>(v));
          hi = std::max(hi, static_cast<double>(v));
        }
      }
  if (!(hi > lo)) {
    reason_ = "the stereo region has no contrast";
    return;
  }
  cv::Mat l8(h_, w_, CV_8U), r8(h_, w_, CV_8U);
  for (int y = 0; y < h_; ++y)
    for (int x = 0; x < w_; ++x) {
      const float a = pl.at<float>(y, x), b = pr.at<float>(y, x);
      l8.at<uint8_t>(y, x) = static_cast<uint8_t>(std::isfinite(a) ? std::lround(255 * (a - lo) / (hi - lo)) : 0);
      r8.at<uint8_t>(y, x) = static_cast<uint8_t>(std::isfinite(b) ? std::lround(255 * (b - lo) / (hi - lo)) : 0);
    }
  const cv::Ptr<cv::StereoSGBM> sgbm =
      cv::StereoSGBM::create(dmin - shift, ndisp, block, 8 * block * block, 32 * block * block, 1, 31, 10, 50, 2, cv::StereoSGBM::MODE_SGBM);
  // Left-referenced, and right-referenced by the mirror trick (flip both, swap them).
  cv::Mat dl, dr, fl, fr, dfr;
  sgbm->compute(l8, r8, dl);
  if (layout.right) {
    cv::flip(r8, fl, 1);
    cv::flip(l8, fr, 1);
    sgbm->compute(fl, fr, dfr);
    cv::flip(dfr, dr, 1);
  }
  int valid = 0, total = 0;
  for (int side = 0; side < (layout.right ? 2 : 1); ++side) {
    const cv::Mat& d = side == 0 ? dl : dr;
    disp_[side].assign(static_cast<size_t>(w_) * h_, std::numeric_limits<float>::quiet_NaN());
    for (int y = 0; y < h_; ++y)
      for (int x = 0; x < w_; ++x) {
        const int16_t v = d.at<int16_t>(y, x);
        const bool ok = v >= (dmin - shift) * 16 && v != (dmin - shift - 1) * 16;  // SGBM's invalid: (minDisparity - 1) · 16
        if (ok) disp_[side][static_cast<size_t>(y) * w_ + x] = static_cast<float>(v / 16.0 + shift);
        if (side == 0 && x + x0_[0] >= xa && x + x0_[0] <= xb && y + y0_ >= ya + block && y + y0_ <= yb - block) {
          ++total;
          valid += ok;
        }
      }
  }
  valid_fraction_ = total > 0 ? static_cast<double>(valid) / total : 0;
  ok_ = true;
}

std::optional<Vec3d> StereoPatch::point(int side, const Vec2d& pixel) const {
  if (!ok_) return std::nullopt;
  const auto ray = camera::unproject(side == 0 ? left_ : right_, pixel);
  if (!ray) return std::nullopt;
  return point(side, *ray);
}

std::optional<Vec3d> StereoPatch::point(int side, const camera::Ray& ray) const {
  if (!ok_) return std::nullopt;
  const CameraModel& rect = side == 0 ? rect_left_ : rect_right_;
  const auto r = proj(rect, ray.origin + range_ * ray.direction);
  if (!r) return std::nullopt;
  const int x = static_cast<int>(std::lround(r->x())) - x0_[side], y = static_cast<int>(std::lround(r->y())) - y0_;
  if (x < 0 || y < 0 || x >= w_ || y >= h_ || disp_[side].empty()) return std::nullopt;
  const float d = disp_[side][static_cast<size_t>(y) * w_ + x];
  if (!std::isfinite(d)) return std::nullopt;
  if (baseline_h_ > 0) {
    // The rays of (x, y) and (x ∓ d, y) meet at depth (B·H) / d along A (rectify's geometry).
    if (!(d > 0)) return std::nullopt;
    const auto u = camera::unproject(rect, *r);
    if (!u) return std::nullopt;
    const double along = u->direction.dot(rect.a());
    if (!(along > 0)) return std::nullopt;
    return u->origin + (baseline_h_ / d / along) * u->direction;
  }
  const Vec2d rl = side == 0 ? *r : Vec2d(r->x() + d, r->y());
  const Vec2d rr = side == 0 ? Vec2d(r->x() - d, r->y()) : *r;
  const auto a = camera::unproject(rect_left_, rl), b = camera::unproject(rect_right_, rr);
  if (!a || !b) return std::nullopt;
  const auto m = geometry::triangulate_midpoint(a->origin, a->direction, b->origin, b->direction);
  if (!m) return std::nullopt;
  return m->point;
}

// ---- surfaces -------------------------------------------------------------------------------

Vec3d Surface::local(const Vec3d& x) const {
  const Vec3d d = x - centre;
  return Vec3d(d.dot(e1) / scale, d.dot(e2) / scale, d.dot(normal));
}

double Surface::height(double u, double v) const {
  return coef[0] + coef[1] * u + coef[2] * v + coef[3] * u * u + coef[4] * u * v + coef[5] * v * v;
}

std::optional<double> Surface::intersect(const camera::Ray& ray) const {
  // Along the ray the plane frame's coordinates are linear in t, so the height above the surface
  // is a quadratic in t, f(t) = a t² + b t + c: its root nearest the plane's crossing, in closed
  // form (the form of the roots that does not cancel).
  const double dn = ray.direction.dot(normal);
  if (!(std::abs(dn) >= 1e-6)) return std::nullopt;
  const Vec3d o = ray.origin - centre;
  const double ox = o.dot(e1) / scale, oy = o.dot(e2) / scale, oz = o.dot(normal);
  const double du = ray.direction.dot(e1) / scale, dv = ray.direction.dot(e2) / scale;
  const double a = -(coef[3] * du * du + coef[4] * du * dv + coef[5] * dv * dv);
  const double b = dn - (coef[1] * du + coef[2] * dv + 2 * coef[3] * ox * du + coef[4] * (ox * dv + oy * du) + 2 * coef[5] * oy * dv);
  const double c = oz - height(ox, oy);
  const double t_plane = -oz / dn;
  double t;
  if (std::abs(a) * std::abs(t_plane) <= 1e-12 * std::abs(b)) {
    if (!(std::abs(b) > 0)) return std::nullopt;
    t = -c / b;  // no curvature along this ray
  } else {
    const double disc = b * b - 4 * a * c;
    if (!(disc >= 0)) return std::nullopt;  // the ray misses the surface
    const double qq = -0.5 * (b + std::copysign(std::sqrt(disc), b));
    const double t1 = qq / a, t2 = qq != 0 ? c / qq : t1;
    t = std::abs(t1 - t_plane) < std::abs(t2 - t_plane) ? t1 : t2;
  }
  if (!(std::isfinite(t) && t > 0)) return std::nullopt;
  return t;
}

double disparity_per_metre(const CameraModel& left, const CameraModel& right, const Vec3d& point) {
  const Vec3d ray = point - left.c();
  const double range = ray.norm();
  if (!(range > 0)) return 0;
  const Vec3d u = ray / range, b = right.c() - left.c();
  const double across = (b - b.dot(u) * u).norm();
  return left.a().cross(left.h()).norm() * across / (range * range);
}

std::optional<Surface> fit_surface(const std::vector<Vec3d>& points) {
  Surface s;
  std::vector<uint8_t> use(points.size(), 1);
  std::vector<Vec3d> local;  // the used points in the round's plane frame
  std::vector<double> res, sorted;
  local.reserve(points.size());
  res.reserve(points.size());
  for (int round = 0; round < 3; ++round) {
    int count = 0;
    Vec3d m = Vec3d::Zero();
    for (size_t k = 0; k < points.size(); ++k)
      if (use[k]) {
        m += points[k];
        ++count;
      }
    if (count < 12) return std::nullopt;
    s.centre = m / count;
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (size_t k = 0; k < points.size(); ++k)
      if (use[k]) cov += (points[k] - s.centre) * (points[k] - s.centre).transpose();
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov / count);
    s.normal = es.eigenvectors().col(0);
    s.e1 = es.eigenvectors().col(2);
    s.e2 = s.normal.cross(s.e1);
    // The points must span an area (a line of points leaves the plane's tilt about it free).
    if (!(es.eigenvalues()(1) > 1e-6 * es.eigenvalues()(2))) return std::nullopt;
    s.scale = std::sqrt(std::max(es.eigenvalues()(2), 1e-12));
    Eigen::Matrix<double, 6, 6> M = Eigen::Matrix<double, 6, 6>::Zero();
    Eigen::Matrix<double, 6, 1> rhs = Eigen::Matrix<double, 6, 1>::Zero();
    local.clear();
    for (size_t k = 0; k < points.size(); ++k)
      if (use[k]) {
        const Vec3d l = s.local(points[k]);
        local.push_back(l);
        const double f[6] = {1, l.x(), l.y(), l.x() * l.x(), l.x() * l.y(), l.y() * l.y()};
        // The lower triangle of M += f fᵀ, as Eigen's rankUpdate sums it (f_c f_r), unrolled.
        for (int c = 0; c < 6; ++c) {
          for (int r = c; r < 6; ++r) M(r, c) += f[c] * f[r];
          rhs[c] += f[c] * l.z();
        }
      }
    M = M.selfadjointView<Eigen::Lower>();
    s.coef = M.ldlt().solve(rhs);
    if (!s.coef.allFinite()) return std::nullopt;
    if (round == 2) break;
    res.clear();
    for (const Vec3d& l : local) res.push_back(std::abs(l.z() - s.height(l.x(), l.y())));
    sorted = res;
    std::nth_element(sorted.begin(), sorted.begin() + static_cast<long>(sorted.size() / 2), sorted.end());
    const double sigma = 1.4826 * sorted[sorted.size() / 2];
    size_t r = 0;
    for (size_t k = 0; k < points.size(); ++k)
      if (use[k]) use[k] = res[r++] <= 3 * sigma + 1e-12;
  }
  s.inliers = 0;
  for (const uint8_t u : use) s.inliers += u;
  double ss = 0;
  for (const Vec3d& l : local) ss += (l.z() - s.height(l.x(), l.y())) * (l.z() - s.height(l.x(), l.y()));
  s.rms_m = std::sqrt(ss / static_cast<double>(local.size()));
  return s;
}

// ---- refinement -----------------------------------------------------------------------------

namespace {

// The destination around the prediction, blurred.
// The next image's crop around the prediction, blurred by `sigma` (default: options.blur_sigma).
GreyWindow destination(const GreyWindow& im, const Vec2d& predicted, const RefineOptions& o, double sigma = -1) {
  const double r = o.half + o.search_px + 10;
  return match::blurred_crop(im, predicted.x() - r, predicted.y() - r, predicted.x() + r, predicted.y() + r,
                             sigma > 0 ? sigma : o.blur_sigma);
}

// Search, refine and judge a template in destination geometry.
// `curvature`: the direction and prior σ of the warp's curvature terms (match::RefineOptions), or
// none.
struct Curvature {
  Vec2d direction{0, 0};
  double sigma_px = 0;
};

Refined search_and_refine(const match::Template& t, const GreyWindow& dst, const Vec2d& predicted,
                          const RefineOptions& o, Evidence ev, const Curvature& curvature = {}) {
  Refined out;
  out.pixel = predicted;
  if (dst.empty()) {
    out.status = "outside_image";
    out.evidence = ev;
    return out;
  }
  const match::Peak peak = match::ncc_search(t, dst, {predicted}, o.search_px);
  if (!peak.ok) {
    out.status = "outside_image";
    out.evidence = ev;
    return out;
  }
  ev.peak_score = peak.score;
  ev.sharpness = peak.sharpness;
  ev.second_ratio = peak.score > 0 && peak.second > -1 ? std::max(0.0, peak.second) / peak.score : 0;
  match::RefineOptions ro;
  // The template is already in the destination's geometry: translation, gain and offset (another
  // camera) are what is left, and (refine_affine) the 2×2 part, which absorbs the stereo surface's
  // slope error (Pancam→Navcam clean p95 0.26 px from 0.38 px, at the procedural ground texture).
  ro.affine = o.refine_affine;
  ro.photometric = true;
  ro.max_move_px = 3;
  ro.tolerance_px = o.tolerance_px;
  ro.curvature_direction = curvature.direction;
  ro.curvature_sigma_px = curvature.sigma_px;
  // From the peak's parabola vertex (a step closer than the integer peak).
  const match::Refinement r = match::refine(t, dst, peak.subpixel, Eigen::Matrix2d::Identity(), ro);
  out.pixel = r.ok ? r.pixel : peak.pixel;
  ev.score = r.ok ? r.ncc : peak.score;
  ev.moved_px = (out.pixel - predicted).norm();
  ev.left_window = peak.on_border || ev.moved_px > o.search_px + 1;
  out.evidence = ev;
  if (!r.ok) {
    out.status = "not_converged";
    out.detail = r.reason;
  }
  else if (ev.left_window) out.status = "left_window";
  else if (ev.score < o.min_score) out.status = "low_score";
  else if (ev.second_ratio > o.max_second_ratio) out.status = "ambiguous";
  else if (ev.sharpness < o.min_sharpness) out.status = "flat_peak";
  else if (ev.occluding_edge) out.status = "occlusion";
  return out;
}

}  // namespace

double footprint_disparity_spread(const Vec3d& centre, const Vec3d& camera_centre, const std::vector<Vec3d>& next_points) {
  const double r0 = (centre - camera_centre).norm();
  std::vector<double> dev;
  for (const Vec3d& x : next_points) dev.push_back(std::abs(r0 / std::max(1e-3, (x - camera_centre).norm()) - 1));
  double spread = 0.25;
  if (!dev.empty()) {
    const auto q = dev.begin() + static_cast<long>((dev.size() * 9) / 10);
    std::nth_element(dev.begin(), q, dev.end());
    spread = std::min(*q, 0.25);
  }
  return spread + 0.05;
}

namespace {

// The median of nine values by Paeth's exchange network (19 compare-exchanges, no branches): the
// same value as std::nth_element's fifth, a quarter of its time on the template's 3 × 3 windows.
double median9(double* p) {
  const auto sort2 = [&](int a, int b) {
    const double lo = std::min(p[a], p[b]), hi = std::max(p[a], p[b]);
    p[a] = lo;
    p[b] = hi;
  };
  sort2(1, 2), sort2(4, 5), sort2(7, 8), sort2(0, 1), sort2(3, 4), sort2(6, 7), sort2(1, 2), sort2(4, 5), sort2(7, 8);
  sort2(0, 3), sort2(5, 8), sort2(4, 7), sort2(3, 6), sort2(1, 4), sort2(2, 5), sort2(4, 7), sort2(4, 2), sort2(6, 4);
  sort2(4, 2);
  return p[4];
}

// Cubic Lagrange interpolation of a function known at nodes 0, 1, ..., m - 1 (every other
// template pixel) at the midpoint between nodes a and a + 1: the four nearest nodes, the stencil
// shifted inwards at the ends. The midpoint's weights: (-1, 9, 9, -1) / 16 centred, (5, 15, -5,
// 1) / 16 on the first interval (mirrored on the last). False when a node is missing, or when the
// cubic departs from the chord of nodes a and a + 1 by more than kSmoothPx: the function is not
// smooth there (a surface that folds over at the template's edge, seen along a grazing ray), and
// the caller computes the point exactly.
constexpr double kSmoothPx = 0.1;
template <class Get>
bool midpoint_cubic(int a, int m, Get&& get, Vec2d& out) {
  if (m < 4) return false;
  int first;
  double w[4];
  if (a == 0) {
    first = 0;
    w[0] = 5.0 / 16, w[1] = 15.0 / 16, w[2] = -5.0 / 16, w[3] = 1.0 / 16;
  } else if (a == m - 2) {
    first = m - 4;
    w[0] = 1.0 / 16, w[1] = -5.0 / 16, w[2] = 15.0 / 16, w[3] = 5.0 / 16;
  } else {
    first = a - 1;
    w[0] = -1.0 / 16, w[1] = 9.0 / 16, w[2] = 9.0 / 16, w[3] = -1.0 / 16;
  }
  out = Vec2d::Zero();
  for (int q = 0; q < 4; ++q) {
    const Vec2d* v = get(first + q);
    if (!v) return false;
    out += w[q] * *v;
  }
  const Vec2d chord = 0.5 * (*get(a) + *get(a + 1));
  return (out - chord).norm() <= kSmoothPx;
}

}  // namespace

Refined refine_warped(const Source& src, const CameraModel& next, const GreyWindow& next_image, const Vec2d& predicted,
                      const PointSource& points, const RefineOptions& o, const camera::RayTable* next_rays,
                      const FootprintPoints* current_points) {
  Refined out;
  out.pixel = predicted;
  const int h = o.half, n = 2 * h + 1;
  const size_t nn = static_cast<size_t>(n) * n;
  auto key = [&](int i, int j) { return static_cast<size_t>(j + h) * n + static_cast<size_t>(i + h); };
  // The warp is computed at the template's nodes, every other pixel (with smoothing: the surface
  // fit needs no more, and c(v) is interpolated between them), or at every pixel (exact depth, or
  // an occluding edge, which asks for the raw points).
  const int stride = o.smooth_depth ? 2 : 1;
  auto is_node = [&](int i, int j) { return (i + h) % stride == 0 && (j + h) % stride == 0; };
  std::vector<Vec3d> origin(nn), dir(nn);
  std::vector<double> range(nn, 0);
  std::vector<uint8_t> has(nn, 0), has_ray(nn, 0), tried_ray(nn, 0);
  // The next camera's ray of a template pixel (looked up once).
  auto ray_at = [&](int i, int j) {
    const size_t k = key(i, j);
    if (tried_ray[k]) return has_ray[k] != 0;
    tried_ray[k] = 1;
    std::optional<camera::Ray> ray;
    if (next_rays) {
      camera::Ray r;
      if (next_rays->lookup(predicted.x() + i, predicted.y() + j, r)) ray = r;
    } else {
      ray = camera::unproject(next, predicted + Vec2d(i, j));
    }
    if (!ray) return false;
    origin[k] = ray->origin;
    dir[k] = ray->direction;
    has_ray[k] = 1;
    return true;
  };
  // The point source's range along a pixel's ray.
  auto point_at = [&](int i, int j) {
    if (!ray_at(i, j)) return;
    const size_t k = key(i, j);
    const auto x = points(predicted + Vec2d(i, j), camera::Ray{origin[k], dir[k]});
    if (!x) return;
    range[k] = (*x - origin[k]).dot(dir[k]);
    has[k] = range[k] > 0;
  };
  for (int j = -h; j <= h; ++j)
    for (int i = -h; i <= h; ++i)
      if (is_node(i, j)) point_at(i, j);
  Evidence ev;
  // An occluding edge: a line of neighbouring (sampled) template pixels whose ranges jump by over
  // 10 % (a smooth surface, even foreshortened, changes by well under 1 % per pixel). The ranges
  // are 3 × 3 median-filtered first and at least m/4 jumps are needed (m samples a side), so
  // isolated stereo outliers do not count; an edge crossing the template makes about m.
  const int m = (n - 1) / stride + 1;
  auto node_key = [&](int gi, int gj) { return static_cast<size_t>(gj * stride) * n + static_cast<size_t>(gi * stride); };
  {
    std::vector<double> med(static_cast<size_t>(m) * m, 0);
    std::vector<uint8_t> mhas(med.size(), 0);
    for (int j = 0; j < m; ++j)
      for (int i = 0; i < m; ++i) {
        double w[9];
        int c = 0;
        for (int dj = -1; dj <= 1; ++dj)
          for (int di = -1; di <= 1; ++di) {
            const int x = i + di, y = j + dj;
            if (x < 0 || y < 0 || x >= m || y >= m) continue;
            const size_t k = node_key(x, y);
            if (has[k]) w[c++] = range[k];
          }
        if (c < 3) continue;
        med[static_cast<size_t>(j) * m + i] = c == 9 ? median9(w) : (std::nth_element(w, w + c / 2, w + c), w[c / 2]);
        mhas[static_cast<size_t>(j) * m + i] = 1;
      }
    int jumps = 0;
    for (int j = 0; j < m; ++j)
      for (int i = 0; i < m; ++i) {
        const size_t k = static_cast<size_t>(j) * m + i;
        for (const size_t q : {i + 1 < m ? k + 1 : med.size(), k + static_cast<size_t>(m)}) {
          if (q >= med.size() || !mhas[k] || !mhas[q]) continue;
          if (std::abs(med[k] - med[q]) > 0.10 * std::min(med[k], med[q])) ++jumps;
        }
      }
    ev.occluding_edge = jumps >= m / 4;
  }
  // With an edge, every pixel's own point (no surface, no interpolation). Without interpolation,
  // every pixel's point on the surface.
  const bool per_pixel = stride == 1 || ev.occluding_edge;
  const bool all_pixels = per_pixel || !o.interpolate_warp;
  const int step = all_pixels ? 1 : stride;
  if (stride > 1 && ev.occluding_edge)
    for (int j = -h; j <= h; ++j)
      for (int i = -h; i <= h; ++i)
        if (!is_node(i, j)) point_at(i, j);
  // The surface the warp uses where the scene is smooth, and a pixel's range along its ray to it.
  std::optional<Surface> surface;
  auto surface_at = [&](int i, int j) {
    const size_t k = key(i, j);
    has[k] = 0;
    if (!ray_at(i, j)) return;
    if (const auto t = surface->intersect(camera::Ray{origin[k], dir[k]})) {
      range[k] = *t;
      has[k] = 1;
    }
  };
  if (o.smooth_depth && !ev.occluding_edge) {
    // Stereo ranges are noisy pixel by pixel (SGBM's 1/16-px disparity steps: ~1 cm at 6 m for
    // the Navcam, while Navcam→Hazcam moves the template by 0.6 Hazcam px per step). Away from
    // occluding edges the surface is smooth at the template's scale: a plane through the points
    // plus a quadratic height over it, fitted robustly (residuals beyond 3 robust σ dropped, three
    // rounds), replaces them; each pixel's ray is then intersected with that surface. A plane
    // seen at a grazing angle is exact this way (a polynomial in the pixel offsets is not: the
    // range along the rays of a plane is a rational function of them).
    // The fit takes the nodes of one colour of a checkerboard (every other node, one point per
    // 8 template pixels): SGBM's 5 × 5 blocks correlate the errors of points closer than that,
    // so the fit's independent points are about as many as with every node (measured: medians
    // within 0.004 px on both handoffs), at half the cost.
    std::vector<Vec3d> X;
    for (int j = -h; j <= h; j += stride)
      for (int i = -h; i <= h; i += stride) {
        const size_t k = key(i, j);
        if (has[k] && ((i + h) / stride + (j + h) / stride) % 2 == 0) X.push_back(origin[k] + range[k] * dir[k]);
      }
    // The surface also fills the stereo's holes, so the template has none and is matched by the
    // unmasked (fast) correlation.
    surface = fit_surface(X);
    if (surface)
      for (int j = -h; j <= h; j += step)
        for (int i = -h; i <= h; i += step) surface_at(i, j);
  }
  // Each point's image in the current-left camera, c(v): at the nodes, or at every pixel.
  std::vector<Vec2d> c(nn);
  std::vector<uint8_t> has_c(nn, 0);
  auto project_at = [&](size_t k) {
    has_c[k] = 0;
    if (!has[k]) return;
    if (const auto q = proj(src.model, origin[k] + range[k] * dir[k])) {
      c[k] = *q;
      has_c[k] = 1;
    }
  };
  auto count_c = [&] {
    int v = 0;
    for (const uint8_t b : has_c) v += b;
    return v;
  };
  for (int j = -h; j <= h; ++j)
    for (int i = -h; i <= h; ++i)
      if (all_pixels || is_node(i, j)) project_at(key(i, j));
  if (current_points && !ev.occluding_edge && count_c() > 0) {
    // The fused variant: the next pair's depth has found where the template lies in the current
    // image (its footprint) and that no occluding edge crosses it; the surface the warp uses is
    // refitted to the current pair's stereo points on that footprint, the more precise of the
    // two where the current pair has the longer focal length (Navcam→Hazcam: 5 Navcam pixels per
    // Hazcam pixel). Without a fit the next pair's surface stays.
    // Every other template pixel's footprint position (the fit needs no more).
    std::vector<Vec2d> where;
    std::vector<Vec3d> next_points;
    for (int j = -h; j <= h; j += 2)
      for (int i = -h; i <= h; i += 2) {
        const size_t k = key(i, j);
        if (!has_c[k]) continue;
        where.push_back(c[k]);
        next_points.push_back(origin[k] + range[k] * dir[k]);
      }
    if (const auto refit = fit_surface((*current_points)(where, next_points))) {
      const std::optional<Surface> surface0 = surface;
      const std::vector<double> range0 = range;
      const std::vector<uint8_t> has0 = has, has_c0 = has_c;
      const std::vector<Vec2d> c_next = c;
      const int valid0 = count_c();
      surface = refit;
      for (int j = -h; j <= h; j += step)
        for (int i = -h; i <= h; i += step) {
          surface_at(i, j);
          project_at(key(i, j));
        }
      ev.fused = count_c() >= valid0;
      if (!ev.fused) {
        // The refitted surface leaves template pixels without a point (it curves away from
        // their rays beyond the footprint's points): the next pair's surface stays.
        surface = surface0;
        range = range0;
        has = has0;
        has_c = has_c0;
        c = c_next;
      }
    }
  }
  if (!all_pixels) {
    // Between the nodes, c by cubic interpolation along the rows, then along the columns: on a
    // smooth surface c is smooth, and the cubic's error at a midpoint ((9/16) s⁴/4! of c's fourth
    // derivative for a node spacing s: 3/8 of it at s = 2 px) is far below a current pixel's
    // thousandth on the handoffs' surfaces (test `WarpedTemplate.InterpolatedWarpMatchesTheExactOne`:
    // 8e-8 px in the refined result). A pixel whose stencil lacks a node is computed exactly.
    auto exact = [&](int i, int j) {
      if (surface) surface_at(i, j);
      project_at(key(i, j));
    };
    for (int j = -h; j <= h; j += 2)
      for (int i = -h + 1; i < h; i += 2) {
        const int gj = (j + h) / 2;
        auto get = [&](int gi) -> const Vec2d* {
          const size_t k = node_key(gi, gj);
          return has_c[k] ? &c[k] : nullptr;
        };
        const size_t k = key(i, j);
        if (midpoint_cubic((i + h) / 2, m, get, c[k])) has_c[k] = 1;
        else exact(i, j);
      }
    for (int j = -h + 1; j < h; j += 2)
      for (int i = -h; i <= h; ++i) {
        auto get = [&](int gj) -> const Vec2d* {
          const size_t k = key(i, 2 * gj - h);
          return has_c[k] ? &c[k] : nullptr;
        };
        const size_t k = key(i, j);
        if (midpoint_cubic((j + h) / 2, m, get, c[k])) has_c[k] = 1;
        else exact(i, j);
      }
  }
  ev.valid_fraction = static_cast<double>(count_c()) / static_cast<double>(nn);
  if (ev.valid_fraction < o.min_valid_fraction) {
    out.status = "no_depth";
    out.evidence = ev;
    return out;
  }
  // T(v) = I(p + c(v) - c0): c0 anchors the template on the target; c(v) ≈ c0 + J v by least
  // squares over the valid pixels sets the source blur (J: the scale between the cameras).
  double s1 = 0, si = 0, sj = 0, sii = 0, sij = 0, sjj = 0;
  Vec2d sc = Vec2d::Zero(), sic = Vec2d::Zero(), sjc = Vec2d::Zero();
  for (int j = -h; j <= h; ++j)
    for (int i = -h; i <= h; ++i) {
      const size_t k = key(i, j);
      if (!has_c[k]) continue;
      s1 += 1;
      si += i;
      sj += j;
      sii += i * i;
      sij += i * j;
      sjj += j * j;
      sc += c[k];
      sic += i * c[k];
      sjc += j * c[k];
    }
  Eigen::Matrix3d A;
  A << s1, si, sj, si, sii, sij, sj, sij, sjj;
  Eigen::Matrix<double, 3, 2> B;
  B.row(0) = sc.transpose();
  B.row(1) = sic.transpose();
  B.row(2) = sjc.transpose();
  const Eigen::Matrix<double, 3, 2> fit = A.ldlt().solve(B);
  // The anchor is the centre pixel's own point when it has one (the fit's intercept is biased by
  // the warp's curvature over the template: a fish-eye sees 4 Navcam pixels per pixel).
  const size_t centre = key(0, 0);
  const Vec2d c0 = has_c[centre] ? c[centre] : Vec2d(fit.row(0).transpose());
  Eigen::Matrix2d J;
  J.col(0) = fit.row(1).transpose();
  J.col(1) = fit.row(2).transpose();
  if (!fit.allFinite() || !(std::abs(J.determinant()) > 1e-6)) {
    out.status = "no_depth";
    out.evidence = ev;
    return out;
  }
  const double scale = std::sqrt(std::abs(J.determinant()));
  // The template samples src.pixel + c(v) - c0, within the box of c(v) - c0 (the blurred crop
  // itself keeps the bicubic support beyond it).
  Vec2d lo = Vec2d::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
  for (size_t k = 0; k < nn; ++k)
    if (has_c[k]) {
      lo = lo.cwiseMin(c[k] - c0);
      hi = hi.cwiseMax(c[k] - c0);
    }
  lo -= Vec2d::Ones();
  hi += Vec2d::Ones();
  // The source at the next camera's scale: blurred by the scale (through a pyramid when large).
  const match::ScaledWindow sb =
      match::blurred_crop_scaled(*src.image, src.pixel.x() + lo.x(), src.pixel.y() + lo.y(), src.pixel.x() + hi.x(),
                                 src.pixel.y() + hi.y(), o.blur_sigma * std::max(1.0, scale));
  match::Template t;
  t.half = h;
  t.v.assign(nn, 0);
  t.valid.assign(nn, 0);
  for (size_t k = 0; k < nn; ++k) {
    if (!has_c[k]) continue;
    const Vec2d s = sb.to_window(src.pixel + (c[k] - c0));
    double v;
    if (sb.window.empty() || !match::sample_bicubic_value(sb.window, s.x(), s.y(), v)) continue;
    t.v[k] = v;
    t.valid[k] = 1;
  }
  ev.valid_fraction = t.valid_fraction();
  if (ev.valid_fraction < o.min_valid_fraction) {
    out.status = sb.window.empty() ? "outside_image" : "no_depth";
    out.evidence = ev;
    return out;
  }
  // The curvature the surface's error can put into the warp (match::RefineOptions): a point's
  // error δ along its next-camera ray moves its image in the current camera along the parallax
  // between the two cameras, which maps (J⁻¹) to s·δ next pixels along a direction d of the
  // template. The surface's error is the fit's rms height σ_h (per point, along the rays:
  // σ_h / |cos| of the view's incidence), over N_eff independent points (the fit's inliers, one
  // per 8 template pixels, of which SGBM's 5 × 5 blocks correlate neighbours). A quadratic
  // coefficient fitted to N_eff points spread evenly over a square is known to σ·√(45/4 / N_eff)
  // at the square's edge (the variance of a least-squares coefficient of x² on [-1, 1] is 45/4
  // per point). So
  // σ_q = s · σ_h/|cos| · √(11.25 / N_eff): measured 0.28 px in median for Navcam→Hazcam on the
  // demo's set. The stage runs only where s exceeds the surface's stereo's own disparity per
  // metre (RefineOptions::next_disparity_per_m): where the match's parallax measures depth more
  // finely than that stereo did.
  Curvature curvature;
  const std::optional<double> centre_range =
      surface && o.curvature && ray_at(0, 0) ? surface->intersect(camera::Ray{origin[centre], dir[centre]}) : std::nullopt;
  if (centre_range) {
    const Vec3d x0 = origin[centre] + *centre_range * dir[centre];
    const double eps = 1e-3 * std::max(*centre_range, 1e-3);
    const auto at = proj(src.model, x0), moved = proj(src.model, x0 + eps * dir[centre]);
    const double cosine = std::abs(dir[centre].dot(surface->normal));
    if (at && moved && cosine > 0.05) {
      const Vec2d s_vec = J.inverse() * ((*moved - *at) / eps);  // next px per metre along the ray
      constexpr double kAreaPerPoint = 8;  // template pixels per fitted point (the checkerboard)
      const double n_eff = surface->inliers * std::min(1.0, kAreaPerPoint / (kSgbmBlock * kSgbmBlock));
      // Which stereo made the surface, and whether the match's parallax measures depth more
      // finely than it did (RefineOptions::next_disparity_per_m).
      const double stereo_per_m = ev.fused ? o.current_disparity_per_m : o.next_disparity_per_m;
      const bool finer = !(stereo_per_m > 0) || s_vec.norm() > stereo_per_m;
      if (finer && s_vec.allFinite() && s_vec.norm() > 0 && n_eff >= 6) {
        curvature.direction = s_vec.normalized();
        curvature.sigma_px = s_vec.norm() * (surface->rms_m / cosine) * std::sqrt(11.25 / n_eff);
      }
    }
  }
  // Both sides at one bandwidth: where the next camera sees the scene more finely than the
  // source (an approach), the source's blur of blur_sigma of its pixels is blur_sigma / scale of
  // the next camera's, and the next image is blurred as much. Otherwise the template is the
  // blurrier of the two, by a factor that varies over it with the warp's scale, and the match
  // drifts: a Hazcam tracked from 2 m to 1 m did by (-0.07, -0.08) px per step on average over 10
  // approaches (true rig and depth), and by (0.02, 0.00) px with the same blur.
  const double dst_sigma = o.equalise_blur ? o.blur_sigma / std::min(1.0, scale) : o.blur_sigma;
  return search_and_refine(t, destination(next_image, predicted, o, dst_sigma), predicted, o, ev, curvature);
}

Refined refine_ncc(const Source& src, const GreyWindow& next_image, const Vec2d& predicted, const RefineOptions& o) {
  const int h = o.half, n = 2 * h + 1;
  const double reach = h + 8;
  const GreyWindow sb = match::blurred_crop(*src.image, src.pixel.x() - reach, src.pixel.y() - reach, src.pixel.x() + reach,
                                            src.pixel.y() + reach, o.blur_sigma);
  match::Template t;
  t.half = h;
  t.v.assign(static_cast<size_t>(n) * n, 0);
  t.valid.assign(t.v.size(), 0);
  Evidence ev;
  for (int j = -h; j <= h; ++j)
    for (int i = -h; i <= h; ++i) {
      const size_t k = static_cast<size_t>(j + h) * n + (i + h);
      double v;
      if (sb.empty() || !match::sample_bicubic(sb, src.pixel.x() + i, src.pixel.y() + j, v)) continue;
      t.v[k] = v;
      t.valid[k] = 1;
    }
  ev.valid_fraction = t.valid_fraction();
  if (ev.valid_fraction < 1) {
    Refined out;
    out.pixel = predicted;
    out.status = "outside_image";
    out.evidence = ev;
    return out;
  }
  return search_and_refine(t, destination(next_image, predicted, o), predicted, o, ev);
}

Refined refine_ecc(const Source& src, const GreyWindow& next_image, const Vec2d& predicted, const RefineOptions& o) {
  Refined out;
  out.pixel = predicted;
  const int h = o.half, n = 2 * h + 1;
  cv::Mat tm(n, n, CV_32F);
  for (int j = -h; j <= h; ++j)
    for (int i = -h; i <= h; ++i) {
      double v;
      if (!match::sample_bicubic(*src.image, src.pixel.x() + i, src.pixel.y() + j, v)) {
        out.status = "outside_image";
        return out;
      }
      tm.at<float>(j + h, i + h) = static_cast<float>(v);
    }
  const int r = h + static_cast<int>(std::ceil(o.search_px)) + 6;
  const int cx = static_cast<int>(std::lround(predicted.x())), cy = static_cast<int>(std::lround(predicted.y()));
  const int x0 = cx - r - next_image.x0, y0 = cy - r - next_image.y0, m = 2 * r + 1;
  if (!predicted.allFinite() || x0 < 0 || y0 < 0 || x0 + m > next_image.width || y0 + m > next_image.height) {
    out.status = "outside_image";
    return out;
  }
  const cv::Mat whole(next_image.height, next_image.width, CV_32F, const_cast<float*>(next_image.v.data()));
  const cv::Mat input = whole(cv::Rect(x0, y0, m, m)).clone();
  // The warp maps template pixels to input pixels: the template centre starts at the prediction.
  cv::Mat warp = (cv::Mat_<float>(2, 3) << 1, 0, static_cast<float>(predicted.x() - next_image.x0 - x0 - h), 0, 1,
                  static_cast<float>(predicted.y() - next_image.y0 - y0 - h));
  double rho = 0;
  try {
    rho = cv::findTransformECC(tm, input, warp, cv::MOTION_AFFINE,
                               cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 100, 1e-6), cv::noArray(), 5);
  } catch (const cv::Exception&) {
    out.status = "not_converged";
    return out;
  }
  const Vec2d c(warp.at<float>(0, 0) * h + warp.at<float>(0, 1) * h + warp.at<float>(0, 2),
                warp.at<float>(1, 0) * h + warp.at<float>(1, 1) * h + warp.at<float>(1, 2));
  out.pixel = c + Vec2d(next_image.x0 + x0, next_image.y0 + y0);
  out.evidence.score = rho;
  out.evidence.peak_score = rho;
  out.evidence.moved_px = (out.pixel - predicted).norm();
  out.evidence.left_window = out.evidence.moved_px > o.search_px;
  if (!out.pixel.allFinite()) {
    out.pixel = predicted;
    out.status = "not_converged";
  } else if (out.evidence.left_window) {
    out.status = "left_window";
  } else if (rho < o.min_score) {
    out.status = "low_score";
  }
  return out;
}

}  // namespace mastsim::handoff
