#include "harness/render_job.hpp"


#include <chrono>
#include <cstdio>
#include <cstdlib>

#include "camera/model_file.hpp"
#include "core/atomic_file.hpp"
#include "core/error.hpp"
#include "core/version.hpp"
#include "harness/progress.hpp"
#include "harness/rig_tools.hpp"
#include "io/image_io.hpp"
#include "render/embree_device.hpp"

namespace mastsim::harness {
namespace {

using camera::kPixelConvention;

// The model as it will be read back from its file: the written text is exact, so this is the
// same model, but taking it from the text makes the guarantee hold by construction.
camera::CameraModel as_written(const camera::CameraModel& m, std::string& text) {
  text = site_model_text(m);  // harness/rig_tools.hpp: the one formatting path `mastsim rig model` shares
  return camera::parse_model(text, "camera model");
}

// The exposure as the shortest text that reads back to it.
std::string exposure_text(double e) {
  char buf[32];
  for (int digits = 1; digits <= 17; ++digits) {
    std::snprintf(buf, sizeof buf, "%.*g", digits, e);
    if (std::strtod(buf, nullptr) == e) break;
  }
  return buf;
}

}  // namespace

scenes::Scene load_scene_or_default(const std::optional<std::filesystem::path>& path) {
  return path ? scenes::load_scene(*path) : scenes::default_scene();
}

RenderResult run_render(const RenderRequest& req) {
  const auto t0 = std::chrono::steady_clock::now();
  const scenes::Scene scene = load_scene_or_default(req.scene);
  validate(req.options.sensor);
  RenderResult r;
  std::string model_text;
  r.model = as_written(scene.camera_in_site(req.camera, req.pan, req.tilt), model_text);
  const render::World world(scene, r.model.c());
  render::RenderOptions opts = req.options;
  if (req.progress && !opts.progress) opts.progress = progress_bar("render " + req.camera);
  r.frame = render::render_frame(world, r.model, opts);
  r.truth = render::feature_truth(world, r.model, scenes::scene_features(scene));

  std::filesystem::create_directories(req.out);
  const io::Metadata meta = {{"pixel_convention", kPixelConvention}, {"Software", std::string("mastsim ") + kVersion}};
  io::Metadata image_meta = meta;
  image_meta.emplace_back("mastsim:exposure", exposure_text(r.frame.exposure));
  image_meta.emplace_back("mastsim:exposure_mode", r.frame.auto_exposed ? "auto" : "fixed");
  const int w = r.frame.width, h = r.frame.height;
  io::write_png(req.out / "image.png", w, h, r.frame.image.dn.data(), r.frame.image.bits, image_meta);
  if (req.tiff) io::write_tiff(req.out / "image.tif", w, h, r.frame.image.dn.data(), r.frame.image.bits, image_meta);
  io::write_exr_float(req.out / "depth.exr", w, h, r.frame.depth.data(), meta);
  io::write_ids_png(req.out / "ids.png", w, h, r.frame.ids.data(), meta);
  const std::string model_file = "camera" + std::string(r.model.kind() == camera::ModelKind::cahvore ? ".cahvore" : ".cahvor");
  write_file_atomic(req.out / model_file, model_text);
  r.seconds = seconds_since(t0);
  write_file_atomic(req.out / "truth.json", truth_json(req, r, model_file).dump(1) + "\n");
  return r;
}

nlohmann::json truth_json(const RenderRequest& req, const RenderResult& r, const std::string& model_file) {
  nlohmann::json features = nlohmann::json::array();
  for (const render::FeatureTruth& t : r.truth) {
    nlohmann::json f = {{"id", t.feature.id},
                        {"kind", t.feature.kind},
                        {"xyz", {t.feature.xyz.x(), t.feature.xyz.y(), t.feature.xyz.z()}},
                        {"in_frame", t.in_frame},
                        {"visible", t.visible}};
    f["uv"] = t.projects ? nlohmann::json{t.uv.x(), t.uv.y()} : nlohmann::json();
    features.push_back(std::move(f));
  }
  return {{"pixel_convention", kPixelConvention},
          {"camera", req.camera},
          {"model", model_file},
          {"frame", "site"},
          {"width", r.frame.width},
          {"height", r.frame.height},
          {"pan_rad", req.pan},
          {"tilt_rad", req.tilt},
          {"seed", req.options.seed},
          {"spp", req.options.spp},
          {"exposure", r.frame.exposure},
          {"exposure_mode", r.frame.auto_exposed ? "auto" : "fixed"},
          {"software", std::string("mastsim ") + kVersion},
          {"features", std::move(features)}};
}

nlohmann::json bench_render(const RenderRequest& req) {
  const scenes::Scene scene = load_scene_or_default(req.scene);
  const camera::CameraModel model = scene.camera_in_site(req.camera, req.pan, req.tilt);
  const auto build_start = std::chrono::steady_clock::now();
  const render::World world(scene, model.c());
  const double world_build_s = seconds_since(build_start);
  render::RenderOptions fixed = req.options;
  fixed.adaptive = false;
  fixed.shadows = true;
  // Warm up (page in the world), then time the renderer and the bare loop on the same rays, and
  // one full frame at the requested quality (adaptive refinement and shadows on). Each is the best
  // of three runs: this machine is shared, and the minimum is the least disturbed figure.
  render::trace_bare(world, model, fixed);
  render::RenderOptions full = req.options;
  full.shadows = true;
  render::Frame f, full_frame;
  uint64_t bare_rays = 0;
  double renderer_s = 1e300, bare_s = 1e300, frame_s = 1e300;
  for (int run = 0; run < 3; ++run) {
    auto t0 = std::chrono::steady_clock::now();
    f = render::render_frame(world, model, fixed);
    renderer_s = std::min(renderer_s, seconds_since(t0));
    t0 = std::chrono::steady_clock::now();
    bare_rays = render::trace_bare(world, model, fixed);
    bare_s = std::min(bare_s, seconds_since(t0));
    t0 = std::chrono::steady_clock::now();
    full_frame = render::render_frame(world, model, full);
    frame_s = std::min(frame_s, seconds_since(t0));
  }
  const double renderer_rays = static_cast<double>(f.primary_rays + f.shadow_rays);
  // The ISA Embree runs: the forced one, or the best this CPU has (Debian's Embree is built for
  // every x86 target up to AVX-512, and picks the best the CPU runs).
  const std::string forced = render::forced_embree_isa();
  const std::vector<std::string> isas = render::cpu_embree_isas();
  return {{"embree_isa", forced.empty() ? (isas.empty() ? std::string("unknown") : isas.back()) : forced},
          {"embree_isa_forced", !forced.empty()},
          {"packet_width", req.options.packet_width == 0 ? world.packet_width() : req.options.packet_width},
          {"renderer_rays_per_s", renderer_rays / renderer_s},
          {"embree_rays_per_s", static_cast<double>(bare_rays) / bare_s},
          {"renderer_fraction_of_embree", (renderer_rays / renderer_s) / (static_cast<double>(bare_rays) / bare_s)},
          {"frame_s", frame_s},
          {"fixed_frame_s", renderer_s},  // spp samples a pixel, no adaptive refinement, shadows on
          {"world_build_s", world_build_s},  // the Embree scene (BVH) of the frame's World
          {"width", model.width},
          {"height", model.height},
          {"spp", full.spp},
          {"rays_per_frame", full_frame.primary_rays + full_frame.shadow_rays},
          {"refined_pixels", full_frame.refined_pixels},
          {"exposure", full_frame.exposure},
          {"exposure_mode", full_frame.auto_exposed ? "auto" : "fixed"},
          {"triangles", world.triangle_count()},
          {"camera", req.camera},
          {"pan_rad", req.pan},
          {"tilt_rad", req.tilt}};
}

match::GreyWindow grey_window(const render::Frame& f, int x0, int y0) {
  match::GreyWindow g;
  g.x0 = x0;
  g.y0 = y0;
  g.width = f.width;
  g.height = f.height;
  g.v.assign(f.image.dn.begin(), f.image.dn.end());
  return g;
}

}  // namespace mastsim::harness

namespace mastsim::harness {

nlohmann::json export_scene(const scenes::Scene& scene, const render::ExportOptions& options, const std::filesystem::path& out,
                            const std::string& out_flag) {
  if (out.extension() != ".glb") throw InputError(out_flag, 0, "", "'" + out.string() + "' must end in .glb (binary glTF)");
  render::ExportSummary summary;
  const std::string bytes = render::export_glb(scene, options, &summary);
  if (out.has_parent_path()) std::filesystem::create_directories(out.parent_path());
  write_file_atomic(out, bytes);
  nlohmann::json j = {{"out", out.string()},           {"bytes", summary.bytes},     {"objects", summary.objects},
                      {"triangles", summary.triangles}, {"cameras", summary.cameras}, {"textures", nlohmann::json::array()}};
  for (const auto& t : summary.textures) {
    j["textures"].push_back({{"object", t.object}, {"width", t.width}, {"height", t.height}, {"texel_x_m", t.texel_x_m}, {"texel_y_m", t.texel_y_m}});
  }
  return j;
}

}  // namespace mastsim::harness
