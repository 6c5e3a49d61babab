// Exact pointing: one closed-form solve (pointing/pointing.hpp), with the aim ray precomputed
// once per (camera, aim pixel) and with the aim pixel's unprojection included. Each solve also
// projects the target through the model once per geometric solution (up to four) to check it.
// Goal: at most 5 µs per solve (issue 6).
#include <benchmark/benchmark.h>

#include <random>
#include <vector>

#include "pointing/pointing.hpp"
#include "rover/rig.hpp"

namespace {

using namespace mastsim;

std::vector<geometry::Vec3d> targets(int n) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> ahead(2, 20), side(-5, 5), height(-0.5, 0.5);
  std::vector<geometry::Vec3d> out;
  for (int i = 0; i < n; ++i) out.emplace_back(ahead(rng), side(rng), height(rng));
  return out;
}

camera::CameraModel model(camera::ModelKind kind) {
  rover::CameraSpec s;
  s.name = "bench";
  s.kind = kind;
  s.cahvore_type = 3;
  s.position = geometry::Vec3d(0.06, -0.1, 0.05);
  return rover::make_camera_model(s);  // CAHVORE: pupil terms of a few mm
}

void solve_with_ray(benchmark::State& state, camera::ModelKind kind) {
  const rover::MastParams mast;
  const camera::CameraModel cam = model(kind);
  const auto ray = pointing::aim_ray(cam, cam.image_centre());
  const auto pts = targets(1024);
  size_t i = 0, solved = 0;
  for (auto _ : state) {
    const pointing::Result r = pointing::solve(mast, cam, *ray, pts[i++ & 1023]);
    solved += r.ok();
    benchmark::DoNotOptimize(r);
  }
  state.counters["solved_fraction"] = static_cast<double>(solved) / static_cast<double>(state.iterations());
}

void solve_full(benchmark::State& state, camera::ModelKind kind) {
  const rover::MastParams mast;
  const camera::CameraModel cam = model(kind);
  const auto pts = targets(1024);
  size_t i = 0, solved = 0;
  for (auto _ : state) {
    const pointing::Result r = pointing::solve(mast, cam, cam.image_centre(), pts[i++ & 1023]);
    solved += r.ok();
    benchmark::DoNotOptimize(r);
  }
  state.counters["solved_fraction"] = static_cast<double>(solved) / static_cast<double>(state.iterations());
}

void BM_SolveAimRayCahvor(benchmark::State& s) { solve_with_ray(s, camera::ModelKind::cahvor); }
void BM_SolveFullCahvor(benchmark::State& s) { solve_full(s, camera::ModelKind::cahvor); }
void BM_SolveAimRayCahvore(benchmark::State& s) { solve_with_ray(s, camera::ModelKind::cahvore); }
void BM_SolveFullCahvore(benchmark::State& s) { solve_full(s, camera::ModelKind::cahvore); }

// The rig overload as the CLI calls it (camera lookup, default aim, limits).
void BM_SolveRigNavcam(benchmark::State& state) {
  const rover::Rig rig = rover::default_rig();
  const auto pts = targets(1024);
  size_t i = 0;
  for (auto _ : state) benchmark::DoNotOptimize(pointing::solve(rig, "navcam_left", pts[i++ & 1023]));
}

BENCHMARK(BM_SolveAimRayCahvor);
BENCHMARK(BM_SolveFullCahvor);
BENCHMARK(BM_SolveAimRayCahvore);
BENCHMARK(BM_SolveFullCahvore);
BENCHMARK(BM_SolveRigNavcam);

}  // namespace

BENCHMARK_MAIN();
