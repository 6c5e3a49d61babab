// Procedural rocks and terrain: determinism, closed and outward-facing rock meshes, the rock frame,
// terrain height_at/normal_at against ray/triangle intersections, relief statistics, and the
// shipped rock assets against the generator.
#include "scenes/procedural.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "core/random.hpp"
#include "scenes/gltf.hpp"
#include "scenes_test_util.hpp"

namespace mastsim::scenes {
namespace {

using testing::TempDir;

bool same_bits(const Mesh& a, const Mesh& b) {
  auto eq = [](const auto& x, const auto& y) {
    return x.size() == y.size() && (x.empty() || std::memcmp(x.data(), y.data(), x.size() * sizeof(x[0])) == 0);
  };
  return eq(a.positions, b.positions) && eq(a.uvs, b.uvs) && eq(a.indices, b.indices) &&
         eq(a.texture.albedo, b.texture.albedo) && a.texture.width == b.texture.width &&
         a.texture.height == b.texture.height && std::memcmp(&a.base_albedo, &b.base_albedo, sizeof(float)) == 0;
}

// ----- rocks -------------------------------------------------------------------------------

TEST(Rock, SameSeedIsBitIdenticalAndSeedsDiffer) {
  const RockSpec spec;
  const Mesh a = generate_rock(42, spec), b = generate_rock(42, spec), c = generate_rock(43, spec);
  EXPECT_TRUE(same_bits(a, b));
  EXPECT_EQ(encode_glb(a), encode_glb(b));
  ASSERT_EQ(a.positions.size() > 0, true);
  size_t differing = 0;
  for (size_t k = 0; k < std::min(a.positions.size(), c.positions.size()); ++k) differing += a.positions[k] != c.positions[k];
  EXPECT_GT(differing, a.positions.size() / 2);
  EXPECT_NE(a.texture.albedo, c.texture.albedo);
}

struct Topology {
  size_t vertices = 0, edges = 0, faces = 0;
  size_t bad_edges = 0;      // undirected edges not shared by exactly two triangles
  size_t repeated_dir = 0;   // directed edges used twice (inconsistent orientation)
  double volume = 0.0;       // signed, from the divergence theorem
};

// Merges vertices at identical positions (the seam copies), then counts edges.
Topology topology(const Mesh& m) {
  std::map<std::array<float, 3>, uint32_t> weld;
  std::vector<uint32_t> id(m.positions.size());
  for (size_t k = 0; k < m.positions.size(); ++k) {
    const std::array<float, 3> key = {m.positions[k].x(), m.positions[k].y(), m.positions[k].z()};
    id[k] = weld.emplace(key, static_cast<uint32_t>(weld.size())).first->second;
  }
  std::map<std::pair<uint32_t, uint32_t>, int> undirected, directed;
  Topology t;
  t.vertices = weld.size();
  t.faces = m.triangles();
  for (size_t f = 0; f < m.triangles(); ++f) {
    const uint32_t v[3] = {id[m.indices[3 * f]], id[m.indices[3 * f + 1]], id[m.indices[3 * f + 2]]};
    for (int e = 0; e < 3; ++e) {
      const uint32_t a = v[e], b = v[(e + 1) % 3];
      ++undirected[std::minmax(a, b)];
      ++directed[{a, b}];
    }
    const Eigen::Vector3d p0 = m.positions[m.indices[3 * f]].cast<double>();
    const Eigen::Vector3d p1 = m.positions[m.indices[3 * f + 1]].cast<double>();
    const Eigen::Vector3d p2 = m.positions[m.indices[3 * f + 2]].cast<double>();
    t.volume += p0.dot(p1.cross(p2)) / 6.0;
  }
  t.edges = undirected.size();
  for (const auto& [e, n] : undirected) t.bad_edges += n != 2;
  for (const auto& [e, n] : directed) t.repeated_dir += n != 1;
  return t;
}

TEST(Rock, ClosedConsistentlyOrientedOutward) {
  for (const uint64_t seed : {1u, 2u, 3u, 99u}) {
    RockSpec spec;
    spec.texture_size = 16;
    spec.roughness = 0.2;
    const Mesh m = generate_rock(seed, spec);
    EXPECT_EQ(m.triangles(), 5120u);
    const Topology t = topology(m);
    EXPECT_EQ(t.bad_edges, 0u) << "seed " << seed;
    EXPECT_EQ(t.repeated_dir, 0u) << "seed " << seed;
    EXPECT_EQ(static_cast<long>(t.vertices) - static_cast<long>(t.edges) + static_cast<long>(t.faces), 2);
    EXPECT_EQ(t.vertices, 2562u);  // the icosphere's, once seam copies are merged
    EXPECT_GT(t.volume, 0.0) << "counter-clockwise seen from outside";
  }
}

TEST(Rock, FrameSizeAndFlatBase) {
  RockSpec spec;
  spec.size_m = 0.4;
  spec.elongation = 1.5;
  spec.flatness = 0.5;
  spec.roughness = 0.1;
  spec.texture_size = 32;
  const Mesh m = generate_rock(5, spec);
  Eigen::Vector3f lo = m.positions[0], hi = m.positions[0];
  for (const auto& p : m.positions) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  EXPECT_EQ(hi.z(), 0.0f);  // the base is the plane z = 0 (z down), the rock above it
  size_t on_base = 0;
  for (const auto& p : m.positions) on_base += p.z() == 0.0f;
  EXPECT_GT(on_base, 50u);
  const double dx = hi.x() - lo.x(), dy = hi.y() - lo.y(), height = -lo.z();
  EXPECT_GT(dx, dy);  // x is the long axis
  EXPECT_NEAR(std::sqrt(dx * dy) / spec.size_m, 1.0, 0.3);
  EXPECT_NEAR(dx / dy, spec.elongation, 0.5);
  EXPECT_NEAR(height / spec.size_m, spec.flatness, 0.2);
  EXPECT_LT(std::abs(0.5 * (hi.x() + lo.x())), 0.1 * dx);
  EXPECT_LT(std::abs(0.5 * (hi.y() + lo.y())), 0.1 * dy);
  // Spherical uvs (u beyond 1 only on seam copies); texture in the documented range.
  for (const auto& uv : m.uvs) {
    EXPECT_GE(uv.x(), 0.0f);
    EXPECT_LT(uv.x(), 1.5f);
    EXPECT_GE(uv.y(), 0.0f);
    EXPECT_LE(uv.y(), 1.0f);
  }
  EXPECT_EQ(m.uvs.size(), m.positions.size());
}

TEST(Rock, AlbedoTextureIsDustyRedBrown) {
  const Mesh m = generate_rock(11, RockSpec{});
  ASSERT_EQ(m.texture.width, 256);
  ASSERT_EQ(m.texture.height, 256);
  double sum = 0, sum2 = 0;
  for (const float a : m.texture.albedo) {
    ASSERT_GE(a, 0.15f);
    ASSERT_LE(a, 0.35f);
    sum += a;
    sum2 += double(a) * a;
  }
  const double n = static_cast<double>(m.texture.albedo.size());
  const double mean = sum / n, sd = std::sqrt(sum2 / n - mean * mean);
  EXPECT_GT(mean, 0.2);
  EXPECT_LT(mean, 0.32);
  EXPECT_GT(sd, 0.01);  // mottled and speckled, not flat
  EXPECT_FLOAT_EQ(m.base_albedo, 1.0f);
}

TEST(Rock, SubdivisionLevelsAndBadSpecs) {
  RockSpec spec;
  spec.texture_size = 8;
  spec.subdivisions = 3;
  EXPECT_EQ(generate_rock(1, spec).triangles(), 1280u);
  for (auto breaker : std::vector<void (*)(RockSpec&)>{
           [](RockSpec& s) { s.size_m = 0; }, [](RockSpec& s) { s.size_m = NAN; },
           [](RockSpec& s) { s.elongation = 0.5; }, [](RockSpec& s) { s.flatness = -1; },
           [](RockSpec& s) { s.roughness = 0.9; }, [](RockSpec& s) { s.subdivisions = 9; },
           [](RockSpec& s) { s.texture_size = 0; }}) {
    RockSpec bad;
    breaker(bad);
    EXPECT_THROW(generate_rock(1, bad), std::invalid_argument);
  }
}

// ----- terrain -----------------------------------------------------------------------------

// Möller-Trumbore, in double, of the vertical ray from (x, y, -1000) along +z with every triangle;
// returns the hit z values and the normals of the hit triangles.
struct Hit {
  double z;
  Eigen::Vector3d normal;
  bool on_edge;
};
std::vector<Hit> vertical_hits(const Mesh& m, double x, double y) {
  const Eigen::Vector3d o(x, y, -1000.0), d(0, 0, 1);
  std::vector<Hit> hits;
  for (size_t f = 0; f < m.triangles(); ++f) {
    const Eigen::Vector3d p0 = m.positions[m.indices[3 * f]].cast<double>();
    const Eigen::Vector3d e1 = m.positions[m.indices[3 * f + 1]].cast<double>() - p0;
    const Eigen::Vector3d e2 = m.positions[m.indices[3 * f + 2]].cast<double>() - p0;
    const Eigen::Vector3d pv = d.cross(e2);
    const double det = e1.dot(pv);
    if (std::abs(det) < 1e-15) continue;
    const Eigen::Vector3d tv = o - p0;
    const double u = tv.dot(pv) / det;
    const Eigen::Vector3d qv = tv.cross(e1);
    const double v = d.dot(qv) / det;
    const double eps = 1e-12;
    if (u < -eps || v < -eps || u + v > 1 + eps) continue;
    const double t = e2.dot(qv) / det;
    const bool edge = u < 1e-9 || v < 1e-9 || u + v > 1 - 1e-9;
    hits.push_back({o.z() + t, e1.cross(e2).normalized(), edge});
  }
  return hits;
}

TerrainSpec small_terrain() {
  TerrainSpec s;
  s.size_m = 4.0;
  s.resolution_m = 0.1;
  s.relief_m = 0.08;
  s.correlation_m = 0.8;
  return s;
}

TEST(Terrain, GridLayoutAndTrianglesFaceUp) {
  const Terrain t = generate_terrain(9, small_terrain());
  ASSERT_EQ(t.cells, 40);
  ASSERT_EQ(t.mesh.positions.size(), 41u * 41u);
  ASSERT_EQ(t.mesh.triangles(), 2u * 40 * 40);
  EXPECT_DOUBLE_EQ(t.min_x(), -2.0);
  EXPECT_DOUBLE_EQ(t.max_x(), 2.0);
  EXPECT_DOUBLE_EQ(t.min_y(), -2.0);
  EXPECT_DOUBLE_EQ(t.max_y(), 2.0);
  for (size_t f = 0; f < t.mesh.triangles(); ++f) {
    const Eigen::Vector3d a = t.mesh.positions[t.mesh.indices[3 * f]].cast<double>();
    const Eigen::Vector3d b = t.mesh.positions[t.mesh.indices[3 * f + 1]].cast<double>();
    const Eigen::Vector3d c = t.mesh.positions[t.mesh.indices[3 * f + 2]].cast<double>();
    ASSERT_LT((b - a).cross(c - a).z(), 0.0) << "triangle " << f << " does not face up (-z)";
  }
  for (int i = 0; i <= t.cells; ++i) {
    for (int j = 0; j <= t.cells; ++j) {
      const auto& p = t.mesh.positions[static_cast<size_t>(i) * (t.cells + 1) + j];
      ASSERT_EQ(p.x(), static_cast<float>(t.xs[i]));
      ASSERT_EQ(p.y(), static_cast<float>(t.ys[j]));
      ASSERT_EQ(static_cast<double>(p.x()), t.xs[i]);
    }
  }
  // No uvs and no texture: the albedo is procedural, at the hit point.
  EXPECT_TRUE(t.mesh.uvs.empty());
  EXPECT_EQ(t.mesh.texture.width, 0);
  ASSERT_TRUE(t.albedo);
  EXPECT_EQ(t.albedo->dims(), 2);
}

TEST(Terrain, HeightAtEqualsTheMeshSurface) {
  const Terrain t = generate_terrain(21, small_terrain());
  const CounterRng rng(stream_key(21, 0, "test.points"));
  std::vector<std::array<double, 2>> points;
  for (uint64_t k = 0; k < 400; ++k) {
    points.push_back({t.min_x() + (t.max_x() - t.min_x()) * rng.uniform(k, 0),
                      t.min_y() + (t.max_y() - t.min_y()) * rng.uniform(k, 1)});
  }
  // Vertices, edge midpoints, diagonals and the square's corners.
  for (const int i : {0, 7, 23, 39}) {
    for (const int j : {0, 11, 40}) {
      points.push_back({t.xs[i], t.ys[j]});
      points.push_back({0.5 * (t.xs[i] + t.xs[i + 1]), t.ys[j]});
      if (j < 40) points.push_back({0.5 * (t.xs[i] + t.xs[i + 1]), 0.5 * (t.ys[j] + t.ys[j + 1])});
    }
  }
  points.push_back({t.max_x(), t.max_y()});
  size_t normals_checked = 0;
  for (const auto& [x, y] : points) {
    const std::vector<Hit> hits = vertical_hits(t.mesh, x, y);
    ASSERT_FALSE(hits.empty()) << x << " " << y;
    const double z = t.height_at(x, y);
    for (const Hit& h : hits) ASSERT_NEAR(z, h.z, 1e-9) << "at " << x << ", " << y;
    if (hits.size() == 1 && !hits[0].on_edge) {
      const Eigen::Vector3d n = t.normal_at(x, y);
      EXPECT_LT((n - hits[0].normal).norm(), 1e-9);
      EXPECT_LT(n.z(), 0.0);
      EXPECT_NEAR(n.norm(), 1.0, 1e-12);
      ++normals_checked;
    }
  }
  EXPECT_GT(normals_checked, 350u);
}

TEST(Terrain, OutsideTheSquareClampsAndNaNPropagates) {
  const Terrain t = generate_terrain(4, small_terrain());
  EXPECT_DOUBLE_EQ(t.height_at(50.0, 0.3), t.height_at(t.max_x(), 0.3));
  EXPECT_DOUBLE_EQ(t.height_at(-1e300, -1e300), t.height_at(t.min_x(), t.min_y()));
  EXPECT_TRUE(std::isnan(t.height_at(NAN, 0.0)));
  EXPECT_TRUE(t.contains(0.0, 0.0));
  EXPECT_FALSE(t.contains(2.5, 0.0));
  EXPECT_LT(t.normal_at(100, 100).z(), 0.0);
}

// Relief statistics. The vertex heights are standardised by construction (mean 0, rms relief_m
// exactly). The surface between vertices is their linear interpolation, which lowers the variance
// by a fraction of order (resolution / correlation)^2, about 1% here. Sampling N uniform random
// points of that fixed surface estimates its mean square with a relative standard error of
// sd(h^2) / E[h^2] / sqrt(N) ~ sqrt(2 / N) = 1% for N = 20000 (near-Gaussian heights), i.e. 0.5%
// for the rms: a 5% tolerance is more than 8 standard errors beyond the interpolation bias.
TEST(Terrain, RmsReliefMatchesTheSpec) {
  const TerrainSpec spec;  // 20 m at 0.1 m, relief 5 cm, correlation 1 m
  const Terrain t = generate_terrain(77, spec);
  double sum = 0, sum2 = 0;
  for (const auto& p : t.mesh.positions) {
    sum += p.z();
    sum2 += double(p.z()) * p.z();
  }
  const double n = static_cast<double>(t.mesh.positions.size());
  EXPECT_NEAR(sum / n, 0.0, 1e-8);
  EXPECT_NEAR(std::sqrt(sum2 / n), spec.relief_m, 1e-8);  // float rounding of the vertices only

  const CounterRng rng(stream_key(77, 0, "test.rms"));
  const int samples = 20000;
  double s2 = 0;
  for (int k = 0; k < samples; ++k) {
    const double x = t.min_x() + (t.max_x() - t.min_x()) * rng.uniform(k, 0);
    const double y = t.min_y() + (t.max_y() - t.min_y()) * rng.uniform(k, 1);
    const double z = t.height_at(x, y);
    s2 += z * z;
  }
  EXPECT_NEAR(std::sqrt(s2 / samples) / spec.relief_m, 1.0, 0.05);

  // Correlation: near 1 at the grid scale, ~1/e at correlation_m (0.33-0.41 over eight seeds;
  // the 20 m patch holds ~400 correlation areas, so the estimate scatters by ~0.05), ~0 at twice
  // correlation_m.
  auto corr = [&](int lag) {
    double c = 0, v = 0;
    for (int i = 0; i + lag <= t.cells; ++i) {
      for (int j = 0; j <= t.cells; ++j) {
        const double a = t.mesh.positions[static_cast<size_t>(i) * (t.cells + 1) + j].z();
        const double b = t.mesh.positions[static_cast<size_t>(i + lag) * (t.cells + 1) + j].z();
        c += a * b;
        v += a * a;
      }
    }
    return c / v;
  };
  EXPECT_GT(corr(1), 0.9);
  EXPECT_NEAR(corr(10), std::exp(-1.0), 0.15);
  EXPECT_LT(std::abs(corr(20)), 0.2);
}

TEST(Terrain, DeterministicAndSeedsDiffer) {
  const TerrainSpec spec = small_terrain();
  const Terrain a = generate_terrain(5, spec), b = generate_terrain(5, spec), c = generate_terrain(6, spec);
  EXPECT_TRUE(same_bits(a.mesh, b.mesh));
  EXPECT_FALSE(same_bits(a.mesh, c.mesh));
  EXPECT_DOUBLE_EQ(a.height_at(0.31, -1.2), b.height_at(0.31, -1.2));
}

TEST(Terrain, BadSpecs) {
  for (auto breaker : std::vector<void (*)(TerrainSpec&)>{
           [](TerrainSpec& s) { s.size_m = 0; }, [](TerrainSpec& s) { s.resolution_m = -1; },
           [](TerrainSpec& s) { s.resolution_m = 1e-4; },  // 200000 cells a side
           [](TerrainSpec& s) { s.relief_m = NAN; }, [](TerrainSpec& s) { s.correlation_m = 0; },
           [](TerrainSpec& s) { s.albedo.mean = 2; }, [](TerrainSpec& s) { s.albedo.finest_m = 10; }}) {
    TerrainSpec bad;
    breaker(bad);
    EXPECT_THROW(generate_terrain(1, bad), std::invalid_argument);
  }
}

// ----- shipped assets ----------------------------------------------------------------------

// With MASTSIM_REGENERATE_ASSETS=1 this rewrites scenes/assets first (see procedural.hpp).
TEST(ShippedRocks, EqualFreshlyGeneratedOnesByteForByte) {
  const std::filesystem::path dir = std::filesystem::path(MASTSIM_SOURCE_DIR) / "scenes" / "assets";
  const char* regen = std::getenv("MASTSIM_REGENERATE_ASSETS");
  if (regen != nullptr && *regen != '\0' && std::string(regen) != "0") regenerate_assets(dir);
  const auto rocks = shipped_rocks();
  ASSERT_EQ(rocks.size(), 3u);
  for (const ShippedRock& r : rocks) {
    const std::filesystem::path path = dir / r.file;
    ASSERT_TRUE(std::filesystem::exists(path)) << path;
    const std::string bytes = testing::read_bytes(path);
    EXPECT_LT(bytes.size(), 150u * 1024u) << path;
    EXPECT_TRUE(bytes == encode_glb(generate_rock(r.seed, r.spec)))
        << path << " differs from the generator: MASTSIM_REGENERATE_ASSETS=1 test_scenes --gtest_filter='ShippedRocks.*'";
    const Mesh m = load_gltf(path);
    EXPECT_EQ(m.triangles(), 5120u);
    EXPECT_EQ(m.texture.width, 128);
    EXPECT_EQ(m.texture.height, 128);
    EXPECT_EQ(m.uvs.size(), m.positions.size());
    for (const float a : m.texture.albedo) {
      ASSERT_GE(a, 0.15f - 1.0f / 255);
      ASSERT_LE(a, 0.35f + 1.0f / 255);
    }
    const Topology t = topology(m);
    EXPECT_EQ(t.bad_edges, 0u) << path;
    EXPECT_GT(t.volume, 0.0);
  }
}

TEST(ShippedRocks, RegenerateAssetsWritesTheSameFiles) {
  TempDir dir;
  const auto written = regenerate_assets(dir / "assets");
  ASSERT_EQ(written.size(), 3u);
  const std::filesystem::path shipped = std::filesystem::path(MASTSIM_SOURCE_DIR) / "scenes" / "assets";
  for (const auto& p : written) {
    EXPECT_TRUE(testing::read_bytes(p) == testing::read_bytes(shipped / p.filename())) << p;
  }
}

}  // namespace
}  // namespace mastsim::scenes
