// calib/calibration_files: a small calibration folder read back into a rig, then one defect at
// a time, each refused with an InputError naming the file and the field (docs/errors.md, "Bad
// input the project refuses").
#include "calib/calibration_files.hpp"

#include <gtest/gtest.h>

#include <fstream>

#include <filesystem>
#include <string>

#include "camera/model_file.hpp"
#include "camera/move.hpp"
#include "core/error.hpp"
#include "tests/folder_test_util.hpp"

namespace mastsim::calib {
namespace {

namespace fs = std::filesystem;
using namespace folder_test;

std::string matrix(int rows, int cols, double diagonal) {
  std::string s = "[";
  for (int r = 0; r < rows; ++r) {
    s += r ? ", [" : "[";
    for (int c = 0; c < cols; ++c) s += (c ? ", " : "") + std::to_string(r == c ? diagonal : 0.0);
    s += "]";
  }
  return s + "]";
}

// A body camera (hazcam_left, CAHVORE: 21 parameters) and a mast camera (navcam_left) of the
// default rig, their models taken from it, the covariance between them and the mast.
Files valid_folder() {
  const rover::Rig rig = rover::default_rig();
  const std::string frame = R"({"rover_from_station": {"rotation": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "translation": [0, 0, 0]}})";
  return {
      {"cameras.json", R"({"mastsim_calibration": 1, "cameras": {
        "hazcam_left": {"model": "hazcam_left.cahvore", "mount": "body", "pan_rad": 0, "tilt_rad": 0, "rover_frame": 0},
        "navcam_left": {"model": "navcam_left.cahvor", "mount": "masthead", "pan_rad": 0.1, "tilt_rad": -0.2, "rover_frame": 0}},
        "rover_frames": [)" + frame + "]}"},
      {"hazcam_left.cahvore", camera::format_model(rig.camera("hazcam_left").model)},
      {"navcam_left.cahvor", camera::format_model(rig.camera("navcam_left").model)},
      {"cameras_covariance.json", R"({"mastsim_covariance": 1, "pairs": [{"rows": "hazcam_left", "columns": "navcam_left",
        "covariance": )" + matrix(21, 18, 0) + "}]}"},
      {"mast.json", R"({"mastsim_mast": 1, "params": 6, "translation_m": [0.1, 0, -1.2], "rotation_rad": [0, 0, 0],
        "pan_offset_rad": 0, "tilt_offset_rad": 0, "covariance": )" + matrix(6, 6, 1e-6) + R"(,
        "cameras": {"navcam_left": "masthead/navcam_left.cahvor"}})"},
      {"masthead/navcam_left.cahvor", camera::format_model(rig.camera("navcam_left").model)},
  };
}



const Defect kBad[] = {
    {"no_cameras_json", [](Files& f) { f.erase("cameras.json"); }, "cameras.json", 0, "cameras.json", "cannot be read (missing?)"},
    {"not_json", [](Files& f) { f["cameras.json"] = "{\n\"mastsim_calibration\": 1,"; }, "cameras.json", 2, "json", "syntax error"},
    {"future_format", [](Files& f) { replace(f, "cameras.json", "\"mastsim_calibration\": 1", "\"mastsim_calibration\": 2"); },
     "cameras.json", 0, "mastsim_calibration", "not a calibration file of this format version"},
    {"no_camera", [](Files& f) { f["cameras.json"] = R"({"mastsim_calibration": 1, "cameras": {}, "rover_frames": []})"; },
     "cameras.json", 0, "cameras", "must name at least one camera"},
    {"unknown_mount", [](Files& f) { replace(f, "cameras.json", "\"body\"", "\"wheel\""); }, "cameras.json", 0,
     "cameras.hazcam_left.mount", "must be 'masthead' or 'body'"},
    {"model_outside_the_folder", [](Files& f) { replace(f, "cameras.json", "\"hazcam_left.cahvore\"", "\"up/../../hazcam_left.cahvore\""); },
     "cameras.json", 0, "cameras.hazcam_left.model", "must be a path inside the calibration folder"},
    {"model_file_missing", [](Files& f) { f.erase("hazcam_left.cahvore"); }, "hazcam_left.cahvore", 0, "file", "cannot be opened"},
    {"model_file_bad", [](Files& f) { f["hazcam_left.cahvore"] = "Model = CAHVOR\n"; }, "hazcam_left.cahvore", 0, "C", "missing (the file is truncated or not a camera model)"},
    {"rover_frame_out_of_range", [](Files& f) { replace(f, "cameras.json", "\"rover_frame\": 0}}", "\"rover_frame\": 1}}"); },
     "cameras.json", 0, "cameras.navcam_left.rover_frame", "must be from 0 to 0"},
    {"frame_not_a_rotation_array", [](Files& f) { replace(f, "cameras.json", "[[1, 0, 0], [0, 1, 0], [0, 0, 1]]", "[[1, 0, 0], [0, 1, 0]]"); },
     "cameras.json", 0, "rover_frames[0].rover_from_station.rotation", "must be 3 rows of 3 numbers"},
    {"covariance_unknown_camera", [](Files& f) { replace(f, "cameras_covariance.json", "\"rows\": \"hazcam_left\"", "\"rows\": \"x\""); },
     "cameras_covariance.json", 0, "pairs[0].rows", "not a camera of cameras.json"},
    {"covariance_one_camera", [](Files& f) { replace(f, "cameras_covariance.json", "\"columns\": \"navcam_left\"", "\"columns\": \"hazcam_left\""); },
     "cameras_covariance.json", 0, "pairs[0].columns", "must name another camera than rows"},
    {"covariance_wrong_size", [](Files& f) { replace(f, "cameras_covariance.json", matrix(21, 18, 0), matrix(20, 18, 0)); },
     "cameras_covariance.json", 0, "pairs[0].covariance", "must have 21 rows"},
    // JSON has no infinity: a number beyond a double's range is refused where it is written.
    {"covariance_overflows", [](Files& f) { replace(f, "cameras_covariance.json", "[0.000000, ", "[1e999, "); },
     "cameras_covariance.json", 2, "json", "'1e999' is out of range for a double"},
    {"mast_five_params", [](Files& f) { replace(f, "mast.json", "\"params\": 6", "\"params\": 5"); }, "mast.json", 0, "params", "must be 6 or 4"},
    {"mast_backlash_absurd", [](Files& f) { replace(f, "mast.json", "\"params\": 6", "\"params\": 6, \"pan_backlash_rad\": 0.5"); }, "mast.json", 0,
     "pan_backlash_rad", "must be within ±0.1 rad"},
    {"mast_covariance_not_6x6", [](Files& f) { replace(f, "mast.json", matrix(6, 6, 1e-6), matrix(5, 6, 1e-6)); }, "mast.json", 0,
     "covariance", "must be 6x6"},
    {"mast_model_outside", [](Files& f) { replace(f, "mast.json", "\"masthead/navcam_left.cahvor\"", "\"/etc/navcam_left.cahvor\""); },
     "mast.json", 0, "cameras.navcam_left", "must be a path inside the calibration folder"},
    {"mast_camera_without_mast", [](Files& f) { f.erase("mast.json"); }, "mast.json", 0, "mast.json", "missing: a mast camera's calibrated model needs the mast calibration"},
    {"mast_camera_without_masthead_model", [](Files& f) { replace(f, "mast.json", "\"navcam_left\": \"masthead", "\"navcam_right\": \"masthead"); },
     "mast.json", 0, "cameras.navcam_left", "missing: no masthead model for this camera"},
    {"body_camera_not_a_body_camera",
     [](Files& f) {
       replace(f, "mast.json", "\"cameras\": {", "\"body_cameras\": {\"navcam_left\": \"masthead/navcam_left.cahvor\"}, \"cameras\": {");
     },
     "mast.json", 0, "body_cameras.navcam_left", "not a body camera of cameras.json"},
    {"body_camera_model_missing",
     [](Files& f) { replace(f, "mast.json", "\"cameras\": {", "\"body_cameras\": {\"hazcam_left\": \"body/hazcam_left.cahvore\"}, \"cameras\": {"); },
     "body/hazcam_left.cahvore", 0, "file", "cannot be opened"},
    {"camera_not_in_rig",
     [](Files& f) {
       replace(f, "cameras.json", "\"hazcam_left\": {", "\"wheelcam\": {");
       replace(f, "cameras_covariance.json", "\"hazcam_left\"", "\"wheelcam\"");
     },
     "cameras.json", 0, "cameras.wheelcam", "not a camera of the rig"},
};

class CalibrationFolder : public FolderTest {};

TEST_F(CalibrationFolder, LoadsTheValidBase) {
  write(valid_folder());
  const auto cams = read_camera_calibration(dir_);
  ASSERT_EQ(cams.size(), 2u);
  EXPECT_EQ(cams[0].cross_covariance.at("navcam_left").rows(), 21);
  // The rover's belief has none of the nominal rig's mechanics, and no backlash without one.
  rover::Rig nominal = rover::default_rig();
  nominal.mechanics.sag = 3e-4;
  const rover::Rig rig = load_calibration(dir_, nominal);
  EXPECT_EQ(rig.mast.translation.x(), 0.1);
  EXPECT_FALSE(rig.mechanics.active());
}

// A fitted backlash goes into mast.json and comes back as the belief's only mechanics; without one
// mast.json has no such field (the plain joint model's files keep their bytes).
TEST_F(CalibrationFolder, TheFittedBacklashRoundTrips) {
  write(valid_folder());
  CalibratedMast m = read_mast_calibration(dir_);
  EXPECT_EQ(mast_calibration_files(m).at("mast.json").find("pan_backlash_rad"), std::string::npos);
  m.pan_backlash = 2.9e-4;
  for (const auto& [rel, text] : mast_calibration_files(m)) std::ofstream(dir_ / rel) << text;
  EXPECT_DOUBLE_EQ(read_mast_calibration(dir_).pan_backlash, 2.9e-4);
  const rover::Rig rig = load_calibration(dir_, rover::default_rig());
  EXPECT_DOUBLE_EQ(rig.mechanics.pan_backlash, 2.9e-4);
  rover::MastMechanics only;
  only.pan_backlash = 2.9e-4;
  EXPECT_EQ(rig.mechanics.physical(0.1, 0.2, 1).pan, only.physical(0.1, 0.2, 1).pan);
  EXPECT_EQ(rig.mechanics.physical(0.1, 0.2, 1).tilt, 0.2);
}

// A body camera that the mast calibration placed in its session's frame (mast.json body_cameras)
// is loaded as placed, not as cameras.json has it; the files round-trip.
TEST_F(CalibrationFolder, APlacedBodyCameraReplacesItsOwnFrameModel) {
  write(valid_folder());
  CalibratedMast m = read_mast_calibration(dir_);
  EXPECT_TRUE(m.body_in_rover.empty());
  const camera::CameraModel own = rover::default_rig().camera("hazcam_left").model;
  const camera::CameraModel placed = camera::move_model(own, geometry::Rigid3::from_translation(geometry::Vec3d(0.001, -0.002, 0)));
  m.body_in_rover["hazcam_left"] = placed;
  const auto files = mast_calibration_files(m);
  EXPECT_NE(files.at("mast.json").find("\"body_cameras\""), std::string::npos);
  for (const auto& [rel, text] : files) {
    fs::create_directories((dir_ / rel).parent_path());
    std::ofstream(dir_ / rel) << text;
  }
  const rover::Rig rig = load_calibration(dir_, rover::default_rig());
  EXPECT_LT((rig.camera("hazcam_left").model.c() - placed.c()).norm(), 1e-12);
  EXPECT_GT((rig.camera("hazcam_left").model.c() - own.c()).norm(), 1e-3);
}

TEST_F(CalibrationFolder, RefusesEachDefectNamingFileAndField) {
  expect_refused(valid_folder(), kBad, [](const fs::path& d) { load_calibration(d, rover::default_rig()); });
}

}  // namespace
}  // namespace mastsim::calib
