#include "render/scene_export.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <Eigen/Geometry>
#include <cmath>
#include <stdexcept>

#include "camera/internal.hpp"
#include <variant>
#include "camera/warp.hpp"
#include "core/error.hpp"
#include "render/renderer.hpp"
#include "render/world.hpp"
#include "scenes/gltf.hpp"
#include "scenes/pattern.hpp"

namespace mastsim::render {
namespace {

using nlohmann::json;

// glTF from site: x = east (site y), y = up (-site z), z = south (-site x); a rotation (det +1).
Eigen::Matrix3d gltf_from_site() {
  Eigen::Matrix3d m;
  m << 0, 1, 0, 0, 0, -1, -1, 0, 0;
  return m;
}

json quaternion(const Eigen::Matrix3d& r) {
  const Eigen::Quaterniond q(r);
  return json::array({q.x(), q.y(), q.z(), q.w()});
}
// glTF gives a directional light's intensity in lux; Blender's importer divides by 683 lm/W into a
// Sun's W/m², and a Sun of strength 1 lights a white Lambertian surface facing it to 1. So 683 lux
// per unit of the scene's sun irradiance lights the surfaces as mastsim does.
constexpr double kLuxPerWatt = 683.0;

json vec3(const Vec3d& v) { return json::array({v.x(), v.y(), v.z()}); }

const char* material_name(Material m) {
  switch (m) {
    case Material::terrain: return "terrain";
    case Material::rock: return "rock";
    case Material::board: return "board";
    case Material::brick: return "brick";
    case Material::prism: return "prism";
    case Material::pole: return "pole";
    case Material::body: return "body";
  }
  return "body";
}

// The texture of a w × h metre surface at about `texel` metres: its size in texels, checked.
std::pair<int, int> texture_size(double w, double h, double texel, const char* flag, const std::string& object) {
  const double nx = std::max(1.0, std::round(w / texel)), ny = std::max(1.0, std::round(h / texel));
  if (nx > kMaxExportTextureSide || ny > kMaxExportTextureSide) {
    throw InputError(flag, 0, "", object + " would need a " + std::to_string(static_cast<long long>(nx)) + " x " +
                                      std::to_string(static_cast<long long>(ny)) + " texture; the largest side is " +
                                      std::to_string(kMaxExportTextureSide) + " (a larger texel)");
  }
  return {static_cast<int>(nx), static_cast<int>(ny)};
}

// A flat face's texture: texel (i, j) is the mean of ss² samples of `albedo_at(x, y)` over
// x in [x0 + i·tx, x0 + (i+1)·tx), y likewise (row 0 at y0).
template <class F>
std::vector<float> bake_face(int nx, int ny, double x0, double y0, double tx, double ty, int ss, const F& albedo_at) {
  std::vector<float> out(static_cast<size_t>(nx) * static_cast<size_t>(ny));
  tbb::parallel_for(tbb::blocked_range<int>(0, ny), [&](const tbb::blocked_range<int>& rows) {
    for (int j = rows.begin(); j < rows.end(); ++j) {
      for (int i = 0; i < nx; ++i) {
        double sum = 0;
        for (int b = 0; b < ss; ++b) {
          for (int a = 0; a < ss; ++a) {
            sum += albedo_at(x0 + (i + (a + 0.5) / ss) * tx, y0 + (j + (b + 0.5) / ss) * ty);
          }
        }
        out[static_cast<size_t>(j) * static_cast<size_t>(nx) + static_cast<size_t>(i)] = static_cast<float>(sum / (ss * ss));
      }
    }
  });
  return out;
}

std::vector<Eigen::Vector3f> to_float(const std::vector<Vec3d>& v) {
  std::vector<Eigen::Vector3f> out;
  out.reserve(v.size());
  for (const Vec3d& p : v) out.push_back(p.cast<float>());
  return out;
}

class Exporter {
 public:
  Exporter(const scenes::Scene& scene, const ExportOptions& o, ExportSummary& summary)
      : scene_(scene), o_(o), summary_(summary) {}

  std::string run() {
    json& doc = glb_.doc();
    doc["scene"] = 0;
    json root = {{"name", "site"}, {"rotation", quaternion(gltf_from_site())}, {"children", json::array()}};
    root["extras"] = {{"mastsim", {{"frame", "site: x north, y east, z down; this node turns it to glTF's y up (x east, z south)"}}}};
    nodes_.push_back(root);

    const std::vector<Part> parts = tessellate(scene_);
    for (size_t k = 0; k < parts.size(); ++k) add_part(parts[k], static_cast<int>(k) + 1);
    for (const rover::RigCamera& cam : scene_.rover.rig.cameras) add_camera(cam.name);
    add_sun();

    doc["nodes"] = nodes_;
    doc["meshes"] = meshes_;
    doc["materials"] = materials_;
    doc["cameras"] = cameras_;
    const scenes::Lighting& l = scene_.lighting;
    json extras = {{"scene", scene_.name},
                   {"pan", o_.pan},
                   {"tilt", o_.tilt},
                   {"texel_m", o_.texel_m},
                   {"terrain_texel_m", o_.terrain_texel_m},
                   {"supersample", o_.supersample},
                   {"lighting",
                    {{"to_sun_site", vec3(l.to_sun)},
                     {"sun_irradiance", l.sun_irradiance},
                     {"sky_ambient", l.sky_ambient},
                     {"sky_radiance", l.sky_radiance}}},
                   {"retro_gain", kRetroGain},
                   {"note",
                    "cameras are pinhole approximations (linearised CAHVOR/CAHVORE); tapes and prisms are "
                    "retro-reflective in mastsim, white diffuse here"}};
    doc["scenes"] = json::array({{{"name", scene_.name}, {"nodes", json::array({0})}, {"extras", {{"mastsim", extras}}}}});
    summary_.objects = parts.size();
    std::string bytes = glb_.finish();
    summary_.bytes = bytes.size();
    return bytes;
  }

 private:
  size_t add_material(const std::string& name, double albedo, int texture, bool retro, bool vertex_colours) {
    json pbr = {{"baseColorFactor", json::array({albedo, albedo, albedo, 1.0})}, {"metallicFactor", 0.0}, {"roughnessFactor", 1.0}};
    if (texture >= 0) pbr["baseColorTexture"] = {{"index", texture}};
    json m = {{"name", name}, {"pbrMetallicRoughness", pbr}, {"doubleSided", true}};
    m["extras"] = {{"mastsim", {{"retroreflective", retro}, {"vertex_albedo", vertex_colours}}}};
    materials_.push_back(m);
    return materials_.size() - 1;
  }

  json primitive(const std::vector<Eigen::Vector3f>& positions, const std::vector<uint32_t>& indices, size_t material,
                 const std::vector<Eigen::Vector2f>* uvs = nullptr, const std::vector<Eigen::Vector3f>* colours = nullptr) {
    json attributes = {{"POSITION", glb_.add_vec3(positions, true)}};
    if (uvs) attributes["TEXCOORD_0"] = glb_.add_vec2(*uvs);
    if (colours) attributes["COLOR_0"] = glb_.add_vec3(*colours, false);
    summary_.triangles += indices.size() / 3;
    return {{"attributes", attributes}, {"indices", glb_.add_indices(indices)}, {"material", material}, {"mode", 4}};
  }

  size_t texture(const std::string& object, int nx, int ny, double tx, double ty, const std::vector<float>& albedo) {
    summary_.textures.push_back({object, nx, ny, tx, ty});
    return glb_.add_grey_texture(nx, ny, albedo, false, object);
  }

  void add_part(const Part& part, int id) {
    const Object& obj = part.object;
    const std::vector<Eigen::Vector3f> positions = to_float(part.vertices_in_site);
    json prims = json::array();
    bool retro = obj.material == Material::prism;
    switch (obj.material) {
      case Material::terrain: prims.push_back(terrain(positions, part)); break;
      case Material::board: {
        const scenes::Board& b = scene_.boards[static_cast<size_t>(obj.index)];
        const auto [nx, ny] = texture_size(b.width(), b.height(), o_.texel_m, "--texel", "board " + b.name);
        const double tx = b.width() / nx, ty = b.height() / ny;
        const scenes::TagPattern tag(b.tag_id);
        const auto tex = bake_face(nx, ny, -b.width() / 2, -b.height() / 2, tx, ty, o_.supersample,
                                   [&](double x, double y) { return scenes::board_pattern(b, tag, x, y).albedo; });
        // tessellate's board corners: (-x, -y), (+x, -y), (+x, +y), (-x, +y) of the board frame.
        const std::vector<Eigen::Vector2f> uvs = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
        const size_t mat = add_material(b.name, 1.0, static_cast<int>(texture(b.name, nx, ny, tx, ty, tex)), true, false);
        prims.push_back(primitive(positions, part.indices, mat, &uvs));
        retro = true;
        break;
      }
      case Material::brick: {
        const scenes::Brick& b = scene_.bricks[static_cast<size_t>(obj.index)];
        const auto [nx, ny] = texture_size(b.size.x(), b.size.y(), o_.texel_m, "--texel", "brick " + b.name);
        const double tx = b.size.x() / nx, ty = b.size.y() / ny;
        const auto tex = bake_face(nx, ny, -b.size.x() / 2, -b.size.y() / 2, tx, ty, o_.supersample,
                                   [&](double x, double y) { return scenes::brick_front_pattern(b, x, y).albedo; });
        // The front face: tessellate's box corners 0-3 (corner k at x = hi when k & 1, y = hi when
        // k & 2) and its first two triangles; the other ten triangles are the plain sides.
        const std::vector<Eigen::Vector3f> front(positions.begin(), positions.begin() + 4);
        const std::vector<Eigen::Vector2f> uvs = {{0, 0}, {1, 0}, {0, 1}, {1, 1}};
        const std::vector<uint32_t> front_idx(part.indices.begin(), part.indices.begin() + 6);
        const std::vector<uint32_t> side_idx(part.indices.begin() + 6, part.indices.end());
        const size_t front_mat = add_material(b.name + "/front", 1.0, static_cast<int>(texture(b.name, nx, ny, tx, ty, tex)), true, false);
        prims.push_back(primitive(front, front_idx, front_mat, &uvs));
        prims.push_back(primitive(positions, side_idx, add_material(b.name + "/sides", b.albedo, -1, false, false)));
        retro = true;
        break;
      }
      case Material::rock: prims.push_back(rock(positions, part)); break;
      case Material::prism:
      case Material::pole:
      case Material::body:
        prims.push_back(primitive(positions, part.indices, add_material(obj.name, obj.albedo, -1, retro, false)));
        break;
    }
    meshes_.push_back({{"name", obj.name}, {"primitives", prims}});
    json node = {{"name", obj.name}, {"mesh", meshes_.size() - 1}};
    node["extras"] = {{"mastsim", {{"object_id", id}, {"material", material_name(obj.material)}, {"retroreflective_parts", retro}}}};
    add_child(node);
  }

  json terrain(const std::vector<Eigen::Vector3f>& positions, const Part& part) {
    const scenes::Terrain& t = *scene_.terrain;
    const double w = t.max_x() - t.min_x(), h = t.max_y() - t.min_y();
    if (!t.albedo) return primitive(positions, part.indices, add_material("terrain", part.object.albedo, -1, false, false));
    const auto [nx, ny] = texture_size(w, h, o_.terrain_texel_m, "--terrain-texel", "the terrain");
    const double tx = w / nx, ty = h / ny, footprint = std::max(tx, ty);
    // u along x (north), v along y (east); the albedo band-limited to the texel (scenes/albedo.hpp).
    const auto tex = bake_face(nx, ny, t.min_x(), t.min_y(), tx, ty, 1,
                               [&](double x, double y) { return t.albedo->at(x, y, 0, footprint); });
    std::vector<Eigen::Vector2f> uvs;
    uvs.reserve(part.vertices_in_site.size());
    for (const Vec3d& p : part.vertices_in_site) {
      uvs.emplace_back(static_cast<float>((p.x() - t.min_x()) / w), static_cast<float>((p.y() - t.min_y()) / h));
    }
    const size_t mat = add_material("terrain", 1.0, static_cast<int>(texture("terrain", nx, ny, tx, ty, tex)), false, false);
    return primitive(positions, part.indices, mat, &uvs);
  }

  json rock(const std::vector<Eigen::Vector3f>& positions, const Part& part) {
    const scenes::Rock& r = scene_.rocks[static_cast<size_t>(part.object.index)];
    const scenes::Mesh& m = *r.mesh;
    if (!r.albedo) {
      if (m.texture.width > 0 && !m.uvs.empty()) {
        const int tex = static_cast<int>(glb_.add_grey_texture(m.texture.width, m.texture.height, m.texture.albedo, true, r.name));
        summary_.textures.push_back({r.name, m.texture.width, m.texture.height, 0, 0});
        return primitive(positions, part.indices, add_material(r.name, m.base_albedo, tex, false, false), &m.uvs);
      }
      return primitive(positions, part.indices, add_material(r.name, m.base_albedo, -1, false, false));
    }
    // The solid albedo at each vertex (rock frame), band-limited to the mean edge length, with the
    // dust of the area-weighted vertex normal.
    const size_t n = m.positions.size();
    std::vector<Eigen::Vector3d> normal(n, Eigen::Vector3d::Zero());
    double edges = 0;
    for (size_t k = 0; k + 2 < m.indices.size(); k += 3) {
      const Eigen::Vector3d a = m.positions[m.indices[k]].cast<double>(), b = m.positions[m.indices[k + 1]].cast<double>(),
                            c = m.positions[m.indices[k + 2]].cast<double>();
      const Eigen::Vector3d cr = (b - a).cross(c - a);
      for (int i = 0; i < 3; ++i) normal[m.indices[k + static_cast<size_t>(i)]] += cr;
      edges += (b - a).norm() + (c - b).norm() + (a - c).norm();
    }
    const double footprint = edges / std::max<size_t>(1, m.indices.size());
    std::vector<Eigen::Vector3f> colours(n);
    for (size_t k = 0; k < n; ++k) {
      const Eigen::Vector3d p = m.positions[k].cast<double>();
      const double len = normal[k].norm();
      const double up = len > 0 ? -normal[k].z() / len : 0;  // up is -z in the rock frame
      colours[k] = Eigen::Vector3f::Constant(static_cast<float>(r.albedo->at(p.x(), p.y(), p.z(), footprint, up)));
    }
    return primitive(positions, part.indices, add_material(r.name, 1.0, -1, false, true), nullptr, &colours);
  }

  void add_camera(const std::string& name) {
    const camera::CameraModel model = scene_.camera_in_site(name, o_.pan, o_.tilt);
    const camera::CameraModel lin = camera::linearize(model);
    // K [R | t] of the linearisation (RQ with V first): glTF has no skew, so K's skew s is dropped;
    // the image then differs from the linearised model's by s·y/z pixels along x (in extras).
    const camera::PinholeKRt krt = camera::krt_from_cahv(std::get<camera::Cahv<double>>(lin.params));
    const double fx = krt.k(0, 0), fy = krt.k(1, 1), skew = krt.k(0, 1), cx = krt.k(0, 2), cy = krt.k(1, 2);
    Eigen::Matrix3d r;
    r.col(0) = krt.r.row(0).transpose();   // image x (right)
    r.col(1) = -krt.r.row(1).transpose();  // a glTF camera's +y is up: minus image y (down)
    r.col(2) = -krt.r.row(2).transpose();  // it looks along its -z: minus A
    const std::string label = name + " (pinhole approximation)";
    json persp = {{"yfov", 2 * std::atan(lin.height / (2 * fy))}, {"aspectRatio", fy * lin.width / (fx * lin.height)}, {"znear", 0.01}};
    json extras = {{"camera", name},
                   {"true_model", camera::kind_name(model.kind())},
                   {"pinhole_approximation", "K [R | t] of camera::linearize of the true model, without K's skew"},
                   {"width", lin.width},
                   {"height", lin.height},
                   {"fx", fx},
                   {"fy", fy},
                   {"cx", cx},
                   {"cy", cy},
                   {"skew_dropped", skew},
                   {"pixel_convention", "pixel (0, 0) centred at (0, 0)"},
                   {"pan", o_.pan},
                   {"tilt", o_.tilt},
                   {"cahv_site", {{"C", vec3(lin.c())}, {"A", vec3(lin.a())}, {"H", vec3(lin.h())}, {"V", vec3(lin.v())}}}};
    cameras_.push_back({{"name", label}, {"type", "perspective"}, {"perspective", persp}, {"extras", {{"mastsim", extras}}}});
    add_child({{"name", label}, {"camera", cameras_.size() - 1}, {"rotation", quaternion(r)}, {"translation", vec3(lin.c())}});
    summary_.cameras.push_back(label);
  }

  void add_sun() {
    const scenes::Lighting& l = scene_.lighting;
    json& doc = glb_.doc();
    doc["extensionsUsed"] = json::array({"KHR_lights_punctual"});
    doc["extensions"] = {{"KHR_lights_punctual",
                          {{"lights", json::array({{{"name", "sun"}, {"type", "directional"}, {"color", json::array({1.0, 1.0, 1.0})},
                                                    {"intensity", kLuxPerWatt * l.sun_irradiance}}})}}}};
    // A directional light shines along its node's -z: z is the direction towards the sun.
    const Vec3d z = l.to_sun.normalized(), x = z.unitOrthogonal(), y = z.cross(x);
    Eigen::Matrix3d r;
    r.col(0) = x;
    r.col(1) = y;
    r.col(2) = z;
    add_child({{"name", "sun"}, {"rotation", quaternion(r)}, {"extensions", {{"KHR_lights_punctual", {{"light", 0}}}}}});
  }

  void add_child(json node) {
    nodes_.push_back(std::move(node));
    nodes_[0]["children"].push_back(nodes_.size() - 1);
  }

  const scenes::Scene& scene_;
  const ExportOptions& o_;
  ExportSummary& summary_;
  scenes::GlbBuilder glb_;
  json nodes_ = json::array(), meshes_ = json::array(), materials_ = json::array(), cameras_ = json::array();
};

}  // namespace

std::string export_glb(const scenes::Scene& scene, const ExportOptions& options, ExportSummary* summary) {
  if (!std::isfinite(options.pan)) throw InputError("--pan", 0, "", "not a finite angle");
  if (!std::isfinite(options.tilt)) throw InputError("--tilt", 0, "", "not a finite angle");
  if (!(options.texel_m > 0) || !std::isfinite(options.texel_m)) throw InputError("--texel", 0, "", "must be a positive length in metres");
  if (!(options.terrain_texel_m > 0) || !std::isfinite(options.terrain_texel_m)) {
    throw InputError("--terrain-texel", 0, "", "must be a positive length in metres");
  }
  if (options.supersample < 1 || options.supersample > 16) throw InputError("--supersample", 0, "", "must be 1 to 16");
  ExportSummary local;
  Exporter e(scene, options, summary ? *summary : local);
  return e.run();
}

}  // namespace mastsim::render
