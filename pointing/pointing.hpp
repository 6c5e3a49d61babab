#pragma once
// Exact camera pointing (the paper's section IV): the mast pan and tilt that put a target given
// in the rover frame exactly on an aim pixel of a masthead camera. Closed form, no iteration,
// exact for CAHV, CAHVOR and CAHVORE: the aim pixel's ray comes from the model's own
// unprojection, so camera axes that are not parallel to the masthead's, an optical axis that
// misses the image centre, lens distortion and (CAHVORE) a pixel-dependent entrance pupil are
// all accounted for. docs/pointing.md has the derivation; in short:
//
//   The aim ray in the masthead frame is o + λ d (|d| = 1, λ > 0 in front of the camera), the
//   target in the mast frame X = rover_from_mast⁻¹ · X_rover. We need
//       Rz(p) · Ry(t) · (o + λ d) = X,   p = pan + pan_offset, t = tilt + tilt_offset.
//   1. Both rotations keep lengths:  |o + λ d|² = |X|²,  i.e.
//          λ² + 2 (o·d) λ + (|o|² - |X|²) = 0                       (the quadratic of eq. 25)
//      two roots λ, independent of pan and tilt.
//   2. Rz(p) keeps the z component: with Y = o + λ d, (Ry(t) Y)_z = X_z, i.e.
//          Y_z cos t - Y_x sin t = X_z                               (up to two tilts per λ)
//   3. Then W = Ry(t) Y and X have the same z and the same distance from the z (pan) axis, and
//          p = atan2(X_y, X_x) - atan2(W_y, W_x).
//   So there are at most four solutions (2 λ × 2 t). Each is checked: λ > 0 (in front), the
//   target projects through the model at those joints onto the aim pixel (within
//   kMaxResidualPx), and the joint limits.
//
// Choice: among the solutions in front, on the aim pixel and within the joint limits, the one
// closest to the current joints (Euclidean distance in (pan, tilt), radians). Angles are
// reported as joint angles (offsets removed), each wrapped by 2π into the limits when possible,
// preferring the value nearest the current joint.
#include <optional>
#include <string>
#include <vector>

#include "camera/camera_model.hpp"
#include "rover/measurement.hpp"
#include "rover/rig.hpp"

namespace mastsim::pointing {

using camera::Vec2d;
using geometry::Vec3d;

// A solution counts as landing on the aim pixel when the target projects within this distance of
// it. Exact solutions land within ~1e-9 px (double rounding through the model); 1e-3 px is far
// below anything an image can measure and far above rounding, so it separates exact solutions
// from spurious ones (e.g. a CAHVORE model whose projection picks another root).
inline constexpr double kMaxResidualPx = 1e-3;

// The aim pixel's ray in the masthead frame (for CAHVORE the origin depends on the pixel).
struct AimRay {
  Vec2d pixel{0, 0};
  Vec3d origin = Vec3d::Zero();
  Vec3d direction = Vec3d::UnitX();  // unit
};

// No value when the model has no ray for the pixel (outside its domain).
std::optional<AimRay> aim_ray(const camera::CameraModel& masthead_model, const Vec2d& pixel);

struct Joints {
  double pan = 0, tilt = 0;  // radians
};

struct Solution {
  double pan = 0, tilt = 0;  // joint angles, radians (pan_offset and tilt_offset removed)
  double range_m = 0;        // λ: distance along the aim ray from its origin to the target
  bool in_front = false;     // λ > 0
  bool projects = false;     // the model gives the target an image at these joints
  double residual_px = 0;    // |image - aim pixel| (infinity when it does not project)
  bool in_limits = false;    // both joints within their limits
  // In front and landing on the aim pixel: a true pointing solution (limits aside).
  bool exact() const { return in_front && projects && residual_px <= kMaxResidualPx; }
};

enum class Failure {
  none,
  no_aim_ray,        // the model has no ray for the aim pixel
  on_pan_axis,       // the target lies on the pan axis: no pan angle is defined
  too_close,         // the aim ray never comes as close to the pan/tilt centre as the target is
  behind,            // both roots have λ <= 0: the target would be behind the camera
  out_of_tilt_reach, // no tilt brings the aim ray to the target's height
  degenerate,        // the aim ray is parallel to the tilt axis: tilt does not move it
  off_aim_pixel,     // geometric solutions exist but none projects onto the aim pixel
  out_of_limits,     // exact solutions exist, all outside the joint limits
};
std::string failure_name(Failure f);

struct Result {
  std::vector<Solution> solutions;  // every geometric solution found (up to 4), rejected ones too
  std::optional<size_t> chosen;     // index into solutions
  Failure failure = Failure::none;
  std::string reason;               // empty on success; one human-readable sentence otherwise

  bool ok() const { return chosen.has_value(); }
  const Solution& best() const { return solutions.at(*chosen); }
};

// The closed-form solve for a precomputed aim ray. `target_in_rover` in metres, rover frame.
Result solve(const rover::MastParams& mast, const camera::CameraModel& masthead_model, const AimRay& aim,
             const Vec3d& target_in_rover, const rover::PanTiltModel& limits = {}, const Joints& current = {});

// The same, unprojecting the aim pixel first (Failure::no_aim_ray when it has no ray).
Result solve(const rover::MastParams& mast, const camera::CameraModel& masthead_model, const Vec2d& aim_pixel,
             const Vec3d& target_in_rover, const rover::PanTiltModel& limits = {}, const Joints& current = {});

// For a rig camera: its masthead model and the rig's mast parameters; the aim pixel defaults to
// the image centre ((W-1)/2, (H-1)/2). Throws std::invalid_argument for an unknown camera, a body
// camera, a model without image size, or non-finite input.
Result solve(const rover::Rig& rig, const std::string& camera, const Vec3d& target_in_rover,
             const std::optional<Vec2d>& aim_pixel = std::nullopt, const rover::PanTiltModel& limits = {},
             const Joints& current = {});

// For a rig whose belief carries the pan drive's lost motion b (rig.mechanics.pan_backlash, as
// `calibrate mast --joints backlash` fits it): after a move of sign s the pan is the commanded
// pan + pan_offset − s·b/2, so each direction of the move has its own pan offset. Solves for both
// and keeps the one whose move from `current` has the sign it assumed (a move of zero keeps
// `current_approach`, ±1). A target ahead of the current pan (in the last move's direction) is
// reached by going on; one behind it by a reversal that also takes up the lost motion. Within the
// lost motion ahead, both sides are consistent (going on, or reversing by more than b): the
// current approach's is kept, the smaller move without a reversal. Only when a side has no
// solution (the joint limits) can neither be; then the current approach's result is returned,
// with `consistent` false. Without backlash it is solve() and the move's sign.
struct BacklashAwareResult {
  Result result;
  int approach = 1;        // the sign of the pan move to the chosen joints (its backlash side)
  bool consistent = true;  // the chosen solution's move has the sign its offset assumed
};
BacklashAwareResult solve_with_backlash(const rover::Rig& rig, const std::string& camera, const Vec3d& target_in_rover,
                                        const std::optional<Vec2d>& aim_pixel, const rover::PanTiltModel& limits,
                                        const Joints& current, int current_approach);

// The target's image in the masthead camera at the given joints (no value when it has none).
std::optional<Vec2d> image_at(const rover::MastParams& mast, const camera::CameraModel& masthead_model,
                              const Vec3d& target_in_rover, double pan, double tilt);

}  // namespace mastsim::pointing
