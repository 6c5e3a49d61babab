// render::export_glb: read back with tinygltf (a second, independent glTF reader), the nodes hold
// the renderer's own triangles, the baked board pattern is the renderer's, the cameras are the
// linearised models as glTF can hold them, and the bytes do not depend on the thread count.
#include <gtest/gtest.h>
#include <tbb/task_arena.h>

#include <cmath>
#include <map>
#include <set>

#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wall"
#pragma GCC diagnostic ignored "-Wextra"
#pragma GCC diagnostic ignored "-Wshadow"
#include <tiny_gltf.h>
#pragma GCC diagnostic pop

#include <Eigen/Geometry>

#include "camera/internal.hpp"
#include "camera/warp.hpp"
#include "core/error.hpp"
#include "render/scene_export.hpp"
#include "render/world.hpp"
#include "scenes/gltf.hpp"
#include "scenes/pattern.hpp"

namespace {

using namespace mastsim;
using Vec3d = Eigen::Vector3d;

// Coarse texels keep the test quick; the pattern checks below need the boards' 2 mm only.
render::ExportOptions quick() {
  render::ExportOptions o;
  o.texel_m = 0.002;
  o.terrain_texel_m = 0.05;
  o.supersample = 2;
  o.pan = 0.3;
  o.tilt = -0.4;
  return o;
}

struct Loaded {
  tinygltf::Model model;
  std::map<std::string, int> node;  // by name
};

const Loaded& exported() {
  static const Loaded l = [] {
    Loaded out;
    const std::string bytes = render::export_glb(scenes::default_scene(), quick());
    tinygltf::TinyGLTF loader;
    std::string err, warn;
    const bool ok = loader.LoadBinaryFromMemory(&out.model, &err, &warn, reinterpret_cast<const unsigned char*>(bytes.data()),
                                                static_cast<unsigned>(bytes.size()));
    EXPECT_TRUE(ok) << err;
    EXPECT_EQ(err, "");
    EXPECT_EQ(warn, "");
    for (size_t k = 0; k < out.model.nodes.size(); ++k) out.node[out.model.nodes[k].name] = static_cast<int>(k);
    return out;
  }();
  return l;
}

template <class T>
std::vector<T> read_accessor(const tinygltf::Model& m, int index, int components) {
  const tinygltf::Accessor& a = m.accessors[static_cast<size_t>(index)];
  const tinygltf::BufferView& v = m.bufferViews[static_cast<size_t>(a.bufferView)];
  const unsigned char* p = m.buffers[static_cast<size_t>(v.buffer)].data.data() + v.byteOffset + a.byteOffset;
  std::vector<T> out(a.count * static_cast<size_t>(components));
  std::memcpy(out.data(), p, out.size() * sizeof(T));
  return out;
}

std::vector<uint32_t> read_indices(const tinygltf::Model& m, int index) {
  const int type = m.accessors[static_cast<size_t>(index)].componentType;
  if (type == TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT) {
    const auto s = read_accessor<uint16_t>(m, index, 1);
    return {s.begin(), s.end()};
  }
  return read_accessor<uint32_t>(m, index, 1);
}

Eigen::Matrix3d rotation_of(const tinygltf::Node& n) {
  return Eigen::Quaterniond(n.rotation[3], n.rotation[0], n.rotation[1], n.rotation[2]).toRotationMatrix();
}

TEST(SceneExport, EveryObjectHoldsTheTrianglesTheRendererTraces) {
  const Loaded& l = exported();
  const tinygltf::Model& m = l.model;
  const scenes::Scene scene = scenes::default_scene();
  const std::vector<render::Part> parts = render::tessellate(scene);
  ASSERT_GT(parts.size(), 20u);
  // The root turns the site frame into glTF's y up: north is -z, east +x, up (site -z) +y.
  const Eigen::Matrix3d r = rotation_of(m.nodes[static_cast<size_t>(l.node.at("site"))]);
  EXPECT_LT((r * Vec3d(1, 0, 0) - Vec3d(0, 0, -1)).norm(), 1e-12);
  EXPECT_LT((r * Vec3d(0, 1, 0) - Vec3d(1, 0, 0)).norm(), 1e-12);
  EXPECT_LT((r * Vec3d(0, 0, -1) - Vec3d(0, 1, 0)).norm(), 1e-12);
  for (const render::Part& part : parts) {
    SCOPED_TRACE(part.object.name);
    ASSERT_TRUE(l.node.count(part.object.name));
    const tinygltf::Node& n = m.nodes[static_cast<size_t>(l.node.at(part.object.name))];
    ASSERT_GE(n.mesh, 0);
    // The primitives together: the part's triangles, vertex for vertex (a brick's front face is a
    // primitive of its own with its corners 0-3 copied).
    std::vector<Vec3d> triangles_gltf, triangles_part;
    for (const tinygltf::Primitive& p : m.meshes[static_cast<size_t>(n.mesh)].primitives) {
      EXPECT_EQ(p.mode, TINYGLTF_MODE_TRIANGLES);
      const auto pos = read_accessor<float>(m, p.attributes.at("POSITION"), 3);
      for (const uint32_t i : read_indices(m, p.indices)) {
        triangles_gltf.emplace_back(pos[3 * i], pos[3 * i + 1], pos[3 * i + 2]);
      }
    }
    for (const uint32_t i : part.indices) triangles_part.push_back(part.vertices_in_site[i]);
    ASSERT_EQ(triangles_gltf.size(), triangles_part.size());
    double worst = 0;
    for (size_t k = 0; k < triangles_part.size(); ++k) worst = std::max(worst, (triangles_gltf[k] - triangles_part[k]).norm());
    // float32 positions within 32 m of the origin: half an ulp of 16 is 1e-6 m.
    EXPECT_LT(worst, 2e-6);
  }
}

// The texel at board point (x, y) of a board's texture (row 0 at y = -height/2).
int texel(const tinygltf::Image& im, const scenes::Board& b, double x, double y) {
  const int i = static_cast<int>(std::floor((x + b.width() / 2) / b.width() * im.width));
  const int j = static_cast<int>(std::floor((y + b.height() / 2) / b.height() * im.height));
  return im.image[static_cast<size_t>(j * im.width + i) * static_cast<size_t>(im.component)];
}

TEST(SceneExport, BoardTexturesHoldTheRenderersPattern) {
  const Loaded& l = exported();
  const tinygltf::Model& m = l.model;
  const scenes::Scene scene = scenes::default_scene();
  for (const scenes::Board& b : scene.boards) {
    SCOPED_TRACE(b.name);
    const tinygltf::Node& n = m.nodes[static_cast<size_t>(l.node.at(b.name))];
    const tinygltf::Primitive& p = m.meshes[static_cast<size_t>(n.mesh)].primitives.at(0);
    const tinygltf::Material& mat = m.materials[static_cast<size_t>(p.material)];
    const int t = mat.pbrMetallicRoughness.baseColorTexture.index;
    ASSERT_GE(t, 0);
    const tinygltf::Image& im = m.images[static_cast<size_t>(m.textures[static_cast<size_t>(t)].source)];
    EXPECT_EQ(im.width, static_cast<int>(std::round(b.width() / 0.002)));
    EXPECT_EQ(im.height, static_cast<int>(std::round(b.height() / 0.002)));
    const scenes::TagPattern tag(b.tag_id);
    // Well inside a feature every sample of a texel agrees: the texel is its sRGB code exactly.
    const Vec3d dot = b.dot_in_board(b.rows / 2, b.cols / 2);
    EXPECT_EQ(texel(im, b, dot.x(), dot.y()), scenes::linear_to_srgb8(b.dot_albedo));
    const Vec3d tape = b.tape_in_board(1);
    EXPECT_EQ(texel(im, b, tape.x(), tape.y()), scenes::linear_to_srgb8(b.tape_albedo));
    const Vec3d between = b.dot_in_board(0, 0) + Vec3d(b.spacing / 2, b.spacing / 2, 0);  // amid four dots
    EXPECT_EQ(texel(im, b, between.x(), between.y()), scenes::linear_to_srgb8(b.albedo));
    // A black cell of the tag (its black border's top-left cell, cell (1, 1) of 10).
    const Vec3d tc = b.tag_centre_in_board();
    const double cell = b.tag_size / tag.cells();
    EXPECT_EQ(texel(im, b, tc.x() - b.tag_size / 2 + 1.5 * cell, tc.y() - b.tag_size / 2 + 1.5 * cell),
              scenes::linear_to_srgb8(b.dot_albedo));
    // Every texel is the mean of its 2 × 2 pattern samples, sRGB-encoded: recompute all of them.
    int mismatches = 0;
    const double tx = b.width() / im.width, ty = b.height() / im.height;
    for (int j = 0; j < im.height; ++j) {
      for (int i = 0; i < im.width; ++i) {
        double sum = 0;
        for (int s = 0; s < 4; ++s) {
          sum += scenes::board_pattern(b, tag, -b.width() / 2 + (i + (s % 2 + 0.5) / 2) * tx, -b.height() / 2 + (j + (s / 2 + 0.5) / 2) * ty).albedo;
        }
        mismatches += im.image[static_cast<size_t>(j * im.width + i) * static_cast<size_t>(im.component)] !=
                      scenes::linear_to_srgb8(static_cast<float>(sum / 4));
      }
    }
    EXPECT_EQ(mismatches, 0);
  }
}

// The node's material's base-colour texture image.
const tinygltf::Image& base_texture(const tinygltf::Model& m, const tinygltf::Node& n) {
  const tinygltf::Primitive& p = m.meshes[static_cast<size_t>(n.mesh)].primitives.at(0);
  const int t = m.materials[static_cast<size_t>(p.material)].pbrMetallicRoughness.baseColorTexture.index;
  EXPECT_GE(t, 0);
  return m.images[static_cast<size_t>(m.textures[static_cast<size_t>(std::max(t, 0))].source)];
}

TEST(SceneExport, TerrainAndRocksCarryTheirProceduralAlbedo) {
  const Loaded& l = exported();
  const tinygltf::Model& m = l.model;
  const scenes::Scene scene = scenes::default_scene();
  // The terrain: texel (i, j) is the albedo at its centre, band-limited to the texel (0.05 m here).
  const scenes::Terrain& t = *scene.terrain;
  const tinygltf::Image& im = base_texture(m, m.nodes[static_cast<size_t>(l.node.at("terrain"))]);
  const double tx = (t.max_x() - t.min_x()) / im.width, ty = (t.max_y() - t.min_y()) / im.height;
  EXPECT_NEAR(tx, 0.05, 1e-3);
  int checked = 0, mismatches = 0;
  for (int j = 0; j < im.height; j += 37) {
    for (int i = 0; i < im.width; i += 41) {
      const double a = t.albedo->at(t.min_x() + (i + 0.5) * tx, t.min_y() + (j + 0.5) * ty, 0, std::max(tx, ty));
      mismatches += im.image[static_cast<size_t>(j * im.width + i) * static_cast<size_t>(im.component)] !=
                    scenes::linear_to_srgb8(static_cast<float>(a));
      ++checked;
    }
  }
  EXPECT_GT(checked, 200);
  EXPECT_EQ(mismatches, 0);
  // Rocks: COLOR_0 is the solid albedo at each vertex of the rock's own mesh, in its frame.
  int rocks = 0;
  for (const scenes::Rock& r : scene.rocks) {
    SCOPED_TRACE(r.name);
    if (!r.albedo) continue;
    ++rocks;
    const tinygltf::Node& n = m.nodes[static_cast<size_t>(l.node.at(r.name))];
    const tinygltf::Primitive& p = m.meshes[static_cast<size_t>(n.mesh)].primitives.at(0);
    ASSERT_TRUE(p.attributes.count("COLOR_0"));
    const auto colour = read_accessor<float>(m, p.attributes.at("COLOR_0"), 3);
    ASSERT_EQ(colour.size(), 3 * r.mesh->positions.size());
    double lo = 1, hi = 0;
    for (size_t k = 0; k < r.mesh->positions.size(); ++k) {
      EXPECT_EQ(colour[3 * k], colour[3 * k + 1]);  // grey
      lo = std::min(lo, static_cast<double>(colour[3 * k]));
      hi = std::max(hi, static_cast<double>(colour[3 * k]));
    }
    // Within the albedo's clamp, and textured (not one flat value).
    EXPECT_GE(lo, r.albedo->spec().min - 1e-6);
    EXPECT_LE(hi, r.albedo->spec().max + 1e-6);
    EXPECT_GT(hi - lo, 0.02);
    // The first vertex against an evaluation at its position with the band limit of the mean edge.
    // Dust on the faces turned up: the cosine of vertex 0's normal (its faces' area-weighted sum)
    // with up (-z of the rock frame).
    const scenes::Mesh& mesh = *r.mesh;
    double edges = 0;
    Vec3d normal0 = Vec3d::Zero();
    for (size_t k = 0; k + 2 < mesh.indices.size(); k += 3) {
      const Vec3d a = mesh.positions[mesh.indices[k]].cast<double>(), b = mesh.positions[mesh.indices[k + 1]].cast<double>(),
                  c = mesh.positions[mesh.indices[k + 2]].cast<double>();
      edges += (b - a).norm() + (c - b).norm() + (a - c).norm();
      if (mesh.indices[k] == 0 || mesh.indices[k + 1] == 0 || mesh.indices[k + 2] == 0) normal0 += (b - a).cross(c - a);
    }
    const double footprint = edges / static_cast<double>(mesh.indices.size());
    const Vec3d v0 = mesh.positions[0].cast<double>();
    EXPECT_NEAR(colour[0], r.albedo->at(v0.x(), v0.y(), v0.z(), footprint, -normal0.normalized().z()), 1e-6);
  }
  EXPECT_GT(rocks, 0) << "the default scene's rocks have a procedural albedo";
}

TEST(SceneExport, CamerasAreTheLinearisedModelsAsGltfHoldsThem) {
  const Loaded& l = exported();
  const tinygltf::Model& m = l.model;
  const scenes::Scene scene = scenes::default_scene();
  ASSERT_EQ(m.cameras.size(), scene.rover.rig.cameras.size());
  for (const rover::RigCamera& cam : scene.rover.rig.cameras) {
    SCOPED_TRACE(cam.name);
    const std::string label = cam.name + " (pinhole approximation)";
    ASSERT_TRUE(l.node.count(label));
    const tinygltf::Node& n = m.nodes[static_cast<size_t>(l.node.at(label))];
    const tinygltf::Camera& c = m.cameras[static_cast<size_t>(n.camera)];
    EXPECT_EQ(c.name, label);
    const auto& ex = c.extras.Get("mastsim");
    const int w = ex.Get("width").GetNumberAsInt(), h = ex.Get("height").GetNumberAsInt();
    const double cx = ex.Get("cx").GetNumberAsDouble(), cy = ex.Get("cy").GetNumberAsDouble();
    const double skew = ex.Get("skew_dropped").GetNumberAsDouble();
    // glTF's projection: P00 = 1 / (aspect · tan(yfov / 2)), P11 = 1 / tan(yfov / 2) in NDC.
    const double fy = h / 2.0 / std::tan(c.perspective.yfov / 2), fx = fy * w / h / c.perspective.aspectRatio;
    const Eigen::Matrix3d r = rotation_of(n);
    const Vec3d t(n.translation[0], n.translation[1], n.translation[2]);
    const camera::CameraModel lin = camera::linearize(scene.camera_in_site(cam.name, 0.3, -0.4));
    // The linearised model's own K [R | t], its skew set to zero: what glTF can hold.
    camera::PinholeKRt krt = camera::krt_from_cahv(std::get<camera::Cahv<double>>(lin.params));
    EXPECT_NEAR(krt.k(0, 1), skew, 1e-9);
    krt.k(0, 1) = 0;
    double worst = 0, worst_lin = 0, skew_bound = 0;
    for (int k = 0; k < 25; ++k) {
      // Points in front of the camera over its field: along the linearised model's own rays.
      const Eigen::Vector2d px(w * (0.05 + 0.9 * (k % 5) / 4.0), h * (0.05 + 0.9 * (k / 5) / 4.0));
      const auto ray = camera::unproject(lin, px);
      ASSERT_TRUE(ray);
      const Vec3d p = ray->origin + (2.0 + k) * ray->direction;
      const Vec3d q = r.transpose() * (p - t);  // glTF camera: x right, y up, looking along -z
      ASSERT_LT(q.z(), 0);
      const Eigen::Vector2d g(cx + fx * q.x() / -q.z(), cy - fy * q.y() / -q.z());
      const Vec3d e = krt.k * (krt.r * p + krt.t);
      worst = std::max(worst, (g - e.head<2>() / e.z()).norm());
      worst_lin = std::max(worst_lin, (g - px).norm());
      const Vec3d pc = krt.r * p + krt.t;
      skew_bound = std::max(skew_bound, std::abs(skew * pc.y() / pc.z()));
    }
    // glTF keeps the skew-free pinhole to double precision (JSON numbers written with 17 digits).
    EXPECT_LT(worst, 1e-6);
    // Against the linearised model itself, the dropped skew is the whole difference.
    EXPECT_LE(worst_lin, skew_bound + 1e-6);
  }
}

TEST(SceneExport, TheBytesDoNotDependOnTheThreadCount) {
  const scenes::Scene scene = scenes::default_scene();
  const std::string all = render::export_glb(scene, quick());
  std::string one;
  tbb::task_arena(1).execute([&] { one = render::export_glb(scene, quick()); });
  EXPECT_TRUE(all == one);
}

TEST(SceneExport, BadOptionsAreRefusedNamingTheFlag) {
  const scenes::Scene scene = scenes::default_scene();
  auto refused = [&](render::ExportOptions o, const std::string& flag) {
    try {
      render::export_glb(scene, o);
      ADD_FAILURE() << flag << " accepted";
    } catch (const InputError& e) {
      EXPECT_EQ(e.source(), flag) << e.what();
    }
  };
  render::ExportOptions o = quick();
  o.texel_m = 0;
  refused(o, "--texel");
  o = quick();
  o.texel_m = 1e-5;  // a 0.65 m board in 65 000 texels
  refused(o, "--texel");
  o = quick();
  o.terrain_texel_m = std::nan("");
  refused(o, "--terrain-texel");
  o = quick();
  o.supersample = 0;
  refused(o, "--supersample");
  o = quick();
  o.pan = INFINITY;
  refused(o, "--pan");
}

}  // namespace
