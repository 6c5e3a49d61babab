#include "harness/calib_scoring.hpp"

#include <cmath>

#include <Eigen/Geometry>

#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wshadow"
#pragma GCC diagnostic ignored "-Wpedantic"
#include <ceres/ceres.h>
#include <ceres/rotation.h>
#pragma GCC diagnostic pop

#include "camera/model_file.hpp"
#include "camera/move.hpp"
#include "core/error.hpp"
#include "io/json.hpp"

namespace mastsim::harness {
namespace fs = std::filesystem;
using io::json;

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

camera::CameraModel DatasetTruth::model_in_rover(const io::Dataset& ds, const std::string& camera, size_t item) const {
  const auto m = model_in_mount.find(camera);
  if (m == model_in_mount.end()) throw InputError((ds.dir / "truth" / "rig.json").string(), 0, "models", "no true model of " + camera);
  if (ds.camera(camera).mount == rover::Mount::body) return m->second;
  return camera::move_model(m->second, mast.rover_from_masthead(items[item].pan, items[item].tilt));
}

std::map<std::string, DatasetTruth::Dot> DatasetTruth::dots(const io::Dataset& ds, size_t item,
                                                           const std::string& camera) const {
  const std::string file = (ds.dir / "truth" / ds.items[item].id / (camera + ".json")).string();
  const json j = io::read_json_file(file);
  const io::JsonNode features = io::JsonNode(j, "", file).at("features");
  const Rigid3 rover_from_site = items[item].site_from_rover.inverse();
  std::map<std::string, Dot> out;
  for (size_t k = 0; k < features.size(); ++k) {
    const io::JsonNode f = features.at(k);
    if (f.at("kind").string() != "dot" || !f.boolean("visible", false) || !f.boolean("in_frame", false) ||
        f.at("uv").raw().is_null()) {
      continue;
    }
    const io::JsonNode uv = f.at("uv");
    out[f.at("id").string()] = {Vec2d(uv.at(size_t{0}).number(), uv.at(size_t{1}).number()), rover_from_site * f.at("xyz").vec3()};
  }
  return out;
}

DatasetTruth read_truth(const io::Dataset& ds) {
  DatasetTruth t;
  const std::string rig = (ds.dir / "truth" / "rig.json").string();
  const json j = io::read_json_file(rig);
  const io::JsonNode root(j, "", rig);
  const io::JsonNode m = root.at("mast");
  t.mast.translation = m.at("translation_m").vec3();
  t.mast.rotation = m.at("rotation_rad").vec3();
  t.mast.pan_offset = m.at("pan_offset_rad").number();
  t.mast.tilt_offset = m.at("tilt_offset_rad").number();
  const io::JsonNode prisms = root.at("prisms_in_rover_m");
  for (size_t k = 0; k < prisms.size(); ++k) t.prisms_in_rover.push_back(prisms.at(k).vec3());
  t.site_from_station = root.at("site_from_station").rigid();
  const io::JsonNode models = root.at("models");
  models.require_object();
  for (auto it = models.raw().begin(); it != models.raw().end(); ++it) {
    t.model_in_mount[it.key()] = camera::read_model_file(ds.dir / "truth" / models.at(it.key().c_str()).string());
  }
  for (const auto& it : ds.items) {
    const std::string file = (ds.dir / "truth" / it.id / "item.json").string();
    const json ij = io::read_json_file(file);
    const io::JsonNode n(ij, "", file);
    t.items.push_back({n.at("site_from_rover").rigid(), n.at("pan_rad").number(), n.at("tilt_rad").number()});
  }
  return t;
}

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

}  // namespace mastsim::harness
