#pragma once
// Ground truth of a rendered frame: each scene feature's exact projection and visibility.
#include <string>
#include <vector>

#include "camera/camera_model.hpp"
#include "render/world.hpp"

namespace mastsim::render {

struct FeatureTruth {
  scenes::Feature feature;
  bool projects = false;  // the model gives it an image
  camera::Vec2d uv{0, 0};
  bool in_frame = false;  // uv inside [-0.5, W-0.5] × [-0.5, H-0.5]
  bool visible = false;   // in frame, its face turned to the camera, and nothing in between
};

// `model_in_site` must be the exact model written beside the image (its shortest-digit text
// reads back to the same doubles, so truth uv equals the projection through the written file).
std::vector<FeatureTruth> feature_truth(const World& world, const camera::CameraModel& model_in_site,
                                        const std::vector<scenes::Feature>& features);

// True when something lies on the segment from `from` to `to` (site frame), short of `to` by
// max(1 mm, 1e-4 of the distance) plus `stop_short_m`.
bool occluded(const World& world, const geometry::Vec3d& from, const geometry::Vec3d& to, double stop_short_m = 0);

// How far short of a feature a sight line stops: a prism's centre lies inside its sphere.
double sight_margin(const scenes::Feature& f);

}  // namespace mastsim::render
