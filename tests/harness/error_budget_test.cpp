// The error budget's bookkeeping: its profiles and folders, its refusals, and the report it
// assembles from complete profiles (each source's figure alone, without it, and the variance
// shares), checked against the same arithmetic done here.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "core/error.hpp"
#include "harness/error_budget.hpp"
#include "rover/error_profile.hpp"

namespace mastsim::harness {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

const char* const kFigures[] = {"table5_six_rms_px",  "table5_four_rms_px", "table6_first_clicked_rms_px",
                                "table6_first_exact_rms_px", "handoff_pn_max_px", "handoff_pn_bias_px",
                                "handoff_nh_max_px",  "handoff_nh_bias_px"};

TEST(ErrorBudget, ProfilesAndFolders) {
  const auto all = error_budget_profiles({});
  ASSERT_EQ(all.size(), 2 + 2 * rover::rocky8_sources().size());
  EXPECT_EQ(all[0], "default");
  EXPECT_EQ(all[1], "rocky8");
  EXPECT_EQ(all[2], "rocky8:only=transmission");
  EXPECT_EQ(all[3], "rocky8:without=transmission");
  for (const std::string& p : all) EXPECT_TRUE(rover::is_error_profile(p)) << p;
  EXPECT_EQ(error_budget_profiles({"sag"}), (std::vector<std::string>{"default", "rocky8", "rocky8:only=sag", "rocky8:without=sag"}));
  EXPECT_EQ(error_budget_folder("rocky8:without=mount-shift"), "rocky8-without-mount-shift");
}

TEST(ErrorBudget, RefusesUnknownOrRepeatedSourcesBeforeRunning) {
  const fs::path out = fs::temp_directory_path() / "mastsim_budget_refusal";
  fs::remove_all(out);
  for (const std::vector<std::string>& bad : {std::vector<std::string>{"gears"}, {"sag", "sag"}}) {
    ErrorBudgetRequest r;
    r.out = out;
    r.sources = bad;
    try {
      run_error_budget(r);
      ADD_FAILURE() << "accepted " << bad[0];
    } catch (const InputError& e) {
      EXPECT_EQ(e.source(), "--sources");
    }
  }
  // A scene that does not parse is refused before any profile's folder exists.
  const fs::path bad = fs::temp_directory_path() / "mastsim_budget_bad_scene.json";
  std::ofstream(bad) << "{";
  ErrorBudgetRequest r;
  r.out = out;
  r.scene = bad;
  EXPECT_THROW(run_error_budget(r), InputError);
  fs::remove(bad);
  EXPECT_FALSE(fs::exists(out));
}

// Complete profiles (their figures.json as a campaign writes it) give the report.
TEST(ErrorBudget, ReportFromCompleteProfiles) {
  const fs::path out = fs::temp_directory_path() / "mastsim_budget_report";
  fs::remove_all(out);
  const std::vector<std::string> sources = {"backlash", "mount-shift"};
  // Made-up figures: default 0.5, rocky8 1.3; backlash alone 0.9, without it 1.1; the mount
  // shift alone 1.0, without it 0.8 (each figure scaled by its index, to tell them apart).
  const std::map<std::string, double> value = {{"default", 0.5},
                                               {"rocky8", 1.3},
                                               {"rocky8:only=backlash", 0.9},
                                               {"rocky8:without=backlash", 1.1},
                                               {"rocky8:only=mount-shift", 1.0},
                                               {"rocky8:without=mount-shift", 0.8}};
  const auto profiles = error_budget_profiles(sources);
  ErrorBudgetRequest r;
  r.out = out;
  r.sources = sources;
  for (size_t i = 0; i < profiles.size(); ++i) {
    if (i == 3) {
      // Profiles missing: a shard that owns none of them (profile 1 of 6, done) runs nothing and
      // lists them.
      ErrorBudgetRequest s = r;
      s.shard = parse_shard("1/6");
      const json partial = run_error_budget(s);
      EXPECT_FALSE(partial.at("complete").get<bool>());
      EXPECT_EQ(partial.at("missing"), json::array({"rocky8:without=backlash", "rocky8:only=mount-shift", "rocky8:without=mount-shift"}));
    }
    json f = {{"profile", profiles[i]}};
    for (size_t k = 0; k < std::size(kFigures); ++k) f[kFigures[k]] = value.at(profiles[i]) * static_cast<double>(k + 1);
    fs::create_directories(out / error_budget_folder(profiles[i]));
    std::ofstream(out / error_budget_folder(profiles[i]) / "figures.json") << f.dump();
  }
  const json rep = run_error_budget(r);
  ASSERT_TRUE(rep.at("complete").get<bool>());
  for (size_t k = 0; k < std::size(kFigures); ++k) {
    const double s = static_cast<double>(k + 1);
    const json& fig = rep.at("figures").at(kFigures[k]);
    EXPECT_DOUBLE_EQ(fig.at("default_px").get<double>(), 0.5 * s);
    EXPECT_DOUBLE_EQ(fig.at("rocky8_px").get<double>(), 1.3 * s);
    const json& b = fig.at("by_source").at("backlash");
    EXPECT_DOUBLE_EQ(b.at("alone_px").get<double>(), 0.9 * s);
    EXPECT_NEAR(b.at("alone_minus_default_px").get<double>(), 0.4 * s, 1e-12);
    EXPECT_NEAR(b.at("rocky8_minus_without_px").get<double>(), 0.2 * s, 1e-12);
    const double var = (1.3 * 1.3 - 0.5 * 0.5) * s * s;
    EXPECT_NEAR(b.at("variance_share_alone").get<double>(), (0.81 - 0.25) * s * s / var, 1e-12);
    EXPECT_NEAR(fig.at("by_source").at("mount-shift").at("variance_share_removed").get<double>(), (1.69 - 0.64) * s * s / var, 1e-12);
    EXPECT_TRUE(fs::exists(out / ("budget_" + std::string(kFigures[k]) + ".png")));
  }
  EXPECT_TRUE(fs::exists(out / "summary.md"));
  fs::remove_all(out);
}

}  // namespace
}  // namespace mastsim::harness
