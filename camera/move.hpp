#pragma once
// Moving a model to another frame (cmod_*_move): with x_new = M x_old + t, C moves and A, H, V, O
// rotate; R, E, the CAHVORE type and the image size are unchanged. The S covariance rotates with
// the block-diagonal (M, M, M, M, M, I[, I]).
#include "camera/camera_model.hpp"
#include "geometry/rigid.hpp"

namespace mastsim::camera {

CameraModel move_model(const CameraModel& m, const geometry::Rigid3& new_from_old);

}  // namespace mastsim::camera
