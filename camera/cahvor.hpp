#pragma once
// CAHVOR: CAHV plus radial distortion about the axis O (Gennery 2001), as cmod_cahvor.c.
//   d = P - C, ω = d·O, λ = d - ωO, τ = λ·λ/ω², μ = ρ0 + ρ1τ + ρ2τ², d' = d + μλ,
//   then the CAHV image of d'.
// No value for points with d·A <= 0 (behind the camera), ω <= 0 (behind the distortion axis) or
// d'·A <= 0; cmod itself would project such points mirrored.
#include <optional>

#include "camera/cahv.hpp"

namespace mastsim::camera {

template <class T>
struct Cahvor {
  static constexpr int kNumParams = 18;  // C, A, H, V, O, R
  Vec3<T> c, a, h, v, o, r;

  template <class U>
  Cahvor<U> cast() const {
    return {c.template cast<U>(), a.template cast<U>(), h.template cast<U>(),
            v.template cast<U>(), o.template cast<U>(), r.template cast<U>()};
  }
  void to_params(T* p) const {
    for (int i = 0; i < 3; ++i) {
      p[i] = c[i];
      p[3 + i] = a[i];
      p[6 + i] = h[i];
      p[9 + i] = v[i];
      p[12 + i] = o[i];
      p[15 + i] = r[i];
    }
  }
  static Cahvor from_params(const T* p) {
    Cahvor m;
    for (int i = 0; i < 3; ++i) {
      m.c[i] = p[i];
      m.a[i] = p[3 + i];
      m.h[i] = p[6 + i];
      m.v[i] = p[9 + i];
      m.o[i] = p[12 + i];
      m.r[i] = p[15 + i];
    }
    return m;
  }
};

template <class T>
std::optional<Vec2<T>> project(const Cahvor<T>& m, const Vec3<T>& p,
                               Eigen::Matrix<T, 2, 3>* dq_dp = nullptr,
                               Eigen::Matrix<T, 2, 18>* dq_dparams = nullptr) {
  using std::sqrt;
  const Vec3<T> d = p - m.c;
  const T omega = d.dot(m.o);
  const double dist = value_of(sqrt(d.squaredNorm()));
  if (!(value_of(omega) > kEpsilon * dist) || !(value_of(d.dot(m.a)) > kEpsilon * dist)) {
    return std::nullopt;
  }
  const Vec3<T> lambda = d - omega * m.o;
  const T tau = lambda.squaredNorm() / (omega * omega);
  const T mu = m.r[0] + (m.r[1] + m.r[2] * tau) * tau;
  const Vec3<T> dp = d + mu * lambda;

  const bool want = dq_dp || dq_dparams;
  Vec2<T> q;
  Eigen::Matrix<T, 2, 3> q_dp, q_a, q_h, q_v;
  if (!detail::cahv_image(m.a, m.h, m.v, dp, q, want ? &q_dp : nullptr,
                          dq_dparams ? &q_a : nullptr, dq_dparams ? &q_h : nullptr,
                          dq_dparams ? &q_v : nullptr)) {
    return std::nullopt;
  }
  if (!want) return q;

  const Mat3<T> eye = Mat3<T>::Identity();
  const T dmu_dtau = m.r[1] + T(2) * m.r[2] * tau;
  // τ as a function of d and O: dτ/dd = 2λᵀ/ω² - (2τ/ω)Oᵀ, dτ/dO = -(2/ω)(λ + τd)ᵀ.
  const Eigen::Matrix<T, 1, 3> dtau_dd =
      T(2) * lambda.transpose() / (omega * omega) - (T(2) * tau / omega) * m.o.transpose();
  const Mat3<T> ddp_dd =
      eye + mu * (eye - m.o * m.o.transpose()) + dmu_dtau * lambda * dtau_dd;
  const Eigen::Matrix<T, 2, 3> dq_dd = q_dp * ddp_dd;
  if (dq_dp) *dq_dp = dq_dd;
  if (dq_dparams) {
    const Eigen::Matrix<T, 1, 3> dtau_do = -(T(2) / omega) * (lambda + tau * d).transpose();
    const Mat3<T> dlambda_do = -(m.o * d.transpose() + omega * eye);
    const Mat3<T> ddp_do = mu * dlambda_do + dmu_dtau * lambda * dtau_do;
    Mat3<T> ddp_dr;
    ddp_dr << lambda, tau * lambda, tau * tau * lambda;
    *dq_dparams << -dq_dd, q_a, q_h, q_v, q_dp * ddp_do, q_dp * ddp_dr;
  }
  return q;
}

namespace detail {
// The root u of ρ2τ²u⁵ + ρ1τu³ + (1+ρ0)u - 1 = 0 by JPL's Newton loop; it depends on the pixel only
// through τ. No value when Newton fails.
std::optional<double> cahvor_solve_u(double tau, const Vec3d& r);
}  // namespace detail

// cmod_cahvor_2d_to_3d: the CAHV ray, then Newton on k5u⁵ + k3u³ + k1u - 1 = 0 (CONV 1e-8,
// MAXITER 20). No value when Newton does not converge or the distortion is too negative.
std::optional<Ray> unproject(const Cahvor<double>& m, const Vec2d& q);

}  // namespace mastsim::camera
