#pragma once
// Internal to scenes/: the scene and plan readers use io's JSON node (errors name the field).
#include "io/json.hpp"

namespace mastsim::scenes::detail {
using json = io::json;
using Node = io::JsonNode;
using geometry::Vec3d;
using io::parse_json;
}  // namespace mastsim::scenes::detail

namespace mastsim::scenes {
struct Board;
struct Scene;
namespace detail {
// A board object of a scene or plan; `toward` is the default point it faces.
Board parse_board(const Node& n, const Vec3d& toward, int index);
// The rover's pose fields (position_m, yaw_deg, pitch_deg, roll_deg) into site_from_rover.
geometry::Rigid3 parse_rover_pose(const Node& n, const geometry::Rigid3& fallback);
}  // namespace detail
}  // namespace mastsim::scenes
