#include "camera/ray_table.hpp"

#include <array>
#include <limits>

#include "camera/internal.hpp"

namespace mastsim::camera {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// P, Q, S at τ (see the header): CAHVOR from its Newton root u(τ), CAHVORE from θ(χ' = √τ). NaN
// where the model has no ray.
std::array<double, 3> channels(const CameraModel& m, const Vec3d& o, const Vec3d& r, double tau) {
  const double oo = o.squaredNorm();
  if (m.kind() == ModelKind::cahvor) {
    const auto u = detail::cahvor_solve_u(tau, r);
    if (!u) return {kNaN, kNaN, kNaN};
    // The exact direction is ωO + uλ = ω(O + u·λ/ω), and λ·O/ω = 1 - |O|², |λ/ω|² = τ.
    const double d = oo + 2 * *u * (1 - oo) + *u * *u * tau;
    if (!(d > 0)) return {kNaN, kNaN, kNaN};
    const double g = 1 / std::sqrt(d);
    return {g, g * *u, 0};
  }
  const auto& p = std::get<Cahvore<double>>(m.params);
  // The exact direction is sinθ·λ/|λ| + cosθ·O = (sinθ/χ')·λ/ω + cosθ·O, with χ' = |λ|/ω.
  double sin_over_chip, cos_theta, shift;
  if (tau == 0) {
    // θ ≈ χ ≈ χ'/(1 + ρ0) near the axis, for every linearity.
    sin_over_chip = 1 / (1 + r[0]);
    cos_theta = 1;
    shift = 0;
  } else {
    const double chip = std::sqrt(tau);
    const auto theta = detail::cahvore_theta_from_chi(chip, r, p.linearity());
    if (!theta) return {kNaN, kNaN, kNaN};
    sin_over_chip = std::sin(*theta) / chip;
    cos_theta = std::cos(*theta);
    shift = cahvore_pupil_shift(*theta, p.e);
  }
  const double d = cos_theta * cos_theta * oo + 2 * sin_over_chip * cos_theta * (1 - oo) +
                   sin_over_chip * sin_over_chip * tau;
  if (!(d > 0)) return {kNaN, kNaN, kNaN};
  const double g = 1 / std::sqrt(d);
  return {g * cos_theta, g * sin_over_chip, shift};
}

// Coefficients of 1, f, f² of the quadratic through y0, y1, y2 at f = 0, 1/2, 1.
std::array<double, 3> quadratic_through(double y0, double y1, double y2) {
  return {y0, 4 * y1 - 3 * y0 - y2, 2 * (y0 + y2) - 4 * y1};
}

}  // namespace

RayTable::RayTable(const CameraModel& m, double pad, int intervals)
    : model_(m), kind_(m.kind()), c_(m.c()), intervals_(intervals) {
  const Vec3d &a = m.a(), &h = m.h(), &v = m.v();
  // (V - yA) × (H - xA) = V×H - x V×A - y A×H, flipped to point out of the camera.
  const double sign = v.cross(h).dot(a) < 0 ? -1.0 : 1.0;
  n0_ = sign * v.cross(h);
  n1_ = sign * v.cross(a);
  n2_ = sign * a.cross(h);
  if (m.decentering.active()) {
    const InternalParams in = internal_params(a, h, v);
    lens_ = true;
    hc_ = in.hc;
    hs_ = in.hs;
    vc_ = in.vc;
    vs_ = in.vs;
    inv_hs_ = 1 / in.hs;
    inv_vs_ = 1 / in.vs;
  }
  if (kind_ == ModelKind::cahv) return;
  o_ = kind_ == ModelKind::cahvor ? std::get<Cahvor<double>>(m.params).o
                                  : std::get<Cahvore<double>>(m.params).o;
  o_unit_ = o_.normalized();
  w0_ = n0_.dot(o_);
  w1_ = n1_.dot(o_);
  w2_ = n2_.dot(o_);
  l0_ = n0_ - w0_ * o_;
  l1_ = n1_ - w1_ * o_;
  l2_ = n2_ - w2_ * o_;

  // The largest τ over the padded image lies on its boundary (τ grows with the distance from
  // where O pierces the image plane): sample the boundary densely.
  auto tau_at = [&](double x, double y) {
    const Vec3d w = n0_ - x * n1_ - y * n2_;
    const double omega = w.dot(o_);
    return omega > 0 ? (w - omega * o_).squaredNorm() / (omega * omega) : 0.0;  // ω <= 0: no ray
  };
  const double x0 = -0.5 - pad, x1 = m.width - 0.5 + pad, y0 = -0.5 - pad, y1 = m.height - 0.5 + pad;
  double t_max = 0;
  const int steps = 256;
  for (int i = 0; i <= steps; ++i) {
    const double fx = x0 + (x1 - x0) * i / steps, fy = y0 + (y1 - y0) * i / steps;
    for (const double t : {tau_at(fx, y0), tau_at(fx, y1), tau_at(x0, fy), tau_at(x1, fy)}) {
      if (std::isfinite(t)) t_max = std::max(t_max, t);
    }
  }
  const double span = 1.02 * t_max + 1e-12;
  const double step = span / intervals_;
  inv_step_ = intervals_ / span;
  s_axis_ = 1e-16 * inv_step_;

  // Exact values at 2·intervals + 1 equally spaced points; the table ends before the first
  // interval with a point where the model has no ray.
  const int channels_used = kind_ == ModelKind::cahvor ? 2 : 3;
  const int stride = kind_ == ModelKind::cahvor ? kCahvorStride : kCahvoreStride;
  const Vec3d r = kind_ == ModelKind::cahvor ? std::get<Cahvor<double>>(m.params).r
                                             : std::get<Cahvore<double>>(m.params).r;
  auto finite = [](const std::array<double, 3>& y) {
    return std::isfinite(y[0]) && std::isfinite(y[1]) && std::isfinite(y[2]);
  };
  coeffs_.assign(static_cast<size_t>(intervals_ + 1) * stride, 0.0);
  std::array<double, 3> prev = channels(m, o_, r, 0);
  int usable = 0;
  for (int i = 0; i < intervals_ && finite(prev); ++i) {
    const std::array<double, 3> mid = channels(m, o_, r, (i + 0.5) * step);
    const std::array<double, 3> next = channels(m, o_, r, (i + 1.0) * step);
    if (!finite(mid) || !finite(next)) break;
    double* c = &coeffs_[static_cast<size_t>(i) * stride];
    for (int ch = 0; ch < channels_used; ++ch) {
      const auto q = quadratic_through(prev[ch], mid[ch], next[ch]);
      for (int pw = 0; pw < 3; ++pw) c[ch < 2 ? 2 * pw + ch : 6 + pw] = q[pw];
    }
    prev = next;
    usable = i + 1;
  }
  if (usable == 0) {  // s_max stays -1: every ray is exact
    coeffs_.clear();
    return;
  }
  // The interval after the last: the last polynomial continued, p(1 + f), for s = s_max exactly.
  const double* last = &coeffs_[static_cast<size_t>(usable - 1) * stride];
  double* after = &coeffs_[static_cast<size_t>(usable) * stride];
  auto extend = [&](int k0, int k1, int k2) {
    after[k0] = last[k0] + last[k1] + last[k2];
    after[k1] = last[k1] + 2 * last[k2];
    after[k2] = last[k2];
  };
  extend(0, 2, 4);                 // P
  extend(1, 3, 5);                 // Q
  if (channels_used == 3) extend(6, 7, 8);  // S
  coeffs_.resize(static_cast<size_t>(usable + 1) * stride);
  s_max_ = usable;
}

bool RayTable::lookup_exact(double x, double y, Ray& out) const {
  const auto r = unproject(model_, Vec2d(x, y));
  if (!r) return false;
  out = *r;
  return true;
}

RayTable::Error RayTable::measure_error(int stride) const {
  Error e;
  // Camera-centred copy of the model: the images of both rays' points without the rounding of a
  // far C (flight models sit up to 3.4e6 m from their frame's origin).
  CameraModel centred = model_;
  std::visit([](auto& p) { p.c.setZero(); }, centred.params);
  auto check = [&](double x, double y) {
    Ray t;
    const auto exact = unproject(model_, Vec2d(x, y));
    if (!exact || !lookup(x, y, t)) return;
    const double angle = std::atan2(t.direction.cross(exact->direction).norm(),
                                    t.direction.dot(exact->direction));
    e.max_direction_rad = std::max(e.max_direction_rad, angle);
    e.max_origin_m = std::max(e.max_origin_m, (t.origin - exact->origin).norm());
    e.max_unit_error = std::max(e.max_unit_error, std::abs(t.direction.norm() - 1));
    for (const double range : {1.0, 1000.0}) {
      const auto qt = project(centred, Vec3d(t.origin - c_ + range * t.direction));
      const auto qe = project(centred, Vec3d(exact->origin - c_ + range * exact->direction));
      if (qt && qe) e.max_pixel = std::max(e.max_pixel, (*qt - *qe).norm());
    }
    ++e.samples;
  };
  for (int y = 0; y < model_.height; y += stride) {
    for (int x = 0; x < model_.width; x += stride) {
      check(x + 0.5, y + 0.5);
      check(x + 1.0 / 3, y - 1.0 / 3);
    }
  }
  const double w = model_.width - 0.5, h = model_.height - 0.5;
  for (const Vec2d& q : {Vec2d(-0.5, -0.5), Vec2d(w, -0.5), Vec2d(-0.5, h), Vec2d(w, h)}) {
    check(q.x(), q.y());
  }
  return e;
}

}  // namespace mastsim::camera
