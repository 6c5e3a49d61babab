#pragma once
// The error budget of rocky8 (`mastsim budget`; docs/errors.md, "Error budget"): the paper's
// experiments run under the default profile, under rocky8, and under rocky8 with each of its
// sources alone (`rocky8:only=S`) and with all but it (`rocky8:without=S`), so each figure
// (Table V's residuals, Table VI's pointing, the handoffs' max and bias) is broken down by source.
//
// Each profile is one campaign of its own under OUT/<profile>/: the camera-cal and mast-cal
// datasets, `calibrate cameras`, the paper's-method mast calibration (six and four parameters),
// the pointing experiment and both handoff experiments, as the CLI runs them. A profile whose
// figures.json exists is complete and is not run again (a killed run resumes), and --shard K/N
// runs only profiles i with i mod N = K - 1; a run without --shard then finds them all done and
// writes OUT/report.json, OUT/summary.md and OUT/budget_<figure>.png.
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "harness/dataset.hpp"

namespace mastsim::harness {

struct ErrorBudgetRequest {
  std::optional<std::filesystem::path> scene;
  std::filesystem::path out;
  uint64_t seed = 1;
  std::vector<std::string> sources;  // rocky8's sources to break down (empty: all of them)
  Shard shard;
  int threads = 0;
  bool progress = false;
};

// The profiles a budget runs, in order: default, rocky8, then per source only= and without=.
std::vector<std::string> error_budget_profiles(const std::vector<std::string>& sources);

// A profile's folder name under OUT ("rocky8:only=sag" -> "rocky8-only-sag").
std::string error_budget_folder(const std::string& profile);

// Runs what is missing (of this shard) and, when every profile is complete, writes the report
// and returns it; otherwise returns {"complete": false, "missing": [...]}.
nlohmann::json run_error_budget(const ErrorBudgetRequest& request);

}  // namespace mastsim::harness
