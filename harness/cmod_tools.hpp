#pragma once
// The `mastsim cmod` tools: stream projection and unprojection, model summaries.
#include <iosfwd>
#include <string>

#include <nlohmann/json.hpp>

#include "camera/camera_model.hpp"

namespace mastsim::harness {

// Reads lines "x y z" (points in the model's frame) and writes "u v" with 17 significant digits,
// "nan nan" where the point cannot be projected. Blank lines and '#' comments are skipped.
// Throws InputError("stdin", line, ...) for a malformed line; nothing is written past it.
void cmod_project(const camera::CameraModel& m, std::istream& in, std::ostream& out);

// Reads lines "u v" and writes "ox oy oz dx dy dz" (ray origin and unit direction, model frame),
// six "nan" where the pixel cannot be unprojected.
void cmod_unproject(const camera::CameraModel& m, std::istream& in, std::ostream& out);

// kind, width, height, hs, hc, vs, vc, theta (rad), theta_deg, fields of view (rad and deg).
nlohmann::json cmod_info(const camera::CameraModel& m);

// Horizontal and vertical field of view: the angle swept by the rays of the image's middle row
// (from x = -0.5 to W-0.5) and middle column; NaN when an edge ray cannot be unprojected.
std::pair<double, double> field_of_view(const camera::CameraModel& m);

}  // namespace mastsim::harness
