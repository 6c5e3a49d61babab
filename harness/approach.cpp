#include "harness/approach.hpp"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <memory>
#include <set>

#include <Eigen/Eigenvalues>

#include "calib/calibration_files.hpp"
#include "camera/move.hpp"
#include "core/atomic_file.hpp"
#include "core/error.hpp"
#include "core/hash.hpp"
#include "core/random.hpp"
#include "core/version.hpp"
#include "geometry/rotation.hpp"
#include "handoff/handoff.hpp"
#include "harness/handoff_dataset.hpp"
#include "harness/handoff_run.hpp"
#include "harness/plot.hpp"
#include "harness/render_job.hpp"
#include "io/csv.hpp"
#include "io/image_io.hpp"
#include "io/json.hpp"
#include "pointing/pointing.hpp"
#include "render/renderer.hpp"
#include "render/world.hpp"
#include "rover/error_profile.hpp"
#include "scenes/scene.hpp"
#include "tracking/tracker.hpp"

namespace mastsim::harness {

namespace fs = std::filesystem;
using camera::CameraModel;
using camera::Vec2d;
using geometry::Rigid3;
using geometry::Vec3d;
using json = nlohmann::json;
using match::GreyWindow;

void check_ablation(const std::string& a) {
  if (a != "none" && a != "no-tracking" && a != "no-handoff" && a != "geometric-handoff" && a != "own-stereo" && a != "oracle-depth" &&
      a != "oracle-surface")
    throw InputError("--ablation", 0, "",
                     "'" + a + "' is not one of none, no-tracking, no-handoff, geometric-handoff, own-stereo, oracle-depth, oracle-surface");
}

namespace approach_detail {

constexpr double kPi = 3.14159265358979323846;

// ---- the rover's navigation error (docs/approach.md, "Pose estimate") -------------------------
// The paper's 2 % of the distance travelled, read as its eq. 3 reads it (a 3σ figure added to 3σ
// stereo errors): over the paper's 10 m, the believed position's horizontal error is 20 cm (3σ
// of its length). Two random walks in the distance driven make it:
//  - heading: the executed turn differs from the commanded one by N(0, kHeadingQ·d): 1° (3σ)
//    after 10 m, a gyro-aided odometer's drift;
//  - position: the executed move differs from the commanded one along and across the track by
//    N(0, kPositionQ·d) each (wheel slip, uneven ground), which with the heading walk's cross-
//    track error (variance kHeadingQ·D³/3) gives the 20 cm.
constexpr double kNav3SigmaAt10m = 0.20;
constexpr double kHeadingQ = (1.0 * kPi / 180 / 3) * (1.0 * kPi / 180 / 3) / 10;  // rad² per m
constexpr double kPositionQ =
    ((kNav3SigmaAt10m / 3) * (kNav3SigmaAt10m / 3) - kHeadingQ * 1000 / 3) / (2 * 10);  // m² per m, per axis

// Wheel contacts of a six-wheel rocker-bogie of Rocky8's size (rover frame, metres): the true
// pose's pitch, roll and height are the least-squares plane through the ground under them.
const Vec3d kWheels[6] = {{0.35, -0.30, 0}, {0.35, 0.30, 0}, {0, -0.32, 0}, {0, 0.32, 0}, {-0.35, -0.30, 0}, {-0.35, 0.30, 0}};

// The start range's spread about --start-range (uniform, ±): half a metre is a Navcam disparity
// pixel at 10 m and many Pancam ones.
constexpr double kStartJitterM = 0.5;

// The template a tracked step keeps for the thumbnails (pixels around the tracked point).
constexpr int kThumbHalf = 15;
// Side of the window of the active pair rendered at each step, centred on the prediction.
constexpr int kWindow = 288;
// A step whose status is not lost but whose tracked pixel is this far from the truth counts as
// an unflagged loss: the tracker followed something else without noticing.
constexpr double kUnflaggedLossPx = 3;

struct Pose2 {
  double x = 0, y = 0, yaw = 0;
};

Rigid3 pose_on_terrain(const scenes::Scene& scene, const Pose2& p) {
  // z = a + b·x + c·y over the wheel contacts in the yaw-aligned frame.
  Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
  Eigen::Vector3d rhs = Eigen::Vector3d::Zero();
  const double c = std::cos(p.yaw), s = std::sin(p.yaw);
  for (const Vec3d& w : kWheels) {
    const double sx = p.x + c * w.x() - s * w.y(), sy = p.y + s * w.x() + c * w.y();
    const Eigen::Vector3d row(1, w.x(), w.y());
    A += row * row.transpose();
    rhs += row * scene.ground_z(sx, sy);
  }
  const Eigen::Vector3d k = A.ldlt().solve(rhs);
  // Rover x forward along the slope: a point (x, 0, 0) sits at z = -sin(pitch)·x; (0, y, 0) at
  // z = sin(roll)·y (after the pitch: to first order, exact for the small slopes of a drivable
  // ground).
  const double pitch = -std::atan(k[1]), roll = std::atan(k[2]);
  return {geometry::rot_z(p.yaw) * geometry::rot_y(pitch) * geometry::rot_x(roll), Vec3d(p.x, p.y, k[0])};
}

// x with two decimals, and a unit when given.
std::string fmt2(double x, const char* unit = "") {
  char b[48];
  std::snprintf(b, sizeof b, "%.2f%s", x, unit);
  return b;
}

// A handoff's refined pair must triangulate consistently: over 30 approaches the consistent ones
// had an rms reprojection residual of 0.035 px in median and 0.18 px at most, while a left point
// that slid 1.7 px on a rock (an unflagged handoff, then a drift of 5 px) had 0.89 px.
constexpr double kMaxHandoffPairRmsPx = 0.5;

json v2(const Vec2d& v) { return json::array({v.x(), v.y()}); }
json v3(const Vec3d& v) { return json::array({v.x(), v.y(), v.z()}); }
Vec3d to_v3(const json& j) { return {j.at(0).get<double>(), j.at(1).get<double>(), j.at(2).get<double>()}; }
json num_or_null(double x) { return std::isfinite(x) ? json(x) : json(); }

double millis(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

// Pixels per radian near the image centre.
double focal_px(const CameraModel& m) {
  const Vec2d c((m.width - 1) / 2.0, (m.height - 1) / 2.0);
  const auto a = camera::unproject(m, c), b = camera::unproject(m, c + Vec2d(1, 0));
  if (!a || !b) return 1000;
  return 1 / std::acos(std::clamp(a->direction.dot(b->direction), -1.0, 1.0));
}

// What one view of the active pair holds: the image (a window or a full frame), the rover's
// belief of the camera's model (rover frame of its step) and the target in it.
struct View {
  GreyWindow image;
  CameraModel model;
  Vec2d pixel{0, 0};
};

class Simulation {
 public:
  Simulation(const ApproachRequest& req, const scenes::Scene& scene, const rover::Rig& belief, const rover::ErrorProfile& profile)
      : req_(req), base_(scene), belief_(belief), profile_(profile) {
    // The true rover of the approach session (the profile's mechanics and mount shifts).
    truth_ = session_scene(base_, "approach", profile_, req_.seed);
  }

  json run_trial(int trial) {
    trial_ = trial;
    drive_rng_ = CounterRng(stream_key(req_.seed, static_cast<uint64_t>(trial), "approach/drive"));
    click_rng_ = CounterRng(stream_key(req_.seed, static_cast<uint64_t>(trial), "approach/click"));
    // Nothing carries over from the previous trial a process ran (a shard runs other trials).
    clicks_ = 0;
    last_range_ = req_.start_range_m;
    last_move_ = 1;
    json out;
    out["trial"] = trial;
    choose_start();
    const Vec3d designated = choose_target();
    out["designated_site_m"] = v3(designated);

    // ---- 10 m: point the first camera at the target, the person's clicks, the first fix ----
    const bool tracking = req_.ablation != "no-tracking";
    active_ = req_.ablation == "no-handoff" ? "navcam" : "pancam";
    true_pose_ = pose_on_terrain(base_, start_);
    true2_ = start_;
    belief2_ = start_;
    belief_pose_ = true_pose_;
    start_belief_ = belief_pose_;
    start_true_ = true_pose_;
    build_world();
    joints_ = {0, 0};
    approach_sign_ = 1;
    const Vec3d designated_rover = true_pose_.inverse() * designated;
    // The no-tracking fixes: each pair's own designation at the start (its left click defines
    // its target, the right is an integer click), carried to the end by dead reckoning.
    json no_tracking;
    for (const char* pair : {"pancam", "navcam", "hazcam"}) no_tracking[pair] = start_fix(pair, designated);
    point_mast(active_ + "_left", designated_rover, "the start");
    const std::string L = active_ + "_left", R = active_ + "_right";
    // The target is what the left click sees (docs/approach.md, "Targets").
    const Vec2d left_click = click(true_model(L), designated, 0.0);
    const auto ray = camera::unproject(true_model(L), left_click);
    if (!ray) throw std::runtime_error("approach: the left click has no ray");
    const render::SurfaceProbe hit = render::probe_surface(*world_, ray->origin, ray->direction, 0);
    if (!hit.hit) throw InputError(target_source(), 0, "target", "the start camera's click on the target sees the sky");
    target_site_ = hit.point;
    out["target_site_m"] = v3(target_site_);
    out["target_object"] = world_->object(hit.id - 1u).name;

    std::vector<json> steps;
    std::vector<json> handoffs;
    std::vector<GreyWindow> thumbs;
    Vec3d estimate = Vec3d::Zero();  // the target in the believed rover frame
    double tracker_ms = 0;
    if (tracking) {
      // The first fix of the tracked pair: the right point refined by matching from the click.
      View l, r;
      l.model = belief_model(L);
      r.model = belief_model(R);
      l.pixel = left_click;
      const Vec2d right_click = click(true_model(R), target_site_, profile_.click_aim_px);
      l.image = render_window(L, l.pixel, 0, 0);
      r.image = render_window(R, right_click, 0, 1);
      const handoff::Triangulation clicked = handoff::triangulate_optimal(l.model, r.model, l.pixel, right_click);
      const double range_guess = clicked.ok ? (clicked.point - l.model.c()).norm() : (target_site_ - true_model(L).c()).norm();
      const auto t0 = std::chrono::steady_clock::now();
      const tracking::Track m =
          tracking::stereo_match(l.image, l.model, l.pixel, r.image, r.model, right_click, range_guess, 4, options(R));
      r.pixel = m.status == tracking::Status::lost ? right_click : m.pixel;
      const handoff::Triangulation tri = handoff::triangulate_optimal(l.model, r.model, l.pixel, r.pixel);
      tracker_ms += millis(t0);
      if (!tri.ok) throw InputError(target_source(), 0, "target", "the start pair cannot triangulate the target: " + tri.reason);
      estimate = tri.point;
      prev_estimate_ = estimate;
      prev_l_ = std::move(l);
      prev_r_ = std::move(r);
      prev_pose_ = belief_pose_;
      json s0 = step_json(0, estimate, m.status == tracking::Status::lost ? "degraded" : tracking::status_name(m.status), m.reason);
      s0["right_designation"] = {{"click_px", v2(right_click)}, {"matched_px", v2(prev_r_.pixel)}, {"status", tracking::status_name(m.status)}};
      steps.push_back(s0);
      thumbs.push_back(thumb(prev_l_));
    } else {
      estimate = no_tracking_estimate(no_tracking["pancam"]);
    }

    // ---- the drive ----
    int step = 0;
    while (true) {
      const double r = std::hypot(estimate.x(), estimate.y());
      // Within a millimetre of the final range is there (the believed motion lands on it up to
      // rounding).
      if (r <= req_.final_range_m + 1e-3) break;
      if (++step > 200) throw std::runtime_error("approach: more than 200 steps");
      double stop = req_.final_range_m;
      for (const double m : {req_.pancam_navcam_m, req_.navcam_hazcam_m})
        if (m < r - 1e-3) stop = std::max(stop, m);
      const double d = std::min(std::max(0.1 * r, 0.25), r - stop);
      const double turn = std::atan2(estimate.y(), estimate.x());
      drive(turn, d, step);
      // The target predicted from the last good step's estimate through the believed motion.
      const Rigid3 next_from_prev = belief_pose_.inverse() * prev_pose_;
      const Vec3d predicted = next_from_prev * prev_estimate_;
      const double planned = r - d;
      if (!tracking) {
        estimate = belief_pose_.inverse() * start_belief_ * no_tracking_start_;
        json s = step_json(step, estimate, "untracked", "");
        s["planned_range_m"] = planned;
        steps.push_back(s);
        continue;
      }
      build_world();
      const std::string Lc = active_ + "_left", Rc = active_ + "_right";
      std::string status = "ok", reason;
      if (active_ != "hazcam") {
        const std::string why = point_mast_soft(Lc, predicted);
        if (!why.empty()) {
          status = "lost";
          reason = why;
        }
      }
      View l, r2;
      l.model = belief_model(Lc);
      r2.model = belief_model(Rc);
      tracking::PairTrack pt;
      double step_ms = 0;
      if (status != "lost") {
        const tracking::Prediction pl = tracking::predict(prev_l_.model, prev_l_.pixel, prev_estimate_, l.model, next_from_prev);
        const tracking::Prediction pr = tracking::predict(prev_r_.model, prev_r_.pixel, prev_estimate_, r2.model, next_from_prev);
        l.image = render_window(Lc, pl.ok ? pl.pixel : centre(l.model), step, 0);
        r2.image = render_window(Rc, pr.ok ? pr.pixel : centre(r2.model), step, 1);
        tracking::PairView pv{&prev_l_.image, &prev_r_.image, prev_l_.model, prev_r_.model, prev_l_.pixel, prev_r_.pixel};
        tracking::PairView nv{&l.image, &r2.image, l.model, r2.model, {}, {}};
        const std::optional<tracking::WarpDepth> depth = oracle_depth(Lc, Rc);
        // The finer pair's view for the warped template's depth (docs/approach.md, "Track"): the
        // Pancams, on the mast the Navcams are pointed with, while the Navcams track. (The Navcams
        // for the Hazcams, the mast pointed at the target, measured worse: 1.25 cm and 84.4 % of
        // the Hazcam's steps within 1 px over 30 approaches, against 1.17 cm and 87.0 %.)
        View fl, fr;
        std::optional<tracking::PairView> fine;
        if (req_.ablation != "own-stereo" && active_ == "navcam" && !depth) {
          fl.model = belief_model("pancam_left");
          fr.model = belief_model("pancam_right");
          const auto ql = camera::project(fl.model, predicted), qr = camera::project(fr.model, predicted);
          if (ql && qr && in_image(*ql, fl.model) && in_image(*qr, fr.model)) {
            fl.image = render_window("pancam_left", *ql, step, 4);
            fr.image = render_window("pancam_right", *qr, step, 5);
            fine = tracking::PairView{&fl.image, &fr.image, fl.model, fr.model, Vec2d(0, 0), Vec2d(0, 0)};
          }
        }
        const auto t0 = std::chrono::steady_clock::now();
        pt = tracking::track_pair_warped(pv, prev_estimate_, nv, next_from_prev, options(Lc), nullptr, depth ? &*depth : nullptr,
                                         fine ? &*fine : nullptr);
        step_ms = millis(t0);
        status = tracking::status_name(pt.status);
        reason = pt.reason;
      }
      tracker_ms += step_ms;
      if (status != "lost") {
        l.pixel = pt.left.pixel;
        r2.pixel = pt.right.pixel;
        estimate = pt.point.point;
        // The template's source is the latest view (MER's VTT updated it at every step too).
        prev_l_ = std::move(l);
        prev_r_ = std::move(r2);
        prev_pose_ = belief_pose_;
        prev_estimate_ = estimate;
      } else {
        // Coast: the estimate is the prediction; the last good view stays the template's source.
        estimate = predicted;
      }
      json s = step_json(step, estimate, status, reason);
      s["planned_range_m"] = planned;
      s["time_ms"] = req_.timing ? json(step_ms) : json();
      if (status != "lost") {
        s["ncc"] = {pt.left.ncc, pt.right.ncc};
        s["triangulation_rms_px"] = pt.point.rms_px;
        thumbs.push_back(thumb(prev_l_));
      }
      // ---- handoff at the milestones ----
      std::string next;
      if (req_.ablation != "no-handoff" && status != "lost") {
        if (active_ == "pancam" && planned <= req_.pancam_navcam_m + 1e-3) next = "navcam";
        if (active_ == "navcam" && planned <= req_.navcam_hazcam_m + 1e-3) next = "hazcam";
      }
      if (!next.empty()) {
        double ms = 0;
        json h = hand_off(next, step, estimate, ms);
        tracker_ms += ms;
        h["time_ms"] = req_.timing ? json(ms) : json();
        s["handoff"] = h;
        handoffs.push_back(h);
        if (h["status"] != "lost") thumbs.push_back(thumb(prev_l_));
      }
      steps.push_back(s);
    }

    // ---- at the final range: the arm's goal ----
    const Vec3d truth_rover = true_pose_.inverse() * target_site_;
    out["final_estimate_rover_m"] = v3(estimate);
    out["final_truth_rover_m"] = v3(truth_rover);
    out["final_error_xyz_m"] = v3(estimate - truth_rover);
    out["final_error_m"] = (estimate - truth_rover).norm();
    out["final_camera"] = tracking ? active_ : "none";
    for (auto& [pair, fix] : no_tracking.items()) {
      if (!fix.value("ok", false)) continue;
      const Vec3d x0 = to_v3(fix["start_estimate_rover_m"]);
      const Vec3d t0 = to_v3(fix["target_start_rover_m"]);
      const Vec3d est = belief_pose_.inverse() * start_belief_ * x0;
      const Vec3d tru = true_pose_.inverse() * start_true_ * t0;
      fix["final_error_xyz_m"] = v3(est - tru);
      fix["final_error_m"] = (est - tru).norm();
    }
    if (!tracking) {
      // Dead reckoning from the Pancam fix: the trial's result is that fix's (its own target).
      const json& f = no_tracking["pancam"];
      out["final_error_xyz_m"] = f["final_error_xyz_m"];
      out["final_error_m"] = f["final_error_m"];
      out["final_truth_rover_m"] = v3(true_pose_.inverse() * start_true_ * to_v3(f["target_start_rover_m"]));
    }
    out["no_tracking"] = no_tracking;
    out["steps"] = steps;
    out["handoffs"] = handoffs;
    out["tracker_ms"] = req_.timing ? json(tracker_ms) : json();
    out["rover_final_true"] = {true2_.x, true2_.y, true2_.yaw};
    out["rover_final_belief"] = {belief2_.x, belief2_.y, belief2_.yaw};
    thumbs_ = std::move(thumbs);
    return out;
  }

  const std::vector<GreyWindow>& thumbs() const { return thumbs_; }

 private:
  std::string target_source() const { return req_.target_xyz ? "--target-xyz" : "--target"; }

  tracking::TrackOptions options(const std::string& cam) const {
    tracking::TrackOptions o;
    // The search radius: 3σ of the prediction's error from one step's navigation error at the
    // target's range, plus the template's own slack (docs/approach.md).
    const double r = std::max(0.5, last_range_);
    const double sigma = std::sqrt(kPositionQ * last_move_ / (r * r) + kHeadingQ * last_move_);
    o.search_px = std::clamp(3 * sigma * focal_px(belief_model(cam)) + 6, 8.0, 60.0);
    return o;
  }

  // The oracle ablations' depth for the warped templates: what each pixel of the true cameras
  // sees in the true scene, in the rover frame (docs/approach.md, "What limits it").
  std::optional<tracking::WarpDepth> oracle_depth(const std::string& left, const std::string& right) const {
    if (req_.ablation != "oracle-depth" && req_.ablation != "oracle-surface") return std::nullopt;
    tracking::WarpDepth d;
    d.smooth = req_.ablation == "oracle-surface";
    for (int s = 0; s < 2; ++s)
      d.points[s] = [this, m = true_model(s == 0 ? left : right)](const Vec2d& q, const camera::Ray&) -> std::optional<Vec3d> {
        const auto ray = camera::unproject(m, q);
        if (!ray) return std::nullopt;
        const render::SurfaceProbe hit = render::probe_surface(*world_, ray->origin, ray->direction, 0);
        if (!hit.hit) return std::nullopt;
        return true_pose_.inverse() * hit.point;
      };
    return d;
  }

  // ---- drive and poses ----
  void choose_start() {
    const Vec3d tgt = target_guess_site();
    const Vec3d from = base_.rover.site_from_rover.translation;
    Eigen::Vector2d dir(tgt.x() - from.x(), tgt.y() - from.y());
    if (!(dir.norm() > 1e-6)) dir = Eigen::Vector2d(1, 0);
    dir.normalize();
    // The rover origin about start_range from the target, facing it. The range is drawn uniform in
    // ±kStartJitterM per trial: a rover parks about 10 m out, and without it every trial would see
    // the target at the same sub-pixel phase, so a click's rounding, and the stereo disparity's,
    // would be one fixed error instead of a random one.
    const CounterRng rng(stream_key(req_.seed, static_cast<uint64_t>(trial_), "approach/start"));
    const double range = req_.start_range_m + kStartJitterM * (2 * rng.uniform(0) - 1);
    start_ = {tgt.x() - range * dir.x(), tgt.y() - range * dir.y(), std::atan2(dir.y(), dir.x())};
  }

  void drive(double turn, double d, int step) {
    last_move_ = d;
    // The rover's belief: the commanded motion.
    belief2_.yaw += turn;
    belief2_.x += d * std::cos(belief2_.yaw);
    belief2_.y += d * std::sin(belief2_.yaw);
    // The truth: the commanded motion with the random walks' errors.
    const auto u = static_cast<uint64_t>(step);
    true2_.yaw += turn + std::sqrt(kHeadingQ * d) * drive_rng_.normal(u, 0);
    const double along = d + std::sqrt(kPositionQ * d) * drive_rng_.normal(u, 1);
    const double across = std::sqrt(kPositionQ * d) * drive_rng_.normal(u, 2);
    true2_.x += along * std::cos(true2_.yaw) - across * std::sin(true2_.yaw);
    true2_.y += along * std::sin(true2_.yaw) + across * std::cos(true2_.yaw);
    true_pose_ = pose_on_terrain(base_, true2_);
    // The believed pose: odometry in x, y and heading; pitch, roll and height from the IMU and
    // the suspension, taken as exact.
    const Eigen::Matrix3d tilt = geometry::rot_z(-true2_.yaw) * true_pose_.rotation;
    belief_pose_ = {geometry::rot_z(belief2_.yaw) * tilt, Vec3d(belief2_.x, belief2_.y, true_pose_.translation.z())};
  }

  void build_world() {
    scene_now_ = truth_;
    scene_now_.rover.site_from_rover = true_pose_;
    const Vec3d origin = scene_now_.camera_in_site("navcam_left", 0, 0).c();
    world_.reset();
    world_ = std::make_unique<render::World>(scene_now_, origin);
  }

  CameraModel true_model(const std::string& cam) const {
    return scene_now_.camera_in_site(cam, joints_.pan, joints_.tilt, approach_sign_);
  }
  // The rover knows the sign of its last pan move: with a calibrated backlash its belief takes
  // that side of the lost motion (without one the sign changes nothing).
  CameraModel belief_model(const std::string& cam) const {
    return belief_.model_in_rover(belief_.camera(cam), joints_.pan, joints_.tilt, approach_sign_);
  }
  static Vec2d centre(const CameraModel& m) { return {(m.width - 1) / 2.0, (m.height - 1) / 2.0}; }
  static bool in_image(const Vec2d& q, const CameraModel& m) {
    return q.x() >= 0 && q.y() >= 0 && q.x() <= m.width - 1 && q.y() <= m.height - 1;
  }

  void set_joints(const pointing::Joints& j) {
    approach_sign_ = rover::approach_after(approach_sign_, joints_.pan, j.pan);
    joints_ = j;
  }

  // Points the mast camera's image centre at a target in the believed rover frame; InputError
  // when it cannot (at the start: the target is out of reach).
  void point_mast(const std::string& cam, const Vec3d& target_rover, const std::string& when) {
    const std::string why = point_mast_soft(cam, target_rover);
    if (!why.empty()) throw InputError(target_source(), 0, "target", cam + " cannot be pointed at the target at " + when + ": " + why);
  }
  std::string point_mast_soft(const std::string& cam, const Vec3d& target_rover) {
    if (belief_.camera(cam).mount != rover::Mount::masthead) return "";
    const pointing::Result r =
        pointing::solve_with_backlash(belief_, cam, target_rover, std::nullopt, base_.rover.joints, joints_, approach_sign_).result;
    if (!r.ok()) return r.reason;
    set_joints({r.best().pan, r.best().tilt});
    return "";
  }

  // A person's click on the image of `site_point` in a true camera: the aim's error, then the
  // nearest pixel.
  Vec2d click(const CameraModel& true_site_model, const Vec3d& site_point, double aim_px) {
    const auto q = camera::project(true_site_model, site_point);
    if (!q) throw InputError(target_source(), 0, "target", "the target has no image in " + std::string("the start view"));
    const uint64_t k = clicks_++;
    const Vec2d aimed = *q + aim_px * Vec2d(click_rng_.normal(k, 0), click_rng_.normal(k, 1));
    return {std::round(aimed.x()), std::round(aimed.y())};
  }

  GreyWindow render_window(const std::string& cam, const Vec2d& at, int step, int side) {
    const CameraModel m = true_model(cam);
    const int w = std::min(kWindow, m.width), h = std::min(kWindow, m.height);
    const int x0 = std::clamp(static_cast<int>(std::lround(at.x())) - w / 2, 0, m.width - w);
    const int y0 = std::clamp(static_cast<int>(std::lround(at.y())) - h / 2, 0, m.height - h);
    const render::Frame f = render::render_frame(*world_, camera::subframe(m, x0, y0, w, h), render_options(step, side));
    return grey_window(f, x0, y0);
  }
  GreyWindow render_full(const std::string& cam, int step, int side) {
    const render::Frame f = render::render_frame(*world_, true_model(cam), render_options(step, side + 2));
    return grey_window(f, 0, 0);
  }
  render::RenderOptions render_options(int step, int side) const {
    render::RenderOptions o;
    o.spp = req_.spp;
    o.seed = req_.seed;
    o.item = (static_cast<uint64_t>(trial_) << 20) | (static_cast<uint64_t>(step) << 4) | static_cast<uint64_t>(side);
    o.threads = req_.threads;
    o.sensor.noise = profile_.noise;
    return o;
  }

  // ---- targets ----
  // The point the trial aims at before the person clicks: the given point, a scene feature, or a
  // point on the named rock's face seen from the start.
  Vec3d target_guess_site() const {
    if (req_.target_xyz) return *req_.target_xyz;
    const std::string name = req_.target.empty() ? "target" : req_.target;
    for (const scenes::Rock& rk : base_.rocks)
      if (rk.name == name) return rk.site_from_rock.translation;
    for (const scenes::Feature& f : scenes::scene_features(base_))
      if (f.id == name) return f.xyz;
    throw InputError("--target", 0, "target", "'" + name + "' is neither a rock nor a feature of scene '" + base_.name + "'");
  }
  bool target_is_rock() const {
    if (req_.target_xyz) return false;
    const std::string name = req_.target.empty() ? "target" : req_.target;
    for (const scenes::Rock& rk : base_.rocks)
      if (rk.name == name) return true;
    return false;
  }

  Vec3d choose_target() {
    const Vec3d guess = target_guess_site();
    if (!target_is_rock()) return guess;
    // A rock: point the first camera at its centre from the start and draw a pixel of the rock
    // at least kEdge px from its outline (a template there sees the rock only), seeded by trial.
    true_pose_ = pose_on_terrain(base_, start_);
    build_world();
    joints_ = {0, 0};
    approach_sign_ = 1;
    // The Pancam, the finest view, whatever pair then tracks (the person picks the point there).
    const std::string cam = "pancam_left";
    point_mast(cam, true_pose_.inverse() * guess, "the start");
    const CameraModel m = true_model(cam);
    const int w = std::min(kWindow, m.width), h = std::min(kWindow, m.height);
    const Vec2d c = centre(m);
    const int x0 = static_cast<int>(c.x()) - w / 2, y0 = static_cast<int>(c.y()) - h / 2;
    const render::Frame f = render::render_frame(*world_, camera::subframe(m, x0, y0, w, h), depth_probe_options());
    const std::string name = req_.target.empty() ? "target" : req_.target;
    uint16_t id = 0;
    for (size_t k = 0; k < world_->object_count(); ++k)
      if (world_->object(static_cast<unsigned>(k)).name == name) id = world_->object(static_cast<unsigned>(k)).id;
    // Integral image of the rock's mask: a pixel qualifies when its (2·kEdge+1)² box is all rock.
    constexpr int kEdge = 28;
    std::vector<int> sat(static_cast<size_t>(w + 1) * (h + 1), 0);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x)
        sat[static_cast<size_t>(y + 1) * (w + 1) + x + 1] = (f.ids[static_cast<size_t>(y) * w + x] == id ? 1 : 0) +
                                                             sat[static_cast<size_t>(y) * (w + 1) + x + 1] +
                                                             sat[static_cast<size_t>(y + 1) * (w + 1) + x] -
                                                             sat[static_cast<size_t>(y) * (w + 1) + x];
    std::vector<Vec2d> ok;
    const int full = (2 * kEdge + 1) * (2 * kEdge + 1);
    for (int y = kEdge; y + kEdge < h; ++y)
      for (int x = kEdge; x + kEdge < w; ++x) {
        const int a = sat[static_cast<size_t>(y - kEdge) * (w + 1) + x - kEdge], b = sat[static_cast<size_t>(y - kEdge) * (w + 1) + x + kEdge + 1];
        const int cc = sat[static_cast<size_t>(y + kEdge + 1) * (w + 1) + x - kEdge], dd = sat[static_cast<size_t>(y + kEdge + 1) * (w + 1) + x + kEdge + 1];
        if (dd - b - cc + a == full) ok.emplace_back(x0 + x, y0 + y);
      }
    if (ok.empty())
      throw InputError("--target", 0, "target", "rock '" + name + "' shows no pixel " + std::to_string(kEdge) + " px inside its outline in " + cam +
                                                    " from " + fmt2(req_.start_range_m, " m") + " (a target needs a template of the rock alone in every camera)");
    const CounterRng rng(stream_key(req_.seed, static_cast<uint64_t>(trial_), "approach/target"));
    const Vec2d px = ok[std::min(ok.size() - 1, static_cast<size_t>(rng.uniform(0) * static_cast<double>(ok.size())))];
    const auto ray = camera::unproject(m, px);
    const render::SurfaceProbe hit = render::probe_surface(*world_, ray->origin, ray->direction, 0);
    return hit.point;
  }

  // A pair's designation at the start (no-tracking): its left camera pointed at the target (a
  // mast pair) or as it is (the Hazcams), the person's left click defining the target for this
  // pair and an integer right click; the fix triangulated from the clicks.
  json start_fix(const std::string& pair, const Vec3d& designated) {
    json j;
    const std::string L = pair + "_left", R = pair + "_right";
    const Vec3d target_rover = true_pose_.inverse() * designated;
    const std::string why = point_mast_soft(L, target_rover);
    if (!why.empty()) {
      j["ok"] = false;
      j["reason"] = why;
      return j;
    }
    const CameraModel tl = true_model(L), tr = true_model(R);
    const auto ql = camera::project(tl, designated), qr = camera::project(tr, designated);
    if (!ql || !qr || !in_image(*ql, tl) || !in_image(*qr, tr)) {
      j["ok"] = false;
      j["reason"] = "the target is outside " + pair + "'s images at the start";
      return j;
    }
    const Vec2d lc = click(tl, designated, 0.0);
    const auto ray = camera::unproject(tl, lc);
    const render::SurfaceProbe hit = render::probe_surface(*world_, ray->origin, ray->direction, 0);
    const Vec3d tgt = hit.hit ? hit.point : designated;
    const Vec2d rc = click(tr, tgt, profile_.click_aim_px);
    const handoff::Triangulation tri = handoff::triangulate_optimal(belief_model(L), belief_model(R), lc, rc);
    j["ok"] = tri.ok;
    if (!tri.ok) {
      j["reason"] = tri.reason;
      return j;
    }
    j["left_click_px"] = v2(lc);
    j["right_click_px"] = v2(rc);
    j["right_truth_px"] = v2(*camera::project(tr, tgt));
    j["start_estimate_rover_m"] = v3(tri.point);
    j["target_start_rover_m"] = v3(true_pose_.inverse() * tgt);
    j["start_error_m"] = (tri.point - true_pose_.inverse() * tgt).norm();
    j["range_m"] = (tgt - tl.c()).norm();
    return j;
  }

  Vec3d no_tracking_estimate(const json& fix) {
    if (!fix.value("ok", false)) throw InputError(target_source(), 0, "target", "Pancam cannot designate the target at the start: " + fix.value("reason", std::string()));
    no_tracking_start_ = to_v3(fix["start_estimate_rover_m"]);
    prev_estimate_ = no_tracking_start_;
    prev_pose_ = belief_pose_;
    return no_tracking_start_;
  }

  // ---- handoff ----
  json hand_off(const std::string& next, int step, Vec3d& estimate, double& ms) {
    json h;
    h["from"] = active_;
    h["to"] = next;
    h["step"] = step;
    const std::string NL = next + "_left", NR = next + "_right";
    View nl, nr;
    nl.model = belief_model(NL);
    nr.model = belief_model(NR);
    nl.image = render_full(NL, step, 0);
    nr.image = render_full(NR, step, 1);
    const auto t0 = std::chrono::steady_clock::now();
    // Geometric: the current pair's triangulation projected into the next pair.
    const handoff::Triangulation tri = handoff::triangulate_optimal(prev_l_.model, prev_r_.model, prev_l_.pixel, prev_r_.pixel);
    const auto gl = tri.ok ? camera::project(nl.model, tri.point) : std::nullopt;
    const auto gr = tri.ok ? camera::project(nr.model, tri.point) : std::nullopt;
    const auto ql = camera::project(true_model(NL), target_site_), qr = camera::project(true_model(NR), target_site_);
    if (!gl || !gr || !ql || !qr) {
      ms = millis(t0);
      h["status"] = "lost";
      h["reason"] = "the target has no image in the next pair";
      return h;
    }
    h["geometric_px"] = {v2(*gl), v2(*gr)};
    h["truth_px"] = {v2(*ql), v2(*qr)};
    h["geometric_error_px"] = {(*gl - *ql).norm(), (*gr - *qr).norm()};
    Vec2d pl = *gl, pr = *gr;
    std::string status = "ok", reason;
    if (req_.ablation != "geometric-handoff") {
      // The tracker's template size (tracking::TrackOptions::warped_half: smaller templates are
      // less biased by a rock's relief).
      handoff::RefineOptions opt;
      opt.half = tracking::TrackOptions().warped_half;
      opt.curvature = tracking::TrackOptions().warped_curvature;
      opt.tolerance_px = 1e-3;  // the tracker's: the handed-off pixel seeds its next step
      handoff::StereoPatch stereo(nl.model, nr.model, nl.image, nr.image, tri.point, opt.half + static_cast<int>(opt.search_px) + 4);
      handoff::Source src{&prev_l_.image, prev_l_.model, prev_l_.pixel};
      // Navcam->Hazcam: the fused variant (docs/handoff.md). The warp's surface is refitted to the
      // current (Navcam) pair's stereo on the template's footprint: at 2 m a Navcam pixel is a fifth
      // of a Hazcam pixel, and the Hazcam pair's 10 cm baseline leaves its SGBM surface ~1 %
      // off in range, which shifts the warped template by ~1 Hazcam px (measured 1.3 px median).
      const std::optional<tracking::WarpDepth> depth = oracle_depth(NL, NR);
      if (depth) opt.smooth_depth = depth->smooth;
      const bool fused = next == "hazcam" && !depth;
      std::optional<handoff::StereoPatch> current;
      const handoff::FootprintPoints current_points = [&](const std::vector<Vec2d>& where, const std::vector<Vec3d>& near) {
        std::vector<Vec3d> pts;
        if (!current) {
          Vec2d half(0, 0);
          for (const Vec2d& q : where) half = half.cwiseMax((q - prev_l_.pixel).cwiseAbs());
          auto side = [](double v) { return static_cast<int>(std::ceil(std::min(v + 4, 400.0))); };
          current.emplace(prev_l_.model, prev_r_.model, prev_l_.image, prev_r_.image, tri.point, side(half.x()), side(half.y()),
                          handoff::footprint_disparity_spread(tri.point, prev_l_.model.c(), near));
        }
        if (!current->ok()) return pts;
        for (const Vec2d& q : where)
          if (const auto x = current->point(0, q)) pts.push_back(*x);
        return pts;
      };
      std::string st[2];
      for (int s = 0; s < 2; ++s) {
        const Vec2d g = s == 0 ? *gl : *gr;
        handoff::Refined rf;
        if (!depth && !stereo.ok()) {
          rf.status = "no_depth";
          rf.pixel = g;
        } else {
          const handoff::PointSource from_stereo = [&](const Vec2d&, const camera::Ray& ray) { return stereo.point(s, ray); };
          rf = handoff::refine_warped(src, s == 0 ? nl.model : nr.model, s == 0 ? nl.image : nr.image, g,
                                      depth ? depth->points[s] : from_stereo, opt, nullptr, fused ? &current_points : nullptr);
        }
        st[s] = rf.status;
        // A refinement that does not vouch for itself leaves the geometric prediction.
        if (rf.ok()) (s == 0 ? pl : pr) = rf.pixel;
      }
      h["refine_status"] = {st[0], st[1]};
      h["method"] = depth ? "ncc-warped-" + req_.ablation : fused ? "ncc-warped-fused" : "ncc-warped";
      if (st[0] != "ok" || st[1] != "ok") {
        status = "degraded";
        reason = "refinement: " + st[0] + " / " + st[1] + " (the geometric prediction kept where it failed)";
      }
    }
    handoff::Triangulation t2 = handoff::triangulate_optimal(nl.model, nr.model, pl, pr);
    if (t2.ok) h["pair_rms_px"] = t2.rms_px;
    if (t2.ok && t2.rms_px > kMaxHandoffPairRmsPx && (pl != *gl || pr != *gr)) {
      // The two refined points do not see one 3-D point: one of them slid on the surface. The
      // geometric pair is consistent by construction; it is kept, and the handoff says so.
      status = "degraded";
      reason = "the refined pair does not triangulate consistently (rms " + fmt2(t2.rms_px) + " px > " + fmt2(kMaxHandoffPairRmsPx) +
               " px): the geometric prediction kept";
      pl = *gl;
      pr = *gr;
      t2 = handoff::triangulate_optimal(nl.model, nr.model, pl, pr);
    }
    h["handed_px"] = {v2(pl), v2(pr)};
    h["error_px"] = {(pl - *ql).norm(), (pr - *qr).norm()};
    ms = millis(t0);
    if (!t2.ok) {
      h["status"] = "lost";
      h["reason"] = "the next pair cannot triangulate: " + t2.reason;
      return h;
    }
    h["status"] = status;
    h["reason"] = reason;
    nl.pixel = pl;
    nr.pixel = pr;
    prev_l_ = std::move(nl);
    prev_r_ = std::move(nr);
    prev_pose_ = belief_pose_;
    prev_estimate_ = t2.point;
    estimate = t2.point;
    active_ = next;
    return h;
  }

  // ---- records ----
  json step_json(int step, const Vec3d& estimate, const std::string& status, const std::string& reason) {
    json s;
    const Vec3d truth = true_pose_.inverse() * target_site_;
    s["step"] = step;
    s["range_m"] = std::hypot(truth.x(), truth.y());
    s["range_est_m"] = std::hypot(estimate.x(), estimate.y());
    s["camera"] = req_.ablation == "no-tracking" ? std::string("none") : active_;
    s["joints"] = {joints_.pan, joints_.tilt};
    s["status"] = status;
    if (!reason.empty()) s["reason"] = reason;
    s["target_true_rover_m"] = v3(truth);
    s["target_est_rover_m"] = v3(estimate);
    s["error_m"] = (estimate - truth).norm();
    s["rover_true"] = {true2_.x, true2_.y, true2_.yaw};
    s["rover_belief"] = {belief2_.x, belief2_.y, belief2_.yaw};
    last_range_ = std::hypot(estimate.x(), estimate.y());
    if (req_.ablation != "no-tracking") {
      const std::string L = active_ + "_left", R = active_ + "_right";
      const auto ql = camera::project(true_model(L), target_site_), qr = camera::project(true_model(R), target_site_);
      s["truth_px"] = {ql ? v2(*ql) : json(), qr ? v2(*qr) : json()};
      if (status != "lost") {
        s["tracked_px"] = {v2(prev_l_.pixel), v2(prev_r_.pixel)};
        s["pixel_error_px"] = ql ? num_or_null((prev_l_.pixel - *ql).norm()) : json();
        s["right_pixel_error_px"] = qr ? num_or_null((prev_r_.pixel - *qr).norm()) : json();
      } else {
        s["pixel_error_px"] = json();
      }
    }
    return s;
  }

  GreyWindow thumb(const View& v) const {
    GreyWindow t;
    t.width = t.height = 2 * kThumbHalf + 1;
    t.v.assign(static_cast<size_t>(t.width) * t.height, 0);
    for (int y = 0; y < t.height; ++y)
      for (int x = 0; x < t.width; ++x) {
        double val = 0;
        if (match::sample_bicubic(v.image, v.pixel.x() + x - kThumbHalf, v.pixel.y() + y - kThumbHalf, val))
          t.v[static_cast<size_t>(y) * t.width + x] = static_cast<float>(val);
      }
    return t;
  }

  const ApproachRequest& req_;
  const scenes::Scene& base_;
  const rover::Rig& belief_;
  rover::ErrorProfile profile_;
  scenes::Scene truth_, scene_now_;
  std::unique_ptr<render::World> world_;
  int trial_ = 0;
  CounterRng drive_rng_{0}, click_rng_{0};
  uint64_t clicks_ = 0;
  Pose2 start_, true2_, belief2_;
  Rigid3 true_pose_, belief_pose_, start_belief_, start_true_;
  pointing::Joints joints_;
  int approach_sign_ = 1;
  std::string active_ = "pancam";
  Vec3d target_site_ = Vec3d::Zero();
  // The last good view of the active pair (the template's source), its believed pose and the
  // target estimate in its frame.
  View prev_l_, prev_r_;
  Rigid3 prev_pose_;
  Vec3d prev_estimate_ = Vec3d::Zero();
  Vec3d no_tracking_start_ = Vec3d::Zero();
  double last_range_ = 10, last_move_ = 1;
  std::vector<GreyWindow> thumbs_;
};


// ---- the campaign: identity, trials, report ------------------------------------------------

// The paper's Table I (cm, 3σ) and the cameras' figures it assumes.
struct PaperRow {
  const char* pair;
  double stereo_10m_cm, no_tracking_cm, tracking_cm;
};
constexpr PaperRow kTableI[3] = {{"pancam", 9.7, 22.2, 1.5}, {"navcam", 38.8, 43.7, 3.9}, {"hazcam", 202.2, 203.2, 10.1}};

json campaign_json(const ApproachRequest& req, const scenes::Scene& scene) {
  json c;
  c["mastsim_approach"] = 1;
  c["version"] = kVersion;
  c["scene"] = {{"name", scene.name}, {"hash", hash_hex(hash_bytes(scene.text))}};
  c["target"] = req.target_xyz ? json() : json(req.target.empty() ? "target" : req.target);
  c["target_xyz"] = req.target_xyz ? v3(*req.target_xyz) : json();
  c["trials"] = req.trials;
  c["seed"] = req.seed;
  c["rig"] = req.cal ? "calibrated" : "true";
  c["cal_hash"] = req.cal ? json(folder_hash(*req.cal, "--cal")) : json();
  c["noise"] = req.noise;
  c["ablation"] = req.ablation;
  c["spp"] = req.spp;
  c["ranges_m"] = {{"start", req.start_range_m}, {"pancam_navcam", req.pancam_navcam_m}, {"navcam_hazcam", req.navcam_hazcam_m}, {"final", req.final_range_m}};
  c["timing"] = req.timing;
  c["start_jitter_m"] = kStartJitterM;
  c["navigation"] = {{"heading_q_rad2_per_m", kHeadingQ}, {"position_q_m2_per_m", kPositionQ},
                     {"3sigma_at_10m_m", kNav3SigmaAt10m},
                     {"what", "random walks in the distance driven: heading N(0, q d) per move, position N(0, q d) along and across"}};
  return c;
}

fs::path trial_path(const fs::path& out, int t) {
  char b[32];
  std::snprintf(b, sizeof b, "trial_%04d.json", t);
  return out / "trials" / b;
}

double rms(const std::vector<double>& v) {
  double s = 0;
  for (const double x : v) s += x * x;
  return v.empty() ? std::nan("") : std::sqrt(s / static_cast<double>(v.size()));
}
double mean(const std::vector<double>& v) {
  double s = 0;
  for (const double x : v) s += x;
  return v.empty() ? std::nan("") : s / static_cast<double>(v.size());
}
double quantile(std::vector<double> v, double q) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const double pos = q * static_cast<double>(v.size() - 1);
  const size_t i = static_cast<size_t>(pos);
  const double f = pos - static_cast<double>(i);
  return i + 1 < v.size() ? v[i] * (1 - f) + v[i + 1] * f : v[i];
}
json stats(const std::vector<double>& v) {
  if (v.empty()) return json();
  return {{"n", v.size()}, {"median", quantile(v, 0.5)}, {"p95", quantile(v, 0.95)}, {"max", *std::max_element(v.begin(), v.end())},
          {"rms", rms(v)}};
}

// The 3σ ellipse of 2-D points (x, y), as a closed polyline.
std::vector<plot::Point> ellipse(const std::vector<plot::Point>& pts, double k) {
  std::vector<plot::Point> out;
  if (pts.size() < 3) return out;
  Eigen::Vector2d m = Eigen::Vector2d::Zero();
  for (const auto& p : pts) m += p;
  m /= static_cast<double>(pts.size());
  Eigen::Matrix2d c = Eigen::Matrix2d::Zero();
  for (const auto& p : pts) c += (p - m) * (p - m).transpose();
  c /= static_cast<double>(pts.size() - 1);
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(c);
  for (int i = 0; i <= 72; ++i) {
    const double a = 2 * kPi * i / 72;
    const Eigen::Vector2d u(std::cos(a) * std::sqrt(std::max(0.0, es.eigenvalues()[0])),
                            std::sin(a) * std::sqrt(std::max(0.0, es.eigenvalues()[1])));
    out.push_back(m + k * es.eigenvectors() * u);
  }
  return out;
}

void write_plots(const fs::path& out, const json& trials, const json& report) {
  const bool tracking = report["ablation"] != "no-tracking";
  // Top view of the first trials: true and believed rover positions (site frame: east right,
  // north up).
  {
    plot::ScatterPlot p;
    p.title = "approach, top view: true (solid) and believed (dashed) rover positions";
    p.x_label = "east [m]";
    p.y_label = "north [m]";
    p.width = 720;
    p.height = 720;
    std::vector<plot::Point> targets;
    for (size_t t = 0; t < std::min<size_t>(trials.size(), 8); ++t) {
      plot::Line tl, bl;
      for (const json& s : trials[t]["steps"]) {
        tl.points.emplace_back(s["rover_true"][1].get<double>(), s["rover_true"][0].get<double>());
        bl.points.emplace_back(s["rover_belief"][1].get<double>(), s["rover_belief"][0].get<double>());
      }
      tl.style = {0, 1, false};
      bl.style = {120, 1, true};
      if (t == 0) {
        tl.label = "true";
        bl.label = "believed";
      }
      p.lines.push_back(tl);
      p.lines.push_back(bl);
      targets.emplace_back(trials[t]["target_site_m"][1].get<double>(), trials[t]["target_site_m"][0].get<double>());
    }
    p.series.push_back({"targets", targets, plot::marker(1)});
    p.equal_aspect = false;
    plot::write_png(out / "trajectory.png", plot::render_scatter(p));
  }
  if (tracking) {
    plot::ScatterPlot p;
    p.title = "tracked pixel minus the truth's projection (active left camera)";
    p.x_label = "range to the target [m]";
    p.y_label = "image error [px]";
    p.equal_aspect = false;
    p.width = 820;
    p.height = 520;
    std::map<std::string, std::vector<plot::Point>> by_cam;
    for (const json& tr : trials) {
      plot::Line l;
      l.style = {170, 1, false};
      for (const json& s : tr["steps"]) {
        const double r = s["range_m"].get<double>();
        if (!s["pixel_error_px"].is_number()) {
          l.points.emplace_back(std::nan(""), std::nan(""));
          continue;
        }
        const double e = s["pixel_error_px"].get<double>();
        l.points.emplace_back(r, e);
        by_cam[s["camera"].get<std::string>()].emplace_back(r, e);
      }
      p.lines.push_back(l);
    }
    int i = 0;
    for (const char* cam : {"pancam", "navcam", "hazcam"})
      if (by_cam.count(cam)) p.series.push_back({cam, by_cam[cam], plot::marker(i++)});
    p.ref_lines.push_back({plot::Axis::y, 1.0, "1 px"});
    p.x_range = plot::Range{0, std::max(1.0, report["ranges_m"]["start"].get<double>() + 0.5)};
    p.y_range = plot::Range{0, 1.5};
    plot::write_png(out / "pixel_error.png", plot::render_scatter(p));
  }
  // Final error scatter in the ground plane (rover frame: forward up, right right), cm.
  auto scatter = [&](const std::string& file, const std::string& title, const std::vector<plot::Point>& pts) {
    plot::ScatterPlot p;
    p.title = title;
    p.x_label = "right (rover y) [cm]";
    p.y_label = "forward (rover x) [cm]";
    p.series.push_back({"final error", pts, plot::marker(0)});
    const auto el = ellipse(pts, 3);
    if (!el.empty()) p.lines.push_back({"3-sigma ellipse", el, plot::line_style(0), std::nullopt});
    p.circles.push_back({{0, 0}, 1.0, "1 cm"});
    p.include_references = true;
    plot::write_png(out / file, plot::render_scatter(p));
  };
  std::vector<plot::Point> fin, nt;
  for (const json& tr : trials) {
    fin.emplace_back(100 * tr["final_error_xyz_m"][1].get<double>(), 100 * tr["final_error_xyz_m"][0].get<double>());
    const json& f = tr["no_tracking"]["pancam"];
    if (f.value("ok", false))
      nt.emplace_back(100 * f["final_error_xyz_m"][1].get<double>(), 100 * f["final_error_xyz_m"][0].get<double>());
  }
  scatter("final_error.png", tracking ? "final error at " + fmt2(report["ranges_m"]["final"].get<double>(), " m") + " (tracking, ablation " +
                                            report["ablation"].get<std::string>() + ")"
                                      : "final error at the end (no tracking: Pancam fix + dead reckoning)",
          fin);
  scatter("final_error_no_tracking.png", "no tracking: the Pancam fix at the start, dead-reckoned", nt);
}

json build_report(const json& campaign, const json& trials) {
  json r;
  r["mastsim_approach_report"] = 1;
  for (const char* k : {"scene", "target", "target_xyz", "trials", "seed", "rig", "noise", "ablation", "spp", "ranges_m", "navigation"})
    r[k] = campaign[k];
  const bool tracking = campaign["ablation"] != "no-tracking";
  std::vector<double> finals, times, pix;
  int steps = 0, within = 0, lost = 0, unflagged = 0, degraded = 0;
  std::map<std::string, std::vector<double>> pix_by_cam;
  std::map<std::string, std::map<std::string, std::vector<double>>> ho;
  std::map<std::string, int> ho_status;
  json finals_json = json::array();
  for (const json& t : trials) {
    finals.push_back(t["final_error_m"].get<double>());
    for (const json& s : t["steps"]) {
      if (s["step"].get<int>() == 0 || !tracking) continue;
      ++steps;
      const std::string st = s["status"];
      if (s.contains("time_ms") && s["time_ms"].is_number()) times.push_back(s["time_ms"].get<double>());
      if (st == "lost") {
        ++lost;
        continue;
      }
      if (st == "degraded") ++degraded;
      if (!s["pixel_error_px"].is_number()) continue;
      const double e = s["pixel_error_px"].get<double>();
      pix.push_back(e);
      pix_by_cam[s["camera"]].push_back(e);
      if (e <= 1) ++within;
      if (e > kUnflaggedLossPx) ++unflagged;
    }
    for (const json& h : t["handoffs"]) {
      const std::string key = h["from"].get<std::string>() + "->" + h["to"].get<std::string>();
      ++ho_status[key + ":" + h["status"].get<std::string>()];
      if (!h.contains("error_px")) continue;
      for (int s = 0; s < 2; ++s) {
        ho[key]["geometric"].push_back(h["geometric_error_px"][s].get<double>());
        ho[key]["handed"].push_back(h["error_px"][s].get<double>());
      }
    }
  }
  json sum;
  sum["final_error_mean_m"] = mean(finals);
  sum["final_error_sigma_m"] = rms(finals);
  sum["final_error_3sigma_m"] = 3 * rms(finals);
  sum["final_error_max_m"] = finals.empty() ? json() : json(*std::max_element(finals.begin(), finals.end()));
  sum["steps"] = steps;
  sum["steps_within_1px"] = within;
  sum["within_1px_fraction"] = steps > 0 ? json(static_cast<double>(within) / steps) : json();
  sum["degraded"] = degraded;
  sum["lost_flagged"] = lost;
  sum["lost_unflagged"] = unflagged;
  sum["unflagged_loss_px"] = kUnflaggedLossPx;
  sum["pixel_error_px"] = stats(pix);
  for (const auto& [cam, v] : pix_by_cam) sum["pixel_error_by_camera"][cam] = stats(v);
  for (const auto& [key, m] : ho)
    for (const auto& [kind, v] : m) sum["handoffs"][key][kind + "_px"] = stats(v);
  for (const auto& [key, n] : ho_status) {
    const auto c = key.find(':');
    sum["handoffs"][key.substr(0, c)]["status"][key.substr(c + 1)] = n;
  }
  sum["tracker_ms_per_step"] = stats(times);
  sum["sigma_is"] = "the rms of the 3-D error's length over the trials, so 3 sigma is the paper's RSS of per-axis 3-sigma errors (its eq. 3)";
  r["summary"] = sum;

  // Table I: the no-tracking column measured for each pair, beside the paper's and beside the
  // paper's formula evaluated with this run's designation error.
  json t1;
  const double click_3sigma = 3 / std::sqrt(12.0);  // the right click's disparity error, px (3σ)
  for (const PaperRow& row : kTableI) {
    std::vector<double> e, start;
    double range = 0;
    for (const json& t : trials) {
      const json& f = t["no_tracking"][row.pair];
      if (!f.value("ok", false)) continue;
      e.push_back(f["final_error_m"].get<double>());
      start.push_back(f["start_error_m"].get<double>());
      range += f["range_m"].get<double>();
    }
    json j;
    j["paper_stereo_10m_cm"] = row.stereo_10m_cm;
    j["paper_no_tracking_cm"] = row.no_tracking_cm;
    j["paper_tracking_cm"] = row.tracking_cm;
    j["trials"] = e.size();
    j["measured_no_tracking_3sigma_cm"] = e.empty() ? json() : json(300 * rms(e));
    j["measured_start_fix_3sigma_cm"] = start.empty() ? json() : json(300 * rms(start));
    j["ratio_to_paper"] = e.empty() ? json() : json(300 * rms(e) / row.no_tracking_cm);
    j["mean_start_range_m"] = e.empty() ? json() : json(range / static_cast<double>(e.size()));
    j["designation"] = "left click exact (defines the target), right an integer click: disparity 3-sigma " + io::csv_number(click_3sigma) + " px";
    t1["no_tracking"][row.pair] = j;
  }
  t1["tracking"] = {{"paper_cm", 1.5},
                    {"chain", campaign["ablation"] == "no-handoff" ? "navcam only" : campaign["ablation"] == "no-tracking" ? "none" : "pancam -> navcam -> hazcam"},
                    {"handoff", campaign["ablation"] == "geometric-handoff" ? "geometric"
                                : campaign["ablation"] == "no-handoff"      ? "none"
                                : campaign["ablation"] == "oracle-depth" || campaign["ablation"] == "oracle-surface"
                                    ? "ncc-warped on the true depth (" + campaign["ablation"].get<std::string>() + ")"
                                    : "ncc-warped (Navcam->Hazcam fused)"},
                    {"warp_depth", campaign["ablation"] == "oracle-depth" || campaign["ablation"] == "oracle-surface" ? "the true scene's"
                                   : campaign["ablation"] == "own-stereo" ? "the tracked pair's stereo"
                                                                          : "the finer pair's stereo (Pancam for Navcam, Navcam for Hazcam)"},
                    {"measured_3sigma_cm", tracking ? json(300 * rms(finals)) : json()},
                    {"goal_cm", 1.0}};
  r["table_i"] = t1;
  r["trials"] = trials;
  return r;
}

// A number of a report in printf format `f`; "-" where it is not a number.
std::string fmt_num(const json& v, const char* f) {
  if (!v.is_number()) return "-";
  char b[48];
  std::snprintf(b, sizeof b, f, v.get<double>());
  return b;
}

json write_report(const fs::path& out, const json& campaign) {
  json trials = json::array();
  for (int t = 0; t < campaign["trials"].get<int>(); ++t) {
    const json tj = io::read_json_file(trial_path(out, t));
    trials.push_back(tj["result"]);
  }
  const json report = build_report(campaign, trials);
  write_plots(out, trials, report);
  write_file_atomic(out / "summary.md", approach_table_text(report));
  write_file_atomic(out / "report.json", report.dump(1) + "\n");
  return report;
}

void check_folder(const fs::path& out, const json& campaign) {
  const fs::path c = out / "campaign.json";
  if (fs::exists(c)) {
    const json old = io::read_json_file(c);
    if (old != campaign)
      throw InputError(c.string(), 0, "campaign", "the folder holds another approach campaign (other scene, target, trials, seed, rig, noise, ablation or version); use a new --out");
  } else if (fs::exists(out) && !fs::is_empty(out)) {
    throw InputError(out.string(), 0, "--out", "the folder exists and holds no approach campaign; use a new --out");
  }
}

}  // namespace approach_detail

std::string approach_table_text(const json& report) {
  std::string s;
  const json& sum = report["summary"];
  const auto num = approach_detail::fmt_num;
  auto cm = [](const json& v) { return approach_detail::fmt_num(v, "%.1f"); };
  s += "# Target approach (paper section II, Table I)\n\n";
  s += "Scene '" + report["scene"]["name"].get<std::string>() + "', " + std::to_string(report["trials"].size()) + " trials, noise " +
       report["noise"].get<std::string>() + ", rig " + report["rig"].get<std::string>() + ", ablation " + report["ablation"].get<std::string>() +
       ", " + num(report["ranges_m"]["start"], "%.1f") + " m to " + num(report["ranges_m"]["final"], "%.1f") + " m.\n\n";
  s += "| | paper (3σ) | measured (3σ) |\n| --- | --- | --- |\n";
  s += "| final error with tracking (" + report["table_i"]["tracking"]["chain"].get<std::string>() + ", " +
       report["table_i"]["tracking"]["handoff"].get<std::string>() + " handoff) | 1.5 cm | " +
       cm(report["table_i"]["tracking"]["measured_3sigma_cm"]) + " cm |\n";
  for (const char* p : {"pancam", "navcam", "hazcam"}) {
    const json& j = report["table_i"]["no_tracking"][p];
    s += std::string("| no tracking, ") + p + " fix at the start | " + cm(j["paper_no_tracking_cm"]) + " cm | " +
         cm(j["measured_no_tracking_3sigma_cm"]) + " cm (start fix " + cm(j["measured_start_fix_3sigma_cm"]) +
         " cm) |\n";
  }
  s += "\nFinal error: mean " + num(sum["final_error_mean_m"], "%.4f") + " m, sigma " + num(sum["final_error_sigma_m"], "%.4f") + " m, 3 sigma " +
       num(sum["final_error_3sigma_m"], "%.4f") + " m (goal 0.010 m).\n";
  if (sum["steps"].get<int>() > 0) {
    s += "Tracked steps: " + std::to_string(sum["steps"].get<int>()) + ", within 1 px of truth " + std::to_string(sum["steps_within_1px"].get<int>()) +
         " (" + num(sum["within_1px_fraction"], "%.3f") + "), degraded " + std::to_string(sum["degraded"].get<int>()) + ", lost (flagged) " +
         std::to_string(sum["lost_flagged"].get<int>()) + ", unflagged losses " + std::to_string(sum["lost_unflagged"].get<int>()) + ".\n";
    if (sum["pixel_error_px"].is_object())
      s += "Pixel error: median " + num(sum["pixel_error_px"]["median"], "%.3f") + " px, p95 " + num(sum["pixel_error_px"]["p95"], "%.3f") +
           " px, max " + num(sum["pixel_error_px"]["max"], "%.3f") + " px.\n";
  }
  if (sum.contains("handoffs"))
    for (const auto& [key, h] : sum["handoffs"].items()) {
      s += "Handoff " + key + ":";
      if (h.contains("geometric_px")) s += " geometric max " + num(h["geometric_px"]["max"], "%.2f") + " px,";
      if (h.contains("handed_px")) s += " handed off max " + num(h["handed_px"]["max"], "%.2f") + " px (median " + num(h["handed_px"]["median"], "%.3f") + ")";
      s += ".\n";
    }
  return s;
}

json run_approach(const ApproachRequest& req) {
  namespace d = approach_detail;
  check_ablation(req.ablation);
  if (req.trials < 1 || req.trials > 100000) throw InputError("--trials", 0, "", "must be 1 to 100000");
  if (req.spp < 1 || req.spp > 1024) throw InputError("--spp", 0, "", "must be 1 to 1024");
  if (!(req.final_range_m > 0.3 && req.navcam_hazcam_m > req.final_range_m && req.pancam_navcam_m > req.navcam_hazcam_m &&
        req.start_range_m - approach_detail::kStartJitterM > req.pancam_navcam_m && req.start_range_m <= 50))
    throw InputError("--start-range", 0, "", "needs 0.3 < final < navcam->hazcam (2 m) < pancam->navcam (6 m) < start - 0.5 <= 50 m");
  if (req.target_xyz && !req.target_xyz->allFinite()) throw InputError("--target-xyz", 0, "", "must be three finite numbers");
  rover::ErrorProfile profile;
  try {
    profile = rover::make_error_profile(req.noise, req.seed);
  } catch (const std::invalid_argument& e) {
    throw InputError("--noise", 0, "", e.what());
  }
  const scenes::Scene scene = load_scene_or_default(req.scene);
  const rover::Rig belief = req.cal ? calib::load_calibration(*req.cal, scene.rover.rig) : scene.rover.rig;
  const json campaign = d::campaign_json(req, scene);
  d::check_folder(req.out, campaign);
  d::Simulation sim(req, scene, belief, profile);
  // The target is checked on the first trial before anything is written.
  std::vector<int> mine;
  for (int t = 0; t < req.trials; ++t)
    if (t % req.shard.n == req.shard.k - 1) mine.push_back(t);
  const bool tty = req.progress && ::isatty(STDERR_FILENO);
  int written = 0;
  bool folder_made = fs::exists(req.out / "campaign.json");
  const std::string chash = hash_hex(hash_bytes(campaign.dump()));
  for (const int t : mine) {
    const fs::path tp = d::trial_path(req.out, t);
    if (fs::exists(tp)) {
      try {
        const json old = io::read_json_file(tp);
        if (old.value("campaign_hash", "") == chash) continue;
      } catch (const InputError&) {
      }
    }
    const json result = sim.run_trial(t);
    // After the trial: a bad target is refused by the first one with nothing printed before.
    if (req.progress) std::fprintf(stderr, tty ? "\rapproach: trial %d/%d done" : "approach: trial %d/%d done\n", t + 1, req.trials);
    if (!folder_made) {
      fs::create_directories(req.out / "trials");
      write_file_atomic(req.out / "campaign.json", campaign.dump(1) + "\n");
      folder_made = true;
    }
    write_file_atomic(tp, json{{"campaign_hash", chash}, {"trial", t}, {"result", result}}.dump(1) + "\n");
    if (t == 0 && !sim.thumbs().empty()) {
      std::vector<plot::Image> row;
      for (const GreyWindow& g : sim.thumbs()) {
        plot::Image im;
        im.width = 2 * g.width + 4;
        im.height = 2 * g.height + 4;
        im.grey.assign(static_cast<size_t>(im.width) * im.height, 255);
        double lo = 1e300, hi = -1e300;
        for (const float v : g.v) lo = std::min(lo, static_cast<double>(v)), hi = std::max(hi, static_cast<double>(v));
        for (int y = 0; y < 2 * g.height; ++y)
          for (int x = 0; x < 2 * g.width; ++x) {
            const double v = (g.at(x / 2, y / 2) - lo) / std::max(1e-9, hi - lo);
            im.grey[static_cast<size_t>(y + 2) * im.width + x + 2] = static_cast<uint8_t>(std::lround(255 * std::clamp(v, 0.0, 1.0)));
          }
        row.push_back(im);
      }
      std::vector<plot::Image> rows;
      for (size_t i = 0; i < row.size(); i += 12)
        rows.push_back(plot::hconcat(std::vector<plot::Image>(row.begin() + static_cast<long>(i), row.begin() + static_cast<long>(std::min(row.size(), i + 12)))));
      plot::write_png(req.out / "thumbnails.png", plot::vconcat(rows));
    }
    ++written;
  }
  if (tty) std::fprintf(stderr, "\n");
  if (!folder_made) {
    fs::create_directories(req.out / "trials");
    write_file_atomic(req.out / "campaign.json", campaign.dump(1) + "\n");
  }
  if (req.shard.n > 1) return {{"shard", std::to_string(req.shard.k) + "/" + std::to_string(req.shard.n)}, {"trials_written", written}};
  return d::write_report(req.out, campaign);
}

json merge_approach(const fs::path& out) {
  namespace d = approach_detail;
  const fs::path c = out / "campaign.json";
  if (!fs::exists(c)) throw InputError(c.string(), 0, "campaign", "not an approach campaign folder (no campaign.json)");
  const json campaign = io::read_json_file(c);
  if (!campaign.contains("mastsim_approach") || !campaign["trials"].is_number_integer())
    throw InputError(c.string(), 0, "mastsim_approach", "not an approach campaign");
  const std::string chash = hash_hex(hash_bytes(campaign.dump()));
  std::set<std::string> expected;
  for (int t = 0; t < campaign["trials"].get<int>(); ++t) expected.insert(d::trial_path(out, t).filename().string());
  refuse_strangers(out / "trials", expected, "trial", "a trial of this campaign (it has " + campaign["trials"].dump() + ")");
  std::vector<int> missing;
  for (int t = 0; t < campaign["trials"].get<int>(); ++t) {
    const fs::path tp = d::trial_path(out, t);
    if (!fs::exists(tp)) {
      missing.push_back(t);
      continue;
    }
    const json tj = io::read_json_file(tp);
    if (tj.value("campaign_hash", "") != chash || tj.value("trial", -1) != t || !tj.contains("result"))
      throw InputError(tp.string(), 0, "campaign_hash", "the trial belongs to another campaign or is damaged");
  }
  if (!missing.empty())
    throw InputError(out.string(), 0, "trials", std::to_string(missing.size()) + " trial(s) missing, the first trial " + std::to_string(missing[0]) +
                                                     ": run the shard that holds it");
  return d::write_report(out, campaign);
}

json bench_approach(const ApproachRequest& req_in) {
  ApproachRequest req = req_in;
  req.trials = 1;
  req.shard = {};
  const fs::path tmp = fs::temp_directory_path() / ("mastsim-bench-approach-" + std::to_string(::getpid()));
  fs::remove_all(tmp);
  req.out = tmp;
  const auto t0 = std::chrono::steady_clock::now();
  const json r = run_approach(req);
  const double wall = approach_detail::millis(t0) / 1000;
  fs::remove_all(tmp);
  json b;
  b["trial_s"] = wall;
  b["tracker_ms_per_step"] = r["summary"]["tracker_ms_per_step"];
  b["steps"] = r["summary"]["steps"];
  b["tracker_ms_trial"] = r["trials"][0]["tracker_ms"];
  b["spp"] = req.spp;
  b["threads"] = req.threads;
  b["final_error_m"] = r["trials"][0]["final_error_m"];
  // The peer in the same run: one OpenCV matchTemplate of the affine stage's 31 x 31 template over
  // a search of ±16 px (a 63 x 63 window), as a VTT-style tracker's core would run it.
  const json peer = matchtemplate_peer_us(31, 63);
  b["opencv_matchtemplate_us"] = peer;
  const json& t = r["summary"]["tracker_ms_per_step"];
  if (t.is_object()) b["tracker_over_matchtemplate"] = 1000 * t["median"].get<double>() / peer["median"].get<double>();
  return b;
}

}  // namespace mastsim::harness
