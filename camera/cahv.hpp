#pragma once
// CAHV: the linear (pinhole) JPL model, exactly as cmod_cahv.c defines it.
//   d = P - C,  x = (d·H)/(d·A),  y = (d·V)/(d·A)
// Unlike cmod (which projects points behind the camera mirrored), project() gives no value for
// a point with d·A <= 1e-15·|d|: such a point is not seen by the camera.
#include <optional>

#include "camera/scalar.hpp"

namespace mastsim::camera {

template <class T>
struct Cahv {
  static constexpr int kNumParams = 12;  // C, A, H, V
  Vec3<T> c, a, h, v;

  template <class U>
  Cahv<U> cast() const {
    return {c.template cast<U>(), a.template cast<U>(), h.template cast<U>(),
            v.template cast<U>()};
  }
  // Parameters in file order C, A, H, V.
  void to_params(T* p) const {
    for (int i = 0; i < 3; ++i) {
      p[i] = c[i];
      p[3 + i] = a[i];
      p[6 + i] = h[i];
      p[9 + i] = v[i];
    }
  }
  static Cahv from_params(const T* p) {
    Cahv m;
    for (int i = 0; i < 3; ++i) {
      m.c[i] = p[i];
      m.a[i] = p[3 + i];
      m.h[i] = p[6 + i];
      m.v[i] = p[9 + i];
    }
    return m;
  }
};

namespace detail {

// The CAHV image of a camera-relative vector `d` (shared by all three models): writes the pixel
// and, when asked, its derivatives with respect to d, A, H and V. False when d is not in front.
template <class T>
bool cahv_image(const Vec3<T>& a, const Vec3<T>& h, const Vec3<T>& v, const Vec3<T>& d,
                Vec2<T>& q, Eigen::Matrix<T, 2, 3>* dq_dd, Eigen::Matrix<T, 2, 3>* dq_da,
                Eigen::Matrix<T, 2, 3>* dq_dh, Eigen::Matrix<T, 2, 3>* dq_dv) {
  using std::sqrt;
  const T range = d.dot(a);
  if (!(value_of(range) > kEpsilon * value_of(sqrt(d.squaredNorm())))) return false;
  const T inv = T(1) / range;
  q[0] = d.dot(h) * inv;
  q[1] = d.dot(v) * inv;
  if (dq_dd) {
    dq_dd->row(0) = (h - q[0] * a).transpose() * inv;
    dq_dd->row(1) = (v - q[1] * a).transpose() * inv;
  }
  if (dq_da) {
    dq_da->row(0) = -q[0] * inv * d.transpose();
    dq_da->row(1) = -q[1] * inv * d.transpose();
  }
  if (dq_dh) {
    dq_dh->row(0) = d.transpose() * inv;
    dq_dh->row(1).setZero();
  }
  if (dq_dv) {
    dq_dv->row(0).setZero();
    dq_dv->row(1) = d.transpose() * inv;
  }
  return true;
}

}  // namespace detail

// Projects a point given in the model's frame. Jacobians (optional): dq_dp with respect to the
// point, dq_dparams with respect to (C, A, H, V).
template <class T>
std::optional<Vec2<T>> project(const Cahv<T>& m, const Vec3<T>& p,
                               Eigen::Matrix<T, 2, 3>* dq_dp = nullptr,
                               Eigen::Matrix<T, 2, 12>* dq_dparams = nullptr) {
  const Vec3<T> d = p - m.c;
  Vec2<T> q;
  Eigen::Matrix<T, 2, 3> dd, da, dh, dv;
  const bool want = dq_dp || dq_dparams;
  if (!detail::cahv_image(m.a, m.h, m.v, d, q, want ? &dd : nullptr,
                          dq_dparams ? &da : nullptr, dq_dparams ? &dh : nullptr,
                          dq_dparams ? &dv : nullptr)) {
    return std::nullopt;
  }
  if (dq_dp) *dq_dp = dd;
  if (dq_dparams) *dq_dparams << -dd, da, dh, dv;
  return q;
}

// The CAHV ray of pixel (x, y): unit(f × g) with f = V - yA, g = H - xA, sign-corrected to point
// out of the camera. No value when the pixel's planes are parallel (a degenerate model).
std::optional<Ray> unproject(const Cahv<double>& m, const Vec2d& q);

}  // namespace mastsim::camera
