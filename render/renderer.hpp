#pragma once
// Renders one frame of a World through an exact camera model.
//
// Every sample's primary ray comes from the camera model itself (through its RayTable, exact to
// 2e-9 px measured, 1e-6 px stated and tested). Each pixel takes `spp` stratified, jittered
// samples, traced by Embree as coherent packets of the device's native width (16 on AVX-512, 8 on
// AVX and AVX2, 4 on SSE; the samples, their order and their sums do not depend on it). Where they
// disagree (an edge: different objects, or a radiance spread), the pixel gets (2k)² more samples
// on a finer grid (k = ceil(√spp); at most 32 × 32). Shading: a sun with shadow rays, sky
// ambient, Lambertian albedo; reflective tape (on boards and bricks) and prisms are
// retro-reflective, brighter than white. Flat objects (boards, brick faces) are intersected again
// in double precision, so dot edges and their depth are exact. Terrain and rocks take their
// procedural albedo (scenes/albedo.hpp) at the hit point in their own frame, band-limited to the
// pixel's footprint there (range × the model's pixel angle, widened at grazing incidence) and
// evaluated once per quadrant of a pixel and object, at the centroid of its samples there. Samples
// are addressed by counters (seed, item, pixel, sample): the output does not depend on thread
// count or tile order.
//
// Exposure (docs/render.md, "Exposure"): sensor.exposure as given, or automatic as a flight
// camera's: metered per shot on a fixed low-resolution preview of the shot's full frame, so that
// the `percentile` quantile of its radiance reads `target` of full scale, in steps of 1/16 stop.
// The preview has no random numbers, so the exposure depends on the scene and the full frame only:
// not on the item, seed, thread count or packet width, nor on the window rendered, when
// auto_exposure.frame names the full frame a window (a subframe) is cut from.
#include <functional>
#include <optional>

#include "camera/camera_model.hpp"
#include "render/sensor.hpp"
#include "render/world.hpp"

namespace mastsim::render {

struct AutoExposure {
  bool enabled = false;         // false: sensor.exposure as given
  double percentile = 0.99;     // this quantile of the preview's radiance ...
  double target = 0.85;         // ... reads this fraction of full scale (before noise)
  int preview_samples = 4096;   // preview rays over the full frame, one per block, about
  // The full frame of the shot: for a window (a subframe of a camera's frame), the model of the
  // whole frame, so the window is exposed as the full frame is. None: the model rendered.
  std::optional<camera::CameraModel> frame;
};

struct RenderOptions {
  int spp = 16;
  bool adaptive = true;
  bool shadows = true;
  uint64_t seed = 1;
  uint64_t item = 0;   // frame id within a dataset: its own random streams
  int threads = 0;     // 0: all cores
  int packet_width = 0;  // rays per Embree packet call: 4, 8 or 16; 0: the device's native width
  // A white board facing the sun reads about 0.65 of full well, reflective tape saturates.
  SensorSpec sensor = [] {
    SensorSpec s;
    s.exposure = 0.6;
    return s;
  }();
  AutoExposure auto_exposure;
  // Called with the fraction of rows done, from one thread at a time.
  std::function<void(double)> progress;
};

struct Frame {
  int width = 0, height = 0;
  std::vector<float> radiance;  // mean sample radiance per pixel (linear)
  std::vector<float> depth;     // range along the pixel-centre ray, metres; +inf where it hits nothing
  std::vector<uint16_t> ids;    // object id (World object id) at the pixel centre, 0 = sky
  SensorImage image;            // radiance through the sensor model
  uint64_t primary_rays = 0, shadow_rays = 0;  // primary includes the pixel-centre rays
  uint64_t refined_pixels = 0;
  double exposure = 0;        // the exposure the sensor used: sensor.exposure, or the metered one
  bool auto_exposed = false;  // metered (auto_exposure.enabled)
};

// Throws std::invalid_argument for bad options (spp < 1, a model without image size).
Frame render_frame(const World& world, const camera::CameraModel& model_in_site, const RenderOptions& options);

// The exposure auto-exposure gives the shot whose full frame is `frame` (options.auto_exposure's
// percentile, target and preview_samples; shadows as options.shadows). Throws
// std::invalid_argument for bad options or a model without image size.
double metered_exposure(const World& world, const camera::CameraModel& frame, const RenderOptions& options);

// What the renderer's shading gives where a ray (site frame) first hits: the object, the range,
// the point and the albedo, with procedural texture band-limited to footprint_m (0: the albedo of
// the point itself). For tests and inspection; throws std::invalid_argument for a bad ray.
struct SurfaceProbe {
  bool hit = false;
  uint16_t id = 0;     // World object id
  double range = 0;    // metres along the unit direction
  Vec3d point = Vec3d::Zero();  // site frame
  double albedo = 0;
};
SurfaceProbe probe_surface(const World& world, const Vec3d& origin_in_site, const Vec3d& direction, double footprint_m);

// Auto-exposure steps: the metered exposure is 2^(k / kExposureStepsPerStop) for an integer k.
inline constexpr int kExposureStepsPerStop = 16;

// The traversal limit for the same rays: regenerates exactly the primary rays of
// render_frame(…, adaptive = false), their shadow rays and the pixel-centre rays, and traces them
// with bare Embree calls, no shading. Returns the number of rays traced.
uint64_t trace_bare(const World& world, const camera::CameraModel& model_in_site, const RenderOptions& options);

// A retro-reflector's radiance gain over a white Lambertian surface lit the same way.
inline constexpr float kRetroGain = 2.0f;

}  // namespace mastsim::render
