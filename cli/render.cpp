// `mastsim render` and `mastsim bench render`.
#include <cmath>
#include <cstdlib>
#include <iostream>
#include <memory>

#include "cli/commands.hpp"
#include "harness/render_job.hpp"

namespace mastsim::cli {
namespace {

struct RenderArgs {
  std::string scene;
  harness::RenderRequest req;
  std::string exposure = "auto";  // as a flight camera's (docs/render.md, "Exposure")
  std::string out;
  int bits = 8;
  bool noise = true;
  bool no_adaptive = false;
};

// --exposure: "auto" or a finite number >= 0.
CLI::Validator exposure_check() {
  return CLI::Validator(
      [](std::string& v) -> std::string {
        if (v == "auto") return "";
        char* end = nullptr;
        const double e = std::strtod(v.c_str(), &end);
        if (v.empty() || end != v.c_str() + v.size() || !std::isfinite(e) || e < 0) {
          return "must be auto or a number >= 0, got " + v;
        }
        return "";
      },
      "auto|EXPOSURE");
}

void apply_exposure(const std::string& v, render::RenderOptions& o) {
  o.auto_exposure.enabled = v == "auto";
  if (!o.auto_exposure.enabled) o.sensor.exposure = std::strtod(v.c_str(), nullptr);
}

void add_common(CLI::App* sub, RenderArgs& a) {
  sub->add_option("SCENE", a.scene, "scene file (JSON, docs/scene.md); default: the embedded default scene");
  sub->add_option("--camera", a.req.camera,
                  "camera name: pancam_left, pancam_right, navcam_left, navcam_right, hazcam_left, hazcam_right")
      ->required();
  sub->add_option("--pan", a.req.pan, "mast pan, radians (positive turns right)");
  sub->add_option("--tilt", a.req.tilt, "mast tilt, radians (negative looks down)");
  sub->add_option("--spp", a.req.options.spp, "samples per pixel (stratified), 1-1024")->check(CLI::Range(1, 1024));
  sub->add_option("--seed", a.req.options.seed, "master seed of the sample jitter and sensor noise");
  sub->add_option("--threads", a.req.options.threads, "worker threads (0: all cores)")->check(CLI::NonNegativeNumber);
  sub->add_flag("--no-adaptive", a.no_adaptive, "no extra samples on edge pixels");
  sub->add_option("--exposure", a.exposure,
                  "auto (metered per shot: the 99th percentile of a preview's radiance at 85 % of full scale), "
                  "or a fixed radiance scale (1: irradiance 1 fills the well)")
      ->check(exposure_check());
}

}  // namespace

void register_render(CLI::App& app, std::function<int()>& run) {
  auto args = std::make_shared<RenderArgs>();
  RenderArgs& a = *args;
  CLI::App* render = app.add_subcommand(
      "render",
      "Render one view of a scene through a camera's exact model, with depth, object ids and truth.\n"
      "Example:\n  mastsim render --camera navcam_left --pan 0.3 --tilt -0.4 --spp 16 --out out/view\n"
      "Writes OUT/image.png, depth.exr, ids.png, camera.cahvor (or .cahvore) and truth.json.");
  add_common(render, a);
  render->add_option("--out", a.out, "output folder")->required();
  render->add_option("--bits", a.bits, "image bits: 8, 12 or 16")->check(CLI::IsMember({8, 12, 16}));
  render->add_option("--psf", a.req.options.sensor.psf_sigma_px, "Gaussian PSF sigma, pixels (0: none)");
  render->add_flag("!--no-noise", a.noise, "no shot or read noise");
  render->add_flag("--tiff", a.req.tiff, "also write the image as a 16-bit TIFF, OUT/image.tif");
  render->callback([&run, args] {
    run = [args] {
      RenderArgs& r = *args;
      if (!r.scene.empty()) r.req.scene = r.scene;
      r.req.out = r.out;
      r.req.options.sensor.bits = r.bits;
      r.req.options.sensor.noise = r.noise;
      r.req.options.adaptive = !r.no_adaptive;
      apply_exposure(r.exposure, r.req.options);
      r.req.progress = true;
      const harness::RenderResult res = harness::run_render(r.req);
      std::cerr << "rendered " << r.req.camera << " " << res.frame.width << "x" << res.frame.height << " at "
                << r.req.options.spp << " spp in " << res.seconds << " s (" << res.frame.refined_pixels
                << " edge pixels refined) -> " << r.out << "\n";
      return 0;
    };
  });

  CLI::App* bench = app.add_subcommand("bench", "Benchmarks that print JSON.\nExample:\n  mastsim bench render --camera navcam_left");
  bench->require_subcommand(1);
  auto bargs = std::make_shared<RenderArgs>();
  bargs->req.tilt = -0.35;
  CLI::App* brender = bench->add_subcommand(
      "render",
      "Renderer rays per second against a bare Embree loop on the same rays, and the time of one full frame.\n"
      "MASTSIM_EMBREE_ISA=sse2|sse4.2|avx|avx2|avx512 forces Embree's kernels (docs/render.md).\n"
      "Example:\n  mastsim bench render --camera navcam_left --tilt -0.35\n"
      "  MASTSIM_EMBREE_ISA=avx2 mastsim bench render --camera navcam_left");
  add_common(brender, *bargs);
  brender->add_option("--packet-width", bargs->req.options.packet_width,
                      "rays per Embree packet: 4, 8 or 16 (default: the native width of the ISA Embree runs)")
      ->check(CLI::IsMember({4, 8, 16}));
  brender->callback([&run, bargs] {
    run = [bargs] {
      RenderArgs& r = *bargs;
      if (!r.scene.empty()) r.req.scene = r.scene;
      r.req.options.adaptive = !r.no_adaptive;
      apply_exposure(r.exposure, r.req.options);
      std::cout << harness::bench_render(r.req).dump(2) << "\n";
      return 0;
    };
  });
}

}  // namespace mastsim::cli
