#include "render/truth.hpp"

#include <cmath>
#include <limits>

namespace mastsim::render {

double sight_margin(const scenes::Feature& f) { return f.kind == "prism" ? kPrismRadius + 1e-3 : 0.0; }

bool occluded(const World& world, const geometry::Vec3d& from, const geometry::Vec3d& to, double stop_short_m) {
  const geometry::Vec3d o = from - world.origin();
  const geometry::Vec3d d = to - from;
  const double dist = d.norm();
  if (!(dist > 0)) return false;
  const geometry::Vec3d u = d / dist;
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  RTCRay ray;
  ray.org_x = static_cast<float>(o.x());
  ray.org_y = static_cast<float>(o.y());
  ray.org_z = static_cast<float>(o.z());
  ray.dir_x = static_cast<float>(u.x());
  ray.dir_y = static_cast<float>(u.y());
  ray.dir_z = static_cast<float>(u.z());
  ray.tnear = 0;
  ray.tfar = static_cast<float>(dist - std::max(1e-3, 1e-4 * dist) - stop_short_m);
  ray.time = 0;
  ray.mask = 0xffffffffu;
  ray.id = 0;
  ray.flags = 0;
  rtcOccluded1(world.handle(), &ctx, &ray);
  return ray.tfar < 0;  // Embree sets tfar = -inf on a hit
}

std::vector<FeatureTruth> feature_truth(const World& world, const camera::CameraModel& model,
                                        const std::vector<scenes::Feature>& features) {
  std::vector<FeatureTruth> out;
  out.reserve(features.size());
  for (const scenes::Feature& f : features) {
    FeatureTruth t;
    t.feature = f;
    const auto q = camera::project(model, f.xyz);
    if (q) {
      t.projects = true;
      t.uv = *q;
      t.in_frame = q->x() >= -0.5 && q->x() <= model.width - 0.5 && q->y() >= -0.5 && q->y() <= model.height - 0.5;
      if (t.in_frame) {
        const auto ray = camera::unproject(model, *q);
        const geometry::Vec3d eye = ray ? ray->origin : model.c();
        const bool facing = f.normal.isZero() || f.normal.dot(eye - f.xyz) > 0;
        t.visible = facing && !occluded(world, eye, f.xyz, sight_margin(f));
      }
    }
    out.push_back(std::move(t));
  }
  return out;
}

}  // namespace mastsim::render
