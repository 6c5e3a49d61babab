// What a unit test pays for one view (testing/view.hpp): a 320 x 240 window of a Navcam view of
// the default scene at 4 spp, rendered in memory with its truth (the frame, the features' truth).
// The budget is 100 ms per such view; this measures it (the tests never assert on time).
// BM_View320x240Spp4: a view of a camera the Renderer has rendered before (its Embree world is
// kept); BM_FirstView320x240Spp4: a fresh Renderer's first view (parsing the default scene,
// building the world), what the first view of a test program pays once per camera.
#include <benchmark/benchmark.h>

#include "testing/view.hpp"

namespace {

using namespace mastsim::testing;

ViewSpec window_spec() {
  ViewSpec s;
  s.camera = "navcam_left";
  s.pan = -0.4;
  s.tilt = -0.2;
  s.spp = 4;
  s.window = window_around(default_renderer().full_model(s), {745, 387}, 320, 240);
  return s;
}

void BM_View320x240Spp4(benchmark::State& state) {
  const ViewSpec s = window_spec();
  default_renderer().render(s);  // warm up: page in the scene
  for (auto _ : state) {
    View v = default_renderer().render(s);
    benchmark::DoNotOptimize(v.frame.image.dn.data());
  }
}
BENCHMARK(BM_View320x240Spp4)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_FirstView320x240Spp4(benchmark::State& state) {
  const ViewSpec s = window_spec();
  for (auto _ : state) {
    const Renderer fresh;
    View v = fresh.render(s);
    benchmark::DoNotOptimize(v.frame.image.dn.data());
  }
}
BENCHMARK(BM_FirstView320x240Spp4)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
