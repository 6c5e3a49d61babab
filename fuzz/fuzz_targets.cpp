#include "fuzz/fuzz_targets.hpp"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <set>
#include <string_view>

#include <nlohmann/json.hpp>

#include "calib/calibration_files.hpp"
#include "camera/model_file.hpp"
#include "core/error.hpp"
#include "fuzz/fuzz_files.hpp"
#include "harness/handoff_score.hpp"
#include "io/dataset_reader.hpp"
#include "scenes/gltf.hpp"
#include "scenes/plan.hpp"
#include "scenes/scene.hpp"

namespace mastsim::fuzz {
namespace fs = std::filesystem;

namespace {

[[noreturn]] void finding(const std::string& what) {
  std::fprintf(stderr, "mastsim fuzz finding: %s\n", what.c_str());
  std::fflush(stderr);
  std::abort();
}

// A clean refusal: what the CLI prints after "mastsim: " and before exiting 2, on one line,
// naming the input's file first.
Outcome refused(const InputError& e, const std::string& source) {
  const std::string what = e.what();
  if (what.find('\n') != std::string::npos || what.find('\r') != std::string::npos) finding("a refusal of more than one line: " + what);
  if (what.rfind(source, 0) != 0) finding("a refusal that does not start with the file '" + source + "': " + what);
  if (e.source().empty()) finding("a refusal that names no file: " + what);
  return Outcome::refused;
}

std::string text_of(const uint8_t* data, size_t size) { return std::string(reinterpret_cast<const char*>(data), size); }

void require_finite(const Eigen::Vector3d& v, const std::string& what) {
  if (!v.allFinite()) finding(what + " is not finite");
}

void require_finite(const camera::CameraModel& m, const std::string& what) {
  std::visit(
      [&](const auto& p) {
        for (const auto* v : {&p.c, &p.a, &p.h, &p.v}) require_finite(*v, what);
      },
      m.params);
  if (m.covariance && !m.covariance->allFinite()) finding(what + "'s covariance is not finite");
}

bool same_model(const camera::CameraModel& a, const camera::CameraModel& b) {
  if (a.kind() != b.kind() || a.width != b.width || a.height != b.height) return false;
  if (a.covariance.has_value() != b.covariance.has_value() || (a.covariance && *a.covariance != *b.covariance)) return false;
  if (a.internal_covariance.has_value() != b.internal_covariance.has_value() ||
      (a.internal_covariance && *a.internal_covariance != *b.internal_covariance))
    return false;
  std::vector<double> pa(static_cast<size_t>(a.num_params())), pb(pa.size());
  std::visit([&](const auto& p) { p.to_params(pa.data()); }, a.params);
  std::visit([&](const auto& p) { p.to_params(pb.data()); }, b.params);
  if (pa != pb) return false;
  if (a.kind() == camera::ModelKind::cahvore) {
    const auto& ea = std::get<camera::Cahvore<double>>(a.params);
    const auto& eb = std::get<camera::Cahvore<double>>(b.params);
    return ea.type == eb.type && ea.linearity() == eb.linearity();
  }
  return true;
}

// Truth's promise: every feature of the scene finite, every id once.
void check_features(const scenes::Scene& s) {
  std::set<std::string> ids;
  for (const auto& f : scenes::scene_features(s)) {
    require_finite(f.xyz, "feature " + f.id);
    if (!ids.insert(f.id).second) finding("feature id '" + f.id + "' appears twice in truth");
  }
  for (const auto& cam : s.rover.rig.cameras) require_finite(s.camera_in_site(cam.name, 0, 0), "camera " + cam.name);
}

// Terrain and generated rocks are made while the scene is read: a valid terrain of 4000 x 4000
// cells takes seconds, a generated rock a tenth of one. Scenes with more terrain cells than
// kMaxFuzzTerrainCells a side or more than kMaxFuzzGeneratedRocks generated rocks are declined
// (-1), not run: their cost is the generators', not the parser's.
bool costly_scene(const std::string& text) {
  const nlohmann::json j = nlohmann::json::parse(text, nullptr, false);
  if (j.is_discarded() || !j.is_object()) return false;
  if (j.contains("rocks") && j["rocks"].is_array()) {
    int generated = 0;
    for (const auto& r : j["rocks"]) generated += r.is_object() && r.contains("generate");
    if (generated > kMaxFuzzGeneratedRocks) return true;
  }
  if (!j.contains("terrain") || !j["terrain"].is_object()) return false;
  const nlohmann::json& t = j["terrain"];
  const double size = t.contains("size_m") && t["size_m"].is_number() ? t["size_m"].get<double>() : 20.0;
  const double res = t.contains("resolution_m") && t["resolution_m"].is_number() ? t["resolution_m"].get<double>() : 0.1;
  return res > 0 && size / res > kMaxFuzzTerrainCells;
}

fs::path assets_dir() { return fs::path(MASTSIM_SOURCE_DIR) / "scenes" / "assets"; }

Scratch& scratch() {
  static Scratch s;
  return s;
}

}  // namespace

Outcome model_file(const uint8_t* data, size_t size) {
  const std::string source = "fuzz.cahvor";
  camera::CameraModel m;
  try {
    m = camera::parse_model(std::string_view(reinterpret_cast<const char*>(data), size), source);
  } catch (const InputError& e) {
    return refused(e, source);
  }
  require_finite(m, "the model");
  // docs/model-format.md: what is read is written in the shortest form that reads back exactly.
  const std::string written = camera::format_model(m);
  camera::CameraModel back;
  try {
    back = camera::parse_model(written, "written");
  } catch (const InputError& e) {
    finding(std::string("an accepted model, written, does not read back: ") + e.what());
  }
  if (!same_model(m, back)) finding("an accepted model, written and read back, changed");
  return Outcome::accepted;
}

Outcome scene_json(const uint8_t* data, size_t size) {
  const std::string text = text_of(data, size), source = "fuzz_scene.json";
  if (costly_scene(text)) return Outcome::declined;
  scenes::Scene s;
  try {
    s = scenes::parse_scene(text, source, assets_dir());
  } catch (const InputError& e) {
    return refused(e, source);
  }
  check_features(s);
  return Outcome::accepted;
}

Outcome plan_json(const uint8_t* data, size_t size) {
  static const scenes::Scene scene = scenes::default_scene();
  const std::string source = "fuzz_plan.json";
  scenes::Plan plan;
  try {
    plan = scenes::parse_plan(text_of(data, size), source, scene);
  } catch (const InputError& e) {
    return refused(e, source);
  }
  if (plan.items.empty()) finding("a plan accepted with no item");
  std::set<std::string> ids;
  for (const auto& it : plan.items) {
    if (!ids.insert(it.id).second) finding("item id '" + it.id + "' appears twice");
    for (const std::string& cam : it.cameras) {
      const auto [pan, tilt] = it.joints(cam);
      if (!scene.rover.joints.pan.within_limits(pan) || !scene.rover.joints.tilt.within_limits(tilt))
        finding("item " + it.id + ": joints outside the rig's limits");
    }
    for (const auto& t : it.targets) require_finite(t, "a target of item " + it.id);
    if (it.boards) check_features(scenes::scene_for_item(scene, it));
  }
  return Outcome::accepted;
}

Outcome gltf(const uint8_t* data, size_t size) {
  const auto files = split_files(std::string_view(reinterpret_cast<const char*>(data), size), "model.gltf");
  scratch().write(files);
  const fs::path main = scratch().dir() / (files.empty() ? "model.gltf" : files.front().first);
  scenes::Mesh mesh;
  try {
    mesh = scenes::load_gltf(main);
  } catch (const InputError& e) {
    return refused(e, main.string());
  }
  // A loaded mesh is one the renderer can take: indices in range, finite vertices, one uv per
  // vertex or none, a texture of its stated size. encode_glb checks all of it; read back, the
  // mesh is the same.
  std::string glb;
  try {
    glb = scenes::encode_glb(mesh);
  } catch (const std::invalid_argument& e) {
    finding(std::string("a loaded mesh is not valid: ") + e.what());
  }
  if (!(mesh.base_albedo >= 0 && mesh.base_albedo <= 1)) finding("base albedo outside [0, 1]");
  for (const float a : mesh.texture.albedo)
    if (!(a >= 0 && a <= 1)) finding("a texel's albedo outside [0, 1]");
  scenes::Mesh back;
  try {
    back = scenes::parse_gltf(glb, "encoded", scratch().dir());
  } catch (const InputError& e) {
    finding(std::string("a loaded mesh, encoded, does not load: ") + e.what());
  }
  if (back.positions != mesh.positions || back.indices != mesh.indices || back.uvs != mesh.uvs)
    finding("a loaded mesh, encoded and loaded again, changed");
  return Outcome::accepted;
}

Outcome dataset(const uint8_t* data, size_t size) {
  const auto files = split_files(std::string_view(reinterpret_cast<const char*>(data), size), "dataset.json");
  scratch().write(files);
  io::Dataset ds;
  try {
    ds = io::read_dataset(scratch().dir());
  } catch (const InputError& e) {
    return refused(e, scratch().dir().string());
  }
  if (ds.items.empty() || ds.cameras.empty()) finding("a dataset accepted without items or cameras");
  for (const auto& it : ds.items) {
    for (const std::string& cam : it.cameras) {
      ds.camera(cam);  // an InputError here would be a reader that let an unknown camera through
      const auto [pan, tilt] = it.joints(cam);
      if (!std::isfinite(pan) || !std::isfinite(tilt)) finding("item " + it.id + ", camera " + cam + ": joints not finite");
    }
    for (const auto& s : it.shots) require_finite(s.xyz_in_station, "a shot of item " + it.id);
    std::set<std::string> boards;
    for (const auto& b : it.boards)
      if (!boards.insert(b.name).second) finding("item " + it.id + ": board '" + b.name + "' twice");
  }
  return Outcome::accepted;
}

Outcome calibration(const uint8_t* data, size_t size) {
  static const rover::Rig nominal = rover::default_rig();
  const auto files = split_files(std::string_view(reinterpret_cast<const char*>(data), size), "cameras.json");
  scratch().write(files);
  const fs::path dir = scratch().dir();
  try {
    for (const auto& c : calib::read_camera_calibration(dir)) {
      require_finite(c.model_in_rover, "camera " + c.name);
      for (const auto& [other, cov] : c.cross_covariance)
        if (!cov.allFinite()) finding("a cross-covariance of " + c.name + " is not finite");
      if (!c.rover_from_station.rotation.allFinite() || !c.rover_from_station.translation.allFinite())
        finding("camera " + c.name + "'s rover frame is not finite");
    }
    std::error_code ec;
    if (fs::is_regular_file(dir / "mast.json", ec)) {
      const calib::CalibratedMast m = calib::read_mast_calibration(dir);
      if (!m.covariance.allFinite()) finding("the mast covariance is not finite");
      for (const auto& [name, model] : m.model_in_masthead) require_finite(model, "masthead model " + name);
    }
    for (const auto& c : calib::load_calibration(dir, nominal).cameras) require_finite(c.model, "rig camera " + c.name);
  } catch (const InputError& e) {
    return refused(e, dir.string());
  }
  return Outcome::accepted;
}

Outcome handoff_csv(const uint8_t* data, size_t size) {
  const auto files = split_files(std::string_view(reinterpret_cast<const char*>(data), size), "targets.csv");
  scratch().write(files);
  const fs::path dir = scratch().dir();
  std::vector<fs::path> predictions;
  for (const auto& [rel, text] : files)
    if (rel.rfind("predictions/", 0) == 0) predictions.push_back(dir / rel);
  try {
    harness::check_handoff_inputs(dir, predictions);
  } catch (const InputError& e) {
    return refused(e, dir.string());
  }
  return Outcome::accepted;
}

const std::vector<Target>& targets() {
  static const std::vector<Target> t = {{"model_file", model_file}, {"scene_json", scene_json}, {"plan_json", plan_json},
                                        {"gltf", gltf},             {"dataset", dataset},       {"calibration", calibration},
                                        {"handoff_csv", handoff_csv}};
  return t;
}

}  // namespace mastsim::fuzz
