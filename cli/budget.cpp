// `mastsim budget` (docs/errors.md, "Error budget").
#include <iostream>
#include <memory>

#include "cli/commands.hpp"
#include "core/error.hpp"
#include "harness/error_budget.hpp"

namespace mastsim::cli {

void register_budget(CLI::App& app, std::function<int()>& run) {
  struct Args {
    harness::ErrorBudgetRequest req;
    std::string scene, out;
    ShardArgs shard;
  };
  auto args = std::make_shared<Args>();
  CLI::App* c = app.add_subcommand(
      "budget",
      "The error budget of --noise rocky8: the paper's experiments (Table V, Table VI, both handoffs) under the default "
      "profile, rocky8, and rocky8 with each source alone and with all but it.\n"
      "Example:\n  mastsim budget --out out/budget\n  mastsim budget --sources backlash,mount-shift --out out/budget\n"
      "  mastsim budget --shard 2/4 --out R   (each shard its profiles; then mastsim budget --out R writes the report)\n"
      "Writes R/<profile>/ (datasets, calibrations, experiments, figures.json), then R/report.json, R/summary.md and "
      "R/budget_<figure>.png. A profile already done is not run again.");
  c->add_option("SCENE", args->scene, "scene file; default: the embedded default scene");
  c->add_option("--out", args->out, "budget folder")->required();
  c->add_option("--seed", args->req.seed, "master seed (default 1)");
  c->add_option("--sources", args->req.sources, "rocky8 sources to break down, comma-separated (default: all)")->delimiter(',');
  add_shard_options(c, args->shard, "profiles i", "mastsim budget --out R without --shard");
  c->add_option("--threads", args->req.threads, "worker threads (0: all cores)")->check(CLI::NonNegativeNumber);
  c->callback([&run, args] {
    run = [args] {
      harness::ErrorBudgetRequest& q = args->req;
      q.scene = optional_path(args->scene);
      q.out = args->out;
      q.progress = true;
      q.shard = args->shard.resolve();
      const auto r = harness::run_error_budget(q);
      if (!r.value("complete", false)) {
        std::cerr << "budget: profiles still to run (other shards): " << r["missing"].dump() << "\n";
        return 0;
      }
      std::cerr << "budget: report in " << args->out << "/report.json, summary.md\n";
      return 0;
    };
  });
}

}  // namespace mastsim::cli
