#pragma once
// Elementary rotations and quaternions. All rotations are active (they rotate vectors) and
// right-handed: Rz(a) turns +x towards +y. In the rover frame (x forward, y right, z down)
// Rz(pan > 0) turns the view to the right and Ry(tilt < 0) tilts +x towards +z (down).
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>

namespace mastsim::geometry {

template <class T>
using Vec3 = Eigen::Matrix<T, 3, 1>;
template <class T>
using Mat3 = Eigen::Matrix<T, 3, 3>;
using Vec3d = Vec3<double>;
using Mat3d = Mat3<double>;

template <class T>
Mat3<T> rot_x(const T& a) {
  using std::cos;
  using std::sin;
  const T c = cos(a), s = sin(a);
  Mat3<T> m;
  m << T(1), T(0), T(0), T(0), c, -s, T(0), s, c;
  return m;
}

template <class T>
Mat3<T> rot_y(const T& a) {
  using std::cos;
  using std::sin;
  const T c = cos(a), s = sin(a);
  Mat3<T> m;
  m << c, T(0), s, T(0), T(1), T(0), -s, T(0), c;
  return m;
}

template <class T>
Mat3<T> rot_z(const T& a) {
  using std::cos;
  using std::sin;
  const T c = cos(a), s = sin(a);
  Mat3<T> m;
  m << c, -s, T(0), s, c, T(0), T(0), T(0), T(1);
  return m;
}

// Scalar-first quaternion (w, x, y, z) to its active rotation matrix, as JPL's rotq does
// (r00 = w²+x²-y²-z², r01 = 2(xy - wz), ...). The quaternion is normalised first; returns false
// (and leaves `out` untouched) when its norm is not finite or below 1e-12.
bool rotation_from_quaternion_wxyz(double w, double x, double y, double z, Mat3d& out);

// Rotation by the rotation vector `r` (axis r/|r|, angle |r|): Rodrigues' formula.
Mat3d rotation_from_vector(const Vec3d& r);

}  // namespace mastsim::geometry
