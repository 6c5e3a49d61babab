#pragma once
// Camera calibration core: a CAHVOR or CAHVORE model from 3D points (rover frame) and their image
// points, by nonlinear least squares (Ceres), started from a linear CAHV estimate (DLT).
//
// linear_cahv() needs non-coplanar points: a single planar board leaves the DLT's 3x4 matrix
// undetermined (its design matrix has a 4-dimensional null space). Calibration data here has
// several (7-8) board poses at different ranges and attitudes, which is not coplanar; a single
// board is rejected.
#include <optional>
#include <string>
#include <vector>

#include "camera/camera_model.hpp"
#include "geometry/rigid.hpp"

namespace mastsim::calib {

using camera::Vec2d;
using camera::Vec3d;

// DLT (Hartley-normalised, SVD) of the 3x4 projection matrix, decomposed into C, A (unit, signed
// so the points are in front: (P - C)·A > 0), H and V. No value for fewer than 6 points, a
// non-finite value, (nearly) coplanar or collinear points, or a rank-deficient solution.
std::optional<camera::Cahv<double>> linear_cahv(const std::vector<Vec3d>& p,
                                                const std::vector<Vec2d>& q);

struct FitOptions {
  camera::ModelKind kind = camera::ModelKind::cahvor;  // cahvor or cahvore
  int cahvore_type = 2;                                // 1 perspective, 2 fish-eye, 3 general
  double cahvore_parameter = 0;                        // linearity for type 3
  double huber_px = 1.0;                               // Huber loss scale (pixels)
  int max_iterations = 200;                            // per solver stage
  // ρ0 is an exact gauge freedom of CAHVOR and CAHVORE (see with_rho0): held at 0 unless false.
  bool fix_rho0 = true;
  // Parameter indices (file order C, A, H, V, O, R[, E]) held at their start values. Fixing any
  // component of A or O holds that whole unit vector.
  std::vector<int> fixed = {};
};

struct FitResult {
  camera::CameraModel model;  // also carries the covariance
  // Covariance of the parameters in file order (18x18 or 21x21), from ceres::Covariance in the
  // ambient space of A and O, scaled by the residual variance of the inliers.
  Eigen::MatrixXd covariance;
  Eigen::Vector2d residual_rms_px;  // x, y rms over the inliers
  double max_residual_px = 0;       // largest inlier residual norm
  int iterations = 0;               // total over all stages
  std::vector<int> outliers;        // residual norm > 3 huber_px after the robust fit
  bool converged = false;
};

// CAHVOR and CAHVORE have one exact gauge freedom: with N = k·I + (1-k)·O·Oᵀ, k = (1+ρ0)/(1+ρ0'),
// the model (C, s·N·A, s·N·H, s·N·V, O, (ρ0', ρ1/k, ρ2/k)[, E]) with s = 1/|N·A| projects every
// point exactly as the original does (the ρ0 term scales the component perpendicular to O, which
// the linear part absorbs). with_rho0 returns that equivalent model; CAHV is returned unchanged.
camera::CameraModel with_rho0(const camera::CameraModel& m, double rho0);

// Stages: (1) C, A, H, V with O = A, R = 0, E = 0 from linear_cahv; (2) O and R free; (3) E free
// (CAHVORE); then the points flagged as outliers are dropped and the last stage is solved again.
// No value (with the reason in *error when given) when the input is degenerate or a solve fails.
std::optional<FitResult> fit_model(const std::vector<Vec3d>& p, const std::vector<Vec2d>& q,
                                   int width, int height, const FitOptions& options = {},
                                   std::string* error = nullptr);

// Joint fit of the camera and the boards' poses (bundle adjustment with survey priors). A board's
// pose from three tapes surveyed at σ = 2 mm is off by millimetres and milliradians, which fixed
// 3-D points pass straight into the camera model; here each board's pose is a parameter too, held
// to its measured tapes by their σ, while its dots hold it to the image:
//   image residual (project(model, rover_from_board · dot) − q) / σ_px   (Huber, huber_px)
//   tape residual  (rover_from_board · tape_in_board − tape_in_rover) / σ_m
// Starts from fit_model() on the tape-fitted points. σ_px is not known beforehand: it is
// estimated from the image residuals of a first joint solve (variance component estimation) and
// the problem solved again. The covariance is that of the camera parameters with the board poses
// marginalised (no rescaling: the residuals are whitened by their estimated σ).
struct BoardPrior {
  geometry::Rigid3 rover_from_board;     // start: the pose from the tapes
  std::vector<Vec3d> tapes_in_board;     // the measured tapes' drawing positions ...
  std::vector<Vec3d> tapes_in_rover;     // ... and where the survey put them
  double sigma_m = 0.002;                // survey σ per axis
};

struct BoardFitResult {
  FitResult fit;                                 // residuals: image, pixels
  std::vector<geometry::Rigid3> rover_from_board;  // refined poses
  double sigma_px = 0;                           // the estimated image σ
  double tape_rms_residual_m = 0;                // refined pose vs measured tapes
  // From fit_models_with_boards: the covariance of this camera's parameters (rows, file order)
  // with each camera's of the joint fit (columns), in the cameras' order; its own is fit.covariance.
  // The shared boards make the cameras' errors correlated: their relative poses are known far
  // better than each one's pose alone.
  std::vector<Eigen::MatrixXd> cross_covariance;
};

// dots_in_board[i] belongs to board[board_of[i]] and was seen at q[i].
std::optional<BoardFitResult> fit_model_with_boards(const std::vector<Vec3d>& dots_in_board,
                                                    const std::vector<int>& board_of,
                                                    const std::vector<Vec2d>& q,
                                                    const std::vector<BoardPrior>& boards, int width,
                                                    int height, const FitOptions& options = {},
                                                    std::string* error = nullptr);

// Joint fit of several cameras and the boards they saw: a board seen by two cameras (the two
// cameras of a stereo pair, or a Pancam and a Navcam at one mast pose) has one pose, held to its
// tapes once and to the images of every camera that saw it, so the cameras' relative poses come
// from the images rather than from the survey. Each camera keeps its own σ_px (estimated as above)
// and options; the result is one BoardFitResult per camera, in order, with the shared board poses
// in each and each camera's covariance with the board poses and the other cameras marginalised.
struct BoardFitCamera {
  std::string name;  // for error messages
  std::vector<Vec3d> dots_in_board;
  std::vector<int> board_of;  // index into the shared boards
  std::vector<Vec2d> q;
  int width = 0, height = 0;
  FitOptions options;
};
std::optional<std::vector<BoardFitResult>> fit_models_with_boards(const std::vector<BoardFitCamera>& cameras,
                                                                   const std::vector<BoardPrior>& boards,
                                                                   std::string* error = nullptr);

}  // namespace mastsim::calib
