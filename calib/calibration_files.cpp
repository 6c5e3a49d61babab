#include "calib/calibration_files.hpp"

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "camera/model_file.hpp"
#include "camera/move.hpp"
#include "core/error.hpp"

namespace mastsim::calib {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr int kFormat = 1;

json vec_json(const Vec3d& v) { return {v.x(), v.y(), v.z()}; }

json rigid_json(const Rigid3& t) {
  json r = json::array();
  for (int i = 0; i < 3; ++i) r.push_back({t.rotation(i, 0), t.rotation(i, 1), t.rotation(i, 2)});
  return {{"rotation", r}, {"translation", vec_json(t.translation)}};
}

std::string mount_name(rover::Mount m) { return m == rover::Mount::masthead ? "masthead" : "body"; }

json read_json(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) throw InputError(p.string(), 0, p.filename().string(), "cannot be read (missing?)");
  std::ostringstream ss;
  ss << in.rdbuf();
  try {
    return json::parse(ss.str());
  } catch (const json::exception& e) {
    throw InputError(p.string(), 0, "json", std::string("not valid JSON: ") + e.what());
  }
}

double number(const json& j, const fs::path& file, const std::string& path) {
  if (!j.is_number() || !std::isfinite(j.get<double>())) throw InputError(file.string(), 0, path, "must be a finite number");
  return j.get<double>();
}

const json& member(const json& j, const std::string& key, const fs::path& file, const std::string& path) {
  if (!j.is_object() || !j.contains(key)) throw InputError(file.string(), 0, path.empty() ? key : path + "." + key, "missing");
  return j.at(key);
}

Vec3d vec3(const json& j, const fs::path& file, const std::string& path) {
  if (!j.is_array() || j.size() != 3) throw InputError(file.string(), 0, path, "must be [x, y, z]");
  return {number(j[0], file, path), number(j[1], file, path), number(j[2], file, path)};
}

// A model file named in a JSON file, relative to the calibration folder, kept inside it.
camera::CameraModel model_at(const fs::path& dir, const json& j, const fs::path& file, const std::string& path) {
  if (!j.is_string()) throw InputError(file.string(), 0, path, "must be a model file name");
  const fs::path rel(j.get<std::string>());
  if (rel.is_absolute() || rel.lexically_normal().string().rfind("..", 0) == 0) {
    throw InputError(file.string(), 0, path, "must be a path inside the calibration folder");
  }
  return camera::read_model_file(dir / rel);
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
    fr.push_back({{"rover_from_station", rigid_json(f.rover_from_station)}, {"prism_rms_residual_m", f.rms_residual_m},
                  {"prism_shots", f.shots}, {"items", f.items}});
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
  json cov = json::array();
  for (int i = 0; i < 6; ++i) {
    json row = json::array();
    for (int j = 0; j < 6; ++j) row.push_back(m.covariance(i, j));
    cov.push_back(row);
  }
  files["mast.json"] = json{{"mastsim_mast", kFormat},
                            {"params", m.params},
                            {"translation_m", vec_json(m.mast.translation)},
                            {"rotation_rad", vec_json(m.mast.rotation)},
                            {"pan_offset_rad", m.mast.pan_offset},
                            {"tilt_offset_rad", m.mast.tilt_offset},
                            {"covariance", cov},
                            {"covariance_order", {"t_xm", "t_ym", "t_zm", "theta_xm", "theta_ym", "theta_zm"}},
                            {"cameras", cams}}
                           .dump(1) +
                       "\n";
  return files;
}

std::vector<CalibratedCamera> read_camera_calibration(const fs::path& dir) {
  const fs::path file = dir / "cameras.json";
  const json j = read_json(file);
  if (!member(j, "mastsim_calibration", file, "").is_number_integer() || j["mastsim_calibration"].get<int>() != kFormat) {
    throw InputError(file.string(), 0, "mastsim_calibration", "not a calibration file of this format version");
  }
  const json& cams = member(j, "cameras", file, "");
  if (!cams.is_object() || cams.empty()) throw InputError(file.string(), 0, "cameras", "must name at least one camera");
  std::vector<CalibratedCamera> out;
  for (auto it = cams.begin(); it != cams.end(); ++it) {
    const std::string path = "cameras." + it.key();
    CalibratedCamera c;
    c.name = it.key();
    const json& mount = member(it.value(), "mount", file, path);
    if (mount != "masthead" && mount != "body") throw InputError(file.string(), 0, path + ".mount", "must be 'masthead' or 'body'");
    c.mount = mount == "masthead" ? rover::Mount::masthead : rover::Mount::body;
    c.pan = number(member(it.value(), "pan_rad", file, path), file, path + ".pan_rad");
    c.tilt = number(member(it.value(), "tilt_rad", file, path), file, path + ".tilt_rad");
    c.model_in_rover = model_at(dir, member(it.value(), "model", file, path), file, path + ".model");
    const json& f = member(it.value(), "rover_frame", file, path);
    const json& frames = member(j, "rover_frames", file, "");
    if (!f.is_number_integer() || !frames.is_array() || f.get<int>() < 0 || f.get<size_t>() >= frames.size()) {
      throw InputError(file.string(), 0, path + ".rover_frame", "must index rover_frames");
    }
    const std::string fp = "rover_frames[" + std::to_string(f.get<int>()) + "].rover_from_station";
    const json& t = member(frames[f.get<size_t>()], "rover_from_station", file, "rover_frames");
    const json& rot = member(t, "rotation", file, fp);
    if (!rot.is_array() || rot.size() != 3) throw InputError(file.string(), 0, fp + ".rotation", "must be 3x3");
    for (int r = 0; r < 3; ++r) {
      const Vec3d row = vec3(rot[static_cast<size_t>(r)], file, fp + ".rotation");
      c.rover_from_station.rotation.row(r) = row.transpose();
    }
    c.rover_from_station.translation = vec3(member(t, "translation", file, fp), file, fp + ".translation");
    out.push_back(std::move(c));
  }
  return out;
}

CalibratedMast read_mast_calibration(const fs::path& dir) {
  const fs::path file = dir / "mast.json";
  const json j = read_json(file);
  if (!member(j, "mastsim_mast", file, "").is_number_integer() || j["mastsim_mast"].get<int>() != kFormat) {
    throw InputError(file.string(), 0, "mastsim_mast", "not a mast calibration file of this format version");
  }
  CalibratedMast m;
  const json& params = member(j, "params", file, "");
  if (params != 6 && params != 4) throw InputError(file.string(), 0, "params", "must be 6 or 4");
  m.params = params.get<int>();
  m.mast.translation = vec3(member(j, "translation_m", file, ""), file, "translation_m");
  m.mast.rotation = vec3(member(j, "rotation_rad", file, ""), file, "rotation_rad");
  m.mast.pan_offset = number(member(j, "pan_offset_rad", file, ""), file, "pan_offset_rad");
  m.mast.tilt_offset = number(member(j, "tilt_offset_rad", file, ""), file, "tilt_offset_rad");
  const json& cov = member(j, "covariance", file, "");
  if (!cov.is_array() || cov.size() != 6) throw InputError(file.string(), 0, "covariance", "must be 6x6");
  for (int r = 0; r < 6; ++r) {
    if (!cov[static_cast<size_t>(r)].is_array() || cov[static_cast<size_t>(r)].size() != 6) {
      throw InputError(file.string(), 0, "covariance", "must be 6x6");
    }
    for (int c = 0; c < 6; ++c) m.covariance(r, c) = number(cov[static_cast<size_t>(r)][static_cast<size_t>(c)], file, "covariance");
  }
  const json& cams = member(j, "cameras", file, "");
  if (!cams.is_object()) throw InputError(file.string(), 0, "cameras", "must be an object");
  for (auto it = cams.begin(); it != cams.end(); ++it) m.model_in_masthead[it.key()] = model_at(dir, it.value(), file, "cameras." + it.key());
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
      rc->model = c.model_in_rover;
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
  return rig;
}

}  // namespace mastsim::calib
