#pragma once
#include <CLI/CLI.hpp>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>

#include "core/error.hpp"
#include "harness/campaign.hpp"
#include "rover/error_profile.hpp"

namespace mastsim::cli {

// Adds every subcommand to `app`; the chosen one stores its handler in `run`.
void register_commands(CLI::App& app, std::function<int()>& run);

// An optional path flag: empty text means not given.
inline std::optional<std::filesystem::path> optional_path(const std::string& s) {
  return s.empty() ? std::nullopt : std::optional<std::filesystem::path>(s);
}

// --noise: off, default, rocky8, or rocky8 with some of its sources (rover/error_profile.hpp).
inline CLI::Validator noise_profile() {
  return CLI::Validator(
      [](std::string& s) -> std::string {
        try {
          rover::make_error_profile(s, 0);
          return "";
        } catch (const std::invalid_argument& e) {
          return e.what();
        }
      },
      "off|default|rocky8[:only=S,..|:without=S,..]");
}

// `--shard K/N|auto` and `--shard-count N` of a campaign command (harness/campaign.hpp).
struct ShardArgs {
  std::string spec;  // empty: not sharded
  int count = 0;
  // The shard this process runs: --shard K/N, or auto from Slurm's or Kubernetes' variables.
  harness::Shard resolve() const {
    if (spec.empty()) {
      if (count != 0) throw InputError("--shard-count", 0, std::to_string(count), "only with --shard auto");
      return {};
    }
    return harness::resolve_shard(spec, count, harness::process_environment());
  }
};
// `units` names what is split ("items i", "trials i").
inline void add_shard_options(CLI::App* c, ShardArgs& s, const std::string& units, const std::string& merge) {
  c->add_option("--shard", s.spec,
                "K/N: run only " + units + " with i mod N = K-1 (then: " + merge +
                    "); auto: K and N from a Slurm array task (SLURM_ARRAY_TASK_ID, _MIN, _COUNT) or a Kubernetes "
                    "Indexed Job (JOB_COMPLETION_INDEX, with --shard-count); docs/scale-out.md");
  c->add_option("--shard-count", s.count,
                "with --shard auto: N, the number of shards (a Kubernetes Job's completions; under Slurm the array "
                "indices are then the shards' numbers from 0)");
}

void register_cmod(CLI::App& app, std::function<int()>& run);
void register_render(CLI::App& app, std::function<int()>& run);
void register_rig(CLI::App& app, std::function<int()>& run);
void register_dataset(CLI::App& app, std::function<int()>& run);
void register_point(CLI::App& app, std::function<int()>& run);
void register_handoff(CLI::App& app, std::function<int()>& run);
void register_calibrate(CLI::App& app, std::function<int()>& run);
void register_approach(CLI::App& app, std::function<int()>& run);
void register_budget(CLI::App& app, std::function<int()>& run);
void register_scene(CLI::App& app, std::function<int()>& run);

}  // namespace mastsim::cli
