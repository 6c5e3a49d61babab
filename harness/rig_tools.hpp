#pragma once
// `mastsim rig model`: a rig camera's true model at a mast pose as JPL model text, in the site,
// rover or masthead frame. The site-frame text is exactly what `mastsim render` writes to
// OUT/camera.cahvor (or .cahvore): the render job formats its model with site_model_text too.
#include <optional>
#include <string>
#include <string_view>

#include "camera/camera_model.hpp"
#include "scenes/scene.hpp"

namespace mastsim::harness {

enum class ModelFrame { site, rover, masthead };

// "site", "rover" or "masthead".
std::string frame_name(ModelFrame frame);
// The frame a name denotes; nullopt for anything else.
std::optional<ModelFrame> model_frame_from_name(std::string_view name);

// The text of a site-frame true model, byte for byte as `mastsim render` writes it.
std::string site_model_text(const camera::CameraModel& model_in_site);

// A rig camera's true model in `frame` at mast joint angles (pan, tilt):
//   site:     Scene::camera_in_site (what `mastsim render` renders through);
//   rover:    Rig::model_in_rover;
//   masthead: the masthead-frame model (pan and tilt ignored); only for masthead cameras.
// Throws std::invalid_argument naming the known cameras for an unknown camera, and
// InputError("--frame", 0, "masthead", ...) for a body camera in the masthead frame.
camera::CameraModel rig_model(const scenes::Scene& scene, const std::string& camera, double pan, double tilt,
                              ModelFrame frame);

// rig_model as JPL model text with a comment naming the frame (and the pose in the rover frame).
// For the site frame this is site_model_text(rig_model(...)).
std::string rig_model_text(const scenes::Scene& scene, const std::string& camera, double pan, double tilt,
                           ModelFrame frame);

}  // namespace mastsim::harness
