#pragma once
// Scoring calibrations against a dataset's truth/ (docs/calibration.md): what truth/ holds, read
// with errors naming file and field; the pixel and rigid-error measures are calib/scoring.hpp.
#include <filesystem>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "calib/scoring.hpp"
#include "camera/camera_model.hpp"
#include "geometry/rigid.hpp"
#include "io/dataset_reader.hpp"
#include "rover/rig.hpp"

namespace mastsim::harness {

using geometry::Rigid3;
using geometry::Vec3d;
using Vec2d = Eigen::Vector2d;

// What truth/ holds, read with errors naming file and field.
struct DatasetTruth {
  rover::MastParams mast;
  std::vector<Vec3d> prisms_in_rover;
  Rigid3 site_from_station;
  std::map<std::string, camera::CameraModel> model_in_mount;  // truth/models/
  struct Item {
    Rigid3 site_from_rover;
    double pan = 0, tilt = 0;  // true joints
  };
  std::vector<Item> items;  // dataset order
  // The true rover_from_station of an item.
  Rigid3 rover_from_station(size_t item) const { return items[item].site_from_rover.inverse() * site_from_station; }
  // A camera's true model in the rover frame at an item's true joints.
  camera::CameraModel model_in_rover(const io::Dataset& ds, const std::string& camera, size_t item) const;
  // Exact image positions of dot features in one image: "board/dot/row/col" -> uv (visible and
  // in frame only), and their true rover-frame positions.
  struct Dot {
    Vec2d uv;
    Vec3d p_in_rover;
  };
  std::map<std::string, Dot> dots(const io::Dataset& ds, size_t item, const std::string& camera) const;
};

DatasetTruth read_truth(const io::Dataset& ds);

using calib::align_frames;
using calib::GridPoint;
using calib::Projector;
using calib::ProjectionScore;
using calib::projector;
using calib::rigid_error;
using calib::RigidError;
using calib::score_projection;
using calib::truth_grid;

}  // namespace mastsim::harness
