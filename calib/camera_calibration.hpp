#pragma once
// Camera calibration from a dataset (paper §III.B), everything in the rover frame:
//   1. rover_from_station per rover pose from the prisms (calib/frames.hpp);
//   2. each board's pose from its three tapes, so each dot is a known rover-frame point;
//   3. dots detected in every image (calib/detect.hpp), matched to boards by their AprilTag;
//   4. per camera, a CAHVOR (CAHVORE for a CAHVORE camera, of the type rig.json gives) fit to all
//      its dots (calib/cahvor_fit.hpp), at its calibration joints (masthead cameras: the mean of
//      the encoder readings of its images, which must all show one mast pose); by default jointly
//      with the poses of the boards it saw, each held to its surveyed tapes by the survey σ, since
//      2 mm on three tapes tilts a board by milliradians, and jointly with the other cameras of
//      its rover frame that saw the same boards (fit_models_with_boards).
// Reads only what a lab records; never truth/.
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "calib/cahvor_fit.hpp"
#include "calib/frames.hpp"
#include "io/dataset_reader.hpp"

namespace mastsim::calib {

struct DotObservation {
  std::string board;
  int row = 0, col = 0;
  Vec3d p_in_rover{0, 0, 0};  // from the board's tape-fitted pose
  Vec2d uv{0, 0};             // detected, perspective-bias corrected
};

struct ImageObservations {
  size_t item = 0;  // index into Dataset::items
  std::string camera;
  std::vector<DotObservation> dots;
  std::vector<std::string> notes;  // boards not seen or not located, with the reason
  int rejected_dots = 0;
};

struct DatasetObservations {
  RoverFrames frames;
  // Per item, per board (by name): its pose, when its tapes were measured.
  std::vector<std::map<std::string, BoardPose>> boards;
  std::vector<ImageObservations> images;  // one per (item, camera), dataset order
  std::vector<std::string> notes;
};

// Frames, board poses and detections for every image of the dataset, on `threads` threads
// (0 = all cores); the result does not depend on the thread count. `progress(done, total)` is
// called after each image when given. Throws InputError for unreadable images or frames that
// cannot be fitted.
DatasetObservations observe_dataset(const io::Dataset& ds, int threads = 0,
                                    const std::function<void(int, int)>& progress = {});

struct CameraCalibration {
  std::string name;
  io::DatasetCamera spec;
  double pan = 0, tilt = 0;  // calibration joints (masthead cameras)
  int frame = 0;             // the rover frame (index into RoverFrames::frames) it is calibrated in
  std::vector<size_t> images;  // indices into DatasetObservations::images
  std::vector<Vec3d> p;       // the points it was fitted to (rover frame) ...
  std::vector<Vec2d> q;       // ... and their image points
  std::vector<Vec3d> dots_in_board;  // the same points on their boards
  std::vector<int> board_of;         // index into boards
  std::vector<std::string> dot_ids;  // "board/dot/row/col", as truth/ names them
  std::vector<BoardPrior> boards;    // one per (item, board) seen: tape-fitted start and tapes
  std::vector<std::pair<size_t, std::string>> board_ids;  // (item index, board name) of each
  bool boards_refined = false;
  double sigma_px = 0;               // estimated image σ (joint fit)
  double tape_rms_residual_m = 0;    // refined board poses vs their tapes
  FitResult fit;
  // With the cameras fitted together: the covariance of this camera's parameters (rows, file
  // order) with each other camera's of its joint fit (columns), by name.
  std::map<std::string, Eigen::MatrixXd> cross_covariance;
};

// Largest spread of the encoder readings among one camera's calibration images (radians) before
// they count as different mast poses: a few encoder steps of noise and quantisation.
inline constexpr double kSamePoseTolerance = 2e-3;

// One camera's observations gathered for fitting (points, boards with their tape priors,
// calibration joints and rover frame); no fit yet. Throws InputError naming the dataset when the
// camera has no detections, or its images show several mast poses or rover frames.
CameraCalibration collect_camera(const io::Dataset& ds, const DatasetObservations& obs, const std::string& camera);

// Fits the collected cameras. With refine_boards, the cameras of one rover frame are fitted
// together (fit_models_with_boards): a board an item showed to several cameras has one pose, so
// a stereo pair, or a Pancam and a Navcam at one mast pose, are tied by their images and not only
// by the survey. Without it, each camera is fitted to its tape-fitted points alone. Throws
// InputError naming `where` when a fit fails.
void fit_cameras(std::vector<CameraCalibration>& cals, const std::string& where, const FitOptions& base = {},
                 bool refine_boards = true);

// collect_camera for each named camera, then fit_cameras.
std::vector<CameraCalibration> calibrate_cameras(const io::Dataset& ds, const DatasetObservations& obs,
                                                 const std::vector<std::string>& cameras, const FitOptions& base = {},
                                                 bool refine_boards = true);

}  // namespace mastsim::calib
