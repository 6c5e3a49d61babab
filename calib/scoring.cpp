#include "calib/scoring.hpp"

#include <cmath>

#include <Eigen/Geometry>

#include "calib/ceres_util.hpp"

namespace mastsim::calib {

namespace {

// Residual of one grid point under the alignment (angle-axis, translation).
struct AlignCost {
  const Projector* proj;
  GridPoint g;
  bool operator()(const double* w, const double* t, double* res) const {
    double p[3];
    const double x[3] = {g.p.x(), g.p.y(), g.p.z()};
    ceres::AngleAxisRotatePoint(w, x, p);
    const auto q = (*proj)(Vec3d(p[0] + t[0], p[1] + t[1], p[2] + t[2]));
    if (!q) return false;
    res[0] = (*q)[0] - g.q[0];
    res[1] = (*q)[1] - g.q[1];
    return true;
  }
};

}  // namespace

Projector projector(const camera::CameraModel& m) {
  return [m](const Vec3d& p) { return camera::project(m, p); };
}

std::vector<GridPoint> truth_grid(const camera::CameraModel& truth, int nx, int ny) {
  static const double ranges[] = {1, 1.5, 2, 3, 5, 7, 10, 14, 20};
  std::vector<GridPoint> out;
  for (int j = 0; j < ny; ++j) {
    for (int i = 0; i < nx; ++i) {
      const Vec2d q((truth.width - 1) * i / double(nx - 1), (truth.height - 1) * j / double(ny - 1));
      const auto ray = camera::unproject(truth, q);
      if (!ray) continue;
      for (const double r : ranges) out.push_back({ray->origin + r * ray->direction, q});
    }
  }
  return out;
}

ProjectionScore score_projection(const Projector& calibrated, const std::vector<GridPoint>& grid, const Rigid3& t) {
  ProjectionScore s;
  double sum = 0;
  for (const auto& g : grid) {
    const auto q = calibrated(t * g.p);
    if (!q || !q->allFinite()) {
      ++s.failed;
      continue;
    }
    const double e = (*q - g.q).norm();
    sum += e * e;
    s.max_px = std::max(s.max_px, e);
    ++s.points;
  }
  s.rms_px = s.points ? std::sqrt(sum / s.points) : 0;
  return s;
}

Rigid3 align_frames(const std::vector<Projector>& calibrated, const std::vector<std::vector<GridPoint>>& grids) {
  double w[3] = {0, 0, 0}, t[3] = {0, 0, 0};
  ceres::Problem problem;
  for (size_t c = 0; c < calibrated.size(); ++c) {
    for (const auto& g : grids[c]) {
      if (!calibrated[c](g.p)) continue;
      problem.AddResidualBlock(
          new ceres::NumericDiffCostFunction<AlignCost, ceres::CENTRAL, 2, 3, 3>(new AlignCost{&calibrated[c], g}), nullptr, w, t);
    }
  }
  if (problem.NumResidualBlocks() == 0) return Rigid3::identity();
  ceres::Solver::Options opt;
  opt.linear_solver_type = ceres::DENSE_QR;
  opt.max_num_iterations = 50;
  opt.function_tolerance = 1e-12;
  opt.parameter_tolerance = 1e-12;
  ceres::Solver::Summary summary;
  ceres::Solve(opt, &problem, &summary);
  Rigid3 out;
  ceres::AngleAxisToRotationMatrix(w, ceres::ColumnMajorAdapter3x3(out.rotation.data()));
  out.translation = Vec3d(t[0], t[1], t[2]);
  return out;
}

RigidError rigid_error(const Rigid3& t) {
  const Eigen::AngleAxisd aa(t.rotation);
  return {t.translation * 1e3, aa.axis() * aa.angle() * 1e3};
}

}  // namespace mastsim::calib
