#pragma once
// Scalar-type plumbing so one templated model serves double and Ceres Jets without the camera
// layer depending on Ceres: a Jet is recognised by its value member `a`.
#include <type_traits>

#include "geometry/rotation.hpp"

namespace mastsim::camera {

using geometry::Mat3;
using geometry::Mat3d;
using geometry::Vec3;
using geometry::Vec3d;
template <class T>
using Vec2 = Eigen::Matrix<T, 2, 1>;
using Vec2d = Vec2<double>;

template <class T>
double value_of(const T& x) {
  if constexpr (std::is_arithmetic_v<T>) {
    return static_cast<double>(x);
  } else {
    return x.a;
  }
}

template <class T>
Vec3d value_of(const Vec3<T>& v) {
  return {value_of(v[0]), value_of(v[1]), value_of(v[2])};
}

// A ray leaving `origin` along the unit vector `direction`, in the model's frame.
struct Ray {
  Vec3d origin;
  Vec3d direction;
};

// JPL cmod numerical constants (cmod_cahvor.c, cmod_cahvore.c).
inline constexpr double kCahvorConv = 1e-8;       // CONV: Newton stop on |Δu|
inline constexpr int kCahvorMaxIter = 20;         // MAXITER
inline constexpr double kCahvoreConv = 1e-8;      // stop on |Δθ| and |Δχ|
inline constexpr int kCahvoreMaxNewton = 100;     // MAX_NEWTON
inline constexpr double kEpsilon = 1e-15;         // derivative / range floor used by cmod
inline constexpr double kPi = 3.14159265358979323846;

}  // namespace mastsim::camera
