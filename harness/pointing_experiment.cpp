#include "harness/pointing_experiment.hpp"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>

#include <Eigen/LU>

#include "calib/calibration_files.hpp"
#include "camera/move.hpp"
#include "core/atomic_file.hpp"
#include "core/error.hpp"
#include "core/hash.hpp"
#include "core/random.hpp"
#include "core/version.hpp"
#include "geometry/triangulate.hpp"
#include "harness/campaign.hpp"
#include "harness/dataset.hpp"
#include "harness/plot.hpp"
#include "harness/render_job.hpp"
#include "match/match.hpp"
#include "render/renderer.hpp"
#include "rover/error_profile.hpp"

namespace mastsim::harness {

using camera::CameraModel;
using camera::Vec2d;
using geometry::Vec3d;
using nlohmann::json;
using match::GreyWindow;
using match::MatchOptions;
using match::MatchResult;
using match::match_patch;
using camera::subframe;
namespace fs = std::filesystem;
using LandingPoints = std::map<std::string, std::vector<plot::Point>>;

namespace {

json vec_json(const Vec2d& v) { return json::array({v.x(), v.y()}); }
json vec_json(const Vec3d& v) { return json::array({v.x(), v.y(), v.z()}); }

std::string fmt(const char* f, double x) {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, x);
  return buf;
}

rover::Rig belief_rig(const scenes::Scene& scene, const std::optional<std::filesystem::path>& cal) {
  if (!cal) return scene.rover.rig;
  return calib::load_calibration(*cal, scene.rover.rig);
}

}  // namespace

const rover::RigCamera& pointing_camera(const rover::Rig& rig, const std::string& name, const std::string& flag) {
  try {
    const rover::RigCamera& c = rig.camera(name);
    if (c.mount != rover::Mount::masthead)
      throw InputError(flag, 0, "", "camera '" + name + "' is on the body, not the masthead: the mast cannot point it");
    return c;
  } catch (const std::invalid_argument& e) {
    throw InputError(flag, 0, "", e.what());
  }
}

Vec2d aim_pixel(const CameraModel& model, const std::optional<Vec2d>& aim, const std::string& flag) {
  if (!aim) {
    if (!model.has_size()) throw InputError(flag, 0, "", "the camera model has no image size: give " + flag);
    return model.image_centre();
  }
  if (!aim->allFinite()) throw InputError(flag, 0, "", "not a finite pixel");
  if (model.has_size() && (aim->x() < -0.5 || aim->y() < -0.5 || aim->x() > model.width - 0.5 || aim->y() > model.height - 0.5))
    throw InputError(flag, 0, "",
                     "(" + fmt("%g", aim->x()) + ", " + fmt("%g", aim->y()) + ") is outside the " + std::to_string(model.width) +
                         "x" + std::to_string(model.height) + " image");
  return *aim;
}

// ---- point solve ----------------------------------------------------------------------------

json solution_json(const pointing::Solution& s) {
  return {{"pan_rad", s.pan},
          {"tilt_rad", s.tilt},
          {"range_m", s.range_m},
          {"in_front", s.in_front},
          {"projects", s.projects},
          {"residual_px", std::isfinite(s.residual_px) ? json(s.residual_px) : json()},
          {"in_limits", s.in_limits},
          {"exact", s.exact()}};
}

json point_solve(const PointSolveRequest& req) {
  if (!req.target_in_rover.allFinite()) throw InputError("--target", 0, "", "not a finite point");
  if (req.aim && !req.aim->allFinite()) throw InputError("--aim", 0, "", "not a finite pixel");
  if (!std::isfinite(req.current.pan) || !std::isfinite(req.current.tilt))
    throw InputError("--from", 0, "", "not finite joint angles");
  const scenes::Scene scene = load_scene_or_default(req.scene);
  const rover::Rig rig = belief_rig(scene, req.cal);
  const rover::RigCamera& cam = pointing_camera(rig, req.camera, "--camera");
  const Vec2d aim = aim_pixel(cam.model, req.aim, "--aim");
  const rover::PanTiltModel& limits = scene.rover.joints;
  const pointing::Result r = pointing::solve(rig.mast, cam.model, aim, req.target_in_rover, limits, req.current);
  if (!r.ok()) throw InputError("--target", 0, "", "cannot be reached: " + r.reason);
  json sols = json::array();
  for (const pointing::Solution& s : r.solutions) sols.push_back(solution_json(s));
  const pointing::Solution& b = r.best();
  return {{"pan_rad", b.pan},
          {"tilt_rad", b.tilt},
          {"range_m", b.range_m},
          {"residual_px", b.residual_px},
          {"chosen", *r.chosen},
          {"solutions", std::move(sols)},
          {"camera", req.camera},
          {"rig", req.cal ? "calibrated" : "true"},
          {"cal", req.cal ? json(req.cal->string()) : json()},
          {"aim_px", vec_json(aim)},
          {"target_rover_m", vec_json(req.target_in_rover)},
          {"from_rad", json::array({req.current.pan, req.current.tilt})},
          {"limits_rad",
           {{"pan", {limits.pan.min_rad, limits.pan.max_rad}}, {"tilt", {limits.tilt.min_rad, limits.tilt.max_rad}}}},
          {"pixel_convention", camera::kPixelConvention}};
}

// ---- parsing --------------------------------------------------------------------------------

Correspondence parse_correspondence(const std::string& name) {
  if (name == "truth") return Correspondence::truth;
  if (name == "match") return Correspondence::match;
  throw InputError("--correspondence", 0, "", "'" + name + "' is not truth or match");
}

std::vector<double> parse_ranges(const std::string& text) {
  std::vector<double> out;
  size_t pos = 0;
  while (true) {
    const size_t comma = text.find(',', pos);
    const std::string item = text.substr(pos, comma == std::string::npos ? std::string::npos : comma - pos);
    char* end = nullptr;
    const double v = std::strtod(item.c_str(), &end);
    if (item.empty() || end != item.c_str() + item.size() || !std::isfinite(v) || !(v > 0))
      throw InputError("--ranges", 0, "", "'" + item + "' is not a positive number of metres (give e.g. 10,6,2)");
    if (v < 0.5 || v > 100) throw InputError("--ranges", 0, "", "'" + item + "' m: ranges must be 0.5 to 100 m");
    for (const double o : out)
      if (o == v) throw InputError("--ranges", 0, "", "'" + item + "' is given twice");
    out.push_back(v);
    if (comma == std::string::npos) break;
    pos = comma + 1;
  }
  if (out.size() > 16) throw InputError("--ranges", 0, "", "at most 16 ranges");
  return out;
}

std::string range_key(double r) {
  // The shortest "%g" text that reads back to r, without an exponent when one is not needed
  // ("10", not "1e+01").
  for (const bool allow_exponent : {false, true})
    for (int digits = 1; digits <= 17; ++digits) {
      char buf[40];
      std::snprintf(buf, sizeof buf, "%.*g", digits, r);
      if (!allow_exponent && std::string(buf).find('e') != std::string::npos) continue;
      if (std::strtod(buf, nullptr) == r) return buf;
    }
  return fmt("%.17g", r);
}

// ---- the experiment --------------------------------------------------------------------------

json paper_table_vi() {
  auto row = [](double fx, double fy, double sx, double sy) {
    return json{{"first", {{"rms_dx_px", fx}, {"rms_dy_px", fy}}}, {"second", {{"rms_dx_px", sx}, {"rms_dy_px", sy}}}};
  };
  return {{"10", row(0.591, 1.219, 0.527, 0.778)}, {"6", row(0.743, 1.243, 0.596, 0.844)}, {"2", row(1.260, 0.925, 0.672, 0.921)}};
}

namespace {

struct Stage {
  bool ok = false;
  std::string failure;
  pointing::Joints joints;
  int approach = 1;                // the sign of the pan move that led to `joints` (the mechanics' backlash)
  Vec3d estimate = Vec3d::Zero();  // triangulated target, rover frame
  Vec2d right_px{0, 0};            // the right correspondence used
  Vec2d landing{0, 0};             // exact: P through the true model
  Vec2d clicked_px{0, 0};          // a person's click on the target in the new image (integer)
  bool detected = false;
  Vec2d detected_px{0, 0};
  std::string detection_failure;
  double detected_ncc = 0;
};

struct Trial {
  int range_index = 0, index = 0;
  bool have_target = false;
  std::string failure;  // why no target (or the first stage failed before pointing)
  Vec3d target_site = Vec3d::Zero(), target_rover = Vec3d::Zero();
  Vec2d click{0, 0}, right_truth{0, 0};
  Stage first, second;
};

struct Stats {
  int n = 0;
  double sxx = 0, syy = 0, max = 0;
  void add(const Vec2d& e) {
    ++n;
    sxx += e.x() * e.x();
    syy += e.y() * e.y();
    max = std::max(max, e.norm());
  }
  json to_json() const {
    if (n == 0) return {{"n", 0}, {"rms_dx_px", nullptr}, {"rms_dy_px", nullptr}, {"rms_px", nullptr}, {"max_px", nullptr}};
    return {{"n", n},
            {"rms_dx_px", std::sqrt(sxx / n)},
            {"rms_dy_px", std::sqrt(syy / n)},
            {"rms_px", std::sqrt((sxx + syy) / n)},
            {"max_px", max}};
  }
};

// Integer window [x0, x0 + w) × [y0, y0 + h) covering the box (lo, hi) plus `pad`, clipped to the image.
struct Rect {
  int x0 = 0, y0 = 0, w = 0, h = 0;
};
Rect window_around(const Vec2d& lo, const Vec2d& hi, double pad, int width, int height) {
  Rect r;
  r.x0 = std::max(0, static_cast<int>(std::floor(lo.x() - pad)));
  r.y0 = std::max(0, static_cast<int>(std::floor(lo.y() - pad)));
  const int x1 = std::min(width - 1, static_cast<int>(std::ceil(hi.x() + pad)));
  const int y1 = std::min(height - 1, static_cast<int>(std::ceil(hi.y() + pad)));
  r.w = x1 - r.x0 + 1;
  r.h = y1 - r.y0 + 1;
  return r;
}

// OUT/landing_errors.png: the landings of every range, first and second pointing, exact and
// detected.
void write_plot(const fs::path& out, const std::vector<std::string>& keys, const LandingPoints& first, const LandingPoints& second,
              const LandingPoints& first_det, const LandingPoints& second_det) {
  auto panel = [&](const std::string& title, const LandingPoints& data) {
    plot::ScatterPlot p;
    p.title = title;
    p.x_label = "dx [px]";
    p.y_label = "dy [px]";
    p.width = 520;
    p.height = 520;
    p.y_up = false;  // image rows: +dy is down
    double s2 = 0;
    int n = 0;
    for (size_t i = 0; i < keys.size(); ++i) {
      const std::string& key = keys[i];
      const auto it = data.find(key);
      plot::Marker m = plot::marker(static_cast<int>(i));
      m.filled = true;
      plot::Series s{key + " m", it == data.end() ? std::vector<plot::Point>{} : it->second, m};
      for (const plot::Point& e : s.points) {
        s2 += e.squaredNorm();
        ++n;
      }
      p.series.push_back(std::move(s));
    }
    if (n > 0 && s2 > 0) {
      // The rms circle; its value goes into the title (a label beside the circle could fall
      // outside the plot area).
      p.circles.push_back({{0, 0}, std::sqrt(s2 / n), ""});
      p.title += " (rms " + fmt("%.3g", std::sqrt(s2 / n)) + " px)";
    }
    return plot::render_scatter(p);
  };
  const plot::Image top = plot::hconcat({panel("first pointing, exact", first), panel("second pointing, exact", second)});
  const plot::Image bottom = plot::hconcat({panel("first pointing, detected", first_det),
                                            panel("second pointing, detected", second_det)});
  plot::Image both;
  both.width = std::max(top.width, bottom.width);
  both.height = top.height + bottom.height;
  both.grey.assign(static_cast<size_t>(both.width) * both.height, 255);
  for (int y = 0; y < top.height; ++y)
    std::copy_n(top.grey.data() + static_cast<size_t>(y) * top.width, top.width, both.grey.data() + static_cast<size_t>(y) * both.width);
  for (int y = 0; y < bottom.height; ++y)
    std::copy_n(bottom.grey.data() + static_cast<size_t>(y) * bottom.width, bottom.width,
                both.grey.data() + static_cast<size_t>(y + top.height) * both.width);
  plot::write_png(out / "landing_errors.png", both);
}

// The figures of one range from its trials' records (trial_json, as a shard recorded them).
struct RangeFigures {
  Stats first_exact, first_det, second_exact, second_det, first_click, second_click;
  std::map<std::string, int> failures;
  std::vector<plot::Point> first, second, first_det_points, second_det_points;
};

Vec2d json_vec2(const json& j) { return Vec2d(j[0].get<double>(), j[1].get<double>()); }

RangeFigures range_figures(const std::vector<json>& trials, const Vec2d& aim) {
  RangeFigures f;
  auto stage = [&](const json& st, Stats& exact, Stats& click, Stats& det, std::vector<plot::Point>& points,
                   std::vector<plot::Point>& det_points) {
    if (!st.is_object() || !st.value("ok", false)) return false;
    exact.add(json_vec2(st["landing_px"]) - aim);
    click.add(json_vec2(st["clicked_px"]) - aim);
    points.push_back(json_vec2(st["landing_px"]) - aim);
    if (st["detected_px"].is_array()) {
      det.add(json_vec2(st["detected_px"]) - aim);
      det_points.push_back(json_vec2(st["detected_px"]) - aim);
    }
    return true;
  };
  for (const json& t : trials) {
    if (t.contains("failure")) {
      ++f.failures[t["failure"].get<std::string>()];
      continue;
    }
    const json& a = t["first"];
    const json& b = t["second"];
    const bool first_ok = stage(a, f.first_exact, f.first_click, f.first_det, f.first, f.first_det_points);
    const bool second_ok = stage(b, f.second_exact, f.second_click, f.second_det, f.second, f.second_det_points);
    auto failure = [](const json& st) { return st.is_object() ? st.value("failure", std::string()) : std::string(); };
    if (!first_ok)
      ++f.failures["first: " + failure(a)];
    else if (!second_ok)
      ++f.failures["second: " + failure(b)];
  }
  return f;
}

class Experiment {
 public:
  Experiment(const PointingExperimentRequest& req, const scenes::Scene& scene, const rover::Rig& belief,
             const rover::ErrorProfile& profile, std::string left, std::string right)
      : req_(req),
        scene_(scene),
        belief_(belief),
        left_(std::move(left)),
        right_(std::move(right)),
        world_(scene, scene.camera_in_site(left_, 0, 0).c()) {
    const CameraModel m = scene.camera_in_site(left_, 0, 0);
    width_ = m.width;
    height_ = m.height;
    aim_ = m.image_centre();
    mopt_.half = req.patch / 2;
    detect_opt_ = mopt_;
    noise_ = req.noise != "off";
    click_aim_px_ = profile.click_aim_px;
  }

  // Everything of the report that does not depend on the trials: the campaign's settings, the
  // aim pixel and each range's look pose (the rover's own solver; InputError for a range it
  // cannot look at, before anything is rendered or written).
  json header() {
    json per_range = json::array();
    looks_.clear();
    for (const double range : req_.ranges) {
      looks_.push_back(look_pose(range));
      per_range.push_back({{"range_m", range}, {"initial_pan_rad", looks_.back().pan}, {"initial_tilt_rad", looks_.back().tilt}});
    }
    json h;
    h["software"] = std::string("mastsim ") + kVersion;
    h["pixel_convention"] = camera::kPixelConvention;
    h["scene"] = scene_.source;
    h["camera"] = left_;
    h["right_camera"] = right_;
    h["correspondence"] = req_.correspondence == Correspondence::truth ? "truth" : "match";
    h["rig"] = req_.cal ? "calibrated" : "true";
    h["cal"] = req_.cal ? json(req_.cal->string()) : json();
    h["trials_per_range"] = req_.trials;
    h["seed"] = req_.seed;
    h["noise"] = req_.noise;
    h["spp"] = req_.spp;
    h["window_px"] = req_.window;
    h["patch_px"] = 2 * mopt_.half + 1;
    h["aim_px"] = vec_json(aim_);
    h["ranges"] = per_range;
    h["landing_error"] = "measured landing pixel minus aim pixel; rms over the trials that were pointed";
    h["clicked_landing"] = {{"aim_sigma_px", click_aim_px_},
                            {"what", "a person's click on the target in the new view: the exact landing plus the aim's "
                                     "error, rounded to the pixel (first/second.<range>.clicked)"}};
    return h;
  }

  // Runs the trials of `folder`'s campaign that `shard` owns and that are not recorded yet (unit
  // ri * trials + t is trial t at range ri), recording each; returns how many it ran.
  int run(const CampaignFolder& folder, const Shard& shard) {
    int written = 0;
    for (size_t ri = 0; ri < req_.ranges.size(); ++ri) {
      const double range = req_.ranges[ri];
      const std::string key = range_key(range);
      std::vector<int> todo;
      for (int t = 0; t < req_.trials; ++t) {
        const long long unit = static_cast<long long>(ri) * req_.trials + t;
        if (shard.owns(unit) && !folder.done(unit)) todo.push_back(t);
      }
      if (todo.empty()) continue;
      const auto t0 = std::chrono::steady_clock::now();
      setup_range(static_cast<int>(ri), looks_[ri]);
      std::vector<json> mine;
      for (const int t : todo) {
        mine.push_back(trial_json(run_trial(static_cast<int>(ri), t, range), range));
        folder.write(static_cast<long long>(ri) * req_.trials + t, mine.back());
        ++written;
        if (req_.progress && ::isatty(STDERR_FILENO)) {
          std::fprintf(stderr, "\rpoint experiment: %s m, trial %d/%d", key.c_str(), t + 1, req_.trials);
          std::fflush(stderr);
        }
      }
      if (req_.progress) {
        const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        const json f = range_figures(mine, aim_).first_exact.to_json();
        std::fprintf(stderr, "%spoint experiment: %s m: %d/%zu trials pointed, first rms (%s, %s) px, %.1f s\n",
                     ::isatty(STDERR_FILENO) ? "\r" : "", key.c_str(), f["n"].get<int>(), todo.size(),
                     f["rms_dx_px"].is_null() ? "-" : fmt("%.3g", f["rms_dx_px"].get<double>()).c_str(),
                     f["rms_dy_px"].is_null() ? "-" : fmt("%.3g", f["rms_dy_px"].get<double>()).c_str(), s);
      }
    }
    return written;
  }

 private:
  render::RenderOptions options(uint64_t item) const {
    render::RenderOptions o;
    o.spp = req_.spp;
    o.seed = req_.seed;
    o.item = item;
    o.threads = req_.threads;
    o.sensor.noise = noise_;
    return o;
  }

  // The rover's belief of a camera's model in the rover frame at the joints, reached by a pan move
  // of sign `approach` (it matters when the calibrated rig carries the pan's backlash).
  CameraModel belief_model(const std::string& cam, const pointing::Joints& j, int approach) const {
    return belief_.model_in_rover(belief_.camera(cam), j.pan, j.tilt, approach);
  }
  CameraModel true_site(const std::string& cam, const pointing::Joints& j, int approach) const {
    return scene_.camera_in_site(cam, j.pan, j.tilt, approach);
  }
  Vec3d to_rover(const Vec3d& site) const { return scene_.rover.site_from_rover.inverse() * site; }
  Vec3d to_site(const Vec3d& rover) const { return scene_.rover.site_from_rover * rover; }

  // A window of the true view at `j` (image coordinates preserved through the subframe).
  GreyWindow render_window(const std::string& cam, const pointing::Joints& j, int approach, const Rect& r,
                           uint64_t item) const {
    const CameraModel sub = subframe(true_site(cam, j, approach), r.x0, r.y0, r.w, r.h);
    const render::Frame f = render::render_frame(world_, sub, options(item));
    return grey_window(f, r.x0, r.y0);
  }

  // Look at the ground `range` metres ahead: the rover's own solver, from the zero pose.
  pointing::Joints look_pose(double range) const {
    const Vec3d ahead_site = to_site(Vec3d(range, 0, 0));
    const Vec3d ground = to_rover(Vec3d(ahead_site.x(), ahead_site.y(), scene_.ground_z(ahead_site.x(), ahead_site.y())));
    const pointing::Result r = pointing::solve_with_backlash(belief_, left_, ground, aim_, scene_.rover.joints, {}, 1).result;
    if (!r.ok()) throw InputError("--ranges", 0, "", "the mast cannot look at the ground " + range_key(range) + " m ahead: " + r.reason);
    return {r.best().pan, r.best().tilt};
  }

  void setup_range(int ri, const pointing::Joints& look) {
    initial_ = look;
    // From the zero pose; a range's look pose is reached anew for every range.
    initial_approach_ = initial_.pan < 0 ? -1 : 1;
    const render::Frame fl = render::render_frame(world_, true_site(left_, initial_, initial_approach_), options(item(ri, 0, 0)));
    const render::Frame fr = render::render_frame(world_, true_site(right_, initial_, initial_approach_), options(item(ri, 0, 1)));
    left0_ = grey_window(fl, 0, 0);
    right0_ = grey_window(fr, 0, 0);
    depth0_ = fl.depth;
    ids0_ = fl.ids;
    ids_right0_ = fr.ids;
  }

  static uint64_t item(int ri, int trial, int stage) {
    return 1 + static_cast<uint64_t>(ri) * 10000000ULL + static_cast<uint64_t>(trial) * 10ULL + static_cast<uint64_t>(stage);
  }

  bool choose_target(int ri, int t, double range, Trial& tr) const {
    const CounterRng rng(stream_key(req_.seed, static_cast<uint64_t>(ri) * 1000003ULL + static_cast<uint64_t>(t), "point/target"));
    const CameraModel left = true_site(left_, initial_, initial_approach_), right = true_site(right_, initial_, initial_approach_);
    const double m = mopt_.half + 6;
    for (int attempt = 0; attempt < 400; ++attempt) {
      const double x = range * (1 + 0.05 * (2 * rng.uniform(attempt, 0) - 1));
      const double y = range * 0.4 * (2 * rng.uniform(attempt, 1) - 1);
      const Vec3d s = to_site(Vec3d(x, y, 0));
      const Vec3d g(s.x(), s.y(), scene_.ground_z(s.x(), s.y()));
      const auto q = camera::project(left, g);
      if (!q || q->x() < m || q->y() < m || q->x() > width_ - 1 - m || q->y() > height_ - 1 - m) continue;
      const Vec2d click(std::round(q->x()), std::round(q->y()));
      const size_t pix = static_cast<size_t>(click.y()) * width_ + static_cast<size_t>(click.x());
      if (!std::isfinite(depth0_[pix])) continue;
      // Natural ground only, as a scientist would pick: the whole patch around the target shows
      // terrain or rock in both images (no board, brick, rover part or sky, no occluding edge).
      if (!natural_patch(ids0_, *q)) continue;
      const auto ray = camera::unproject(left, click);
      if (!ray) continue;
      const Vec3d p = ray->origin + static_cast<double>(depth0_[pix]) * ray->direction;
      const auto qr = camera::project(right, p);
      if (!qr || qr->x() < m || qr->y() < m || qr->x() > width_ - 1 - m || qr->y() > height_ - 1 - m) continue;
      if (!natural_patch(ids_right0_, *qr)) continue;
      tr.click = click;
      tr.target_site = p;
      tr.target_rover = to_rover(p);
      tr.right_truth = *qr;
      return true;
    }
    return false;
  }

  bool natural_patch(const std::vector<uint16_t>& ids, const Vec2d& centre) const {
    const int r = mopt_.half + 3;
    const int cx = static_cast<int>(std::lround(centre.x())), cy = static_cast<int>(std::lround(centre.y()));
    for (int y = cy - r; y <= cy + r; ++y)
      for (int x = cx - r; x <= cx + r; ++x) {
        if (x < 0 || y < 0 || x >= width_ || y >= height_) return false;
        const uint16_t id = ids[static_cast<size_t>(y) * width_ + x];
        if (id == 0) return false;
        const render::Material mat = world_.object(id - 1u).material;
        if (mat != render::Material::terrain && mat != render::Material::rock) return false;
      }
    return true;
  }

  // The epipolar polyline in the right image of a left pixel, from the rover's belief: the left
  // ray's points from r0 to r1 metres projected into the right camera.
  std::vector<Vec2d> epipolar(const pointing::Joints& j, int approach, const Vec2d& left_px, double r0, double r1) const {
    std::vector<Vec2d> line;
    const CameraModel l = belief_model(left_, j, approach), r = belief_model(right_, j, approach);
    const auto ray = camera::unproject(l, left_px);
    if (!ray) return line;
    const int n = 64;
    for (int k = 0; k <= n; ++k) {
      const double range = r0 * std::pow(r1 / r0, static_cast<double>(k) / n);
      const auto q = camera::project(r, ray->origin + range * ray->direction);
      if (q) line.push_back(*q);
    }
    return line;
  }

  std::optional<Vec3d> triangulate(const pointing::Joints& j, int approach, const Vec2d& lpx, const Vec2d& rpx) const {
    const auto a = camera::unproject(belief_model(left_, j, approach), lpx);
    const auto b = camera::unproject(belief_model(right_, j, approach), rpx);
    if (!a || !b) return std::nullopt;
    const auto t = geometry::triangulate_midpoint(a->origin, a->direction, b->origin, b->direction);
    if (!t) return std::nullopt;
    return t->point;
  }

  // The local affine map, in the rover's belief, from left pixels at `from` near `px` to left
  // pixels at `to`, for points at the estimated target's distance along each ray.
  Eigen::Matrix2d predicted_warp(const pointing::Joints& from, int from_approach, const pointing::Joints& to, int to_approach,
                                 const Vec2d& px, const Vec3d& estimate, Vec2d& centre) const {
    const CameraModel a = belief_model(left_, from, from_approach), b = belief_model(left_, to, to_approach);
    const auto ray = camera::unproject(a, px);
    Eigen::Matrix2d m = Eigen::Matrix2d::Identity();
    centre = Vec2d(aim_);
    if (!ray) return m;
    const double dist = (estimate - ray->origin).norm();
    auto f = [&](const Vec2d& q, Vec2d& out) {
      const auto r = camera::unproject(a, q);
      if (!r) return false;
      const auto p = camera::project(b, r->origin + dist * r->direction);
      if (!p) return false;
      out = *p;
      return true;
    };
    Vec2d c, xp, xm, yp, ym;
    if (!f(px, c) || !f(px + Vec2d(1, 0), xp) || !f(px - Vec2d(1, 0), xm) || !f(px + Vec2d(0, 1), yp) ||
        !f(px - Vec2d(0, 1), ym))
      return m;
    centre = c;
    m.col(0) = 0.5 * (xp - xm);
    m.col(1) = 0.5 * (yp - ym);
    return m;
  }

  // Renders the left view at the stage's joints around the aim pixel, measures the landing by
  // exact projection and by detection of the clicked patch.
  GreyWindow measure(Stage& st, const Trial& tr, int ri, int stage) const {
    const auto exact = camera::project(true_site(left_, st.joints, st.approach), tr.target_site);
    if (!exact) {
      st.failure = "the target has no image at the new joints";
      return {};
    }
    st.landing = *exact;
    {
      // The operator clicks the target in the new view: the aim's error, then the nearest pixel.
      const CounterRng rng(stream_key(req_.seed, static_cast<uint64_t>(ri) * 1000003ULL + static_cast<uint64_t>(tr.index),
                                      "point/landing-click"));
      const Vec2d aim = st.landing + click_aim_px_ * Vec2d(rng.normal(2 * stage), rng.normal(2 * stage + 1));
      st.clicked_px = Vec2d(std::round(aim.x()), std::round(aim.y()));
    }
    const Rect r = window_around(aim_, aim_, req_.window / 2.0, width_, height_);
    GreyWindow win = render_window(left_, st.joints, st.approach, r, item(ri, tr.index, stage));
    Vec2d centre;
    const Eigen::Matrix2d warp = predicted_warp(initial_, initial_approach_, st.joints, st.approach, tr.click, st.estimate, centre);
    const double search = std::max(2.0, req_.window / 2.0 - mopt_.half - 5);
    const MatchResult m = match_patch(left0_, tr.click, win, warp, {centre}, search, detect_opt_);
    st.detected = m.ok;
    st.detected_ncc = m.ncc;
    if (m.ok) {
      st.detected_px = m.pixel;
    } else {
      st.detection_failure = m.reason;
    }
    st.ok = true;
    return win;
  }

  // Triangulate, point, render, measure. `right_px` is the right correspondence of `click_px`.
  void point_and_measure(Stage& st, const Trial& tr, int ri, int stage, const pointing::Joints& from, int from_approach,
                         const Vec2d& click_px, const Vec2d& right_px, GreyWindow* view) const {
    st.right_px = right_px;
    const auto p = triangulate(from, from_approach, click_px, right_px);
    if (!p) {
      st.failure = "the rays do not meet in front of the cameras";
      return;
    }
    st.estimate = *p;
    // The rover's own solver; with a calibrated backlash it picks the side of the lost motion its
    // move will end on.
    const pointing::Result r = pointing::solve_with_backlash(belief_, left_, *p, aim_, scene_.rover.joints, from, from_approach).result;
    if (!r.ok()) {
      st.failure = "pointing: " + r.reason;
      return;
    }
    st.joints = {r.best().pan, r.best().tilt};
    st.approach = rover::approach_after(from_approach, from.pan, st.joints.pan);
    GreyWindow w = measure(st, tr, ri, stage);
    if (view) *view = std::move(w);
  }

  Trial run_trial(int ri, int t, double range) const {
    Trial tr;
    tr.range_index = ri;
    tr.index = t;
    tr.have_target = choose_target(ri, t, range, tr);
    if (!tr.have_target) {
      tr.failure = "no target point visible in both images";
      return tr;
    }
    const bool truth = req_.correspondence == Correspondence::truth;
    // First pointing.
    Vec2d right_px = tr.right_truth;
    if (!truth) {
      const MatchResult m = match_patch(left0_, tr.click, right0_, Eigen::Matrix2d::Identity(),
                                        epipolar(initial_, initial_approach_, tr.click, 0.8, 200), 3.0, mopt_);
      if (!m.ok) {
        tr.first.failure = "stereo match: " + m.reason;
        return tr;
      }
      right_px = m.pixel;
    }
    GreyWindow view1;
    point_and_measure(tr.first, tr, ri, 2, initial_, initial_approach_, tr.click, right_px, &view1);
    if (!tr.first.ok) return tr;

    // Second pointing, from the new view: the landing measurement is the new click.
    Vec2d click2 = tr.first.landing;
    Vec2d right2 = Vec2d::Zero();
    if (truth) {
      const auto q = camera::project(true_site(right_, tr.first.joints, tr.first.approach), tr.target_site);
      if (!q) {
        tr.second.failure = "the target has no image in the right camera at the new joints";
        return tr;
      }
      right2 = *q;
    } else {
      if (!tr.first.detected) {
        tr.second.failure = "no detection to re-click: " + tr.first.detection_failure;
        return tr;
      }
      click2 = tr.first.detected_px;
      const double est = (tr.first.estimate - belief_model(left_, tr.first.joints, tr.first.approach).c()).norm();
      const std::vector<Vec2d> band = epipolar(tr.first.joints, tr.first.approach, click2, 0.5 * est, 3 * est);
      if (band.empty()) {
        tr.second.failure = "no epipolar band in the right image";
        return tr;
      }
      Vec2d lo = band[0], hi = band[0];
      for (const Vec2d& p : band) {
        lo = lo.cwiseMin(p);
        hi = hi.cwiseMax(p);
      }
      const Rect r = window_around(lo, hi, mopt_.half + 8, width_, height_);
      if (r.w < 2 * mopt_.half + 12 || r.h < 2 * mopt_.half + 12) {
        tr.second.failure = "the epipolar band leaves the right image";
        return tr;
      }
      const GreyWindow rwin = render_window(right_, tr.first.joints, tr.first.approach, r, item(ri, t, 3));
      const MatchResult m = match_patch(view1, click2, rwin, Eigen::Matrix2d::Identity(), band, 3.0, mopt_);
      if (!m.ok) {
        tr.second.failure = "stereo match: " + m.reason;
        return tr;
      }
      right2 = m.pixel;
    }
    point_and_measure(tr.second, tr, ri, 4, tr.first.joints, tr.first.approach, click2, right2, nullptr);
    return tr;
  }

  json stage_json(const Stage& s) const {
    if (!s.ok && s.failure.empty()) return nullptr;
    json j = {{"ok", s.ok}};
    if (!s.failure.empty()) j["failure"] = s.failure;
    if (!s.ok) return j;
    j["pan_rad"] = s.joints.pan;
    j["tilt_rad"] = s.joints.tilt;
    j["triangulated_rover_m"] = vec_json(s.estimate);
    j["right_px"] = vec_json(s.right_px);
    j["landing_px"] = vec_json(s.landing);
    j["clicked_px"] = vec_json(s.clicked_px);
    j["dx_px"] = s.landing.x() - aim_.x();
    j["dy_px"] = s.landing.y() - aim_.y();
    if (s.detected) {
      j["detected_px"] = vec_json(s.detected_px);
      j["detected_dx_px"] = s.detected_px.x() - aim_.x();
      j["detected_dy_px"] = s.detected_px.y() - aim_.y();
      j["detected_ncc"] = s.detected_ncc;
    } else {
      j["detected_px"] = nullptr;
      j["detection_failure"] = s.detection_failure;
    }
    return j;
  }

  json trial_json(const Trial& t, double range) const {
    json j = {{"range_m", range}, {"trial", t.index}};
    if (!t.have_target) {
      j["failure"] = t.failure;
      return j;
    }
    j["initial"] = {{"pan_rad", initial_.pan}, {"tilt_rad", initial_.tilt}};
    j["target_site_m"] = vec_json(t.target_site);
    j["target_rover_m"] = vec_json(t.target_rover);
    j["click_px"] = vec_json(t.click);
    j["right_truth_px"] = vec_json(t.right_truth);
    if (t.first.ok) j["triangulation_error_m"] = (t.first.estimate - t.target_rover).norm();
    j["first"] = stage_json(t.first);
    j["second"] = stage_json(t.second);
    return j;
  }

  const PointingExperimentRequest& req_;
  const scenes::Scene& scene_;
  const rover::Rig& belief_;
  std::string left_, right_;
  render::World world_;
  int width_ = 0, height_ = 0;
  Vec2d aim_{0, 0};
  MatchOptions mopt_, detect_opt_;
  std::vector<pointing::Joints> looks_;  // each range's look pose (header())
  // The current range's initial pose and views.
  pointing::Joints initial_;
  int initial_approach_ = 1;
  bool noise_ = true;  // the sensor's (off only with --noise off)
  double click_aim_px_ = 0;  // the profile's aim σ for a person's click
  GreyWindow left0_, right0_;
  std::vector<float> depth0_;
  std::vector<uint16_t> ids0_, ids_right0_;
};

}  // namespace

// ---- the campaign folder --------------------------------------------------------------------

namespace {

constexpr const char* kPointCampaign = "point experiment";
constexpr const char* kPointCampaignKey = "mastsim_point_experiment";

CampaignFolder pointing_folder(const fs::path& out, json identity) {
  return CampaignFolder(out, std::move(identity), kPointCampaign, kPointCampaignKey, "trials", "trial");
}

// The campaign's identity: the report's settings (every input that changes a result) and the
// hashes of the scene and the calibration folder.
json campaign_identity(const json& header, const scenes::Scene& scene, const std::optional<fs::path>& cal) {
  return {{kPointCampaignKey, 1},
          {"version", kVersion},
          {"scene_hash", hash_hex(hash_bytes(scene.text))},
          {"cal_hash", cal ? json(folder_hash(*cal, "--cal")) : json()},
          {"report", header}};
}

// The report from every trial's record, in the order of the units (range by range): the same
// figures, in the same order of summation, whichever shards ran the trials.
json write_report(const CampaignFolder& folder) {
  const json& h = folder.identity()["report"];
  const size_t per = h["trials_per_range"].get<size_t>();
  const std::vector<json> trials = folder.collect(static_cast<long long>(h["ranges"].size() * per));
  const Vec2d aim = json_vec2(h["aim_px"]);
  json report = h;
  std::vector<std::string> keys;
  LandingPoints first, second, first_det, second_det;
  json all = json::array();
  for (size_t ri = 0; ri < h["ranges"].size(); ++ri) {
    const std::vector<json> of(trials.begin() + static_cast<long>(ri * per), trials.begin() + static_cast<long>((ri + 1) * per));
    const RangeFigures f = range_figures(of, aim);
    const std::string key = range_key(h["ranges"][ri]["range_m"].get<double>());
    keys.push_back(key);
    json fj = f.first_exact.to_json(), sj = f.second_exact.to_json();
    fj["detected"] = f.first_det.to_json();
    sj["detected"] = f.second_det.to_json();
    fj["clicked"] = f.first_click.to_json();
    sj["clicked"] = f.second_click.to_json();
    report["first"][key] = fj;
    report["second"][key] = sj;
    report["failures"][key] = f.failures.empty() ? json::object() : json(f.failures);
    first[key] = f.first;
    second[key] = f.second;
    first_det[key] = f.first_det_points;
    second_det[key] = f.second_det_points;
    for (const json& t : of) all.push_back(t);
  }
  report["paper_table_vi"] = paper_table_vi();
  report["trials"] = std::move(all);
  write_plot(folder.out(), keys, first, second, first_det, second_det);
  write_file_atomic(folder.out() / "report.json", report.dump(1) + "\n");
  return report;
}

}  // namespace

json run_pointing_experiment(const PointingExperimentRequest& req) {
  if (req.trials < 1 || req.trials > 100000) throw InputError("--trials", 0, "", "must be 1 to 100000");
  if (req.ranges.empty()) throw InputError("--ranges", 0, "", "no ranges");
  if (req.spp < 1 || req.spp > 1024) throw InputError("--spp", 0, "", "must be 1 to 1024");
  if (req.patch < 7 || req.patch > 101 || req.patch % 2 == 0) throw InputError("--patch", 0, "", "must be odd, 7 to 101");
  if (req.window < req.patch + 16 || req.window > 2048)
    throw InputError("--window", 0, "", "must be at least the patch plus 16 px, and at most 2048");
  if (req.threads < 0) throw InputError("--threads", 0, "", "must be 0 (all cores) or more");
  if (req.out.empty()) throw InputError("--out", 0, "", "no output folder");
  rover::ErrorProfile profile;
  try {
    profile = rover::make_error_profile(req.noise, req.seed);
  } catch (const std::invalid_argument& e) {
    throw InputError("--noise", 0, req.noise, e.what());
  }
  // The true rover under the error profile, after the camera calibration (rocky8: the mast's
  // mechanics and the cameras' mount shift); the rover's belief never has them.
  const scenes::Scene scene = session_scene(load_scene_or_default(req.scene), "pointing", profile, req.seed);
  std::string base = req.camera;
  if (base.size() > 5 && base.compare(base.size() - 5, 5, "_left") == 0) base.resize(base.size() - 5);
  const std::string left = base + "_left", right = base + "_right";
  pointing_camera(scene.rover.rig, left, "--camera");
  pointing_camera(scene.rover.rig, right, "--camera");
  rover::Rig belief = belief_rig(scene, req.cal);
  // A rover's kinematic model has no mechanics, even the true rig's; a calibrated rig keeps only
  // the pan backlash its calibration fitted (calib::load_calibration).
  if (!req.cal) belief.mechanics = {};
  pointing_camera(belief, left, "--cal");
  pointing_camera(belief, right, "--cal");
  if (!scene.rover.rig.camera(left).model.has_size()) throw InputError("--camera", 0, "", "the left camera has no image size");
  if (fs::exists(req.out) && !fs::is_directory(req.out)) throw InputError("--out", 0, "", req.out.string() + " exists and is not a folder");
  Experiment e(req, scene, belief, profile, left, right);
  const CampaignFolder folder = pointing_folder(req.out, campaign_identity(e.header(), scene, req.cal));
  folder.check();
  const int written = e.run(folder, req.shard);
  folder.create();
  if (req.shard.n > 1)
    return {{"shard", std::to_string(req.shard.k) + "/" + std::to_string(req.shard.n)}, {"trials_written", written}};
  return write_report(folder);
}

json merge_pointing_experiment(const fs::path& out) {
  const CampaignFolder folder = CampaignFolder::open(out, kPointCampaign, kPointCampaignKey, "trials", "trial");
  const json& h = folder.identity()["report"];
  if (!h.is_object() || !h["ranges"].is_array() || !h["trials_per_range"].is_number_integer() || !h["aim_px"].is_array())
    throw InputError((out / "campaign.json").string(), 0, "report", "damaged: not a point experiment's campaign");
  return write_report(folder);
}

std::string table_vi_text(const json& report) {
  const json paper = paper_table_vi();
  auto num = [](const json& j, const char* k) {
    return j.contains(k) && j[k].is_number() ? fmt("%7.3f", j[k].get<double>()) : std::string("      -");
  };
  auto small = [](const json& j, const char* k) {
    return j.contains(k) && j[k].is_number() ? fmt("%9.2g", j[k].get<double>()) : std::string("        -");
  };
  std::string out;
  out += "Table VI: camera pointing rms pixel errors (" + report.value("camera", std::string()) + ", " +
         report.value("rig", std::string()) + " rig, " + report.value("correspondence", std::string()) +
         " correspondences)\n";
  out += "                 mastsim (exact landing)               |  paper (Kim, Ansar, Steele)      | mastsim (detected landing)\n";
  out += "range   n    first dx  first dy  second dx second dy  |  first dx first dy sec dx sec dy | first dx first dy sec dx sec dy\n";
  for (const json& rj : report["ranges"]) {
    const std::string key = range_key(rj["range_m"].get<double>());
    const json& f = report["first"][key];
    const json& s = report["second"][key];
    std::string line = std::string(key.size() < 5 ? 5 - key.size() : 0, ' ') + key + " m" + fmt("%4.0f", f.value("n", 0) * 1.0) + " " + small(f, "rms_dx_px") +
                       " " + small(f, "rms_dy_px") + " " + small(s, "rms_dx_px") + " " + small(s, "rms_dy_px") + "  |";
    if (paper.contains(key)) {
      line += num(paper[key]["first"], "rms_dx_px") + num(paper[key]["first"], "rms_dy_px") +
              num(paper[key]["second"], "rms_dx_px") + num(paper[key]["second"], "rms_dy_px") + "    |";
    } else {
      line += "        -       -      -      -     |";
    }
    line += num(f["detected"], "rms_dx_px") + num(f["detected"], "rms_dy_px") + num(s["detected"], "rms_dx_px") +
            num(s["detected"], "rms_dy_px");
    out += line + "\n";
  }
  // The landing as the paper's operator measured it: a click on the target in the new view.
  if (report.contains("clicked_landing")) {
    out += "clicked landing (integer pixels after " + fmt("%.2g", report["clicked_landing"].value("aim_sigma_px", 0.0)) +
           " px of aim), first dx dy, second dx dy:";
    for (const json& rj : report["ranges"]) {
      const std::string key = range_key(rj["range_m"].get<double>());
      const json& f = report["first"][key];
      const json& s = report["second"][key];
      if (!f.contains("clicked")) continue;
      out += "  " + key + " m" + num(f["clicked"], "rms_dx_px") + num(f["clicked"], "rms_dy_px") + " " +
             num(s["clicked"], "rms_dx_px") + num(s["clicked"], "rms_dy_px");
    }
    out += "\n";
  }
  return out;
}

}  // namespace mastsim::harness
