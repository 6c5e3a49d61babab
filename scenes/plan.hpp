#pragma once
// Plans: what a dataset records, item by item (docs/dataset.md). The built-in plans are the data
// files in scenes/plans/ (embedded at build time); users copy and edit them.
#include <optional>
#include <utility>
#include <string>
#include <vector>

#include "scenes/scene.hpp"

namespace mastsim::scenes {

inline constexpr int kPlanVersion = 1;

struct PlanItem {
  std::string id;
  std::vector<std::string> cameras;
  double pan = 0, tilt = 0;               // true joint angles
  // A second mast pose within the item (`"repoint"`, docs/dataset.md): after the other cameras'
  // exposures the mast moves to these joints, and `cameras` (mast cameras of the item) are
  // exposed there. A handoff into a pair re-pointed by the exact pointing solver uses it.
  struct Repoint {
    std::vector<std::string> cameras;
    double pan = 0, tilt = 0;
  };
  std::optional<Repoint> repoint;
  Rigid3 site_from_rover;                 // the rover's pose for this item
  std::optional<std::vector<Board>> boards;  // replaces the scene's boards when given
  std::vector<Vec3d> targets;             // pointing targets, site frame (on the ground)
  // The prism survey the item's rover frame comes from (`"survey"`, docs/dataset.md). Items with
  // different surveys had the rover's prisms set up and measured anew (the paper's separate
  // camera calibrations, its Table II): their prisms' centring is drawn anew, and the calibration
  // fits each survey its own rover frame. Empty: the plan's one survey.
  std::string survey;

  bool repointed(const std::string& camera) const;
  // The true joints `camera` is exposed at: the repoint's for its cameras, the item's otherwise.
  std::pair<double, double> joints(const std::string& camera) const;
};

// A handoff benchmark plan (docs/handoff.md): every item shows targets to the current stereo
// pair `from` (<from>_left, <from>_right) and the next pair `to`, all four cameras at the item's
// joints. Besides the bricks' tapes, each item samples points on rocks and on the terrain in the
// current-left image.
struct HandoffSpec {
  std::string from, to;   // camera pair bases: pancam, navcam, hazcam
  int rock_points = 0;    // per item
  int terrain_points = 0; // per item
  std::vector<std::string> cameras() const {
    return {from + "_left", from + "_right", to + "_left", to + "_right"};
  }
};

struct Plan {
  std::string name;
  std::string source;  // file path or "<built-in NAME>"
  std::string text;    // the plan file as read (its hash identifies the dataset)
  std::string description;
  int spp = 16;
  std::vector<PlanItem> items;
  std::optional<HandoffSpec> handoff;
  // The campaign session the plan is recorded in (`"session"`): "camera-cal" for the camera
  // calibration, anything else for the sessions after it (an error profile's mount shift
  // happens in between). Without the field: "camera-cal" for a plan named camera-cal, "later"
  // otherwise.
  std::string session = "later";
};

// A built-in plan name (camera-cal, mast-cal, pointing) or a plan file. Throws InputError naming
// the file and the JSON path of a bad field, or listing the built-in names.
Plan load_plan(const std::string& name_or_path, const Scene& scene);
Plan parse_plan(const std::string& text, const std::string& source, const Scene& scene);
std::vector<std::string> builtin_plan_names();

// The scene as one item sees it: the item's rover pose and boards.
Scene scene_for_item(const Scene& scene, const PlanItem& item);

}  // namespace mastsim::scenes
