// `mastsim calibrate cameras` and `mastsim calibrate mast`.
#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>

#include <nlohmann/json.hpp>

#include "cli/commands.hpp"
#include "core/error.hpp"
#include "harness/calibration.hpp"

namespace mastsim::cli {
namespace {

struct CalibrateArgs {
  std::string dataset, out, cameras, camera;
  int params = 6;
  std::string rig_pose = "refined";
  std::string body_cameras = "placed";
  std::string boards = "auto";
  std::string joints = "auto";
  std::string models = "auto";
  int threads = 0;
  bool no_peer = false, no_budget = false;
};

// The summary, then how long it took (from the timing file written beside it).
void print_summary(const std::filesystem::path& md, const std::filesystem::path& timing) {
  std::ifstream in(md);
  std::cout << in.rdbuf();
  std::ifstream t(timing);
  const nlohmann::json j = nlohmann::json::parse(t, nullptr, false);
  if (j.is_object()) {
    std::cout << "\nTime:";
    for (const auto& [k, v] : j.items()) {
      char buf[64];
      std::snprintf(buf, sizeof buf, " %s %.1f s", k.c_str(), v.get<double>());
      std::cout << buf;
    }
    std::cout << " (" << timing.filename().string() << ")\n";
  }
}

}  // namespace

void register_calibrate(CLI::App& app, std::function<int()>& run) {
  auto args = std::make_shared<CalibrateArgs>();
  CalibrateArgs& a = *args;
  CLI::App* cal = app.add_subcommand("calibrate", "Camera and mast calibration from a dataset (docs/calibration.md).");
  cal->require_subcommand(1);
  CLI::App* cams = cal->add_subcommand(
      "cameras",
      "Calibrate every camera of a dataset in the rover frame (CAHVOR; CAHVORE for CAHVORE cameras), scored against the\n"
      "dataset's truth when it has one.\nExample:\n  mastsim calibrate cameras out/camera-cal --out out/cal");
  cams->add_option("DATASET", a.dataset, "dataset folder (mastsim dataset --plan camera-cal)")->required();
  cams->add_option("--out", a.out, "calibration folder")->required();
  cams->add_option("--camera", a.camera, "calibrate only this camera");
  cams->add_option("--threads", a.threads, "detection threads (0: all cores)")->check(CLI::NonNegativeNumber);
  cams->add_flag("--no-opencv", a.no_peer, "skip the OpenCV calibrateCamera comparison");
  cams->add_flag("--no-budget", a.no_budget, "skip the error budget");
  cams->callback([&run, args] {
    run = [args] {
      harness::CalibrateCamerasRequest r;
      r.dataset = args->dataset;
      r.out = args->out;
      if (!args->camera.empty()) r.camera = args->camera;
      r.threads = args->threads;
      r.progress = true;
      r.peer = !args->no_peer;
      r.budget = !args->no_budget;
      harness::calibrate_cameras(r);
      print_summary(r.out / "cameras_summary.md", r.out / "cameras_timing.json");
      return 0;
    };
  });
  CLI::App* mast = cal->add_subcommand(
      "mast",
      "Mast calibration (paper eq. 9-10): the mast parameters from images at many pan/tilt angles, given the cameras'\n"
      "calibration.\nExample:\n  mastsim calibrate mast out/mast-cal --cameras out/cal --out out/cal");
  mast->add_option("DATASET", a.dataset, "dataset folder (mastsim dataset --plan mast-cal)")->required();
  mast->add_option("--cameras", a.cameras, "the folder `mastsim calibrate cameras` wrote")->required();
  mast->add_option("--out", a.out, "calibration folder (may be the --cameras folder)")->required();
  mast->add_option("--params", a.params, "6 (full), or 4 (theta_xm = theta_ym = 0)")->check(CLI::IsMember({4, 6}));
  mast->add_option("--rig-pose", a.rig_pose,
                   "refined (default): also fit one pose correction shared by the mast cameras, whose relative poses\n"
                   "stay as calibrated; fixed: the cameras' calibrated poses as they are (the paper's eq. 9-10)")
      ->check(CLI::IsMember({"refined", "fixed"}));
  mast->add_option("--boards", a.boards,
                   "refined: also fit the boards' poses, each held to its surveyed tapes, so that the images tie them\n"
                   "together; fixed: the dots where the survey put them (the paper's way); auto (default): refined with\n"
                   "--params 6, fixed with --params 4 (free boards would absorb much of the vertical-mast model's misfit,\n"
                   "which Table V's four-parameter row is there to show)")
      ->check(CLI::IsMember({"auto", "refined", "fixed"}));
  mast->add_option("--joints", a.joints,
                   "refined: also fit each image's pan and tilt, held to the encoder readings by their noise and step\n"
                   "(rig.json); fixed: the readings as exact (the paper's way); auto (default): refined with --params 6 when\n"
                   "rig.json gives the encoders a reading noise (noise-free readings are exact on the built-in plans, whose\n"
                   "joints sit on encoder steps), fixed otherwise and with --params 4; backlash: the readings plus one pan\n"
                   "correction per direction of the last pan move (the pan drive's lost motion), the tilt as read")
      ->check(CLI::IsMember({"auto", "refined", "fixed", "backlash"}));
  mast->add_option("--models", a.models,
                   "refined: also fit the mast cameras' models, held to the camera calibration by its covariances (each\n"
                   "model file's S, and cameras_covariance.json between cameras fitted together), so that the mast images\n"
                   "refine them too; fixed: the models as calibrated (the paper's way); auto (default): refined with\n"
                   "--params 6 when every mast camera has its S and its cross-covariance with the others")
      ->check(CLI::IsMember({"auto", "refined", "fixed"}));
  mast->add_option("--body-cameras", a.body_cameras,
                   "placed (default): the body cameras (Hazcams) that this dataset's images show boards are placed in\n"
                   "its rover frame by one rigid correction of the group (CAL/body/, mast.json body_cameras), so that they\n"
                   "and the mast cameras share one frame; own-frame: they keep their own calibration session's frame (the\n"
                   "paper's way, whose separate prism survey it names as the source of its Navcam-to-Hazcam bias)")
      ->check(CLI::IsMember({"placed", "own-frame"}));
  mast->add_option("--threads", a.threads, "detection threads (0: all cores)")->check(CLI::NonNegativeNumber);
  mast->callback([&run, args] {
    run = [args] {
      harness::CalibrateMastRequest r;
      r.dataset = args->dataset;
      r.cameras = args->cameras;
      r.out = args->out;
      r.params = args->params;
      r.refine_rig_pose = args->rig_pose == "refined";
      r.place_body_cameras = args->body_cameras == "placed";
      if (args->boards != "auto") r.refine_boards = args->boards == "refined";
      if (args->joints == "backlash") r.backlash = true;
      else if (args->joints != "auto") r.refine_joints = args->joints == "refined";
      if (args->models != "auto") r.refine_models = args->models == "refined";
      r.threads = args->threads;
      r.progress = true;
      harness::calibrate_mast(r);
      print_summary(r.out / "mast_summary.md", r.out / "mast_timing.json");
      return 0;
    };
  });
}

}  // namespace mastsim::cli
