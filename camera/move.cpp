#include "camera/move.hpp"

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

}  // namespace mastsim::camera
