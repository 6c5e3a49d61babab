#pragma once
// `mastsim point solve` and `mastsim point experiment`: exact pointing on a rig, and the paper's
// Table VI experiment rendered end to end (docs/pointing.md).
//
// The experiment, per range R (10, 6, 2 m by default) and trial:
//  1. The mast looks at the range: the rig's own solver points the left camera's image centre at
//     the ground R metres ahead (the same pose for every trial at R). Both cameras render there.
//  2. A random ground point at about R metres with a random lateral offset; the "click" is the
//     integer pixel nearest its projection in the left image, and the target P is what that
//     pixel's centre ray actually sees (the rendered depth along the exact pixel ray).
//  3. Its right-image correspondence: from truth (P's exact projection) or by image matching
//     (NCC of a patch around the click along the epipolar band, then affine Lucas-Kanade
//     refinement to sub-pixel).
//  4. Triangulation (midpoint of the two rays) and the pointing solve with the rig the rover
//     believes in (the true one, or the calibrated one from --cal), for the left camera's aim
//     pixel; the mast moves exactly to the solved joints.
//  5. The view at the new joints is rendered with the TRUE rig (a window around the aim pixel: an
//     exact subframe of the model, cmod's shift); the target's landing pixel is measured by exact
//     projection of P through the true model and by detection (the clicked patch matched in the
//     new image, warped by the geometry the rover believes in, then refined).
//  6. Once more from the new view: the landing measurement is the new click (truth mode: the exact
//     landing; match mode: the detected one), its right correspondence again from truth or by
//     matching in the new right image, re-triangulate, re-point, render, measure.
// Landing errors are measured pixel minus aim pixel.
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "camera/camera_model.hpp"
#include "harness/campaign.hpp"
#include "pointing/pointing.hpp"
#include "rover/rig.hpp"

namespace mastsim::harness {

// ---- point solve ----------------------------------------------------------------------------

// The masthead camera `name` of the rig; InputError(flag) for an unknown or a body camera.
const rover::RigCamera& pointing_camera(const rover::Rig& rig, const std::string& name, const std::string& flag);

// The aim pixel of a pointing: `aim`, checked to be finite and inside the model's image, or the
// image centre; InputError(flag) otherwise. `mastsim point solve` and the Python module share it.
camera::Vec2d aim_pixel(const camera::CameraModel& model, const std::optional<camera::Vec2d>& aim, const std::string& flag);

struct PointSolveRequest {
  std::optional<std::filesystem::path> scene;
  std::string camera;
  geometry::Vec3d target_in_rover = geometry::Vec3d::Zero();
  std::optional<camera::Vec2d> aim;  // default: the image centre
  std::optional<std::filesystem::path> cal;
  pointing::Joints current;  // the joints the mast is at (the choice among solutions follows them)
};

// The JSON of `mastsim point solve`: {"pan_rad", "tilt_rad", "solutions": [...], ...}. Throws
// InputError (exit 2) for bad input and, with the solver's reason, when the target cannot be
// reached.
nlohmann::json point_solve(const PointSolveRequest& request);

// The JSON of one solution (pan_rad, tilt_rad, range_m, in_front, projects, residual_px, in_limits).
nlohmann::json solution_json(const pointing::Solution& s);

// ---- point experiment -----------------------------------------------------------------------

enum class Correspondence { truth, match };
// "truth" or "match"; InputError naming --correspondence otherwise.
Correspondence parse_correspondence(const std::string& name);
// "10,6,2": positive finite ranges in metres, at most 16, no duplicates; InputError naming
// --ranges otherwise.
std::vector<double> parse_ranges(const std::string& text);
// A range's key in the report: the shortest text that reads back to it ("10", "6", "2.5").
std::string range_key(double range_m);

struct PointingExperimentRequest {
  std::optional<std::filesystem::path> scene;
  std::string camera = "navcam";  // the stereo pair <base>_left / <base>_right (or the left camera's name)
  int trials = 50;                // per range
  std::vector<double> ranges{10, 6, 2};
  std::optional<std::filesystem::path> cal;  // the rover's belief: calibrated rig (default: the true rig)
  Correspondence correspondence = Correspondence::truth;
  uint64_t seed = 1;
  // The error profile: off (no sensor noise), default, or rocky8 (default plus the true mast's
  // mechanics, drawn from the seed: docs/errors.md).
  std::string noise = "default";
  std::filesystem::path out;
  int spp = 16;       // samples per pixel of every render
  int window = 128;   // side of the windows rendered around where the target is expected, pixels
  int patch = 41;     // side of the matched patch, pixels (odd)
  int threads = 0;
  bool progress = false;  // progress on stderr
  Shard shard;            // trials i with i mod n == k - 1 (i counts range by range)
};

// Runs the experiment's trials into OUT/trials/ (a campaign folder, harness/campaign.hpp: a trial
// already recorded for this campaign is kept, so a re-run resumes) and, unsharded, writes
// OUT/report.json and OUT/landing_errors.png and returns the report; sharded, it returns
// {"shard", "trials_written"}. Nothing is written when the request is bad (everything is
// validated first) or OUT holds another campaign.
nlohmann::json run_pointing_experiment(const PointingExperimentRequest& request);

// `point experiment merge OUT`: checks that every trial of OUT's campaign is recorded, intact
// and of that campaign, then writes the report as an unsharded run would (the same bytes).
nlohmann::json merge_pointing_experiment(const std::filesystem::path& out);

// The paper's Table VI (rms pixel errors, first and second pointing, Δx and Δy).
nlohmann::json paper_table_vi();

// Table VI as text: measured figures beside the paper's, one line per range.
std::string table_vi_text(const nlohmann::json& report);

}  // namespace mastsim::harness
