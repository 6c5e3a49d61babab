#include "harness/rig_tools.hpp"

#include <charconv>

#include "camera/model_file.hpp"
#include "core/error.hpp"

namespace mastsim::harness {
namespace {

// The same words as the pixel_convention metadata of `mastsim render` (harness/render_job.cpp).
using camera::kPixelConvention;

// The shortest text that reads back to the same double.
std::string shortest(double x) {
  char buf[64];
  const auto r = std::to_chars(buf, buf + sizeof buf, x);
  return std::string(buf, r.ptr);
}

const rover::RigCamera& masthead_camera(const scenes::Scene& scene, const std::string& camera) {
  const rover::RigCamera& cam = scene.rover.rig.camera(camera);
  if (cam.mount != rover::Mount::masthead) {
    throw InputError("--frame", 0, "masthead",
                     "camera '" + camera + "' is on the rover body, not the masthead; use --frame rover or site");
  }
  return cam;
}

}  // namespace

std::string frame_name(ModelFrame frame) {
  switch (frame) {
    case ModelFrame::site:
      return "site";
    case ModelFrame::rover:
      return "rover";
    case ModelFrame::masthead:
      return "masthead";
  }
  return "site";
}

std::optional<ModelFrame> model_frame_from_name(std::string_view name) {
  for (const ModelFrame f : {ModelFrame::site, ModelFrame::rover, ModelFrame::masthead}) {
    if (name == frame_name(f)) return f;
  }
  return std::nullopt;
}

std::string site_model_text(const camera::CameraModel& model_in_site) {
  return camera::format_model(model_in_site, {"mastsim true camera model, site frame (x north, y east, z down); " +
                                                  std::string(kPixelConvention)});
}

camera::CameraModel rig_model(const scenes::Scene& scene, const std::string& camera, double pan, double tilt,
                              ModelFrame frame) {
  switch (frame) {
    case ModelFrame::site:
      return scene.camera_in_site(camera, pan, tilt);
    case ModelFrame::rover:
      return scene.rover.rig.model_in_rover(scene.rover.rig.camera(camera), pan, tilt);
    case ModelFrame::masthead:
      return masthead_camera(scene, camera).model;
  }
  return scene.camera_in_site(camera, pan, tilt);
}

std::string rig_model_text(const scenes::Scene& scene, const std::string& camera, double pan, double tilt,
                           ModelFrame frame) {
  const camera::CameraModel m = rig_model(scene, camera, pan, tilt, frame);
  if (frame == ModelFrame::site) return site_model_text(m);
  std::string comment = "mastsim true camera model of " + camera + ", ";
  if (frame == ModelFrame::masthead) {
    comment += "masthead frame (x forward, y right, z down at pan 0, tilt 0)";
  } else if (scene.rover.rig.camera(camera).mount == rover::Mount::body) {
    comment += "rover frame (x forward, y right, z down); a body camera, fixed to the rover";
  } else {
    comment += "rover frame (x forward, y right, z down) at pan " + shortest(pan) + " rad, tilt " +
               shortest(tilt) + " rad";
  }
  return camera::format_model(m, {comment + "; " + kPixelConvention});
}

}  // namespace mastsim::harness
