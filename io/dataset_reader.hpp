#pragma once
// Reading a dataset as a solver sees it (docs/dataset.md): everything outside truth/. The joint
// log and the total-station file are the CSVs; cameras, prisms and instruments come from rig.json;
// each item's cameras and board drawings from its record in items/. Any malformed or missing
// piece throws InputError naming the file, the line (CSV) and the field.
#include <filesystem>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "camera/camera_model.hpp"
#include "rover/rig.hpp"

namespace mastsim::io {

using geometry::Vec3d;

struct DatasetCamera {
  std::string name;
  rover::Mount mount = rover::Mount::masthead;
  camera::ModelKind kind = camera::ModelKind::cahvor;
  int width = 0, height = 0;
  int cahvore_type = 2;          // CAHVORE only: 1 perspective, 2 fish-eye, 3 general
  double cahvore_parameter = 0;  // CAHVORE type 3 linearity
};

struct StationShot {
  std::string target;  // "b0/tape/1", "prism/2", "brick/tape/0"
  std::string kind;    // "tape" or "prism"
  Vec3d xyz_in_station{0, 0, 0};
};

// A calibration board's drawing: its dot grid, tag and tape positions in the board frame
// (docs/scene.md "Boards"); not its pose.
struct BoardDrawing {
  std::string name;
  int tag_id = 0;
  int rows = 10, cols = 10;
  double spacing = 0.05, dot_diameter = 0.025, margin = 0.10, tag_size = 0.08;
  std::map<std::string, Vec3d> tapes_in_board;  // total-station target id -> position
  Vec3d dot_in_board(int row, int col) const {
    return {(col - (cols - 1) / 2.0) * spacing, (row - (rows - 1) / 2.0) * spacing, 0};
  }
};

struct DatasetItem {
  std::string id;
  std::vector<std::string> cameras;
  double pan = 0, tilt = 0;  // encoder readings (joints.csv) of the item's first mast pose
  // An item that re-points the mast (its record's "repoint"): these cameras were exposed at a
  // second pose, read as repoint_pan, repoint_tilt.
  std::vector<std::string> repointed;
  double repoint_pan = 0, repoint_tilt = 0;
  std::vector<StationShot> shots;
  std::vector<BoardDrawing> boards;
  // The prism survey its rover frame comes from (the record's "survey"; empty: the dataset's one
  // survey). Items of different surveys never share a rover frame.
  std::string survey;

  bool is_repointed(const std::string& camera) const;
  // The joint readings `camera` was exposed at.
  std::pair<double, double> joints(const std::string& camera) const {
    return is_repointed(camera) ? std::pair{repoint_pan, repoint_tilt} : std::pair{pan, tilt};
  }

  // The board drawing named `name`; std::out_of_range when the item has none (callers look up
  // boards they found in the item).
  const BoardDrawing& board(const std::string& name) const;
};

struct Dataset {
  std::filesystem::path dir;
  std::string plan;  // the plan's name
  uint64_t seed = 0;
  bool noise = true;
  std::string profile = "default";  // the error profile: off, default or rocky8 (docs/errors.md)
  std::vector<DatasetCamera> cameras;
  std::vector<Vec3d> prisms_cad;  // rover frame
  double station_noise_m = 0;
  double pan_resolution = 0, tilt_resolution = 0;  // encoder steps, radians
  double pan_noise = 0, tilt_noise = 0;            // encoder reading noise before quantisation (σ, radians)
  double pan_min = -3, pan_max = 3, tilt_min = -1.4, tilt_max = 0.7;  // joint limits, radians
  std::vector<DatasetItem> items;

  // Throws InputError naming rig.json when `name` is not one of the cameras.
  const DatasetCamera& camera(const std::string& name) const;
  std::filesystem::path image_path(const DatasetItem& item, const std::string& camera) const {
    return dir / "images" / item.id / (camera + ".png");
  }
  bool has_truth() const;
};

// Reads and checks a finished dataset (manifest.json present; every listed image exists).
Dataset read_dataset(const std::filesystem::path& dir);

}  // namespace mastsim::io
