#pragma once
// Pixel -> ray without a Newton solve or a square root per ray.
//
// Every model's ray starts from the CAHV ray field w(x, y) = n0 - x·n1 - y·n2 (the cross product
// (V - yA) × (H - xA), expanded once per camera), which is exact and costs six multiply-adds. With
// ω = w·O, λ = w - ωO and τ = |λ|²/ω² (CAHVOR's τ; for CAHVORE τ = χ'²), the exact unit ray of
// both CAHVOR and CAHVORE is
//     direction = P(τ)·O + Q(τ)·λ/ω,   origin = C + S(τ)·O
// with 1-D functions P, Q, S of τ alone: CAHVOR's Newton root u(τ) gives P = g, Q = g·u; CAHVORE's
// θ(χ') gives P = g·cosθ, Q = g·sinθ/χ', S = the pupil shift s(θ); g(τ) makes the direction unit
// length (it depends on τ only, even for a non-unit O as flight models have). All three are even
// in χ' and so smooth in τ: no square root is needed, one division (1/ω) is. RayTable tabulates
// them once per camera as a quadratic per interval of τ (the interpolant through the exact values
// at both ends and the middle of the interval; 4096 intervals by default, 200-300 kB) and
// evaluates them by Horner's rule, P and Q as one SSE2 pair, inline here in the header so ray
// casters inline the whole lookup (measured: cubics on 4 times fewer intervals cost more per ray,
// and a batch call saved only about 10 %; docs/camera.md).
//
// Stated accuracy: the table ray and the exact unprojection (unproject()) agree to 1e-6 px of
// reprojection and 1e-9 rad of direction over the whole image for CAHV, CAHVOR and CAHVORE
// (perspective, fish-eye and general), for realistic random models (camera/random_model.hpp) and
// the flight models in data/flight-models (tests/camera/ray_table_test.cpp; measured at
// most 2e-10 px for random and 2e-9 px for flight models, docs/camera.md). measure_error() reports
// it for any model.
#include <algorithm>
#include <cmath>
#include <vector>

#include "camera/camera_model.hpp"

namespace mastsim::camera {

class RayTable {
 public:
  // Covers the image plus `pad` pixels on each side; pixels beyond fall back to exact unprojection.
  explicit RayTable(const CameraModel& m, double pad = 2.0, int intervals = 4096);

  // The ray of pixel (x, y), unit direction. False where the model has no ray.
  [[gnu::always_inline]] bool lookup(double x, double y, Ray& out) const { return lookup_impl<true>(x, y, out); }
  // The same ray with a direction of some positive length, for ray casters that do not need unit
  // directions (Embree). Only CAHV saves anything (the normalisation); CAHVOR and CAHVORE get
  // their unit direction at no extra cost and return it.
  [[gnu::always_inline]] bool lookup_unnormalized(double x, double y, Ray& out) const {
    return lookup_impl<false>(x, y, out);
  }

  struct Error {
    double max_direction_rad = 0;  // largest angle between table and exact ray
    double max_origin_m = 0;       // largest origin distance (CAHVORE)
    double max_pixel = 0;          // largest distance between the images of the table and the exact
                                   // ray's points at 1 m and 1 km (camera-centred, so a far C does
                                   // not add rounding)
    double max_unit_error = 0;     // largest | |lookup() direction| - 1 |
    int samples = 0;
  };
  // Compares lookup() with exact unprojection on a grid of every `stride`-th pixel, offset by
  // half a pixel and by a third of a pixel so samples fall between table nodes.
  Error measure_error(int stride = 1) const;

  const CameraModel& model() const { return model_; }
  int intervals() const { return intervals_; }

 private:
  template <bool kUnit>
  [[gnu::always_inline]] bool lookup_impl(double x, double y, Ray& out) const;
  // The JPL model's ray at its image point (x, y), the image point (x_image, y_image) before
  // the lens's decentering was taken out (the same without one).
  template <bool kUnit>
  [[gnu::always_inline]] bool model_lookup(double x_image, double y_image, double x, double y, Ray& out) const;
  // Outside the table: exact unprojection.
  bool lookup_exact(double x, double y, Ray& out) const;

  CameraModel model_;
  ModelKind kind_;
  Vec3d n0_, n1_, n2_;  // the CAHV ray field w, sign-corrected to point out of the camera
  Vec3d l0_, l1_, l2_;  // λ = w - (w·O)O = l0 - x·l1 - y·l2
  double w0_ = 0, w1_ = 0, w2_ = 0;  // ω = w·O = w0 - x·w1 - y·w2
  Vec3d c_, o_, o_unit_;
  bool lens_ = false;  // the model has a decentering: hc, hs, vc, vs normalise for it
  double hc_ = 0, hs_ = 1, vc_ = 0, vs_ = 1, inv_hs_ = 1, inv_vs_ = 1;
  double inv_step_ = 0;   // intervals / (the τ span of the table)
  double s_max_ = -1;     // the table covers s = τ·inv_step in [0, s_max]; -1: every ray is exact
  double s_axis_ = 0;     // CAHVORE: s of χ' = 1e-8, below which JPL returns the axis O
  int intervals_ = 0;
  // Per interval, the coefficients of powers 0..2 of the position f ∈ [0, 1] in the interval, P
  // and Q interleaved, then (CAHVORE) S: P0 Q0 P1 Q1 P2 Q2 [S0 S1 S2]. One more interval after the
  // last continues its polynomial, so s = s_max needs no clamp.
  static constexpr int kCahvorStride = 6, kCahvoreStride = 9;
  std::vector<double> coeffs_;
};

template <bool kUnit>
inline bool RayTable::lookup_impl(double x, double y, Ray& out) const {
  // A true lens's decentering (rocky8) first: the table is the JPL model's.
  if (lens_) [[unlikely]] {
    double u, v;
    detail::undecenter_normalised_fast(model_.decentering, (x - hc_) * inv_hs_, (y - vc_) * inv_vs_, u, v);
    const double xm = hc_ + hs_ * u, ym = vc_ + vs_ * v;
    return model_lookup<kUnit>(x, y, xm, ym, out);
  }
  return model_lookup<kUnit>(x, y, x, y, out);
}

template <bool kUnit>
inline bool RayTable::model_lookup(double x_image, double y_image, double x, double y, Ray& out) const {
  if (kind_ == ModelKind::cahv) {
    const Vec3d w = n0_ - x * n1_ - y * n2_;
    const double n2 = w.squaredNorm();
    if (!(n2 > 0)) return false;
    if constexpr (kUnit) {
      out.direction = w * (1 / std::sqrt(n2));
    } else {
      out.direction = w;
    }
    out.origin = c_;
    return true;
  }
  // ω and λ straight from the pixel (both are linear in x and y), then the table position
  // s = τ·intervals/span.
  const double omega = w0_ - x * w1_ - y * w2_;
  const Vec3d lambda = l0_ - x * l1_ - y * l2_;
  const double r = 1 / omega;
  const double s = lambda.squaredNorm() * (r * r * inv_step_);
  if (!(omega > 0) || !(s <= s_max_)) [[unlikely]] {
    return lookup_exact(x_image, y_image, out);
  }
  const int i = static_cast<int>(s);
  const double f = s - i;
  using Pair = Eigen::Array2d;
  if (kind_ == ModelKind::cahvor) {
    const double* c = &coeffs_[static_cast<size_t>(i) * kCahvorStride];
    const Pair pq = Pair::Map(c) + f * (Pair::Map(c + 2) + f * Pair::Map(c + 4));
    out.origin = c_;
    out.direction = pq[0] * o_ + (pq[1] * r) * lambda;
    return true;
  }
  // JPL's on-axis ray (cmod_cahvore_2d_to_3d: χ' < 1e-8).
  if (s < s_axis_) [[unlikely]] {
    out.origin = c_;
    out.direction = o_unit_;
    return true;
  }
  const double* c = &coeffs_[static_cast<size_t>(i) * kCahvoreStride];
  const Pair pq = Pair::Map(c) + f * (Pair::Map(c + 2) + f * Pair::Map(c + 4));
  out.origin = c_ + (c[6] + f * (c[7] + f * c[8])) * o_;
  out.direction = pq[0] * o_ + (pq[1] * r) * lambda;
  return true;
}

}  // namespace mastsim::camera
