#include "camera/ray_table.hpp"

#include <algorithm>
#include <cmath>

namespace mastsim::camera {
namespace {

// d/dθ (θ/sinθ - 1), with its series near 0.
double pupil_factor_derivative(double theta) {
  if (std::abs(theta) < 1e-3) {
    const double t2 = theta * theta;
    return theta * (1.0 / 3 + t2 * (7.0 / 90 + t2 * 31.0 / 2520));
  }
  const double s = std::sin(theta);
  return (s - theta * std::cos(theta)) / (s * s);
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
  if (kind_ == ModelKind::cahv) return;

  Vec3d r;
  std::visit(
      [&](const auto& p) {
        if constexpr (requires { p.o; }) {
          o_ = p.o;
          r = p.r;
        }
        if constexpr (requires { p.e; }) linearity_ = p.linearity();
      },
      m.params);
  // The radial argument of a pixel: τ for CAHVOR, χ' for CAHVORE.
  auto argument = [&](double x, double y) {
    const Vec3d w = n0_ - x * n1_ - y * n2_;
    const double zeta = w.dot(o_);
    const double l2 = (w - zeta * o_).squaredNorm();
    return kind_ == ModelKind::cahvor ? l2 / (zeta * zeta) : std::sqrt(l2) / zeta;
  };
  // Its largest value over the padded image lies on the boundary (it grows with the distance from
  // where O pierces the image plane): sample the boundary densely.
  const double x0 = -0.5 - pad, x1 = m.width - 0.5 + pad, y0 = -0.5 - pad, y1 = m.height - 0.5 + pad;
  double t_max = 0;
  const int steps = 256;
  for (int i = 0; i <= steps; ++i) {
    const double fx = x0 + (x1 - x0) * i / steps, fy = y0 + (y1 - y0) * i / steps;
    for (const double t : {argument(fx, y0), argument(fx, y1), argument(x0, fy), argument(x1, fy)}) {
      if (t > 0 && std::isfinite(t)) t_max = std::max(t_max, t);  // t <= 0: behind O, no ray
    }
  }
  t_max_ = 1.02 * t_max + 1e-12;
  inv_step_ = intervals_ / t_max_;
  const double step = t_max_ / intervals_;
  channels_ = kind_ == ModelKind::cahvor ? 1 : 3;
  nodes_.assign(static_cast<size_t>(intervals_ + 1) * channels_ * 2,
                std::numeric_limits<double>::quiet_NaN());
  for (int i = 0; i <= intervals_; ++i) {
    const double t = i * step;
    double* node = &nodes_[static_cast<size_t>(i) * channels_ * 2];
    if (kind_ == ModelKind::cahvor) {
      const auto u = detail::cahvor_solve_u(t, r);
      if (!u) continue;
      // Implicit derivative of F(u, τ) = ρ2τ²u⁵ + ρ1τu³ + (1+ρ0)u - 1.
      const double u2 = *u * *u;
      const double dfdu = (5 * r[2] * t * t * u2 + 3 * r[1] * t) * u2 + 1 + r[0];
      const double dfdt = (2 * r[2] * t * u2 + r[1]) * u2 * *u;
      node[0] = *u;
      node[1] = step * (-dfdt / dfdu);
    } else {
      const auto& e = std::get<Cahvore<double>>(m.params).e;
      const auto theta = detail::cahvore_theta_from_chi(t, r, linearity_);
      if (!theta) continue;
      // χ from θ, then dθ/dχ' = (dθ/dχ)(dχ/dχ').
      const double chi = detail::cahvore_chi(*theta, linearity_);
      const double c2 = chi * chi;
      const double dchi_dchip = 1 / ((5 * r[2] * c2 + 3 * r[1]) * c2 + 1 + r[0]);
      const double L = linearity_;
      const double dth_dchi = L > kEpsilon    ? 1 / (1 + L * L * c2)
                              : L < -kEpsilon ? 1 / std::sqrt(1 - L * L * c2)
                                              : 1.0;
      const double dth = dth_dchi * dchi_dchip;
      const double st = std::sin(*theta), ct = std::cos(*theta);
      const double t2 = *theta * *theta;
      const double poly = e[0] + (e[1] + e[2] * t2) * t2;
      const double dpoly = (2 * e[1] + 4 * e[2] * t2) * *theta;
      const double k = cahvore_pupil_shift(*theta, Vec3d(1, 0, 0));  // θ/sinθ - 1
      node[0] = st;
      node[1] = step * ct * dth;
      node[2] = ct;
      node[3] = step * -st * dth;
      node[4] = k * poly;
      node[5] = step * (pupil_factor_derivative(*theta) * poly + k * dpoly) * dth;
    }
  }
}

// Cubic Hermite basis at argument t: the first node of the interval and the four weights.
inline const double* RayTable::basis(double t, double w[4]) const {
  const double s = t * inv_step_;
  int i = static_cast<int>(s);
  if (i >= intervals_) i = intervals_ - 1;
  const double u = s - i, u2 = u * u, u3 = u2 * u;
  w[0] = 2 * u3 - 3 * u2 + 1;
  w[1] = u3 - 2 * u2 + u;
  w[2] = 3 * u2 - 2 * u3;
  w[3] = u3 - u2;
  return &nodes_[static_cast<size_t>(i) * channels_ * 2];
}

template <bool kUnit>
bool RayTable::lookup_impl(double x, double y, Ray& out) const {
  const Vec3d w = n0_ - x * n1_ - y * n2_;
  switch (kind_) {
    case ModelKind::cahv: {
      const double n2 = w.squaredNorm();
      if (!(n2 > 0)) return false;
      out.origin = c_;
      out.direction = kUnit ? Vec3d(w * (1 / std::sqrt(n2))) : w;
      return true;
    }
    case ModelKind::cahvor: {
      const double omega = w.dot(o_);
      const Vec3d lambda = w - omega * o_;
      const double tau = lambda.squaredNorm() / (omega * omega);
      if (!(omega > 0) || !(tau <= t_max_)) break;
      double b[4];
      const double* p = basis(tau, b);
      const double u = b[0] * p[0] + b[1] * p[1] + b[2] * p[2] + b[3] * p[3];
      if (!std::isfinite(u)) break;
      const Vec3d d = w - (1 - u) * lambda;
      out.origin = c_;
      out.direction = kUnit ? Vec3d(d * (1 / std::sqrt(d.squaredNorm()))) : d;
      return true;
    }
    case ModelKind::cahvore: {
      const double zeta = w.dot(o_);
      const Vec3d l3 = w - zeta * o_;
      const double lam = l3.norm();
      const double chip = lam / zeta;
      if (!(zeta > 0) || !(chip <= t_max_)) break;
      if (chip < 1e-8) {
        out.origin = c_;
        out.direction = o_.normalized();
        return true;
      }
      double b[4];
      const double* p = basis(chip, b);
      const double* q = p + 6;  // the next node: channels sinθ, cosθ, s as (value, step·slope)
      const double st = b[0] * p[0] + b[1] * p[1] + b[2] * q[0] + b[3] * q[1];
      const double ct = b[0] * p[2] + b[1] * p[3] + b[2] * q[2] + b[3] * q[3];
      const double s = b[0] * p[4] + b[1] * p[5] + b[2] * q[4] + b[3] * q[5];
      if (!std::isfinite(st)) break;
      const Vec3d d = st * l3 + (ct * lam) * o_;  // λ' times the ray direction
      out.origin = c_ + s * o_;
      out.direction = kUnit ? Vec3d(d * (1 / std::sqrt(d.squaredNorm()))) : d;
      return true;
    }
  }
  // Outside the table: the exact (slow) path.
  const auto r = unproject(model_, Vec2d(x, y));
  if (!r) return false;
  out = *r;
  return true;
}

bool RayTable::lookup(double x, double y, Ray& out) const { return lookup_impl<true>(x, y, out); }

bool RayTable::lookup_unnormalized(double x, double y, Ray& out) const {
  return lookup_impl<false>(x, y, out);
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
