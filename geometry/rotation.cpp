#include "geometry/rotation.hpp"

namespace mastsim::geometry {

bool rotation_from_quaternion_wxyz(double w, double x, double y, double z, Mat3d& out) {
  const double n = std::sqrt(w * w + x * x + y * y + z * z);
  if (!std::isfinite(n) || n < 1e-12) return false;
  w /= n;
  x /= n;
  y /= n;
  z /= n;
  out << w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y),  //
      2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x),     //
      2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z;
  return true;
}

Mat3d rotation_from_vector(const Vec3d& r) {
  const double angle = r.norm();
  if (angle < 1e-300) return Mat3d::Identity();
  return Eigen::AngleAxisd(angle, r / angle).toRotationMatrix();
}

}  // namespace mastsim::geometry
