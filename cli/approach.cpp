// `mastsim approach`, `mastsim approach merge` and `mastsim bench approach` (docs/approach.md).
#include <iostream>
#include <memory>

#include "cli/commands.hpp"
#include "core/error.hpp"
#include "harness/approach.hpp"

namespace mastsim::cli {
namespace {

struct ApproachArgs {
  harness::ApproachRequest req;
  std::string scene, cal, out, timing = "on", merge_dir;
  ShardArgs shard;
  std::vector<double> xyz;
};

void fill(ApproachArgs& a) {
  a.req.scene = optional_path(a.scene);
  a.req.cal = optional_path(a.cal);
  if (!a.xyz.empty()) {
    if (!a.req.target.empty()) throw InputError("--target-xyz", 0, "", "give --target or --target-xyz, not both");
    a.req.target_xyz = Eigen::Vector3d(a.xyz[0], a.xyz[1], a.xyz[2]);
  }
  a.req.timing = a.timing == "on";
  a.req.shard = a.shard.resolve();
  a.req.out = a.out;
}

void add_campaign_options(CLI::App* c, ApproachArgs& a) {
  c->add_option("SCENE", a.scene, "scene file (JSON, docs/scene.md); default: the embedded default scene");
  c->add_option("--target", a.req.target, "a rock's name (each trial a point on its face) or a feature id; default: the rock 'target'");
  c->add_option("--target-xyz", a.xyz, "the target in the site frame, metres (X Y Z; z down)")->expected(3);
  c->add_option("--seed", a.req.seed, "master seed (drive, clicks, targets, sensor noise)");
  c->add_option("--cal", a.cal, "calibration folder (mastsim calibrate): the rig the rover believes; default: the true rig");
  c->add_option("--noise", a.req.noise, "off, default, or rocky8 (docs/errors.md)")->check(noise_profile());
  c->add_option("--ablation", a.req.ablation, "none, no-tracking, no-handoff (Navcam all the way), geometric-handoff (no refinement), own-stereo (the tracked pair's "
                   "stereo for the warp, not the finer pair's), oracle-depth or oracle-surface (the true scene's depth in place of the "
                   "stereo's, per pixel or through the surface fit)");
  c->add_option("--spp", a.req.spp, "samples per pixel of the tracking frames (default 4)");
  c->add_option("--threads", a.req.threads, "render threads (0: all cores); the output does not depend on it")->check(CLI::NonNegativeNumber);
  c->add_option("--start-range", a.req.start_range_m, "metres from the target at the start (default 10)");
  c->add_option("--final-range", a.req.final_range_m, "metres from the target at the end, where the arm is placed (default 1)");
}

}  // namespace

void register_approach(CLI::App& app, std::function<int()>& run) {
  auto args = std::make_shared<ApproachArgs>();
  ApproachArgs& a = *args;
  CLI::App* c = app.add_subcommand(
      "approach",
      "The 10 m approach with visual tracking and two handoffs (paper section II, Table I), by Monte Carlo.\n"
      "Example:\n  mastsim approach --trials 30 --cal out/cal --out out/approach\n"
      "  mastsim approach --ablation no-tracking --trials 200 --out out/approach-nt\n"
      "  mastsim approach --trials 30 --shard 2/3 --out R   (then: mastsim approach merge R)\n"
      "Writes R/report.json, R/summary.md and PNGs (trajectory, pixel_error, final_error, thumbnails).");
  add_campaign_options(c, a);
  c->add_option("--trials", a.req.trials, "Monte Carlo trials (default 30)");
  add_shard_options(c, a.shard, "trials i", "mastsim approach merge R");
  c->add_option("--timing", a.timing, "on, or off: time fields null, so runs are byte-identical")->check(CLI::IsMember({"on", "off"}));
  c->add_option("--out", a.out, "report folder (required)");
  CLI::App* m = c->add_subcommand("merge", "Merge a sharded campaign's trials into the report.\nExample:\n  mastsim approach merge R");
  m->add_option("DIR", a.merge_dir, "the campaign folder all shards wrote to")->required();
  m->callback([&run, args] {
    run = [args] {
      const auto r = harness::merge_approach(args->merge_dir);
      std::cout << harness::approach_table_text(r);
      return 0;
    };
  });
  c->callback([&run, args, c] {
    if (c->got_subcommand("merge")) return;
    run = [args] {
      if (args->out.empty()) throw InputError("--out", 0, "", "is required: the report folder");
      fill(*args);
      args->req.progress = true;
      const auto r = harness::run_approach(args->req);
      if (r.contains("summary")) {
        std::cout << harness::approach_table_text(r);
        std::cerr << "approach: report in " << args->out << "/report.json\n";
      } else {
        std::cout << r.dump(1) << "\n";
      }
      return 0;
    };
  });

  if (CLI::App* bench = app.get_subcommand("bench")) {
    CLI::App* b = bench->add_subcommand(
        "approach",
        "One approach trial's wall time (rendering included) and the tracker's ms per step (rendering excluded). Prints JSON.\n"
        "Example:\n  mastsim bench approach\n  mastsim bench approach --threads 2 --spp 4");
    add_campaign_options(b, a);
    b->callback([&run, args] {
      run = [args] {
        args->out = "unused";
        fill(*args);
        std::cout << harness::bench_approach(args->req).dump(1) << "\n";
        return 0;
      };
    });
  }
}

}  // namespace mastsim::cli
