#pragma once
// CAHVORE: CAHVOR generalised to fish-eye lenses and a moving entrance pupil (Gennery 2006), as
// cmod_cahvore.c. Type 1 perspective (linearity L = 1), 2 fish-eye (L = 0), 3 general (L = P).
// The ray at angle θ from O leaves C + s(θ)O with s(θ) = (θ/sinθ - 1)(ε0 + ε1θ² + ε2θ⁴), so the
// model is non-central when E ≠ 0.
//
// project(): θ solves ζ sinθ - λ cosθ - (θ - sinθ)(ε0 + ε1θ² + ε2θ⁴) = 0 by JPL's Newton loop in
// double precision (start atan2(λ, ζ), stop |Δθ| < 1e-8, at most 100 iterations); one more Newton
// step in the scalar type T then carries exact derivatives (implicit function theorem) through
// Ceres Jets. No value when Newton fails, when θ·|L| >= π/2 - 1e-15 (cmod's bound), when the
// distorted point is not in front of the image plane, or, for perspective linearity (L >= 1),
// when the point is behind the camera (d·A <= 0).
#include <optional>

#include "camera/cahvor.hpp"

namespace mastsim::camera {

template <class T>
struct Cahvore {
  static constexpr int kNumParams = 21;  // C, A, H, V, O, R, E
  Vec3<T> c, a, h, v, o, r, e;
  int type = 1;          // 1 perspective, 2 fish-eye, 3 general
  double parameter = 0;  // P, used by type 3 only

  // The linearity L used in the math.
  double linearity() const { return type == 1 ? 1.0 : type == 2 ? 0.0 : parameter; }

  template <class U>
  Cahvore<U> cast() const {
    return {c.template cast<U>(), a.template cast<U>(), h.template cast<U>(),
            v.template cast<U>(), o.template cast<U>(), r.template cast<U>(),
            e.template cast<U>(), type, parameter};
  }
  void to_params(T* p) const {
    for (int i = 0; i < 3; ++i) {
      p[i] = c[i];
      p[3 + i] = a[i];
      p[6 + i] = h[i];
      p[9 + i] = v[i];
      p[12 + i] = o[i];
      p[15 + i] = r[i];
      p[18 + i] = e[i];
    }
  }
  static Cahvore from_params(const T* p, int type, double parameter) {
    Cahvore m;
    for (int i = 0; i < 3; ++i) {
      m.c[i] = p[i];
      m.a[i] = p[3 + i];
      m.h[i] = p[6 + i];
      m.v[i] = p[9 + i];
      m.o[i] = p[12 + i];
      m.r[i] = p[15 + i];
      m.e[i] = p[18 + i];
    }
    m.type = type;
    m.parameter = parameter;
    return m;
  }
};

namespace detail {

// χ(θ): tan(Lθ)/L, sin(Lθ)/L or θ; and dχ/dθ.
template <class T>
T cahvore_chi(const T& theta, double L) {
  using std::sin;
  using std::tan;
  if (L > kEpsilon) return tan(L * theta) / L;
  if (L < -kEpsilon) return sin(L * theta) / L;
  return theta;
}
template <class T>
T cahvore_dchi(const T& theta, double L) {
  using std::cos;
  if (L > kEpsilon) {
    const T c = cos(L * theta);
    return T(1) / (c * c);
  }
  if (L < -kEpsilon) return cos(L * theta);
  return T(1);
}

// θ for a distorted tangent χ': Newton on (1+ρ0)χ + ρ1χ³ + ρ2χ⁵ = χ', then θ(χ). The unprojection
// depends on the pixel only through χ'. No value when Newton fails or θ(χ) is undefined.
std::optional<double> cahvore_theta_from_chi(double chip, const Vec3d& r, double L);

// Newton on f(θ) in double precision, JPL's iteration, from the pupil-free angle atan2(λ, ζ).
// It stops once a step is below kCahvoreProjectStep: Newton's error after such a step is of the
// order of its square (1e-12), and project's own Newton step in T from this root then gives the
// root to double precision. (JPL stops at 1e-8 and takes no further step; one more sine and
// cosine per point, for the same root.) No value when it does not converge.
inline constexpr double kCahvoreProjectStep = 1e-6;
std::optional<double> cahvore_solve_theta(double zeta, double lambda, const Vec3d& e);

}  // namespace detail

template <class T>
std::optional<Vec2<T>> project(const Cahvore<T>& m, const Vec3<T>& p,
                               Eigen::Matrix<T, 2, 3>* dq_dp = nullptr,
                               Eigen::Matrix<T, 2, 21>* dq_dparams = nullptr) {
  using std::cos;
  using std::sin;
  using std::sqrt;
  const double L = m.linearity();
  const Vec3<T> d = p - m.c;
  const T zeta = d.dot(m.o);
  const Vec3<T> l3 = d - zeta * m.o;
  const T lam2 = l3.squaredNorm();
  const T lam = value_of(lam2) > 0 ? T(sqrt(lam2)) : T(0);
  if (L >= 1 - kEpsilon && !(value_of(d.dot(m.a)) > kEpsilon * value_of(sqrt(d.squaredNorm())))) {
    return std::nullopt;
  }

  const std::optional<double> theta0 =
      detail::cahvore_solve_theta(value_of(zeta), value_of(lam), value_of(m.e));
  if (!theta0) return std::nullopt;
  // θ = π (straight back along O) has no defined image direction.
  if (*theta0 * std::abs(L) >= kPi / 2 - kEpsilon || *theta0 >= kPi - 1e-8 || *theta0 < 0) {
    return std::nullopt;
  }

  const bool want = dq_dp || dq_dparams;
  Vec3<T> rp;
  // Derivatives of rp with respect to d, O, R and E (filled only when Jacobians are wanted).
  Mat3<T> rp_d, rp_o, rp_r, rp_e;
  if (*theta0 < 1e-8) {
    rp = d;
    if (want) {
      rp_d.setIdentity();
      rp_o.setZero();
      rp_r.setZero();
      rp_e.setZero();
    }
  } else {
    // One Newton step in T from the converged double root: exact value, exact derivatives.
    const T t0(*theta0);
    const T s0 = sin(t0), c0 = cos(t0);
    const T t2 = t0 * t0;
    const T epoly = m.e[0] + (m.e[1] + m.e[2] * t2) * t2;
    const T depoly = (T(2) * m.e[1] + T(4) * m.e[2] * t2) * t0;
    const T f = zeta * s0 - lam * c0 - (t0 - s0) * epoly;
    const T upsilon = zeta * c0 + lam * s0 - (T(1) - c0) * epoly - (t0 - s0) * depoly;
    const T theta = std::abs(value_of(upsilon)) > kEpsilon ? T(t0 - f / upsilon) : t0;

    const T chi = detail::cahvore_chi(theta, L);
    const T chi2 = chi * chi;
    const T zetap = lam / chi;
    const T mu = m.r[0] + (m.r[1] + m.r[2] * chi2) * chi2;
    rp = zetap * m.o + (T(1) + mu) * l3;

    if (want) {
      const Mat3<T> eye = Mat3<T>::Identity();
      const T st = sin(theta), ct = cos(theta);
      const Eigen::Matrix<T, 1, 3> u = (l3 / lam).transpose();
      const Eigen::Matrix<T, 1, 3> dlam_dd = u;
      const Eigen::Matrix<T, 1, 3> dlam_do = -zeta * u;
      const Mat3<T> dl3_dd = eye - m.o * m.o.transpose();
      const Mat3<T> dl3_do = -(m.o * d.transpose() + zeta * eye);
      const Eigen::Matrix<T, 1, 3> dth_dd = -(st * m.o.transpose() - ct * u) / upsilon;
      const Eigen::Matrix<T, 1, 3> dth_do = -(st * d.transpose() + ct * zeta * u) / upsilon;
      const T tt = theta * theta;
      const Eigen::Matrix<T, 1, 3> dth_de =
          (theta - st) / upsilon * Eigen::Matrix<T, 1, 3>(T(1), tt, tt * tt);
      const T dchi = detail::cahvore_dchi(theta, L);
      const T dzetap_dchi = -lam / chi2;
      const T dmu_dchi = (T(2) * m.r[1] + T(4) * m.r[2] * chi2) * chi;
      const Eigen::Matrix<T, 1, 3> dzp_dd = dlam_dd / chi + dzetap_dchi * dchi * dth_dd;
      const Eigen::Matrix<T, 1, 3> dzp_do = dlam_do / chi + dzetap_dchi * dchi * dth_do;
      const Eigen::Matrix<T, 1, 3> dzp_de = dzetap_dchi * dchi * dth_de;
      const Eigen::Matrix<T, 1, 3> dmu_dd = dmu_dchi * dchi * dth_dd;
      const Eigen::Matrix<T, 1, 3> dmu_do = dmu_dchi * dchi * dth_do;
      const Eigen::Matrix<T, 1, 3> dmu_de = dmu_dchi * dchi * dth_de;
      rp_d = m.o * dzp_dd + l3 * dmu_dd + (T(1) + mu) * dl3_dd;
      rp_o = m.o * dzp_do + zetap * eye + l3 * dmu_do + (T(1) + mu) * dl3_do;
      rp_r << l3, chi2 * l3, chi2 * chi2 * l3;
      rp_e = m.o * dzp_de + l3 * dmu_de;
    }
  }

  Vec2<T> q;
  Eigen::Matrix<T, 2, 3> q_rp, q_a, q_h, q_v;
  if (!detail::cahv_image(m.a, m.h, m.v, rp, q, want ? &q_rp : nullptr,
                          dq_dparams ? &q_a : nullptr, dq_dparams ? &q_h : nullptr,
                          dq_dparams ? &q_v : nullptr)) {
    return std::nullopt;
  }
  if (!want) return q;
  const Eigen::Matrix<T, 2, 3> dq_dd = q_rp * rp_d;
  if (dq_dp) *dq_dp = dq_dd;
  if (dq_dparams) *dq_dparams << -dq_dd, q_a, q_h, q_v, q_rp * rp_o, q_rp * rp_r, q_rp * rp_e;
  return q;
}

// cmod_cahvore_2d_to_3d_general: Newton on (1+ρ0)χ + ρ1χ³ + ρ2χ⁵ = χ' (stop |Δχ| < 1e-8, at most
// 100 iterations), θ = θ(χ), origin C + s(θ)O. No value when Newton fails or θ(χ) is undefined.
std::optional<Ray> unproject(const Cahvore<double>& m, const Vec2d& q);

// s(θ) = (θ/sinθ - 1)(ε0 + ε1θ² + ε2θ⁴), the pupil shift along O (series near θ = 0).
double cahvore_pupil_shift(double theta, const Vec3d& e);

}  // namespace mastsim::camera
