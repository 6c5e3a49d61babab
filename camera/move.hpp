#pragma once
// Moving a model to another frame (cmod_*_move): with x_new = M x_old + t, C moves and A, H, V, O
// rotate; R, E, the CAHVORE type and the image size are unchanged. The S covariance rotates with
// the block-diagonal (M, M, M, M, M, I[, I]).
#include "camera/camera_model.hpp"
#include "geometry/rigid.hpp"

namespace mastsim::camera {

CameraModel move_model(const CameraModel& m, const geometry::Rigid3& new_from_old);

// A subframe of a model (cmod_*_shift): pixel (x, y) of the result is pixel (x0 + x, y0 + y) of
// `m`, with the given size (H -= x0·A, V -= y0·A; R, E and the pupil terms are unchanged). x0 and
// y0 may be fractional (a sub-pixel shift of the whole image). The covariances are dropped.
// Throws std::invalid_argument for a size that is not positive or a non-finite offset.
CameraModel subframe(const CameraModel& m, double x0, double y0, int width, int height);

}  // namespace mastsim::camera
