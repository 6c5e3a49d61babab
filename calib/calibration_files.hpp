#pragma once
// A calibration folder, as `mastsim calibrate cameras|mast --out CAL` writes it:
//   CAL/cameras.json          per camera: model file, mount, calibration joints, rover frame used;
//                             the rover frames (rover_from_station, prism fit residual, items)
//   CAL/<camera>.cahvor|…     each camera's model in the rover frame at its calibration joints,
//                             with its S covariance
//   CAL/cameras_covariance.json   the covariances between the models of cameras fitted together
//                             (rows of one, columns of the other, file order), each pair once
//   CAL/mast.json             mast parameters ψ (t_xm, t_ym, t_zm, θ_xm, θ_ym, θ_zm), how many were
//                             free (6 or 4), their covariance, and the masthead-frame model files
//   CAL/masthead/<camera>.cahvor|…   mast cameras' models in the masthead frame (fixed for any
//                             pan and tilt)
//   CAL/body/<camera>.cahvore|…   body cameras' models placed in the mast session's rover frame
//                             (calib/body_fit.hpp), when the mast dataset showed them its boards;
//                             mast.json's "body_cameras" lists them
// Readers here turn it back into a rig, for pointing and handoff with calibrated models.
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "calib/camera_calibration.hpp"
#include "camera/camera_model.hpp"
#include "rover/rig.hpp"

namespace mastsim::calib {

struct CalibratedCamera {
  std::string name;
  rover::Mount mount = rover::Mount::masthead;
  camera::CameraModel model_in_rover;  // at (pan, tilt) for mast cameras
  double pan = 0, tilt = 0;
  Rigid3 rover_from_station;  // the rover frame it was calibrated in (cameras.json rover_frames)
  std::vector<PrismMean> frame_prisms;  // that frame's prism means (empty in files without them)
  // Its model's covariance with other cameras' (rows this one's), by name, from
  // cameras_covariance.json when the folder has it.
  std::map<std::string, Eigen::MatrixXd> cross_covariance;
};

struct CalibratedMast {
  rover::MastParams mast;
  int params = 6;
  Eigen::Matrix<double, 6, 6> covariance = Eigen::Matrix<double, 6, 6>::Zero();
  std::map<std::string, camera::CameraModel> model_in_masthead;
  // The pan drive's lost motion as `calibrate mast --joints backlash` fitted it (radians; 0: the
  // plain joint model). As the mechanics define it (rover/mechanics.hpp): after a move of sign s
  // the pan is the reading + pan_offset − s·pan_backlash/2. mast.json's "pan_backlash_rad".
  double pan_backlash = 0;
  // Body cameras placed in the mast session's rover frame (mast.json "body_cameras"): these
  // replace cameras.json's models of them, which are in their own session's frame.
  std::map<std::string, camera::CameraModel> body_in_rover;
};

// The files (relative path -> contents) of a camera calibration: cameras.json and the models.
std::map<std::string, std::string> camera_calibration_files(const std::vector<CameraCalibration>& cameras,
                                                            const RoverFrames& frames);
// The files of a mast calibration: mast.json and masthead/<camera> models.
std::map<std::string, std::string> mast_calibration_files(const CalibratedMast& mast);

// The parsed CAL/cameras.json and its model files. Throws InputError (file, field) when missing
// or malformed.
std::vector<CalibratedCamera> read_camera_calibration(const std::filesystem::path& cal_dir);
// The parsed CAL/mast.json and its masthead model files.
CalibratedMast read_mast_calibration(const std::filesystem::path& cal_dir);

// `nominal` with every camera found in CAL replaced by its calibrated model and, when CAL holds
// mast.json, the mast parameters and masthead models replaced too, and body cameras by the models
// mast.json places in the mast session's frame where it has them. A mast camera needs mast.json
// (its model at other joints depends on ψ): without it, InputError asks for `calibrate mast`.
// Cameras not in CAL keep their nominal models; prisms stay nominal.
rover::Rig load_calibration(const std::filesystem::path& cal_dir, const rover::Rig& nominal);

}  // namespace mastsim::calib
