#include "camera/ray_table.hpp"

#include <cmath>
#include <limits>

namespace mastsim::camera {

RayTable::RayTable(const CameraModel& m, int pad) : model_(m), pad_(pad), centre_(m.c()) {
  nx_ = m.width + 2 * pad;
  ny_ = m.height + 2 * pad;
  const size_t n = static_cast<size_t>(nx_) * ny_;
  const bool non_central = m.kind() == ModelKind::cahvore;
  std::vector<Ray> rays(n);
  std::vector<char> ok(n, 0);
  const Vec3d a = m.a().normalized();
  double min_cos = 1;
  for (int j = 0; j < ny_; ++j) {
    for (int i = 0; i < nx_; ++i) {
      const size_t k = static_cast<size_t>(j) * nx_ + i;
      const auto r = unproject(m, Vec2d(i - pad, j - pad));
      if (!r) continue;
      rays[k] = *r;
      ok[k] = 1;
      min_cos = std::min(min_cos, r->direction.dot(a));
    }
  }
  const bool projective = min_cos > std::cos(75.0 * kPi / 180.0);
  dir_.assign(3 * n, std::numeric_limits<double>::quiet_NaN());
  if (non_central) origin_.assign(3 * n, 0.0);
  for (size_t k = 0; k < n; ++k) {
    if (!ok[k]) continue;
    const Vec3d d = projective ? Vec3d(rays[k].direction / rays[k].direction.dot(a))
                               : rays[k].direction;
    for (int c = 0; c < 3; ++c) {
      dir_[3 * k + c] = d[c];
      if (non_central) origin_[3 * k + c] = rays[k].origin[c];
    }
  }
}

RayTable::Error RayTable::measure_error(int stride) const {
  Error e;
  auto check = [&](double x, double y) {
    Ray t;
    const auto exact = unproject(model_, Vec2d(x, y));
    if (!exact || !lookup(x, y, t)) return;
    const double angle = std::atan2(t.direction.cross(exact->direction).norm(),
                                    t.direction.dot(exact->direction));
    e.max_direction_rad = std::max(e.max_direction_rad, angle);
    e.max_origin_m = std::max(e.max_origin_m, (t.origin - exact->origin).norm());
    for (const double range : {1.0, 1000.0}) {
      const auto q = project(model_, t.origin + range * t.direction);
      if (q) e.max_pixel = std::max(e.max_pixel, (*q - Vec2d(x, y)).norm());
    }
    ++e.samples;
  };
  for (int y = 0; y + 1 < model_.height; y += stride) {
    for (int x = 0; x + 1 < model_.width; x += stride) check(x + 0.5, y + 0.5);
  }
  const double w = model_.width - 0.5, h = model_.height - 0.5;
  for (const Vec2d& q : {Vec2d(-0.5, -0.5), Vec2d(w, -0.5), Vec2d(-0.5, h), Vec2d(w, h)}) {
    check(q.x(), q.y());
  }
  return e;
}

}  // namespace mastsim::camera
