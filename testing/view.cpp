#include "testing/view.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <mutex>
#include <stdexcept>

#include "camera/model_file.hpp"
#include "camera/move.hpp"
#include "core/atomic_file.hpp"
#include "io/csv.hpp"
#include "io/image_io.hpp"

namespace mastsim::testing {
namespace view_detail {

size_t index_of(const View& v, int x, int y) {
  if (x < 0 || y < 0 || x >= v.width() || y >= v.height()) {
    throw std::out_of_range("pixel (" + std::to_string(x) + ", " + std::to_string(y) + ") is outside the " +
                            std::to_string(v.width()) + " x " + std::to_string(v.height()) + " view");
  }
  return static_cast<size_t>(y) * static_cast<size_t>(v.width()) + static_cast<size_t>(x);
}

void check_window(const Window& w, const camera::CameraModel& full) {
  if (w.width <= 0 || w.height <= 0 || w.x0 < 0 || w.y0 < 0 || w.x0 + w.width > full.width ||
      w.y0 + w.height > full.height) {
    throw std::invalid_argument("window " + std::to_string(w.width) + " x " + std::to_string(w.height) + " at (" +
                                std::to_string(w.x0) + ", " + std::to_string(w.y0) + ") does not fit the " +
                                std::to_string(full.width) + " x " + std::to_string(full.height) + " frame");
  }
}

}  // namespace view_detail

Window window_around(const camera::CameraModel& full_frame, const camera::Vec2d& centre, int width, int height) {
  if (width <= 0 || height <= 0 || width > full_frame.width || height > full_frame.height) {
    throw std::invalid_argument("window " + std::to_string(width) + " x " + std::to_string(height) +
                                " does not fit the frame");
  }
  const auto place = [](double c, int size, int limit) {
    const int lo = static_cast<int>(std::lround(c - (size - 1) / 2.0));
    return std::clamp(lo, 0, limit - size);
  };
  return {place(centre.x(), width, full_frame.width), place(centre.y(), height, full_frame.height), width, height};
}

uint16_t View::dn_at(int x, int y) const { return frame.image.dn[view_detail::index_of(*this, x, y)]; }
float View::depth_at(int x, int y) const { return frame.depth[view_detail::index_of(*this, x, y)]; }
uint16_t View::id_at(int x, int y) const { return frame.ids[view_detail::index_of(*this, x, y)]; }

const render::FeatureTruth* View::feature(const std::string& id) const {
  for (const render::FeatureTruth& t : truth) {
    if (t.feature.id == id) return &t;
  }
  return nullptr;
}

std::vector<render::FeatureTruth> View::visible(const std::string& prefix, const std::string& kind) const {
  std::vector<render::FeatureTruth> out;
  for (const render::FeatureTruth& t : truth) {
    if (t.visible && t.feature.id.starts_with(prefix) && (kind.empty() || t.feature.kind == kind)) out.push_back(t);
  }
  return out;
}

void View::write(const std::filesystem::path& dir) const {
  std::filesystem::create_directories(dir);
  const io::Metadata meta = {{"pixel_convention", camera::kPixelConvention}};
  io::write_png(dir / "image.png", width(), height(), dn().data(), bits(), meta);
  io::write_exr_float(dir / "depth.exr", width(), height(), frame.depth.data(), meta);
  io::write_ids_png(dir / "ids.png", width(), height(), frame.ids.data(), meta);
  write_file_atomic(dir / ("camera" + camera::model_extension(model)), camera::format_model(model));
  // Exact numbers (shortest text that reads back to the same double), as the model file is.
  std::string csv = "id,kind,x,y,z,projects,u,v,in_frame,visible\n";
  for (const render::FeatureTruth& t : truth) {
    const auto& p = t.feature.xyz;
    csv += t.feature.id + "," + t.feature.kind + "," + io::csv_number(p.x()) + "," + io::csv_number(p.y()) +
           "," + io::csv_number(p.z()) + "," + (t.projects ? "1," : "0,") +
           (t.projects ? io::csv_number(t.uv.x()) + "," + io::csv_number(t.uv.y()) : std::string(",")) + "," +
           (t.in_frame ? "1," : "0,") + (t.visible ? "1" : "0") + "\n";
  }
  write_file_atomic(dir / "truth.csv", csv);
}

struct Renderer::Cache {
  std::mutex mutex;
  std::map<std::string, std::shared_ptr<const render::World>> worlds;  // by camera name
};

Renderer::Renderer() : Renderer(scenes::default_scene()) {}
Renderer::Renderer(const std::filesystem::path& scene_file) : Renderer(scenes::load_scene(scene_file)) {}
Renderer::Renderer(scenes::Scene scene)
    : scene_(std::make_shared<const scenes::Scene>(std::move(scene))),
      features_(std::make_shared<const std::vector<scenes::Feature>>(scenes::scene_features(*scene_))),
      cache_(std::make_shared<Cache>()) {}

camera::CameraModel Renderer::full_model(const ViewSpec& spec) const {
  return scene_->camera_in_site(spec.camera, spec.pan, spec.tilt);
}

View Renderer::render(const ViewSpec& spec) const {
  render::RenderOptions options;  // fixed exposure (the default): a window reads as its full frame does
  options.spp = spec.spp;
  options.seed = spec.seed;
  options.item = spec.item;
  options.sensor.noise = spec.noise;
  return render(spec, options);
}

View Renderer::render(const ViewSpec& spec, const render::RenderOptions& options) const {
  View v;
  v.spec = spec;
  v.full_model = full_model(spec);
  if (spec.window) {
    view_detail::check_window(*spec.window, v.full_model);
    v.model = camera::subframe(v.full_model, spec.window->x0, spec.window->y0, spec.window->width, spec.window->height);
  } else {
    v.model = v.full_model;
  }
  render::RenderOptions o = options;
  // An auto-exposed window is metered on the frame it is cut from, as the flight camera would be.
  if (o.auto_exposure.enabled && !o.auto_exposure.frame) o.auto_exposure.frame = v.full_model;
  std::shared_ptr<const render::World> world_ptr;
  {
    const std::lock_guard lock(cache_->mutex);
    auto& w = cache_->worlds[spec.camera];
    if (!w) w = std::make_shared<const render::World>(*scene_, scene_->camera_in_site(spec.camera, 0, 0).c());
    world_ptr = w;
  }
  const render::World& world = *world_ptr;
  v.frame = render::render_frame(world, v.model, o);
  v.truth = render::feature_truth(world, v.model, *features_);
  return v;
}

const Renderer& default_renderer() {
  static const Renderer r;
  return r;
}

View render_view(const ViewSpec& spec) { return default_renderer().render(spec); }

}  // namespace mastsim::testing
