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

}  // namespace mastsim::calib
