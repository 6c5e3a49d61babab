// Unprojection for CAHV, CAHVOR and CAHVORE, and CAHVORE's θ solve, after JPL's cmod.
#include <cmath>

#include "camera/cahvore.hpp"

namespace mastsim::camera {
namespace {

// The sign-corrected, unit CAHV ray direction of pixel q.
std::optional<Vec3d> cahv_direction(const Vec3d& a, const Vec3d& h, const Vec3d& v,
                                    const Vec2d& q) {
  const Vec3d f = v - q.y() * a;
  const Vec3d g = h - q.x() * a;
  Vec3d u = f.cross(g);
  const double n = u.norm();
  if (!(n > 1e-300) || !std::isfinite(n)) return std::nullopt;
  u /= n;
  if (v.cross(h).dot(a) < 0) u = -u;
  return u;
}

}  // namespace

std::optional<Ray> unproject(const Cahv<double>& m, const Vec2d& q) {
  const auto u = cahv_direction(m.a, m.h, m.v, q);
  if (!u) return std::nullopt;
  return Ray{m.c, *u};
}

std::optional<Ray> unproject(const Cahvor<double>& m, const Vec2d& q) {
  const auto rr = cahv_direction(m.a, m.h, m.v, q);
  if (!rr) return std::nullopt;
  const double omega = rr->dot(m.o);
  if (!(omega > kEpsilon)) return std::nullopt;
  const Vec3d lambda = *rr - omega * m.o;
  const double tau = lambda.squaredNorm() / (omega * omega);
  const auto u = detail::cahvor_solve_u(tau, m.r);
  if (!u) return std::nullopt;
  Vec3d dir = *rr - (1 - *u) * lambda;
  const double n = dir.norm();
  if (!(n > 0)) return std::nullopt;
  return Ray{m.c, dir / n};
}

namespace detail {

std::optional<double> cahvor_solve_u(double tau, const Vec3d& r) {
  const double k1 = 1 + r[0];
  const double k3 = r[1] * tau;
  const double k5 = r[2] * tau * tau;
  double u = 1 - (r[0] + k3 + k5);
  for (int i = 0; i < kCahvorMaxIter; ++i) {
    const double u2 = u * u;
    const double poly = ((k5 * u2 + k3) * u2 + k1) * u - 1;
    const double deriv = (5 * k5 * u2 + 3 * k3) * u2 + k1;
    if (!(deriv > kEpsilon)) return std::nullopt;  // "Distortion is too negative"
    const double du = poly / deriv;
    u -= du;
    if (!std::isfinite(u)) return std::nullopt;
    if (std::abs(du) < kCahvorConv) return u;
  }
  return std::nullopt;  // "Too many iterations"
}

std::optional<double> cahvore_theta_from_chi(double chip, const Vec3d& r, double L) {
  const double k1 = 1 + r[0];
  double chi = chip;
  bool converged = false;
  for (int i = 0; i < kCahvoreMaxNewton; ++i) {
    const double c2 = chi * chi;
    const double poly = ((r[2] * c2 + r[1]) * c2 + k1) * chi - chip;
    const double deriv = (5 * r[2] * c2 + 3 * r[1]) * c2 + k1;
    if (!(std::abs(deriv) > kEpsilon)) return std::nullopt;
    const double dchi = poly / deriv;
    chi -= dchi;
    if (!std::isfinite(chi)) return std::nullopt;
    if (std::abs(dchi) < kCahvoreConv) {
      converged = true;
      break;
    }
  }
  if (!converged) return std::nullopt;
  double theta;
  if (L > kEpsilon) {
    theta = std::atan(L * chi) / L;
  } else if (L < -kEpsilon) {
    const double sl = L * chi;
    if (std::abs(sl) > 1) return std::nullopt;
    theta = std::asin(sl) / L;
  } else {
    theta = chi;
  }
  if (!(theta >= 0) || theta >= kPi) return std::nullopt;
  return theta;
}

std::optional<double> cahvore_solve_theta(double zeta, double lambda, const Vec3d& e) {
  double theta = std::atan2(lambda, zeta);
  if (e.isZero(0.0)) return theta;  // exact first guess: no pupil shift
  // The first step's sine and cosine are the pupil-free angle's own: λ/r and ζ/r, no trigonometry.
  const double r = std::sqrt(zeta * zeta + lambda * lambda);
  if (!(r > 0)) return std::nullopt;
  double s = lambda / r, c = zeta / r;
  for (int i = 0; i < kCahvoreMaxNewton; ++i) {
    const double t2 = theta * theta;
    const double ep = e[0] + (e[1] + e[2] * t2) * t2;
    const double dep = (2 * e[1] + 4 * e[2] * t2) * theta;
    const double f = zeta * s - lambda * c - (theta - s) * ep;
    const double upsilon = zeta * c + lambda * s - (1 - c) * ep - (theta - s) * dep;
    double dtheta = 0;
    if (std::abs(upsilon) > kEpsilon) dtheta = f / upsilon;
    theta -= dtheta;
    if (!std::isfinite(theta)) return std::nullopt;
    if (std::abs(dtheta) < kCahvoreProjectStep) return theta;
    s = std::sin(theta);
    c = std::cos(theta);
  }
  return std::nullopt;  // "too many iterations"
}

}  // namespace detail

double cahvore_pupil_shift(double theta, const Vec3d& e) {
  const double t2 = theta * theta;
  const double poly = e[0] + (e[1] + e[2] * t2) * t2;
  // θ/sinθ - 1 = θ²/6 + 7θ⁴/360 + 31θ⁶/15120 + ... ; the series avoids cancellation near 0.
  const double k = std::abs(theta) < 1e-3 ? t2 * (1.0 / 6 + t2 * (7.0 / 360 + t2 * 31.0 / 15120))
                                          : theta / std::sin(theta) - 1;
  return k * poly;
}

std::optional<Ray> unproject(const Cahvore<double>& m, const Vec2d& q) {
  const double L = m.linearity();
  const double denom = m.a.dot(m.v.cross(m.h));
  if (!(std::abs(denom) > kEpsilon)) return std::nullopt;
  const Vec3d rp = (m.v - q.y() * m.a).cross(m.h - q.x() * m.a) / denom;
  const double zetap = rp.dot(m.o);
  if (!(zetap > kEpsilon)) return std::nullopt;
  const Vec3d l3 = rp - zetap * m.o;
  const double lamp = l3.norm();
  const double chip = lamp / zetap;
  if (chip < 1e-8) return Ray{m.c, m.o.normalized()};

  const auto theta_opt = detail::cahvore_theta_from_chi(chip, m.r, L);
  if (!theta_opt) return std::nullopt;
  const double theta = *theta_opt;
  const Vec3d dir = std::sin(theta) * (l3 / lamp) + std::cos(theta) * m.o;
  return Ray{m.c + cahvore_pupil_shift(theta, m.e) * m.o, dir.normalized()};
}

}  // namespace mastsim::camera
