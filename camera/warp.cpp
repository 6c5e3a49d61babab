#include "camera/warp.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <vector>

namespace mastsim::camera {
namespace {

constexpr double kMinPlaneAngle = 15.0 * kPi / 180.0;

// The output frame: columns along x, rows along y, normal n (n = unit(x × y)).
struct OutputAxes {
  Vec3d x, y, n;
  Vec3d xp() const { return y.cross(n).normalized(); }  // H' (⊥ y, ⊥ n)
  Vec3d yp() const { return n.cross(x).normalized(); }  // V' (⊥ x, ⊥ n)
};

// Limit angles of the output image edges: left, right (about the row axis) and top, bottom.
struct Limits {
  double left, right, top, bottom;
};

// Unit row and column directions of the input's CAHV part (sign-corrected partials of the ray).
void image_plane(const CameraModel& m, Vec3d& a, Vec3d& hdir, Vec3d& vdir) {
  a = m.a().normalized();
  hdir = m.v().cross(m.a()).normalized();
  vdir = m.a().cross(m.h()).normalized();
  if (m.v().cross(m.h()).dot(m.a()) > 0) {  // left-handed model: the ray sign flips
    hdir = -hdir;
    vdir = -vdir;
  }
}

// Folds the edge rays of one input image into `lim`.
void accumulate_limits(const CameraModel& m, const OutputAxes& ax, bool min_fov, Limits& lim) {
  if (!m.has_size()) throw std::invalid_argument("the model has no image size (Dimensions)");
  const Vec3d xp = ax.xp(), yp = ax.yp();
  const double w = m.width - 1, h = m.height - 1;
  // A ray less than 15° in front of the output plane cannot be an output edge: it counts as lying
  // at the clamp on its own side (side = -1 for left/top, +1 for right/bottom).
  const double min_cos = std::sin(kMinPlaneAngle), bound = kPi / 2 - kMinPlaneAngle;
  auto angle = [&](const Ray& r, const Vec3d& axis, double side) {
    const double along = r.direction.dot(ax.n);
    return along < min_cos ? side * bound : std::atan2(r.direction.dot(axis), along);
  };
  auto col_angle = [&](const Ray& r, double side) { return angle(r, xp, side); };
  auto row_angle = [&](const Ray& r, double side) { return angle(r, yp, side); };
  auto ray = [&](double x, double y) {
    const auto r = unproject(m, Vec2d(x, y));
    if (!r) throw std::invalid_argument("an edge pixel of the input image cannot be unprojected");
    return *r;
  };
  // Every pixel along each side, so the extreme is found even where distortion bends the edge.
  for (int i = 0; i < m.height; ++i) {
    const double l = col_angle(ray(0, i), -1), r = col_angle(ray(w, i), 1);
    lim.left = min_fov ? std::max(lim.left, l) : std::min(lim.left, l);
    lim.right = min_fov ? std::min(lim.right, r) : std::max(lim.right, r);
  }
  for (int i = 0; i < m.width; ++i) {
    const double t = row_angle(ray(i, 0), -1), b = row_angle(ray(i, h), 1);
    lim.top = min_fov ? std::max(lim.top, t) : std::min(lim.top, t);
    lim.bottom = min_fov ? std::min(lim.bottom, b) : std::max(lim.bottom, b);
  }
}

Limits initial_limits(bool min_fov) {
  const double inf = std::numeric_limits<double>::infinity();
  return min_fov ? Limits{-inf, inf, -inf, inf} : Limits{inf, -inf, inf, -inf};
}

// cmod_cahv_create with the limit rays: column 0 and W-1 at the left and right limits, rows 0
// and H-1 at the top and bottom limits.
Cahv<double> create_cahv(const Vec3d& c, const OutputAxes& ax, Limits lim, const WarpOptions& o,
                         int width, int height) {
  const double bound = std::min(kPi / 2 - kMinPlaneAngle, o.lim_fov / 2);
  auto clamp = [&](double x) { return std::clamp(x, -bound, bound); };
  lim.left = clamp(lim.left);
  lim.right = clamp(lim.right);
  lim.top = clamp(lim.top);
  lim.bottom = clamp(lim.bottom);
  if (!(lim.right > lim.left) || !(lim.bottom > lim.top)) {
    throw std::invalid_argument("the input images leave no common field of view");
  }
  const double hs = (width - 1) / (std::tan(lim.right) - std::tan(lim.left));
  const double hc = -hs * std::tan(lim.left);
  const double vs = (height - 1) / (std::tan(lim.bottom) - std::tan(lim.top));
  const double vc = -vs * std::tan(lim.top);
  return Cahv<double>{c, ax.n, hs * ax.xp() + hc * ax.n, vs * ax.yp() + vc * ax.n};
}

}  // namespace

CameraModel linearize(const CameraModel& m, const WarpOptions& options) {
  Vec3d a, hdir, vdir;
  image_plane(m, a, hdir, vdir);
  OutputAxes ax{hdir, vdir, hdir.cross(vdir).normalized()};
  if (ax.n.dot(a) < 0) ax.n = -ax.n;
  Limits lim = initial_limits(options.min_fov);
  accumulate_limits(m, ax, options.min_fov, lim);
  CameraModel out;
  out.width = options.out_width > 0 ? options.out_width : m.width;
  out.height = options.out_height > 0 ? options.out_height : m.height;
  out.params = create_cahv(m.c(), ax, lim, options, out.width, out.height);
  return out;
}

std::pair<CameraModel, CameraModel> rectify(const CameraModel& left, const CameraModel& right,
                                            const WarpOptions& options) {
  Vec3d a1, h1, v1, a2, h2, v2;
  image_plane(left, a1, h1, v1);
  image_plane(right, a2, h2, v2);
  Vec3d baseline = right.c() - left.c();
  if (!(baseline.norm() > 1e-9)) throw std::invalid_argument("the two camera centres coincide");
  OutputAxes ax;
  ax.x = baseline.normalized();
  if (ax.x.dot(h1) < 0) ax.x = -ax.x;
  const Vec3d vmean = v1 + v2;
  ax.y = ax.x.cross(vmean.cross(ax.x));
  if (!(ax.y.norm() > 1e-9)) throw std::invalid_argument("the baseline is along the image columns");
  ax.y.normalize();
  ax.n = ax.x.cross(ax.y).normalized();
  if (ax.n.dot(a1) < 0) {
    ax.n = -ax.n;
    ax.y = -ax.y;
  }
  Limits lim = initial_limits(options.min_fov);
  accumulate_limits(left, ax, options.min_fov, lim);
  accumulate_limits(right, ax, options.min_fov, lim);
  const int w = options.out_width > 0 ? options.out_width : left.width;
  const int h = options.out_height > 0 ? options.out_height : left.height;
  const Cahv<double> common = create_cahv(left.c(), ax, lim, options, w, h);
  CameraModel l, r;
  l.width = r.width = w;
  l.height = r.height = h;
  l.params = common;
  Cahv<double> rc = common;
  rc.c = right.c();
  r.params = rc;
  return {l, r};
}

}  // namespace mastsim::camera
