#pragma once
// Internal to calib/: a board's pose as a Ceres parameter block (angle-axis w, translation t;
// rover_from_board · p = R(w) p + t) and the survey prior that holds it to its measured tapes.
// Shared by the camera fit (fit_models_with_boards) and the mast fit (fit_mast with boards).
#include <array>

#include "calib/ceres_util.hpp"
#include "geometry/rigid.hpp"
#include "geometry/rotation.hpp"

namespace mastsim::calib::detail {

using BoardPoseBlock = std::array<double, 6>;

// rover_from_board · pb with the pose block `pose`, for Jets too.
template <class T>
geometry::Vec3<T> board_point(const T* pose, const Eigen::Vector3d& pb) {
  const T pbt[3] = {T(pb[0]), T(pb[1]), T(pb[2])};
  T pr[3];
  ceres::AngleAxisRotatePoint(pose, pbt, pr);
  return geometry::Vec3<T>(pr[0] + pose[3], pr[1] + pose[4], pr[2] + pose[5]);
}

// A measured tape against the board's pose: (rover_from_board · tape_in_board − tape_in_rover) / σ.
struct TapeCost {
  Eigen::Vector3d tb, tr;
  double inv_sigma;
  template <class T>
  bool operator()(const T* pose, T* res) const {
    const geometry::Vec3<T> p = board_point(pose, tb);
    for (int i = 0; i < 3; ++i) res[i] = (p[i] - T(tr[i])) * T(inv_sigma);
    return true;
  }
  static ceres::CostFunction* Create(const Eigen::Vector3d& tape_in_board, const Eigen::Vector3d& tape_in_rover,
                                     double sigma_m) {
    return new ceres::AutoDiffCostFunction<TapeCost, 3, 6>(new TapeCost{tape_in_board, tape_in_rover, 1.0 / sigma_m});
  }
};

inline BoardPoseBlock pose_params(const geometry::Rigid3& t) {
  BoardPoseBlock x{};
  ceres::RotationMatrixToAngleAxis(ceres::ColumnMajorAdapter3x3(t.rotation.data()), x.data());
  for (int i = 0; i < 3; ++i) x[3 + static_cast<size_t>(i)] = t.translation[i];
  return x;
}

inline geometry::Rigid3 pose_of(const BoardPoseBlock& x) {
  geometry::Rigid3 t;
  ceres::AngleAxisToRotationMatrix(x.data(), ceres::ColumnMajorAdapter3x3(t.rotation.data()));
  t.translation = Eigen::Vector3d(x[3], x[4], x[5]);
  return t;
}

}  // namespace mastsim::calib::detail
