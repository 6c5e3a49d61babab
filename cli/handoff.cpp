// `mastsim handoff run`, `mastsim handoff score` and `mastsim handoff experiment` (docs/handoff.md).
#include <iostream>
#include <memory>

#include "cli/commands.hpp"
#include "core/error.hpp"
#include "harness/handoff_run.hpp"
#include "harness/handoff_score.hpp"

namespace mastsim::cli {
namespace {

struct HandoffArgs {
  std::string dataset, scene, cal, method = "geometric", perturb = "none", out, timing = "on";
  std::vector<std::string> score_inputs;
  std::string from, to, noise = "default", clicks = "integer", merge_dir;
  ShardArgs shard;
  int trials = 0, spp = 0, threads = 0;
  uint64_t seed = 1;
  bool repoint = false;
};

}  // namespace

void register_handoff(CLI::App& app, std::function<int()>& run) {
  CLI::App* h = app.add_subcommand(
      "handoff",
      "Camera handoff as a benchmark: a target in the current stereo pair found in the next one.\n"
      "Example:\n  mastsim handoff experiment --from pancam --to navcam --out out/handoff-pn\n"
      "  mastsim dataset --plan handoff-navcam-hazcam --out D && mastsim handoff run D --method all --out P\n"
      "  mastsim handoff score D P/*.csv --out R");
  h->require_subcommand(1);
  auto args = std::make_shared<HandoffArgs>();
  HandoffArgs& a = *args;

  CLI::App* r = h->add_subcommand(
      "run",
      "Run handoff methods over a handoff dataset: OUT/<method>.csv (target,camera,u,v,status,score,time_us).\n"
      "Example:\n  mastsim handoff run D --cal out/cal --method all --out P\n"
      "Without --cal the scene's TRUE rig is used: an oracle, for exactness tests (it says so).");
  r->add_option("DATASET", a.dataset, "handoff dataset folder (mastsim dataset --plan handoff-...)")->required();
  r->add_option("--scene", a.scene, "the scene the dataset was made from (default: the embedded default scene)");
  r->add_option("--cal", a.cal, "calibration folder (mastsim calibrate): the rig a rover would use");
  r->add_option("--method", a.method, "geometric, ncc-warped, ncc-warped-fused, ncc-warped-oracle, ncc, ecc, a comma list, or all");
  r->add_option("--perturb", a.perturb, "none, or paper: the next pair turned to give the paper's geometric errors");
  r->add_option("--timing", a.timing, "on, or off: time_us left empty (and run.json's stereo_ms), so runs are byte-identical")
      ->check(CLI::IsMember({"on", "off"}));
  r->add_option("--out", a.out, "predictions folder")->required();
  r->callback([&run, args] {
    run = [args] {
      harness::HandoffRunRequest q;
      q.dataset = args->dataset;
      q.scene = optional_path(args->scene);
      q.cal = optional_path(args->cal);
      q.methods = harness::parse_handoff_methods(args->method);
      q.perturb = args->perturb;
      q.timing = args->timing == "on";
      q.out = args->out;
      q.progress = true;
      const auto j = harness::run_handoff(q);
      std::cerr << "handoff run: " << j["targets"].get<size_t>() << " targets, " << j["from"].get<std::string>() << " -> "
                << j["to"].get<std::string>() << ", "
                << (q.cal ? "calibrated rig" : "the scene's TRUE rig (an oracle, for exactness tests: give --cal for a rover's)")
                << (q.perturb == "paper" ? ", next pair perturbed as the paper's calibration" : "") << "; "
                << j["methods"].size() << " prediction files in " << args->out << "\n";
      return 0;
    };
  });

  if (CLI::App* bench = app.get_subcommand("bench")) {
    CLI::App* b = bench->add_subcommand(
        "handoff",
        "Handoff methods' time per call on one core (median, p95), the stereo's per target, and OpenCV\n"
        "matchTemplate (31x31 in 71x71) in the same run. Prints JSON.\n"
        "Example:\n  mastsim bench handoff\n  mastsim bench handoff --from navcam --to hazcam\n  mastsim bench handoff --dataset D");
    b->add_option("--dataset", a.dataset, "handoff dataset (default: a small generated one)");
    b->add_option("--from", a.from, "pancam (default) or navcam");
    b->add_option("--to", a.to, "navcam (default) or hazcam");
    b->add_option("--repeats", a.trials, "runs over the targets; each call's time is its fastest (default 3)");
    b->callback([&run, args] {
      run = [args] {
        harness::HandoffBenchRequest q;
        if (!args->dataset.empty()) q.dataset = args->dataset;
        if (!args->from.empty()) q.from = args->from;
        if (!args->to.empty()) q.to = args->to;
        q.repeats = args->trials > 0 ? args->trials : 3;
        std::cout << harness::bench_handoff(q).dump(2) << "\n";
        return 0;
      };
    });
  }

  CLI::App* s = h->add_subcommand(
      "score",
      "Score prediction CSVs against the dataset's truth/ (the only command that reads it).\n"
      "Example:\n  mastsim handoff score D P/geometric.csv P/ncc-warped.csv mine.csv --out R\n"
      "Writes R/report.json (methods.<method>.<camera>.{median_px, p95_px, max_px, bias_px, sigma_px,\n"
      "failure_rate, flagged_share, precision, ...}), R/summary.md and PNG plots.");
  s->add_option("DATASET", a.dataset, "handoff dataset folder")->required();
  s->add_option("PREDICTIONS", a.score_inputs, "prediction CSVs (the method's name is the file stem)")->required();
  s->add_option("--out", a.out, "report folder")->required();
  s->callback([&run, args] {
    run = [args] {
      std::vector<std::filesystem::path> p(args->score_inputs.begin(), args->score_inputs.end());
      harness::score_handoff(args->dataset, p, args->out);
      std::cerr << "handoff score: " << args->out << "/report.json, summary.md\n";
      return 0;
    };
  });

  CLI::App* e = h->add_subcommand(
      "experiment",
      "Dataset, every method and the score in one go; prints the paper's figures beside ours.\n"
      "Example:\n  mastsim handoff experiment --from pancam --to navcam --out out/handoff-pn\n"
      "  mastsim handoff experiment --from navcam --to hazcam --cal out/cal --perturb paper --out out/handoff-nh\n"
      "  mastsim handoff experiment --from pancam --to navcam --repoint --cal out/cal --out out/handoff-pn-repointed\n"
      "  mastsim handoff experiment --from pancam --to navcam --timing off --shard 2/3 --out R   (then: mastsim handoff experiment merge R)\n"
      "Writes R/campaign.json, R/dataset/, R/predictions/<method>.csv, R/report.json, R/summary.md and PNGs.");
  e->add_option("SCENE", a.scene, "scene file; default: the embedded default scene");
  e->add_option("--from", a.from, "current pair: pancam or navcam (required)");
  e->add_option("--to", a.to, "next pair: navcam or hazcam (required)");
  e->add_flag("--repoint", a.repoint,
              "Pancam to Navcam only: the Navcam re-pointed by the exact pointing solver at what the Pancam sees "
              "(plan handoff-pancam-navcam-repointed), not left at the Pancam's joints");
  e->add_option("--cal", a.cal, "calibration folder (default: the true rig, an oracle)");
  e->add_option("--trials", a.trials, "rock and terrain points per item (default: the plan's)");
  e->add_option("--seed", a.seed, "master seed");
  e->add_option("--noise", a.noise, "default, off, or rocky8 (default plus the mast's mechanics: docs/errors.md)")
      ->check(noise_profile());
  e->add_option("--clicks", a.clicks, "integer (default), detected or exact current points");
  e->add_option("--perturb", a.perturb, "none, or paper");
  e->add_option("--spp", a.spp, "samples per pixel (default: the plan's)")->check(CLI::Range(1, 1024));
  e->add_option("--threads", a.threads, "worker threads (0: all cores)")->check(CLI::NonNegativeNumber);
  e->add_option("--timing", a.timing, "on, or off: the predictions' time_us left empty, so runs are byte-identical")
      ->check(CLI::IsMember({"on", "off"}));
  add_shard_options(e, a.shard, "the dataset's items i", "mastsim handoff experiment merge R");
  e->add_option("--out", a.out, "experiment folder (required)");
  CLI::App* em = e->add_subcommand(
      "merge",
      "Merge a sharded experiment: finish its dataset, run every method and score them.\nExample:\n"
      "  mastsim handoff experiment merge out/handoff-pn");
  em->add_option("DIR", a.dataset, "the experiment folder all shards wrote to")->required();
  em->callback([&run, args] {
    run = [args] {
      const harness::HandoffExperimentRequest q = harness::handoff_experiment_request(args->dataset);
      std::cout << harness::handoff_paper_text(harness::merge_handoff_experiment(args->dataset), q.from, q.to);
      return 0;
    };
  });
  e->callback([&run, args, e] {
    if (e->got_subcommand("merge")) return;
    run = [args] {
      for (const auto& [flag, v] : {std::pair<const char*, const std::string*>{"--from", &args->from}, {"--to", &args->to}, {"--out", &args->out}})
        if (v->empty()) throw InputError(flag, 0, "", "required");
      harness::HandoffExperimentRequest q;
      q.scene = optional_path(args->scene);
      q.from = args->from;
      q.to = args->to;
      q.repoint = args->repoint;
      q.cal = optional_path(args->cal);
      q.trials = args->trials;
      q.seed = args->seed;
      q.noise = args->noise != "off";
      if (q.noise) q.profile = args->noise;
      q.clicks = args->clicks;
      q.perturb = args->perturb;
      q.spp = args->spp;
      q.threads = args->threads;
      q.timing = args->timing == "on";
      q.shard = args->shard.resolve();
      q.out = args->out;
      q.progress = true;
      const auto report = harness::run_handoff_experiment(q);
      if (report.contains("shard"))
        std::cerr << "handoff experiment: shard " << report["shard"].get<std::string>() << ", " << report["items_written"].get<int>()
                  << " dataset items rendered into " << args->out << "/dataset (then: mastsim handoff experiment merge " << args->out << ")\n";
      else
        std::cout << harness::handoff_paper_text(report, q.from, q.to);
      return 0;
    };
  });
}

}  // namespace mastsim::cli
