#pragma once
// Triangle meshes with an optional albedo texture, in an object's own frame (metres).
// Cameras are monochrome, so albedo is one linear channel in [0, 1].
#include <Eigen/Core>
#include <cmath>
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

// Inline: the renderer samples textures for every ray.
namespace detail {
// Wraps a coordinate to [0, 1) (glTF REPEAT); non-finite coordinates map to 0.
inline double wrap01(double t) {
  if (!std::isfinite(t)) return 0.0;
  const double w = t - std::floor(t);
  return w < 1.0 ? w : 0.0;  // t - floor(t) can round up to 1 for tiny negative t
}
}  // namespace detail

inline float Texture::sample(float u, float v) const {
  if (width <= 0 || height <= 0 || albedo.size() < static_cast<size_t>(width) * height) {
    return 1.0f;  // no texture: the identity of the multiplication by base_albedo
  }
  // Texel (i, j) covers u in [i, i+1) / width; its centre is at (i + 0.5) / width. Float math:
  // texture coordinates of a few tiles keep 1/2048-texel resolution.
  const float x = static_cast<float>(detail::wrap01(u)) * static_cast<float>(width) - 0.5f;
  const float y = static_cast<float>(detail::wrap01(v)) * static_cast<float>(height) - 0.5f;
  const float fx0 = std::floor(x), fy0 = std::floor(y);
  const float fx = x - fx0, fy = y - fy0;
  // x is in [-0.5, width - 0.5), so one neighbour at most wraps.
  const int i0 = fx0 < 0 ? width - 1 : static_cast<int>(fx0);
  const int i1 = i0 + 1 >= width ? 0 : i0 + 1;
  const int j0 = fy0 < 0 ? height - 1 : static_cast<int>(fy0);
  const int j1 = j0 + 1 >= height ? 0 : j0 + 1;
  const float* r0 = &albedo[static_cast<size_t>(j0) * width];
  const float* r1 = &albedo[static_cast<size_t>(j1) * width];
  const float top = r0[i0] + fx * (r0[i1] - r0[i0]);
  const float bottom = r1[i0] + fx * (r1[i1] - r1[i0]);
  return top + fy * (bottom - top);
}

inline float Mesh::albedo_at(uint32_t tri, float b1, float b2) const {
  const size_t k = static_cast<size_t>(tri) * 3;
  if (texture.width <= 0 || uvs.empty() || k + 3 > indices.size()) {
    return base_albedo;
  }
  const uint32_t a = indices[k], b = indices[k + 1], c = indices[k + 2];
  if (a >= uvs.size() || b >= uvs.size() || c >= uvs.size()) return base_albedo;
  const float b0 = 1.0f - b1 - b2;
  const Eigen::Vector2f uv = b0 * uvs[a] + b1 * uvs[b] + b2 * uvs[c];
  return base_albedo * texture.sample(uv.x(), uv.y());
}

}  // namespace mastsim::scenes
