#include "scenes/mesh.hpp"

#include <cmath>

namespace mastsim::scenes {

namespace {
// Wraps a coordinate to [0, 1) (glTF REPEAT); non-finite coordinates map to 0.
double wrap01(double t) {
  if (!std::isfinite(t)) return 0.0;
  const double w = t - std::floor(t);
  return w < 1.0 ? w : 0.0;  // t - floor(t) can round up to 1 for tiny negative t
}
}  // namespace

float Texture::sample(float u, float v) const {
  if (width <= 0 || height <= 0 || albedo.size() < static_cast<size_t>(width) * height) {
    return 1.0f;  // no texture: the identity of the multiplication by base_albedo
  }
  // Texel (i, j) covers u in [i, i+1) / width; its centre is at (i + 0.5) / width.
  const double x = wrap01(u) * width - 0.5;
  const double y = wrap01(v) * height - 0.5;
  const double fx0 = std::floor(x), fy0 = std::floor(y);
  const double fx = x - fx0, fy = y - fy0;
  // x is in [-0.5, width - 0.5), so one neighbour at most wraps.
  const int i0 = static_cast<int>(fx0) < 0 ? width - 1 : static_cast<int>(fx0);
  const int i1 = i0 + 1 == width ? 0 : i0 + 1;
  const int j0 = static_cast<int>(fy0) < 0 ? height - 1 : static_cast<int>(fy0);
  const int j1 = j0 + 1 == height ? 0 : j0 + 1;
  const float* r0 = &albedo[static_cast<size_t>(j0) * width];
  const float* r1 = &albedo[static_cast<size_t>(j1) * width];
  const double top = r0[i0] + fx * (r0[i1] - r0[i0]);
  const double bottom = r1[i0] + fx * (r1[i1] - r1[i0]);
  return static_cast<float>(top + fy * (bottom - top));
}

float Mesh::albedo_at(uint32_t tri, float b1, float b2) const {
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
