#pragma once
// Scoring calibrations against a dataset's truth/ (docs/calibration.md): errors in pixels over a
// dense grid of 3-D points covering each camera's whole image at 1–20 m, before and after
// removing one rigid rover-frame error shared by the cameras calibrated in one rover frame; mast
// parameter errors in mm and mrad; the rover frame's own error.
#include <filesystem>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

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

// Maps a rover-frame point to a pixel; no value where the model has no image of it.
using Projector = std::function<std::optional<Vec2d>(const Vec3d&)>;
Projector projector(const camera::CameraModel& m);

// Points covering a true camera's image: the rays of a grid of pixels (corners and edges
// included) at ranges 1, 1.5, 2, 3, 5, 7, 10, 14, 20 m, with their exact pixels.
struct GridPoint {
  Vec3d p;
  Vec2d q;
};
std::vector<GridPoint> truth_grid(const camera::CameraModel& truth, int nx = 17, int ny = 13);

struct ProjectionScore {
  double rms_px = 0, max_px = 0;
  int points = 0;
  int failed = 0;  // grid points the calibrated model could not project
};
// rms and max of |projector(T·p) − q| over the grid.
ProjectionScore score_projection(const Projector& calibrated, const std::vector<GridPoint>& grid,
                                 const Rigid3& estimated_from_true = Rigid3::identity());

// The one rigid transform (calibrated rover frame from true rover frame) that best aligns several
// calibrated cameras with their truth (least squares over all their grid points; Ceres).
Rigid3 align_frames(const std::vector<Projector>& calibrated, const std::vector<std::vector<GridPoint>>& grids);

// A transform's size: translation in mm and rotation vector in mrad.
struct RigidError {
  Vec3d translation_mm{0, 0, 0};
  Vec3d rotation_mrad{0, 0, 0};
};
RigidError rigid_error(const Rigid3& t);

}  // namespace mastsim::harness
