#include "pointing/pointing.hpp"

#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>

namespace mastsim::pointing {
namespace {

constexpr double kTwoPi = 6.283185307179586476925286766559;

// The 2π-equivalent of `angle` within [lo, hi] nearest to `ref`; when none lies within the
// limits, the equivalent nearest to `ref`. `inside` tells which case it was.
double wrap_joint(double angle, double ref, double lo, double hi, bool& inside) {
  // The equivalent nearest ref.
  const double k0 = std::round((ref - angle) / kTwoPi);
  double best = angle + k0 * kTwoPi;
  inside = false;
  double best_dist = std::numeric_limits<double>::infinity();
  for (int dk = -2; dk <= 2; ++dk) {
    const double a = angle + (k0 + dk) * kTwoPi;
    if (a < lo || a > hi) continue;
    const double d = std::abs(a - ref);
    if (d < best_dist) {
      best_dist = d;
      best = a;
      inside = true;
    }
  }
  return best;
}

std::string fmt(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.4g", x);
  return buf;
}

std::string limits_text(const rover::PanTiltModel& l) {
  return "pan " + fmt(l.pan.min_rad) + ".." + fmt(l.pan.max_rad) + ", tilt " + fmt(l.tilt.min_rad) + ".." +
         fmt(l.tilt.max_rad) + " rad";
}

Result fail(Result r, Failure f, std::string reason) {
  r.failure = f;
  r.reason = std::move(reason);
  r.chosen.reset();
  return r;
}

}  // namespace

std::string failure_name(Failure f) {
  switch (f) {
    case Failure::none: return "none";
    case Failure::no_aim_ray: return "no_aim_ray";
    case Failure::on_pan_axis: return "on_pan_axis";
    case Failure::too_close: return "too_close";
    case Failure::behind: return "behind";
    case Failure::out_of_tilt_reach: return "out_of_tilt_reach";
    case Failure::degenerate: return "degenerate";
    case Failure::off_aim_pixel: return "off_aim_pixel";
    case Failure::out_of_limits: return "out_of_limits";
  }
  return "?";
}

std::optional<AimRay> aim_ray(const camera::CameraModel& model, const Vec2d& pixel) {
  if (!std::isfinite(pixel.x()) || !std::isfinite(pixel.y())) return std::nullopt;
  const std::optional<camera::Ray> ray = camera::unproject(model, pixel);
  if (!ray) return std::nullopt;
  AimRay a;
  a.pixel = pixel;
  a.origin = ray->origin;
  a.direction = ray->direction.normalized();
  return a;
}

std::optional<Vec2d> image_at(const rover::MastParams& mast, const camera::CameraModel& model,
                              const Vec3d& target_in_rover, double pan, double tilt) {
  const Vec3d in_masthead = mast.rover_from_masthead(pan, tilt).inverse() * target_in_rover;
  return camera::project(model, in_masthead);
}

Result solve(const rover::MastParams& mast, const camera::CameraModel& model, const AimRay& aim,
             const Vec3d& target_in_rover, const rover::PanTiltModel& limits, const Joints& current) {
  Result r;
  const Vec3d x = mast.rover_from_mast().inverse() * target_in_rover;  // eq. 11: the target in the mast frame
  const Vec3d& o = aim.origin;
  const Vec3d& d = aim.direction;
  const double rho = std::hypot(x.x(), x.y());  // distance from the pan axis
  if (!(rho > 1e-9 * std::max(1.0, x.norm())))
    return fail(r, Failure::on_pan_axis,
                "the target lies on the pan axis (" + fmt(rho) + " m from it): no pan angle points at it");

  // 1. |o + λd|² = |X|²:  λ² + 2Cλ + D = 0 with C = o·d, D = |o|² - |X|².
  const double c_lin = o.dot(d);
  const double d_const = o.squaredNorm() - x.squaredNorm();
  const double disc = c_lin * c_lin - d_const;
  if (disc < 0)
    return fail(r, Failure::too_close,
                "the target is " + fmt(x.norm()) + " m from the pan/tilt centre, closer than the aim ray ever comes (" +
                    fmt(std::sqrt(std::max(0.0, o.squaredNorm() - c_lin * c_lin))) + " m)");
  // Roots without cancellation: q = -(C + sign(C)·√disc), λ = q and D/q.
  const double sq = std::sqrt(disc);
  const double q = -(c_lin + std::copysign(sq, c_lin));
  std::array<double, 2> lambdas{q, q != 0 ? d_const / q : 0.0};
  if (lambdas[1] > lambdas[0]) std::swap(lambdas[0], lambdas[1]);
  const int n_lambda = disc == 0 ? 1 : 2;

  bool any_front = false, any_reach = false, any_degenerate = false;
  for (int i = 0; i < n_lambda; ++i) {
    const double lambda = lambdas[static_cast<size_t>(i)];
    if (lambda > 0) any_front = true;
    const Vec3d y = o + lambda * d;
    // 2. (Ry(t) y)_z = -sin t · y_x + cos t · y_z = X_z:  a cos t + b sin t = c.
    const double a = y.z(), b = -y.x(), c = x.z();
    const double rr = std::hypot(a, b);
    if (!(rr > 1e-12 * std::max(1.0, y.norm()))) {
      any_degenerate = true;
      continue;
    }
    if (std::abs(c) > rr) continue;
    if (lambda > 0) any_reach = true;
    // cos(t - φ) = c / rr with φ = atan2(b, a):  t = φ ± atan2(√(rr² - c²), c).
    const double phi = std::atan2(b, a);
    const double s = std::sqrt(std::max(0.0, (rr - c) * (rr + c)));
    const double half = std::atan2(s, c);
    const int n_tilt = s == 0 ? 1 : 2;
    for (int j = 0; j < n_tilt; ++j) {
      const double t = phi + (j == 0 ? half : -half);
      const double ct = std::cos(t), st = std::sin(t);
      // 3. W = Ry(t) y; pan turns W's azimuth onto X's.
      const double wx = ct * y.x() + st * y.z(), wy = y.y();
      const double p = std::atan2(x.y(), x.x()) - std::atan2(wy, wx);
      Solution sol;
      bool pan_in = false, tilt_in = false;
      sol.pan = wrap_joint(p - mast.pan_offset, current.pan, limits.pan.min_rad, limits.pan.max_rad, pan_in);
      sol.tilt = wrap_joint(t - mast.tilt_offset, current.tilt, limits.tilt.min_rad, limits.tilt.max_rad, tilt_in);
      sol.range_m = lambda;
      sol.in_front = lambda > 0;
      sol.in_limits = pan_in && tilt_in;
      const std::optional<Vec2d> img = image_at(mast, model, target_in_rover, sol.pan, sol.tilt);
      sol.projects = img.has_value();
      sol.residual_px = img ? (*img - aim.pixel).norm() : std::numeric_limits<double>::infinity();
      r.solutions.push_back(sol);
    }
  }

  // The choice: exact and within limits, nearest the current joints.
  double best = std::numeric_limits<double>::infinity();
  for (size_t k = 0; k < r.solutions.size(); ++k) {
    const Solution& s = r.solutions[k];
    if (!s.exact() || !s.in_limits) continue;
    const double dist = std::hypot(s.pan - current.pan, s.tilt - current.tilt);
    if (dist < best) {
      best = dist;
      r.chosen = k;
    }
  }
  if (r.chosen) return r;

  if (!any_front)
    return fail(r, Failure::behind, "the target would be behind the camera at every pan and tilt");
  if (r.solutions.empty() || !any_reach) {
    if (any_degenerate)
      return fail(r, Failure::degenerate, "the aim ray is parallel to the tilt axis: tilt cannot move it onto the target");
    return fail(r, Failure::out_of_tilt_reach,
                "no tilt brings the aim ray to the target's height (" + fmt(x.z()) + " m along the pan axis)");
  }
  std::string needed;
  double best_residual = std::numeric_limits<double>::infinity();
  for (const Solution& s : r.solutions) {
    if (s.exact()) needed += std::string(needed.empty() ? "" : " or ") + "(pan " + fmt(s.pan) + ", tilt " + fmt(s.tilt) + ")";
    if (s.in_front) best_residual = std::min(best_residual, s.residual_px);
  }
  if (needed.empty()) {
    std::string why = std::isfinite(best_residual) ? "the nearest lands " + fmt(best_residual) + " px away"
                                                   : "the target has no image at any of them";
    return fail(r, Failure::off_aim_pixel,
                "no solution puts the target on the aim pixel (" + why + ")");
  }
  return fail(r, Failure::out_of_limits,
              "the target needs " + needed + " rad, outside the joint limits (" + limits_text(limits) + ")");
}

Result solve(const rover::MastParams& mast, const camera::CameraModel& model, const Vec2d& aim_pixel,
             const Vec3d& target_in_rover, const rover::PanTiltModel& limits, const Joints& current) {
  const std::optional<AimRay> aim = aim_ray(model, aim_pixel);
  if (!aim) {
    Result r;
    return fail(r, Failure::no_aim_ray,
                "the camera model has no ray for the aim pixel (" + fmt(aim_pixel.x()) + ", " + fmt(aim_pixel.y()) + ")");
  }
  return solve(mast, model, *aim, target_in_rover, limits, current);
}

Result solve(const rover::Rig& rig, const std::string& camera, const Vec3d& target_in_rover,
             const std::optional<Vec2d>& aim_pixel, const rover::PanTiltModel& limits, const Joints& current) {
  const rover::RigCamera& cam = rig.camera(camera);
  if (cam.mount != rover::Mount::masthead)
    throw std::invalid_argument("camera '" + camera + "' is on the body, not the masthead: the mast cannot point it");
  if (!target_in_rover.allFinite()) throw std::invalid_argument("the target is not a finite point");
  if (!std::isfinite(current.pan) || !std::isfinite(current.tilt))
    throw std::invalid_argument("the current joints are not finite");
  Vec2d aim;
  if (aim_pixel) {
    aim = *aim_pixel;
    if (!aim.allFinite()) throw std::invalid_argument("the aim pixel is not finite");
  } else {
    if (!cam.model.has_size())
      throw std::invalid_argument("camera '" + camera + "' has no image size: give the aim pixel");
    aim = cam.model.image_centre();
  }
  return solve(rig.mast, cam.model, aim, target_in_rover, limits, current);
}

BacklashAwareResult solve_with_backlash(const rover::Rig& rig, const std::string& camera, const Vec3d& target_in_rover,
                                        const std::optional<Vec2d>& aim_pixel, const rover::PanTiltModel& limits,
                                        const Joints& current, int current_approach) {
  if (current_approach != 1 && current_approach != -1) throw std::invalid_argument("the current pan approach must be +1 or -1");
  const double b = rig.mechanics.pan_backlash;
  const auto side = [&](const Result& r) { return rover::approach_after(current_approach, current.pan, r.best().pan); };
  if (b == 0) {
    BacklashAwareResult out{solve(rig, camera, target_in_rover, aim_pixel, limits, current), current_approach, true};
    if (out.result.ok()) out.approach = side(out.result);
    return out;
  }
  std::optional<BacklashAwareResult> first;
  for (const int s : {current_approach, -current_approach}) {
    rover::Rig r = rig;
    r.mast.pan_offset -= s * b / 2;
    BacklashAwareResult out{solve(r, camera, target_in_rover, aim_pixel, limits, current), s, false};
    // Reported joints are the commands: the solve with this side's offset already removed it.
    out.consistent = out.result.ok() && side(out.result) == s;
    if (out.consistent) return out;
    if (!first) first = std::move(out);
  }
  return *first;
}

}  // namespace mastsim::pointing
