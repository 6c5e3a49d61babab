#pragma once
// Linearisation of a model to CAHV and rectification of a stereo pair to one common CAHV
// orientation (after JPL's cmod_*_warp_model and cmod_*_warp_models).
#include <utility>

#include "camera/camera_model.hpp"

namespace mastsim::camera {

struct WarpOptions {
  // true: every output pixel sees through the input image (the inner limits, JPL "minfov");
  // false: the output covers every input pixel (the outer limits).
  bool min_fov = true;
  int out_width = 0;   // 0: the (left) input's width
  int out_height = 0;  // 0: the (left) input's height
  // Largest field of view of the output in radians (JPL limfov); limit rays also stay at least
  // 15° in front of the output image plane (JPL MIN_PLANE_ANGLE).
  double lim_fov = kPi;
};

// A CAHV model with the input's C and image plane whose image edges are the input's edge rays.
// Throws std::invalid_argument when the input has no image size or its edges cannot be
// unprojected.
CameraModel linearize(const CameraModel& m, const WarpOptions& options = {});

// Two CAHV models sharing A, H and V, each with its input's C: rows are parallel to the baseline,
// so epipolar lines are image rows. Throws std::invalid_argument for coincident camera centres or
// models without image size.
std::pair<CameraModel, CameraModel> rectify(const CameraModel& left, const CameraModel& right,
                                            const WarpOptions& options = {});

}  // namespace mastsim::camera
