#pragma once
// Scoring a calibrated camera model against a true one in meaningful units: the pixel distance
// between their projections over a dense grid of 3-D points covering the true camera's whole
// image at 1–20 m, before and after removing one rigid frame error shared by several cameras
// (least squares over all their grid points), and a rigid transform's size in mm and mrad.
// Used by the harness to score against a dataset's truth and by tests on synthetic data.
#include <functional>
#include <optional>
#include <vector>

#include "camera/camera_model.hpp"
#include "geometry/rigid.hpp"

namespace mastsim::calib {

using geometry::Rigid3;
using geometry::Vec3d;
using Vec2d = Eigen::Vector2d;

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

}  // namespace mastsim::calib
