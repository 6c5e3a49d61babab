#pragma once
// `mastsim render` and `mastsim bench render`: scene -> frame -> files, and the speed figures.
#include <filesystem>
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "match/match.hpp"
#include "render/renderer.hpp"
#include "render/scene_export.hpp"
#include "render/truth.hpp"

namespace mastsim::harness {

// A rendered frame's sensor image as a grey window of the camera's image whose top-left pixel is
// (x0, y0) (a subframe rendered through camera::subframe(model, x0, y0, ...)).
match::GreyWindow grey_window(const render::Frame& f, int x0, int y0);

// The scene file, or the embedded default scene when none is given.
scenes::Scene load_scene_or_default(const std::optional<std::filesystem::path>& path);

struct RenderRequest {
  std::optional<std::filesystem::path> scene;
  std::string camera;
  double pan = 0, tilt = 0;
  render::RenderOptions options;
  std::filesystem::path out;
  bool progress = false;  // a progress bar on stderr (only shown when stderr is a terminal)
  bool tiff = false;      // also write the image as a 16-bit TIFF (image.tif)
};

struct RenderResult {
  camera::CameraModel model;  // in the site frame, as written
  render::Frame frame;
  std::vector<render::FeatureTruth> truth;
  double seconds = 0;
};

// Validates everything (scene, camera, options) before anything is written, then writes
// out/image.png, depth.exr, ids.png, camera.cahvor (or .cahvore) and truth.json.
RenderResult run_render(const RenderRequest& request);

nlohmann::json truth_json(const RenderRequest& request, const RenderResult& result, const std::string& model_file);

// The JSON of `mastsim bench render`.
nlohmann::json bench_render(const RenderRequest& request);

// `mastsim scene export` and Python's Scene.export: the scene as a .glb at `out` (its parent
// folders created, written atomically once the whole file is made), and the summary the CLI prints
// (bytes, objects, triangles, cameras, textures). Throws InputError naming `out_flag` for a name
// that does not end in .glb, and export_glb's errors.
nlohmann::json export_scene(const scenes::Scene& scene, const render::ExportOptions& options, const std::filesystem::path& out,
                            const std::string& out_flag);

}  // namespace mastsim::harness
