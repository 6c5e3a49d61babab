// `mastsim dataset` and `mastsim dataset merge`.
#include <iostream>
#include <memory>

#include "cli/commands.hpp"
#include "core/error.hpp"
#include "harness/dataset.hpp"

namespace mastsim::cli {
namespace {

struct DatasetArgs {
  std::string scene, plan, out, noise = "default", merge_dir, clicks = "integer";
  ShardArgs shard;
  uint64_t seed = 1;
  bool resume = false;
  int threads = 0;
  int spp = 0;
};

void report(const harness::DatasetSummary& s, const std::string& what) {
  std::cerr << what << ": " << s.written << " items rendered (" << s.images << " images), " << s.skipped
            << " already complete, of " << s.items << (s.finished ? "; manifest written" : "; manifest pending (merge)")
            << " in " << s.seconds << " s\n";
}

}  // namespace

void register_dataset(CLI::App& app, std::function<int()>& run) {
  auto args = std::make_shared<DatasetArgs>();
  DatasetArgs& a = *args;
  CLI::App* ds = app.add_subcommand(
      "dataset",
      "Generate a calibration dataset (images, joint log, total-station measurements, truth/ apart; docs/dataset.md).\n"
      "Example:\n  mastsim dataset --plan mast-cal --out out/mast-cal\n"
      "  mastsim dataset --plan mast-cal --out out/mc --shard 2/3   (then: mastsim dataset merge out/mc)\n"
      "  scripts/slurm/submit.sh dataset --plan mast-cal --out /shared/mc --shards 3   (Slurm: docs/scale-out.md)\n"
      "  mastsim dataset --plan handoff-pancam-navcam --clicks exact --out out/hpn   (docs/handoff.md)");
  ds->add_option("SCENE", a.scene, "scene file; default: the embedded default scene");
  ds->add_option("--plan", a.plan, "camera-cal, camera-cal-separate, mast-cal, pointing, handoff-pancam-navcam, handoff-pancam-navcam-repointed, handoff-navcam-hazcam, or a plan file");
  ds->add_option("--out", a.out, "dataset folder");
  ds->add_option("--seed", a.seed, "master seed");
  ds->add_option("--noise", a.noise,
                 "default, off (no total-station, sensor or encoder noise), or rocky8 (default plus the mast's "
                 "mechanics: docs/errors.md)")
      ->check(noise_profile());
  add_shard_options(ds, a.shard, "items i", "mastsim dataset merge DIR");
  ds->add_option("--spp", a.spp, "samples per pixel (default: the plan's)")->check(CLI::Range(1, 1024));
  ds->add_option("--clicks", a.clicks,
                 "handoff plans: the current pair's target points as integer clicks (default), detected tape centroids, "
                 "or exact");
  ds->add_flag("--resume", a.resume, "skip items whose files match their records");
  ds->add_option("--threads", a.threads, "worker threads (0: all cores)")->check(CLI::NonNegativeNumber);
  CLI::App* merge = ds->add_subcommand(
      "merge", "Check that every item is complete and finish the manifest.\nExample:\n  mastsim dataset merge out/mast-cal");
  merge->add_option("DIR", a.merge_dir, "dataset folder")->required();
  merge->callback([&run, args] {
    run = [args] {
      const harness::DatasetSummary s = harness::merge_dataset(args->merge_dir);
      std::cerr << "dataset " << args->merge_dir << ": all " << s.items << " items complete; manifest.json written\n";
      return 0;
    };
  });
  ds->callback([&run, args, ds] {
    if (ds->got_subcommand("merge")) return;
    run = [args] {
      const DatasetArgs& d = *args;
      if (d.plan.empty()) throw InputError("--plan", 0, "", "required (camera-cal, camera-cal-separate, mast-cal, pointing, handoff-pancam-navcam, handoff-pancam-navcam-repointed, handoff-navcam-hazcam, or a plan file)");
      if (d.out.empty()) throw InputError("--out", 0, "", "required");
      harness::DatasetRequest r;
      if (!d.scene.empty()) r.scene = d.scene;
      r.plan = d.plan;
      r.out = d.out;
      r.seed = d.seed;
      r.noise = d.noise != "off";
      if (r.noise) r.profile = d.noise;
      r.shard = d.shard.resolve();
      r.resume = d.resume;
      r.threads = d.threads;
      r.spp = d.spp;
      r.clicks = d.clicks;
      r.progress = true;
      report(harness::generate_dataset(r), "dataset " + d.out);
      return 0;
    };
  });
}

}  // namespace mastsim::cli
