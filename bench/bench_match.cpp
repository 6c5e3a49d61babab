// The shared matcher's pieces, one at a time, beside OpenCV's matchTemplate (the peer the handoff
// refinement's time is quoted against): the affine Lucas–Kanade refinement of a 31 × 31 template
// (alone and with its curvature stage),
// the ±8 px NCC search, the destination's blurred crop and the source's scaled blur. The image is
// a seeded band-limited noise field (a Gaussian of 2 px over uniform noise), like the rendered
// terrain's texture at the template's scale; the template is a sample of it under a known affine
// warp, so every call converges to the same place and the times are the iterations' real cost.
#include <benchmark/benchmark.h>

#include <chrono>

#include <Eigen/Geometry>
#include <opencv2/imgproc.hpp>

#include "match/match.hpp"

namespace {

using mastsim::match::GreyWindow;
using mastsim::match::Template;
using mastsim::match::Vec2d;

GreyWindow texture(int w, int h) {
  cv::Mat noise(h, w, CV_32F);
  cv::RNG rng(7);
  rng.fill(noise, cv::RNG::UNIFORM, 0.0, 255.0);
  cv::Mat smooth;
  cv::GaussianBlur(noise, smooth, cv::Size(0, 0), 2.0);
  GreyWindow g;
  g.width = w;
  g.height = h;
  g.v.assign(smooth.ptr<float>(), smooth.ptr<float>() + static_cast<size_t>(w) * h);
  return g;
}

const GreyWindow& image() {
  static const GreyWindow g = texture(512, 512);
  return g;
}

// The peer, once after every call of the method being timed, so that both see the machine at the
// same speed (it drifts by tens of per cent within minutes): each benchmark reports its time per
// call (manual time) and its ratio to the peer measured beside it.
struct Peer {
  cv::Mat region, tm, score;
  double method_s = 0, peer_s = 0;
  Peer() {
    const cv::Mat whole(image().height, image().width, CV_32F, const_cast<float*>(image().v.data()));
    region = whole(cv::Rect(220, 220, 71, 71)).clone();
    tm = whole(cv::Rect(240, 240, 31, 31)).clone();
  }
  template <class F>
  void time(benchmark::State& state, F&& method) {
    using C = std::chrono::steady_clock;
    const auto t0 = C::now();
    method();
    const auto t1 = C::now();
    cv::matchTemplate(region, tm, score, cv::TM_CCOEFF_NORMED);
    benchmark::DoNotOptimize(score.data);
    const auto t2 = C::now();
    const double m = std::chrono::duration<double>(t1 - t0).count();
    method_s += m;
    peer_s += std::chrono::duration<double>(t2 - t1).count();
    state.SetIterationTime(m);
  }
  void report(benchmark::State& state) const { state.counters["over_matchtemplate"] = peer_s > 0 ? method_s / peer_s : 0; }
};

// The template: the image around (256.3, 250.8) under a 4 % scale and 3° turn, so the refinement
// has a real affine part to find.
Template make_template(int half) {
  Template t;
  t.half = half;
  const Eigen::Matrix2d A = 1.04 * Eigen::Rotation2Dd(0.05).toRotationMatrix();
  for (int j = -half; j <= half; ++j)
    for (int i = -half; i <= half; ++i) {
      const Vec2d q = Vec2d(256.3, 250.8) + A * Vec2d(i, j);
      double v = 0;
      const bool ok = mastsim::match::sample_bicubic(image(), q.x(), q.y(), v);
      t.v.push_back(v);
      t.valid.push_back(ok ? 1 : 0);
    }
  return t;
}

// The refinement of the template from 0.5 px off, with the given options, timed beside the peer.
void time_refine(benchmark::State& state, const mastsim::match::RefineOptions& o) {
  const Template t = make_template(15);
  int iterations = 0;
  Peer peer;
  for (auto _ : state) {
    peer.time(state, [&] {
      const auto r = mastsim::match::refine(t, image(), Vec2d(256.6, 251.2), Eigen::Matrix2d::Identity(), o);
      if (!r.ok) state.SkipWithError("did not converge");
      iterations = r.iterations;
      benchmark::DoNotOptimize(r.pixel);
    });
  }
  state.counters["iterations"] = iterations;
  peer.report(state);
}

mastsim::match::RefineOptions handoff_refine_options() {
  mastsim::match::RefineOptions o;
  o.photometric = true;
  o.max_move_px = 3;
  o.tolerance_px = 1e-3;
  return o;
}

void refine_affine(benchmark::State& state) { time_refine(state, handoff_refine_options()); }
BENCHMARK(refine_affine)->UseManualTime()->Unit(benchmark::kMicrosecond);

// The same refinement with the curvature terms (RefineOptions::curvature_sigma_px, as the
// handoff's warped template uses them: σ 0.3 px along the parallax), on the same template.
void refine_affine_curved(benchmark::State& state) {
  mastsim::match::RefineOptions o = handoff_refine_options();
  o.curvature_direction = Vec2d(0.3, 0.95);
  o.curvature_sigma_px = 0.3;
  time_refine(state, o);
}
BENCHMARK(refine_affine_curved)->UseManualTime()->Unit(benchmark::kMicrosecond);

void ncc_search_8px(benchmark::State& state) {
  const Template t = make_template(15);
  Peer peer;
  for (auto _ : state) {
    peer.time(state, [&] {
      const auto p = mastsim::match::ncc_search(t, image(), {Vec2d(257, 252)}, 8);
      benchmark::DoNotOptimize(p.pixel);
    });
  }
  peer.report(state);
}
BENCHMARK(ncc_search_8px)->UseManualTime()->Unit(benchmark::kMicrosecond);

// The peer: OpenCV matchTemplate, 31 × 31 in 71 × 71 (the anchor).
void matchtemplate_31_in_71(benchmark::State& state) {
  const cv::Mat whole(image().height, image().width, CV_32F, const_cast<float*>(image().v.data()));
  const cv::Mat region = whole(cv::Rect(220, 220, 71, 71)).clone(), tm = whole(cv::Rect(240, 240, 31, 31)).clone();
  cv::Mat score;
  for (auto _ : state) {
    cv::matchTemplate(region, tm, score, cv::TM_CCOEFF_NORMED);
    benchmark::DoNotOptimize(score.data);
  }
}
BENCHMARK(matchtemplate_31_in_71)->Unit(benchmark::kMicrosecond);

// The destination: a 31 + 2·(8 + 10) px square around the prediction, blurred by 1 px (the
// handoff's RefineOptions::blur_sigma).
void destination_crop(benchmark::State& state) {
  Peer peer;
  for (auto _ : state) {
    peer.time(state, [&] {
      const GreyWindow w = mastsim::match::blurred_crop(image(), 256 - 33, 250 - 33, 256 + 33, 250 + 33, 1.0);
      benchmark::DoNotOptimize(w.v.data());
    });
  }
  peer.report(state);
}
BENCHMARK(destination_crop)->UseManualTime()->Unit(benchmark::kMicrosecond);

// The source at the next camera's scale: the template's footprint, 31 px times the scale change,
// blurred by the scale (Pancam → Navcam 2.7, Navcam → Hazcam 4).
void source_scaled_blur(benchmark::State& state) {
  const double scale = static_cast<double>(state.range(0)) / 10;
  const double r = 15.5 * scale;
  Peer peer;
  for (auto _ : state) {
    peer.time(state, [&] {
      const auto w = mastsim::match::blurred_crop_scaled(image(), 256 - r, 250 - r, 256 + r, 250 + r, scale);
      benchmark::DoNotOptimize(w.window.v.data());
    });
  }
  peer.report(state);
}
BENCHMARK(source_scaled_blur)->Arg(27)->Arg(40)->UseManualTime()->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
