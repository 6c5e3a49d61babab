#pragma once
// Procedural Mars-like rocks and terrain. Every random choice comes from core/random.hpp streams,
// so a mesh is a pure function of (seed, spec): the same seed gives bit-identical meshes.
//
// The shipped rocks scenes/assets/rock_{a,b,c}.glb are regenerated after a generator change by
//   MASTSIM_REGENERATE_ASSETS=1 build/tests/test_scenes --gtest_filter='ShippedRocks.*'
// (which calls regenerate_assets(<source>/scenes/assets)); without the variable the same test
// checks that the shipped files equal freshly generated ones byte for byte.
#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "scenes/albedo.hpp"
#include "scenes/mesh.hpp"

namespace mastsim::scenes {

// Rock frame: x along the longer horizontal axis, y the shorter one, z DOWN (the site-frame
// convention, so a rock is placed on the terrain by translating its origin to
// (x, y, terrain.height_at(x, y)), plus a few millimetres along +z to bury its base a little).
// The base is flat, in the plane z = 0, and the rock lies in z <= 0; the origin is below the
// centre of the rock body.
struct RockSpec {
  double size_m = 0.30;     // approximate diameter: geometric mean of the two horizontal extents
  double elongation = 1.3;  // longer / shorter horizontal extent, >= 1
  double flatness = 0.6;    // height / size_m (approximate: before roughness and facets)
  double roughness = 0.12;  // rms of the relative radial displacement by noise, in [0, 0.4]
  int subdivisions = 4;     // icosphere levels, 0..5: 20 * 4^n triangles (4: 5120)
  int texture_size = 256;   // square albedo texture, texels per side, 4..4096
};

// An icosphere displaced by seeded multi-octave gradient noise, chipped by a few random planes
// (angular faces), with a flat base, anisotropically scaled; spherical UVs (vertices on the
// u seam are duplicated, so the mesh is closed once vertices at equal positions are merged) and a
// dusty red-brown albedo texture (linear luminance in [0.15, 0.35], speckled, dustier on top).
// Throws std::invalid_argument for a spec outside the documented ranges.
Mesh generate_rock(uint64_t seed, const RockSpec& spec);

struct TerrainSpec {
  double size_m = 20.0;         // side of the square, centred on the origin in the x-y plane
  double resolution_m = 0.10;   // grid spacing: the side is split into round(size / resolution) cells
  double relief_m = 0.05;       // rms height over the grid vertices (exact, after removing the mean)
  double correlation_m = 1.0;   // correlation length: the autocorrelation is ~1/e at this lag
  double hurst = 0.8;           // fractal roughness: octave amplitudes fall by 2^-hurst, in (0, 1.5]
  AlbedoSpec albedo = AlbedoSpec::terrain(1);  // evaluated at (x, y) of the site frame (scenes/albedo.hpp)
};

// A height field in the site frame (x north, y east, z DOWN): the height h (up) of the ground is
// z = -h. The mesh has (cells + 1)^2 vertices, vertex k = i * (cells + 1) + j at
// (xs[i], ys[j], z), and two triangles per cell split along the diagonal from (xs[i], ys[j]) to
// (xs[i+1], ys[j+1]), counter-clockwise seen from above (from -z), so their normals point up (-z).
struct Terrain {
  TerrainSpec spec;
  int cells = 0;               // per side
  std::vector<double> xs, ys;  // vertex coordinates, cells + 1 each: exactly the mesh's float values
  Mesh mesh;                   // no uvs, no texture: the albedo is `albedo`, at the hit point
  std::shared_ptr<const ProceduralAlbedo> albedo;  // 2-D, in the site frame's x and y

  double min_x() const { return xs.front(); }
  double max_x() const { return xs.back(); }
  double min_y() const { return ys.front(); }
  double max_y() const { return ys.back(); }
  bool contains(double x, double y) const { return x >= min_x() && x <= max_x() && y >= min_y() && y <= max_y(); }
  // The z (down: minus the height) of the triangulated mesh surface at (x, y): the plane of the
  // mesh triangle over (x, y), from the mesh's own float vertices, so it equals the rendered
  // surface (to double rounding). Outside the square, (x, y) is clamped to it.
  double height_at(double x, double y) const;
  // The unit normal of that triangle, pointing up (z < 0).
  Eigen::Vector3d normal_at(double x, double y) const;

};

// Seeded fractal relief (gradient-noise fBm, octaves from a lattice of 2.8 correlation_m down to
// twice the grid spacing, each rotated and offset to hide the lattice), its mean removed and
// scaled so the rms over the vertices is relief_m, and the procedural albedo of spec.albedo.
// Throws std::invalid_argument for a spec that is not positive or has more than 4096 cells a side,
// or a bad albedo spec.
Terrain generate_terrain(uint64_t seed, const TerrainSpec& spec);

// The rocks shipped in scenes/assets: file name, seed and spec (128x128 textures).
struct ShippedRock {
  std::string file;  // e.g. "rock_a.glb"
  uint64_t seed;
  RockSpec spec;
};
std::vector<ShippedRock> shipped_rocks();

// Writes every shipped rock to dir/<file> (atomically; creates dir). Returns the paths written.
std::vector<std::filesystem::path> regenerate_assets(const std::filesystem::path& dir);

}  // namespace mastsim::scenes
