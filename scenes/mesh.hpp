#pragma once
// Triangle meshes with an optional albedo texture, in an object's own frame (metres).
// Cameras are monochrome, so albedo is one linear channel in [0, 1].
#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <vector>

namespace mastsim::scenes {

struct Texture {
  int width = 0, height = 0;
  std::vector<float> albedo;  // row-major, row 0 at v = 0, linear (not sRGB)
  // Bilinear sample at texture coordinates (u, v), wrapping (glTF REPEAT).
  float sample(float u, float v) const;
};

struct Mesh {
  std::vector<Eigen::Vector3f> positions;
  std::vector<Eigen::Vector2f> uvs;      // empty, or one per position
  std::vector<uint32_t> indices;         // three per triangle, counter-clockwise seen from outside
  float base_albedo = 0.25f;             // multiplies the texture (glTF baseColorFactor)
  Texture texture;                       // width 0: none

  size_t triangles() const { return indices.size() / 3; }
  // Albedo at a hit on triangle `tri` with barycentric coordinates (b1, b2) (Embree's u, v).
  float albedo_at(uint32_t tri, float b1, float b2) const;
};

}  // namespace mastsim::scenes
