#include "harness/handoff_run.hpp"

#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <tuple>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "calib/calibration_files.hpp"
#include "camera/move.hpp"
#include "core/atomic_file.hpp"
#include "core/error.hpp"
#include "core/hash.hpp"
#include "core/version.hpp"
#include "handoff/handoff.hpp"
#include "harness/campaign.hpp"
#include "harness/dataset.hpp"
#include "harness/handoff_dataset.hpp"
#include "harness/handoff_score.hpp"
#include "harness/render_job.hpp"
#include "io/csv.hpp"
#include "io/dataset_reader.hpp"
#include "io/image_io.hpp"
#include "io/json.hpp"
#include "render/renderer.hpp"
#include "rover/error_profile.hpp"
#include "scenes/plan.hpp"

namespace mastsim::harness {

namespace fs = std::filesystem;
using camera::CameraModel;
using camera::Vec2d;
using geometry::Vec3d;
using nlohmann::json;

const std::vector<std::string>& handoff_methods() {
  static const std::vector<std::string> m = {"geometric", "ncc-warped", "ncc-warped-fused", "ncc-warped-oracle", "ncc", "ecc"};
  return m;
}

std::vector<std::string> parse_handoff_methods(const std::string& spec) {
  if (spec == "all") return handoff_methods();
  std::vector<std::string> out;
  size_t pos = 0;
  while (true) {
    const size_t comma = spec.find(',', pos);
    const std::string m = spec.substr(pos, comma == std::string::npos ? std::string::npos : comma - pos);
    if (std::find(handoff_methods().begin(), handoff_methods().end(), m) == handoff_methods().end())
      throw InputError("--method", 0, "", "'" + m + "' is not geometric, ncc-warped, ncc-warped-fused, ncc-warped-oracle, ncc, ecc or all");
    if (std::find(out.begin(), out.end(), m) == out.end()) out.push_back(m);
    if (comma == std::string::npos) break;
    pos = comma + 1;
  }
  return out;
}

void check_perturb(const std::string& perturb) {
  if (perturb != "none" && perturb != "paper") throw InputError("--perturb", 0, "", "'" + perturb + "' is not none or paper");
}

rover::Rig perturb_rig(const rover::Rig& rig, const std::string& next_pair, const std::string& perturb) {
  check_perturb(perturb);
  if (perturb == "none") return rig;
  // The paper (section V) measured geometric handoff biases of about 1.5 px (Pancam→Navcam) and
  // 2 px (Navcam→Hazcam), traced to reference-frame discrepancies between the calibrations. The
  // next pair is turned as a whole about its left camera's centre, in its mount frame, by a
  // rotation that moves image points by about that much at the image centre: Navcam (f ≈ 1280 px)
  // 0.8 mrad yaw and 0.9 mrad pitch (1.2 mrad: 1.5 px); Hazcam (f ≈ 307 px) 4.6 mrad yaw and
  // 4.6 mrad pitch (6.5 mrad: 2.0 px).
  const bool haz = next_pair.rfind("hazcam", 0) == 0;
  const double yaw = haz ? 4.6e-3 : 0.8e-3, pitch = haz ? 4.6e-3 : 0.9e-3;
  rover::Rig out = rig;
  const CameraModel& left = rig.camera(next_pair + "_left").model;
  const geometry::Rigid3 turn = [&] {
    geometry::Rigid3 r;
    r.rotation = (Eigen::AngleAxisd(yaw, Vec3d::UnitZ()) * Eigen::AngleAxisd(pitch, Vec3d::UnitY())).toRotationMatrix();
    r.translation = left.c() - r.rotation * left.c();
    return r;
  }();
  for (rover::RigCamera& c : out.cameras)
    if (c.name == next_pair + "_left" || c.name == next_pair + "_right") c.model = camera::move_model(c.model, turn);
  return out;
}

namespace handoff_run_detail {

struct Target {
  std::string id, kind, item;
  Vec2d left{0, 0}, right{0, 0};
};

std::vector<Target> read_targets(const fs::path& path, const io::Dataset& ds) {
  std::vector<Target> out;
  std::map<std::string, int> seen;
  io::read_csv(
      path, {"target", "kind", "left_u", "left_v", "right_u", "right_v"},
      [&](int line, const std::vector<std::string>& f) {
        Target t;
        t.id = f[0];
        t.kind = f[1];
        if (t.id.empty()) throw InputError(path.string(), line, "target", "empty");
        if (!seen.emplace(t.id, line).second) throw InputError(path.string(), line, "target", "'" + t.id + "' appears twice");
        t.item = t.id.substr(0, t.id.find('/'));
        bool known = false;
        for (const io::DatasetItem& it : ds.items) known |= it.id == t.item;
        if (!known) throw InputError(path.string(), line, "target", "item '" + t.item + "' is not in the dataset");
        t.left = {io::csv_double(path, line, "left_u", f[2]), io::csv_double(path, line, "left_v", f[3])};
        t.right = {io::csv_double(path, line, "right_u", f[4]), io::csv_double(path, line, "right_v", f[5])};
        out.push_back(std::move(t));
      },
      true);
  return out;
}

match::GreyWindow load_grey(const fs::path& p) {
  const io::ImageU16 im = io::read_image_u16(p, 1);
  match::GreyWindow g;
  g.width = im.width;
  g.height = im.height;
  g.v.assign(im.data.begin(), im.data.end());
  return g;
}

std::string num(double x) { return std::isfinite(x) ? io::csv_number(x) : ""; }

struct Row {
  std::string target, camera;
  std::optional<Vec2d> uv;
  std::string status;
  double score = std::nan("");
  double time_us = std::nan("");
};

std::string csv(const std::vector<Row>& rows, bool timing) {
  std::string s = "target,camera,u,v,status,score,time_us\n";
  for (const Row& r : rows) {
    s += r.target + "," + r.camera + "," + (r.uv ? num(r.uv->x()) : "") + "," + (r.uv ? num(r.uv->y()) : "") + "," + r.status +
         "," + num(r.score) + "," + (timing ? num(std::round(r.time_us * 10) / 10) : "") + "\n";
  }
  return s;
}

double micros(std::chrono::steady_clock::time_point a) {
  return std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - a).count();
}

bool in_image(const Vec2d& q, const CameraModel& m) {
  return q.x() >= -0.5 && q.y() >= -0.5 && q.x() <= m.width - 0.5 && q.y() <= m.height - 0.5;
}

}  // namespace handoff_run_detail

namespace handoff_run_detail {

struct RunResult {
  std::map<std::string, std::vector<Row>> rows;
  std::vector<double> stereo_ms;
  std::string from, to;
  size_t targets = 0;
  // The geometric prediction's spread expected from the current points' own error alone:
  // per next camera, the mean of J Σ Jᵀ over the targets (Σ: the triangulation's covariance).
  std::map<std::string, Eigen::Matrix2d> propagated;
  std::map<std::string, int> propagated_n;
  double click_sigma_px = 0;
};

// Every method over every target of the dataset (the work of `handoff run`, without writing).
RunResult run_methods(const HandoffRunRequest& req) {
  namespace d = handoff_run_detail;
  const io::Dataset ds = io::read_dataset(req.dataset);
  const fs::path ident_path = req.dataset / "dataset.json";
  const json ident = io::read_json_file(ident_path);
  if (!ident.contains("handoff"))
    throw InputError(ident_path.string(), 0, "handoff", "not a handoff dataset (made with --plan handoff-pancam-navcam or handoff-navcam-hazcam)");
  const std::string from = ident["handoff"].value("from", ""), to = ident["handoff"].value("to", "");
  const std::vector<d::Target> targets = d::read_targets(req.dataset / "targets.csv", ds);
  // The current points' own error: integer clicks are uniform within ±0.5 px (σ = 1/√12 px per
  // axis); detected and exact points are taken as exact here.
  const double click_sigma = ident["handoff"].value("clicks", "integer") == "integer" ? 1 / std::sqrt(12.0) : 0.0;
  std::map<std::string, Eigen::Matrix2d> propagated;
  std::map<std::string, int> propagated_n;
  const scenes::Scene scene = load_scene_or_default(req.scene);
  if (ident["scene"].value("hash", "") != hash_hex(hash_bytes(scene.text)))
    throw InputError(req.scene ? req.scene->string() : std::string("<default scene>"), 0, "SCENE",
                     "the dataset was made from another scene ('" + ident["scene"].value("name", "") + "'): give that scene file with --scene");
  rover::Rig belief = req.cal ? calib::load_calibration(*req.cal, scene.rover.rig) : scene.rover.rig;
  const std::string cl = from + "_left", cr = from + "_right", nl = to + "_left", nr = to + "_right";
  if (!req.true_part.empty()) {
    // A hybrid: one pair's true models (and the true mast with a masthead pair) in the calibrated rig.
    const rover::Rig& truth = scene.rover.rig;
    const std::string base = req.true_part == "current" ? from : to;
    for (rover::RigCamera& c : belief.cameras)
      if (c.name == base + "_left" || c.name == base + "_right") c = truth.camera(c.name);
    if (truth.camera(base + "_left").mount == rover::Mount::masthead) belief.mast = truth.mast;
  }
  belief = perturb_rig(belief, to, req.perturb);
  for (const std::string& c : {cl, cr, nl, nr}) {
    try {
      belief.camera(c);
    } catch (const std::invalid_argument& e) {
      throw InputError(req.cal ? req.cal->string() : ident_path.string(), 0, "camera", e.what());
    }
  }
  bool oracle = false;
  for (const std::string& m : req.methods) oracle |= m == "ncc-warped-oracle";
  // The oracle's depth: the true scene rendered at the plan's true joints (never truth/).
  std::optional<scenes::Plan> plan;
  if (oracle) plan = scenes::load_plan(ident["plan"].value("name", ""), scene);
  std::map<std::string, std::vector<d::Row>> rows;
  std::vector<double> stereo_ms;
  const bool tty = req.progress && ::isatty(STDERR_FILENO);
  for (const io::DatasetItem& item : ds.items) {
    std::vector<const d::Target*> mine;
    for (const d::Target& t : targets)
      if (t.item == item.id) mine.push_back(&t);
    if (mine.empty()) continue;
    std::map<std::string, match::GreyWindow> img;
    for (const std::string& c : {cl, cr, nl, nr}) img[c] = d::load_grey(ds.image_path(item, c));
    auto model = [&](const std::string& c) {
      const auto [pan, tilt] = item.joints(c);  // a re-pointed pair's own readings
      return belief.model_in_rover(belief.camera(c), pan, tilt);
    };
    const CameraModel mcl = model(cl), mcr = model(cr), mnl = model(nl), mnr = model(nr);
    // The next cameras' ray tables, once per item (every target's warped template uses them).
    std::optional<camera::RayTable> rays[2], current_rays;
    for (const std::string& m : req.methods)
      if (m == "ncc-warped" || m == "ncc-warped-fused" || m == "ncc-warped-oracle") {
        rays[0].emplace(mnl);
        rays[1].emplace(mnr);
        if (std::find(req.methods.begin(), req.methods.end(), "ncc-warped-fused") != req.methods.end()) current_rays.emplace(mcl);
        break;
      }
    std::unique_ptr<render::World> world;
    std::optional<scenes::PlanItem> truth_item;
    scenes::Scene item_scene;
    std::map<std::string, int> truth_approach;  // per next camera
    if (oracle) {
      for (size_t i = 0; i < plan->items.size(); ++i)
        if (plan->items[i].id == item.id) {
          truth_item = plan->items[i];
          for (const std::string& c : {nl, nr}) truth_approach[c] = pan_approach(*plan, i, c);
        }
      if (!truth_item) throw InputError(ident_path.string(), 0, "plan", "item '" + item.id + "' is not in the plan");
      // The true rover of the dataset's session and error profile (the oracle renders what the
      // cameras saw).
      item_scene = session_scene(scenes::scene_for_item(scene, *truth_item), plan->session,
                                 rover::make_error_profile(ds.profile, ds.seed), ds.seed);
      const auto [pan, tilt] = truth_item->joints(nl);
      world = std::make_unique<render::World>(item_scene, item_scene.camera_in_site(nl, pan, tilt, truth_approach.at(nl)).c());
    }
    for (const d::Target* t : mine) {
      if (tty) std::fprintf(stderr, "\rhandoff run: %s", t->id.c_str());
      const auto t0 = std::chrono::steady_clock::now();
      const handoff::Triangulation tri = handoff::triangulate_optimal(mcl, mcr, t->left, t->right, click_sigma);
      std::optional<Vec2d> pred[2];
      std::string geo_status[2] = {"no_triangulation", "no_triangulation"};
      const CameraModel* next[2] = {&mnl, &mnr};
      const std::string names[2] = {nl, nr};
      if (tri.ok)
        for (int s = 0; s < 2; ++s) {
          pred[s] = camera::project(*next[s], tri.point);
          geo_status[s] = !pred[s] ? "behind_camera" : !d::in_image(*pred[s], *next[s]) ? "outside_image" : "ok";
        }
      const double geo_us = d::micros(t0);
      if (tri.ok && click_sigma > 0)
        for (int s = 0; s < 2; ++s) {
          if (geo_status[s] != "ok") continue;
          // ∂(u, v)/∂X by central differences (1e-6 of the range: truncation and rounding both far
          // below the propagated spread).
          Eigen::Matrix<double, 2, 3> J;
          const double step = 1e-6 * std::max(1.0, (tri.point - next[s]->c()).norm());
          bool ok = true;
          for (int k = 0; k < 3 && ok; ++k) {
            Vec3d dp = Vec3d::Zero();
            dp[k] = step;
            const auto a = camera::project(*next[s], tri.point + dp), b = camera::project(*next[s], tri.point - dp);
            ok = a && b;
            if (ok) J.col(k) = (*a - *b) / (2 * step);
          }
          if (!ok) continue;
          auto& acc = propagated[names[s]];
          if (propagated_n[names[s]]++ == 0) acc.setZero();
          acc += J * tri.covariance * J.transpose();
        }
      std::optional<handoff::StereoPatch> stereo, current_stereo;
      double target_stereo_ms = 0;  // the stereo this target needs: the next pair's, and the current pair's (fused)
      for (const std::string& m : req.methods) {
        for (int s = 0; s < 2; ++s) {
          d::Row row{t->id, names[s], pred[s], geo_status[s], std::nan(""), geo_us / 2};
          if (m == "geometric" || geo_status[s] != "ok") {
            if (m != "geometric" && geo_status[s] == "ok") row.status = "no_prediction";
            rows[m].push_back(row);
            continue;
          }
          handoff::Source src{&img[cl], mcl, t->left};
          handoff::RefineOptions opt;
          // The two pairs' depth sensitivities at the target (the curvature stage's rule).
          opt.next_disparity_per_m = handoff::disparity_per_metre(mnl, mnr, tri.point);
          opt.current_disparity_per_m = handoff::disparity_per_metre(mcl, mcr, tri.point);
          handoff::RefineOptions exact_depth = opt;
          exact_depth.smooth_depth = false;  // the oracle's depth is exact: nothing to smooth
          handoff::Refined r;
          const auto t1 = std::chrono::steady_clock::now();
          if (m == "ncc-warped" || m == "ncc-warped-fused") {
            if (!stereo) {
              const auto ts = std::chrono::steady_clock::now();
              stereo.emplace(mnl, mnr, img[nl], img[nr], tri.point, opt.half + static_cast<int>(opt.search_px) + 4);
              target_stereo_ms += d::micros(ts) / 1000;
            }
            // The fused variant's current-pair stereo, over the footprint the refinement asks
            // about (built on the first call for the target; its time is the stereo's, not the
            // refinement's).
            double current_stereo_us = 0;
            const handoff::FootprintPoints current_points = [&](const std::vector<Vec2d>& where, const std::vector<Vec3d>& near) {
              std::vector<Vec3d> pts;
              if (!current_stereo) {
                const auto ts = std::chrono::steady_clock::now();
                Vec2d half(0, 0);
                for (const Vec2d& q : where) half = half.cwiseMax((q - t->left).cwiseAbs());
                auto side = [](double v) { return static_cast<int>(std::ceil(std::min(v + 4, 400.0))); };
                current_stereo.emplace(mcl, mcr, img[cl], img[cr], tri.point, side(half.x()), side(half.y()),
                                       handoff::footprint_disparity_spread(tri.point, mcl.c(), near));
                current_stereo_us = d::micros(ts);
                target_stereo_ms += current_stereo_us / 1000;
              }
              if (!current_stereo->ok()) return pts;
              camera::Ray ray;
              for (const Vec2d& q : where)
                if (current_rays->lookup(q.x(), q.y(), ray))
                  if (const auto x = current_stereo->point(0, ray)) pts.push_back(*x);
              return pts;
            };
            const auto t2 = std::chrono::steady_clock::now();
            if (!stereo->ok()) {
              r.status = "no_depth";
              r.pixel = *pred[s];
            } else {
              r = handoff::refine_warped(src, *next[s], img[names[s]], *pred[s],
                                         [&](const Vec2d&, const camera::Ray& ray) { return stereo->point(s, ray); }, opt, &*rays[s],
                                         m == "ncc-warped-fused" ? &current_points : nullptr);
            }
            row.time_us = d::micros(t2) - current_stereo_us;
          } else if (m == "ncc-warped-oracle") {
            // The true next camera's pixel rays over the template, rendered for depth; the
            // points are taken into the rover frame the belief uses.
            const int n = 2 * opt.half + 1;
            const Vec2d corner = *pred[s] - Vec2d(opt.half, opt.half);
            const auto [pan, tilt] = truth_item->joints(names[s]);
            const CameraModel truth_site = item_scene.camera_in_site(names[s], pan, tilt, truth_approach.at(names[s]));
            const render::Frame f =
                render::render_frame(*world, camera::subframe(truth_site, corner.x(), corner.y(), n, n), depth_probe_options());
            const geometry::Rigid3 rover_from_site = item_scene.rover.site_from_rover.inverse();
            const auto t2 = std::chrono::steady_clock::now();
            r = handoff::refine_warped(
                src, *next[s], img[names[s]], *pred[s],
                [&](const Vec2d& q, const camera::Ray&) -> std::optional<Vec3d> {
                  const Vec2d o = q - corner;
                  const int x = static_cast<int>(std::lround(o.x())), y = static_cast<int>(std::lround(o.y()));
                  if (x < 0 || y < 0 || x >= n || y >= n) return std::nullopt;
                  const float dep = f.depth[static_cast<size_t>(y) * n + x];
                  const auto ray = camera::unproject(truth_site, corner + Vec2d(x, y));
                  if (!std::isfinite(dep) || !ray) return std::nullopt;
                  return rover_from_site * (ray->origin + static_cast<double>(dep) * ray->direction);
                },
                exact_depth, &*rays[s]);
            row.time_us = d::micros(t2);
          } else if (m == "ncc") {
            r = handoff::refine_ncc(src, img[names[s]], *pred[s], opt);
            row.time_us = d::micros(t1);
          } else {
            r = handoff::refine_ecc(src, img[names[s]], *pred[s], opt);
            row.time_us = d::micros(t1);
          }
          row.uv = r.pixel.allFinite() ? std::optional<Vec2d>(r.pixel) : std::nullopt;
          row.status = r.status;
          row.score = r.evidence.score;
          if (std::getenv("MASTSIM_HANDOFF_DEBUG") && !r.detail.empty())
            std::fprintf(stderr, "handoff %s %s %s: %s %s\n", m.c_str(), t->id.c_str(), names[s].c_str(), r.status.c_str(), r.detail.c_str());
          rows[m].push_back(row);
          if (req.after_call) req.after_call();
        }
      }
      if (target_stereo_ms > 0) stereo_ms.push_back(target_stereo_ms);
    }
  }
  if (tty) std::fprintf(stderr, "\n");
  for (auto& [cam, m] : propagated) m /= propagated_n[cam];
  return {std::move(rows), std::move(stereo_ms), from, to, targets.size(), propagated, propagated_n, click_sigma};
}

}  // namespace handoff_run_detail

json run_handoff(const HandoffRunRequest& req) {
  namespace d = handoff_run_detail;
  if (req.out.empty()) throw InputError("--out", 0, "", "no output folder");
  d::RunResult res = d::run_methods(req);
  const auto& rows = res.rows;
  auto& stereo_ms = res.stereo_ms;
  const std::string& from = res.from;
  const std::string& to = res.to;
  fs::create_directories(req.out);
  for (const std::string& m : req.methods) {
    const auto it = rows.find(m);
    write_file_atomic(req.out / (m + ".csv"), d::csv(it == rows.end() ? std::vector<d::Row>{} : it->second, req.timing));
  }
  std::sort(stereo_ms.begin(), stereo_ms.end());
  json run = {{"software", std::string("mastsim ") + kVersion},
              {"dataset", req.dataset.string()},
              {"from", from},
              {"to", to},
              {"targets", res.targets},
              {"methods", req.methods},
              {"rig", req.cal ? "calibrated" : "true (oracle)"},
              {"cal", req.cal ? json(req.cal->string()) : json()},
              {"perturb", req.perturb},
              {"click_sigma_px", res.click_sigma_px},
              {"geometric_propagated_sigma_px", [&] {
                 json j = json::object();
                 for (const auto& [cam, m] : res.propagated)
                   j[cam] = {{"sigma_px", {std::sqrt(m(0, 0)), std::sqrt(m(1, 1))}}, {"n", res.propagated_n.at(cam)}};
                 return j;
               }()},
              {"stereo_ms", stereo_ms.empty() || !req.timing ? json() : json{{"n", stereo_ms.size()}, {"median", stereo_ms[stereo_ms.size() / 2]},
                                                             {"max", stereo_ms.back()}}}};
  write_file_atomic(req.out / "run.json", run.dump(1) + "\n");
  return run;
}

MatchTemplatePeer::MatchTemplatePeer(int template_px, int window_px)
    : img_(window_px, window_px, CV_32F), tpl_(template_px, template_px, CV_32F) {
  cv::randu(img_, 0, 255);
  img_(cv::Rect((window_px - template_px) / 2, (window_px - template_px) / 2, template_px, template_px)).copyTo(tpl_);
}

double MatchTemplatePeer::time() {
  const auto t0 = std::chrono::steady_clock::now();
  cv::matchTemplate(img_, tpl_, res_, cv::TM_CCOEFF_NORMED);
  return handoff_run_detail::micros(t0);
}

json matchtemplate_peer_us(int template_px, int window_px) {
  const int cv_threads = cv::getNumThreads();
  cv::setNumThreads(1);
  MatchTemplatePeer peer(template_px, window_px);
  std::vector<double> mt;
  for (int k = 0; k < 400; ++k) mt.push_back(peer.time());
  cv::setNumThreads(cv_threads);
  std::sort(mt.begin(), mt.end());
  return json{{"n", mt.size()}, {"median", mt[mt.size() / 2]}, {"p95", mt[std::min(mt.size() - 1, (mt.size() * 95) / 100)]}};
}

json bench_handoff(const HandoffBenchRequest& req) {
  namespace d = handoff_run_detail;
  if (req.repeats < 1 || req.repeats > 100) throw InputError("--repeats", 0, "", "must be 1 to 100");
  // One core, as the figures are stated.
  const int cv_threads = cv::getNumThreads();
  cv::setNumThreads(1);
  fs::path dataset = req.dataset ? *req.dataset : fs::path();
  fs::path tmp;
  if (!req.dataset) {
    // A small dataset of the handoff: its first two items at 4 spp.
    std::string t = (fs::temp_directory_path() / "mastsim_bench_handoff_XXXXXX").string();
    if (!::mkdtemp(t.data())) throw std::runtime_error("cannot create a temporary folder");
    tmp = t;
    const scenes::Scene scene = load_scene_or_default(std::nullopt);
    json p = json::parse(scenes::load_plan("handoff-" + req.from + "-" + req.to, scene).text);
    p["name"] = "bench-handoff";
    p["spp"] = 4;
    p["items"] = json::array({p["items"][0], p["items"][1]});
    write_file_atomic(tmp / "plan.json", p.dump(1) + "\n");
    DatasetRequest dr;
    dr.plan = (tmp / "plan.json").string();
    dr.out = tmp / "D";
    generate_dataset(dr);
    dataset = dr.out;
  }
  HandoffRunRequest rr;
  rr.dataset = dataset;
  rr.methods = {"geometric", "ncc-warped", "ncc-warped-fused", "ncc", "ecc"};
  std::map<std::string, std::map<std::string, double>> best;  // method -> row key -> min µs
  std::vector<double> stereo_best;
  // The peer, interleaved: one matchTemplate after every method call, each call's time the
  // fastest over the repeats (the calls come in the same order every repeat), like the methods'.
  MatchTemplatePeer peer_calls(31, 71);
  std::vector<double> peer_best, peer_run;
  rr.after_call = [&] { peer_run.push_back(peer_calls.time()); };
  for (int k = 0; k < req.repeats; ++k) {
    peer_run.clear();
    const d::RunResult r = d::run_methods(rr);
    if (peer_best.empty()) peer_best = peer_run;
    for (size_t i = 0; i < peer_run.size() && i < peer_best.size(); ++i) peer_best[i] = std::min(peer_best[i], peer_run[i]);
    for (const auto& [m, rows] : r.rows)
      for (const d::Row& row : rows) {
        if (row.status != "ok" && m != "geometric") continue;
        const std::string key = row.target + "|" + row.camera;
        const auto it = best[m].find(key);
        best[m][key] = it == best[m].end() ? row.time_us : std::min(it->second, row.time_us);
      }
    if (stereo_best.empty()) stereo_best = r.stereo_ms;
    for (size_t i = 0; i < r.stereo_ms.size() && i < stereo_best.size(); ++i) stereo_best[i] = std::min(stereo_best[i], r.stereo_ms[i]);
  }
  auto stats = [](std::vector<double> v) {
    if (v.empty()) return json{{"n", 0}, {"median", nullptr}, {"p95", nullptr}};
    std::sort(v.begin(), v.end());
    return json{{"n", v.size()}, {"median", v[v.size() / 2]}, {"p95", v[std::min(v.size() - 1, (v.size() * 95) / 100)]}};
  };
  json methods = json::object();
  for (const auto& [m, by] : best) {
    std::vector<double> v;
    for (const auto& [key, us] : by) v.push_back(us);
    methods[m] = stats(v);
    methods[m]["unit"] = "us per call (min over repeats), ok results";
  }
  // The peer anchor in the same run: OpenCV matchTemplate of 31x31 in 71x71 (TM_CCOEFF_NORMED).
  const json peer = stats(peer_best);
  cv::setNumThreads(cv_threads);
  json out = {{"benchmark", "handoff"},
              {"software", std::string("mastsim ") + kVersion},
              {"handoff", req.from + " -> " + req.to},
              {"dataset", req.dataset ? json(req.dataset->string()) : json("generated: first two items at 4 spp")},
              {"threads", 1},
              {"template_px", 31},
              {"search_px", 8},
              {"repeats", req.repeats},
              {"methods_us", methods},
              {"stereo_ms", stats(stereo_best)},
              {"peer_matchtemplate_31_in_71_us", peer}};
  for (const std::string m : {"ncc-warped", "ncc-warped-fused"}) {
    if (!methods.contains(m) || !methods[m]["median"].is_number() || !peer["median"].is_number()) continue;
    std::string key = m + "_over_matchtemplate";
    std::replace(key.begin(), key.end(), '-', '_');
    out[key] = methods[m]["median"].get<double>() / peer["median"].get<double>();
  }
  if (!tmp.empty()) {
    std::error_code ec;
    fs::remove_all(tmp, ec);
  }
  return out;
}

namespace handoff_run_detail {

constexpr const char* kCampaign = "handoff experiment";
constexpr const char* kCampaignKey = "mastsim_handoff_experiment";

// The experiment's identity (campaign.json): every input that changes its results. Its units are
// its dataset's items, which the dataset records itself (R/dataset/items/).
CampaignFolder experiment_folder(const HandoffExperimentRequest& req, const scenes::Scene& scene) {
  const json id = {{kCampaignKey, 1},
                   {"version", kVersion},
                   {"scene", req.scene ? json(req.scene->string()) : json()},
                   {"scene_hash", hash_hex(hash_bytes(scene.text))},
                   {"from", req.from},
                   {"to", req.to},
                   {"repoint", req.repoint},
                   {"cal", req.cal ? json(req.cal->string()) : json()},
                   {"cal_hash", req.cal ? json(folder_hash(*req.cal, "--cal")) : json()},
                   {"trials", req.trials},
                   {"seed", req.seed},
                   {"noise", req.noise},
                   {"profile", req.profile},
                   {"clicks", req.clicks},
                   {"perturb", req.perturb},
                   {"spp", req.spp},
                   {"timing", req.timing}};
  return CampaignFolder(req.out, id, kCampaign, kCampaignKey, "dataset", "item");
}

// The experiment; `merge`: its shards have written the dataset's items, which are checked and the
// dataset finished instead of rendered.
json experiment(const HandoffExperimentRequest& req, bool merge) {
  if (req.out.empty()) throw InputError("--out", 0, "", "no output folder");
  if (req.trials < 0 || req.trials > 1000) throw InputError("--trials", 0, "", "must be 0 (the plan's) to 1000");
  std::string plan_name = "handoff-" + req.from + "-" + req.to;
  if (plan_name != "handoff-pancam-navcam" && plan_name != "handoff-navcam-hazcam")
    throw InputError("--from", 0, "", "the handoffs are --from pancam --to navcam and --from navcam --to hazcam");
  if (req.repoint) {
    if (req.to != "navcam") throw InputError("--repoint", 0, "", "re-points the Navcam (--from pancam --to navcam); the Hazcams are body-mounted");
    plan_name += "-repointed";
  }
  parse_clicks(req.clicks);
  check_perturb(req.perturb);
  if (fs::exists(req.out) && !fs::is_directory(req.out)) throw InputError("--out", 0, "", req.out.string() + " is not a folder");
  const scenes::Scene scene = load_scene_or_default(req.scene);
  const CampaignFolder folder = experiment_folder(req, scene);
  folder.check();
  folder.create();
  std::string plan = plan_name;
  if (req.trials > 0) {
    // The built-in plan with req.trials rock and terrain points per item, kept beside the dataset.
    json p = json::parse(scenes::load_plan(plan_name, scene).text);
    p["handoff"]["rock_points"] = req.trials;
    p["handoff"]["terrain_points"] = req.trials;
    fs::create_directories(req.out);
    write_file_atomic(req.out / "plan.json", p.dump(1) + "\n");
    plan = (req.out / "plan.json").string();
  }
  DatasetRequest dr;
  dr.scene = req.scene;
  dr.plan = plan;
  dr.out = req.out / "dataset";
  dr.seed = req.seed;
  dr.noise = req.noise;
  dr.profile = req.profile;
  dr.spp = req.spp;
  dr.clicks = req.clicks;
  dr.threads = req.threads;
  dr.progress = req.progress;
  dr.resume = true;
  dr.shard = req.shard;
  if (merge) {
    merge_dataset(dr.out);
  } else {
    const DatasetSummary sum = generate_dataset(dr);
    if (req.shard.n > 1) return {{"shard", std::to_string(req.shard.k) + "/" + std::to_string(req.shard.n)}, {"items_written", sum.written}};
  }
  HandoffRunRequest rr;
  rr.dataset = dr.out;
  rr.scene = req.scene;
  rr.cal = req.cal;
  rr.methods = handoff_methods();
  rr.perturb = req.perturb;
  rr.timing = req.timing;
  rr.out = req.out / "predictions";
  rr.progress = req.progress;
  run_handoff(rr);
  std::vector<fs::path> preds;
  for (const std::string& m : rr.methods) preds.push_back(rr.out / (m + ".csv"));
  json report = score_handoff(dr.out, preds, req.out);
  {
    // What integer clicks alone spread the geometric handoff by (the triangulation's covariance
    // for σ = 1/√12 px, through the next camera), beside the measured σ.
    const json run = io::read_json_file(rr.out / "run.json");
    report["geometric_propagated_sigma_px"] = run["geometric_propagated_sigma_px"];
    write_file_atomic(req.out / "report.json", report.dump(1) + "\n");
  }
  if (req.cal) {
    // The error budget of the geometric handoff: the same targets with the true rig (what the
    // image points alone cause), with one pair's true models put back into the calibrated rig,
    // and with the calibrated rig; the differences are what each calibration contributes.
    const fs::path bdir = req.out / "budget";
    std::vector<fs::path> files;
    for (const auto& [name, cal, part] : {std::tuple<std::string, bool, std::string>{"true-rig", false, ""},
                                         {"true-current-pair", true, "current"},
                                         {"true-next-pair", true, "next"},
                                         {"calibrated", true, ""}}) {
      HandoffRunRequest b = rr;
      b.methods = {"geometric"};
      b.cal = cal ? req.cal : std::nullopt;
      b.true_part = part;
      b.perturb = "none";
      b.timing = false;
      b.out = bdir / name;
      run_handoff(b);
      fs::rename(b.out / "geometric.csv", bdir / (name + ".csv"));
      files.push_back(bdir / (name + ".csv"));
    }
    const json budget = score_handoff(dr.out, files, bdir);
    json summary = json::object();
    for (const auto& m : budget["methods_order"]) {
      for (auto it = budget["methods"][m.get<std::string>()].begin(); it != budget["methods"][m.get<std::string>()].end(); ++it) {
        const json& c = it.value();
        // n_scored says why a statistic is null: no target within the scorer's failure bound.
        summary[m.get<std::string>()][it.key()] = {{"median_px", c["median_px"]}, {"p95_px", c["p95_px"]}, {"max_px", c["max_px"]},
                                                   {"bias_px", c["bias_px"]}, {"sigma_px", c["sigma_px"]},
                                                   {"n", c["n"]}, {"n_scored", c["n_scored"]}, {"tape", nullptr}};
        for (const auto& bin : c["by"]["kind"])
          if (bin.value("kind", "") == "tape") summary[m.get<std::string>()][it.key()]["tape"] = bin;
      }
    }
    report["error_budget"] = {{"meaning", "geometric handoff with the true rig (image points and encoders only), with the "
                                          "true models of the current pair (and mast) or of the next pair put back into the "
                                          "calibrated rig, and with the calibrated rig (budget/report.json has every figure)"},
                              {"variants", summary}};
    write_file_atomic(req.out / "report.json", report.dump(1) + "\n");
  }
  return report;
}

}  // namespace handoff_run_detail

json run_handoff_experiment(const HandoffExperimentRequest& req) { return handoff_run_detail::experiment(req, false); }

HandoffExperimentRequest handoff_experiment_request(const fs::path& out) {
  namespace d = handoff_run_detail;
  const CampaignFolder folder = CampaignFolder::open(out, d::kCampaign, d::kCampaignKey, "dataset", "item");
  const json& id = folder.identity();
  HandoffExperimentRequest req;
  try {
    if (id["scene"].is_string()) req.scene = id["scene"].get<std::string>();
    if (id["cal"].is_string()) req.cal = id["cal"].get<std::string>();
    req.from = id.at("from").get<std::string>();
    req.to = id.at("to").get<std::string>();
    req.repoint = id.at("repoint").get<bool>();
    req.trials = id.at("trials").get<int>();
    req.seed = id.at("seed").get<uint64_t>();
    req.noise = id.at("noise").get<bool>();
    req.profile = id.at("profile").get<std::string>();
    req.clicks = id.at("clicks").get<std::string>();
    req.perturb = id.at("perturb").get<std::string>();
    req.spp = id.at("spp").get<int>();
    req.timing = id.at("timing").get<bool>();
  } catch (const json::exception& e) {
    throw InputError((out / "campaign.json").string(), 0, "campaign", std::string("damaged: ") + e.what());
  }
  req.out = out;
  req.progress = true;
  // The scene and the calibration the shards used must still be the same files.
  const json now = d::experiment_folder(req, load_scene_or_default(req.scene)).identity();
  for (const char* k : {"scene_hash", "cal_hash"})
    if (now[k] != id[k])
      throw InputError((out / "campaign.json").string(), 0, k,
                       std::string("the ") + (k[0] == 's' ? "scene file" : "calibration folder") + " has changed since the shards ran");
  return req;
}

json merge_handoff_experiment(const fs::path& out) { return handoff_run_detail::experiment(handoff_experiment_request(out), true); }

std::string handoff_paper_text(const json& report, const std::string& from, const std::string& to) {
  // Section V: geometric handoff at most 2.5 px (Pancam→Navcam) and 4 px (Navcam→Hazcam), biases
  // about 1.5 and 2 px; NCC refinement with the warped template "on the order of 1 px".
  const bool pn = from == "pancam";
  std::string out = "Handoff " + from + " -> " + to + "   (paper, section V: geometric max " + (pn ? "2.5" : "4") +
                    " px, bias ~" + (pn ? "1.5" : "2") + " px; NCC refinement ~1 px)\n";
  out += "method              camera          n  median    p95    max   |bias|  fail%  flagged\n";
  auto f = [](const json& j, const char* k) {
    char b[32];
    if (!j.contains(k) || !j[k].is_number()) return std::string("     -");
    std::snprintf(b, sizeof b, "%6.3f", j[k].get<double>());
    return std::string(b);
  };
  for (const auto& m : report.value("methods_order", json::array())) {
    const std::string name = m.get<std::string>();
    for (auto it = report["methods"][name].begin(); it != report["methods"][name].end(); ++it) {
      const json& c = it.value();
      if (!c.is_object() || !c.contains("median_px")) continue;
      char line[256];
      double bias = std::nan("");
      if (c.contains("bias_px") && c["bias_px"].is_array()) bias = std::hypot(c["bias_px"][0].get<double>(), c["bias_px"][1].get<double>());
      const double fr = c.value("failure_rate", json()).is_number() ? c["failure_rate"].get<double>() * 100 : -1;
      char bias_text[32] = "     -";
      if (std::isfinite(bias)) std::snprintf(bias_text, sizeof bias_text, "%6.3f", bias);
      std::snprintf(line, sizeof line, "%-19s %-13s %4d %s %s %s  %s  %5.1f  %s\n", name.c_str(), it.key().c_str(),
                    c.value("n", 0), f(c, "median_px").c_str(), f(c, "p95_px").c_str(), f(c, "max_px").c_str(), bias_text, fr,
                    c.value("flagged_share", json()).is_number() ? std::to_string(c["flagged_share"].get<double>()).substr(0, 5).c_str() : "-");
      out += line;
    }
  }
  bool clicks_header = false;
  for (const auto& m : report.value("methods_order", json::array())) {
    const std::string name = m.get<std::string>();
    for (auto it = report["methods"][name].begin(); it != report["methods"][name].end(); ++it) {
      if (!it.value().is_object() || !it.value().contains("against_person_clicks")) continue;
      const json& c = it.value()["against_person_clicks"];
      if (!clicks_header) out += "the paper's way: against a person's click on the tapes in the next camera (n, median, max, |bias|), px:\n";
      clicks_header = true;
      char bias_text[32] = "     -";
      if (c["bias_px"].is_array()) std::snprintf(bias_text, sizeof bias_text, "%6.3f", std::hypot(c["bias_px"][0].get<double>(), c["bias_px"][1].get<double>()));
      char line[256];
      std::snprintf(line, sizeof line, "  %-18s %-13s %4d %s %s %s\n", name.c_str(), it.key().c_str(), c.value("n", 0),
                    f(c, "median_px").c_str(), f(c, "max_px").c_str(), bias_text);
      out += line;
    }
  }
  if (report.contains("error_budget")) {
    out += "error budget, geometric (all targets: median / max, |bias|; tapes: median / p95), px:\n";
    for (auto v = report["error_budget"]["variants"].begin(); v != report["error_budget"]["variants"].end(); ++v)
      for (auto c = v.value().begin(); c != v.value().end(); ++c) {
        const json& x = c.value();
        const json& tape = x["tape"];
        char line[256];
        const double b = x["bias_px"].is_array() ? std::hypot(x["bias_px"][0].get<double>(), x["bias_px"][1].get<double>()) : std::nan("");
        std::snprintf(line, sizeof line, "  %-18s %-13s %s / %s  %6.3f   %s / %s\n", v.key().c_str(), c.key().c_str(),
                      f(x, "median_px").c_str(), f(x, "max_px").c_str(), b, tape.is_object() ? f(tape, "median_px").c_str() : "     -",
                      tape.is_object() ? f(tape, "p95_px").c_str() : "     -");
        out += line;
      }
  }
  return out;
}

}  // namespace mastsim::harness
