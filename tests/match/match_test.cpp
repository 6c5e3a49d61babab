// The shared image matcher (match/) against ground truth: subframes are exact, the matcher
// recovers known sub-pixel shifts (analytic images and rendered terrain), the NCC search reports
// the evidence of its peak (second peak, sharpness, border), masked templates match, and the
// Lucas-Kanade refinement recovers known warps.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "camera/move.hpp"
#include "harness/render_job.hpp"
#include "match/match.hpp"
#include "render/renderer.hpp"

namespace mastsim::match {
namespace {

using camera::subframe;
using geometry::Vec3d;

// Renders the subframe of `full` at (x0, y0) (possibly fractional) and labels it as the window
// at (lx, ly) of the image.
GreyWindow render_window(const render::World& world, const camera::CameraModel& full, double x0, double y0, int w,
                         int h, int lx, int ly, uint64_t item, int spp, bool noise) {
  render::RenderOptions o;
  o.spp = spp;
  o.item = item;
  o.sensor.noise = noise;
  const render::Frame f = render::render_frame(world, subframe(full, x0, y0, w, h), o);
  GreyWindow g;
  g.x0 = lx;
  g.y0 = ly;
  g.width = w;
  g.height = h;
  g.v.assign(f.image.dn.begin(), f.image.dn.end());
  return g;
}

// A subframe is the same camera: its pixel (x, y) is the model's pixel (x0 + x, y0 + y), exactly.
// Tolerance 1e-9 px: projection through two parameter sets that differ by x0·A, y0·A (rounding of
// H and V at ~1e-16 relative, times |H| ~ 1e4).
TEST(Subframe, PixelsAreShiftedExactly) {
  const scenes::Scene scene = scenes::default_scene();
  const camera::CameraModel cam = scene.camera_in_site("navcam_left", 0.3, -0.4);
  const camera::CameraModel sub = subframe(cam, 317, 205.25, 64, 48);
  EXPECT_EQ(sub.width, 64);
  EXPECT_EQ(sub.height, 48);
  for (const Vec3d& d : {Vec3d(1, 0.2, 0.3), Vec3d(1, -0.1, 0.5), Vec3d(1, 0.3, 0.1)}) {
    const Vec3d p = cam.c() + 10 * (scene.rover.site_from_rover.rotation * d);
    const auto a = camera::project(cam, p), b = camera::project(sub, p);
    ASSERT_TRUE(a && b);
    EXPECT_NEAR(b->x(), a->x() - 317, 1e-9);
    EXPECT_NEAR(b->y(), a->y() - 205.25, 1e-9);
  }
  const auto r0 = camera::unproject(cam, Vec2d(400.5, 300)), r1 = camera::unproject(sub, Vec2d(83.5, 94.75));
  ASSERT_TRUE(r0 && r1);
  EXPECT_LT((r0->direction - r1->direction).norm(), 1e-12);
}

// An analytic band-limited image (wavelengths 17-42 px) sampled on the pixel grid and on the grid
// shifted by δ: the match lands at q - δ. Tolerance 0.005 px: the cubic-convolution
// interpolation error at these frequencies is ~1e-3 of a wavelength's phase (measured 0.002 px).
TEST(Match, RecoversShiftsOfAnAnalyticImage) {
  auto f = [](double x, double y) {
    const double k[][4] = {{0.3, 0.1, 20, 0.1}, {-0.15, 0.35, 15, 1.3}, {0.25, 0.2, 10, 2.0}};
    double v = 100;
    for (const auto& c : k) v += c[2] * std::sin(c[0] * x + c[1] * y + c[3]);
    return v;
  };
  auto window = [&](const Vec2d& d) {
    GreyWindow g;
    g.x0 = 100;
    g.y0 = 100;
    g.width = g.height = 101;
    for (int y = 0; y < g.height; ++y)
      for (int x = 0; x < g.width; ++x) g.v.push_back(static_cast<float>(f(g.x0 + x + d.x(), g.y0 + y + d.y())));
    return g;
  };
  const GreyWindow a = window({0, 0});
  for (const Vec2d& d : {Vec2d(0.37, -0.21), Vec2d(-0.45, 0.12), Vec2d(0.05, 0.48), Vec2d(1.6, -2.3)}) {
    const Vec2d q(150, 150);
    const MatchResult m = match_patch(a, q, window(d), Eigen::Matrix2d::Identity(), {q - d}, 4, MatchOptions{});
    ASSERT_TRUE(m.ok) << m.reason;
    EXPECT_LT((m.pixel - (q - d)).norm(), 0.005) << d.transpose();
    EXPECT_GT(m.refined_ncc, 0.999);
  }
  // A predicted warp is honoured: the same image scaled by 1.1 about q.
  GreyWindow scaled = a;
  const Vec2d q(150, 150);
  for (int y = 0; y < scaled.height; ++y)
    for (int x = 0; x < scaled.width; ++x) {
      const Vec2d p = q + (Vec2d(scaled.x0 + x, scaled.y0 + y) - q) / 1.1;
      scaled.v[static_cast<size_t>(y) * scaled.width + x] = static_cast<float>(f(p.x(), p.y()));
    }
  const MatchResult m = match_patch(a, q, scaled, 1.1 * Eigen::Matrix2d::Identity(), {q}, 4, MatchOptions{});
  ASSERT_TRUE(m.ok) << m.reason;
  EXPECT_LT((m.pixel - q).norm(), 0.005);
}

// Rendered terrain: a render and a render of the subframe shifted by a fraction of a pixel show
// the same ground moved by that fraction. Without sensor noise (16 spp) the 41 × 41 matcher
// recovers the shift to 0.03 px rms (measured); the bound, 0.06 px, is twice that. The floor is
// the foreshortened texture's aliasing (texels smaller than a pixel vertically, which a
// sub-pixel shift samples differently); with sensor noise the shot noise on the low-contrast
// ground dominates (~0.1 px: the experiment's detection figures).
TEST(Match, RecoversSubPixelShiftsOfRenderedTerrain) {
  const scenes::Scene scene = scenes::default_scene();
  const camera::CameraModel cam = scene.camera_in_site("navcam_left", 0.0, -0.22);
  const render::World world(scene, cam.c());
  double s2 = 0;
  int n = 0;
  for (int k = 0; k < 12; ++k) {
    const Vec2d q(420 + (k * 137) % 500, 420 + (k * 71) % 280);  // right of the board: ground only
    const Vec2d d(-0.5 + std::fmod(k * 0.618, 1.0), -0.5 + std::fmod(k * 0.382 + 0.2, 1.0));
    const int x0 = static_cast<int>(q.x()) - 40, y0 = static_cast<int>(q.y()) - 40;
    const GreyWindow a = render_window(world, cam, x0, y0, 81, 81, x0, y0, 100 + k, 16, false);
    // b's pixel (i, j) shows the image at (x0 + d.x + i, y0 + d.y + j); labelled as the window at
    // (x0, y0), the content of image point p sits at p - d.
    const GreyWindow b = render_window(world, cam, x0 + d.x(), y0 + d.y(), 81, 81, x0, y0, 200 + k, 16, false);
    const MatchResult m = match_patch(a, q, b, Eigen::Matrix2d::Identity(), {q - d}, 4, MatchOptions{});
    ASSERT_TRUE(m.ok) << m.reason;
    s2 += (m.pixel - (q - d)).squaredNorm();
    ++n;
  }
  const double rms = std::sqrt(s2 / n);
  std::printf("[ match ] rendered terrain, sub-pixel shifts: rms %.4f px over %d\n", rms, n);
  EXPECT_LT(rms, 0.06);
}

// A band-limited analytic image (wavelengths 17-42 px) for the tests below.
double analytic(double x, double y) {
  const double k[][4] = {{0.3, 0.1, 20, 0.1}, {-0.15, 0.35, 15, 1.3}, {0.25, 0.2, 10, 2.0}};
  double v = 100;
  for (const auto& c : k) v += c[2] * std::sin(c[0] * x + c[1] * y + c[3]);
  return v;
}

template <class F>
GreyWindow sampled(F f, int x0, int y0, int w, int h) {
  GreyWindow g;
  g.x0 = x0;
  g.y0 = y0;
  g.width = w;
  g.height = h;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) g.v.push_back(static_cast<float>(f(x0 + x, y0 + y)));
  return g;
}

// T(u) = f(centre + A u): the template a destination image f shows around `centre`.
template <class F>
Template make_template(F f, const Vec2d& centre, const Eigen::Matrix2d& A, int half) {
  Template t;
  t.half = half;
  for (int j = -half; j <= half; ++j)
    for (int i = -half; i <= half; ++i) {
      const Vec2d p = centre + A * Vec2d(i, j);
      t.v.push_back(f(p.x(), p.y()));
      t.valid.push_back(1);
    }
  return t;
}

// The peak's evidence: a unique pattern has a clearly lower second peak than a periodic one,
// whose next period correlates as well as the peak itself. Thresholds: the periodic image's
// second peak is the same pattern (NCC 1 up to float rounding, > 0.99); in the smooth analytic
// image (shortest wavelength 17 px) the best position more than 3 px away still correlates 0.82
// (measured), so the bound is 0.9.
TEST(NccSearch, TellsAUniquePeakFromARepeatedPattern) {
  const GreyWindow img = sampled(analytic, 0, 0, 120, 120);
  const Vec2d q(60.0, 58.0);
  const Template t = make_template(analytic, q, Eigen::Matrix2d::Identity(), 10);
  const Peak p = ncc_search(t, img, {q}, 12);
  ASSERT_TRUE(p.ok) << p.reason;
  EXPECT_EQ(p.pixel, q);
  EXPECT_GT(p.score, 0.9999);
  EXPECT_LT(p.second / p.score, 0.9);
  EXPECT_GT(p.sharpness, 0.02);
  EXPECT_FALSE(p.on_border);
  auto stripes = [](double x, double y) { return 100 + 40 * std::sin(2 * M_PI * x / 6.0) + 0 * y; };
  const GreyWindow s = sampled(stripes, 0, 0, 120, 120);
  const Peak ps = ncc_search(make_template(stripes, q, Eigen::Matrix2d::Identity(), 10), s, {q}, 12);
  ASSERT_TRUE(ps.ok);
  EXPECT_GT(ps.second / ps.score, 0.99);
}

// A template with holes (a third of it invalid, filled with garbage) still finds its place
// exactly (masked matchTemplate), and a target outside the searched disc shows as a border peak.
TEST(NccSearch, MaskedTemplatesAndBorderPeaks) {
  const GreyWindow img = sampled(analytic, 0, 0, 120, 120);
  const Vec2d q(57.0, 63.0);
  Template t = make_template(analytic, q, Eigen::Matrix2d::Identity(), 12);
  for (size_t k = 0; k < t.v.size(); ++k)
    if (k % 3 == 0) {
      t.valid[k] = 0;
      t.v[k] = 1e4;
    }
  EXPECT_NEAR(t.valid_fraction(), 416.0 / 625.0, 1e-12);
  const Peak p = ncc_search(t, img, {q + Vec2d(1, -2)}, 6);
  ASSERT_TRUE(p.ok) << p.reason;
  EXPECT_EQ(p.pixel, q);
  EXPECT_GT(p.score, 0.9999);
  const Peak far = ncc_search(t, img, {q + Vec2d(8, 0)}, 5);
  ASSERT_TRUE(far.ok) << far.reason;
  EXPECT_TRUE(far.on_border);
}

// Lucas-Kanade from 1.5 px off and an identity warp recovers a rotated, scaled view's position
// and warp. Tolerances: 0.005 px and 2e-3 in the warp, the cubic interpolation error of this
// band-limited image (see Match.RecoversShiftsOfAnAnalyticImage).
TEST(Refine, RecoversAnAffineWarp) {
  const GreyWindow img = sampled(analytic, 0, 0, 140, 140);
  const Vec2d q(70.3, 68.6);
  const double a = 10 * M_PI / 180;
  Eigen::Matrix2d A;
  A << std::cos(a), -std::sin(a), std::sin(a), std::cos(a);
  A *= 0.85;
  const Template t = make_template(analytic, q, A, 15);
  const Refinement r = refine(t, img, q + Vec2d(1.2, -0.9), Eigen::Matrix2d::Identity());
  ASSERT_TRUE(r.ok) << r.reason;
  EXPECT_LT((r.pixel - q).norm(), 0.005);
  EXPECT_LT((r.warp - A).norm(), 2e-3);
  EXPECT_GT(r.ncc, 0.9999);
  // Photometric: the destination is 1.3 × f + 12; without gain and bias the ncc is still high
  // but the fit is biased; with them the position is exact again.
  auto bright = [](double x, double y) { return 1.3 * analytic(x, y) + 12; };
  const GreyWindow b = sampled(bright, 0, 0, 140, 140);
  RefineOptions o;
  o.photometric = true;
  const Refinement rp = refine(t, b, q + Vec2d(0.8, 0.6), A, o);
  ASSERT_TRUE(rp.ok) << rp.reason;
  EXPECT_LT((rp.pixel - q).norm(), 0.005);
  EXPECT_NEAR(rp.gain, 1.3, 1e-3);
  EXPECT_NEAR(rp.bias, 12, 0.2);
  // A flat image gives no texture: singular, never a NaN position.
  const GreyWindow flat = sampled([](double, double) { return 50.0; }, 0, 0, 140, 140);
  const Refinement rf = refine(t, flat, q, A);
  EXPECT_FALSE(rf.ok);
}

// The curvature terms (RefineOptions::curvature_sigma_px): a template whose pixels the
// destination shows displaced along a direction d by a quadratic field (as a warp made through a
// surface with a curvature error would be). The affine fit's centre takes the field's mean over
// the square: 0.36 px along A·d here (the mean of i²/h² on the 31 × 31 square is 80/225, times
// 1 px of i² and j² curvature), of which its 2 × 2 part takes up a little (measured 0.32 px off). With the curvature terms and a weak prior (σ 2 px against a field of 0.5 px),
// the centre is back within 0.01 px of the truth (the interpolation floor of this image is
// 0.005 px; measured 0.0005 px) and the field within 0.02 px. A tight prior (σ 1e-6 px) leaves the affine result to within the stage's
// tolerance.
TEST(Refine, CurvatureAlongOneDirectionRecoversTheCentre) {
  const GreyWindow img = sampled(analytic, 0, 0, 140, 140);
  const Vec2d q(70.3, 68.6);
  Eigen::Matrix2d A;
  A << 0.9, 0.1, -0.05, 1.05;
  const Vec2d d = Vec2d(0.6, 0.8);
  const Eigen::Vector3d field(0.5, 0.0, 0.5);  // px at the template's edge: i², ij, j²
  const int half = 15;
  Template t;
  t.half = half;
  for (int j = -half; j <= half; ++j)
    for (int i = -half; i <= half; ++i) {
      const double b = (field[0] * i * i + field[1] * i * j + field[2] * j * j) / (half * half);
      const Vec2d p = q + A * (Vec2d(i, j) + b * d);
      t.v.push_back(analytic(p.x(), p.y()));
      t.valid.push_back(1);
    }
  RefineOptions o;
  o.photometric = true;
  o.tolerance_px = 1e-4;
  const Refinement affine = refine(t, img, q + Vec2d(0.7, -0.5), Eigen::Matrix2d::Identity(), o);
  ASSERT_TRUE(affine.ok) << affine.reason;
  const Vec2d bias = q + A * d * (80.0 / 225.0) * (field[0] + field[2]);
  std::printf("[ curvature ] affine %.3f px from the centre (%.3f from the field's mean)\n", (affine.pixel - q).norm(),
              (affine.pixel - bias).norm());
  EXPECT_GT((affine.pixel - q).norm(), 0.25);
  o.curvature_direction = d;
  o.curvature_sigma_px = 2;
  const Refinement curved = refine(t, img, q + Vec2d(0.7, -0.5), Eigen::Matrix2d::Identity(), o);
  ASSERT_TRUE(curved.ok) << curved.reason;
  std::printf("[ curvature ] curved %.4f px from the centre, field (%.3f, %.3f, %.3f)\n", (curved.pixel - q).norm(),
              curved.curvature[0], curved.curvature[1], curved.curvature[2]);
  EXPECT_LT((curved.pixel - q).norm(), 0.01);
  EXPECT_LT((curved.curvature - field).cwiseAbs().maxCoeff(), 0.02);
  EXPECT_LT((curved.warp - A).norm(), 5e-3);
  EXPECT_GT(curved.ncc, affine.ncc);
  o.curvature_sigma_px = 1e-6;
  const Refinement tight = refine(t, img, q + Vec2d(0.7, -0.5), Eigen::Matrix2d::Identity(), o);
  ASSERT_TRUE(tight.ok) << tight.reason;
  EXPECT_LT((tight.pixel - affine.pixel).norm(), 1e-3);
  EXPECT_LT(tight.curvature.norm(), 1e-6);
}

// The pyramid's blur against the direct one on white noise (the worst case for aliasing: all
// frequencies at full strength), over the whole requested box, its edges included (where the
// crop's margins must keep the replicated borders out). Within 5 % of the blurred signal's spread:
// what the halvings fold back, through a 5-tap kernel that passes almost nothing near the old
// Nyquist frequency (measured 2.2 % at σ 4 and 10, the same with 20 px more margin). σ 4: one plain halving; σ 10 (about a Hazcam
// pixel's blur seen from the Navcam): two.
TEST(BlurredCropScaled, MatchesTheDirectBlur) {
  GreyWindow g;
  g.x0 = 10;
  g.y0 = 20;
  g.width = g.height = 400;
  uint64_t x = 12345;
  for (int k = 0; k < g.width * g.height; ++k) {
    x = x * 6364136223846793005ULL + 1442695040888963407ULL;
    g.v.push_back(static_cast<float>((x >> 40) % 256));
  }
  // σ 3: one halving after a pre-blur. The source is read, never written.
  const std::vector<float> source = g.v;
  for (const auto& [sigma, factor] : {std::pair{3.0, 2.0}, std::pair{4.0, 2.0}, std::pair{10.0, 4.0}}) {
    const ScaledWindow s = blurred_crop_scaled(g, 160, 170, 250, 260, sigma);
    ASSERT_FALSE(s.window.empty());
    EXPECT_EQ(s.factor, factor);
    const GreyWindow d = blurred_crop(g, 160, 170, 250, 260, sigma);
    double worst = 0, sum = 0, sum2 = 0;
    for (const float v : d.v) {
      sum += v;
      sum2 += static_cast<double>(v) * v;
    }
    const double sd = std::sqrt(sum2 / d.v.size() - (sum / d.v.size()) * (sum / d.v.size()));
    for (double yy = 170; yy <= 260; yy += 4.5)
      for (double xx = 160; xx <= 250; xx += 4.5) {
        double a, b;
        const Vec2d w = s.to_window({xx, yy});
        ASSERT_TRUE(sample_bicubic(s.window, w.x(), w.y(), a));
        ASSERT_TRUE(sample_bicubic(d, xx, yy, b));
        worst = std::max(worst, std::abs(a - b));
      }
    std::printf("[ match ] pyramid vs direct blur, sigma %.0f: max difference %.3f DN, %.1f %% of the blurred std\n",
                sigma, worst, 100 * worst / sd);
    EXPECT_LT(worst, 0.05 * sd);
  }
  EXPECT_TRUE(g.v == source);
}

}  // namespace
}  // namespace mastsim::match
