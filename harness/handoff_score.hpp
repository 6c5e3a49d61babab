#pragma once
// The scorer of the camera-handoff benchmark (issue 14), Middlebury/KITTI style: a dataset folder
// D holds the inputs (D/targets.csv) and, kept apart, the truth (D/truth/targets.csv); a method
// writes one prediction CSV; this scorer is the only code that reads truth/.
//
// Files (a contract; columns after the named ones are tolerated and ignored, in the header and
// in the rows; fields are trimmed of spaces and tabs; blank lines are skipped; no quoting):
//
//   D/targets.csv         target,kind,left_u,left_v,right_u,right_v
//       One row per target. kind: any one word (tape, rock, terrain, ...). left_u, left_v: the
//       target in the current left camera (required numbers); right_u, right_v: in the current
//       right camera (numbers, or both empty). The target id's first path component is the
//       dataset item (p03/brick_6m_left/tape/2 -> p03).
//   D/truth/targets.csv   target,camera,u,v,x,y,z,range_m,texture,edge_px,view_change_deg,visible
//       One row per target and next-pair camera: (u, v) the exact projection of the target's
//       rover-frame point (x, y, z) [m] in that camera; range_m, texture [DN], edge_px,
//       view_change_deg (numbers, not negative; the angle at most 180); visible 1 or 0 (0: u, v
//       may be empty). Every target of targets.csv has at least one row, and every row's
//       target is in targets.csv. Camera names are letters, digits, '_', '-', '.'.
//   D/truth/person_clicks.csv   target,camera,u,v   (optional)
//       A person's integer click on a target (the bricks' tapes) in a next-pair camera: the
//       reference the paper scored its handoffs against. Each row's (target, camera) has a truth
//       row, at most once; u, v required numbers.
//   <method>.csv          target,camera,u,v,status,score,time_us
//       The method's name is the file stem. status: ok or one word naming a failure; ok rows
//       need u, v; other rows may leave them empty; score, time_us: a number or empty.
//
// Pixels: (0,0) is the centre of the top-left pixel, x right, y down. The error of a row is
// predicted minus true (dx, dy) and its norm sqrt(dx² + dy²), in pixels.
//
// A row is a failure when its status is not ok, or its error exceeds kHandoffFailurePx. A truth
// row without a prediction is a failure with status "missing" (a status that is not ok, so it
// counts as flagged; unflagged failures are the ok rows beyond the threshold). Non-visible truth
// rows are left out of every figure and counted apart (n_not_visible, and ok_on_not_visible:
// how many of them the method called ok).
//
// Figures per method and camera (report.json: methods.<method>.<camera>):
//   n                    visible truth rows
//   n_ok                 of these, rows with status ok
//   n_scored             rows that are not failures (the error statistics are over these)
//   n_failures, n_missing, unflagged_failures (status ok, error > threshold)
//   failures_by_status   {status: count}, "ok" for the unflagged ones
//   failure_rate         n_failures / n                      (null when n = 0)
//   flagged_share        (n_failures - unflagged) / n_failures (null without failures)
//   median_px, p95_px, max_px, rms_px   of the error norm     (null when n_scored = 0)
//   bias_px              [mean dx, mean dy]
//   sigma_px             [std dx, std dy] about the bias, population (divide by n_scored), so
//                        rms_px² = |bias_px|² + |sigma_px|²
//   precision            101 shares of the n visible rows with status ok and error <= t, for
//                        t = k / 10 px, k = 0..100 (nulls when n = 0)
//   precision_at         {"1", "2.5", "4"}: the same at 1, 2.5 and 4 px (the paper's figures)
//   frac_hist            {"u": [20], "v": [20]}: counts of the fractional part (x - floor x) of
//                        the ok predictions' u and v, 20 bins over [0, 1) (pixel-locking)
//   by                   {item, kind, texture, edge_px, view_change_deg, range_m}: per bin n,
//                        n_scored, n_failures, failure_rate, median_px, p95_px. item and kind:
//                        one bin per word; the numeric attributes: the quartiles of the
//                        camera's visible truth rows (linear interpolation, equal edges merged),
//                        the same edges for every method (top-level attribute_bins); a bin is
//                        [lo, hi), the last one [lo, hi]
//   n_not_visible, ok_on_not_visible
//   time_us              {n, median, p95} of the rows' time_us (nulls when none)
//   against_person_clicks  (with truth/person_clicks.csv) the paper's error: predicted minus the
//                        person's click, over the n targets with a click; n_scored: the ok ones
//                        (no failure threshold: the paper's maximum is over every target);
//                        n_beyond_failure_px: of these, beyond kHandoffFailurePx; median_px,
//                        p95_px, max_px, rms_px, bias_px, sigma_px as above
// Percentiles interpolate linearly between order statistics at position p·(n−1) (numpy's
// default). Top level: software, benchmark, dataset, method_files, methods_order (as given),
// cameras, n_targets, failure_threshold_px, pixel_convention, precision_thresholds_px,
// frac_hist_bins, attribute_bins, attribute_binning, statistics (the definitions in words),
// truth (per camera: n_rows, n_visible, n_not_visible and the truth's own frac_hist).
//
// Outputs in `out` (created), each written atomically, report.json last:
//   report.json, summary.md (a table per camera, then the figures per attribute bin),
//   errors_<method>.png      per target: dx and dy against the target's index in targets.csv,
//                            one panel per camera, a pair's left and right side by side (the
//                            paper's Figs. 6 and 8); failures marked along the bottom
//   precision_<camera>.png   the precision curves of all methods
//   scatter_<method>_<camera>.png   (dx, dy) of the scored rows, with the bias and 1 px and
//                            threshold circles
// The report never holds NaN (null instead) and is the same bytes for the same inputs.
//
// Everything is read and checked before anything is written: bad input throws
// InputError(file, line, field, message): a missing file, a bad header, a non-numeric or
// non-finite number where one is required, a target or camera not in the truth, duplicate
// (target, camera) rows, status ok without u, v, two prediction files with the same stem (or
// whose plot names would clash).
#include <filesystem>
#include <vector>

#include <nlohmann/json.hpp>

namespace mastsim::harness {

// A prediction with a larger error is a failure (pixels).
inline constexpr double kHandoffFailurePx = 5.0;
// The precision curve: thresholds k / kHandoffPrecisionPerPx px, k = 0..kHandoffPrecisionSteps.
inline constexpr int kHandoffPrecisionSteps = 100;
inline constexpr double kHandoffPrecisionPerPx = 10.0;
// Bins of the fractional-part histograms over [0, 1).
inline constexpr int kHandoffFracBins = 20;
// Quantile bins per numeric attribute (quartiles).
inline constexpr int kHandoffAttributeBins = 4;
// The clean subset (methods.<m>.<camera>.clean): textured targets away from occluding edges, the
// conditions a refinement is judged on. 20 px: a 31 × 31 template's half side (15) plus the
// refinement's reach; 4 DN: about three times the sensor's noise at the terrain's level (8-bit).
inline constexpr double kHandoffCleanEdgePx = 20;
inline constexpr double kHandoffCleanTexture = 4;

// Scores the prediction files against dataset/truth and writes the outputs into `out` (see above).
// Returns the report (what report.json holds).
nlohmann::json score_handoff(const std::filesystem::path& dataset, const std::vector<std::filesystem::path>& predictions,
                             const std::filesystem::path& out);

// Reads and checks what score_handoff reads (targets.csv, truth/targets.csv, truth/person_clicks.csv
// when there, the prediction files) with the same InputErrors, and writes nothing. Returns the
// number of prediction rows.
size_t check_handoff_inputs(const std::filesystem::path& dataset, const std::vector<std::filesystem::path>& predictions);

}  // namespace mastsim::harness
