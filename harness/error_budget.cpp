#include "harness/error_budget.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>

#include "core/atomic_file.hpp"
#include "core/error.hpp"
#include "core/version.hpp"
#include "harness/calibration.hpp"
#include "harness/handoff_run.hpp"
#include "harness/plot.hpp"
#include "harness/pointing_experiment.hpp"
#include "harness/render_job.hpp"
#include "io/json.hpp"
#include "rover/error_profile.hpp"

namespace mastsim::harness {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// One figure of the paper's experiments: how it is read off a profile's campaign, the paper's
// value and the acceptance band of issue 15 (docs/errors.md).
struct Figure {
  std::string key, title;
  double paper;
  double band_lo, band_hi;  // NaN: no band of its own
};

const std::vector<Figure>& figures() {
  static const double nan = std::numeric_limits<double>::quiet_NaN();
  static const std::vector<Figure> f = {
      {"table5_six_rms_px", "Table V, six parameters: largest residual rms", 1.1, 0.7, 1.5},
      {"table5_four_rms_px", "Table V, four parameters: largest residual rms", 22.3, nan, nan},
      {"table6_first_clicked_rms_px", "Table VI, first pointing (clicked): largest rms", 1.3, 0.85, 1.75},
      {"table6_first_exact_rms_px", "Table VI, first pointing (exact landing): largest rms", 1.3, nan, nan},
      {"handoff_pn_max_px", "Pancam to Navcam handoff, geometric, against the person's clicks: max", 2.5, 1.6, 3.4},
      {"handoff_pn_bias_px", "Pancam to Navcam handoff, geometric, against the person's clicks: |bias|", 1.5, 0.75, 2.25},
      {"handoff_nh_max_px", "Navcam to Hazcam handoff, geometric, against the person's clicks: max", 4.0, 2.6, 5.4},
      {"handoff_nh_bias_px", "Navcam to Hazcam handoff, geometric, against the person's clicks: |bias|", 2.0, 1.0, 3.0},
  };
  return f;
}

double max_rms(const json& report) {
  double m = 0;
  for (const auto& [cam, xy] : report.at("residual_rms_px").items())
    for (const auto& v : xy) m = std::max(m, v.get<double>());
  return m;
}

double max_pointing(const json& report, const char* which) {
  double m = 0;
  for (const auto& [range, f] : report.at("first").items()) {
    const json& s = which[0] ? f.at(which) : f;
    for (const char* k : {"rms_dx_px", "rms_dy_px"})
      if (s.at(k).is_number()) m = std::max(m, s.at(k).get<double>());
  }
  return m;
}

// The geometric handoff's max and |bias| over the next pair's cameras, measured as the paper
// measured them: against a person's click on the tapes in the next camera.
std::pair<double, double> handoff_figures(const fs::path& file) {
  const json report = io::read_json_file(file);
  double mx = 0, bias = 0;
  for (const auto& [cam, c] : report.at("methods").at("geometric").items()) {
    if (!c.is_object()) continue;
    if (!c.contains("against_person_clicks"))
      throw InputError(file.string(), 0, "against_person_clicks",
                       "the handoff experiment has no person's clicks in the next cameras (made by an older mastsim): remove its "
                       "folder and run the budget again");
    const json& s = c.at("against_person_clicks");
    if (!s.at("max_px").is_number()) continue;
    mx = std::max(mx, s.at("max_px").get<double>());
    bias = std::max(bias, std::hypot(s.at("bias_px")[0].get<double>(), s.at("bias_px")[1].get<double>()));
  }
  return {mx, bias};
}

void say(const ErrorBudgetRequest& req, const std::string& text) {
  if (req.progress) std::fprintf(stderr, "budget: %s\n", text.c_str());
}

// One profile's campaign, resumed where it stopped; its figures.
json run_profile(const ErrorBudgetRequest& req, const std::string& profile, const fs::path& dir) {
  const bool noise = profile != "off";
  auto dataset = [&](const std::string& plan) {
    DatasetRequest d;
    d.scene = req.scene;
    d.plan = plan;
    d.out = dir / plan;
    d.seed = req.seed;
    d.noise = noise;
    d.profile = profile;
    d.resume = true;
    d.threads = req.threads;
    say(req, profile + ": dataset " + plan);
    generate_dataset(d);
  };
  dataset("camera-cal");
  dataset("mast-cal");
  const fs::path cal = dir / "cal", cal4 = dir / "cal-4";
  if (!fs::exists(cal / "cameras_report.json")) {
    say(req, profile + ": calibrate cameras");
    CalibrateCamerasRequest c;
    c.dataset = dir / "camera-cal";
    c.out = cal;
    c.threads = req.threads;
    c.peer = false;
    calibrate_cameras(c);
  }
  // The paper's method (eq. 9-10): surveyed boards, joints as read, models and rig pose as the
  // camera calibration gave them.
  for (const int params : {6, 4}) {
    const fs::path out = params == 6 ? cal : cal4;
    if (fs::exists(out / "mast_report.json")) continue;
    say(req, profile + ": calibrate mast, " + std::to_string(params) + " parameters");
    CalibrateMastRequest m;
    m.dataset = dir / "mast-cal";
    m.cameras = cal;
    m.out = out;
    m.params = params;
    m.refine_rig_pose = false;
    m.refine_boards = false;
    m.refine_joints = false;
    m.refine_models = false;
    m.place_body_cameras = false;
    m.threads = req.threads;
    calibrate_mast(m);
  }
  if (!fs::exists(dir / "pointing" / "report.json")) {
    say(req, profile + ": point experiment");
    PointingExperimentRequest p;
    p.scene = req.scene;
    p.camera = "navcam";
    p.cal = cal;
    p.correspondence = Correspondence::match;
    p.seed = req.seed;
    p.noise = profile;
    p.out = dir / "pointing";
    p.threads = req.threads;
    run_pointing_experiment(p);
  }
  for (const auto& [from, to] : {std::pair<std::string, std::string>{"pancam", "navcam"}, {"navcam", "hazcam"}}) {
    const fs::path out = dir / ("handoff-" + from.substr(0, 1) + to.substr(0, 1));
    if (fs::exists(out / "report.json")) continue;
    say(req, profile + ": handoff experiment " + from + " -> " + to);
    HandoffExperimentRequest h;
    h.scene = req.scene;
    h.from = from;
    h.to = to;
    h.cal = cal;
    h.seed = req.seed;
    h.noise = noise;
    h.profile = profile;
    h.threads = req.threads;
    h.out = out;
    run_handoff_experiment(h);
  }
  const auto pn = handoff_figures(dir / "handoff-pn" / "report.json");
  const auto nh = handoff_figures(dir / "handoff-nh" / "report.json");
  const json pointing = io::read_json_file(dir / "pointing" / "report.json");
  return json{{"profile", profile},
              {"table5_six_rms_px", max_rms(io::read_json_file(cal / "mast_report.json"))},
              {"table5_four_rms_px", max_rms(io::read_json_file(cal4 / "mast_report.json"))},
              {"table6_first_clicked_rms_px", max_pointing(pointing, "clicked")},
              {"table6_first_exact_rms_px", max_pointing(pointing, "")},
              {"handoff_pn_max_px", pn.first},
              {"handoff_pn_bias_px", pn.second},
              {"handoff_nh_max_px", nh.first},
              {"handoff_nh_bias_px", nh.second}};
}

std::string fmt3(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.3f", v);
  return b;
}

}  // namespace

std::vector<std::string> error_budget_profiles(const std::vector<std::string>& sources) {
  std::vector<std::string> out = {"default", "rocky8"};
  for (const std::string& s : sources.empty() ? rover::rocky8_sources() : sources) {
    out.push_back("rocky8:only=" + s);
    out.push_back("rocky8:without=" + s);
  }
  return out;
}

std::string error_budget_folder(const std::string& profile) {
  std::string f = profile;
  for (char& c : f)
    if (c == ':' || c == '=' || c == ',') c = '-';
  return f;
}

json run_error_budget(const ErrorBudgetRequest& req) {
  if (req.out.empty()) throw InputError("--out", 0, "", "no output folder");
  const std::vector<std::string> sources = req.sources.empty() ? rover::rocky8_sources() : req.sources;
  try {
    rover::check_rocky8_sources(sources);
  } catch (const std::invalid_argument& e) {
    throw InputError("--sources", 0, "", e.what());
  }
  if (fs::exists(req.out) && !fs::is_directory(req.out)) throw InputError("--out", 0, "", req.out.string() + " is not a folder");
  // A bad scene is refused before any profile's folder exists.
  load_scene_or_default(req.scene);
  const std::vector<std::string> profiles = error_budget_profiles(sources);
  std::map<std::string, json> got;
  json missing = json::array();
  for (size_t i = 0; i < profiles.size(); ++i) {
    const fs::path dir = req.out / error_budget_folder(profiles[i]);
    const fs::path done = dir / "figures.json";
    if (!fs::exists(done) && static_cast<int>(i % static_cast<size_t>(req.shard.n)) == req.shard.k - 1) {
      const auto t0 = std::chrono::steady_clock::now();
      fs::create_directories(dir);
      json f = run_profile(req, profiles[i], dir);
      f["seconds"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      write_file_atomic(done, f.dump(1) + "\n");
      say(req, profiles[i] + ": done in " + fmt3(f["seconds"].get<double>()) + " s");
    }
    if (fs::exists(done)) got[profiles[i]] = io::read_json_file(done);
    else missing.push_back(profiles[i]);
  }
  if (!missing.empty()) return json{{"complete", false}, {"missing", missing}};

  // The budget: each source's figure alone (on top of the default noise) and without it.
  json report = {{"software", std::string("mastsim ") + kVersion},
                 {"seed", req.seed},
                 {"profiles", profiles},
                 {"meaning",
                  "per figure: the value under default, rocky8, rocky8:only=S (S alone on top of the default noise) and "
                  "rocky8:without=S; alone_px = only - default, removed_px = rocky8 - without; the variance shares are "
                  "(only^2 - default^2) / (rocky8^2 - default^2) and (rocky8^2 - without^2) / (rocky8^2 - default^2)"}};
  std::string md = "# Error budget of rocky8\n\nSeed " + std::to_string(req.seed) +
                   ". Each figure under the default profile, under rocky8, with each source alone on top of the "
                   "default noise, and with all sources but it (docs/errors.md, \"Error budget\").\n";
  for (const Figure& fig : figures()) {
    const double def = got.at("default").at(fig.key).get<double>(), all = got.at("rocky8").at(fig.key).get<double>();
    const double var = all * all - def * def;
    json by = json::object();
    md += "\n## " + fig.title + "\n\nPaper " + fmt3(fig.paper) + " px" +
          (std::isnan(fig.band_lo) ? std::string() : ", band " + fmt3(fig.band_lo) + "-" + fmt3(fig.band_hi) + " px") +
          "; default " + fmt3(def) + " px, rocky8 " + fmt3(all) + " px.\n\n| source | alone | without it | alone − default | rocky8 − without | variance share alone | variance share removed |\n| --- | --- | --- | --- | --- | --- | --- |\n";
    plot::ScatterPlot p;
    p.title = fig.title;
    p.x_label = "px";
    p.y_label = "source";
    p.equal_aspect = false;
    p.legend_corner = plot::Corner::bottom_right;
    plot::Series alone{"source alone", {}, plot::marker(0)}, without{"all but the source", {}, plot::marker(1)};
    for (size_t i = 0; i < sources.size(); ++i) {
      const std::string& s = sources[i];
      const double a = got.at("rocky8:only=" + s).at(fig.key).get<double>();
      const double w = got.at("rocky8:without=" + s).at(fig.key).get<double>();
      const json sa = var > 0 ? json((a * a - def * def) / var) : json(), sr = var > 0 ? json((all * all - w * w) / var) : json();
      by[s] = {{"alone_px", a}, {"without_px", w}, {"alone_minus_default_px", a - def}, {"rocky8_minus_without_px", all - w},
               {"variance_share_alone", sa}, {"variance_share_removed", sr}};
      md += "| " + s + " | " + fmt3(a) + " | " + fmt3(w) + " | " + fmt3(a - def) + " | " + fmt3(all - w) + " | " +
            (sa.is_null() ? std::string("—") : fmt3(sa.get<double>())) + " | " +
            (sr.is_null() ? std::string("—") : fmt3(sr.get<double>())) + " |\n";
      const double y = static_cast<double>(sources.size() - i);
      alone.points.push_back({a, y});
      without.points.push_back({w, y});
      p.ref_lines.push_back({plot::Axis::y, y, s});
    }
    p.series = {alone, without};
    p.ref_lines.push_back({plot::Axis::x, def, "default"});
    p.ref_lines.push_back({plot::Axis::x, all, "rocky8"});
    p.ref_lines.push_back({plot::Axis::x, fig.paper, "paper"});
    p.include_references = true;
    p.y_range = plot::Range{0, static_cast<double>(sources.size()) + 1};
    plot::write_png(req.out / ("budget_" + fig.key + ".png"), plot::render_scatter(p));
    report["figures"][fig.key] = {{"title", fig.title},
                                  {"paper_px", fig.paper},
                                  {"band_px", std::isnan(fig.band_lo) ? json() : json{fig.band_lo, fig.band_hi}},
                                  {"default_px", def},
                                  {"rocky8_px", all},
                                  {"by_source", by}};
  }
  report["complete"] = true;
  write_file_atomic(req.out / "summary.md", md);
  write_file_atomic(req.out / "report.json", report.dump(1) + "\n");
  return report;
}

}  // namespace mastsim::harness
