#pragma once
// Helpers shared by the calibration tests.
#include "camera/camera_model.hpp"

namespace mastsim::calib::test_util {

// Whether pixel q is on the image, edges of the outer pixels included.
inline bool inside(const camera::CameraModel& m, const camera::Vec2d& q) {
  return q[0] >= -0.5 && q[0] <= m.width - 0.5 && q[1] >= -0.5 && q[1] <= m.height - 0.5;
}

// An rms and a maximum of pixel errors.
struct Score {
  double rms = 0, max = 0;
};

}  // namespace mastsim::calib::test_util
