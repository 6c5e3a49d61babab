#pragma once
// Mast calibration (paper section III.C, eq. 9-10): the six mast parameters
//   ψ = (t_xm, t_ym, t_zm, θ_xm, θ_ym, θ_zm),   rover_from_mast = Trans(t) · Rx(θ_xm) · Ry(θ_ym) · Rz(θ_zm)
// from mast-camera images of points known in the rover frame, given each camera's calibrated
// model K_o in the rover frame and the joint readings (pan_Ko, tilt_Ko) it was calibrated at.
//
// Model. A camera's masthead-frame model is M = move(K_o, masthead_from_rover(ψ, pan_Ko, tilt_Ko))
// and at the joints (pan, tilt) of an image its rover-frame model is move(M, rover_from_masthead(ψ,
// pan, tilt)). The solver evaluates the same thing with K_o kept in its frame (its parameters held,
// or refined with MastFitOptions::refine_models): a point X projects to
//   project(K_o, rover_from_masthead(ψ, pan_Ko, tilt_Ko) · masthead_from_rover(ψ, pan, tilt) · X)
//   = project(K_o, R_m · G · R_mᵀ · (X - t) + t),   G = Rz(pan_Ko + po) Ry(tilt_Ko - tilt) Rz(-pan - po)
// with R_m = Rx Ry Rz(θ) and po the pan offset. Consequences (pinned by the tests):
//   - tilt_offset cancels exactly: it changes the masthead frame, not one prediction;
//   - pan_offset is equivalent to θ_zm + pan_offset (the paper's redundancy): the fitted θ_zm
//     moves by -pan_offset and every rover-frame prediction stays the same;
//   - ψ is observable only when the joint motions G turn about at least two different axes, i.e.
//     the images span both pan and tilt away from the calibration joints. For one camera (or
//     cameras all calibrated at the same joints) pan only at tilt_Ko leaves t_zm and θ_zm free and
//     a single joint state leaves two directions free; images at the calibration joints carry no
//     information at all. Such input is rejected, never solved. Cameras calibrated at different
//     joints (Pancam at tilt -0.1, Navcam at -0.17) already differ by a tilt motion, so even one
//     joint state of both determines ψ (weakly: the covariance shows it).
//
// The rover-frame model of a fitted camera at any joints is Rig::model_in_rover of fitted_rig():
// camera::move_model(model_in_masthead[i], mast.rover_from_masthead(pan, tilt)).
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "calib/cahvor_fit.hpp"
#include "camera/camera_model.hpp"
#include "rover/rig.hpp"

namespace mastsim::calib {

using camera::Vec2d;
using camera::Vec3d;

struct MastCamera {
  std::string name;
  camera::CameraModel model_in_rover;  // K_o: calibrated in the rover frame at the joints below
  double cal_pan = 0, cal_tilt = 0;    // joint readings during that calibration, radians
};

struct MastObservation {
  int camera = 0;            // index into the cameras
  double pan = 0, tilt = 0;  // joint readings of the image, radians
  // The point in the rover frame: fixed, or (board >= 0) where its board's start pose puts it.
  Vec3d p_in_rover = Vec3d::Zero();
  Vec2d q = Vec2d::Zero();  // measured image point, pixels
  double sigma_px = 1;      // standard deviation of q (each axis); residuals are divided by it
  // With boards (see fit_mast): the index of the point's board and the point in that board's
  // frame; the point is then rover_from_board · p_in_board with the board's pose a parameter.
  int board = -1;
  Vec3d p_in_board = Vec3d::Zero();
  // The joint state the image was taken at (>= 0; observations of one state share its readings):
  // when the fit refines the joints, one (pan, tilt) correction per state. -1: readings held.
  int joint_state = -1;
};

struct MastFitOptions {
  int params = 6;  // 6: the full ψ; 4: θ_xm = θ_ym = 0 held (a mast assumed exactly vertical)
  // Start ψ (paper Table IV by default). pan_offset and tilt_offset are fixed inputs, never fitted.
  rover::MastParams start{};
  // Also build a start that needs no guess (mast_closed_form) and begin from whichever of the two
  // has the smaller median residual.
  bool closed_form_start = true;
  double huber_px = 1.0;     // Huber scale in pixels (σ only weights; it does not rescale this)
  int max_iterations = 200;  // per solve
  // Also fit one rigid correction of the cameras' poses, shared by all of them (their calibrated
  // models K_o move together by it; their relative poses and intrinsics stay as calibrated). The
  // camera calibration places the group of cameras in the rover frame only as well as its board
  // survey allows (millimetres, a milliradian), while their relative poses come from the images;
  // that common error is not a rover-frame error the mast can absorb (it turns with the masthead),
  // and the mast images at many joints determine it, as in hand-eye calibration.
  bool refine_rig_pose = false;
  // σ of a joint reading (encoder noise and quantisation), radians. When positive, the joints of
  // every joint state are parameters too, held to their readings by these σ: a reading 0.06 mrad
  // off moves a Pancam image by a fifth of a pixel, far more than its dots' noise, and the
  // hundreds of dots of an image determine its joints better than the encoder does.
  double joint_sigma_pan = 0, joint_sigma_tilt = 0;
  // A joint state's correction added to observations with different readings (a joint model
  // whose correction depends on something other than the reading, e.g. the pan's backlash by the
  // direction of the last move); by default a state is one image's readings, and observations
  // of one state must agree on them.
  bool shared_joint_corrections = false;
  // The cameras' models K_o as parameters too, each held to its calibration by its covariance
  // (CameraModel::covariance, as calib::fit_model writes it; required): a Gaussian prior that is
  // the camera fit's information on that model, linearised at its solution with the boards and
  // the other cameras marginalised. The mast images then refine the models as well: they are
  // more (and at more joints) than the camera calibration's, and a model error of 0.02 px at the
  // calibration joints otherwise passes into ψ as a masthead error of about 0.1 mrad. ρ0 stays
  // held (the gauge freedom of calib::with_rho0). The cross-covariances between cameras are not
  // in the priors unless model_cross_covariance gives them.
  bool refine_models = false;
  // With refine_models: the covariances between models fitted together (their boards shared),
  // key (i, j) with i < j camera indices, rows camera i's parameters and columns camera j's (file
  // order); pairs not given are uncorrelated. Without them each model's pose is only known to its
  // board survey (millimetres), while the joint fit knew the cameras' relative poses far better.
  std::map<std::pair<int, int>, Eigen::MatrixXd> model_cross_covariance;
};

struct MastFitResult {
  rover::MastParams mast;  // fitted ψ; the offsets are copied from options.start
  // Covariance of (t_xm, t_ym, t_zm, θ_xm, θ_ym, θ_zm) from ceres::Covariance, scaled by the
  // variance of the whitened inlier residuals (sigma0²); zero rows and columns for held parameters.
  Eigen::Matrix<double, 6, 6> covariance = Eigen::Matrix<double, 6, 6>::Zero();
  // covariance plus the uncertainty of the K_o models (their CameraModel::covariance, when they
  // carry one, as calib::fit_model's do) propagated to first order: ψ moves by D·δK_o with
  // D = -(JᵀJ)⁻¹ JᵀJ_K. With thousands of mast points the K_o part usually dominates.
  // With refine_models the models are parameters with their priors, so their uncertainty is in
  // `covariance` already, and covariance_total equals it.
  Eigen::Matrix<double, 6, 6> covariance_total = Eigen::Matrix<double, 6, 6>::Zero();
  double sigma0 = 0;  // sqrt(Σ r² / (2·inliers - free parameters)), r = residual / σ
  // Per camera: M = move(K_o, masthead_from_rover(ψ, cal_pan, cal_tilt)) (carries K_o's
  // covariance rotated into the masthead frame; K_o as in model_in_rover), and its inlier
  // residual statistics in pixels (zero when a camera has no inliers).
  std::vector<camera::CameraModel> model_in_masthead;
  // Per camera: K_o as the fit used it, in the rover frame of the camera calibration at its
  // calibration joints (before the rig-pose correction): the input model, or with refine_models
  // the refined one, which carries its covariance in the joint fit (scaled like `covariance`).
  std::vector<camera::CameraModel> model_in_rover;
  // The rig-pose correction (identity unless refine_rig_pose): the corrected K_o is
  // camera::move_model(K_o, rig_correction); model_in_masthead is built from it.
  geometry::Rigid3 rig_correction = geometry::Rigid3::identity();
  std::vector<Eigen::Vector2d> residual_rms_px;  // x, y
  std::vector<double> residual_max_px;           // largest residual norm
  std::vector<int> num_inliers;
  std::vector<int> outliers;  // observation indices: residual > 3 huber_px after the robust fit
  // With boards: their fitted poses, the rms distance of their tapes from the survey, and each
  // camera's image σ as estimated from its residuals (the given σ otherwise: sigma_px of its
  // first observation).
  std::vector<geometry::Rigid3> rover_from_board;
  double tape_rms_residual_m = 0;
  std::vector<double> sigma_px;
  // Per joint state (index joint_state): fitted minus read (pan, tilt), radians; empty unless the
  // joints are refined.
  std::vector<Eigen::Vector2d> joint_correction;
  int iterations = 0;         // total over the solves
  bool converged = false;     // the final solve reached Ceres' convergence test
  std::string start;          // "closed-form" or "given": where the solve began
};

// A start that needs no guess (hand-eye calibration). For every image (observations with the same
// camera, pan and tilt; at least 6 points, joints at least 0.02 rad from the calibration joints)
// the rays of K_o give the rigid motion E = rover_from_masthead(cal)·masthead_from_rover(image)
// by PnP (OpenCV SQPnP, refit once without the points far off). E = T G T⁻¹ with T = rover_from_mast,
// so the rotation vectors satisfy r_E = R_m r_G (R_m by Kabsch) and t_E = (I - R_E) t (t by
// linear least squares). No value, with the reason, when fewer than two independent joint motions
// are usable. params = 4 zeroes θ_xm and θ_ym of the result. Offsets are taken from `offsets`.
// The points are the observations' p_in_rover (their board fields are not used).
std::optional<rover::MastParams> mast_closed_form(const std::vector<MastCamera>& cameras,
                                                  const std::vector<MastObservation>& observations,
                                                  const rover::MastParams& offsets = {},
                                                  int params = 6, std::string* error = nullptr);

// Levenberg-Marquardt (Ceres) on the residuals above divided by σ, with a Huber loss at huber_px;
// observations more than 3 huber_px (pixels) off the robust fit are flagged as outliers and the
// inliers solved again.
// No value, with the reason in *error when given, for bad input (no cameras or observations, a
// camera index out of range, non-finite values, σ <= 0, params not 4 or 6), when the start leaves
// most points without an image, or when ψ is not observable from the observations (the Jacobian
// at the solution, columns scaled to unit length, has a reciprocal condition number below 1e-8;
// the message names the free direction).
// Every point is fixed at its p_in_rover here (board and p_in_board are not used).
std::optional<MastFitResult> fit_mast(const std::vector<MastCamera>& cameras,
                                      const std::vector<MastObservation>& observations,
                                      const MastFitOptions& options = {},
                                      std::string* error = nullptr);

// The same with the boards' poses as parameters too (observations with board >= 0), each held to
// its surveyed tapes by their σ (a board seen at several joints is one pose, held to every
// survey of it), as calib::fit_models_with_boards does for the cameras. The mast images then tie
// the boards to each other through the joint motions, so the survey's millimetres no longer pass
// into ψ and the rig-pose correction. Each camera's image σ is estimated from its residuals (a
// first robust solve, then twice more), so that images and tapes are weighted by what they are
// worth; the covariance is that of ψ with the board poses marginalised.
std::optional<MastFitResult> fit_mast(const std::vector<MastCamera>& cameras,
                                      const std::vector<MastObservation>& observations,
                                      const std::vector<BoardPrior>& boards,
                                      const MastFitOptions& options = {},
                                      std::string* error = nullptr);

// The fitted rig: the mast and one masthead camera per input camera, so that
// rig.model_in_rover(rig.camera(name), pan, tilt) gives the rover-frame model at any joints.
rover::Rig fitted_rig(const std::vector<MastCamera>& cameras, const MastFitResult& result);

}  // namespace mastsim::calib
