// harness/handoff_score: the camera-handoff scorer's figures against the test's own arithmetic
// on small synthetic datasets, its failure accounting, bad input (nothing written), and the
// same bytes on every run.
//
// Tolerances: counts, shares of counts and values copied from the input are compared exactly
// (the same integer arithmetic, the same IEEE division); statistics computed from sums,
// interpolation or square roots are compared to 1e-12 px (a few ulp of values below 10 px, far
// below anything that matters and far above the rounding of sums over ten values).
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "core/error.hpp"
#include "harness/handoff_score.hpp"
#include "io/image_io.hpp"

namespace mastsim::harness {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

constexpr double kTolPx = 1e-12;

std::string g17(double x) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", x);
  return buf;
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

void spit(const fs::path& p, const std::string& s) {
  fs::create_directories(p.parent_path());
  std::ofstream(p, std::ios::binary) << s;
}

// `text` with field `col` (0-based) of line `line` (1-based) replaced by `value`.
std::string with_field(const std::string& text, int line, size_t col, const std::string& value) {
  std::istringstream in(text);
  std::string out;
  int n = 0;
  for (std::string l; std::getline(in, l);) {
    if (++n == line) {
      std::vector<std::string> f;
      std::string cur;
      std::istringstream ls(l);
      while (std::getline(ls, cur, ',')) f.push_back(cur);
      if (!l.empty() && l.back() == ',') f.emplace_back();
      f.at(col) = value;
      l.clear();
      for (size_t i = 0; i < f.size(); ++i) l += (i ? "," : "") + f[i];
    }
    out += l + "\n";
  }
  return out;
}

// Linear-interpolation quantile of sorted values, written out here from its definition.
double hand_quantile(std::vector<double> v, double p) {
  std::sort(v.begin(), v.end());
  const double h = (static_cast<double>(v.size()) - 1) * p;
  const double lo = std::floor(h);
  const size_t i = static_cast<size_t>(lo);
  return i + 1 < v.size() ? v[i] + (h - lo) * (v[i + 1] - v[i]) : v[i];
}

// The synthetic dataset:
//  - targets 0..9: p01/brick/tape/0..4 (kind tape) and p01/rock/5..9 (kind rock), each in
//    navcam_left and navcam_right, visible; target i: u = 100.25 + 10 i, v = 200.5 + 5 i
//    (navcam_right: u - 30), range_m = i + 1, texture = 10 i, edge_px 3 (i < 5) or 1000,
//    view_change_deg = 2 i;
//  - target 10 (p01/rock/10): in both navcams, not visible (u, v empty);
//  - targets 11..13 (p02/terrain/...): in hazcam_left and hazcam_right, visible.
std::string target_id(int i) {
  if (i < 5) return "p01/brick/tape/" + std::to_string(i);
  if (i <= 10) return "p01/rock/" + std::to_string(i);
  return "p02/terrain/" + std::to_string(i);
}

class HandoffScore : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string tmpl = (fs::temp_directory_path() / "mastsim_handoff_score_XXXXXX").string();
    ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
    dir_ = tmpl;
    ds_ = dir_ / "dataset";
    write_dataset();
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }

  static double true_u(int i, const std::string& cam) {
    return 100.25 + 10 * i - (cam == "navcam_right" ? 30 : 0) + (cam.rfind("hazcam", 0) == 0 ? 5 : 0);
  }
  static double true_v(int i) { return 200.5 + 5 * i; }

  void write_dataset() {
    std::string targets = "target,kind,left_u,left_v,right_u,right_v,extra_note\n";
    for (int i = 0; i < 14; ++i) {
      const std::string kind = i < 5 ? "tape" : i <= 10 ? "rock" : "terrain";
      targets += target_id(i) + "," + kind + "," + g17(300 + i) + "," + g17(400 - i) + "," + (i == 3 ? "," : g17(280 + i) + "," + g17(400 - i));
      targets += i == 0 ? ",first\n" : "\n";  // the extra column, given on one row only
    }
    spit(ds_ / "targets.csv", targets);
    std::string truth = "target,camera,u,v,x,y,z,range_m,texture,edge_px,view_change_deg,visible\n";
    for (int i = 0; i < 14; ++i) {
      const std::vector<std::string> cams =
          i <= 10 ? std::vector<std::string>{"navcam_left", "navcam_right"} : std::vector<std::string>{"hazcam_left", "hazcam_right"};
      for (const std::string& cam : cams) {
        const bool visible = i != 10;
        truth += target_id(i) + "," + cam + "," + (visible ? g17(true_u(i, cam)) + "," + g17(true_v(i)) : std::string(",")) + "," +
                 g17(6 + 0.1 * i) + "," + g17(0.5) + "," + g17(0.3) + "," + g17(i + 1) + "," + g17(10 * i) + "," +
                 g17(i < 5 ? 3 : 1000) + "," + g17(2 * i) + "," + (visible ? "1" : "0") + "\n";
      }
    }
    spit(ds_ / "truth" / "targets.csv", truth);
  }

  // alpha: navcam_left errors dx = 0.1 k (k = i + 1), dy = 0; navcam_right a mixture of
  // failures (see FailureAccounting); no hazcam rows at all.
  static std::vector<std::pair<double, double>> right_errors() {
    return {{3, 4}, {6, 0}, {0, 0}, {0, 0}, {0, 0}, {0.5, 0}, {0, -0.75}, {-1.5, 2}, {0.25, 0.25}, {-3, 0}};
  }
  fs::path write_alpha() {
    std::string s = "target,camera,u,v,status,score,time_us\n";
    for (int i = 0; i < 10; ++i) {
      const double u = true_u(i, "navcam_left") + 0.1 * (i + 1), v = true_v(i);
      s += target_id(i) + ",navcam_left," + g17(u) + "," + g17(v) + ",ok," + g17(0.9) + "," + g17(100 + i) + "\n";
    }
    const auto e = right_errors();
    for (int i = 0; i < 10; ++i) {
      const std::string id = target_id(i);
      const double u = true_u(i, "navcam_right") + e[i].first, v = true_v(i) + e[i].second;
      if (i == 2) {
        s += id + ",navcam_right,,,low_score,0.2,\n";
      } else if (i == 3) {
        s += id + ",navcam_right," + g17(u + 1) + "," + g17(v) + ",occlusion,,\n";  // u, v given, status not ok
      } else if (i == 4) {
        continue;  // missing
      } else {
        s += id + ",navcam_right," + g17(u) + "," + g17(v) + ",ok,,\n";
      }
    }
    s += target_id(10) + ",navcam_right," + g17(0) + "," + g17(0) + ",ok,,\n";  // ok on a row not visible
    const fs::path p = dir_ / "alpha.csv";
    spit(p, s);
    return p;
  }
  // beta: exact everywhere it answers; an extra column in the header and on some rows.
  fs::path write_beta() {
    std::string s = "target,camera,u,v,status,score,time_us,comment\n";
    for (int i = 0; i < 14; ++i) {
      if (i == 10) continue;
      for (const std::string& cam : i <= 10 ? std::vector<std::string>{"navcam_left", "navcam_right"}
                                            : std::vector<std::string>{"hazcam_left", "hazcam_right"}) {
        s += target_id(i) + "," + cam + "," + g17(true_u(i, cam)) + "," + g17(true_v(i)) + ",ok,1,5" + (i % 2 ? ",x\n" : "\n");
      }
    }
    const fs::path p = dir_ / "beta.csv";
    spit(p, s);
    return p;
  }

  fs::path dir_, ds_;
};

std::vector<double> errors_left() {
  std::vector<double> e;
  for (int i = 0; i < 10; ++i) {
    // The test's own arithmetic on the values it wrote (printed with 17 digits: exact).
    const double u_true = 100.25 + 10 * i, u = u_true + 0.1 * (i + 1);
    e.push_back(std::abs(u - u_true));
  }
  return e;
}

TEST_F(HandoffScore, FiguresMatchAHandComputation) {
  const json r = score_handoff(ds_, {write_alpha(), write_beta()}, dir_ / "out");
  const json& a = r["methods"]["alpha"]["navcam_left"];
  EXPECT_EQ(a["n"], 10);
  EXPECT_EQ(a["n_ok"], 10);
  EXPECT_EQ(a["n_scored"], 10);
  EXPECT_EQ(a["n_failures"], 0);
  EXPECT_EQ(a["failure_rate"], 0.0);
  EXPECT_TRUE(a["flagged_share"].is_null());  // no failures
  // Errors 0.1 ... 1.0 px: median (0.5 + 0.6) / 2, p95 at 0.95·9 = 8.55 -> 0.9 + 0.55·0.1, max 1.
  EXPECT_NEAR(a["median_px"].get<double>(), 0.55, kTolPx);
  EXPECT_NEAR(a["p95_px"].get<double>(), 0.955, kTolPx);
  EXPECT_NEAR(a["max_px"].get<double>(), 1.0, kTolPx);
  // bias (mean 0.55, 0); sigma: population std of 0.1·(1..10) = 0.1·sqrt(8.25); rms sqrt(0.01·38.5).
  EXPECT_NEAR(a["bias_px"][0].get<double>(), 0.55, kTolPx);
  EXPECT_NEAR(a["bias_px"][1].get<double>(), 0.0, kTolPx);
  EXPECT_NEAR(a["sigma_px"][0].get<double>(), 0.1 * std::sqrt(8.25), kTolPx);
  EXPECT_NEAR(a["sigma_px"][1].get<double>(), 0.0, kTolPx);
  EXPECT_NEAR(a["rms_px"].get<double>(), std::sqrt(0.385), kTolPx);

  // Precision: 101 values, share of the 10 rows within k/10 px, counted here from the test's
  // own errors (exact: the same subtractions of the same doubles, and count/10).
  const std::vector<double> e = errors_left();
  ASSERT_EQ(a["precision"].size(), 101u);
  for (int k = 0; k <= 100; ++k) {
    const double t = k / 10.0;
    const double expect = static_cast<double>(std::count_if(e.begin(), e.end(), [&](double x) { return x <= t; })) / 10;
    EXPECT_EQ(a["precision"][k].get<double>(), expect) << "t = " << t;
  }
  // By hand where the errors are exact in binary: 0.5 (target 4) and 1.0 (target 9).
  EXPECT_EQ(a["precision"][0], 0.0);
  EXPECT_EQ(a["precision"][5], 0.5);
  EXPECT_EQ(a["precision"][10], 1.0);
  EXPECT_EQ(a["precision_at"]["1"], 1.0);
  EXPECT_EQ(a["precision_at"]["2.5"], 1.0);
  EXPECT_EQ(a["precision_at"]["4"], 1.0);

  // Pixel locking: v = 200.5 + 5 i exactly -> every v in bin 10 of 20; u's bins from the
  // fractional parts computed here.
  std::vector<int> hu(20, 0), hv(20, 0);
  hv[10] = 10;
  for (int i = 0; i < 10; ++i) {
    const double u = 100.25 + 10 * i + 0.1 * (i + 1);
    ++hu[static_cast<size_t>(std::floor((u - std::floor(u)) * 20))];
  }
  EXPECT_EQ(a["frac_hist"]["u"], json(hu));
  EXPECT_EQ(a["frac_hist"]["v"], json(hv));

  // time_us 100..109: median 104.5, p95 108.55.
  EXPECT_EQ(a["time_us"]["n"], 10);
  EXPECT_NEAR(a["time_us"]["median"].get<double>(), 104.5, kTolPx * 1000);
  EXPECT_NEAR(a["time_us"]["p95"].get<double>(), 108.55, kTolPx * 1000);

  // beta is exact: error 0 everywhere it answers, so precision at 0 px is already 1.
  const json& b = r["methods"]["beta"]["navcam_left"];
  EXPECT_EQ(b["median_px"], 0.0);
  EXPECT_EQ(b["max_px"], 0.0);
  EXPECT_EQ(b["precision"][0], 1.0);
  EXPECT_EQ(b["precision_at"]["1"], 1.0);
  EXPECT_EQ(r["methods"]["beta"]["hazcam_right"]["n"], 3);
  EXPECT_EQ(r["methods"]["beta"]["hazcam_right"]["failure_rate"], 0.0);
}

// The paper's handoff error: predictions against a person's click in the next camera
// (truth/person_clicks.csv), over the tapes that have one; no failure threshold.
TEST_F(HandoffScore, AgainstAPersonsClicks) {
  // Without the file the figure is absent.
  EXPECT_FALSE(score_handoff(ds_, {write_alpha()}, dir_ / "out0")["methods"]["alpha"]["navcam_left"].contains("against_person_clicks"));
  // Clicks on tapes 0..4 in both navcams, off the truth by whole and half pixels.
  const std::vector<std::pair<double, double>> off = {{1, 0}, {-1, 1}, {0.5, -2}, {0, 0}, {2, 1}};
  std::string clicks = "target,camera,u,v\n";
  for (int i = 0; i < 5; ++i)
    for (const std::string cam : {"navcam_left", "navcam_right"})
      clicks += target_id(i) + "," + cam + "," + g17(true_u(i, cam) + off[i].first) + "," + g17(true_v(i) + off[i].second) + "\n";
  spit(ds_ / "truth" / "person_clicks.csv", clicks);
  const json r = score_handoff(ds_, {write_alpha()}, dir_ / "out");
  // The test's own errors: alpha's left prediction is the truth + (0.1 (i + 1), 0); its right
  // answers ok on tapes 0 and 1 only, with errors (3, 4) and (6, 0) from the truth.
  const auto expect = [](const json& j, const std::vector<std::pair<double, double>>& e, size_t n) {
    EXPECT_EQ(j["n"], n);
    EXPECT_EQ(j["n_scored"], e.size());
    std::vector<double> norms;
    double bx = 0, by = 0, s2 = 0;
    for (const auto& [x, y] : e) {
      norms.push_back(std::hypot(x, y));
      bx += x / static_cast<double>(e.size());
      by += y / static_cast<double>(e.size());
      s2 += x * x + y * y;
    }
    double vx = 0, vy = 0;
    for (const auto& [x, y] : e) {
      vx += (x - bx) * (x - bx) / static_cast<double>(e.size());
      vy += (y - by) * (y - by) / static_cast<double>(e.size());
    }
    EXPECT_EQ(j["n_beyond_failure_px"], static_cast<size_t>(std::count_if(norms.begin(), norms.end(), [](double x) { return x > 5; })));
    EXPECT_NEAR(j["median_px"].get<double>(), hand_quantile(norms, 0.5), kTolPx);
    EXPECT_NEAR(j["p95_px"].get<double>(), hand_quantile(norms, 0.95), kTolPx);
    EXPECT_NEAR(j["max_px"].get<double>(), *std::max_element(norms.begin(), norms.end()), kTolPx);
    EXPECT_NEAR(j["rms_px"].get<double>(), std::sqrt(s2 / static_cast<double>(e.size())), kTolPx);
    EXPECT_NEAR(j["bias_px"][0].get<double>(), bx, kTolPx);
    EXPECT_NEAR(j["bias_px"][1].get<double>(), by, kTolPx);
    EXPECT_NEAR(j["sigma_px"][0].get<double>(), std::sqrt(vx), kTolPx);
    EXPECT_NEAR(j["sigma_px"][1].get<double>(), std::sqrt(vy), kTolPx);
  };
  std::vector<std::pair<double, double>> left;
  for (int i = 0; i < 5; ++i) left.emplace_back(0.1 * (i + 1) - off[i].first, -off[i].second);
  expect(r["methods"]["alpha"]["navcam_left"]["against_person_clicks"], left, 5);
  // Tape 1's right error is 6 px from the truth and 7.07 from the click: counted, and beyond.
  expect(r["methods"]["alpha"]["navcam_right"]["against_person_clicks"], {{3 - 1, 4 - 0}, {6 + 1, 0 - 1}}, 5);
  EXPECT_EQ(r["methods"]["alpha"]["navcam_right"]["against_person_clicks"]["n_beyond_failure_px"], 1);
  // A camera without clicks: nothing to score.
  EXPECT_EQ(r["methods"]["alpha"]["hazcam_left"]["against_person_clicks"]["n"], 0);
  EXPECT_TRUE(r["methods"]["alpha"]["hazcam_left"]["against_person_clicks"]["max_px"].is_null());
}

TEST_F(HandoffScore, FailureAccounting) {
  const json r = score_handoff(ds_, {write_alpha()}, dir_ / "out");
  const json& a = r["methods"]["alpha"]["navcam_right"];
  // Target 0: error (3, 4), norm exactly 5 = the threshold: not a failure. Target 1: ok at
  // 6 px: an unflagged failure. 2: low_score, 3: occlusion (flagged), 4: no row (missing,
  // flagged too: not ok). 5..9: ok within the threshold. Target 10: not visible, said ok.
  EXPECT_EQ(r["failure_threshold_px"], 5.0);
  EXPECT_EQ(a["n"], 10);
  EXPECT_EQ(a["n_ok"], 7);
  EXPECT_EQ(a["n_scored"], 6);
  EXPECT_EQ(a["n_failures"], 4);
  EXPECT_EQ(a["n_missing"], 1);
  EXPECT_EQ(a["unflagged_failures"], 1);
  EXPECT_EQ(a["failure_rate"], 4.0 / 10);
  EXPECT_EQ(a["flagged_share"], 3.0 / 4);
  EXPECT_EQ(a["failures_by_status"], json({{"ok", 1}, {"low_score", 1}, {"occlusion", 1}, {"missing", 1}}));
  EXPECT_EQ(a["n_not_visible"], 1);
  EXPECT_EQ(a["ok_on_not_visible"], 1);

  // Scored errors: targets 0 and 5..9.
  const auto e = right_errors();
  std::vector<double> norms;
  double sx = 0, sy = 0;
  for (int i : {0, 5, 6, 7, 8, 9}) {
    norms.push_back(std::hypot(e[i].first, e[i].second));
    sx += e[i].first;
    sy += e[i].second;
  }
  // Norms 5, 0.5, 0.75, 2.5, 0.3536, 3: median (0.75 + 2.5) / 2, p95 at 4.75 -> 3 + 0.75·2.
  EXPECT_NEAR(a["median_px"].get<double>(), 1.625, kTolPx);
  EXPECT_NEAR(a["p95_px"].get<double>(), 4.5, kTolPx);
  EXPECT_NEAR(a["median_px"].get<double>(), hand_quantile(norms, 0.5), kTolPx);
  EXPECT_NEAR(a["p95_px"].get<double>(), hand_quantile(norms, 0.95), kTolPx);
  EXPECT_EQ(a["max_px"], 5.0);
  EXPECT_NEAR(a["bias_px"][0].get<double>(), sx / 6, kTolPx);
  EXPECT_NEAR(a["bias_px"][1].get<double>(), sy / 6, kTolPx);
  EXPECT_NEAR(a["bias_px"][0].get<double>(), -0.125, kTolPx);
  // rms² = |bias|² + |sigma|² (sigma is the population std about the bias).
  const double rms = a["rms_px"].get<double>();
  const double b2 = std::pow(a["bias_px"][0].get<double>(), 2) + std::pow(a["bias_px"][1].get<double>(), 2);
  const double s2 = std::pow(a["sigma_px"][0].get<double>(), 2) + std::pow(a["sigma_px"][1].get<double>(), 2);
  EXPECT_NEAR(rms * rms, b2 + s2, kTolPx);
  double m2 = 0;
  for (double x : norms) m2 += x * x;
  EXPECT_NEAR(rms, std::sqrt(m2 / 6), kTolPx);

  // Precision: ok and within t over the 10 visible rows. Norms within 1: 0.5, 0.75, 0.354;
  // within 2.5 also 2.5 itself (inclusive); within 4 also 3; at 10 px the ok failure (6) too.
  EXPECT_EQ(a["precision_at"]["1"], 3.0 / 10);
  EXPECT_EQ(a["precision_at"]["2.5"], 4.0 / 10);
  EXPECT_EQ(a["precision_at"]["4"], 5.0 / 10);
  EXPECT_EQ(a["precision"][25], a["precision_at"]["2.5"]);
  EXPECT_EQ(a["precision"][50], 6.0 / 10);
  EXPECT_EQ(a["precision"][100], 7.0 / 10);

  // No hazcam rows at all: every visible row is a missing failure; no error statistics.
  const json& h = r["methods"]["alpha"]["hazcam_left"];
  EXPECT_EQ(h["n"], 3);
  EXPECT_EQ(h["n_failures"], 3);
  EXPECT_EQ(h["n_missing"], 3);
  EXPECT_EQ(h["failure_rate"], 1.0);
  EXPECT_EQ(h["flagged_share"], 1.0);
  for (const char* k : {"median_px", "p95_px", "max_px", "rms_px", "bias_px", "sigma_px"}) EXPECT_TRUE(h[k].is_null()) << k;
  EXPECT_EQ(h["precision"], json(std::vector<double>(101, 0.0)));
  EXPECT_EQ(h["time_us"]["n"], 0);
  EXPECT_TRUE(h["time_us"]["median"].is_null());
}

// The breakdown bins: quartile edges of the camera's visible truth rows, the same for every
// method; ties merged.
TEST_F(HandoffScore, AttributeBins) {
  const json r = score_handoff(ds_, {write_alpha()}, dir_ / "out");
  const json& bins = r["attribute_bins"]["navcam_left"];
  // range_m 1..10: quartiles at 0, 2.25, 4.5, 6.75, 9 -> 1, 3.25, 5.5, 7.75, 10.
  EXPECT_EQ(bins["range_m"], json({1.0, 3.25, 5.5, 7.75, 10.0}));
  // edge_px: five 3s and five 1000s -> 3, 3, 501.5, 1000, 1000 -> merged 3, 501.5, 1000.
  EXPECT_EQ(bins["edge_px"], json({3.0, 501.5, 1000.0}));
  EXPECT_EQ(bins["kind"], json({"rock", "tape"}));
  EXPECT_EQ(bins["item"], json({"p01"}));
  EXPECT_EQ(r["attribute_bins"]["hazcam_left"]["item"], json({"p02"}));

  const json& by = r["methods"]["alpha"]["navcam_left"]["by"];
  // range bins [1, 3.25) {1, 2, 3}, [3.25, 5.5) {4, 5}, [5.5, 7.75) {6, 7}, [7.75, 10] {8, 9, 10}:
  // errors 0.1 × range, so medians 0.2, 0.45, 0.65, 0.9.
  ASSERT_EQ(by["range_m"].size(), 4u);
  const int n_expect[] = {3, 2, 2, 3};
  const double med_expect[] = {0.2, 0.45, 0.65, 0.9};
  for (size_t i = 0; i < 4; ++i) {
    EXPECT_EQ(by["range_m"][i]["n"], n_expect[i]) << i;
    EXPECT_NEAR(by["range_m"][i]["median_px"].get<double>(), med_expect[i], kTolPx) << i;
    EXPECT_EQ(by["range_m"][i]["lo"], bins["range_m"][i]);
    EXPECT_EQ(by["range_m"][i]["hi"], bins["range_m"][i + 1]);
  }
  // kind: rock (targets 5..9: 0.6..1.0) and tape (0..4: 0.1..0.5).
  ASSERT_EQ(by["kind"].size(), 2u);
  EXPECT_EQ(by["kind"][0]["kind"], "rock");
  EXPECT_NEAR(by["kind"][0]["median_px"].get<double>(), 0.8, kTolPx);
  EXPECT_NEAR(by["kind"][1]["median_px"].get<double>(), 0.3, kTolPx);
  EXPECT_NEAR(by["kind"][1]["p95_px"].get<double>(), hand_quantile({0.1, 0.2, 0.3, 0.4, 0.5}, 0.95), kTolPx);
  // edge_px: the near-edge half (0..4) and the far half.
  ASSERT_EQ(by["edge_px"].size(), 2u);
  EXPECT_EQ(by["edge_px"][0]["n"], 5);
  EXPECT_EQ(by["edge_px"][1]["n"], 5);
  // Failures per bin (navcam_right): target 1 (range 2) and 2, 3, 4 (ranges 3, 4, 5).
  const json& rb = r["methods"]["alpha"]["navcam_right"]["by"]["range_m"];
  EXPECT_EQ(rb[0]["n_failures"], 2);
  EXPECT_EQ(rb[0]["failure_rate"], 2.0 / 3);
  EXPECT_EQ(rb[1]["n_failures"], 2);
  EXPECT_EQ(rb[2]["n_failures"], 0);
}

TEST_F(HandoffScore, WritesTheOutputsAndTheContract) {
  const fs::path out = dir_ / "out";
  const json r = score_handoff(ds_, {write_beta(), write_alpha()}, out);
  EXPECT_EQ(r["methods_order"], json({"beta", "alpha"}));  // as given
  EXPECT_EQ(r["cameras"], json({"hazcam_left", "hazcam_right", "navcam_left", "navcam_right"}));
  EXPECT_EQ(r["n_targets"], 14);
  EXPECT_EQ(r["truth"]["navcam_left"]["n_visible"], 10);
  EXPECT_EQ(r["truth"]["navcam_left"]["n_not_visible"], 1);
  EXPECT_EQ(r["software"].get<std::string>().rfind("mastsim ", 0), 0u);
  EXPECT_TRUE(r["pixel_convention"].is_string());
  EXPECT_TRUE(r["dataset"].is_string());
  for (const char* key : {"median_px", "p95_px", "max_px", "bias_px", "sigma_px", "failure_rate", "flagged_share", "n", "n_ok",
                          "n_failures", "unflagged_failures", "rms_px", "precision", "precision_at", "frac_hist", "by",
                          "n_not_visible", "ok_on_not_visible"}) {
    EXPECT_TRUE(r["methods"]["alpha"]["navcam_right"].contains(key)) << key;
  }
  for (const char* attr : {"kind", "texture", "edge_px", "view_change_deg", "range_m"})
    EXPECT_TRUE(r["methods"]["alpha"]["navcam_right"]["by"].contains(attr)) << attr;

  // report.json is the returned report; no number in it is NaN or infinite.
  const json back = json::parse(slurp(out / "report.json"));
  EXPECT_EQ(back, r);
  std::function<void(const json&)> all_finite = [&](const json& j) {
    if (j.is_number_float()) {
      EXPECT_TRUE(std::isfinite(j.get<double>()));
    }
    if (j.is_structured()) {
      for (const auto& x : j) all_finite(x);
    }
  };
  all_finite(back);

  std::vector<std::string> names;
  for (const auto& f : fs::directory_iterator(out)) names.push_back(f.path().filename().string());
  std::sort(names.begin(), names.end());
  std::vector<std::string> expect = {"report.json", "summary.md", "errors_alpha.png", "errors_beta.png"};
  for (const char* cam : {"hazcam_left", "hazcam_right", "navcam_left", "navcam_right"}) {
    expect.push_back(std::string("precision_") + cam + ".png");
    for (const char* m : {"alpha", "beta"}) expect.push_back(std::string("scatter_") + m + "_" + cam + ".png");
  }
  std::sort(expect.begin(), expect.end());
  EXPECT_EQ(names, expect);
  // The error plot: two pairs, each left and right side by side (640 × 320 panels).
  const io::ImageU16 err = io::read_image_u16(out / "errors_alpha.png", 1);
  EXPECT_EQ(err.width, 1280);
  EXPECT_EQ(err.height, 640);

  const std::string md = slurp(out / "summary.md");
  EXPECT_NE(md.find("## navcam_left"), std::string::npos);
  EXPECT_NE(md.find("| method | n | median (px) | p95 (px) | max (px) | bias dx, dy (px) | sigma dx, dy (px) | failure rate | "
                    "flagged share | P@1 px | P@2.5 px | P@4 px |"),
            std::string::npos);
  EXPECT_NE(md.find("| alpha | 10 | 0.550 | 0.955 | 1.000 | 0.550, 0.000 |"), std::string::npos) << md;
  EXPECT_NE(md.find("| alpha | 10 | 1.625 | 4.500 | 5.000 | -0.125, 0.917 |"), std::string::npos);
  EXPECT_NE(md.find("40.0 % | 75.0 % | 30.0 % | 40.0 % | 50.0 % |"), std::string::npos);
}

TEST_F(HandoffScore, SameBytesEveryRun) {
  const std::vector<fs::path> files = {write_alpha(), write_beta()};
  score_handoff(ds_, files, dir_ / "one");
  score_handoff(ds_, files, dir_ / "two");
  std::vector<std::string> names;
  for (const auto& f : fs::directory_iterator(dir_ / "one")) names.push_back(f.path().filename().string());
  std::sort(names.begin(), names.end());
  ASSERT_GT(names.size(), 10u);
  for (const std::string& n : names) EXPECT_EQ(slurp(dir_ / "one" / n), slurp(dir_ / "two" / n)) << n;
}

// A camera whose rows are all not visible, and no methods at all: nulls where nothing can be
// said, empty bins, and the outputs still written.
TEST_F(HandoffScore, NothingVisibleAndNoMethods) {
  std::string truth = slurp(ds_ / "truth" / "targets.csv");
  for (int i = 11; i < 14; ++i) truth += target_id(i) + ",pancam_left,,,6,0.5,0.3,8,10,1000,0,0\n";
  spit(ds_ / "truth" / "targets.csv", truth);
  const fs::path p = dir_ / "gamma.csv";
  spit(p, "target,camera,u,v,status,score,time_us\n" + target_id(11) + ",pancam_left,1,2,ok,,\n" + target_id(12) +
              ",pancam_left,,,occlusion,,\n");
  const json r = score_handoff(ds_, {p}, dir_ / "out");
  const json& g = r["methods"]["gamma"]["pancam_left"];
  EXPECT_EQ(g["n"], 0);
  EXPECT_EQ(g["n_not_visible"], 3);
  EXPECT_EQ(g["ok_on_not_visible"], 1);
  EXPECT_EQ(g["n_failures"], 0);
  for (const char* k : {"failure_rate", "flagged_share", "median_px", "p95_px", "max_px", "rms_px", "bias_px", "sigma_px"})
    EXPECT_TRUE(g[k].is_null()) << k;
  ASSERT_EQ(g["precision"].size(), 101u);
  for (const auto& v : g["precision"]) EXPECT_TRUE(v.is_null());
  EXPECT_TRUE(g["precision_at"]["1"].is_null());
  EXPECT_EQ(g["by"]["range_m"], json::array());
  EXPECT_EQ(r["attribute_bins"]["pancam_left"]["range_m"], json::array());
  EXPECT_TRUE(fs::exists(dir_ / "out" / "precision_pancam_left.png"));
  EXPECT_TRUE(fs::exists(dir_ / "out" / "scatter_gamma_pancam_left.png"));

  const json none = score_handoff(ds_, {}, dir_ / "none");
  EXPECT_EQ(none["methods"], json::object());
  EXPECT_EQ(none["methods_order"], json::array());
  EXPECT_TRUE(fs::exists(dir_ / "none" / "report.json"));
  EXPECT_TRUE(fs::exists(dir_ / "none" / "summary.md"));
}

// Bad input: InputError naming file, line and field; nothing is written.
class HandoffScoreBadInput : public HandoffScore {
 protected:
  void expect_error(const std::vector<fs::path>& files, const fs::path& file, int line, const std::string& field) {
    const fs::path out = dir_ / "out_bad";
    try {
      score_handoff(ds_, files, out);
      ADD_FAILURE() << "no error for " << file;
    } catch (const InputError& e) {
      EXPECT_EQ(e.source(), file.string()) << e.what();
      EXPECT_EQ(e.line(), line) << e.what();
      EXPECT_EQ(e.field(), field) << e.what();
      const std::string where = file.string() + (line > 0 ? ":" + std::to_string(line) : "") + ": " + field + ": ";
      EXPECT_EQ(std::string(e.what()).rfind(where, 0), 0u) << e.what();
    }
    EXPECT_FALSE(fs::exists(out));
  }
  // A prediction file: the header and the given rows.
  fs::path write_preds(const std::string& name, const std::string& rows,
                 const std::string& header = "target,camera,u,v,status,score,time_us\n") {
    const fs::path p = dir_ / name;
    spit(p, header + rows);
    return p;
  }
  std::string ok_row(int i, const std::string& cam = "navcam_left") {
    return target_id(i) + "," + cam + "," + g17(true_u(i, cam)) + "," + g17(true_v(i)) + ",ok,,\n";
  }
};

TEST_F(HandoffScoreBadInput, MissingFiles) {
  fs::remove(ds_ / "truth" / "targets.csv");
  expect_error({}, ds_ / "truth" / "targets.csv", 0, "file");
  write_dataset();
  expect_error({dir_ / "nobody.csv"}, dir_ / "nobody.csv", 0, "file");
}

TEST_F(HandoffScoreBadInput, Headers) {
  expect_error({write_preds("m.csv", ok_row(0), "target,camera,v,u,status,score,time_us\n")}, dir_ / "m.csv", 1, "header");
  expect_error({write_preds("m.csv", "", "target,camera,u,v,status\n")}, dir_ / "m.csv", 1, "header");
  expect_error({write_preds("m.csv", "", "")}, dir_ / "m.csv", 1, "header");  // empty file
  spit(ds_ / "targets.csv", "target,kind,left_u\n");
  expect_error({}, ds_ / "targets.csv", 1, "header");
}

TEST_F(HandoffScoreBadInput, Numbers) {
  expect_error({write_preds("m.csv", ok_row(0) + target_id(1) + ",navcam_left,abc,3,ok,,\n")}, dir_ / "m.csv", 3, "u");
  expect_error({write_preds("m.csv", ok_row(0) + target_id(1) + ",navcam_left,1,nan,ok,,\n")}, dir_ / "m.csv", 3, "v");
  expect_error({write_preds("m.csv", target_id(1) + ",navcam_left,1,2,ok,x,\n")}, dir_ / "m.csv", 2, "score");
  expect_error({write_preds("m.csv", target_id(1) + ",navcam_left,1,2,ok,,1e999\n")}, dir_ / "m.csv", 2, "time_us");
  expect_error({write_preds("m.csv", target_id(1) + ",navcam_left,1,2 3,ok,,\n")}, dir_ / "m.csv", 2, "v");
  // Truth: x not finite on line 5, then texture not a number on line 7.
  const std::string truth = slurp(ds_ / "truth" / "targets.csv");
  spit(ds_ / "truth" / "targets.csv", with_field(truth, 5, 4, "inf"));
  expect_error({}, ds_ / "truth" / "targets.csv", 5, "x");
  spit(ds_ / "truth" / "targets.csv", with_field(truth, 7, 8, "rough"));
  expect_error({}, ds_ / "truth" / "targets.csv", 7, "texture");
  // targets.csv: left_u is required.
  spit(ds_ / "truth" / "targets.csv", truth);
  spit(ds_ / "targets.csv", with_field(slurp(ds_ / "targets.csv"), 3, 2, ""));
  expect_error({}, ds_ / "targets.csv", 3, "left_u");
}

TEST_F(HandoffScoreBadInput, UnknownDuplicateAndIncomplete) {
  expect_error({write_preds("m.csv", ok_row(0) + "p09/none/1,navcam_left,1,2,ok,,\n")}, dir_ / "m.csv", 3, "target");
  expect_error({write_preds("m.csv", ok_row(0) + target_id(1) + ",pancam_left,1,2,ok,,\n")}, dir_ / "m.csv", 3, "camera");
  // A camera in the truth, but not for this target.
  expect_error({write_preds("m.csv", ok_row(0) + target_id(1) + ",hazcam_left,1,2,ok,,\n")}, dir_ / "m.csv", 3, "camera");
  expect_error({write_preds("m.csv", ok_row(0) + ok_row(1) + ok_row(0))}, dir_ / "m.csv", 4, "camera");
  expect_error({write_preds("m.csv", ok_row(0) + target_id(1) + ",navcam_left,,,ok,,\n")}, dir_ / "m.csv", 3, "u");
  expect_error({write_preds("m.csv", target_id(1) + ",navcam_left,1,,no_depth,,\n")}, dir_ / "m.csv", 2, "v");  // half a position
  expect_error({write_preds("m.csv", target_id(1) + ",navcam_left,1,2,\n")}, dir_ / "m.csv", 2, "columns");
  expect_error({write_preds("m.csv", target_id(1) + ",navcam_left,,,,,\n")}, dir_ / "m.csv", 2, "status");
  // Two files with the same stem.
  const fs::path a = write_preds("a/same.csv", ok_row(0)), b = write_preds("b/same.csv", ok_row(1));
  expect_error({a, b}, b, 0, "method");
  // Truth: a duplicate row, an unknown target, visible not 0/1, a visible row without u, v.
  const std::string truth = slurp(ds_ / "truth" / "targets.csv");
  const size_t eol1 = truth.find('\n');
  const std::string first_row = truth.substr(eol1 + 1, truth.find('\n', eol1 + 1) - eol1);
  spit(ds_ / "truth" / "targets.csv", truth + first_row);
  const int last = static_cast<int>(std::count(truth.begin(), truth.end(), '\n')) + 1;
  expect_error({}, ds_ / "truth" / "targets.csv", last, "camera");
  spit(ds_ / "truth" / "targets.csv", truth + "p09/x/1,navcam_left,1,2,6,0.5,0.3,3,4,5,6,1\n");
  expect_error({}, ds_ / "truth" / "targets.csv", last, "target");
  spit(ds_ / "truth" / "targets.csv", truth + target_id(11) + ",navcam_left,1,2,6,0.5,0.3,3,4,5,6,2\n");
  expect_error({}, ds_ / "truth" / "targets.csv", last, "visible");
  spit(ds_ / "truth" / "targets.csv", truth + target_id(11) + ",navcam_left,,,6,0.5,0.3,3,4,5,6,1\n");
  expect_error({}, ds_ / "truth" / "targets.csv", last, "u");
  spit(ds_ / "truth" / "targets.csv", truth + target_id(11) + ",navcam_left,1,2,6,0.5,0.3,-3,4,5,6,1\n");
  expect_error({}, ds_ / "truth" / "targets.csv", last, "range_m");
  // targets.csv: a target with no truth row, a duplicate target.
  spit(ds_ / "truth" / "targets.csv", truth);
  const std::string targets = slurp(ds_ / "targets.csv");
  spit(ds_ / "targets.csv", targets + "p03/lonely/1,rock,1,2,3,4\n");
  expect_error({}, ds_ / "targets.csv", 16, "target");
  spit(ds_ / "targets.csv", targets + target_id(2) + ",rock,1,2,3,4\n");
  expect_error({}, ds_ / "targets.csv", 16, "target");
  spit(ds_ / "targets.csv", targets);
  // truth/person_clicks.csv: an unknown target, a camera without a truth row, a duplicate, a
  // click that is not a number, a bad header.
  const fs::path pc = ds_ / "truth" / "person_clicks.csv";
  const std::string row0 = target_id(0) + ",navcam_left,100,200\n";
  spit(pc, "target,camera,u,v\n" + row0 + "p09/x/1,navcam_left,1,2\n");
  expect_error({}, pc, 3, "target");
  spit(pc, "target,camera,u,v\n" + row0 + target_id(1) + ",hazcam_left,1,2\n");
  expect_error({}, pc, 3, "camera");
  spit(pc, "target,camera,u,v\n" + row0 + row0);
  expect_error({}, pc, 3, "camera");
  spit(pc, "target,camera,u,v\n" + target_id(0) + ",navcam_left,abc,200\n");
  expect_error({}, pc, 2, "u");
  spit(pc, "target,camera,v,u\n" + row0);
  expect_error({}, pc, 1, "header");
}

}  // namespace
}  // namespace mastsim::harness
