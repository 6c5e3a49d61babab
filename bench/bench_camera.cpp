// ns per project, unproject and ray-table lookup for each model kind, on random realistic models
// (camera/random_model.hpp) and points spread over the whole image.
#include <benchmark/benchmark.h>

#include <random>
#include <vector>

#include "camera/random_model.hpp"
#include "camera/ray_table.hpp"

namespace {

using namespace mastsim::camera;

struct Setup {
  CameraModel model;
  std::vector<Vec2d> pixels;
  std::vector<Vec3d> points;
};

Setup make(ModelKind kind, int type) {
  std::mt19937_64 rng(2026);
  Setup s{random_model(rng, {kind, type}), {}, {}};
  std::uniform_real_distribution<double> ux(-0.5, s.model.width - 0.5), uy(-0.5, s.model.height - 0.5);
  std::uniform_real_distribution<double> range(1, 20);
  for (int i = 0; i < 4096; ++i) {
    const Vec2d q(ux(rng), uy(rng));
    const auto r = unproject(s.model, q);
    if (!r) continue;
    s.pixels.push_back(q);
    s.points.push_back(r->origin + range(rng) * r->direction);
  }
  return s;
}

template <class Fn>
void run(benchmark::State& state, size_t n, Fn&& fn) {
  size_t i = 0;
  for (auto _ : state) {
    fn(i);
    if (++i == n) i = 0;
  }
  state.SetItemsProcessed(static_cast<int64_t>(state.iterations()));
}

void project_bench(benchmark::State& state, ModelKind kind, int type) {
  const Setup s = make(kind, type);
  std::visit(
      [&](const auto& m) {
        run(state, s.points.size(), [&](size_t i) { benchmark::DoNotOptimize(project(m, s.points[i])); });
      },
      s.model.params);
}

void unproject_bench(benchmark::State& state, ModelKind kind, int type) {
  const Setup s = make(kind, type);
  std::visit(
      [&](const auto& m) {
        run(state, s.pixels.size(), [&](size_t i) { benchmark::DoNotOptimize(unproject(m, s.pixels[i])); });
      },
      s.model.params);
}

// One lookup per iteration at the next of 4096 random pixels, inlined into the loop as ray casters
// inline it; DoNotOptimize(r) makes every ray reach memory, so nothing is hoisted or skipped.
void table_bench(benchmark::State& state, ModelKind kind, int type) {
  const Setup s = make(kind, type);
  const RayTable table(s.model);
  Ray r;
  run(state, s.pixels.size(), [&](size_t i) {
    benchmark::DoNotOptimize(table.lookup(s.pixels[i].x(), s.pixels[i].y(), r));
    benchmark::DoNotOptimize(r);
  });
}

void table_unnormalized_bench(benchmark::State& state, ModelKind kind, int type) {
  const Setup s = make(kind, type);
  const RayTable table(s.model);
  Ray r;
  run(state, s.pixels.size(), [&](size_t i) {
    benchmark::DoNotOptimize(table.lookup_unnormalized(s.pixels[i].x(), s.pixels[i].y(), r));
    benchmark::DoNotOptimize(r);
  });
}

void project_with_jacobians_bench(benchmark::State& state) {
  const Setup s = make(ModelKind::cahvor, 0);
  const auto& m = std::get<Cahvor<double>>(s.model.params);
  Eigen::Matrix<double, 2, 3> dp;
  Eigen::Matrix<double, 2, 18> dm;
  run(state, s.points.size(), [&](size_t i) {
    benchmark::DoNotOptimize(project(m, s.points[i], &dp, &dm));
    benchmark::DoNotOptimize(dm);
  });
}

BENCHMARK_CAPTURE(project_bench, CAHV, ModelKind::cahv, 0);
BENCHMARK_CAPTURE(project_bench, CAHVOR, ModelKind::cahvor, 0);
BENCHMARK_CAPTURE(project_bench, CAHVORE1, ModelKind::cahvore, 1);
BENCHMARK_CAPTURE(project_bench, CAHVORE2, ModelKind::cahvore, 2);
BENCHMARK_CAPTURE(project_bench, CAHVORE3, ModelKind::cahvore, 3);
BENCHMARK_CAPTURE(unproject_bench, CAHV, ModelKind::cahv, 0);
BENCHMARK_CAPTURE(unproject_bench, CAHVOR, ModelKind::cahvor, 0);
BENCHMARK_CAPTURE(unproject_bench, CAHVORE1, ModelKind::cahvore, 1);
BENCHMARK_CAPTURE(unproject_bench, CAHVORE2, ModelKind::cahvore, 2);
BENCHMARK_CAPTURE(unproject_bench, CAHVORE3, ModelKind::cahvore, 3);
BENCHMARK_CAPTURE(table_bench, CAHV, ModelKind::cahv, 0);
BENCHMARK_CAPTURE(table_bench, CAHVOR, ModelKind::cahvor, 0);
BENCHMARK_CAPTURE(table_bench, CAHVORE1, ModelKind::cahvore, 1);
BENCHMARK_CAPTURE(table_bench, CAHVORE2, ModelKind::cahvore, 2);
BENCHMARK_CAPTURE(table_bench, CAHVORE3, ModelKind::cahvore, 3);
BENCHMARK_CAPTURE(table_unnormalized_bench, CAHV, ModelKind::cahv, 0);
BENCHMARK_CAPTURE(table_unnormalized_bench, CAHVOR, ModelKind::cahvor, 0);
BENCHMARK_CAPTURE(table_unnormalized_bench, CAHVORE1, ModelKind::cahvore, 1);
BENCHMARK_CAPTURE(table_unnormalized_bench, CAHVORE2, ModelKind::cahvore, 2);
BENCHMARK_CAPTURE(table_unnormalized_bench, CAHVORE3, ModelKind::cahvore, 3);
BENCHMARK(project_with_jacobians_bench);

}  // namespace

BENCHMARK_MAIN();
