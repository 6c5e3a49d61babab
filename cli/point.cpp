// `mastsim point solve` and `mastsim point experiment`.
#include <iostream>
#include <memory>

#include "cli/commands.hpp"
#include "core/error.hpp"
#include "harness/pointing_experiment.hpp"

namespace mastsim::cli {
namespace {

struct SolveArgs {
  std::string scene, camera, cal;
  std::vector<double> target, aim, from;
};

struct ExperimentArgs {
  std::string scene, camera = "navcam", cal, correspondence = "truth", ranges = "10,6,2", out, merge_dir;
  ShardArgs shard;
  harness::PointingExperimentRequest req;
};

}  // namespace

void register_point(CLI::App& app, std::function<int()>& run) {
  CLI::App* point = app.add_subcommand(
      "point",
      "Exact camera pointing: the mast pan and tilt that put a target on a camera's aim pixel.\n"
      "Example:\n  mastsim point solve --camera navcam_left --target 10 -2 0\n"
      "  mastsim point experiment --camera navcam --trials 50 --ranges 10,6,2 --out out/pointing");
  point->require_subcommand(1);

  auto sargs = std::make_shared<SolveArgs>();
  SolveArgs& s = *sargs;
  CLI::App* solve = point->add_subcommand(
      "solve",
      "The pan and tilt that put a target (rover frame, metres) exactly on a mast camera's aim pixel.\n"
      "Example:\n  mastsim point solve --camera navcam_left --target 10 -2 0\n"
      "  mastsim point solve scene.json --camera pancam_left --target 6 1 0.1 --aim 400 300 --cal out/cal\n"
      "Prints JSON: pan_rad and tilt_rad of the chosen solution (in front of the camera, within the joint\n"
      "limits, nearest the current joints --from), and every solution found with its checks. Closed form,\n"
      "exact for CAHV, CAHVOR and CAHVORE (docs/pointing.md). The rig is the scene's true rig, or the\n"
      "calibrated one from a `mastsim calibrate` folder with --cal. Exit 2 with the reason when the target\n"
      "cannot be reached.");
  solve->add_option("SCENE", s.scene, "scene file (JSON, docs/scene.md); default: the embedded default scene");
  solve->add_option("--camera", s.camera, "mast camera: pancam_left, pancam_right, navcam_left, navcam_right")->required();
  solve->add_option("--target", s.target, "target X Y Z in the rover frame (x forward, y right, z down), metres")
      ->expected(3)
      ->required();
  solve->add_option("--aim", s.aim, "aim pixel U V (default: the image centre ((W-1)/2, (H-1)/2))")->expected(2);
  solve->add_option("--cal", s.cal, "calibration folder (from `mastsim calibrate`): point with the calibrated rig");
  solve->add_option("--from", s.from, "current PAN TILT, radians (default 0 0): the choice follows them")->expected(2);
  solve->callback([&run, sargs] {
    run = [sargs] {
      const SolveArgs& a = *sargs;
      harness::PointSolveRequest req;
      req.scene = optional_path(a.scene);
      req.camera = a.camera;
      req.target_in_rover = geometry::Vec3d(a.target[0], a.target[1], a.target[2]);
      if (!a.aim.empty()) req.aim = camera::Vec2d(a.aim[0], a.aim[1]);
      if (!a.from.empty()) req.current = {a.from[0], a.from[1]};
      req.cal = optional_path(a.cal);
      std::cout << harness::point_solve(req).dump(2) << "\n";
      return 0;
    };
  });

  auto eargs = std::make_shared<ExperimentArgs>();
  ExperimentArgs& e = *eargs;
  CLI::App* exp = point->add_subcommand(
      "experiment",
      "The paper's Table VI: click a target in the left image, find it in the right, triangulate, point the\n"
      "mast, render the new view, measure where the target landed, point once more.\n"
      "Example:\n  mastsim point experiment --camera navcam --trials 50 --ranges 10,6,2 --out out/pointing\n"
      "  mastsim point experiment --correspondence match --cal out/cal --out out/pointing-cal\n"
      "  mastsim point experiment --trials 50 --shard 2/3 --out R   (then: mastsim point experiment merge R)\n"
      "Writes OUT/report.json (first and second pointing, per range: rms_dx_px, rms_dy_px from the exact\n"
      "landing, the detected landing, every trial) and OUT/landing_errors.png; prints Table VI beside the\n"
      "paper's. Triangulation and pointing use the true rig, or the calibrated one with --cal; the views are\n"
      "always rendered with the true rig.");
  exp->add_option("SCENE", e.scene, "scene file (JSON, docs/scene.md); default: the embedded default scene");
  exp->add_option("--camera", e.camera, "stereo pair: navcam or pancam (its _left and _right cameras); default navcam");
  exp->add_option("--trials", e.req.trials, "random targets per range; default 50");
  exp->add_option("--ranges", e.ranges, "ranges ahead of the rover, metres, comma-separated; default 10,6,2");
  exp->add_option("--cal", e.cal, "calibration folder: triangulate and point with the calibrated rig");
  exp->add_option("--correspondence", e.correspondence,
                  "right-image correspondence: truth (exact projection) or match (NCC + sub-pixel refinement); default truth");
  exp->add_option("--seed", e.req.seed, "master seed of the targets and the renders; default 1");
  exp->add_option("--noise", e.req.noise,
                  "off (no sensor noise), default, or rocky8 (default plus the true mast's mechanics: docs/errors.md)")
      ->check(noise_profile());
  exp->add_option("--out", e.out, "output folder (required): a campaign folder, resumed when run again");
  exp->add_option("--spp", e.req.spp, "samples per pixel of every render, 1-1024; default 16");
  exp->add_option("--window", e.req.window, "side of the windows rendered around the expected target, pixels; default 128");
  exp->add_option("--patch", e.req.patch, "side of the matched patch, pixels (odd); default 41");
  exp->add_option("--threads", e.req.threads, "render threads (0: all cores)");
  add_shard_options(exp, e.shard, "trials i (counted range by range)", "mastsim point experiment merge OUT");
  CLI::App* merge = exp->add_subcommand(
      "merge", "Merge a sharded experiment's trials into the report.\nExample:\n  mastsim point experiment merge out/pointing");
  merge->add_option("DIR", e.merge_dir, "the experiment folder all shards wrote to")->required();
  merge->callback([&run, eargs] {
    run = [eargs] {
      std::cout << harness::table_vi_text(harness::merge_pointing_experiment(eargs->merge_dir));
      return 0;
    };
  });
  exp->callback([&run, eargs, exp] {
    if (exp->got_subcommand("merge")) return;
    run = [eargs] {
      ExperimentArgs& a = *eargs;
      if (a.out.empty()) throw InputError("--out", 0, "", "required: the experiment folder");
      a.req.scene = optional_path(a.scene);
      a.req.camera = a.camera;
      a.req.ranges = harness::parse_ranges(a.ranges);
      a.req.correspondence = harness::parse_correspondence(a.correspondence);
      a.req.cal = optional_path(a.cal);
      a.req.out = a.out;
      a.req.shard = a.shard.resolve();
      a.req.progress = true;
      const nlohmann::json report = harness::run_pointing_experiment(a.req);
      if (report.contains("shard"))
        std::cerr << "point experiment: shard " << report["shard"].get<std::string>() << ", " << report["trials_written"].get<int>()
                  << " trials written to " << a.out << "/trials (then: mastsim point experiment merge " << a.out << ")\n";
      else
        std::cout << harness::table_vi_text(report);
      return 0;
    };
  });
}

}  // namespace mastsim::cli
