#pragma once
// Camera handoff (the paper's section V; docs/handoff.md): a target given in the current stereo
// pair (its left and right image points) is found in the next pair.
//
//  - geometric: triangulate from the current pair (midpoint of the common normal, then the
//    reprojection-optimal point with its covariance from the image-point noise) and project into
//    the next pair's cameras at their joints.
//  - ncc-warped: the paper's refinement. Dense stereo of the next pair near the geometric
//    prediction (OpenCV StereoSGBM on the pair rectified by camera::rectify) gives the 3-D point
//    each next-camera pixel sees; projected into the current-left camera, these points map the
//    current image's neighbourhood of the target into the next camera's geometry (the warped
//    template). NCC over a search window around the prediction, then Lucas-Kanade (translation,
//    affine, gain and bias) for the sub-pixel position.
//  - ncc (peer): the same search and refinement with the unwarped current-left patch
//    (matchTemplate TM_CCOEFF_NORMED).
//  - ecc (peer): OpenCV findTransformECC (affine), started at the geometric prediction.
//
// Every refinement returns a status and its evidence, so a caller can tell when not to trust it.
// Models are in the rover frame; this layer reads images and models only (never the renderer).
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "camera/camera_model.hpp"
#include "camera/ray_table.hpp"
#include "match/match.hpp"

namespace mastsim::handoff {

using camera::CameraModel;
using camera::Vec2d;
using Vec3d = Eigen::Vector3d;
using match::GreyWindow;

// ---- geometric ------------------------------------------------------------------------------

struct Triangulation {
  bool ok = false;
  Vec3d point = Vec3d::Zero();  // rover frame
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();  // from the image-point noise (optimal only)
  double gap_m = 0;       // midpoint: distance between the rays
  double rms_px = 0;      // optimal: rms reprojection residual
  std::string reason;     // when !ok
};

// Midpoint of the common normal of the two pixel rays.
Triangulation triangulate_midpoint(const CameraModel& left, const CameraModel& right, const Vec2d& pl, const Vec2d& pr);

// The point minimising the squared reprojection error in both images (Gauss-Newton from the
// midpoint, the models' own Jacobians); covariance σ² (JᵀJ)⁻¹ for isotropic image noise σ px.
Triangulation triangulate_optimal(const CameraModel& left, const CameraModel& right, const Vec2d& pl, const Vec2d& pr,
                                  double sigma_px = 0.5);

// ---- refinement -----------------------------------------------------------------------------

struct Evidence {
  double score = 0;           // the refined NCC (ECC: its correlation coefficient)
  double peak_score = 0;      // the NCC search's peak
  double sharpness = 0;       // the peak above its 2-px ring
  double second_ratio = 0;    // second peak / peak (1: ambiguous)
  double valid_fraction = 1;  // template pixels with a source sample (warped: with valid depth)
  bool occluding_edge = false;  // a depth discontinuity crosses the template (warped only)
  bool fused = false;           // the warp's surface came from the current pair (fused only)
  bool left_window = false;     // the result is outside the search window
  double moved_px = 0;        // |result - prediction|
};

struct Refined {
  std::string status = "ok";  // ok, or one word: no_depth, low_score, flat_peak, ambiguous, occlusion,
                              // left_window, not_converged, outside_image, behind_camera
  Vec2d pixel{0, 0};
  Evidence evidence;
  std::string detail;  // a sentence on a failure (e.g. the refinement's reason)
  bool ok() const { return status == "ok"; }
};

struct RefineOptions {
  int half = 15;          // template half side: 31 × 31
  double search_px = 8;   // ± search around the prediction
  double min_score = 0.7; // refined NCC below this: low_score
  double min_sharpness = 0.01;
  double max_second_ratio = 0.95;
  double min_valid_fraction = 0.6;
  double blur_sigma = 1.0;  // of the destination image; the source is blurred to match its scale
  // Warped: where the next camera sees more finely than the source (scale below 1), the
  // destination is blurred by blur_sigma / scale instead, the source's blur in its pixels
  // (refine_warped).
  bool equalise_blur = true;
  // Warped: replace the points' ranges by a robust quadratic fit over the template (stereo noise)
  // unless an occluding edge crosses it. Off for exact (oracle) depth.
  bool smooth_depth = true;
  // With smoothing, the warp c(v) is computed at every other pixel and interpolated between
  // (cubic; a quarter of the geometry's cost). False: every pixel exactly (for tests).
  bool interpolate_warp = true;
  bool refine_affine = true;  // also refine the 2×2 part of an affine warp of the template
  // Warped, on a fitted surface: with the affine refinement, the warp's curvature along the
  // parallax, with the prior that the surface's error gives it (refine_warped;
  // match::RefineOptions::curvature_sigma_px).
  bool curvature = true;
  // The depth sensitivity (pixels of disparity per metre of range at the target,
  // disparity_per_metre) of the pair whose stereo made the surface: the next pair's, and the
  // current pair's for the fused variant. The match sees the surface through its own parallax
  // between the current and the next camera (next pixels per metre along the ray); the
  // curvature stage runs only where that parallax is the larger, so that the match measures the
  // surface's curvature more finely than the stereo did (Navcam→Hazcam: 0.9 m between the
  // cameras against the Hazcams' 10 cm; not Pancam→Navcam: 12 cm against the Navcams' 20 cm).
  // 0: not known, and the stage runs.
  double next_disparity_per_m = 0;
  double current_disparity_per_m = 0;
  // The refinement stops when a step moves the template's centre by less than this (and its
  // corners by less than ten times this). 3e-3 px is a seventh of the refinement's floor (~0.02
  // px with exact depth): against 1e-3 px it saves one iteration of four in median and moves a
  // handoff's result by 0.0003-0.0005 px in median, 0.009 px at most. A tracker that seeds each
  // step's template with the last result passes 1e-3 (its steps compound).
  double tolerance_px = 3e-3;
};

// The current view: the current-left image, its model and the target's point in it.
struct Source {
  const GreyWindow* image = nullptr;
  CameraModel model;  // current-left, rover frame
  Vec2d pixel{0, 0};  // the target in the current-left image
};

// Dense stereo of the next pair around a point, from SGBM on the rectified pair; gives the 3-D
// point (rover frame) that a pixel of either next camera sees.
class StereoPatch {
 public:
  // `centre` is the predicted 3-D target (rover frame); `half` the half side of the region of
  // the next-left image (around its projection) whose depth is needed.
  StereoPatch(const CameraModel& left, const CameraModel& right, const GreyWindow& left_image,
              const GreyWindow& right_image, const Vec3d& centre, int half);
  // How the patch is computed.
  struct Layout {
    // The right patch taken at the left one's columns shifted by the least disparity searched, so
    // that the patches do not span the disparity itself (a Pancam pair's is hundreds of pixels at
    // a few metres, against a search of 32). A narrower row changes SGBM's path costs and so its
    // result a little: the handoffs keep the full layout and their measured figures (with the
    // compact one, on the demo's sets, results moved by 0.002 px in median and 8 statuses of 360
    // changed).
    bool compact = false;
    // The right-referenced pass (point(1, …)); without it only the left camera's pixels have points.
    bool right = true;
  };
  // A rectangular region (half sides across and along the columns), and the disparity searched
  // either side of the centre's as a fraction of it (at least 16 px either side).
  StereoPatch(const CameraModel& left, const CameraModel& right, const GreyWindow& left_image,
              const GreyWindow& right_image, const Vec3d& centre, int half_x, int half_y, double disparity_spread,
              const Layout& layout);
  StereoPatch(const CameraModel& left, const CameraModel& right, const GreyWindow& left_image,
              const GreyWindow& right_image, const Vec3d& centre, int half_x, int half_y, double disparity_spread)
      : StereoPatch(left, right, left_image, right_image, centre, half_x, half_y, disparity_spread, Layout{}) {}
  bool ok() const { return ok_; }
  const std::string& reason() const { return reason_; }
  // The point the pixel of camera `side` (0 left, 1 right) sees; none without valid disparity.
  std::optional<Vec3d> point(int side, const Vec2d& pixel) const;
  // The same with the pixel's ray in that camera already known.
  std::optional<Vec3d> point(int side, const camera::Ray& ray) const;
  double valid_fraction() const { return valid_fraction_; }

 private:
  CameraModel left_, right_, rect_left_, rect_right_;
  // The rectified regions: columns from x0_[side] (the right one's shifted by the least disparity
  // searched), rows from y0_, each w_ × h_ (rectified pixels).
  int x0_[2] = {0, 0}, y0_ = 0, w_ = 0, h_ = 0;
  std::vector<float> disp_[2];           // per side, referenced to that side's rectified pixels
  int dx_[2] = {0, 0};                   // column offset of side's map in rectified coordinates
  double range_ = 1;
  // The rectified pair shares A, H and V, its baseline B is normal to A and V: a pixel's point is
  // then on its ray at depth (B·H) / disparity along A, in closed form.
  double baseline_h_ = 0;
  double valid_fraction_ = 0;
  bool ok_ = false;
  std::string reason_;
};

// A smooth surface patch: a plane through the points plus a quadratic height over it, in the
// plane's frame (u, v scaled by the points' largest spread). Exact for a plane seen at any angle.
struct Surface {
  Vec3d centre = Vec3d::Zero(), e1 = Vec3d::UnitX(), e2 = Vec3d::UnitY(), normal = Vec3d::UnitZ();
  double scale = 1;
  Eigen::Matrix<double, 6, 1> coef = Eigen::Matrix<double, 6, 1>::Zero();  // 1, u, v, u², uv, v²
  int inliers = 0;  // points kept by the robust fit
  double rms_m = 0;  // the kept points' rms height about the surface
  Vec3d local(const Vec3d& x) const;  // (u, v, height above the plane)
  double height(double u, double v) const;
  // The range along the ray to the surface (from the plane, Newton on the height); none when the
  // ray is parallel to the plane, misses the surface or meets it behind its origin.
  std::optional<double> intersect(const camera::Ray& ray) const;
};

// The pixels of disparity per metre of range that a stereo pair gives at `point`: the left
// camera's focal length (|A × H|) times the baseline across the ray to the point, over the range
// squared. 0 for a point at a camera centre.
double disparity_per_metre(const CameraModel& left, const CameraModel& right, const Vec3d& point);

// Robust fit: residuals beyond 3 robust σ dropped, three rounds. None with under 12 points left,
// points that do not span an area, or a singular fit.
std::optional<Surface> fit_surface(const std::vector<Vec3d>& points);

// A source of 3-D points for the pixels of a next camera (StereoPatch, or an oracle), given the
// pixel and its ray in that camera.
using PointSource = std::function<std::optional<Vec3d>(const Vec2d& pixel, const camera::Ray& ray)>;

// The paper's refinement: the current image's neighbourhood warped into the next camera through
// the 3-D points `points`, found by NCC within search_px of `predicted`, then refined.
// `next_rays`, when given, is the next camera's ray table (camera/ray_table.hpp: exact to 1e-9
// rad, without CAHVORE's iterative unprojection); built once per camera, it serves every target.
//
// `current_points`, when given, makes it the fused variant: given current-left pixels (the
// template's footprint there, found with `points`, whose 3-D points come along to bound a
// stereo search), it returns the current pair's 3-D points at those of them with depth, and the
// warp's surface is refitted to these, unless an occluding edge crosses the template.
// Evidence::fused says whether the refit happened.
using FootprintPoints =
    std::function<std::vector<Vec3d>(const std::vector<Vec2d>& current_pixels, const std::vector<Vec3d>& next_points)>;
// The disparity spread (StereoPatch's last argument) a current pair's stereo needs over a
// template's footprint, from the next pair's points there: that of 90 % of them about the centre's
// range as seen from `camera_centre` (disparity goes as 1 / range; the rest may be stereo
// outliers), at most 0.25, plus a margin of 0.05.
double footprint_disparity_spread(const Vec3d& centre, const Vec3d& camera_centre, const std::vector<Vec3d>& next_points);
Refined refine_warped(const Source& src, const CameraModel& next, const GreyWindow& next_image, const Vec2d& predicted,
                      const PointSource& points, const RefineOptions& options = {},
                      const camera::RayTable* next_rays = nullptr, const FootprintPoints* current_points = nullptr);

// Peer: the unwarped current-left patch (NCC search and the same refinement).
Refined refine_ncc(const Source& src, const GreyWindow& next_image, const Vec2d& predicted,
                   const RefineOptions& options = {});

// Peer: OpenCV findTransformECC (affine), started at the prediction.
Refined refine_ecc(const Source& src, const GreyWindow& next_image, const Vec2d& predicted,
                   const RefineOptions& options = {});

}  // namespace mastsim::handoff
