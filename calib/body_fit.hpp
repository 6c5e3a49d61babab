#pragma once
// Body-mounted cameras placed in another session's rover frame.
//
// The Hazcams are calibrated with the rover tilted backward (the paper's Table II), so their
// session has prism measurements of its own, and its rover frame differs from the mast session's
// by the survey's error: the paper warns of up to 5 mrad, which puts the Hazcams' and the Navcams'
// views of one target millimetres apart at 2 m. When the mast session's images show the body
// cameras boards that the mast cameras see too, their poses in the mast session's frame follow
// from those boards: one rigid correction of the whole group, whose relative poses (a stereo
// pair's baseline) stay as their own calibration found them, as the mast fit's rig-pose
// correction does for the mast cameras.
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "camera/camera_model.hpp"
#include "geometry/rigid.hpp"

namespace mastsim::calib {

struct BodyObservation {
  int camera = 0;         // index into the models
  geometry::Vec3d p;      // the point, in the target rover frame
  Eigen::Vector2d q;      // its measured image position, pixels
  double sigma_px = 1.0;  // its image σ
};

struct BodyFitResult {
  // Maps the models' rover frame into the target one: the placed model of camera k is
  // camera::move_model(models[k], correction).
  geometry::Rigid3 correction;
  // Covariance of the solved parameters (w, τ), radians and metres, scaled by sigma0²: the
  // correction's inverse is X ↦ R(w)(X − c) + c + τ with c = `centre` (the mean of the cameras'
  // C), so to first order these are the correction's rotation and its translation at c, negated.
  Eigen::Matrix<double, 6, 6> covariance = Eigen::Matrix<double, 6, 6>::Zero();
  geometry::Vec3d centre = geometry::Vec3d::Zero();
  std::vector<Eigen::Vector2d> residual_rms_px;  // per camera, x and y, over its inliers
  std::vector<double> residual_max_px;
  std::vector<int> num_inliers;
  std::vector<int> outliers;  // observation indices more than 3 huber_px off the robust fit
  double sigma0 = 0;          // sqrt(Σ r² / (2·inliers − 6)), r whitened
  bool converged = false;
  int iterations = 0;
};

// The rigid correction that best puts the points on their images through the moved models
// (Levenberg-Marquardt in Ceres, Huber loss at huber_px, whitened residuals; the outliers are then
// dropped and the inliers solved again). No value, with the reason in *error, for bad input (no
// models, a camera index out of range, non-finite values, σ <= 0), fewer than six points with an
// image, or a correction the points do not determine (rank-deficient covariance).
std::optional<BodyFitResult> fit_body_pose(const std::vector<camera::CameraModel>& models,
                                           const std::vector<BodyObservation>& observations, double huber_px = 2.0,
                                           std::string* error = nullptr);

}  // namespace mastsim::calib
