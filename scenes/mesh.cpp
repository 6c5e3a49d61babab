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
  auto wrap = [](int i, int n) { return i < 0 ? i + n : (i >= n ? i - n : i); };
  const int i0 = wrap(static_cast<int>(fx0), width), i1 = wrap(static_cast<int>(fx0) + 1, width);
  const int j0 = wrap(static_cast<int>(fy0), height), j1 = wrap(static_cast<int>(fy0) + 1, height);
  auto at = [&](int i, int j) { return static_cast<double>(albedo[static_cast<size_t>(j) * width + i]); };
  const double top = at(i0, j0) + fx * (at(i1, j0) - at(i0, j0));
  const double bottom = at(i0, j1) + fx * (at(i1, j1) - at(i0, j1));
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
