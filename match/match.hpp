#pragma once
// Image matching shared by the solvers (pointing, handoff, tracking): windows of grey images,
// bicubic sampling with gradients, normalised cross-correlation search (OpenCV matchTemplate,
// TM_CCOEFF_NORMED, masked where a template has holes) with the evidence a caller needs to judge
// a peak, and Lucas-Kanade refinement (Gauss-Newton on translation, optionally the 2×2 part of an
// affine warp and a gain and bias) of a template against an image, on bicubic samples.
//
// Coordinates are image pixels in the project's convention ((0,0) is the centre of the top-left
// pixel, x right, y down); a GreyWindow carries its offset in the image, so every position in and
// out of these functions is in the whole image's coordinates.
//
// A template is a square of (2·half+1)² values in the DESTINATION image's geometry, centred on the
// point sought: match_patch builds one from a source image and a predicted affine warp; the
// handoff's warped template builds one from stereo depth (handoff/). The sub-pixel step is the
// iterative refinement, not a parabola on the NCC peak (which locks towards integer pixels by
// ~0.1 px).
#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

namespace mastsim::match {

using Vec2d = Eigen::Vector2d;

// A window of a grey camera image: pixel (x, y) of the window is (x0 + x, y0 + y) of the image.
struct GreyWindow {
  int x0 = 0, y0 = 0, width = 0, height = 0;
  std::vector<float> v;  // row-major
  float at(int x, int y) const { return v[static_cast<size_t>(y) * width + x]; }
  bool empty() const { return v.empty(); }
};

// Bicubic (Keys, a = -0.5) value and gradient at image coordinates (x, y); false within 1 px
// (left/top) or 2 px (right/bottom) of the window's edge. Without a gradient asked for, the value
// is computed in single precision (detail::bicubic_value_inside).
bool sample_bicubic(const GreyWindow& im, double x, double y, double& value, double* gx = nullptr,
                    double* gy = nullptr);

namespace detail {
// Four floats in one SSE register (GCC's vector extension, which Clang shares): the arithmetic is
// lane by lane and in the order written, so the results are those of the scalar code.
typedef float Float4 __attribute__((vector_size(16)));

// Keys' cubic weights (a = -0.5) of the four taps at fraction t, all four at once by Horner's
// rule: w0 = ((-t/2 + 1) t - 1/2) t, w1 = (3t/2 - 5/2) t² + 1, w2 = ((-3t/2 + 2) t + 1/2) t,
// w3 = (t/2 - 1/2) t².
[[gnu::always_inline]] inline Float4 keys_weights(float t) {
  const Float4 a = {-0.5f, 1.5f, -1.5f, 0.5f}, b = {1.f, -2.5f, 2.f, -0.5f}, c = {-0.5f, 0.f, 0.5f, 0.f}, d = {0.f, 1.f, 0.f, 0.f};
  return ((a * t + b) * t + c) * t + d;
}

// Keys' bicubic value at window coordinates (lx, ly), which the caller has checked lie at least
// 1 px (left/top) and 2 px (right/bottom) inside the window: sample_bicubic's values-only path
// without its tests, in single precision (the image's own; the weights' and sums' rounding is
// ~1e-7 of the signal). The four rows are summed with the vertical weights a row of four at a
// time, then weighted horizontally. The coordinates are positive, so truncation is the floor
// (without SSE4.1's roundsd, std::floor is a dozen instructions).
[[gnu::always_inline]] inline double bicubic_value_inside(const GreyWindow& im, double lx, double ly) {
  const int ix = static_cast<int>(lx), iy = static_cast<int>(ly);
  const Float4 wx = keys_weights(static_cast<float>(lx - ix)), wy = keys_weights(static_cast<float>(ly - iy));
  const float* row = &im.v[static_cast<size_t>(iy - 1) * im.width + (ix - 1)];
  Float4 r[4];
  for (int j = 0; j < 4; ++j, row += im.width) std::memcpy(&r[j], row, sizeof(Float4));
  const Float4 col = ((wy[0] * r[0] + wy[1] * r[1]) + wy[2] * r[2]) + wy[3] * r[3];
  const Float4 p = wx * col;
  return static_cast<double>(((p[0] + p[1]) + p[2]) + p[3]);
}
}  // namespace detail

// sample_bicubic's value (no gradient; the same single-precision path), inline, for the inner
// loops that build templates; false exactly where sample_bicubic is false.
[[gnu::always_inline]] inline bool sample_bicubic_value(const GreyWindow& im, double x, double y, double& value) {
  const double lx = x - im.x0, ly = y - im.y0;
  if (!(lx >= 1 && ly >= 1 && lx < im.width - 2 && ly < im.height - 2)) return false;  // NaN: false
  value = detail::bicubic_value_inside(im, lx, ly);
  return true;
}

// The part of `im` covering image pixels [x_lo, x_hi] × [y_lo, y_hi] (clipped), blurred by a
// Gaussian of `sigma` px (OpenCV GaussianBlur); pixels within 3σ of the source window's edge
// (where the blur would see the border) are dropped. Empty when too little is left.
GreyWindow blurred_crop(const GreyWindow& im, double x_lo, double y_lo, double x_hi, double y_hi, double sigma);

// The same blur for large sigmas at a coarser resolution: anti-aliased halvings (cv::pyrDown,
// after a Gaussian of 1.6 of the level's pixels where too little blur is left to hide what a
// plain halving folds back) and the rest of the blur at the coarse level, so the cost does not
// grow with sigma². Image point X is at window pixel (X - origin) / factor; the window can be
// sampled bicubically anywhere in the requested box.
struct ScaledWindow {
  GreyWindow window;  // x0 = y0 = 0: window pixel coordinates
  Vec2d origin{0, 0};
  double factor = 1;  // 2^levels
  Vec2d to_window(const Vec2d& x) const { return (x - origin) / factor; }
};
ScaledWindow blurred_crop_scaled(const GreyWindow& im, double x_lo, double y_lo, double x_hi, double y_hi, double sigma);

// Pearson correlation of two equally long sample vectors (0 when either is constant).
double correlation(const std::vector<double>& a, const std::vector<double>& b);

// A template in destination geometry: n × n values, n = 2·half + 1, row-major, centred on the
// point sought; pixels with valid = 0 (no source sample, no depth) take no part.
struct Template {
  int half = 15;
  std::vector<double> v;
  std::vector<uint8_t> valid;
  int n() const { return 2 * half + 1; }
  double valid_fraction() const;
};

// What a correlation peak looks like, so a caller can tell when not to trust it.
struct Peak {
  bool ok = false;
  Vec2d pixel{0, 0};      // integer image position of the template centre at the peak
  // The peak's sub-pixel vertex by a parabola through it and its neighbours along each axis
  // (within half a pixel of `pixel`; biased towards integers by ~0.1 px, so only a start for
  // the refinement).
  Vec2d subpixel{0, 0};
  double score = -2;      // NCC at the peak
  // The best local maximum of the NCC outside `exclusion_px` of the peak (-1 when there is none):
  // a repeated or ambiguous pattern shows as a ratio second / score near 1.
  double second = -1;
  // Peak minus the mean NCC on the ring at 2 px: a flat (untextured or blurred) peak is low.
  double sharpness = 0;
  bool on_border = false;  // the peak is on the edge of the searched region (the target may lie outside it)
  std::string reason;      // when !ok
};

struct SearchOptions {
  double exclusion_px = 3;  // the second peak is sought outside this radius of the first
};

// NCC of the template centred at every integer pixel whose distance to the polyline `band`
// (image coordinates; one point: a disc) is at most `band_px`, with the whole template inside
// `dst` (OpenCV matchTemplate, TM_CCOEFF_NORMED; masked when the template has invalid pixels).
Peak ncc_search(const Template& t, const GreyWindow& dst, const std::vector<Vec2d>& band, double band_px,
                const SearchOptions& options = {});

struct RefineOptions {
  // What the refinement estimates besides the translation: the 2×2 part of the affine warp
  // (otherwise it stays the given one), and a gain and bias (otherwise intensities are taken as
  // equal: same sensor, exposure and Lambertian shading). A bias makes a shift of a smooth
  // intensity ramp unobservable, so it is off unless the images differ photometrically.
  bool affine = true;
  bool photometric = false;
  int max_iterations = 50;
  double max_move_px = 4;  // the refined position may move at most this far from the start
  // Converged when a step moves the position by less than this (translation only; with the
  // affine part, the template's corners by less than ten times this).
  double tolerance_px = 1e-4;
  // A curvature of the warp along one direction of the template (with the affine part only).
  // When a template was warped through a surface measured with too short a baseline, the
  // surface's unmodelled relief moves its pixels along the parallax between the two cameras, and
  // its quadratic part shifts an affine fit's centre (the fit's intercept takes the mean of the
  // curvature over the square, not its value at the centre). Three more parameters q, estimated
  // with the affine ones, move template pixel (i, j) by A·d·(q0 i² + q1 ij + q2 j²)/half²
  // (d = curvature_direction, a unit vector in template coordinates), each with a zero-mean
  // Gaussian prior of σ = curvature_sigma_px (what the surface's error can explain, in pixels at
  // the template's edge): maximum a posteriori steps whose image noise is the current residual
  // (gain and bias fitted), re-estimated each iteration. Where that fails, the plain affine
  // refinement runs again from the start. Off when curvature_sigma_px is 0.
  Vec2d curvature_direction{0, 0};
  double curvature_sigma_px = 0;
};

struct Refinement {
  bool ok = false;
  Vec2d pixel{0, 0};  // where the template's centre lands
  Eigen::Matrix2d warp = Eigen::Matrix2d::Identity();  // template offsets to dst offsets
  double gain = 1, bias = 0;
  // The curvature (RefineOptions::curvature_sigma_px), px at the template's edge along the
  // direction: (i², ij, j²) terms; zero without it.
  Eigen::Vector3d curvature = Eigen::Vector3d::Zero();
  double ncc = 0;  // of the template and the warped destination samples at the result (the affine
                   // refinement: at its last iteration's warp, within the tolerance of the result)
  int iterations = 0;
  std::string reason;  // when !ok
};

// Lucas-Kanade: dst(t + A u) ≈ g·T(u) + b over the template's valid pixels, on t and, when
// asked, A and (g, b), from t = start and A = warp. With A: inverse compositional, gain and bias
// projected out (the normal matrix is the template's, built once); without: forward-additive
// Gauss-Newton on a regular grid.
Refinement refine(const Template& t, const GreyWindow& dst, const Vec2d& start, const Eigen::Matrix2d& warp,
                  const RefineOptions& options = {});

// ---- the patch matcher: a patch of one image found in another ---------------------------------

struct MatchOptions {
  int half = 20;                // template half-side: (2·half+1)² pixels
  double min_ncc = 0.5;         // below this the coarse peak is rejected
  double max_refine_px = 4;     // the refined position may move at most this far from the coarse peak
  int max_iterations = 50;
  bool affine = true;           // RefineOptions::affine
  bool photometric = false;     // RefineOptions::photometric
  // Both images are smoothed by a Gaussian of this sigma (px) before matching: cubic
  // interpolation is biased for detail near the pixel pitch, which the smoothing removes (the
  // same blur on both sides keeps the geometry).
  double blur_sigma = 1.0;
};

struct MatchResult {
  bool ok = false;
  Vec2d pixel{0, 0};       // in image coordinates: where the template's centre lands
  double ncc = 0;          // of the coarse peak
  double refined_ncc = 0;  // of the refined, warped patch
  Peak peak;               // the coarse search's evidence
  std::string reason;      // when !ok
};

// Finds the patch of `src` centred on `src_pixel` (image coordinates, may be sub-pixel) in `dst`.
// `predicted` maps src offsets to dst offsets to first order (the local affine warp expected from
// geometry; identity when unknown). The coarse search is NCC of the predicted-warped patch over
// the dst window, restricted to pixels within `band_px` of the polyline `band` (image
// coordinates; empty: the whole window); the refinement is refine() from the coarse peak.
MatchResult match_patch(const GreyWindow& src, const Vec2d& src_pixel, const GreyWindow& dst,
                        const Eigen::Matrix2d& predicted, const std::vector<Vec2d>& band, double band_px,
                        const MatchOptions& options = {});

}  // namespace mastsim::match
