// `mastsim approach` end to end: the report's contract, the tracked approach against truth, shards
// and threads giving the same bytes, the oracle-depth ablation's floor, the no-tracking ablation
// against the navigation model's own prediction, and bad input refused with one line and nothing
// left behind.
#include <cmath>

#include <nlohmann/json.hpp>

#include "cli_util.hpp"

namespace clitest {
namespace {

using json = nlohmann::json;

class ApproachCli : public CliTest {
 protected:
  // A run that must succeed (its progress lines go to stderr).
  void succeed(const std::vector<std::string>& args) {
    const Result r = run(args);
    ASSERT_EQ(r.status, 0) << r.err;
  }
};

// A bad flag: exit 2, one line "mastsim: FLAG: ...".
void expect_flag_error(const Result& r, const std::string& flag) {
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_EQ(r.err.rfind("mastsim: " + flag + ": ", 0), 0u) << r.err;
}

json load(const fs::path& p) { return json::parse(read_text(p)); }

TEST_F(ApproachCli, TracksToOneMetreAndShardsMergeToTheSameBytes) {
  const fs::path a = dir_ / "a", b = dir_ / "b";
  succeed({"approach", "--trials", "2", "--timing", "off", "--threads", "1", "--out", a.string()});
  const json r = load(a / "report.json");
  for (const char* k : {"final_error_mean_m", "final_error_sigma_m", "final_error_3sigma_m", "steps", "steps_within_1px", "lost_flagged",
                        "lost_unflagged"})
    EXPECT_TRUE(r["summary"].contains(k)) << k;
  ASSERT_EQ(r["trials"].size(), 2u);
  for (const json& t : r["trials"]) {
    // Tracked to the end with both handoffs: the Hazcam pair sees the target at 1 m.
    EXPECT_EQ(t["final_camera"], "hazcam");
    EXPECT_EQ(t["handoffs"].size(), 2u);
    // The tracked approach must beat dead reckoning by far: its error is the Hazcam pair's stereo
    // at 1 m plus the tracker's drift on the rock (measured 0.8-1.6 cm), against 20 cm (3σ) of
    // navigation error. 5 cm: a track that followed anything else would fail it.
    EXPECT_LT(t["final_error_m"].get<double>(), 0.05);
    EXPECT_GT(t["steps"].size(), 15u);
    for (const json& s : t["steps"]) {
      for (const char* k : {"camera", "range_m", "pixel_error_px", "status"}) EXPECT_TRUE(s.contains(k)) << k;
      // No loss goes unflagged: a step not reported lost is within 10 px of the truth (the
      // drift on a rock stays below ~8 px; a lost-but-unflagged track would be tens of px away).
      if (s["status"] != "lost" && s["pixel_error_px"].is_number()) {
        EXPECT_LT(s["pixel_error_px"].get<double>(), 10.0);
      }
    }
  }
  EXPECT_TRUE(fs::exists(a / "trajectory.png") && fs::exists(a / "pixel_error.png") && fs::exists(a / "final_error.png") &&
              fs::exists(a / "thumbnails.png"));
  // Two shards (other thread count), then the merge: the same bytes.
  succeed({"approach", "--trials", "2", "--timing", "off", "--threads", "2", "--shard", "2/2", "--out", b.string()});
  EXPECT_FALSE(fs::exists(b / "report.json"));
  const Result missing = run({"approach", "merge", b.string()});
  expect_input_error(missing, b.string(), 0, "trials");
  succeed({"approach", "--trials", "2", "--timing", "off", "--threads", "2", "--shard", "1/2", "--out", b.string()});
  succeed({"approach", "merge", b.string()});
  for (const char* f : {"report.json", "summary.md", "campaign.json", "trials/trial_0000.json", "trials/trial_0001.json", "final_error.png",
                        "thumbnails.png"})
    EXPECT_EQ(read_text(a / f), read_text(b / f)) << f;
}

// The oracle ablation: the warped templates take the true scene's depth in place of the stereo's,
// which bounds what a better surface could win (docs/approach.md, "What limits it"). Measured on
// trial 0: every step within 0.09 px of the truth, final error 1.4 mm (the stereo's run: 0.4-1 px
// on the rock, 4 mm). Bounds: 0.5 px per step, 5 mm at the end.
TEST_F(ApproachCli, OracleDepthTracksTheRockPointToATenthOfAPixel) {
  const fs::path a = dir_ / "a";
  succeed({"approach", "--trials", "1", "--ablation", "oracle-depth", "--timing", "off", "--out", a.string()});
  const json r = load(a / "report.json");
  ASSERT_EQ(r["trials"].size(), 1u);
  const json& t = r["trials"][0];
  EXPECT_EQ(t["final_camera"], "hazcam");
  ASSERT_EQ(t["handoffs"].size(), 2u);
  for (const json& h : t["handoffs"]) EXPECT_EQ(h["method"], "ncc-warped-oracle-depth");
  for (const json& s : t["steps"]) {
    ASSERT_TRUE(s["pixel_error_px"].is_number());
    EXPECT_LT(s["pixel_error_px"].get<double>(), 0.5) << s.dump();
  }
  EXPECT_LT(t["final_error_m"].get<double>(), 0.005);
}

// Dead reckoning from the Pancam fix: the error is the navigation's random walks over the distance
// driven plus the fix's range error. The model's own prediction (docs/approach.md): per axis
// variance q_p·D plus the heading walk's cross-track q_h·D³/3 and its rotation of the target at
// the final range, and the start fix's disparity error (the right click, 1/√12 px). 100 trials
// estimate a 3σ to ±7 % (1σ); the bands are ±25 % (3.5σ).
TEST_F(ApproachCli, NoTrackingMatchesTheNavigationModel) {
  const fs::path a = dir_ / "nt";
  succeed({"approach", "--ablation", "no-tracking", "--trials", "100", "--timing", "off", "--out", a.string()});
  const json r = load(a / "report.json");
  const double qh = r["navigation"]["heading_q_rad2_per_m"].get<double>(), qp = r["navigation"]["position_q_m2_per_m"].get<double>();
  // The distance driven: 10 m to 1 m from the target.
  const double D = 9.0;
  double var = 2 * qp * D + qh * D * D * D / 3 + qh * D * 1.0 * 1.0;
  // The fix: range error R²/(f·B)·Δd with Δd the right click's 1/√12 px (Pancam: f = 16 mm / 4.69 µm, B = 0.30 m).
  const json& p = r["table_i"]["no_tracking"]["pancam"];
  const double R = p["mean_start_range_m"].get<double>(), f = 16e-3 / 4.69e-6;
  const double stereo = R * R / (f * 0.30) / std::sqrt(12.0);
  var += stereo * stereo;
  const double predicted_cm = 300 * std::sqrt(var);
  const double measured_cm = p["measured_no_tracking_3sigma_cm"].get<double>();
  EXPECT_NEAR(measured_cm / predicted_cm, 1.0, 0.25) << "measured " << measured_cm << " cm, predicted " << predicted_cm;
  // And the paper's 22.2 cm is the same figure from its own assumptions: within 25 %.
  EXPECT_NEAR(measured_cm / 22.2, 1.0, 0.25) << measured_cm;
}

// Under rocky8 every click draws the person's aim: a shard that runs other trials first must draw
// the same aims for its own (the click streams are per trial). No-tracking keeps it quick.
TEST_F(ApproachCli, Rocky8ShardsMergeToTheSameBytes) {
  const fs::path a = dir_ / "r8", b = dir_ / "r8s";
  const std::vector<std::string> base = {"approach", "--ablation", "no-tracking", "--noise", "rocky8", "--trials", "4", "--timing", "off"};
  auto with = [&](std::vector<std::string> extra) {
    std::vector<std::string> v = base;
    v.insert(v.end(), extra.begin(), extra.end());
    return v;
  };
  succeed(with({"--out", a.string()}));
  succeed(with({"--shard", "2/3", "--out", b.string()}));
  succeed(with({"--shard", "1/3", "--out", b.string()}));
  succeed(with({"--shard", "3/3", "--out", b.string()}));
  succeed({"approach", "merge", b.string()});
  EXPECT_EQ(read_text(a / "report.json"), read_text(b / "report.json"));
}

TEST_F(ApproachCli, BadInputIsOneLineAndLeavesNothing) {
  const fs::path a = dir_ / "bad";
  expect_input_error(run({"approach", "--target", "no_such_rock", "--trials", "1", "--out", a.string()}), "--target", 0, "target");
  EXPECT_FALSE(fs::exists(a));
  expect_flag_error(run({"approach", "--ablation", "sometimes", "--out", a.string()}), "--ablation");
  expect_flag_error(run({"approach", "--trials", "0", "--out", a.string()}), "--trials");
  expect_input_error(run({"approach", "--shard", "3/2", "--out", a.string()}), "--shard", 0, "3/2");
  expect_input_error(run({"approach", "merge", (dir_ / "nothing").string()}), (dir_ / "nothing" / "campaign.json").string(), 0, "campaign");
  EXPECT_FALSE(fs::exists(a));
  // A target the start camera cannot be pointed at (straight above the mast).
  expect_input_error(run({"approach", "--target-xyz", "10", "0", "-50", "--trials", "1", "--out", a.string()}), "--target-xyz", 0, "target");
  EXPECT_FALSE(fs::exists(a));
}

}  // namespace
}  // namespace clitest
