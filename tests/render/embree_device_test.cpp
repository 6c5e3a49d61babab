// Embree's ISA forced through MASTSIM_EMBREE_ISA, and frames rendered through every ISA this CPU
// runs and every packet width. Debian builds Embree with its internal assertions on, so a packet
// lane that a kernel reads but the renderer left malformed aborts these tests.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>

#include "core/error.hpp"
#include "render/embree_device.hpp"
#include "render/renderer.hpp"
#include "scenes/scene.hpp"

namespace mastsim::render {
namespace {

// Sets MASTSIM_EMBREE_ISA for one scope.
class ForcedIsa {
 public:
  explicit ForcedIsa(const std::string& isa) {
    if (const char* v = std::getenv("MASTSIM_EMBREE_ISA")) saved_ = v, had_ = true;
    ::setenv("MASTSIM_EMBREE_ISA", isa.c_str(), 1);
  }
  ~ForcedIsa() {
    if (had_) {
      ::setenv("MASTSIM_EMBREE_ISA", saved_.c_str(), 1);
    } else {
      ::unsetenv("MASTSIM_EMBREE_ISA");
    }
  }
  ForcedIsa(const ForcedIsa&) = delete;
  ForcedIsa& operator=(const ForcedIsa&) = delete;

 private:
  std::string saved_;
  bool had_ = false;
};

// The packet width whose kernels each of Embree's x86 targets has natively.
int expected_width(const std::string& isa) {
  if (isa == "avx512") return 16;
  if (isa == "avx" || isa == "avx2") return 8;
  return 4;
}

TEST(EmbreeDevice, EveryIsaThisCpuRunsSelectsItsKernels) {
  const std::vector<std::string> isas = cpu_embree_isas();
#if defined(__x86_64__)
  ASSERT_FALSE(isas.empty());
  EXPECT_EQ(isas.front(), "sse2");  // every x86-64 CPU
#endif
  for (const std::string& isa : isas) {
    ForcedIsa forced(isa);
    EXPECT_EQ(forced_embree_isa(), isa);
    RTCDevice d = new_embree_device();
    // Embree reports the packet widths its selected kernels serve natively: the setting took.
    EXPECT_EQ(native_packet_width(d), expected_width(isa)) << isa;
    rtcReleaseDevice(d);
  }
}

TEST(EmbreeDevice, UnknownOrUnrunnableIsasAreRefusedNamingTheVariable) {
  for (const std::string bad : {"avx3", "AVX2", "isa=avx2"}) {
    ForcedIsa forced(bad);
    try {
      forced_embree_isa();
      ADD_FAILURE() << bad << " was accepted";
    } catch (const InputError& e) {
      EXPECT_EQ(e.source(), "MASTSIM_EMBREE_ISA");
      EXPECT_NE(std::string(e.what()).find("unknown ISA \"" + bad + "\""), std::string::npos) << e.what();
    }
  }
  const auto isas = cpu_embree_isas();
  for (const std::string& isa : embree_isa_names()) {
    if (std::find(isas.begin(), isas.end(), isa) != isas.end()) continue;
    ForcedIsa forced(isa);  // a known ISA this CPU lacks: Embree would fall back silently
    EXPECT_THROW(forced_embree_isa(), InputError) << isa;
  }
  ForcedIsa empty("");
  EXPECT_EQ(forced_embree_isa(), "");
}

RenderOptions options(int spp, int width) {
  RenderOptions o;
  o.spp = spp;
  o.sensor.noise = false;
  o.sensor.bits = 16;
  o.packet_width = width;
  return o;
}

// A frame whose packets have inactive lanes of every kind: a row width (90) that is not a
// multiple of any packet width, sample counts (5, then 6 × 6 on edges) that leave the last packet
// part empty, and samples that hit the sky, lie in shadow or face away from the sun, and so cast
// no shadow ray. The top left 90 × 60 pixels of the Navcam looking down at the near boards.
struct Fixture {
  scenes::Scene scene = scenes::default_scene();
  camera::CameraModel model = [this] {
    camera::CameraModel m = scene.camera_in_site("navcam_left", 0.1, -0.9);
    m.width = 90;
    m.height = 60;
    return m;
  }();
};

TEST(Render, PacketWidthDoesNotChangeTheFrame) {
  const Fixture fx;
  const World world(fx.scene, fx.model.c());
  const Frame ref = render_frame(world, fx.model, options(5, 16));
  EXPECT_GT(ref.refined_pixels, 0u);
  EXPECT_LT(ref.shadow_rays, ref.primary_rays);
  std::printf("%llu primary rays, %llu shadow rays, %llu pixels refined\n",
              static_cast<unsigned long long>(ref.primary_rays), static_cast<unsigned long long>(ref.shadow_rays),
              static_cast<unsigned long long>(ref.refined_pixels));
  for (const int w : {4, 8}) {
    const Frame f = render_frame(world, fx.model, options(5, w));
    // The same rays in the same order through the same kernels' arithmetic: identical.
    EXPECT_EQ(f.radiance, ref.radiance) << w;
    EXPECT_EQ(f.ids, ref.ids) << w;
    EXPECT_EQ(std::memcmp(f.depth.data(), ref.depth.data(), f.depth.size() * sizeof(float)), 0) << w;
    EXPECT_EQ(f.primary_rays, ref.primary_rays) << w;
    EXPECT_EQ(f.shadow_rays, ref.shadow_rays) << w;
  }
  EXPECT_THROW(render_frame(world, fx.model, options(5, 12)), std::invalid_argument);
}

TEST(Render, EveryIsaThisCpuRunsRendersTheSameFrame) {
  const Fixture fx;
  const World native(fx.scene, fx.model.c());
  const Frame ref = render_frame(native, fx.model, options(5, 0));
  for (const std::string& isa : cpu_embree_isas()) {
    ForcedIsa forced(isa);
    const World world(fx.scene, fx.model.c());
    ASSERT_EQ(world.packet_width(), expected_width(isa));
    const Frame f = render_frame(world, fx.model, options(5, 0));
    // Every packet call on every ISA (a 16-wide call on AVX2 is served by 8-wide kernels): the
    // same rays whatever the width, so the same count.
    const uint64_t rays16 = trace_bare(world, fx.model, options(5, 16));
    EXPECT_GT(rays16, f.primary_rays / 2) << isa;
    for (const int w : {4, 8}) EXPECT_EQ(trace_bare(world, fx.model, options(5, w)), rays16) << isa << " width " << w;
    // Kernels of different widths may order a triangle's edge tests differently, so a sample
    // that grazes an edge between two triangles may land on the other one: a few pixels' object
    // ids and radiance may differ, not more than 0.5 % of them (the golden bound).
    size_t changed = 0;
    for (size_t i = 0; i < f.radiance.size(); ++i) changed += f.ids[i] != ref.ids[i] || f.radiance[i] != ref.radiance[i];
    EXPECT_LE(static_cast<double>(changed) / static_cast<double>(f.radiance.size()), 0.005) << isa;
    EXPECT_NEAR(static_cast<double>(f.primary_rays), static_cast<double>(ref.primary_rays),
                0.005 * static_cast<double>(ref.primary_rays))
        << isa;
  }
}

}  // namespace
}  // namespace mastsim::render
