#include "calib/calibration_files.hpp"

#include <algorithm>
#include <cmath>

#include "camera/model_file.hpp"
#include "camera/move.hpp"
#include "core/error.hpp"
#include "io/json.hpp"

namespace mastsim::calib {
namespace fs = std::filesystem;
using io::json;

namespace {

constexpr int kFormat = 1;

using io::JsonNode;
using io::rigid_json;
using io::vec_json;

std::string mount_name(rover::Mount m) { return m == rover::Mount::masthead ? "masthead" : "body"; }

// A model file named in a JSON file, relative to the calibration folder, kept inside it.
camera::CameraModel model_at(const fs::path& dir, const JsonNode& n) {
  const fs::path rel(n.string());
  if (rel.is_absolute() || rel.lexically_normal().string().rfind("..", 0) == 0) n.fail("must be a path inside the calibration folder");
  return camera::read_model_file(dir / rel);
}

// A calibration folder's JSON file, read, checked to be an object of this format version (its
// field `key`). JsonNode keeps references to the text and the name, so they live here.
struct JsonFile {
  std::string name;
  json j;
  JsonNode root() const { return JsonNode(j, "", name); }
};

JsonFile read_versioned(const fs::path& path, const char* key, const std::string& what) {
  JsonFile f{path.string(), {}};
  f.j = io::read_json_file(f.name);
  const JsonNode root = f.root();
  root.require_object();
  if (root.at(key).integer(0, 1000) != kFormat) root.at(key).fail("not " + what + " of this format version");
  return f;
}

}  // namespace

std::map<std::string, std::string> camera_calibration_files(const std::vector<CameraCalibration>& cameras,
                                                            const RoverFrames& frames) {
  std::map<std::string, std::string> files;
  json cams = json::object();
  for (const auto& c : cameras) {
    const std::string rel = c.name + camera::model_extension(c.fit.model);
    files[rel] = camera::format_model(
        c.fit.model, {"mastsim calibration of " + c.name + ", rover frame" +
                      (c.spec.mount == rover::Mount::masthead
                           ? " at pan " + std::to_string(c.pan) + " rad, tilt " + std::to_string(c.tilt) + " rad"
                           : std::string())});
    cams[c.name] = {{"model", rel}, {"mount", mount_name(c.spec.mount)}, {"pan_rad", c.pan}, {"tilt_rad", c.tilt},
                    {"rover_frame", c.frame}, {"points", c.p.size()}, {"images", c.images.size()}};
  }
  json fr = json::array();
  for (const auto& f : frames.frames) {
    json prisms = json::array();
    for (const auto& p : f.prisms) prisms.push_back({{"prism", p.prism}, {"mean_in_station_m", vec_json(p.mean_in_station)}, {"shots", p.shots}});
    fr.push_back({{"rover_from_station", rigid_json(f.rover_from_station)}, {"prism_rms_residual_m", f.rms_residual_m},
                  {"prism_shots", f.shots}, {"items", f.items}, {"prisms", prisms}});
  }
  // The cross-covariances of the cameras fitted together, each pair once (rows: the first).
  json pairs = json::array();
  for (const auto& c : cameras) {
    for (const auto& [other, cov] : c.cross_covariance) {
      if (!(c.name < other)) continue;
      json rows = json::array();
      for (Eigen::Index i = 0; i < cov.rows(); ++i) {
        json row = json::array();
        for (Eigen::Index k = 0; k < cov.cols(); ++k) row.push_back(cov(i, k));
        rows.push_back(std::move(row));
      }
      pairs.push_back({{"rows", c.name}, {"columns", other}, {"covariance", std::move(rows)}});
    }
  }
  if (!pairs.empty()) {
    files["cameras_covariance.json"] = json{{"mastsim_covariance", kFormat},
                                            {"order", "each model's parameters in file order, as its S matrix"},
                                            {"pairs", pairs}}
                                           .dump(1) +
                                       "\n";
  }
  files["cameras.json"] = json{{"mastsim_calibration", kFormat},
                               {"frame", "rover"},
                               {"pixel_convention", camera::kPixelConvention},
                               {"cameras", cams},
                               {"rover_frames", fr}}
                              .dump(1) +
                          "\n";
  return files;
}

std::map<std::string, std::string> mast_calibration_files(const CalibratedMast& m) {
  std::map<std::string, std::string> files;
  json cams = json::object();
  for (const auto& [name, model] : m.model_in_masthead) {
    const std::string rel = "masthead/" + name + camera::model_extension(model);
    files[rel] = camera::format_model(model, {"mastsim mast calibration: " + name + " in the masthead frame"});
    cams[name] = rel;
  }
  json body = json::object();
  for (const auto& [name, model] : m.body_in_rover) {
    const std::string rel = "body/" + name + camera::model_extension(model);
    files[rel] = camera::format_model(model, {"mastsim mast calibration: " + name + " in the mast session's rover frame"});
    body[name] = rel;
  }
  json cov = json::array();
  for (int i = 0; i < 6; ++i) {
    json row = json::array();
    for (int j = 0; j < 6; ++j) row.push_back(m.covariance(i, j));
    cov.push_back(row);
  }
  json mast = {{"mastsim_mast", kFormat},
               {"params", m.params},
               {"translation_m", vec_json(m.mast.translation)},
               {"rotation_rad", vec_json(m.mast.rotation)},
               {"pan_offset_rad", m.mast.pan_offset},
               {"tilt_offset_rad", m.mast.tilt_offset},
               {"covariance", cov},
               {"covariance_order", {"t_xm", "t_ym", "t_zm", "theta_xm", "theta_ym", "theta_zm"}},
               {"cameras", cams}};
  if (m.pan_backlash != 0) mast["pan_backlash_rad"] = m.pan_backlash;
  if (!body.empty()) mast["body_cameras"] = body;
  files["mast.json"] = mast.dump(1) + "\n";
  return files;
}

std::vector<CalibratedCamera> read_camera_calibration(const fs::path& dir) {
  const JsonFile file = read_versioned(dir / "cameras.json", "mastsim_calibration", "a calibration file");
  const JsonNode root = file.root();
  const JsonNode cams = root.at("cameras");
  cams.require_object();
  if (cams.size() == 0) cams.fail("must name at least one camera");
  const JsonNode frames = root.at("rover_frames");
  frames.require_array();
  std::vector<CalibratedCamera> out;
  for (auto it = cams.raw().begin(); it != cams.raw().end(); ++it) {
    const JsonNode c = cams.at(it.key().c_str());
    CalibratedCamera cc;
    cc.name = it.key();
    const std::string mount = c.at("mount").string();
    if (mount != "masthead" && mount != "body") c.at("mount").fail("must be 'masthead' or 'body'");
    cc.mount = mount == "masthead" ? rover::Mount::masthead : rover::Mount::body;
    cc.pan = c.at("pan_rad").number();
    cc.tilt = c.at("tilt_rad").number();
    cc.model_in_rover = model_at(dir, c.at("model"));
    const int f = c.at("rover_frame").integer(0, static_cast<int>(frames.size()) - 1);
    const JsonNode frame = frames.at(static_cast<size_t>(f));
    cc.rover_from_station = frame.at("rover_from_station").rigid();
    if (frame.has("prisms")) {
      const JsonNode prisms = frame.at("prisms");
      prisms.require_array();
      for (size_t i = 0; i < prisms.size(); ++i) {
        const JsonNode p = prisms.at(i);
        cc.frame_prisms.push_back({p.at("prism").integer(0, 1000), p.at("mean_in_station_m").vec3(), p.at("shots").integer(1, 1000000)});
      }
    }
    out.push_back(std::move(cc));
  }
  // The cross-covariances, when the cameras were fitted together.
  const fs::path cov_file = dir / "cameras_covariance.json";
  std::error_code ec;
  if (fs::is_regular_file(cov_file, ec)) {
    const JsonFile cfile = read_versioned(cov_file, "mastsim_covariance", "a covariance file");
    const JsonNode pairs = cfile.root().at("pairs");
    pairs.require_array();
    const auto camera_named = [&](const JsonNode& n) -> CalibratedCamera& {
      for (auto& c : out) {
        if (c.name == n.string()) return c;
      }
      n.fail("not a camera of cameras.json");
    };
    for (size_t i = 0; i < pairs.size(); ++i) {
      const JsonNode pair = pairs.at(i);
      CalibratedCamera& a = camera_named(pair.at("rows"));
      CalibratedCamera& b = camera_named(pair.at("columns"));
      if (&a == &b) pair.at("columns").fail("must name another camera than rows");
      const JsonNode rows = pair.at("covariance");
      rows.require_array();
      const int n = a.model_in_rover.num_params(), m = b.model_in_rover.num_params();
      if (rows.size() != static_cast<size_t>(n)) rows.fail("must have " + std::to_string(n) + " rows");
      Eigen::MatrixXd cov(n, m);
      for (size_t r = 0; r < rows.size(); ++r) {
        const JsonNode row = rows.at(r);
        row.require_array();
        if (row.size() != static_cast<size_t>(m)) row.fail("must have " + std::to_string(m) + " numbers");
        for (size_t k = 0; k < row.size(); ++k) cov(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(k)) = row.at(k).number();
      }
      a.cross_covariance[b.name] = cov;
      b.cross_covariance[a.name] = cov.transpose();
    }
  }
  return out;
}

CalibratedMast read_mast_calibration(const fs::path& dir) {
  const JsonFile file = read_versioned(dir / "mast.json", "mastsim_mast", "a mast calibration file");
  const JsonNode root = file.root();
  CalibratedMast m;
  m.params = root.at("params").integer(4, 6);
  if (m.params == 5) root.at("params").fail("must be 6 or 4");
  m.mast.translation = root.at("translation_m").vec3();
  m.mast.rotation = root.at("rotation_rad").vec3();
  m.mast.pan_offset = root.at("pan_offset_rad").number();
  m.mast.tilt_offset = root.at("tilt_offset_rad").number();
  if (root.has("pan_backlash_rad")) {
    m.pan_backlash = root.at("pan_backlash_rad").number();
    // A drive's lost motion is a few milliradians at most; a tenth of a radian is no backlash.
    if (std::abs(m.pan_backlash) > 0.1) root.at("pan_backlash_rad").fail("must be within ±0.1 rad (a drive's lost motion)");
  }
  const JsonNode cov = root.at("covariance");
  cov.require_array();
  if (cov.size() != 6) cov.fail("must be 6x6");
  for (size_t r = 0; r < 6; ++r) {
    const JsonNode row = cov.at(r);
    row.require_array();
    if (row.size() != 6) row.fail("must be 6 numbers");
    for (size_t c = 0; c < 6; ++c) m.covariance(static_cast<int>(r), static_cast<int>(c)) = row.at(c).number();
  }
  const JsonNode cams = root.at("cameras");
  cams.require_object();
  for (auto it = cams.raw().begin(); it != cams.raw().end(); ++it) m.model_in_masthead[it.key()] = model_at(dir, cams.at(it.key().c_str()));
  if (root.has("body_cameras")) {
    const JsonNode body = root.at("body_cameras");
    body.require_object();
    for (auto it = body.raw().begin(); it != body.raw().end(); ++it) m.body_in_rover[it.key()] = model_at(dir, body.at(it.key().c_str()));
  }
  return m;
}

rover::Rig load_calibration(const fs::path& dir, const rover::Rig& nominal) {
  rover::Rig rig = nominal;
  const auto cams = read_camera_calibration(dir);
  std::error_code ec;
  const bool has_mast = fs::is_regular_file(dir / "mast.json", ec);
  CalibratedMast mast;
  if (has_mast) {
    mast = read_mast_calibration(dir);
    rig.mast = mast.mast;
  }
  // The rover's belief: its kinematic model, with the pan's lost motion when the calibration
  // fitted one, and none of the true rover's other mechanics.
  rig.mechanics = {};
  rig.mechanics.pan_backlash = mast.pan_backlash;
  auto find = [&](const std::string& name) -> rover::RigCamera* {
    for (auto& c : rig.cameras) {
      if (c.name == name) return &c;
    }
    return nullptr;
  };
  for (const auto& c : cams) {
    rover::RigCamera* rc = find(c.name);
    if (!rc) throw InputError((dir / "cameras.json").string(), 0, "cameras." + c.name, "not a camera of the rig");
    if (c.mount == rover::Mount::body) {
      const auto placed = mast.body_in_rover.find(c.name);
      rc->model = placed != mast.body_in_rover.end() ? placed->second : c.model_in_rover;
      continue;
    }
    if (!has_mast) {
      throw InputError((dir / "mast.json").string(), 0, "mast.json",
                       "missing: a mast camera's calibrated model needs the mast calibration (mastsim calibrate mast)");
    }
    const auto m = mast.model_in_masthead.find(c.name);
    if (m == mast.model_in_masthead.end()) {
      throw InputError((dir / "mast.json").string(), 0, "cameras." + c.name, "missing: no masthead model for this camera");
    }
    rc->model = m->second;
  }
  for (const auto& [name, model] : mast.body_in_rover) {
    const bool body = std::any_of(cams.begin(), cams.end(), [&](const CalibratedCamera& c) { return c.name == name && c.mount == rover::Mount::body; });
    if (!body) throw InputError((dir / "mast.json").string(), 0, "body_cameras." + name, "not a body camera of cameras.json");
  }
  return rig;
}

}  // namespace mastsim::calib
