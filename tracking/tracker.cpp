#include "tracking/tracker.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <optional>

#include "camera/internal.hpp"
#include "camera/move.hpp"

namespace mastsim::tracking {

std::string status_name(Status s) {
  switch (s) {
    case Status::ok: return "ok";
    case Status::degraded: return "degraded";
    case Status::lost: return "lost";
  }
  return "lost";
}

namespace tracker_detail {

std::string fmt(const char* f, double v) {
  char b[64];
  std::snprintf(b, sizeof b, f, v);
  return b;
}

// The point where the ray of `pixel` in `model` meets the plane through `x` with normal `n`.
std::optional<Vec3d> on_plane(const CameraModel& model, const Vec2d& pixel, const Vec3d& x, const Vec3d& n) {
  const auto ray = camera::unproject(model, pixel);
  if (!ray) return std::nullopt;
  const double den = ray->direction.dot(n);
  if (!(std::abs(den) > 1e-9)) return std::nullopt;
  const double t = (x - ray->origin).dot(n) / den;
  if (!(t > 0)) return std::nullopt;
  return ray->origin + t * ray->direction;
}

// The warp that transfers offsets around `pixel` of `from` to `to` through the plane (x, n), and
// the image of x in `to`; none when any sample leaves either camera.
std::optional<Eigen::Matrix2d> plane_warp(const CameraModel& from, const Vec2d& pixel, const Vec3d& x, const Vec3d& n,
                                          const CameraModel& to, const Rigid3& to_from_from) {
  constexpr double h = 2;  // px: the template's scale, far above rounding, small against its curvature
  Eigen::Matrix2d w;
  for (int k = 0; k < 2; ++k) {
    Vec2d d(0, 0);
    d[k] = h;
    const auto a = on_plane(from, pixel + d, x, n), b = on_plane(from, pixel - d, x, n);
    if (!a || !b) return std::nullopt;
    const auto qa = camera::project(to, to_from_from * *a), qb = camera::project(to, to_from_from * *b);
    if (!qa || !qb) return std::nullopt;
    w.col(k) = (*qa - *qb) / (2 * h);
  }
  if (!w.allFinite() || !(std::abs(w.determinant()) > 1e-6)) return std::nullopt;
  return w;
}

Track from_match(const match::MatchResult& m, const Vec2d& predicted, const TrackOptions& o) {
  Track t;
  t.pixel = predicted;
  t.peak_ncc = m.peak.score;
  t.second_ratio = m.peak.score > 0 && m.peak.second > 0 ? m.peak.second / m.peak.score : 0;
  t.sharpness = m.peak.sharpness;
  if (!m.ok) {
    t.status = Status::lost;
    t.reason = m.reason.empty() ? "no match" : m.reason;
    return t;
  }
  if (m.peak.on_border) {
    // The best correlation is on the edge of the searched region: the target may lie outside it.
    t.status = Status::lost;
    t.reason = "the correlation peak is on the edge of the search region";
    return t;
  }
  t.pixel = m.pixel;
  t.ncc = m.refined_ncc;
  t.moved_px = (m.pixel - predicted).norm();
  t.status = Status::ok;
  if (t.ncc < o.min_ok_ncc) {
    t.status = Status::degraded;
    t.reason = "refined NCC " + fmt("%.3f", t.ncc) + " below " + fmt("%.2f", o.min_ok_ncc);
  } else if (t.second_ratio > o.max_second_ratio) {
    t.status = Status::degraded;
    t.reason = "ambiguous: a second peak at " + fmt("%.2f", t.second_ratio) + " of the first";
  } else if (t.sharpness < o.min_sharpness) {
    t.status = Status::degraded;
    t.reason = "flat correlation peak (" + fmt("%.3f", t.sharpness) + ")";
  }
  return t;
}


// The pair's point and status from its two sides (neither lost): the reprojection-optimal
// triangulation; degraded when a side is, or when the rays miss each other by > kMaxPairRmsPx.
void finish_pair(PairTrack& r, const PairView& next) {
  r.point = handoff::triangulate_optimal(next.left_model, next.right_model, r.left.pixel, r.right.pixel);
  r.reason.clear();
  if (!r.point.ok) {
    r.status = Status::lost;
    r.reason = "triangulation: " + r.point.reason;
    return;
  }
  r.status = Status::ok;
  if (r.left.status == Status::degraded || r.right.status == Status::degraded) {
    r.status = Status::degraded;
    r.reason = r.left.status == Status::degraded ? "left: " + r.left.reason : "right: " + r.right.reason;
  } else if (r.point.rms_px > kMaxPairRmsPx) {
    r.status = Status::degraded;
    r.reason = "the pair's rays miss each other: " + fmt("%.2f", r.point.rms_px) + " px rms";
  }
}

// Pixels per radian of `a` over those of `b` at their image centres (√(hs·vs) of their CAHV
// parts, the focal length the renderer's texture filter uses too).
double focal_ratio(const CameraModel& a, const CameraModel& b) {
  auto focal = [](const CameraModel& m) {
    const camera::InternalParams p = camera::internal_params(m.a(), m.h(), m.v());
    return std::sqrt(p.hs * p.vs);
  };
  return focal(a) / focal(b);
}

}  // namespace tracker_detail

Prediction predict(const CameraModel& prev, const Vec2d& prev_pixel, const Vec3d& target_prev, const CameraModel& next,
                   const Rigid3& next_from_prev) {
  namespace d = tracker_detail;
  Prediction p;
  if (!target_prev.allFinite() || !prev_pixel.allFinite()) {
    p.reason = "the target estimate is not finite";
    return p;
  }
  const Vec3d x_next = next_from_prev * target_prev;
  const auto q = camera::project(next, x_next);
  if (!q || !q->allFinite()) {
    p.reason = "the predicted target has no image in the new view (behind the camera)";
    return p;
  }
  const Vec3d n = (target_prev - prev.c()).normalized();
  const auto w = d::plane_warp(prev, prev_pixel, target_prev, n, next, next_from_prev);
  if (!w) {
    p.reason = "the plane around the target leaves a camera";
    return p;
  }
  p.ok = true;
  p.pixel = *q;
  p.warp = *w;
  return p;
}

Track track(const GreyWindow& prev_image, const Vec2d& prev_pixel, const GreyWindow& next_image, const Prediction& prediction,
            const TrackOptions& options) {
  if (!prediction.ok) {
    Track t;
    t.reason = prediction.reason;
    return t;
  }
  const match::MatchResult m =
      match::match_patch(prev_image, prev_pixel, next_image, prediction.warp, {prediction.pixel}, options.search_px, options.match);
  return tracker_detail::from_match(m, prediction.pixel, options);
}

PairTrack track_pair(const PairView& prev, const Vec3d& target_prev, const PairView& next, const Rigid3& next_from_prev,
                     const TrackOptions& options) {
  PairTrack r;
  const Prediction pl = predict(prev.left_model, prev.left_pixel, target_prev, next.left_model, next_from_prev);
  const Prediction pr = predict(prev.right_model, prev.right_pixel, target_prev, next.right_model, next_from_prev);
  r.left = track(*prev.left, prev.left_pixel, *next.left, pl, options);
  r.right = track(*prev.right, prev.right_pixel, *next.right, pr, options);
  if (r.left.status == Status::lost || r.right.status == Status::lost) {
    r.status = Status::lost;
    r.reason = r.left.status == Status::lost ? "left: " + r.left.reason : "right: " + r.right.reason;
    return r;
  }
  tracker_detail::finish_pair(r, next);
  return r;
}

std::optional<Vec3d> finer_point(const handoff::StereoPatch& stereo, const CameraModel& left, const camera::Ray& ray, double range) {
  // g(t): the range along the ray of the stereo's point at the image of the ray's point t.
  auto g = [&](double t) -> std::optional<double> {
    const auto q = camera::project(left, ray.origin + t * ray.direction);
    if (!q) return std::nullopt;
    const auto y = stereo.point(0, *q);
    if (!y) return std::nullopt;
    return (*y - ray.origin).dot(ray.direction);
  };
  // The root of f(t) = g(t) - t by secant steps from a fixed-point step (g' is not small where
  // the two cameras see the surface at different angles, and a plain fixed point crawls there).
  double t0 = range;
  auto g0 = g(t0);
  if (!g0) return std::nullopt;
  double f0 = *g0 - t0, t1 = *g0;
  for (int k = 0; k < 12; ++k) {
    const auto g1 = g(t1);
    if (!g1) return std::nullopt;
    const double f1 = *g1 - t1;
    if (std::abs(f1) < 1e-4 * std::max(1.0, t1)) return t1 > 0 ? std::optional<Vec3d>(ray.origin + t1 * ray.direction) : std::nullopt;
    // The stereo's ranges step with its disparity's quantisation, so f may jump over zero: a
    // sign change within 1e-4 of the range is the surface's edge between two steps.
    if (f0 * f1 < 0 && std::abs(t1 - t0) < 1e-4 * std::max(1.0, t1)) {
      const double t = 0.5 * (t0 + t1);
      return t > 0 ? std::optional<Vec3d>(ray.origin + t * ray.direction) : std::nullopt;
    }
    const double den = f1 - f0;
    const double t2 = std::abs(den) > 1e-12 ? t1 - f1 * (t1 - t0) / den : *g1;
    t0 = t1;
    f0 = f1;
    t1 = std::clamp(t2, 0.5 * range, 2 * range);
  }
  return std::nullopt;
}

PairTrack track_pair_warped(const PairView& prev, const Vec3d& target_prev, const PairView& next, const Rigid3& next_from_prev,
                            const TrackOptions& options, double* stereo_ms, const WarpDepth* depth, const PairView* finer) {
  // First the affine template (VTT's): it finds the target within the navigation's search radius
  // and is the fallback. The warped template is then built around what it found, from the stereo
  // there, and searched within a few pixels.
  PairTrack r = track_pair(prev, target_prev, next, next_from_prev, options);
  if (stereo_ms) *stereo_ms = 0;
  if (r.status == Status::lost) return r;
  handoff::RefineOptions ro;
  ro.half = options.warped_half;
  ro.curvature = options.warped_curvature;
  ro.search_px = kWarpedSearchPx;
  ro.blur_sigma = options.match.blur_sigma;
  // Each step's result is the next step's template centre: the tighter tolerance (the 30-trial
  // approach with 3e-3 px: 85 % of steps within 1 px instead of 89 %).
  ro.tolerance_px = 1e-3;
  if (depth) ro.smooth_depth = depth->smooth;
  const auto t0 = std::chrono::steady_clock::now();
  std::optional<handoff::StereoPatch> stereo, fine;
  const bool use_finer = !depth && finer && finer->left && finer->right;
  if (use_finer) {
    // The template in the finer camera's pixels (the two focal lengths' ratio at the target),
    // a disparity search of ±5 % of the target's (at least ±16 px): a rock's relief over a
    // template is a few per cent of its range. With the compact layout and the left-referenced
    // pass only; the default ±30 %, the full layout and both passes made the step 12 ms.
    const double ratio = std::max(1.0, tracker_detail::focal_ratio(finer->left_model, next.left_model));
    const int half = static_cast<int>(std::ceil(ratio * (ro.half + 2))) + 4;
    handoff::StereoPatch::Layout layout;
    layout.compact = true;
    layout.right = false;  // finer_point looks up the left camera's pixels only
    fine.emplace(finer->left_model, finer->right_model, *finer->left, *finer->right, r.point.point, half, half, 0.05, layout);
    if (fine->ok()) ro.smooth_depth = options.finer_smooth;
    else fine.reset();
  }
  if (!depth && !fine)
    stereo.emplace(next.left_model, next.right_model, *next.left, *next.right, r.point.point,
                   ro.half + static_cast<int>(std::ceil(ro.search_px)) + 4);
  if (stereo_ms) *stereo_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  Track* out[2] = {&r.left, &r.right};
  for (int s = 0; s < 2; ++s) {
    Track& t = *out[s];
    if (stereo && !stereo->ok()) {
      if (t.status == Status::ok) {
        t.status = Status::degraded;
        t.reason = "no stereo: " + stereo->reason() + " (affine template)";
      }
      continue;
    }
    const handoff::Source src{s == 0 ? prev.left : prev.right,
                              camera::move_model(s == 0 ? prev.left_model : prev.right_model, next_from_prev),
                              s == 0 ? prev.left_pixel : prev.right_pixel};
    const handoff::PointSource from_stereo = [&](const Vec2d&, const camera::Ray& ray) { return stereo->point(s, ray); };
    const handoff::PointSource from_finer = [&](const Vec2d&, const camera::Ray& ray) {
      return finer_point(*fine, finer->left_model, ray, (r.point.point - ray.origin).dot(ray.direction));
    };
    const handoff::Refined w = handoff::refine_warped(src, s == 0 ? next.left_model : next.right_model, s == 0 ? *next.left : *next.right, t.pixel,
                                                      depth ? depth->points[s] : fine ? from_finer : from_stereo, ro);
    if (!w.ok()) {
      if (t.status == Status::ok) {
        t.status = Status::degraded;
        t.reason = "warped template: " + w.status + (w.detail.empty() ? "" : " (" + w.detail + ")") + "; affine template kept";
      }
      continue;
    }
    t.moved_px += (w.pixel - t.pixel).norm();
    t.pixel = w.pixel;
    t.ncc = w.evidence.score;
    t.peak_ncc = w.evidence.peak_score;
    t.second_ratio = w.evidence.second_ratio;
    t.sharpness = w.evidence.sharpness;
    t.status = Status::ok;
    t.reason.clear();
  }
  if (options.right_from_left && r.left.status != Status::lost) {
    // The right point from the left one at the same instant (stereo correspondence), so the pair's
    // disparity does not carry the two sides' independent drifts.
    const handoff::Triangulation guess = handoff::triangulate_optimal(next.left_model, next.right_model, r.left.pixel, r.right.pixel);
    const auto q = guess.ok ? camera::project(next.right_model, guess.point) : std::nullopt;
    if (q) {
      TrackOptions so = options;
      so.match.half = options.stereo_half;
      const Track m = stereo_match(*next.left, next.left_model, r.left.pixel, *next.right, next.right_model, *q,
                                   (guess.point - next.left_model.c()).norm(), kWarpedSearchPx, so);
      if (m.status != Status::lost) {
        r.right = m;
        if (m.status == Status::ok) r.right.reason.clear();
      }
    }
  }
  tracker_detail::finish_pair(r, next);
  return r;
}

Track stereo_match(const GreyWindow& left_image, const CameraModel& left_model, const Vec2d& left_pixel,
                   const GreyWindow& right_image, const CameraModel& right_model, const Vec2d& right_guess,
                   double range_guess, double search_px, const TrackOptions& options) {
  namespace d = tracker_detail;
  Track t;
  t.pixel = right_guess;
  const auto ray = camera::unproject(left_model, left_pixel);
  if (!ray || !(range_guess > 0)) {
    t.reason = !ray ? "the left pixel has no ray" : "the range guess is not positive";
    return t;
  }
  const Vec3d x = ray->origin + range_guess * ray->direction;
  const auto w = d::plane_warp(left_model, left_pixel, x, ray->direction, right_model, Rigid3::identity());
  if (!w) {
    t.reason = "the plane around the target leaves a camera";
    return t;
  }
  const match::MatchResult m =
      match::match_patch(left_image, left_pixel, right_image, *w, {right_guess}, search_px, options.match);
  return d::from_match(m, right_guess, options);
}

}  // namespace mastsim::tracking
