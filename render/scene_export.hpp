#pragma once
// A scene as one glTF 2.0 binary (.glb), for Blender, BlenderProc and any glTF viewer
// (`mastsim scene export`, docs/render.md "Export to glTF").
//
// - Geometry: exactly the triangles the renderer traces (render::tessellate), one node per object
//   named as the object (terrain, board and brick names, rock names, prism/<i>, rover_body,
//   mast_pole, prism_pole/<i>), under one root node "site" that turns the site frame (x north,
//   y east, z down) into glTF's (y up): glTF x = east, y = up, z = south. Blender's importer then
//   gives x east, y north, z up.
// - Materials: Lambertian (metallic 0, roughness 1, double-sided), base colour the albedo (grey).
//   Boards' fronts, bricks' fronts and the terrain carry their pattern or procedural albedo baked
//   into 8-bit sRGB textures at the stated texel size; a board's or brick's texel is the mean of
//   supersample² points of the renderer's own pattern (scenes/pattern.hpp), a terrain texel the
//   procedural albedo band-limited to the texel. Rocks with a procedural albedo carry it per
//   vertex (COLOR_0, band-limited to the rock's mean edge length); rocks with a texture keep it.
//   Retro-reflection (tapes, prisms) has no glTF form: they are white diffuse, flagged in extras.
// - Cameras: every rig camera at the given pan and tilt, as a glTF perspective camera. These are
//   PINHOLE APPROXIMATIONS: the camera model's linearisation (camera::linearize), whose yfov and
//   aspect ratio glTF can hold, while its principal point and exact CAHV vectors go into the
//   camera's extras ("mastsim"). Each is named "<camera> (pinhole approximation)".
// - Light: the sun as a KHR_lights_punctual directional light, 683 lux per unit of the scene's sun
//   irradiance (Blender's importer makes that a Sun of strength = the irradiance, which lights a
//   white surface facing it as mastsim does); the sky's ambient and radiance in the scene's
//   extras, since glTF has no ambient light.
// Deterministic: the same scene and options give the same bytes.
#include <string>
#include <vector>

#include "scenes/scene.hpp"

namespace mastsim::render {

struct ExportOptions {
  double pan = 0, tilt = 0;       // the mast pose of the exported cameras, radians
  double texel_m = 0.001;         // boards' and bricks' pattern textures
  double terrain_texel_m = 0.01;  // the terrain's albedo texture
  int supersample = 4;            // pattern samples per texel side
};

// The largest texture side the export writes (a texel size that needs more is refused).
inline constexpr int kMaxExportTextureSide = 8192;

struct ExportedTexture {
  std::string object;
  int width = 0, height = 0;
  double texel_x_m = 0, texel_y_m = 0;  // the texel's size on the surface
};

struct ExportSummary {
  size_t objects = 0, triangles = 0, bytes = 0;
  std::vector<std::string> cameras;  // the glTF cameras' names
  std::vector<ExportedTexture> textures;
};

// The .glb bytes. Throws InputError (field "--texel", "--terrain-texel", "--supersample", "--pan"
// or "--tilt") for a bad option or a texture beyond kMaxExportTextureSide, std::invalid_argument
// for a camera whose linearisation fails.
std::string export_glb(const scenes::Scene& scene, const ExportOptions& options, ExportSummary* summary = nullptr);

}  // namespace mastsim::render
