// Mast calibration speed (calib/mast_fit.hpp) on a realistic problem: the default rig's left Pancam
// and Navcam, 8 board positions of 10x10 dots at 1.6-9.5 m, each seen once by each camera
// (~1600 observations), 0.3 px noise. The pipeline goal is camera plus mast calibration of the
// default datasets in 30 s, so one mast fit should take well under a second.
#include <benchmark/benchmark.h>

#include <cmath>
#include <vector>

#include "calib/mast_fit.hpp"
#include "core/random.hpp"

namespace {

using namespace mastsim;
using calib::MastCamera;
using calib::MastObservation;
using geometry::Vec3d;

struct Problem {
  std::vector<MastCamera> cameras;
  std::vector<MastObservation> obs;
};

Problem make_problem(int shots_per_board) {
  rover::Rig rig = rover::default_rig();
  rig.mast.translation += Vec3d(0.02, -0.013, 0.017);  // a mast 1-2 cm and a few mrad off nominal
  rig.mast.rotation += Vec3d(-0.006, 0.004, 0.003);
  Problem pr;
  for (const char* name : {"pancam_left", "navcam_left"}) {
    const double cal_tilt = name[0] == 'p' ? -0.10 : -0.17;
    pr.cameras.push_back({name, rig.model_in_rover(rig.camera(name), 0, cal_tilt), 0, cal_tilt});
  }
  struct Pose {
    double pan, tilt, range, spacing;
  };
  const Pose poses[8] = {{-0.80, -0.12, 9.5, 0.10}, {0.05, -0.10, 7.0, 0.10}, {0.85, -0.15, 5.5, 0.10},
                         {-1.00, -0.45, 2.0, 0.05}, {-0.45, -0.30, 3.5, 0.05}, {0.00, -0.50, 1.6, 0.05},
                         {0.50, -0.25, 4.8, 0.05},  {0.95, -0.38, 2.6, 0.05}};
  const Vec3d head = rig.mast.translation;
  const CounterRng rng(stream_key(2026, 0, "bench-calib:pixel-noise"));
  for (const Pose& b : poses) {
    const Vec3d dir(std::cos(b.tilt) * std::cos(b.pan), std::cos(b.tilt) * std::sin(b.pan), -std::sin(b.tilt));
    const Vec3d centre = head + b.range * dir;
    const Vec3d u = Vec3d::UnitZ().cross(-dir).normalized(), v = (-dir).cross(u);
    for (size_t k = 0; k < pr.cameras.size(); ++k) {
      for (int shot = 0; shot < shots_per_board; ++shot) {
        const double pan = b.pan + 0.05 * shot, tilt = b.tilt - 0.03 * shot;
        const camera::CameraModel at = rig.model_in_rover(rig.camera(pr.cameras[k].name), pan, tilt);
        for (int j = 0; j < 10; ++j) {
          for (int i = 0; i < 10; ++i) {
            const Vec3d p = centre + b.spacing * ((i - 4.5) * u + (j - 4.5) * v);
            const auto q = camera::project(at, p);
            if (!q || (*q)[0] < -0.5 || (*q)[0] > at.width - 0.5 || (*q)[1] < -0.5 ||
                (*q)[1] > at.height - 0.5) {
              continue;
            }
            const uint64_t n = pr.obs.size();
            pr.obs.push_back({static_cast<int>(k), pan, tilt, p,
                              *q + 0.3 * camera::Vec2d(rng.normal(n, 0), rng.normal(n, 1)), 1.0});
          }
        }
      }
    }
  }
  return pr;
}

// With `models`, the cameras' models are refined too, each held to a diagonal prior (0.1 mm and
// 0.1 mrad on C, A and O, 0.1 px on H and V, 1e-3 on ρ1, ρ2): the timing, not the prior, matters.
void fit_mast_bench(benchmark::State& state, int params, bool closed_form, bool models = false) {
  Problem pr = make_problem(static_cast<int>(state.range(0)));
  calib::MastFitOptions o;
  o.params = params;
  o.closed_form_start = closed_form;
  o.refine_models = models;
  for (auto& c : pr.cameras) {
    Eigen::VectorXd sd = Eigen::VectorXd::Constant(c.model_in_rover.num_params(), 1e-4);
    sd.segment<6>(6).setConstant(0.1);
    if (sd.size() >= 18) sd.segment<3>(15) = Eigen::Vector3d(0, 1e-3, 1e-3);
    c.model_in_rover.covariance = Eigen::MatrixXd(sd.cwiseAbs2().asDiagonal());
  }
  if (params == 4) o.huber_px = 100;  // the 4-parameter misfit is systematic: keep every point
  int iterations = 0;
  for (auto _ : state) {
    const auto r = calib::fit_mast(pr.cameras, pr.obs, o);
    if (!r) {
      state.SkipWithError("fit_mast failed");
      return;
    }
    iterations = r->iterations;
    benchmark::DoNotOptimize(r->mast.translation);
  }
  state.counters["observations"] = static_cast<double>(pr.obs.size());
  state.counters["solver_iterations"] = iterations;
}

void closed_form_bench(benchmark::State& state) {
  const Problem pr = make_problem(static_cast<int>(state.range(0)));
  for (auto _ : state) benchmark::DoNotOptimize(calib::mast_closed_form(pr.cameras, pr.obs));
  state.counters["observations"] = static_cast<double>(pr.obs.size());
}

BENCHMARK_CAPTURE(fit_mast_bench, six_params, 6, true)->Arg(1)->Arg(3)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(fit_mast_bench, six_params_given_start, 6, false)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(fit_mast_bench, four_params, 4, true)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(fit_mast_bench, six_params_models, 6, true, true)->Arg(1)->Arg(3)->Unit(benchmark::kMillisecond);
BENCHMARK(closed_form_bench)->Arg(1)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
