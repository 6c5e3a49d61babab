#include "scenes/procedural.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <map>
#include <stdexcept>
#include <utility>

#include "core/random.hpp"
#include "scenes/gltf.hpp"

// Determinism: everything is computed with scalar double arithmetic in a fixed order (no Eigen
// reductions whose vectorisation could change with the build), and randomness comes only from
// CounterRng streams keyed by the seed.

namespace mastsim::scenes {

namespace {

constexpr double kPi = 3.141592653589793;
// Gradient noise decorrelates within about a third of its lattice spacing: with the coarsest
// lattice this many correlation lengths wide, the relief's autocorrelation falls to about 1/e at
// a lag of correlation_m (calibrated over seeds, see tests/scenes/procedural_test.cpp).
constexpr double kLatticePerCorrelation = 2.8;

double fade(double t) { return t * t * t * (t * (t * 6.0 - 15.0) + 10.0); }

uint64_t lattice(int64_t i) { return static_cast<uint64_t>(i); }

int64_t wrap_period(int64_t i, int64_t period) {
  if (period <= 0) return i;
  const int64_t r = i % period;
  return r < 0 ? r + period : r;
}

// 2-D gradient noise (Perlin style, gradients with components uniform in [-1, 1]); with periods
// px, py > 0 it repeats every px along x and py along y (lattice units).
double gradient_noise2(const CounterRng& rng, double x, double y, int64_t px = 0, int64_t py = 0) {
  const double fx = std::floor(x), fy = std::floor(y);
  const int64_t ix = static_cast<int64_t>(fx), iy = static_cast<int64_t>(fy);
  const double dx = x - fx, dy = y - fy;
  double corner[2][2];
  for (int a = 0; a < 2; ++a) {
    for (int b = 0; b < 2; ++b) {
      const uint64_t cx = lattice(wrap_period(ix + a, px)), cy = lattice(wrap_period(iy + b, py));
      const double gx = 2.0 * rng.uniform(cx, cy, 0) - 1.0;
      const double gy = 2.0 * rng.uniform(cx, cy, 1) - 1.0;
      corner[a][b] = gx * (dx - a) + gy * (dy - b);
    }
  }
  const double u = fade(dx), v = fade(dy);
  const double x0 = corner[0][0] + u * (corner[1][0] - corner[0][0]);
  const double x1 = corner[0][1] + u * (corner[1][1] - corner[0][1]);
  return x0 + v * (x1 - x0);
}

double gradient_noise3(const CounterRng& rng, double x, double y, double z) {
  const double fx = std::floor(x), fy = std::floor(y), fz = std::floor(z);
  const int64_t ix = static_cast<int64_t>(fx), iy = static_cast<int64_t>(fy), iz = static_cast<int64_t>(fz);
  const double dx = x - fx, dy = y - fy, dz = z - fz;
  double c[2][2][2];
  for (int a = 0; a < 2; ++a) {
    for (int b = 0; b < 2; ++b) {
      for (int e = 0; e < 2; ++e) {
        const CounterRng cell(rng.bits(lattice(ix + a), lattice(iy + b), lattice(iz + e)));
        const double gx = 2.0 * cell.uniform(0) - 1.0;
        const double gy = 2.0 * cell.uniform(1) - 1.0;
        const double gz = 2.0 * cell.uniform(2) - 1.0;
        c[a][b][e] = gx * (dx - a) + gy * (dy - b) + gz * (dz - e);
      }
    }
  }
  const double u = fade(dx), v = fade(dy), w = fade(dz);
  auto lerp = [](double p, double q, double t) { return p + t * (q - p); };
  const double y0 = lerp(lerp(c[0][0][0], c[1][0][0], u), lerp(c[0][1][0], c[1][1][0], u), v);
  const double y1 = lerp(lerp(c[0][0][1], c[1][0][1], u), lerp(c[0][1][1], c[1][1][1], u), v);
  return lerp(y0, y1, w);
}

// Subtracts the mean and scales to unit rms (a constant field becomes zero).
void standardise(std::vector<double>& v) {
  if (v.empty()) return;
  double mean = 0.0;
  for (const double x : v) mean += x;
  mean /= static_cast<double>(v.size());
  double ss = 0.0;
  for (double& x : v) {
    x -= mean;
    ss += x * x;
  }
  const double rms = std::sqrt(ss / static_cast<double>(v.size()));
  for (double& x : v) x = rms > 0.0 ? x / rms : 0.0;
}

// ----- rocks -------------------------------------------------------------------------------

struct Icosphere {
  std::vector<std::array<double, 3>> dirs;  // unit vectors
  std::vector<std::array<uint32_t, 3>> faces;
};

Icosphere icosphere(int levels) {
  Icosphere s;
  const double t = (1.0 + std::sqrt(5.0)) / 2.0;
  const double raw[12][3] = {{-1, t, 0}, {1, t, 0},   {-1, -t, 0}, {1, -t, 0}, {0, -1, t},  {0, 1, t},
                             {0, -1, -t}, {0, 1, -t}, {t, 0, -1},  {t, 0, 1},  {-t, 0, -1}, {-t, 0, 1}};
  auto push = [&](double x, double y, double z) {
    const double len = std::sqrt(x * x + y * y + z * z);
    s.dirs.push_back({x / len, y / len, z / len});
    return static_cast<uint32_t>(s.dirs.size() - 1);
  };
  for (const auto& r : raw) push(r[0], r[1], r[2]);
  s.faces = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
             {11, 10, 2}, {10, 7, 6}, {7, 1, 8},   {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
             {3, 8, 9},  {4, 9, 5},  {2, 4, 11},  {6, 2, 10}, {8, 6, 7},   {9, 8, 1}};
  for (int level = 0; level < levels; ++level) {
    std::map<std::pair<uint32_t, uint32_t>, uint32_t> mid;
    auto midpoint = [&](uint32_t a, uint32_t b) {
      const auto key = std::minmax(a, b);
      const auto it = mid.find(key);
      if (it != mid.end()) return it->second;
      const auto& p = s.dirs[a];
      const auto& q = s.dirs[b];
      const uint32_t m = push(p[0] + q[0], p[1] + q[1], p[2] + q[2]);
      mid.emplace(key, m);
      return m;
    };
    std::vector<std::array<uint32_t, 3>> next;
    next.reserve(s.faces.size() * 4);
    for (const auto& f : s.faces) {
      const uint32_t a = midpoint(f[0], f[1]), b = midpoint(f[1], f[2]), c = midpoint(f[2], f[0]);
      next.push_back({f[0], a, c});
      next.push_back({f[1], b, a});
      next.push_back({f[2], c, b});
      next.push_back({a, b, c});
    }
    s.faces = std::move(next);
  }
  return s;
}

void check_rock_spec(const RockSpec& s) {
  auto bad = [](const char* field, const char* rule) {
    throw std::invalid_argument(std::string("RockSpec.") + field + " must be " + rule);
  };
  if (!(s.size_m > 0.0 && s.size_m < 1e3)) bad("size_m", "in (0, 1000)");
  if (!(s.elongation >= 1.0 && s.elongation <= 10.0)) bad("elongation", "in [1, 10]");
  if (!(s.flatness > 0.0 && s.flatness <= 3.0)) bad("flatness", "in (0, 3]");
  if (!(s.roughness >= 0.0 && s.roughness <= 0.4)) bad("roughness", "in [0, 0.4]");
  if (s.subdivisions < 0 || s.subdivisions > 5) bad("subdivisions", "in 0..5");
  if (s.texture_size < 4 || s.texture_size > 4096) bad("texture_size", "in 4..4096");
}

Texture rock_texture(uint64_t seed, int size) {
  Texture t;
  t.width = t.height = size;
  t.albedo.resize(static_cast<size_t>(size) * size);
  const CounterRng tone(stream_key(seed, 0, "rock.tone"));
  const double base = 0.22 + 0.06 * tone.uniform(0);
  // Periodic fBm: u spans 2 pi and v spans pi, so u has twice the lattice cells of v.
  std::vector<double> f(t.albedo.size(), 0.0);
  const int octaves = 4;
  for (int o = 0; o < octaves; ++o) {
    const CounterRng rng(stream_key(seed, static_cast<uint64_t>(o), "rock.texture"));
    const int64_t pv = int64_t{3} << o, pu = 2 * pv;
    const double amp = std::pow(0.55, o);
    for (int j = 0; j < size; ++j) {
      for (int i = 0; i < size; ++i) {
        const double u = (i + 0.5) / size, v = (j + 0.5) / size;
        f[static_cast<size_t>(j) * size + i] += amp * gradient_noise2(rng, u * pu, v * pv, pu, pv);
      }
    }
  }
  standardise(f);
  const CounterRng speckle(stream_key(seed, 0, "rock.speckle"));
  for (int j = 0; j < size; ++j) {
    const double v = (j + 0.5) / size;
    const double dust = 0.04 * std::max(0.0, 1.0 - 2.5 * v);  // v = 0 is the top of the rock
    for (int i = 0; i < size; ++i) {
      const size_t k = static_cast<size_t>(j) * size + i;
      double a = base + 0.035 * f[k] + dust;
      const double s = speckle.uniform(static_cast<uint64_t>(k), 0);
      if (s < 0.07) {
        a += 0.03 + 0.05 * speckle.uniform(static_cast<uint64_t>(k), 1);  // bright grains
      } else if (s > 0.96) {
        a -= 0.04 + 0.03 * speckle.uniform(static_cast<uint64_t>(k), 1);  // pits and dark grains
      }
      t.albedo[k] = static_cast<float>(std::clamp(a, 0.15, 0.35));
    }
  }
  return t;
}

// ----- terrain -----------------------------------------------------------------------------

void check_terrain_spec(const TerrainSpec& s) {
  auto bad = [](const char* field, const char* rule) {
    throw std::invalid_argument(std::string("TerrainSpec.") + field + " must be " + rule);
  };
  if (!(s.size_m > 0.0 && s.size_m <= 1e4)) bad("size_m", "in (0, 10000]");
  if (!(s.resolution_m > 0.0 && s.resolution_m <= s.size_m)) bad("resolution_m", "in (0, size_m]");
  if (!(s.size_m / s.resolution_m <= 4096.5)) bad("resolution_m", "at least size_m / 4096");
  if (!(s.relief_m >= 0.0 && s.relief_m <= 1e3)) bad("relief_m", "in [0, 1000]");
  if (!(s.correlation_m > 0.0 && s.correlation_m <= 1e5)) bad("correlation_m", "in (0, 1e5]");
  if (!(s.hurst > 0.0 && s.hurst <= 1.5)) bad("hurst", "in (0, 1.5]");
  check_albedo_spec(s.albedo, 2);
}

}  // namespace

Mesh generate_rock(uint64_t seed, const RockSpec& spec) {
  check_rock_spec(spec);
  const Icosphere sphere = icosphere(spec.subdivisions);
  const size_t nv = sphere.dirs.size();

  // Radial noise: fBm of 3-D gradient noise on the unit sphere, standardised over the vertices.
  std::vector<double> noise(nv, 0.0);
  for (int o = 0; o < 4; ++o) {
    const CounterRng rng(stream_key(seed, static_cast<uint64_t>(o), "rock.shape"));
    const double freq = 1.1 * std::pow(2.0, o), amp = std::pow(0.45, o);
    const double ox = 100.0 * rng.uniform(1u << 20), oy = 100.0 * rng.uniform(1u << 21), oz = 100.0 * rng.uniform(1u << 22);
    for (size_t k = 0; k < nv; ++k) {
      const auto& d = sphere.dirs[k];
      noise[k] += amp * gradient_noise3(rng, d[0] * freq + ox, d[1] * freq + oy, d[2] * freq + oz);
    }
  }
  standardise(noise);

  const CounterRng shape(stream_key(seed, 0, "rock.form"));
  const double e = std::sqrt(spec.elongation);
  const double k_base = 0.30 + 0.20 * shape.uniform(0);  // the base plane cuts at -k_base * c
  const double ax = 0.5 * spec.size_m * e, ay = 0.5 * spec.size_m / e;
  const double az = spec.flatness * spec.size_m / (1.0 + k_base);

  std::vector<std::array<double, 3>> p(nv);
  for (size_t k = 0; k < nv; ++k) {
    const auto& d = sphere.dirs[k];
    const double r = std::max(0.3, 1.0 + spec.roughness * noise[k]);
    p[k] = {d[0] * ax * r, d[1] * ay * r, d[2] * az * r};
  }
  // Chips: a few random planes clip the body radially (angular faces, still star-shaped).
  const int cuts = 3 + static_cast<int>(4.0 * shape.uniform(1));
  for (int c = 0; c < cuts; ++c) {
    double n[3] = {0, 0, 1};
    for (uint64_t attempt = 0; attempt < 64; ++attempt) {
      const double x = 2.0 * shape.uniform(2 + c, attempt, 0) - 1.0, y = 2.0 * shape.uniform(2 + c, attempt, 1) - 1.0,
                   z = 2.0 * shape.uniform(2 + c, attempt, 2) - 1.0;
      const double len2 = x * x + y * y + z * z;
      if (len2 > 1e-4 && len2 <= 1.0 && z > -0.3 * std::sqrt(len2)) {
        const double len = std::sqrt(len2);
        n[0] = x / len, n[1] = y / len, n[2] = z / len;
        break;
      }
    }
    const double support = std::sqrt(ax * ax * n[0] * n[0] + ay * ay * n[1] * n[1] + az * az * n[2] * n[2]);
    const double d = support * (0.80 + 0.14 * shape.uniform(100 + c));
    for (auto& q : p) {
      const double h = q[0] * n[0] + q[1] * n[1] + q[2] * n[2];
      if (h > d) {
        const double f = d / h;
        q = {q[0] * f, q[1] * f, q[2] * f};
      }
    }
  }
  // Flat base: points below the plane are projected radially onto it (no fold-over).
  const double plane = -k_base * az;
  for (auto& q : p) {
    if (q[2] < plane) {
      const double f = plane / q[2];
      q = {q[0] * f, q[1] * f, plane};
    }
  }

  // Spherical UVs from the icosphere directions; v = 0 at the top.
  std::vector<std::array<double, 2>> uv(nv);
  for (size_t k = 0; k < nv; ++k) {
    const auto& d = sphere.dirs[k];
    uv[k] = {std::atan2(d[1], d[0]) / (2.0 * kPi) + 0.5, std::acos(std::clamp(d[2], -1.0, 1.0)) / kPi};
  }

  Mesh mesh;
  mesh.positions.reserve(nv + 64);
  mesh.uvs.reserve(nv + 64);
  // Rock frame: rotate z-up by 180 degrees about x into z-down (a proper rotation, so the
  // winding stays counter-clockwise seen from outside), base plane at z = 0.
  auto emit = [&](size_t k, double u_shift) {
    const auto& q = p[k];
    mesh.positions.emplace_back(static_cast<float>(q[0]), static_cast<float>(-q[1]), static_cast<float>(-(q[2] - plane)));
    mesh.uvs.emplace_back(static_cast<float>(uv[k][0] + u_shift), static_cast<float>(uv[k][1]));
    return static_cast<uint32_t>(mesh.positions.size() - 1);
  };
  for (size_t k = 0; k < nv; ++k) emit(k, 0.0);
  std::map<uint32_t, uint32_t> shifted;  // vertex -> its copy with u + 1, for faces across the seam
  mesh.indices.reserve(sphere.faces.size() * 3);
  for (const auto& f : sphere.faces) {
    const double umin = std::min({uv[f[0]][0], uv[f[1]][0], uv[f[2]][0]});
    const double umax = std::max({uv[f[0]][0], uv[f[1]][0], uv[f[2]][0]});
    for (const uint32_t v : f) {
      if (umax - umin > 0.5 && uv[v][0] < 0.5) {
        auto it = shifted.find(v);
        if (it == shifted.end()) it = shifted.emplace(v, emit(v, 1.0)).first;
        mesh.indices.push_back(it->second);
      } else {
        mesh.indices.push_back(v);
      }
    }
  }
  mesh.base_albedo = 1.0f;
  mesh.texture = rock_texture(seed, spec.texture_size);
  return mesh;
}

Terrain generate_terrain(uint64_t seed, const TerrainSpec& spec) {
  check_terrain_spec(spec);
  Terrain t;
  t.spec = spec;
  const int n = std::max(1, static_cast<int>(std::lround(spec.size_m / spec.resolution_m)));
  t.cells = n;
  const double half = 0.5 * spec.size_m;
  t.xs.resize(n + 1);
  for (int i = 0; i <= n; ++i) t.xs[i] = static_cast<float>(-half + spec.size_m * i / n);
  t.ys = t.xs;
  const size_t nv = static_cast<size_t>(n + 1) * (n + 1);

  // fBm of 2-D gradient noise in world coordinates; each octave rotated and offset.
  std::vector<double> h(nv, 0.0);
  const double spacing = spec.size_m / n;
  const double gain = std::pow(2.0, -spec.hurst);
  for (int o = 0; o < 12; ++o) {
    const double cell = kLatticePerCorrelation * spec.correlation_m / std::pow(2.0, o);
    if (o > 0 && cell < 2.0 * spacing) break;
    const CounterRng rng(stream_key(seed, static_cast<uint64_t>(o), "terrain.relief"));
    const double angle = 0.7 + 1.3 * o, c = std::cos(angle), s = std::sin(angle);
    const double ox = 1000.0 * rng.uniform(1u << 30), oy = 1000.0 * rng.uniform(1u << 31);
    const double amp = std::pow(gain, o);
    for (int i = 0; i <= n; ++i) {
      for (int j = 0; j <= n; ++j) {
        const double x = t.xs[i] / cell, y = t.ys[j] / cell;
        h[static_cast<size_t>(i) * (n + 1) + j] += amp * gradient_noise2(rng, c * x - s * y + ox, s * x + c * y + oy);
      }
    }
  }
  standardise(h);

  Mesh& m = t.mesh;
  m.positions.resize(nv);
  for (int i = 0; i <= n; ++i) {
    for (int j = 0; j <= n; ++j) {
      const size_t k = static_cast<size_t>(i) * (n + 1) + j;
      m.positions[k] = Eigen::Vector3f(static_cast<float>(t.xs[i]), static_cast<float>(t.ys[j]),
                                       static_cast<float>(-spec.relief_m * h[k]));
    }
  }
  m.indices.reserve(static_cast<size_t>(n) * n * 6);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) {
      const auto v00 = static_cast<uint32_t>(i * (n + 1) + j), v10 = static_cast<uint32_t>((i + 1) * (n + 1) + j);
      const uint32_t v01 = v00 + 1, v11 = v10 + 1;
      m.indices.insert(m.indices.end(), {v00, v11, v10, v00, v01, v11});
    }
  }
  m.base_albedo = static_cast<float>(spec.albedo.mean);  // only for code that ignores `albedo`
  t.albedo = std::make_shared<const ProceduralAlbedo>(spec.albedo, 2);
  return t;
}

namespace {

struct CellHit {
  size_t v00, v10, v01, v11;
  double s, t, dx, dy;
};

size_t locate(const std::vector<double>& g, double& x) {
  const size_t n = g.size() - 1;
  x = std::clamp(x, g.front(), g.back());
  const double guess = (x - g.front()) / (g.back() - g.front()) * static_cast<double>(n);
  size_t i = static_cast<size_t>(std::clamp(guess, 0.0, static_cast<double>(n - 1)));
  while (i > 0 && x < g[i]) --i;
  while (i + 1 < n && x > g[i + 1]) ++i;
  return i;
}

CellHit cell_at(const Terrain& t, double x, double y) {
  if (t.cells <= 0 || t.xs.size() != static_cast<size_t>(t.cells) + 1) {
    throw std::logic_error("Terrain: not generated");
  }
  const size_t i = locate(t.xs, x), j = locate(t.ys, y);
  const size_t stride = static_cast<size_t>(t.cells) + 1;
  CellHit c;
  c.v00 = i * stride + j;
  c.v10 = (i + 1) * stride + j;
  c.v01 = c.v00 + 1;
  c.v11 = c.v10 + 1;
  c.dx = t.xs[i + 1] - t.xs[i];
  c.dy = t.ys[j + 1] - t.ys[j];
  c.s = (x - t.xs[i]) / c.dx;
  c.t = (y - t.ys[j]) / c.dy;
  return c;
}

}  // namespace

double Terrain::height_at(double x, double y) const {
  if (std::isnan(x) || std::isnan(y)) return std::numeric_limits<double>::quiet_NaN();
  const CellHit c = cell_at(*this, x, y);
  const double z00 = mesh.positions[c.v00].z(), z10 = mesh.positions[c.v10].z();
  const double z01 = mesh.positions[c.v01].z(), z11 = mesh.positions[c.v11].z();
  if (c.s >= c.t) return z00 + c.s * (z10 - z00) + c.t * (z11 - z10);  // triangle (v00, v11, v10)
  return z00 + c.t * (z01 - z00) + c.s * (z11 - z01);                  // triangle (v00, v01, v11)
}

Eigen::Vector3d Terrain::normal_at(double x, double y) const {
  if (std::isnan(x) || std::isnan(y)) return Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
  const CellHit c = cell_at(*this, x, y);
  const double z00 = mesh.positions[c.v00].z(), z10 = mesh.positions[c.v10].z();
  const double z01 = mesh.positions[c.v01].z(), z11 = mesh.positions[c.v11].z();
  const double dzds = c.s >= c.t ? z10 - z00 : z11 - z01;
  const double dzdt = c.s >= c.t ? z11 - z10 : z01 - z00;
  return Eigen::Vector3d(dzds / c.dx, dzdt / c.dy, -1.0).normalized();
}

std::vector<ShippedRock> shipped_rocks() {
  auto spec = [](double size, double elongation, double flatness, double roughness) {
    RockSpec s;
    s.size_m = size;
    s.elongation = elongation;
    s.flatness = flatness;
    s.roughness = roughness;
    s.subdivisions = 4;
    s.texture_size = 128;
    return s;
  };
  return {{"rock_a.glb", 101, spec(0.25, 1.25, 0.55, 0.10)},
          {"rock_b.glb", 202, spec(0.35, 1.60, 0.45, 0.12)},
          {"rock_c.glb", 303, spec(0.18, 1.10, 0.70, 0.13)}};
}

std::vector<std::filesystem::path> regenerate_assets(const std::filesystem::path& dir) {
  std::filesystem::create_directories(dir);
  std::vector<std::filesystem::path> written;
  for (const ShippedRock& r : shipped_rocks()) {
    const std::filesystem::path path = dir / r.file;
    write_glb(generate_rock(r.seed, r.spec), path);
    written.push_back(path);
  }
  return written;
}

}  // namespace mastsim::scenes
