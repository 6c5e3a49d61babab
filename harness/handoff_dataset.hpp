#pragma once
// The handoff benchmark's targets, chosen while a handoff plan's item is rendered
// (docs/handoff.md). For each item: the bricks' reflective tapes seen by both current cameras,
// and points sampled on rocks and on the terrain in the current-left image. Each target's
// current-pair points are given as a user would give them (integer clicks, detected tape
// centroids, or exact); the target itself is the point that the current-left point sees along its
// exact pixel ray, so a perfect method scores 0. Its truth rows: the exact projection into each
// next-pair camera with the attributes the scorer breaks results down by.
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "render/renderer.hpp"
#include "scenes/plan.hpp"

namespace mastsim::harness {

enum class Clicks { integer, detected, exact };
// "integer", "detected" or "exact"; InputError naming --clicks otherwise.
Clicks parse_clicks(const std::string& name);
std::string clicks_name(Clicks c);

// Side of the window the truth's texture measure is taken over (the benchmark's template size).
inline constexpr int kTextureWindow = 31;
// Occluding edges are sought this far from a target's projection; edge_px = this value means
// "none within it".
inline constexpr double kEdgeSearchPx = 60;

// Render options for probing what pixel-centre rays hit (depth and ids only): one sample, no
// refinement, no shadows, no sensor noise, one thread.
render::RenderOptions depth_probe_options();

struct HandoffTargets {
  nlohmann::json targets = nlohmann::json::array();  // public: target, kind, left_u/v, right_u/v
  nlohmann::json truth = nlohmann::json::array();    // truth rows (docs/handoff.md)
  // A person's integer clicks on each tape's centre in the next-pair cameras where it is seen:
  // the reference the paper scored its handoffs against (rows: target, camera, uv).
  nlohmann::json person_clicks = nlohmann::json::array();
};

struct HandoffView {
  camera::CameraModel model;  // exact, site frame (as written beside the image)
  const render::Frame* frame = nullptr;
};

// `views` holds the item's four cameras. Deterministic in (seed, item index). `aim_px`: the
// person's aim σ per axis before the integer pixel (the error profile's click_aim_px), for integer
// clicks on the tapes, in the current pair and in the next; 0 rounds the exact image of the tape.
HandoffTargets choose_handoff_targets(const render::World& world, const scenes::Scene& item_scene,
                                      const scenes::HandoffSpec& spec, const scenes::PlanItem& item,
                                      size_t item_index, uint64_t seed, Clicks clicks,
                                      const std::map<std::string, HandoffView>& views, double aim_px = 0);

}  // namespace mastsim::harness
