// The embedded default scene: a Rocky8-like rover at the site origin facing north, with the
// paper's experiments laid out around it (Fig. 4 board positions for mast calibration, bricks at
// 6 m and 2 m for the handoffs, a target rock at 10 m).
#include "scenes/scene.hpp"

namespace mastsim::scenes {

const std::string& default_scene_json() {
  static const std::string text = R"json({
  "mastsim_scene": 1,
  "name": "rocky8-default",
  "seed": 1,
  "lighting": {"sun_azimuth_deg": 140, "sun_elevation_deg": 50, "sun_irradiance": 1.0,
               "sky_ambient": 0.3, "sky_radiance": 0.35},
  "terrain": {"seed": 7, "size_m": 32, "resolution_m": 0.08, "relief_m": 0.02, "correlation_m": 1.5},
  "rover": {"position_m": [0, 0, 0], "yaw_deg": 0, "body": true},
  "boards": [
    {"name": "outer_left",   "position_m": [8.5, -3.4, -1.0]},
    {"name": "outer_centre", "position_m": [9.6,  0.9, -0.9]},
    {"name": "outer_right",  "position_m": [6.2,  5.8, -1.0]},
    {"name": "inner_left",   "position_m": [2.2, -2.6, -0.55]},
    {"name": "inner_near",   "position_m": [1.7, -0.6, -0.45]},
    {"name": "inner_centre", "position_m": [3.8, -0.9, -0.6]},
    {"name": "inner_mid",    "position_m": [4.6,  2.0, -0.7]},
    {"name": "inner_right",  "position_m": [2.4,  2.6, -0.55]}
  ],
  "bricks": [
    {"name": "brick_6m_left",  "position_m": [6.0, -0.35, 0], "on_ground": true},
    {"name": "brick_6m_right", "position_m": [6.1,  0.40, 0], "on_ground": true},
    {"name": "brick_2m_left",  "position_m": [2.0, -0.25, 0], "on_ground": true},
    {"name": "brick_2m_right", "position_m": [2.1,  0.30, 0], "on_ground": true}
  ],
  "rocks": [
    {"name": "target",    "position_m": [10.0, 0.2], "generate": {"seed": 3, "size_m": 0.35}},
    {"name": "rock_west", "position_m": [5.0, -4.5], "generate": {"seed": 5, "size_m": 0.6}},
    {"name": "rock_east", "position_m": [7.5, 3.0],  "generate": {"seed": 9, "size_m": 0.45}}
  ]
})json";
  return text;
}

}  // namespace mastsim::scenes
