// `mastsim scene export`: a scene as glTF 2.0 (render/scene_export.hpp, docs/render.md).
#include <filesystem>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>

#include "cli/commands.hpp"
#include "harness/render_job.hpp"

namespace mastsim::cli {
namespace {

struct SceneArgs {
  std::string scene, out;
  render::ExportOptions options;
};

}  // namespace

void register_scene(CLI::App& app, std::function<int()>& run) {
  auto args = std::make_shared<SceneArgs>();
  SceneArgs& a = *args;
  CLI::App* scene_cmd = app.add_subcommand("scene", "Scenes: export for other renderers.\nExample:\n  mastsim scene export --out scene.glb");
  scene_cmd->require_subcommand(1);
  CLI::App* ex = scene_cmd->add_subcommand(
      "export",
      "Write the scene as one glTF 2.0 binary (.glb) that Blender and glTF viewers open: the renderer's own\n"
      "triangles, Lambertian materials with the boards', bricks' and terrain's albedo baked into textures at the\n"
      "stated texel size (rocks per vertex), the sun as a KHR_lights_punctual light, and every rig camera at\n"
      "--pan/--tilt as a glTF perspective camera: a PINHOLE APPROXIMATION (the model's linearisation), its exact\n"
      "principal point and CAHV in the camera's extras. Prints a JSON summary on stdout. docs/render.md.\n"
      "Example:\n  mastsim scene export --out scene.glb\n  mastsim scene export scene.json --pan 0.3 --tilt -0.4 --texel 0.002 --out scene.glb");
  ex->add_option("SCENE", a.scene, "scene file (JSON, docs/scene.md); default: the embedded default scene");
  ex->add_option("--out", a.out, "the .glb to write")->required();
  ex->add_option("--pan", a.options.pan, "mast pan of the exported cameras, radians; default 0");
  ex->add_option("--tilt", a.options.tilt, "mast tilt of the exported cameras, radians; default 0");
  ex->add_option("--texel", a.options.texel_m, "texel size of the boards' and bricks' pattern textures, metres; default 0.001");
  ex->add_option("--terrain-texel", a.options.terrain_texel_m, "texel size of the terrain's albedo texture, metres; default 0.01");
  ex->add_option("--supersample", a.options.supersample, "pattern samples per texel side (1-16); default 4");
  ex->callback([&run, args] {
    run = [args] {
      const SceneArgs& s = *args;
      const scenes::Scene scene = harness::load_scene_or_default(optional_path(s.scene));
      const nlohmann::json j = harness::export_scene(scene, s.options, s.out, "--out");
      std::cout << j.dump(2) << "\n";
      return 0;
    };
  });
}

}  // namespace mastsim::cli
