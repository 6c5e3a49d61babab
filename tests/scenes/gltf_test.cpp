// load_gltf / encode_glb / write_glb: round trips, hand-written .gltf files (data-URI and external
// buffers, external PNG image, node transforms, strips, non-indexed), and bad files.
#include "scenes/gltf.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/error.hpp"
#include "scenes/procedural.hpp"
#include "scenes_test_util.hpp"

namespace mastsim::scenes {
namespace {

using nlohmann::json;
using testing::GltfBuilder;
using testing::kTriangle;
using testing::TempDir;

void expect_same_geometry(const Mesh& a, const Mesh& b) {
  ASSERT_EQ(a.positions.size(), b.positions.size());
  for (size_t k = 0; k < a.positions.size(); ++k) ASSERT_EQ(a.positions[k], b.positions[k]) << k;
  ASSERT_EQ(a.uvs.size(), b.uvs.size());
  for (size_t k = 0; k < a.uvs.size(); ++k) ASSERT_EQ(a.uvs[k], b.uvs[k]) << k;
  ASSERT_EQ(a.indices, b.indices);
}

// Linear albedo through 8-bit sRGB: the error is at most half a code step times the slope of the
// sRGB decoding curve, which stays below 2 for albedos up to 0.8, so below 1/255.
void expect_same_texture(const Texture& a, const Texture& b) {
  ASSERT_EQ(a.width, b.width);
  ASSERT_EQ(a.height, b.height);
  ASSERT_EQ(a.albedo.size(), b.albedo.size());
  for (size_t k = 0; k < a.albedo.size(); ++k) ASSERT_NEAR(a.albedo[k], b.albedo[k], 1.0 / 255) << k;
}

Mesh quad_with_texture() {
  Mesh m;
  m.positions = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}};
  m.uvs = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
  m.indices = {0, 1, 2, 0, 2, 3};
  m.base_albedo = 0.7f;
  m.texture.width = 7;  // not square, not a power of two: catches row/column mix-ups
  m.texture.height = 5;
  for (int k = 0; k < 35; ++k) m.texture.albedo.push_back(0.8f * static_cast<float>(k) / 34.0f);
  return m;
}

TEST(Srgb, TransferFunctionRoundTrips) {
  for (int c = 0; c < 256; ++c) EXPECT_EQ(linear_to_srgb8(srgb8_to_linear(static_cast<uint8_t>(c))), c);
  EXPECT_DOUBLE_EQ(srgb_to_linear(0.0), 0.0);
  EXPECT_DOUBLE_EQ(srgb_to_linear(1.0), 1.0);
  EXPECT_NEAR(srgb_to_linear(0.5), 0.214041, 1e-6);
  EXPECT_EQ(linear_to_srgb8(-1.0), 0);
  EXPECT_EQ(linear_to_srgb8(2.0), 255);
}

TEST(GlbRoundTrip, TexturedQuad) {
  TempDir dir;
  const Mesh m = quad_with_texture();
  write_glb(m, dir / "quad.glb");
  const Mesh back = load_gltf(dir / "quad.glb");
  expect_same_geometry(m, back);
  EXPECT_FLOAT_EQ(back.base_albedo, m.base_albedo);
  expect_same_texture(m.texture, back.texture);
  // The file is a valid GLB: header length equals the file size, chunks 4-byte aligned.
  const std::string bytes = testing::read_bytes(dir / "quad.glb");
  ASSERT_GE(bytes.size(), 28u);
  EXPECT_EQ(bytes.substr(0, 4), "glTF");
  uint32_t length = 0;
  std::memcpy(&length, bytes.data() + 8, 4);
  EXPECT_EQ(length, bytes.size());
  EXPECT_EQ(bytes.size() % 4, 0u);
  EXPECT_EQ(bytes, encode_glb(m));  // deterministic
  // No temporary file is left next to it.
  int entries = 0;
  for ([[maybe_unused]] const auto& e : std::filesystem::directory_iterator(dir.path())) ++entries;
  EXPECT_EQ(entries, 1);
}

TEST(GlbRoundTrip, GeneratedRock) {
  TempDir dir;
  RockSpec spec;
  spec.texture_size = 64;
  const Mesh m = generate_rock(7, spec);
  write_glb(m, dir / "rock.glb");
  const Mesh back = load_gltf(dir / "rock.glb");
  expect_same_geometry(m, back);
  EXPECT_FLOAT_EQ(back.base_albedo, m.base_albedo);
  expect_same_texture(m.texture, back.texture);
}

TEST(GlbRoundTrip, UntexturedMeshWithoutUvsAnd32BitIndices) {
  TempDir dir;
  TerrainSpec spec;  // 301 x 301 vertices: more than 65536, so 32-bit indices
  spec.size_m = 30.0;
  Mesh m = generate_terrain(3, spec).mesh;
  ASSERT_GT(m.positions.size(), 65536u);
  m.uvs.clear();
  m.texture = Texture{};
  m.base_albedo = 0.3f;
  write_glb(m, dir / "terrain.glb");
  const Mesh back = load_gltf(dir / "terrain.glb");
  expect_same_geometry(m, back);
  EXPECT_FLOAT_EQ(back.base_albedo, 0.3f);
  EXPECT_EQ(back.texture.width, 0);
}

TEST(GlbWrite, RejectsInvalidMeshes) {
  Mesh m = quad_with_texture();
  m.indices.push_back(9);
  EXPECT_THROW(encode_glb(m), std::invalid_argument);
  m = quad_with_texture();
  m.uvs.pop_back();
  EXPECT_THROW(encode_glb(m), std::invalid_argument);
  m = quad_with_texture();
  m.positions[1].x() = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW(encode_glb(m), std::invalid_argument);
  EXPECT_THROW(encode_glb(Mesh{}), std::invalid_argument);
}

TEST(GltfLoad, DataUriBufferWithTransformsStripAndNonIndexed) {
  TempDir dir;
  GltfBuilder g;
  const int pos = g.positions(kTriangle);
  const int idx = g.indices16({0, 1, 2});
  const int tri = g.mesh({{"attributes", {{"POSITION", pos}}}, {"indices", idx}, {"material", 0}});
  // A strip of 4 vertices (2 triangles), without indices.
  const int strip_pos = g.positions({0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0});
  const int strip = g.mesh({{"attributes", {{"POSITION", strip_pos}}}, {"mode", 5}});
  // Points: skipped.
  const int points = g.mesh({{"attributes", {{"POSITION", pos}}}, {"mode", 0}});
  g.doc["materials"] = json::array({{{"pbrMetallicRoughness", {{"baseColorFactor", {0.2, 0.4, 0.6, 1.0}}}}}});
  g.doc["nodes"] = json::array({
      {{"mesh", tri}, {"translation", {1.0, 2.0, 3.0}}},
      {{"mesh", tri}, {"scale", {-2.0, 1.0, 1.0}}},  // mirrored: winding must be flipped back
      {{"children", {3}}, {"rotation", {0.0, 0.0, std::sqrt(0.5), std::sqrt(0.5)}}},  // 90 deg about z
      {{"mesh", strip}},
      {{"mesh", points}},
      {{"mesh", tri}},  // not in the scene: ignored
  });
  g.doc["scenes"] = json::array({{{"nodes", {0, 1, 2, 4}}}});
  g.doc["scene"] = 0;
  testing::write_bytes(dir / "t.gltf", g.text());
  const Mesh m = load_gltf(dir / "t.gltf");
  ASSERT_EQ(m.triangles(), 4u);
  ASSERT_EQ(m.positions.size(), 3u + 3u + 4u);
  EXPECT_TRUE(m.uvs.empty());
  EXPECT_FLOAT_EQ(m.base_albedo, static_cast<float>(0.2126 * 0.2 + 0.7152 * 0.4 + 0.0722 * 0.6));
  EXPECT_TRUE(m.positions[0].isApprox(Eigen::Vector3f(1, 2, 3)));
  EXPECT_TRUE(m.positions[1].isApprox(Eigen::Vector3f(2, 2, 3)));
  EXPECT_TRUE(m.positions[4].isApprox(Eigen::Vector3f(-2, 0, 0)));
  // Rotated strip: (1, 0, 0) -> (0, 1, 0).
  EXPECT_LT((m.positions[7] - Eigen::Vector3f(0, 1, 0)).norm(), 1e-6f);
  // Every triangle still faces +z (the mirrored copy too).
  for (size_t t = 0; t < m.triangles(); ++t) {
    const Eigen::Vector3f a = m.positions[m.indices[3 * t]], b = m.positions[m.indices[3 * t + 1]],
                          c = m.positions[m.indices[3 * t + 2]];
    EXPECT_GT((b - a).cross(c - a).z(), 0.0f) << "triangle " << t;
  }
}

TEST(GltfLoad, AllRootNodesWithoutSceneAndTexcoords) {
  TempDir dir;
  GltfBuilder g;
  const int pos = g.positions(kTriangle);
  const int uv = g.texcoords({0, 0, 0.5f, 0, 0, 0.5f});
  const int tri = g.mesh({{"attributes", {{"POSITION", pos}, {"TEXCOORD_0", uv}}}});
  g.doc["nodes"] = json::array({{{"mesh", tri}}, {{"mesh", tri}, {"children", {2}}}, {{"mesh", tri}}});
  testing::write_bytes(dir / "t.gltf", g.text());
  const Mesh m = load_gltf(dir / "t.gltf");
  EXPECT_EQ(m.triangles(), 3u);
  ASSERT_EQ(m.uvs.size(), 9u);
  EXPECT_EQ(m.uvs[4], Eigen::Vector2f(0.5f, 0.0f));
  EXPECT_FLOAT_EQ(m.base_albedo, 1.0f);  // no material: the glTF default (white)
}

TEST(GltfLoad, ExternalBufferAndImage) {
  TempDir dir;
  // Take the PNG that encode_glb embeds, and reference it as an external file.
  const Mesh quad = quad_with_texture();
  const std::string glb = encode_glb(quad);
  uint32_t json_len = 0;
  std::memcpy(&json_len, glb.data() + 12, 4);
  const json doc = json::parse(glb.substr(20, json_len));
  const json& view = doc["bufferViews"][doc["images"][0]["bufferView"].get<int>()];
  const std::string png = glb.substr(20 + json_len + 8 + view["byteOffset"].get<size_t>(), view["byteLength"].get<size_t>());
  ASSERT_EQ(png.substr(1, 3), "PNG");
  testing::write_bytes(dir / "albedo.png", png);

  GltfBuilder g;
  std::vector<float> xyz, uv;
  for (const auto& p : quad.positions) xyz.insert(xyz.end(), {p.x(), p.y(), p.z()});
  for (const auto& t : quad.uvs) uv.insert(uv.end(), {t.x(), t.y()});
  const int pos = g.positions(xyz);
  const int tc = g.texcoords(uv);
  const int idx = g.indices16({0, 1, 2, 0, 2, 3});
  g.mesh({{"attributes", {{"POSITION", pos}, {"TEXCOORD_0", tc}}}, {"indices", idx}, {"material", 0}});
  g.doc["materials"] = json::array(
      {{{"pbrMetallicRoughness", {{"baseColorFactor", {0.5, 0.5, 0.5, 1.0}}, {"baseColorTexture", {{"index", 0}}}}}}});
  g.doc["textures"] = json::array({{{"source", 0}}});
  g.doc["images"] = json::array({{{"uri", "albedo.png"}}});
  testing::write_bytes(dir / "quad.bin", g.bin);
  testing::write_bytes(dir / "quad.gltf", g.text("quad.bin"));
  const Mesh m = load_gltf(dir / "quad.gltf");
  expect_same_geometry(quad, m);
  EXPECT_FLOAT_EQ(m.base_albedo, 0.5f);
  expect_same_texture(quad.texture, m.texture);
}

// ----- bad files ---------------------------------------------------------------------------

// Loads `path` and returns the InputError's field, failing the test if anything else happens.
std::string error_field(const std::filesystem::path& path, const std::string& message_part = "") {
  try {
    load_gltf(path);
  } catch (const InputError& e) {
    EXPECT_EQ(e.source(), path.string());
    EXPECT_EQ(e.line(), 0);
    EXPECT_NE(std::string(e.what()).find(path.string()), std::string::npos) << e.what();
    if (!message_part.empty()) {
      EXPECT_NE(std::string(e.what()).find(message_part), std::string::npos) << e.what();
    }
    return e.field();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "not an InputError: " << e.what();
    return "<other exception>";
  }
  ADD_FAILURE() << path << " loaded";
  return "<no error>";
}

// A valid one-triangle document; tests break one thing.
struct OneTriangle {
  GltfBuilder g;
  int pos, idx;
  json primitive;
  OneTriangle() {
    pos = g.positions(kTriangle);
    idx = g.indices16({0, 1, 2});
    primitive = {{"attributes", {{"POSITION", pos}}}, {"indices", idx}};
  }
  std::string text() {
    g.doc["meshes"] = json::array({{{"primitives", json::array({primitive})}}});
    g.doc["nodes"] = json::array({{{"mesh", 0}}});
    g.doc["scenes"] = json::array({{{"nodes", {0}}}});
    return g.text();
  }
};

TEST(GltfBad, TheValidBaseCaseLoads) {
  TempDir dir;
  OneTriangle t;
  testing::write_bytes(dir / "ok.gltf", t.text());
  EXPECT_EQ(load_gltf(dir / "ok.gltf").triangles(), 1u);
}

TEST(GltfBad, MissingFileAndFolder) {
  TempDir dir;
  EXPECT_EQ(error_field(dir / "nope.glb", "no such file"), "");
  EXPECT_EQ(error_field(dir.path(), "no such file"), "");
}

TEST(GltfBad, NotGltf) {
  TempDir dir;
  testing::write_bytes(dir / "text.gltf", "hello, this is not JSON\n");
  EXPECT_EQ(error_field(dir / "text.gltf", "not a valid glTF"), "");
  testing::write_bytes(dir / "empty.glb", "");
  EXPECT_EQ(error_field(dir / "empty.glb"), "");
  testing::write_bytes(dir / "obj.gltf", "{\"hello\": [1, 2, 3]}");  // JSON but no asset.version
  EXPECT_EQ(error_field(dir / "obj.gltf"), "");
}

TEST(GltfBad, TruncatedAndCorruptGlb) {
  TempDir dir;
  const std::string glb = encode_glb(quad_with_texture());
  for (const size_t keep : {size_t{12}, size_t{20}, size_t{100}, glb.size() / 2, glb.size() - 4}) {
    testing::write_bytes(dir / "cut.glb", glb.substr(0, keep));
    error_field(dir / "cut.glb");
  }
  std::string corrupt = glb;
  corrupt[12] = '\x7f';  // JSON chunk length
  corrupt[15] = '\x7f';
  testing::write_bytes(dir / "corrupt.glb", corrupt);
  error_field(dir / "corrupt.glb");
}

TEST(GltfBad, NoTriangles) {
  TempDir dir;
  GltfBuilder g;
  g.add_view(std::vector<float>{0.0f});  // a valid, non-empty buffer, but no mesh
  testing::write_bytes(dir / "nothing.gltf", g.text());
  EXPECT_EQ(error_field(dir / "nothing.gltf", "no triangle"), "meshes");
  OneTriangle t;
  t.primitive["mode"] = 1;  // lines
  testing::write_bytes(dir / "lines.gltf", t.text());
  EXPECT_EQ(error_field(dir / "lines.gltf", "points or lines"), "meshes[0].primitives[0].mode");
}

TEST(GltfBad, IndexOutOfRange) {
  TempDir dir;
  OneTriangle t;
  t.primitive["indices"] = t.g.indices16({0, 1, 3});
  testing::write_bytes(dir / "index.gltf", t.text());
  EXPECT_EQ(error_field(dir / "index.gltf", "out of range"), "meshes[0].primitives[0].indices");
  OneTriangle c;
  c.primitive["indices"] = c.g.indices16({0, 1, 2, 0});
  testing::write_bytes(dir / "count.gltf", c.text());
  EXPECT_EQ(error_field(dir / "count.gltf", "multiple of 3"), "meshes[0].primitives[0].indices");
}

TEST(GltfBad, NonFinitePosition) {
  TempDir dir;
  OneTriangle t;
  std::vector<float> xyz = kTriangle;
  xyz[4] = std::numeric_limits<float>::quiet_NaN();
  t.primitive["attributes"]["POSITION"] = t.g.positions(xyz);
  testing::write_bytes(dir / "nan.gltf", t.text());
  EXPECT_EQ(error_field(dir / "nan.gltf", "not finite"), "meshes[0].primitives[0].attributes.POSITION");
  OneTriangle i;
  xyz[4] = std::numeric_limits<float>::infinity();
  i.primitive["attributes"]["POSITION"] = i.g.positions(xyz);
  testing::write_bytes(dir / "inf.gltf", i.text());
  EXPECT_EQ(error_field(dir / "inf.gltf", "not finite"), "meshes[0].primitives[0].attributes.POSITION");
}

TEST(GltfBad, TexcoordCountMismatch) {
  TempDir dir;
  OneTriangle t;
  t.primitive["attributes"]["TEXCOORD_0"] = t.g.texcoords({0, 0, 1, 0});
  testing::write_bytes(dir / "uv.gltf", t.text());
  EXPECT_EQ(error_field(dir / "uv.gltf", "has 2 elements but POSITION has 3"),
            "meshes[0].primitives[0].attributes.TEXCOORD_0");
}

TEST(GltfBad, MissingOrMistypedPosition) {
  TempDir dir;
  OneTriangle t;
  t.primitive["attributes"] = {{"NORMAL", t.pos}};
  testing::write_bytes(dir / "nopos.gltf", t.text());
  EXPECT_EQ(error_field(dir / "nopos.gltf", "missing"), "meshes[0].primitives[0].attributes.POSITION");
  OneTriangle v;
  v.primitive["attributes"]["POSITION"] = v.g.add_accessor(0, 5126, 4, "VEC2");
  testing::write_bytes(dir / "vec2.gltf", v.text());
  EXPECT_EQ(error_field(dir / "vec2.gltf", "wrong type"), "meshes[0].primitives[0].attributes.POSITION");
}

TEST(GltfBad, AccessorOutsideItsBuffer) {
  TempDir dir;
  OneTriangle t;
  t.primitive["attributes"]["POSITION"] = t.g.add_accessor(0, 5126, 4, "VEC3");  // view holds 3
  testing::write_bytes(dir / "overrun.gltf", t.text());
  EXPECT_EQ(error_field(dir / "overrun.gltf", "lies outside"), "meshes[0].primitives[0].attributes.POSITION");
  OneTriangle b;
  b.primitive["attributes"]["POSITION"] = 17;
  testing::write_bytes(dir / "noacc.gltf", b.text());
  EXPECT_EQ(error_field(dir / "noacc.gltf"), "meshes[0].primitives[0].attributes.POSITION");
}

TEST(GltfBad, BadReferencesAndHierarchy) {
  TempDir dir;
  OneTriangle m;
  m.primitive["material"] = 3;
  testing::write_bytes(dir / "material.gltf", m.text());
  error_field(dir / "material.gltf");  // tinygltf or the loader: either way an InputError

  OneTriangle c;
  c.text();
  c.g.doc["nodes"] = json::array({{{"mesh", 0}, {"children", {1}}}, {{"children", {0}}}});
  testing::write_bytes(dir / "cycle.gltf", c.g.text());
  error_field(dir / "cycle.gltf");

  OneTriangle s;
  s.text();
  s.g.doc["scenes"] = json::array({{{"nodes", {5}}}});
  testing::write_bytes(dir / "scene.gltf", s.g.text());
  error_field(dir / "scene.gltf");

  OneTriangle x;
  x.text();
  x.g.doc["nodes"] = json::array({{{"mesh", 0}, {"translation", {1.0, 2.0}}}});
  testing::write_bytes(dir / "translation.gltf", x.g.text());
  error_field(dir / "translation.gltf");
}

TEST(GltfBad, MissingExternalBuffer) {
  TempDir dir;
  OneTriangle t;
  t.text();
  testing::write_bytes(dir / "ext.gltf", t.g.text("missing.bin"));
  EXPECT_EQ(error_field(dir / "ext.gltf"), "");
}

// The gltf fuzzer's first finding: a .glb whose image's bufferView runs past its buffer, which
// tinygltf 2.7 hands to stb_image unchecked (a heap over-read that only ASan sees). It is refused
// before decoding, naming the view; tinygltf alone refuses it too, as "Unknown image format", so
// only the message shows the check.
TEST(GltfBad, ImageBufferViewBeyondItsBufferIsRefusedBeforeDecoding) {
  const std::filesystem::path glb = MASTSIM_SOURCE_DIR "/tests/data/fuzz-regressions/gltf/image_buffer_view_beyond_its_buffer.glb";
  error_field(glb, "images[0]: bufferViews[3] lies outside buffers[0]");
}

// The gltf fuzzer's finding: a .glb whose PNG begins its data with an empty IDAT chunk, on which
// stb_image copies zero bytes into a null buffer (undefined behaviour, reported by UBSan only).
// It is refused before stb_image sees it, naming the image; the old path refused it too, but as
// "Unknown image format", after the undefined copy.
TEST(GltfBad, PngWithAnEmptyFirstIdatIsRefusedBeforeDecoding) {
  const std::filesystem::path glb = MASTSIM_SOURCE_DIR "/tests/data/fuzz-regressions/gltf/png_first_idat_chunk_empty.glb";
  error_field(glb, "images[0]: its PNG's first IDAT chunk is empty");
}

}  // namespace
}  // namespace mastsim::scenes
