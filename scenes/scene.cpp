#include "scenes/scene.hpp"

#include "scenes/apriltag.hpp"

#include <cmath>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "camera/move.hpp"
#include "core/error.hpp"
#include "scenes/gltf.hpp"
#include "scenes/json_node.hpp"
#include "scenes/procedural.hpp"

namespace mastsim::scenes {
namespace {

using detail::json;
using detail::Node;
constexpr double kDeg = camera::kPi / 180;

// A frame at `position` whose +z points away from `toward` (into the object) with x level and
// to the right as seen from `toward`; then leaned back by `lean` about its x axis.
Rigid3 facing_frame(const Node& where, const Vec3d& position, const Vec3d& toward, double lean) {
  const Vec3d z = position - toward;
  if (!(z.norm() > 1e-6)) where.fail("the object sits on the point it faces");
  const Vec3d zn = z.normalized();
  const Vec3d x = Vec3d::UnitZ().cross(zn);
  if (!(x.norm() > 1e-3)) where.fail("faces straight up or down: no level x axis");
  const Vec3d xn = x.normalized();
  geometry::Mat3d r;
  r.col(0) = xn;
  r.col(1) = zn.cross(xn);
  r.col(2) = zn;
  return {r * geometry::rot_x(lean), position};
}

// Where an object stands: position_m, optionally dropped onto the terrain, facing a point.
struct Placement {
  Vec3d position;
  Vec3d toward;
  double lean;
};

Placement placement(const Node& n, const Vec3d& default_toward) {
  Placement p;
  p.position = n.at("position_m").vec3();
  p.toward = n.vec3("face_toward_m", default_toward);
  p.lean = n.number("lean_deg", 0, -89, 89) * kDeg;
  return p;
}

// An albedo block (docs/scene.md, "Albedo") over the given defaults; `dust` only where allowed
// (rocks). A spec the model refuses names the block.
std::shared_ptr<const ProceduralAlbedo> parse_albedo(const Node& n, AlbedoSpec spec, int dims) {
  if (dims == 3) {
    n.allow_only({"seed", "mean", "range", "noise_std", "octave_gain", "largest_m", "finest_m", "pebble_cover",
                  "pebble_diameter_m", "pebble_contrast", "pebble_bright_fraction", "dust"});
  } else {
    n.allow_only({"seed", "mean", "range", "noise_std", "octave_gain", "largest_m", "finest_m", "pebble_cover",
                  "pebble_diameter_m", "pebble_contrast", "pebble_bright_fraction"});
  }
  spec.seed = n.seed("seed", spec.seed);
  spec.mean = n.number("mean", spec.mean, 0, 1);
  auto pair = [&](const char* key, double& lo, double& hi, double min, double max, bool positive) {
    if (!n.has(key)) return;
    const Node r = n.at(key);
    if (!r.raw().is_array() || r.size() != 2) r.fail("must be [low, high]");
    lo = r.at(size_t{0}).number();
    hi = r.at(size_t{1}).number();
    if (!(lo <= hi)) r.fail("low must not exceed high");
    if (lo < min || hi > max || (positive && !(lo > 0))) {
      r.fail(std::string("must lie in ") + (positive ? "(" : "[") + std::to_string(min) + ", " + std::to_string(max) + "]");
    }
  };
  pair("range", spec.min, spec.max, 0, 1, false);
  spec.noise_std = n.number("noise_std", spec.noise_std, 0, 0.5);
  spec.octave_gain = n.number("octave_gain", spec.octave_gain, 0, 2, true);
  spec.largest_m = n.number("largest_m", spec.largest_m, 0, 1e4, true);
  spec.finest_m = n.number("finest_m", spec.finest_m, 0, 1e4, true);
  if (spec.finest_m > spec.largest_m) n.at(n.has("finest_m") ? "finest_m" : "largest_m").fail("finest_m must not exceed largest_m");
  spec.pebble_cover = n.number("pebble_cover", spec.pebble_cover, 0, 0.9);
  pair("pebble_diameter_m", spec.pebble_min_m, spec.pebble_max_m, 0, 1e3, true);
  spec.pebble_contrast = n.number("pebble_contrast", spec.pebble_contrast, 0, 1);
  spec.pebble_bright_fraction = n.number("pebble_bright_fraction", spec.pebble_bright_fraction, 0, 1);
  if (dims == 3) spec.dust = n.number("dust", spec.dust, 0, 1);
  try {
    return std::make_shared<const ProceduralAlbedo>(spec, dims);
  } catch (const std::invalid_argument& e) {
    // "AlbedoSpec.<field> must be ...": e.g. a pebble cover more than the classes can hold. Named
    // as the scene's field.
    std::string msg = e.what(), field;
    const std::string prefix = "AlbedoSpec.";
    if (msg.rfind(prefix, 0) == 0) {
      const size_t end = msg.find(' ');
      field = msg.substr(prefix.size(), end - prefix.size());
      msg = msg.substr(end + 1);
      if (field == "min" || field == "max") field = "range";
      if (field == "pebble_min_m" || field == "pebble_max_m") field = "pebble_diameter_m";
    }
    if (!field.empty() && n.has(field.c_str())) n.at(field.c_str()).fail(msg);
    n.fail(field.empty() ? msg : field + " " + msg);
  }
}

}  // namespace

Board detail::parse_board(const Node& n, const Vec3d& toward, int index) {
  n.allow_only({"name", "position_m", "face_toward_m", "lean_deg", "rows", "cols", "spacing_m", "dot_diameter_m",
                "margin_m", "tape_diameter_m", "tag_id", "tag_size_m", "albedo", "dot_albedo", "tape_albedo"});
  Board b;
  b.name = n.string("name", "board" + std::to_string(index));
  const Placement p = placement(n, toward);
  b.site_from_board = facing_frame(n, p.position, p.toward, p.lean);
  b.rows = n.integer("rows", b.rows, 2, 100);
  b.cols = n.integer("cols", b.cols, 2, 100);
  b.spacing = n.positive("spacing_m", b.spacing);
  b.dot_diameter = n.positive("dot_diameter_m", b.dot_diameter);
  b.margin = n.positive("margin_m", b.margin);
  b.tape_diameter = n.positive("tape_diameter_m", b.tape_diameter);
  const int tags = TagPattern::family_size();
  if (!n.has("tag_id") && index >= tags) n.fail("only " + std::to_string(tags) + " tag36h11 tags: give this board's tag_id");
  b.tag_id = n.integer("tag_id", index, 0, tags - 1);
  b.tag_size = n.positive("tag_size_m", b.tag_size);
  b.albedo = n.number("albedo", b.albedo, 0, 1);
  b.dot_albedo = n.number("dot_albedo", b.dot_albedo, 0, 1);
  b.tape_albedo = n.number("tape_albedo", b.tape_albedo, 0, 1);
  if (b.dot_diameter >= b.spacing) n.at("dot_diameter_m").fail("must be smaller than spacing_m");
  if (std::max(b.tape_diameter, b.tag_size) > b.margin) {
    n.fail("the corner margin (margin_m) must hold the tapes and the tag");
  }
  return b;
}

void detail::claim_name(std::map<std::string, std::string>& names, const Node& object, const std::string& name) {
  const Node where = object.has("name") ? object.at("name") : object;
  const std::string what = object.has("name") ? "name '" + name + "'" : "default name '" + name + "'";
  if (name.empty()) where.fail("must not be empty");
  if (name.find('/') != std::string::npos) where.fail(what + " must not hold '/' (feature ids are <name>/...)");
  const auto [it, fresh] = names.emplace(name, object.path());
  if (!fresh) where.fail(what + " is also " + it->second + "'s: truth's feature ids would be ambiguous");
}

void detail::check_tag_ids(const std::vector<Board>& boards, const Node& list) {
  std::map<int, size_t> first;
  for (size_t i = 0; i < boards.size(); ++i) {
    const auto [it, fresh] = first.emplace(boards[i].tag_id, i);
    if (!fresh) {
      const Node b = list.at(i);
      (b.has("tag_id") ? b.at("tag_id") : b)
          .fail("tag " + std::to_string(boards[i].tag_id) + " is also " + list.at(it->second).path() +
                "'s: a board's tag is its identity in the images");
    }
  }
}

geometry::Rigid3 detail::parse_rover_pose(const Node& n, const geometry::Rigid3& fallback) {
  if (!n.has("position_m") && !n.has("yaw_deg") && !n.has("pitch_deg") && !n.has("roll_deg")) return fallback;
  const Vec3d pos = n.vec3("position_m", fallback.translation);
  const double yaw = n.number("yaw_deg", 0, -360, 360) * kDeg;
  const double pitch = n.number("pitch_deg", 0, -60, 60) * kDeg;
  const double roll = n.number("roll_deg", 0, -60, 60) * kDeg;
  return {geometry::rot_z(yaw) * geometry::rot_y(pitch) * geometry::rot_x(roll), pos};
}

namespace {

Brick parse_brick(const Node& n, const Scene& scene, const Vec3d& toward, int index) {
  n.allow_only({"name", "position_m", "face_toward_m", "lean_deg", "on_ground", "size_m", "tape_diameter_m",
                "tape_inset_m", "albedo", "tape_albedo"});
  Brick b;
  b.name = n.string("name", "brick" + std::to_string(index));
  b.size = n.vec3("size_m", b.size);
  if (!(b.size.minCoeff() > 0)) n.at("size_m").fail("must be positive");
  b.tape_diameter = n.positive("tape_diameter_m", b.tape_diameter);
  b.tape_inset = n.positive("tape_inset_m", b.tape_inset);
  b.albedo = n.number("albedo", b.albedo, 0, 1);
  b.tape_albedo = n.number("tape_albedo", b.tape_albedo, 0, 1);
  if (2 * b.tape_inset >= std::min(b.size.x(), b.size.y()) || b.tape_diameter / 2 > b.tape_inset) {
    n.fail("the tapes must fit on the front face (tape_inset_m, tape_diameter_m, size_m)");
  }
  Placement p = placement(n, toward);
  // position_m is the centre of the front face; on the ground, its bottom edge rests on the terrain.
  if (n.boolean("on_ground", false)) p.position.z() = scene.ground_z(p.position.x(), p.position.y()) - b.size.y() / 2;
  p.toward.z() = p.position.z();  // bricks stand level: their front face is vertical
  b.site_from_brick = facing_frame(n, p.position, p.toward, 0);
  return b;
}

Rock parse_rock(const Node& n, const Scene& scene, const std::filesystem::path& base_dir, int index) {
  n.allow_only({"name", "position_m", "yaw_deg", "scale", "gltf", "generate", "albedo"});
  // A generated rock takes the procedural albedo by default, a glTF rock its own texture; "albedo"
  // is "texture" (the mesh's) or a procedural albedo block over the rock defaults.
  uint64_t albedo_seed = static_cast<uint64_t>(index + 1);
  Rock r;
  r.name = n.string("name", "rock" + std::to_string(index));
  if (n.has("gltf") == n.has("generate")) n.fail("give exactly one of 'gltf' (a file) or 'generate'");
  if (n.has("gltf")) {
    const Node g = n.at("gltf");
    if (!g.raw().is_string()) g.fail("must be a file name");
    std::filesystem::path file = g.raw().get<std::string>();
    if (file.is_relative()) file = base_dir / file;
    try {
      r.mesh = std::make_shared<const Mesh>(load_gltf(file));
    } catch (const InputError& e) {
      g.fail(e.what());  // names the scene field and, inside, the asset's own file and field
    }
  } else {
    const Node g = n.at("generate");
    g.allow_only({"seed", "size_m", "elongation", "flatness", "roughness"});
    RockSpec spec;
    spec.size_m = g.positive("size_m", spec.size_m);
    spec.elongation = g.number("elongation", spec.elongation, 1, 5);
    spec.flatness = g.number("flatness", spec.flatness, 0.1, 1.5);
    spec.roughness = g.number("roughness", spec.roughness, 0, 0.4);
    albedo_seed = g.seed("seed", static_cast<uint64_t>(index + 1));
    r.mesh = std::make_shared<const Mesh>(generate_rock(albedo_seed, spec));
  }
  if (n.has("albedo")) {
    const Node a = n.at("albedo");
    if (a.raw().is_string()) {
      if (a.raw().get<std::string>() != "texture") a.fail("must be \"texture\" or a procedural albedo object");
    } else if (a.raw().is_object()) {
      r.albedo = parse_albedo(a, AlbedoSpec::rock(albedo_seed), 3);
    } else {
      a.fail("must be \"texture\" or a procedural albedo object");
    }
  } else if (n.has("generate")) {
    r.albedo = std::make_shared<const ProceduralAlbedo>(AlbedoSpec::rock(albedo_seed), 3);
  }
  const double scale = n.positive("scale", 1.0);
  if (scale != 1.0) {
    Mesh scaled = *r.mesh;
    for (auto& v : scaled.positions) v *= static_cast<float>(scale);
    r.mesh = std::make_shared<const Mesh>(std::move(scaled));
  }
  const Node pos = n.at("position_m");
  if (!pos.raw().is_array() || (pos.size() != 2 && pos.size() != 3)) pos.fail("must be [x, y] (on the ground) or [x, y, z]");
  const double x = pos.at(size_t{0}).number(), y = pos.at(size_t{1}).number();
  // Lowest point (largest z, since z is down) of the scaled mesh.
  double bottom = -std::numeric_limits<double>::infinity();
  for (const auto& v : r.mesh->positions) bottom = std::max(bottom, static_cast<double>(v.z()));
  const double z = pos.size() == 3 ? pos.at(size_t{2}).number() : scene.ground_z(x, y) - bottom;
  r.site_from_rock = {geometry::rot_z(n.number("yaw_deg", 0) * kDeg), Vec3d(x, y, z)};
  return r;
}

rover::CameraSpec parse_camera_spec(const Node& n) {
  n.allow_only({"name", "mount", "kind", "cahvore_type", "width", "height", "focal_mm", "pixel_um", "position_m",
                "yaw_deg", "pitch_deg", "distortion_px", "seed", "imperfect"});
  rover::CameraSpec s;
  s.name = n.at("name").raw().is_string() ? n.at("name").raw().get<std::string>() : (n.at("name").fail("must be a string"), "");
  // Camera names name files (a dataset's images/<item>/<camera>.png, models/<camera>.cahvor).
  if (!io::plain_name(s.name))
    n.at("name").fail("must be a non-empty name of letters, digits, '_' and '-'");
  const std::string mount = n.string("mount", "masthead");
  if (mount != "masthead" && mount != "body") n.at("mount").fail("must be 'masthead' or 'body'");
  s.mount = mount == "body" ? rover::Mount::body : rover::Mount::masthead;
  const std::string kind = n.string("kind", "CAHVOR");
  if (kind == "CAHV") {
    s.kind = camera::ModelKind::cahv;
  } else if (kind == "CAHVOR") {
    s.kind = camera::ModelKind::cahvor;
  } else if (kind == "CAHVORE") {
    s.kind = camera::ModelKind::cahvore;
  } else {
    n.at("kind").fail("must be CAHV, CAHVOR or CAHVORE");
  }
  s.cahvore_type = n.integer("cahvore_type", 2, 1, 3);
  s.width = n.integer("width", 1024, 8, 16384);
  s.height = n.integer("height", 768, 8, 16384);
  s.focal_mm = n.positive("focal_mm", 6);
  s.pixel_um = n.positive("pixel_um", 4.69);
  s.position = n.at("position_m").vec3();
  s.yaw = n.number("yaw_deg", 0, -180, 180) * kDeg;
  s.pitch = n.number("pitch_deg", 0, -90, 90) * kDeg;
  s.distortion_px = n.number("distortion_px", 8, 0, 200);
  s.seed = n.seed("seed", 1);
  s.imperfect = n.boolean("imperfect", true);
  return s;
}

void parse_rover(const Node& n, Scene& scene) {
  n.allow_only({"position_m", "yaw_deg", "pitch_deg", "roll_deg", "mast", "cameras", "prisms_m", "prism_cad_error_m", "body"});
  scene.rover.site_from_rover = detail::parse_rover_pose(n, Rigid3::identity());
  scene.rover.body = n.boolean("body", true);
  scene.rover.prism_cad_error_m = n.number("prism_cad_error_m", 0, 0, 1);
  rover::Rig rig = rover::default_rig();
  if (n.has("mast")) {
    const Node m = n.at("mast");
    m.allow_only({"translation_m", "rotation_rad", "pan_offset_rad", "tilt_offset_rad", "pan_limits_rad",
                  "tilt_limits_rad", "encoder_resolution_rad", "encoder_noise_rad"});
    rig.mast.translation = m.vec3("translation_m", rig.mast.translation);
    rig.mast.rotation = m.vec3("rotation_rad", rig.mast.rotation);
    rig.mast.pan_offset = m.number("pan_offset_rad", 0, -camera::kPi, camera::kPi);
    rig.mast.tilt_offset = m.number("tilt_offset_rad", 0, -camera::kPi, camera::kPi);
    auto limits = [&](const char* key, rover::JointModel& j) {
      if (!m.has(key)) return;
      const Node l = m.at(key);
      if (!l.raw().is_array() || l.size() != 2) l.fail("must be [min, max]");
      j.min_rad = l.at(size_t{0}).number();
      j.max_rad = l.at(size_t{1}).number();
      if (!(j.min_rad < j.max_rad)) l.fail("min must be below max");
    };
    limits("pan_limits_rad", scene.rover.joints.pan);
    limits("tilt_limits_rad", scene.rover.joints.tilt);
    const double res = m.number("encoder_resolution_rad", scene.rover.joints.pan.resolution_rad, 0, 0.1);
    const double noise = m.number("encoder_noise_rad", scene.rover.joints.pan.noise_rad, 0, 0.1);
    for (rover::JointModel* j : {&scene.rover.joints.pan, &scene.rover.joints.tilt}) {
      j->resolution_rad = res;
      j->noise_rad = noise;
    }
  }
  if (n.has("cameras")) {
    const Node cams = n.at("cameras");
    cams.require_array();
    if (cams.size() == 0) cams.fail("must list at least one camera");
    rig.cameras.clear();
    std::set<std::string> names;
    for (size_t i = 0; i < cams.size(); ++i) {
      const rover::CameraSpec s = parse_camera_spec(cams.at(i));
      if (!names.insert(s.name).second) cams.at(i).at("name").fail("camera '" + s.name + "' appears twice");
      rig.cameras.push_back({s.name, s.mount, rover::make_camera_model(s)});
    }
  }
  if (n.has("prisms_m")) {
    const Node p = n.at("prisms_m");
    p.require_array();
    rig.prisms_in_rover.clear();
    for (size_t i = 0; i < p.size(); ++i) rig.prisms_in_rover.push_back(p.at(i).vec3());
  }
  scene.rover.rig = std::move(rig);
}

}  // namespace

Vec3d Board::tape_in_board(int i) const {
  const double hx = (cols - 1) * spacing / 2 + margin / 2, hy = (rows - 1) * spacing / 2 + margin / 2;
  static const int sx[3] = {-1, 1, -1}, sy[3] = {-1, -1, 1};
  return {sx[i] * hx, sy[i] * hy, 0};
}

Vec3d Board::tag_centre_in_board() const {
  return {(cols - 1) * spacing / 2 + margin / 2, (rows - 1) * spacing / 2 + margin / 2, 0};
}

Vec3d Brick::tape_in_brick(int i) const {
  const double hx = size.x() / 2 - tape_inset, hy = size.y() / 2 - tape_inset;
  static const int sx[4] = {-1, 1, 1, -1}, sy[4] = {-1, -1, 1, 1};
  return {sx[i] * hx, sy[i] * hy, 0};
}

Vec3d Brick::corner_in_brick(int i) const {
  return {(i & 1 ? 0.5 : -0.5) * size.x(), (i & 2 ? 0.5 : -0.5) * size.y(), (i & 4) ? size.z() : 0.0};
}

camera::CameraModel Scene::camera_in_site(const std::string& camera_name, double pan, double tilt, int pan_approach) const {
  const rover::RigCamera& cam = rover.rig.camera(camera_name);
  return camera::move_model(rover.rig.model_in_rover(cam, pan, tilt, pan_approach), rover.site_from_rover);
}

std::vector<Vec3d> Scene::prisms_in_site() const {
  std::vector<Vec3d> out;
  for (const Vec3d& p : rover.rig.prisms_in_rover) out.push_back(rover.site_from_rover * p);
  return out;
}

const Mesh* Scene::terrain_mesh() const { return terrain ? &terrain->mesh : nullptr; }

double Scene::ground_z(double x, double y) const { return terrain ? terrain->height_at(x, y) : 0.0; }

Scene parse_scene(const std::string& text, const std::string& source, const std::filesystem::path& base_dir) {
  const json j = detail::parse_json(text, source);
  const Node root(j, "", source);
  root.allow_only({"mastsim_scene", "name", "seed", "lighting", "terrain", "rover", "total_station", "boards", "bricks", "rocks"});
  if (!root.has("mastsim_scene")) root.at("mastsim_scene");
  const int version = root.integer("mastsim_scene", 0, 0, 1000);
  if (version != kSceneVersion) {
    root.at("mastsim_scene").fail("version " + std::to_string(version) + " is not supported (this is version " +
                                  std::to_string(kSceneVersion) + ")");
  }
  Scene scene;
  scene.source = source;
  scene.text = text;
  // The default total station: behind and to the left of the rover, on a 1.6 m tripod.
  scene.station.site_from_station = {geometry::rot_z(0.6), Vec3d(-2.5, -3.0, -1.6)};
  scene.name = root.string("name", "scene");
  scene.seed = root.seed("seed", 1);
  if (root.has("lighting")) {
    const Node l = root.at("lighting");
    l.allow_only({"sun_azimuth_deg", "sun_elevation_deg", "sun_irradiance", "sky_ambient", "sky_radiance"});
    const double az = l.number("sun_azimuth_deg", 140, -360, 360) * kDeg;
    const double el = l.number("sun_elevation_deg", 45, -90, 90) * kDeg;
    scene.lighting.to_sun = Vec3d(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), -std::sin(el));
    scene.lighting.sun_irradiance = l.number("sun_irradiance", 1.0, 0, 100);
    scene.lighting.sky_ambient = l.number("sky_ambient", 0.25, 0, 100);
    scene.lighting.sky_radiance = l.number("sky_radiance", 0.35, 0, 100);
  }
  if (root.has("terrain") && !root.at("terrain").raw().is_null()) {
    const Node t = root.at("terrain");
    t.allow_only({"seed", "size_m", "resolution_m", "relief_m", "correlation_m", "albedo"});
    TerrainSpec spec;
    spec.size_m = t.positive("size_m", spec.size_m);
    spec.resolution_m = t.positive("resolution_m", spec.resolution_m);
    spec.relief_m = t.number("relief_m", spec.relief_m, 0, 10);
    spec.correlation_m = t.positive("correlation_m", spec.correlation_m);
    if (spec.size_m / spec.resolution_m > 4000) t.fail("more than 4000 × 4000 cells (size_m / resolution_m)");
    if (spec.resolution_m > spec.size_m) t.at("resolution_m").fail("must not exceed size_m");
    const uint64_t seed = t.seed("seed", 7);
    spec.albedo = AlbedoSpec::terrain(seed);
    if (t.has("albedo")) spec.albedo = parse_albedo(t.at("albedo"), spec.albedo, 2)->spec();
    scene.terrain = std::make_shared<const Terrain>(generate_terrain(seed, spec));
  }
  if (root.has("rover")) {
    parse_rover(root.at("rover"), scene);
  } else {
    scene.rover.rig = rover::default_rig();
  }
  if (root.has("total_station")) {
    const Node t = root.at("total_station");
    t.allow_only({"position_m", "yaw_deg", "noise_m"});
    scene.station.site_from_station = {geometry::rot_z(t.number("yaw_deg", 0, -360, 360) * kDeg), t.at("position_m").vec3()};
    scene.station.noise_m = t.number("noise_m", scene.station.noise_m, 0, 1);
  }
  // Boards and bricks face the masthead at zero pan and tilt unless told otherwise.
  const Vec3d masthead = scene.rover.site_from_rover * scene.rover.rig.mast.rover_from_masthead(0, 0).translation;
  std::map<std::string, std::string> names;  // object name -> the JSON path that took it
  if (root.has("boards")) {
    const Node b = root.at("boards");
    b.require_array();
    for (size_t i = 0; i < b.size(); ++i) {
      scene.boards.push_back(detail::parse_board(b.at(i), masthead, static_cast<int>(i)));
      detail::claim_name(names, b.at(i), scene.boards.back().name);
    }
    detail::check_tag_ids(scene.boards, b);
  }
  if (root.has("bricks")) {
    const Node b = root.at("bricks");
    b.require_array();
    for (size_t i = 0; i < b.size(); ++i) {
      scene.bricks.push_back(parse_brick(b.at(i), scene, masthead, static_cast<int>(i)));
      detail::claim_name(names, b.at(i), scene.bricks.back().name);
    }
  }
  if (root.has("rocks")) {
    const Node r = root.at("rocks");
    r.require_array();
    for (size_t i = 0; i < r.size(); ++i) {
      scene.rocks.push_back(parse_rock(r.at(i), scene, base_dir, static_cast<int>(i)));
      detail::claim_name(names, r.at(i), scene.rocks.back().name);
    }
  }
  return scene;
}

Scene load_scene(const std::filesystem::path& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) throw InputError(path.string(), 0, "file", "is a directory, not a scene file");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path.string(), 0, "file", "cannot be opened");
  std::ostringstream ss;
  ss << in.rdbuf();
  return parse_scene(ss.str(), path.string(), path.parent_path());
}

Scene default_scene() { return parse_scene(default_scene_json(), "<default scene>", "."); }

std::vector<Feature> scene_features(const Scene& scene) {
  std::vector<Feature> out;
  for (size_t b = 0; b < scene.boards.size(); ++b) {
    const Board& bd = scene.boards[b];
    const std::string prefix = bd.name + "/";
    const Vec3d normal = -bd.site_from_board.rotation.col(2);
    for (int r = 0; r < bd.rows; ++r) {
      for (int c = 0; c < bd.cols; ++c) {
        out.push_back({prefix + "dot/" + std::to_string(r) + "/" + std::to_string(c), "dot",
                       bd.site_from_board * bd.dot_in_board(r, c), normal});
      }
    }
    for (int i = 0; i < 3; ++i) {
      out.push_back({prefix + "tape/" + std::to_string(i), "tape", bd.site_from_board * bd.tape_in_board(i), normal});
    }
    // Tag corners: the black square (8 of the 10 cells across), clockwise from the top-left.
    const double h = bd.tag_size * 0.4;
    const Vec3d c = bd.tag_centre_in_board();
    const Vec3d corners[4] = {c + Vec3d(-h, -h, 0), c + Vec3d(h, -h, 0), c + Vec3d(h, h, 0), c + Vec3d(-h, h, 0)};
    for (int i = 0; i < 4; ++i) {
      out.push_back({prefix + "tag_corner/" + std::to_string(i), "tag_corner", bd.site_from_board * corners[i], normal});
    }
  }
  for (const Brick& br : scene.bricks) {
    const Vec3d normal = -br.site_from_brick.rotation.col(2);
    for (int i = 0; i < 4; ++i) {
      out.push_back({br.name + "/tape/" + std::to_string(i), "tape", br.site_from_brick * br.tape_in_brick(i), normal});
    }
    for (int i = 0; i < 8; ++i) {
      out.push_back({br.name + "/corner/" + std::to_string(i), "brick_corner", br.site_from_brick * br.corner_in_brick(i),
                     Vec3d::Zero()});
    }
  }
  const auto prisms = scene.prisms_in_site();
  for (size_t i = 0; i < prisms.size(); ++i) out.push_back({"prism/" + std::to_string(i), "prism", prisms[i], Vec3d::Zero()});
  for (const Rock& rk : scene.rocks) {
    const size_t n = rk.mesh->positions.size();
    const size_t step = std::max<size_t>(1, n / 16);
    for (size_t i = 0, k = 0; i < n && k < 16; i += step, ++k) {
      const Vec3d v = rk.mesh->positions[i].cast<double>();
      out.push_back({rk.name + "/point/" + std::to_string(k), "rock_point", rk.site_from_rock * v, Vec3d::Zero()});
    }
  }
  return out;
}

}  // namespace mastsim::scenes
