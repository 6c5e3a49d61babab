// Texture::sample (bilinear, texel centres at (i + 0.5) / width, REPEAT wrapping) and
// Mesh::albedo_at (barycentric uv interpolation times base_albedo).
#include "scenes/mesh.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace mastsim::scenes {
namespace {

Texture ramp4x2() {
  Texture t;
  t.width = 4;
  t.height = 2;
  t.albedo = {0.0f, 0.1f, 0.2f, 0.3f,   // row 0 (v = 0)
              0.4f, 0.5f, 0.6f, 0.7f};  // row 1
  return t;
}

TEST(TextureSample, TexelCentresGiveTexelValues) {
  const Texture t = ramp4x2();
  for (int j = 0; j < 2; ++j) {
    for (int i = 0; i < 4; ++i) {
      EXPECT_FLOAT_EQ(t.sample((i + 0.5f) / 4, (j + 0.5f) / 2), t.albedo[j * 4 + i]) << i << "," << j;
    }
  }
}

TEST(TextureSample, BilinearBetweenCentres) {
  const Texture t = ramp4x2();
  // Halfway between texels (0,0), (1,0), (0,1), (1,1): their mean.
  EXPECT_NEAR(t.sample(0.25f, 0.5f), (0.0f + 0.1f + 0.4f + 0.5f) / 4, 1e-6);
  // A quarter of the way from texel 1 to texel 2 along u, on row 0.
  EXPECT_NEAR(t.sample((1.5f + 0.25f) / 4, 0.25f), 0.1f + 0.25f * 0.1f, 1e-6);
}

TEST(TextureSample, WrapsLikeGltfRepeat) {
  const Texture t = ramp4x2();
  // u = 0 lies halfway between the last texel and the first one of the row.
  EXPECT_NEAR(t.sample(0.0f, 0.25f), (0.3f + 0.0f) / 2, 1e-6);
  EXPECT_NEAR(t.sample(1.0f, 0.25f), (0.3f + 0.0f) / 2, 1e-6);
  // v wraps too: v = 0 is halfway between row 1 and row 0.
  EXPECT_NEAR(t.sample(0.125f, 0.0f), (0.0f + 0.4f) / 2, 1e-6);
  for (const float u : {0.05f, 0.3f, 0.61f, 0.93f}) {
    for (const float v : {0.1f, 0.45f, 0.8f}) {
      EXPECT_NEAR(t.sample(u + 1.0f, v), t.sample(u, v), 1e-6);
      EXPECT_NEAR(t.sample(u - 3.0f, v + 2.0f), t.sample(u, v), 1e-6);
      EXPECT_NEAR(t.sample(u, v - 1.0f), t.sample(u, v), 1e-6);
    }
  }
}

TEST(TextureSample, ConstantAndEmptyTextures) {
  Texture c;
  c.width = 3;
  c.height = 5;
  c.albedo.assign(15, 0.42f);
  EXPECT_FLOAT_EQ(c.sample(0.0f, 0.0f), 0.42f);
  EXPECT_FLOAT_EQ(c.sample(0.77f, -12.3f), 0.42f);
  EXPECT_FLOAT_EQ(c.sample(NAN, 0.5f), 0.42f);  // no crash on non-finite coordinates
  const Texture none;
  EXPECT_FLOAT_EQ(none.sample(0.3f, 0.3f), 1.0f);
}

TEST(MeshAlbedo, InterpolatesUvAndMultipliesBaseAlbedo) {
  Mesh m;
  m.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  m.uvs = {{0.125f, 0.25f}, {0.625f, 0.25f}, {0.125f, 0.75f}};
  m.indices = {0, 1, 2};
  m.base_albedo = 0.5f;
  m.texture = ramp4x2();
  EXPECT_NEAR(m.albedo_at(0, 0, 0), 0.5f * 0.0f, 1e-6);  // vertex 0: texel (0, 0)
  EXPECT_NEAR(m.albedo_at(0, 1, 0), 0.5f * 0.2f, 1e-6);  // vertex 1: texel (2, 0)
  EXPECT_NEAR(m.albedo_at(0, 0, 1), 0.5f * 0.4f, 1e-6);  // vertex 2: texel (0, 1)
  EXPECT_NEAR(m.albedo_at(0, 0.5f, 0), 0.5f * 0.1f, 1e-6);
  // Without a texture or without uvs: base_albedo.
  Mesh plain = m;
  plain.texture = Texture{};
  EXPECT_FLOAT_EQ(plain.albedo_at(0, 0.2f, 0.3f), 0.5f);
  plain = m;
  plain.uvs.clear();
  EXPECT_FLOAT_EQ(plain.albedo_at(0, 0.2f, 0.3f), 0.5f);
  EXPECT_FLOAT_EQ(m.albedo_at(7, 0.2f, 0.3f), 0.5f);  // a triangle that does not exist
}

}  // namespace
}  // namespace mastsim::scenes
