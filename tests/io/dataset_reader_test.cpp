// io/dataset_reader: a small valid dataset read back, then one defect at a time, each refused
// with an InputError naming the file, the line (CSV) and the field (docs/errors.md, "Bad input
// the project refuses").
#include "io/dataset_reader.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "core/error.hpp"
#include "tests/folder_test_util.hpp"

namespace mastsim::io {
namespace {

namespace fs = std::filesystem;
using namespace folder_test;

// One item "a" seen by one camera, one board, one surveyed tape.
Files valid_dataset() {
  return {
      {"dataset.json", R"({"mastsim_dataset": 1, "plan": {"name": "p"}, "seed": 1, "noise": "off", "items": ["a"]})"},
      {"manifest.json", "{}"},
      {"rig.json", R"({"cameras": [{"name": "cam", "mount": "masthead", "kind": "CAHVOR", "width": 64, "height": 48}],
        "prisms_cad_m": [[0, 0, 0], [1, 0, 0], [0, 1, 0]], "total_station": {"noise_m": 0.002},
        "encoders": {"pan_resolution_rad": 1e-4, "tilt_resolution_rad": 1e-4, "pan_limits_rad": [-3, 3],
                     "tilt_limits_rad": [-1.4, 0.7]}})"},
      {"items/a.json", R"({"cameras": ["cam"], "boards": [{"name": "b", "tag_id": 0, "rows": 3, "cols": 3,
        "spacing_m": 0.1, "dot_diameter_m": 0.05, "margin_m": 0.1, "tag_size_m": 0.08,
        "tapes_in_board_m": {"b/tape/0": [0, 0, 0], "b/tape/1": [1, 0, 0], "b/tape/2": [0, 1, 0]}}]})"},
      {"images/a/cam.png", ""},
      {"joints.csv", "item,camera,pan_rad,tilt_rad\na,cam,0.1,-0.2\n"},
      {"total_station.csv", "item,target,kind,x_m,y_m,z_m\na,b/tape/0,tape,1,2,3\n"},
  };
}



const Defect kBad[] = {
    {"no_identity", [](Files& f) { f.erase("dataset.json"); }, "", 0, "dataset.json", "missing: not a mastsim dataset"},
    {"unfinished", [](Files& f) { f.erase("manifest.json"); }, "manifest.json", 0, "manifest.json", "missing: the dataset is unfinished"},
    {"identity_not_json", [](Files& f) { f["dataset.json"] = "{\"mastsim_dataset\": 1,"; }, "dataset.json", 1, "json", "syntax error"},
    {"future_format", [](Files& f) { replace(f, "dataset.json", "\"mastsim_dataset\": 1", "\"mastsim_dataset\": 2"); },
     "dataset.json", 0, "mastsim_dataset", "unsupported dataset format version"},
    {"unknown_noise", [](Files& f) { replace(f, "dataset.json", "\"off\"", "\"loud\""); }, "dataset.json", 0, "noise", "must be 'default', 'off'"},
    {"no_items", [](Files& f) { replace(f, "dataset.json", "[\"a\"]", "[]"); }, "dataset.json", 0, "items", "must name at least one item"},
    {"item_id_leaves_the_folder", [](Files& f) { replace(f, "dataset.json", "[\"a\"]", "[\"up/../a\"]"); }, "dataset.json", 0,
     "items[0]", "must be a name of letters, digits, '_' and '-'"},
    {"duplicate_item", [](Files& f) { replace(f, "dataset.json", "[\"a\"]", "[\"a\", \"a\"]"); }, "dataset.json", 0, "items[1]", "duplicate item 'a'"},
    {"unknown_camera_kind", [](Files& f) { replace(f, "rig.json", "\"CAHVOR\"", "\"PINHOLE\""); }, "rig.json", 0,
     "cameras[0].kind", "must be CAHV, CAHVOR or CAHVORE"},
    {"camera_name_leaves_the_folder", [](Files& f) { replace(f, "rig.json", "\"cam\"", "\"up/../cam\""); }, "rig.json", 0,
     "cameras[0].name", "must be a name of letters, digits, '_' and '-'"},
    {"duplicate_camera",
     [](Files& f) {
       replace(f, "rig.json", "\"cameras\": [", "\"cameras\": [{\"name\": \"cam\", \"mount\": \"body\", \"kind\": \"CAHV\", \"width\": 64, \"height\": 48}, ");
     },
     "rig.json", 0, "cameras[1].name", "duplicate camera 'cam'"},
    {"camera_too_small", [](Files& f) { replace(f, "rig.json", "\"width\": 64", "\"width\": 8"); }, "rig.json", 0,
     "cameras[0].width", "must be from 16 to 100000"},
    {"two_prisms", [](Files& f) { replace(f, "rig.json", "[[0, 0, 0], [1, 0, 0], [0, 1, 0]]", "[[0, 0, 0], [1, 0, 0]]"); },
     "rig.json", 0, "prisms_cad_m", "needs at least three prisms"},
    {"negative_station_noise", [](Files& f) { replace(f, "rig.json", "0.002", "-0.002"); }, "rig.json", 0,
     "total_station.noise_m", "must be >= 0"},
    {"limits_reversed", [](Files& f) { replace(f, "rig.json", "[-3, 3]", "[3, -3]"); }, "rig.json", 0, "encoders.pan_limits_rad", "must be [min, max] with min < max"},
    {"no_item_record", [](Files& f) { f.erase("items/a.json"); }, "items/a.json", 0, "a.json", "cannot be read (missing?)"},
    {"record_camera_not_in_rig", [](Files& f) { replace(f, "items/a.json", "[\"cam\"]", "[\"other\"]"); }, "items/a.json", 0,
     "cameras[0]", "'other' is not a camera of rig.json"},
    {"record_survey_leaves_the_folder", [](Files& f) { replace(f, "items/a.json", "\"cameras\": [\"cam\"]", "\"cameras\": [\"cam\"], \"survey\": \"a/b\""); },
     "items/a.json", 0, "survey", "must be a name of letters, digits, '_' and '-'"},
    {"missing_image", [](Files& f) { f.erase("images/a/cam.png"); }, "images/a/cam.png", 0, "image", "missing (item 'a', camera 'cam')"},
    {"board_one_row", [](Files& f) { replace(f, "items/a.json", "\"rows\": 3", "\"rows\": 1"); }, "items/a.json", 0,
     "boards[0].rows", "must be from 2 to 1000"},
    {"board_two_tapes", [](Files& f) { replace(f, "items/a.json", ", \"b/tape/2\": [0, 1, 0]", ""); }, "items/a.json", 0,
     "boards[0].tapes_in_board_m", "must name at least three tapes"},
    {"duplicate_board",
     [](Files& f) {
       const std::string& r = f["items/a.json"];
       const size_t b = r.find("{\"name\": \"b\""), e = r.rfind("]}");
       const std::string board = r.substr(b, e - b);
       replace(f, "items/a.json", "\"boards\": [", "\"boards\": [" + board + ", ");
     },
     "items/a.json", 0, "boards[1].name", "board 'b' appears twice"},
    {"joints_bad_header", [](Files& f) { replace(f, "joints.csv", "pan_rad", "pan"); }, "joints.csv", 1, "header", "expected 'item,camera,pan_rad,tilt_rad'"},
    {"joints_empty", [](Files& f) { f["joints.csv"] = ""; }, "joints.csv", 1, "header", "file is empty"},
    {"joints_unknown_item", [](Files& f) { replace(f, "joints.csv", "\na,", "\nz,"); }, "joints.csv", 2, "item", "unknown item 'z'"},
    {"joints_camera_not_in_item", [](Files& f) { replace(f, "joints.csv", ",cam,", ",other,"); }, "joints.csv", 2, "camera", "'other' is not a camera of item 'a'"},
    {"joints_not_a_number", [](Files& f) { replace(f, "joints.csv", "0.1", "zero"); }, "joints.csv", 2, "pan_rad", "'zero' is not a finite number"},
    {"joints_nan", [](Files& f) { replace(f, "joints.csv", "-0.2", "nan"); }, "joints.csv", 2, "tilt_rad", "'nan' is not a finite number"},
    {"joints_infinite", [](Files& f) { replace(f, "joints.csv", "0.1", "1e400"); }, "joints.csv", 2, "pan_rad", "'1e400' is not a finite number"},
    {"joints_three_fields", [](Files& f) { replace(f, "joints.csv", ",-0.2", ""); }, "joints.csv", 2, "columns", "expected 4 fields, found 3"},
    {"joints_second_line", [](Files& f) { f["joints.csv"] += "a,cam,0.1,-0.2\n"; }, "joints.csv", 3, "camera", "a second line for camera 'cam' of item 'a'"},
    {"joints_no_reading", [](Files& f) { f["joints.csv"] = "item,camera,pan_rad,tilt_rad\n"; }, "joints.csv", 0, "item", "no joint reading for camera 'cam' of item 'a'"},
    {"station_unknown_kind", [](Files& f) { replace(f, "total_station.csv", ",tape,", ",laser,"); }, "total_station.csv", 2,
     "kind", "must be 'tape' or 'prism'"},
    {"station_empty_target", [](Files& f) { replace(f, "total_station.csv", "b/tape/0", ""); }, "total_station.csv", 2,
     "target", "empty"},
    {"station_unknown_item", [](Files& f) { replace(f, "total_station.csv", "\na,", "\nq,"); }, "total_station.csv", 2, "item", "unknown item 'q'"},
    {"station_not_a_number", [](Files& f) { replace(f, "total_station.csv", ",3\n", ",3m\n"); }, "total_station.csv", 2,
     "z_m", "'3m' is not a finite number"},
};

class DatasetReader : public FolderTest {};

TEST_F(DatasetReader, ReadsTheValidBase) {
  write(valid_dataset());
  const Dataset ds = read_dataset(dir_);
  ASSERT_EQ(ds.items.size(), 1u);
  EXPECT_EQ(ds.items[0].joints("cam"), (std::pair<double, double>{0.1, -0.2}));
  ASSERT_EQ(ds.items[0].shots.size(), 1u);
  EXPECT_EQ(ds.items[0].boards.at(0).tapes_in_board.size(), 3u);
}

TEST_F(DatasetReader, RefusesEachDefectNamingFileLineAndField) {
  expect_refused(valid_dataset(), kBad, [](const fs::path& d) { read_dataset(d); });
}

}  // namespace
}  // namespace mastsim::io
