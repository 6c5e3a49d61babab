#pragma once
// `mastsim approach` (docs/approach.md): the paper's 10 m approach (section II, Table I) by Monte
// Carlo. The rover drives towards a target on the terrain (its true pose follows the height
// field), believes a drifting pose estimate, points the mast with the exact pointing solver so
// the target stays on the active camera's image centre, tracks the target in the active stereo
// pair (tracking/), re-triangulates it at each step, hands it off Pancam→Navcam at 6 m and
// Navcam→Hazcam at 2 m (handoff/), and stops at 1 m, where the target's estimated position is
// what the arm would be sent to. Every step is scored against truth.
//
// Trials are independent (seed, trial): a campaign can be sharded by trial (--shard K/N, each
// shard writing R/trials/trial_NNNN.json) and merged (approach merge R) into the bytes a
// single run writes.
#include <filesystem>
#include <optional>
#include <string>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "harness/dataset.hpp"

namespace mastsim::harness {

struct ApproachRequest {
  std::optional<std::filesystem::path> scene;
  // A rock's name (each trial draws a point on its face seen from the start), or a scene
  // feature's id (scenes::scene_features, e.g. "target/point/12"); empty: the rock "target".
  std::string target;
  std::optional<Eigen::Vector3d> target_xyz;  // site frame, metres (instead of --target)
  int trials = 30;
  uint64_t seed = 1;
  std::optional<std::filesystem::path> cal;  // the rover's rig (calibrated); without it the true rig
  std::string noise = "default";             // off, default or rocky8 (docs/errors.md)
  // none, no-tracking, no-handoff, geometric-handoff; own-stereo: the tracked pair's own stereo
  // for the warped template's depth, not the finer pair's; or oracle-depth / oracle-surface: the
  // warped templates (tracker steps and handoffs) take the true scene's points in place of the
  // stereo's, per pixel or through the surface fit (docs/approach.md, "What limits it").
  std::string ablation = "none";
  int spp = 4;
  int threads = 0;
  double start_range_m = 10, final_range_m = 1;
  double pancam_navcam_m = 6, navcam_hazcam_m = 2;  // handoff ranges
  bool timing = true;  // false: time fields null (byte-identical output across runs)
  Shard shard;         // trials i with i mod n == k - 1
  std::filesystem::path out;
  bool progress = false;
};

// One of the ablations above; InputError naming --ablation otherwise.
void check_ablation(const std::string& ablation);

// Runs the request's trials into R/trials/ (a trial already there from the same campaign is
// kept: resume). Unsharded, it then writes R/report.json, R/summary.md and the PNGs and returns
// the report; sharded, it returns {"shard", "trials_written"}. Everything is checked (scene,
// target, calibration, folder) before anything is written.
nlohmann::json run_approach(const ApproachRequest& request);

// `approach merge R`: checks that every trial of R's campaign is present, intact and of that
// campaign, then writes the report as an unsharded run would. InputError otherwise.
nlohmann::json merge_approach(const std::filesystem::path& out);

// `mastsim bench approach`: one trial's wall time (rendering included) and the tracker's own ms
// per step (median, p95, max), rendering excluded.
nlohmann::json bench_approach(const ApproachRequest& request);

// The paper's Table I beside ours, as text.
std::string approach_table_text(const nlohmann::json& report);

}  // namespace mastsim::harness
