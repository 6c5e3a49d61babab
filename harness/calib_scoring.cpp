#include "harness/calib_scoring.hpp"

#include <cmath>

#include "camera/model_file.hpp"
#include "camera/move.hpp"
#include "core/error.hpp"
#include "io/json.hpp"

namespace mastsim::harness {
namespace fs = std::filesystem;
using io::json;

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
  // The true lenses' decentering, which no model file can hold (rocky8; docs/errors.md).
  const fs::path errors = ds.dir / "truth" / "errors.json";
  if (fs::is_regular_file(errors)) {
    const json ej = io::read_json_file(errors.string());
    const io::JsonNode e(ej, "", errors.string());
    if (e.has("lens")) {
      const io::JsonNode cams = e.at("lens").at("cameras");
      for (auto& [name, model] : t.model_in_mount)
        if (cams.has(name.c_str())) model.decentering = {cams.at(name.c_str()).at("p1").number(), cams.at(name.c_str()).at("p2").number()};
    }
  }
  for (const auto& it : ds.items) {
    const std::string file = (ds.dir / "truth" / it.id / "item.json").string();
    const json ij = io::read_json_file(file);
    const io::JsonNode n(ij, "", file);
    t.items.push_back({n.at("site_from_rover").rigid(), n.at("pan_rad").number(), n.at("tilt_rad").number()});
  }
  return t;
}

}  // namespace mastsim::harness
