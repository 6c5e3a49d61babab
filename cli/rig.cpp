// `mastsim rig model`: a rig camera's true model at a mast pose.
#include <cmath>
#include <iostream>
#include <memory>

#include "cli/commands.hpp"
#include "core/error.hpp"
#include "harness/render_job.hpp"
#include "harness/rig_tools.hpp"

namespace mastsim::cli {
namespace {

struct RigArgs {
  std::string scene, camera, frame = "site";
  double pan = 0, tilt = 0;
};

}  // namespace

void register_rig(CLI::App& app, std::function<int()>& run) {
  auto args = std::make_shared<RigArgs>();
  RigArgs& a = *args;
  CLI::App* rig = app.add_subcommand(
      "rig", "The rover rig: cameras' true models at mast poses.\nExample:\n  mastsim rig model --camera navcam_left --pan 0.3 --tilt -0.4");
  rig->require_subcommand(1);

  CLI::App* model = rig->add_subcommand(
      "model",
      "Print a camera's TRUE model at a mast pan/tilt as a JPL model file on stdout.\n"
      "Example:\n  mastsim rig model --camera navcam_left --pan 0.3 --tilt -0.4 > navcam_left.cahvor\n"
      "  mastsim rig model scene.json --camera hazcam_left --frame rover\n"
      "In the site frame (the default) the output is byte for byte the camera.cahvor (or .cahvore) that\n"
      "`mastsim render` writes for the same scene, camera, pan and tilt. --frame rover gives the model in\n"
      "the rover frame at that pan/tilt; --frame masthead the masthead-frame model of a mast camera (pan and\n"
      "tilt ignored; an error for body cameras).");
  model->add_option("SCENE", a.scene, "scene file (JSON, docs/scene.md); default: the embedded default scene");
  model->add_option("--camera", a.camera,
                    "camera name: pancam_left, pancam_right, navcam_left, navcam_right, hazcam_left, hazcam_right")
      ->required();
  model->add_option("--pan", a.pan, "mast pan, radians (positive turns right); default 0");
  model->add_option("--tilt", a.tilt, "mast tilt, radians (negative looks down); default 0");
  model->add_option("--frame", a.frame, "frame of the printed model: site, rover or masthead; default site")
      ->check(CLI::IsMember({"site", "rover", "masthead"}));
  model->callback([&run, args] {
    run = [args] {
      const RigArgs& r = *args;
      if (!std::isfinite(r.pan)) throw InputError("--pan", 0, "", "not a finite angle");
      if (!std::isfinite(r.tilt)) throw InputError("--tilt", 0, "", "not a finite angle");
      const std::optional<harness::ModelFrame> frame = harness::model_frame_from_name(r.frame);
      if (!frame) throw InputError("--frame", 0, "", "'" + r.frame + "' is not site, rover or masthead");
      const scenes::Scene scene =
          harness::load_scene_or_default(r.scene.empty() ? std::nullopt : std::optional<std::filesystem::path>(r.scene));
      std::cout << harness::rig_model_text(scene, r.camera, r.pan, r.tilt, *frame);
      return 0;
    };
  });
}

}  // namespace mastsim::cli
