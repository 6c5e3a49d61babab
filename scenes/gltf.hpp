#pragma once
// glTF 2.0 meshes. load_gltf reads a .gltf (external or data-URI buffers and images) or a .glb and
// merges every triangle primitive of the default scene (or of all root nodes when there is no
// scene, or of all meshes when there is no node) into one Mesh, node transforms applied.
// write_glb writes a Mesh as one self-contained .glb.
//
// What a loaded Mesh keeps of the glTF material model (cameras are monochrome):
//  - base_albedo: the luminance 0.2126 R + 0.7152 G + 0.0722 B of baseColorFactor (linear); 1 when
//    the primitive has no material (the glTF default material is white);
//  - texture: baseColorTexture decoded (8- or 16-bit, 1-4 channels), sRGB converted to linear and
//    then to luminance; alpha is ignored. Only TEXCOORD_0 is read; samplers are taken as REPEAT.
//  - One Mesh has one material: it is the first textured material of the triangle primitives, or
//    the first material when none is textured. Primitives without TEXCOORD_0 get uv (0, 0) when
//    another primitive has texture coordinates.
//  - Modes TRIANGLES, TRIANGLE_STRIP and TRIANGLE_FAN are read; points and lines are skipped.
//    Node transforms with a negative determinant flip the winding back to counter-clockwise.
#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "scenes/mesh.hpp"

namespace mastsim::scenes {

// Throws InputError (source = path, line 0, field = the glTF field, e.g.
// "meshes[0].primitives[0].attributes.POSITION") for a missing or unreadable file, a file that is
// not glTF, no triangle primitive, out-of-range indices or references, non-finite positions,
// a TEXCOORD_0 count that differs from POSITION's, accessors outside their buffers, etc.
Mesh load_gltf(const std::filesystem::path& path);
// The same from the file's bytes: `source` names it in errors, external URIs are relative to
// `base_dir`.
Mesh parse_gltf(const std::string& bytes, const std::string& source, const std::filesystem::path& base_dir);

// The bytes of a .glb holding `mesh`: POSITION, NORMAL (area-weighted vertex normals), TEXCOORD_0
// (when the mesh has uvs), indices (16-bit when there are at most 65536 vertices, else 32-bit),
// one material with baseColorFactor (base_albedo, base_albedo, base_albedo, 1) and, when the mesh
// has a texture and uvs, baseColorTexture as an embedded 8-bit grey PNG of the sRGB-encoded albedo.
// Deterministic: the same mesh gives the same bytes. Throws std::invalid_argument for a mesh that
// is not valid (no triangle, indices out of range, uv count mismatch, non-finite positions).
std::string encode_glb(const Mesh& mesh);

// Writes encode_glb(mesh) to `path` atomically (temporary file in the same folder, then rename).
void write_glb(const Mesh& mesh, const std::filesystem::path& path);

// Builds one self-contained .glb: binary data goes into buffer 0 (each bufferView 4-byte aligned),
// everything else into doc() (nodes, meshes, materials, cameras, extensions), whose keys nlohmann
// keeps sorted, so the same calls give the same bytes. encode_glb and the scene export
// (render/scene_export.hpp) write through it.
class GlbBuilder {
 public:
  GlbBuilder();
  nlohmann::json& doc() { return doc_; }
  // A bufferView of the bytes (target 34962: vertex attributes, 34963: indices, 0: none); its index.
  size_t add_view(const void* data, size_t bytes, int target);
  // Accessors of new views; their indices. Positions carry the min and max glTF requires; indices
  // are 16-bit when every index is below 65536, else 32-bit. Throws std::invalid_argument for
  // non-finite values.
  size_t add_vec3(const std::vector<Eigen::Vector3f>& values, bool with_bounds);
  size_t add_vec2(const std::vector<Eigen::Vector2f>& values);
  size_t add_indices(const std::vector<uint32_t>& indices);
  // An image (8-bit grey PNG of the sRGB-encoded linear albedo, row 0 at v = 0), its sampler
  // (bilinear; REPEAT, or CLAMP_TO_EDGE) and its texture; the texture's index.
  size_t add_grey_texture(int width, int height, const std::vector<float>& linear_albedo, bool repeat, const std::string& name);
  // The .glb: the JSON chunk with bufferViews, accessors and the buffer added, then the BIN chunk.
  std::string finish();

 private:
  nlohmann::json doc_;
  nlohmann::json views_ = nlohmann::json::array(), accessors_ = nlohmann::json::array();
  std::string bin_;
};

// The sRGB transfer function (IEC 61966-2-1) on [0, 1], and its 8-bit forms.
double srgb_to_linear(double encoded);
double linear_to_srgb(double linear);
uint8_t linear_to_srgb8(double linear);  // clamps to [0, 1], rounds to nearest
float srgb8_to_linear(uint8_t encoded);

}  // namespace mastsim::scenes
