#pragma once
// Internal to scenes/: the scene and plan readers use io's JSON node (errors name the field).
#include <map>
#include <string>
#include <vector>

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
// Object names (boards, bricks, rocks) prefix their features' ids in truth ("b0/dot/3/7"), so
// one name is one object: `names` maps each name taken to the JSON path that took it. A name
// taken before, empty or holding '/' fails at `object`'s name (or at `object` for a default
// name).
void claim_name(std::map<std::string, std::string>& names, const Node& object, const std::string& name);
// Each board's AprilTag is its identity in the images: two boards in one view may not share it.
void check_tag_ids(const std::vector<Board>& boards, const Node& list);
}  // namespace detail
}  // namespace mastsim::scenes
