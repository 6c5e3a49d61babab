#pragma once
// 2-D/3-D visual target tracking (the paper's section II; docs/approach.md): a target seen in a
// stereo pair is followed from one rover position to the next, of the kind MER's visual target
// tracker flew (Kim et al., AIAA 2005): the template is the neighbourhood of the target in the
// previous image, warped by the motion the rover believes it made (its pose estimate) and the
// target's depth, found by NCC around the predicted pixel, then refined to sub-pixel by
// Lucas-Kanade (translation and the 2×2 affine part; the shared matcher, match/); then, in
// track_pair_warped, the paper's template warped by the new pair's stereo around that result, and
// the right point matched from the left one at the same instant. Every step gets
// a status with its evidence: ok, degraded (a weak or ambiguous correlation, or a pair whose rays
// do not meet), or lost (no correlation peak, or none inside the search region). A lost track is
// never reported as a position.
//
// This layer reads images, camera models (rover frame, at the joints of their step), and the
// rover's own motion estimate; never the renderer or the scenes.
#include <optional>
#include <string>

#include <Eigen/Core>

#include "camera/camera_model.hpp"
#include "geometry/rigid.hpp"
#include "handoff/handoff.hpp"
#include "match/match.hpp"

namespace mastsim::tracking {

using camera::CameraModel;
using camera::Vec2d;
using geometry::Rigid3;
using Vec3d = Eigen::Vector3d;
using match::GreyWindow;

enum class Status { ok, degraded, lost };
std::string status_name(Status s);  // "ok", "degraded", "lost"

// Where the target should appear in the new view, and the local affine map from offsets in the
// previous image to offsets in the new one.
struct Prediction {
  bool ok = false;
  Vec2d pixel{0, 0};
  Eigen::Matrix2d warp = Eigen::Matrix2d::Identity();
  std::string reason;  // when !ok
};

// The target at `prev_pixel` of the previous view (model `prev`, previous rover frame), whose 3-D
// point is estimated at `target_prev` (previous rover frame), predicted in the new view (model
// `next`, new rover frame) through `next_from_prev`, the motion the rover believes it made. The
// surface around the target is taken as a plane facing the previous camera (the scaled and
// rotated template VTT used); the warp is the derivative of that plane's transfer at the target
// (central differences of ±2 px). Not ok when the target or the plane falls behind either camera.
Prediction predict(const CameraModel& prev, const Vec2d& prev_pixel, const Vec3d& target_prev, const CameraModel& next,
                   const Rigid3& next_from_prev);

struct TrackOptions {
  match::MatchOptions match = [] {
    match::MatchOptions m;
    m.half = 15;         // 31 × 31 template
    m.min_ncc = 0.5;     // below: lost
    m.max_refine_px = 3;
    m.blur_sigma = 1.0;
    return m;
  }();
  // The warped template's half side (track_pair_warped): 19 × 19. On a rock, the surface fit and
  // the stereo under a template miss some of its relief, and the flow of what they miss biases
  // the refined centre in proportion to the template's area. Measured over 4 approaches (default
  // noise, true rig), final 3σ error: half 15, 4.9 cm; 9, 0.84 cm (with the handoffs' half 9);
  // 7, 2.2 cm (too little texture for the Hazcam's blurred fish-eye view).
  int warped_half = 9;
  // The warped refinement's curvature stage (handoff::RefineOptions::curvature), in the tracker's
  // steps and in the approach's handoffs. Off: over the 30 approaches of docs/approach.md it
  // measured worse in both places (final 3σ 1.28 cm without; 1.45 cm with it in both, 1.44 cm
  // with it in both and 31 × 31 templates, 1.61 cm in the handoffs alone).
  bool warped_curvature = false;
  double search_px = 16;           // the NCC search radius around the prediction
  // track_pair_warped: the right point matched from the left one at each step (stereo) rather than
  // tracked over time on its own.
  bool right_from_left = true;
  // That match's template half side: 19 × 19, the warped template's. The plane it assumes faces
  // the left camera, and the affine fit centres on the mean disparity over the template, not the
  // centre's: on a rock, 31 × 31 at 1 m with the Hazcams biased the disparity by -0.19 px and the
  // final range by +2 mm (10 approaches, true rig, true depth); 19 × 19 by -0.08 px.
  int stereo_half = 9;
  // The finer pair's points (track_pair_warped's `finer`) pixel by pixel, or through the surface
  // fit (true). Over 10 approaches (true rig), the Navcam's p95 with the Pancams' points: 0.58 px
  // per pixel, 1.22 px fitted (the quadratic misses the rock's relief; the finer pair's points
  // are precise enough to keep it).
  bool finer_smooth = false;
  double min_ok_ncc = 0.85;        // refined NCC below this: degraded
  double max_second_ratio = 0.92;  // a second NCC peak this close to the first: degraded
  double min_sharpness = 0.02;     // a flatter peak: degraded
};

// One camera's step.
struct Track {
  Status status = Status::lost;
  Vec2d pixel{0, 0};  // the refined position (the prediction when lost)
  double ncc = 0;           // the refined patch's NCC
  double peak_ncc = 0;      // the coarse search's peak
  double second_ratio = 0;  // second peak / peak
  double sharpness = 0;
  double moved_px = 0;      // |pixel - predicted|
  std::string reason;       // why it is not ok
};

// Finds the neighbourhood of `prev_pixel` in `prev_image` in `next_image`, within
// options.search_px of the prediction, with the predicted warp.
Track track(const GreyWindow& prev_image, const Vec2d& prev_pixel, const GreyWindow& next_image, const Prediction& prediction,
            const TrackOptions& options = {});

// A stereo pair's step: both cameras tracked, then the target re-triangulated (reprojection-
// optimal, handoff::triangulate_optimal). The pair is degraded when either side is, or when the
// rays miss each other by more than max_pair_rms_px (rms reprojection residual); lost when
// either side is lost or the triangulation fails.
struct PairTrack {
  Status status = Status::lost;
  Track left, right;
  handoff::Triangulation point;  // rover frame of the new view
  std::string reason;
};
inline constexpr double kMaxPairRmsPx = 1.0;
// The warped template's search around the affine result: the affine centre's bias on a rock is
// below ~1 px per step (measured), 3 px covers it with the template's own slack.
inline constexpr double kWarpedSearchPx = 3;

struct PairView {
  const GreyWindow* left = nullptr;
  const GreyWindow* right = nullptr;
  CameraModel left_model, right_model;  // rover frame of the view's step
  Vec2d left_pixel{0, 0}, right_pixel{0, 0};  // the target (previous view only)
};

PairTrack track_pair(const PairView& prev, const Vec3d& target_prev, const PairView& next, const Rigid3& next_from_prev,
                     const TrackOptions& options = {});

// The same with the paper's warped template from step to step (docs/approach.md). track_pair
// first finds the target (the affine template, within search_px of the prediction); the new
// pair's dense stereo (handoff::StereoPatch, SGBM) there gives the surface that each new template
// pixel sees (a robust plane plus quadratic fit); the previous view's neighbourhood, taken into
// the new rover frame by the believed motion, is resampled through it into the new camera's
// geometry, found by NCC within kWarpedSearchPx of the affine result and refined
// (handoff::refine_warped). An affine template assumes the patch is planar, and the centre of its
// fit drifts where the surface curves (a rock's does at the template's scale: measured 1 px at
// 6 m and 4 px at 1 m after a Pancam-Navcam-Hazcam approach). Where the warped refinement does
// not vouch for itself (no stereo, an occluding edge, a weak score), the affine tracker's result
// is taken and the side is at best degraded. `stereo_ms`, when given, receives the stereo's time.
//
// `depth`, when given, replaces the new pair's stereo: the 3-D points (new rover frame) that each
// new camera's pixels see, e.g. the true scene's (the approach's oracle ablations), with or
// without the surface fit's smoothing.
struct WarpDepth {
  handoff::PointSource points[2];  // new left, new right
  bool smooth = false;
};
//
// `finer`, when given (and `depth` is not), is another pair's view at the new step with the longer
// focal length (the approach: the Pancams while the Navcams track): its stereo, not the tracked
// pair's, gives the points each new template pixel sees (finer_point).
PairTrack track_pair_warped(const PairView& prev, const Vec3d& target_prev, const PairView& next, const Rigid3& next_from_prev,
                            const TrackOptions& options = {}, double* stereo_ms = nullptr, const WarpDepth* depth = nullptr,
                            const PairView* finer = nullptr);

// The point where `ray` (another camera's, rover frame) meets the surface that `stereo` (the pair
// `left` is the left camera of) sees: from the point at `range` along the ray, the stereo's point
// at that point's image in `left`, then the ray's point at that one's range along it, until the
// range moves by under 1e-6 m (at most 8 rounds). None where the stereo has no point, or the
// rounds do not settle.
std::optional<Vec3d> finer_point(const handoff::StereoPatch& stereo, const CameraModel& left, const camera::Ray& ray, double range);

// The target's right-image point from its left-image point: the left patch matched into the right
// image within `search_px` of `right_guess` (e.g. a person's click), with the warp of a plane
// facing the left camera at `range_guess` metres along the left pixel's ray. Statuses as track().
Track stereo_match(const GreyWindow& left_image, const CameraModel& left_model, const Vec2d& left_pixel,
                   const GreyWindow& right_image, const CameraModel& right_model, const Vec2d& right_guess,
                   double range_guess, double search_px, const TrackOptions& options = {});

}  // namespace mastsim::tracking
