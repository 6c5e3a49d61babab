#pragma once
// Rigid transforms named target_from_source: `rover_from_mast * p_in_mast` is `p_in_rover`.
// Compose right to left: site_from_cam = site_from_rover * rover_from_mast * ...
#include "geometry/rotation.hpp"

namespace mastsim::geometry {

struct Rigid3 {
  Mat3d rotation = Mat3d::Identity();
  Vec3d translation = Vec3d::Zero();

  static Rigid3 identity() { return {}; }
  static Rigid3 from_translation(const Vec3d& t) { return {Mat3d::Identity(), t}; }
  static Rigid3 from_rotation(const Mat3d& r) { return {r, Vec3d::Zero()}; }

  Vec3d operator*(const Vec3d& p) const { return rotation * p + translation; }
  Rigid3 operator*(const Rigid3& rhs) const {
    return {rotation * rhs.rotation, rotation * rhs.translation + translation};
  }
  Rigid3 inverse() const {
    const Mat3d rt = rotation.transpose();
    return {rt, -rt * translation};
  }
  // Rotates a direction (no translation).
  Vec3d rotate(const Vec3d& v) const { return rotation * v; }
};

}  // namespace mastsim::geometry
