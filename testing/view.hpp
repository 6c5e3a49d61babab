#pragma once
// mastsim::testing: views rendered in memory with their exact truth, for image-in-the-loop tests
// in another project's test suite (docs/testing.md). A view is one camera of the scene's rig at
// given pan and tilt joint angles, optionally a window of its frame, rendered at a given sample
// count and seed: the image (DN), depth, object ids, the exact camera model of the image and the
// truth of every scene feature. Nothing is written to disk unless View::write is called.
//
// Deterministic: the renderer addresses its random numbers by (seed, item, pixel, sample), so the
// same scene, spec and seed give the same bytes on any machine and thread count.
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "camera/camera_model.hpp"
#include "render/renderer.hpp"
#include "render/truth.hpp"
#include "scenes/scene.hpp"

namespace mastsim::testing {

// A window of a camera's frame: pixel (x, y) of the view is pixel (x0 + x, y0 + y) of the frame.
struct Window {
  int x0 = 0, y0 = 0;
  int width = 320, height = 240;
};

struct ViewSpec {
  std::string camera = "navcam_left";  // a camera of the scene's rig
  double pan = 0, tilt = 0;            // joint angles, rad
  std::optional<Window> window;        // none: the full frame
  int spp = 4;                         // samples per pixel (edges are refined adaptively)
  uint64_t seed = 1;
  uint64_t item = 0;                   // a second view with the same seed but its own noise
  bool noise = true;                   // sensor shot and read noise (seeded)
};

// A window centred on a pixel of the full frame (clamped so it stays inside the frame).
Window window_around(const camera::CameraModel& full_frame, const camera::Vec2d& centre, int width, int height);

struct View {
  ViewSpec spec;
  camera::CameraModel model;       // the exact model of this image (the window's), site frame
  camera::CameraModel full_model;  // the camera's whole frame at the same joints
  render::Frame frame;             // image DN (frame.image), depth (m, +inf: sky), ids (0: sky)
  std::vector<render::FeatureTruth> truth;  // every scene feature, projected through `model`

  int width() const { return frame.width; }
  int height() const { return frame.height; }
  int bits() const { return frame.image.bits; }
  const std::vector<uint16_t>& dn() const { return frame.image.dn; }
  uint16_t dn_at(int x, int y) const;
  float depth_at(int x, int y) const;
  uint16_t id_at(int x, int y) const;
  // The truth of one feature by id ("inner_centre/dot/3/7"); null if the scene has none.
  const render::FeatureTruth* feature(const std::string& id) const;
  // The visible features (in frame, facing the camera, unoccluded) whose id starts with `prefix`
  // and, if `kind` is not empty, of that kind (dot, tape, tag_corner, brick_corner, prism, ...).
  std::vector<render::FeatureTruth> visible(const std::string& prefix = "", const std::string& kind = "") const;
  // Writes image.png, depth.exr, ids.png, the model (camera.cahvor / .cahvore) and truth.csv.
  void write(const std::filesystem::path& dir) const;
};

// A scene to render views of. Copies share the scene and its worlds; render() may be called from
// several threads.
//
// Speed: building the Embree world (the scene's geometry and its BVH) takes longer than
// rendering a small window, so it is built once per camera and kept. A world is built in a frame
// centred on an origin near the camera, for float accuracy (render/world.hpp): here the camera's
// centre at pan 0, tilt 0, which a view at other joints is within the mast head's size of. The
// origin depends on the camera only, so a view's bytes do not depend on which views came before.
class Renderer {
 public:
  Renderer();                                              // the embedded default scene
  explicit Renderer(const std::filesystem::path& scene_file);  // a scene file (docs/scene.md)
  explicit Renderer(scenes::Scene scene);
  const scenes::Scene& scene() const { return *scene_; }
  // The full frame's model of a camera at the joints (to choose a window before rendering).
  camera::CameraModel full_model(const ViewSpec& spec) const;
  View render(const ViewSpec& spec) const;
  // The same with every renderer option given (spp, seed, noise of `spec` are ignored).
  View render(const ViewSpec& spec, const render::RenderOptions& options) const;

 private:
  struct Cache;
  std::shared_ptr<const scenes::Scene> scene_;
  std::shared_ptr<const std::vector<scenes::Feature>> features_;
  std::shared_ptr<Cache> cache_;  // the Embree world per camera, built on first use
};

// The embedded default scene, parsed once per process.
const Renderer& default_renderer();
// A view of the default scene.
View render_view(const ViewSpec& spec);

}  // namespace mastsim::testing
