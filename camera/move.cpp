#include "camera/move.hpp"

#include <cmath>
#include <stdexcept>

namespace mastsim::camera {

CameraModel move_model(const CameraModel& m, const geometry::Rigid3& new_from_old) {
  CameraModel out = m;
  const Mat3d& rot = new_from_old.rotation;
  std::visit(
      [&](auto& p) {
        p.c = new_from_old * p.c;
        p.a = rot * p.a;
        p.h = rot * p.h;
        p.v = rot * p.v;
        if constexpr (requires { p.o; }) p.o = rot * p.o;
      },
      out.params);
  if (out.covariance) {
    const int n = static_cast<int>(out.covariance->rows());
    Eigen::MatrixXd b = Eigen::MatrixXd::Identity(n, n);
    const int rotated_blocks = n == 12 ? 4 : 5;  // C, A, H, V and O; R and E are not vectors
    for (int i = 0; i < rotated_blocks; ++i) b.block<3, 3>(3 * i, 3 * i) = rot;
    out.covariance = (b * *out.covariance * b.transpose()).eval();
  }
  return out;
}

CameraModel subframe(const CameraModel& m, double x0, double y0, int width, int height) {
  if (width < 1 || height < 1) throw std::invalid_argument("subframe: size must be positive");
  if (!std::isfinite(x0) || !std::isfinite(y0)) throw std::invalid_argument("subframe: offset must be finite");
  CameraModel out = m;
  std::visit(
      [&](auto& p) {
        p.h -= x0 * p.a;
        p.v -= y0 * p.a;
      },
      out.params);
  out.width = width;
  out.height = height;
  out.covariance.reset();
  out.internal_covariance.reset();
  return out;
}

}  // namespace mastsim::camera
