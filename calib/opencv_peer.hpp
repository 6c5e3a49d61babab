#pragma once
// The peer a reader knows: OpenCV's calibrateCamera (Zhang's method; pinhole with radial k1, k2, k3
// and tangential p1, p2 distortion) on exactly the detections the CAHVOR fit uses, one view per
// board image. Its camera pose in the rover frame then comes from solvePnP on all the camera's
// rover-frame dots with those intrinsics, so it can be scored against truth like our models.
// OpenCV's pixel convention is ours: (0,0) is the centre of the top-left pixel.
#include <optional>
#include <string>

#include <opencv2/core.hpp>

#include "calib/camera_calibration.hpp"

namespace mastsim::calib {

struct OpenCvCalibration {
  cv::Matx33d k = cv::Matx33d::eye();
  cv::Vec<double, 5> dist{0, 0, 0, 0, 0};  // k1, k2, p1, p2, k3
  Rigid3 cam_from_rover;
  double rms_px = 0;  // calibrateCamera's reprojection rms (its own board poses)
  double pnp_rms_px = 0;  // with the rover-frame pose
  int views = 0;
};

// No value (reason in *why) with fewer than 3 usable views or when OpenCV fails.
std::optional<OpenCvCalibration> opencv_calibrate(const io::Dataset& ds, const DatasetObservations& obs,
                                                  const CameraCalibration& cal, std::string* why = nullptr);

// A rover-frame point through the OpenCV model; no value behind the camera.
std::optional<Vec2d> opencv_project(const OpenCvCalibration& c, const Vec3d& p_in_rover);

}  // namespace mastsim::calib
