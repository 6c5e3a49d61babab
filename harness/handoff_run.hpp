#pragma once
// `mastsim handoff run` and `mastsim handoff experiment` (docs/handoff.md): the handoff methods
// run over a handoff dataset, one prediction CSV per method; the experiment generates the
// dataset, runs every method and scores them (harness/handoff_score.hpp) in one go.
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core/mat.hpp>

#include "harness/campaign.hpp"
#include "rover/rig.hpp"

namespace mastsim::harness {

// The methods, in report order. ncc-warped-oracle takes the renderer's depth in place of stereo:
// an oracle, for ablation only.
const std::vector<std::string>& handoff_methods();
// "geometric", "ncc-warped", "ncc-warped-oracle", "ncc", "ecc", or "all"; InputError naming
// --method otherwise.
std::vector<std::string> parse_handoff_methods(const std::string& spec);

// The documented perturbation of the next pair that gives the paper's geometric handoff errors
// (--perturb paper): the pair turned about its left camera's centre, as a reference-frame
// discrepancy between calibrations would. none or paper; InputError naming --perturb otherwise.
rover::Rig perturb_rig(const rover::Rig& rig, const std::string& next_pair, const std::string& perturb);
// Throws that InputError for a --perturb that is neither none nor paper.
void check_perturb(const std::string& perturb);

struct HandoffRunRequest {
  std::filesystem::path dataset;
  std::optional<std::filesystem::path> scene;  // the scene the dataset was made from (default: the embedded one)
  std::optional<std::filesystem::path> cal;    // calibrated rig; without it the scene's true rig (an oracle)
  std::vector<std::string> methods = {"geometric"};
  std::string perturb = "none";
  bool timing = true;  // false: time_us left empty, run.json's stereo_ms null (byte-identical runs)
  std::filesystem::path out;
  bool progress = false;
  // The error budget's hybrid rigs: the calibrated rig with the TRUE models of one pair (and,
  // for a masthead pair, the true mast) put back (docs/handoff.md, "Error budget").
  std::string true_part;  // "", "current" or "next"
  // Called after each timed method call: the benchmark times its peer there, interleaved with the
  // methods, so both see the machine in the same state (a shared machine's speed drifts by tens
  // of per cent over seconds).
  std::function<void()> after_call;
};

// Writes OUT/<method>.csv for every method and OUT/run.json (the rig used, stereo timings);
// returns run.json. Everything is checked before anything is written.
nlohmann::json run_handoff(const HandoffRunRequest& request);

// The peer anchor of the benchmarks: OpenCV matchTemplate (TM_CCOEFF_NORMED) of a template_px
// square in a window_px square, on one thread; µs per call over 400 calls (n, median, p95).
nlohmann::json matchtemplate_peer_us(int template_px, int window_px);

// The same peer one call at a time: time() runs one matchTemplate and returns its µs.
class MatchTemplatePeer {
 public:
  MatchTemplatePeer(int template_px, int window_px);
  double time();

 private:
  cv::Mat img_, tpl_, res_;
};

struct HandoffBenchRequest {
  std::optional<std::filesystem::path> dataset;  // default: a small generated one (removed after)
  std::string from = "pancam", to = "navcam";
  int repeats = 3;
};
// `mastsim bench handoff`: µs per call of each method on one core (median and p95 over the
// targets, each the minimum over the repeats), the stereo's ms per target, and OpenCV
// matchTemplate (31×31 in 71×71) measured in the same run.
nlohmann::json bench_handoff(const HandoffBenchRequest& request);

struct HandoffExperimentRequest {
  std::optional<std::filesystem::path> scene;
  std::string from = "pancam", to = "navcam";
  // Pancam→Navcam only: the Navcam re-pointed by the exact pointing solver (plan
  // handoff-pancam-navcam-repointed) rather than at the Pancam's joints.
  bool repoint = false;
  std::optional<std::filesystem::path> cal;
  int trials = 0;  // rock and terrain points per item (0: the plan's)
  uint64_t seed = 1;
  bool noise = true;
  std::string profile = "default";  // with noise: default or rocky8 (docs/errors.md)
  std::string clicks = "integer";
  std::string perturb = "none";
  int spp = 0;
  int threads = 0;
  bool timing = true;  // false: the predictions' time_us left empty (byte-identical runs)
  Shard shard;         // the dataset's items i with i mod n == k - 1
  std::filesystem::path out;
  bool progress = false;
};

// R/campaign.json, R/dataset/, R/predictions/<method>.csv, then R/report.json, R/summary.md and
// the PNGs. Sharded, only R/campaign.json and the shard's items of R/dataset/ (then
// {"shard", "items_written"} is returned): the rendering is what is split.
nlohmann::json run_handoff_experiment(const HandoffExperimentRequest& request);

// `handoff experiment merge R`: the dataset's merge (every item present, intact and of the
// dataset), then the methods and the score as an unsharded run (the same bytes with timing off).
// InputError when R holds no handoff experiment, or its scene or calibration changed since.
nlohmann::json merge_handoff_experiment(const std::filesystem::path& out);
// The request R/campaign.json records (what the merge runs); InputError as the merge's.
HandoffExperimentRequest handoff_experiment_request(const std::filesystem::path& out);

// The paper's handoff figures (section V) beside ours, as text.
std::string handoff_paper_text(const nlohmann::json& report, const std::string& from, const std::string& to);

}  // namespace mastsim::harness
