#pragma once
// `mastsim calibrate cameras|mast`: the calibration pipeline on a dataset (calib/), then, when the
// dataset has truth/, its scoring (harness/calib_scoring.hpp), the OpenCV peer and the error
// budget; reports as JSON, Markdown and PNG residual plots (docs/calibration.md).
#include <filesystem>
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

namespace mastsim::harness {

struct CalibrateCamerasRequest {
  std::filesystem::path dataset;
  std::filesystem::path out;
  std::optional<std::string> camera;  // only this camera (default: every camera with images)
  // Detection threads (0: all cores); 1 also fits the error budget's variants one at a time
  // (otherwise each on its own thread). The results are the same bytes either way.
  int threads = 0;
  bool progress = false;
  bool peer = true;    // the OpenCV comparison
  bool budget = true;  // the error budget (needs truth)
};

// Writes OUT/<camera>.<ext>, cameras.json, cameras_report.json, cameras_summary.md,
// residuals_<camera>.png and cameras_timing.json (the only file whose bytes vary between runs);
// returns the report. Everything is computed before anything is written.
nlohmann::json calibrate_cameras(const CalibrateCamerasRequest& request);

struct CalibrateMastRequest {
  std::filesystem::path dataset;
  std::filesystem::path cameras;  // the folder `calibrate cameras` wrote
  std::filesystem::path out;
  int params = 6;  // 6, or 4 with θ_xm = θ_ym = 0
  bool refine_rig_pose = true;  // calib::MastFitOptions::refine_rig_pose
  // The body cameras (Hazcams) placed in this session's rover frame from the boards its images show
  // them (calib/body_fit.hpp), written to CAL/body/; false: they keep their own session's frame,
  // as in the paper.
  bool place_body_cameras = true;
  // The boards' poses fitted too, held to their surveys (calib::fit_mast with boards); false: the
  // dots at their surveyed positions, as the paper has them. No value (auto): refined with 6
  // parameters; with 4, free boards would absorb much of the vertical-mast model's misfit.
  std::optional<bool> refine_boards;
  // Each item's joints fitted too, held to their readings by the encoders' σ (their noise and a
  // uniform step, from rig.json); false: the readings taken as exact (the paper's way). No value
  // (auto): refined with 6 parameters when rig.json gives the encoders a reading noise. Without
  // one the readings are exact on the built-in plans (every joint sits on an encoder step), and
  // freeing them only lets them absorb the detector's bias.
  std::optional<bool> refine_joints;
  // The backlash-aware joint model instead (`--joints backlash`; needs refine_joints unset or
  // false): the pan as read plus one correction per direction of the last pan move (the items'
  // order is the mast's move order, from pan 0), the tilt as read. The difference of the two
  // corrections is the pan drive's lost motion.
  bool backlash = false;
  // The mast cameras' models fitted too, held to their camera calibration by its covariances
  // (calib::MastFitOptions::refine_models: each model's S and, from cameras_covariance.json, the
  // cross-covariances of the cameras fitted together); false: the models as calibrated (the
  // paper's way). No value (auto): refined with 6 parameters when every mast camera's model has
  // its S and its cross-covariance with every other mast camera. Without those the priors would
  // let each camera's pose move by its survey's millimetres, independently of the others, while
  // the camera calibration knew their relative poses far better: on the default datasets that
  // made the mast error worse, not better.
  std::optional<bool> refine_models;
  int threads = 0;
  bool progress = false;
};

// Writes OUT/mast.json, masthead/<camera>.<ext>, mast_report.json, mast_summary.md,
// mast_residuals_<camera>.png and mast_timing.json; returns the report.
nlohmann::json calibrate_mast(const CalibrateMastRequest& request);

}  // namespace mastsim::harness
