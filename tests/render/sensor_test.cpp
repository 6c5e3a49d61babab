#include "render/sensor.hpp"

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/random.hpp"

namespace mastsim::render {
namespace {

// Statistical tests use a 256 x 256 flat field (n = 65536 independent pixels) and a tolerance of
// 4 standard deviations of the estimator (two-sided false-alarm rate ~6e-5 per check; the draws
// are deterministic, so a pass is a pass forever).
constexpr int kN = 256;
constexpr double kPixels = kN * kN;

struct Moments {
  double mean = 0, var = 0;
};
Moments moments(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  const double m = s / static_cast<double>(v.size());
  double ss = 0;
  for (double x : v) ss += (x - m) * (x - m);
  return {m, ss / static_cast<double>(v.size() - 1)};
}

// A spec where one DN is exactly one electron: 16 bits, full well 65535 e-.
SensorSpec electron_spec() {
  SensorSpec s;
  s.bits = 16;
  s.full_well_e = 65535;
  s.read_noise_e = 0;
  return s;
}

std::vector<double> electrons(const SensorImage& img, const SensorSpec& s) {
  std::vector<double> e(img.dn.size());
  const double scale = s.full_well_e / ((1u << s.bits) - 1u);
  for (size_t i = 0; i < e.size(); ++i) e[i] = img.dn[i] * scale;
  return e;
}

std::vector<float> flat(double mean_e, const SensorSpec& s) {
  return std::vector<float>(kN * kN, static_cast<float>(mean_e / s.full_well_e));
}

TEST(Sensor, NoiseOffIsExactRounding) {
  const CounterRng rng(42);
  const int w = 97, h = 61;
  std::vector<float> irr(static_cast<size_t>(w) * h);
  for (size_t i = 0; i < irr.size(); ++i)
    irr[i] = static_cast<float>(-0.1 + 1.3 * rng.uniform(i));  // below 0 and above full well
  for (const int bits : {8, 12, 16}) {
    SensorSpec s;
    s.noise = false;
    s.bits = bits;
    s.exposure = 0.8;
    const SensorImage img = expose(irr, w, h, s, 1);
    ASSERT_EQ(img.width, w);
    ASSERT_EQ(img.height, h);
    ASSERT_EQ(img.bits, bits);
    const double max = (1u << bits) - 1u;
    for (size_t i = 0; i < irr.size(); ++i) {
      const double expect = std::round(std::clamp(double(irr[i]) * 0.8, 0.0, 1.0) * max);
      ASSERT_EQ(img.dn[i], static_cast<uint16_t>(expect)) << "bits " << bits << " pixel " << i;
    }
  }
  // Just below half a DN rounds down.
  SensorSpec s;
  s.noise = false;
  const SensorImage t = expose(std::vector<float>{0.49f / 255, 0.51f / 255}, 2, 1, s, 0);
  EXPECT_EQ(t.dn[0], 0);
  EXPECT_EQ(t.dn[1], 1);
}

TEST(Sensor, BitDepthRanges) {
  const int w = 64, h = 32;
  std::vector<float> ramp(static_cast<size_t>(w) * h);
  for (size_t i = 0; i < ramp.size(); ++i) ramp[i] = static_cast<float>(i) / (ramp.size() - 1);
  for (const int bits : {8, 12, 16}) {
    const uint16_t max = static_cast<uint16_t>((1u << bits) - 1u);
    for (const bool noise : {false, true}) {
      SensorSpec s;
      s.bits = bits;
      s.noise = noise;
      s.exposure = 1.5;  // the top third saturates
      const SensorImage img = expose(ramp, w, h, s, 3);
      EXPECT_EQ(*std::max_element(img.dn.begin(), img.dn.end()), max) << bits;
      EXPECT_EQ(img.dn.back(), max);
      for (const uint16_t v : img.dn) ASSERT_LE(v, max);
      // Black stays black without noise; with noise, read noise clips at 0.
      if (!noise) {
        EXPECT_EQ(img.dn.front(), 0);
      }
      const SensorImage dark = expose(std::vector<float>(100, 0.0f), 10, 10, s, 4);
      for (const uint16_t v : dark.dn) ASSERT_LE(v, noise ? max : 0);
      const SensorImage bright = expose(std::vector<float>(100, 10.0f), 10, 10, s, 4);
      for (const uint16_t v : bright.dn) ASSERT_EQ(v, max);
    }
  }
}

TEST(Sensor, ShotNoiseIsPoisson) {
  // Var = mean in electrons, read noise off, 1 DN = 1 e-. Means on both sides of the exact /
  // Gaussian switch at 30 e-. Tolerances (4 sigma):
  //   mean:     4 sqrt(lambda / n)
  //   variance: 4 sqrt((lambda + 2 lambda^2) / n)  (Var of the sample variance for Poisson), plus
  //             1/12 e-^2 of rounding in the Gaussian branch (continuous values rounded to DN).
  const SensorSpec s = electron_spec();
  for (const double lambda : {0.5, 3.0, 12.0, 29.5, 30.0, 100.0, 1000.0, 20000.0}) {
    const SensorImage img = expose(flat(lambda, s), kN, kN, s, stream_key(7, 1, "sensor"));
    const Moments m = moments(electrons(img, s));
    const double mean_tol = 4 * std::sqrt(lambda / kPixels);
    const double var_tol = 4 * std::sqrt((lambda + 2 * lambda * lambda) / kPixels);
    const double var_expect = lambda + (lambda >= 30 ? 1.0 / 12 : 0.0);
    EXPECT_NEAR(m.mean, lambda, mean_tol) << lambda;
    EXPECT_NEAR(m.var, var_expect, var_tol) << lambda;
    std::printf("  shot noise lambda %8.1f e-: mean %10.4f (tol %.4f)  var %10.4f (tol %.4f)\n",
                lambda, m.mean, mean_tol, m.var, var_tol);
  }
}

TEST(Sensor, ExactPoissonHistogram) {
  // Small means: Pearson chi-square of the histogram against the Poisson pmf, bins with an
  // expected count >= 5 and both tails pooled into one bin each. Threshold: the 1 - 1e-4 quantile
  // of chi-square(bins - 1) (Wilson-Hilferty). (Over 40 keys the mean statistic equals its
  // expectation within 3 %, so the draw is unbiased, not just lucky.)
  const SensorSpec s = electron_spec();
  for (const double lambda_in : {0.5, 4.0, 25.0, 29.9}) {
    const std::vector<float> field = flat(lambda_in, s);
    const double lambda = double(field[0]) * s.full_well_e;  // the mean actually used
    const SensorImage img = expose(field, kN, kN, s, stream_key(7, 3, "sensor"));
    std::vector<double> count(1000, 0);
    for (const uint16_t v : img.dn) count[std::min<size_t>(v, 999)] += 1;
    std::vector<double> pmf(1000);
    pmf[0] = std::exp(-lambda);
    for (size_t k = 1; k < pmf.size(); ++k) pmf[k] = pmf[k - 1] * lambda / k;
    double chi2 = 0, low_obs = 0, low_exp = 0, high_obs = 0, high_exp = 0;
    int bins = 0;
    bool seen_body = false;
    for (size_t k = 0; k < pmf.size(); ++k) {
      const double e = pmf[k] * kPixels;
      if (e >= 5) {
        chi2 += (count[k] - e) * (count[k] - e) / e;
        ++bins;
        seen_body = true;
      } else if (!seen_body) {
        low_obs += count[k];
        low_exp += e;
      } else {
        high_obs += count[k];
        high_exp += e;
      }
    }
    for (const auto& [o, e] : {std::pair{low_obs, low_exp}, std::pair{high_obs, high_exp}}) {
      if (e > 0) {
        chi2 += (o - e) * (o - e) / e;
        ++bins;
      }
    }
    const double dof = bins - 1;
    const double z = 3.719;  // one-sided 1e-4
    const double limit = dof * std::pow(1 - 2 / (9 * dof) + z * std::sqrt(2 / (9 * dof)), 3);
    EXPECT_LT(chi2, limit) << "lambda " << lambda;
    std::printf("  exact Poisson lambda %5.2f: chi2 %.1f with %d dof (limit %.1f)\n", lambda,
                chi2, bins - 1, limit);
  }
  EXPECT_EQ(poisson_inversion(0.0, 0.7), 0u);
  EXPECT_EQ(poisson_inversion(2.0, 0.0), 0u);
  EXPECT_EQ(poisson_inversion(2.0, std::exp(-2.0) * 0.999), 0u);
  EXPECT_EQ(poisson_inversion(2.0, std::exp(-2.0) * 1.001), 1u);
  EXPECT_LT(poisson_inversion(29.9, 1 - 0x1.0p-53), 200u);  // terminates in the far tail
}

TEST(Sensor, ReadNoiseStd) {
  // Read noise 1000 e- on a 10000 e- pedestal (10 sigma from both clips): total variance =
  // lambda + sigma_r^2 + 1/12. The sample variance of near-Gaussian data has sd
  // var sqrt(2/n) = 0.55 %; tolerance 4 sd = 2.2 % on the variance (1.1 % on sigma_r).
  SensorSpec s = electron_spec();
  s.read_noise_e = 1000;
  const double lambda = 10000;
  const SensorImage img = expose(flat(lambda, s), kN, kN, s, stream_key(7, 2, "sensor"));
  const std::vector<double> e = electrons(img, s);
  const Moments m = moments(e);
  const double var_expect = lambda + s.read_noise_e * s.read_noise_e + 1.0 / 12;
  const double var_tol = 4 * var_expect * std::sqrt(2 / kPixels);
  EXPECT_NEAR(m.mean, lambda, 4 * std::sqrt(var_expect / kPixels));
  EXPECT_NEAR(m.var, var_expect, var_tol);
  const double read_est = std::sqrt(m.var - lambda - 1.0 / 12);
  std::printf("  read noise 1000 e-: measured %.2f e- (total var %.0f, expected %.0f +- %.0f)\n",
              read_est, m.var, var_expect, var_tol);

  // Default read noise (8 e-) at a 5000 e- pedestal: var = 5000 + 64 (+1/12 rounding).
  SensorSpec d = electron_spec();
  d.read_noise_e = 8;
  const Moments md = moments(electrons(expose(flat(5000, d), kN, kN, d, 5), d));
  EXPECT_NEAR(md.var, 5064 + 1.0 / 12, 4 * 5064 * std::sqrt(2 / kPixels));
  std::printf("  read noise 8 e- on 5000 e-: total var %.1f (expected 5064.1 +- %.1f)\n", md.var,
              4 * 5064 * std::sqrt(2 / kPixels));

  // Neighbouring pixels are independent: |correlation| < 4 / sqrt(n).
  double sxy = 0;
  int pairs = 0;
  for (int y = 0; y < kN; ++y)
    for (int x = 0; x + 1 < kN; ++x, ++pairs)
      sxy += (e[y * kN + x] - m.mean) * (e[y * kN + x + 1] - m.mean);
  const double rho = sxy / pairs / m.var;
  EXPECT_LT(std::abs(rho), 4 / std::sqrt(double(pairs))) << rho;
}

TEST(Sensor, PsfPreservesInteriorFlux) {
  const int w = 80, h = 60;
  const CounterRng rng(5);
  for (const double sigma : {0.5, 1.3, 2.0, 4.0}) {
    const int margin = static_cast<int>(std::ceil(4 * sigma));
    std::vector<float> img(static_cast<size_t>(w) * h, 0.0f);
    double total = 0;
    for (int y = margin; y < h - margin; ++y)
      for (int x = margin; x < w - margin; ++x) {
        const float v = static_cast<float>(rng.uniform(y * w + x));
        img[y * w + x] = v;
        total += v;
      }
    const std::vector<double> b = gaussian_blur(img, w, h, sigma);
    double sum = 0;
    for (double v : b) sum += v;
    EXPECT_NEAR(sum, total, 1e-12 * total) << sigma;
  }
  // A constant image stays constant, edges included (clamped edges).
  const std::vector<double> c = gaussian_blur(std::vector<float>(31 * 17, 0.25f), 31, 17, 3.0);
  for (double v : c) ASSERT_NEAR(v, 0.25, 1e-15);
}

TEST(Sensor, PsfBlursPointToGaussian) {
  const int n = 101, c = 50;
  std::vector<float> img(n * n, 0.0f);
  img[c * n + c] = 1.0f;
  for (const double sigma : {0.8, 1.5, 3.0, 6.0}) {
    const std::vector<double> b = gaussian_blur(img, n, n, sigma);
    double s0 = 0, sx = 0, sy = 0, sxx = 0, syy = 0, sxy = 0;
    for (int y = 0; y < n; ++y)
      for (int x = 0; x < n; ++x) {
        const double v = b[y * n + x];
        const double dx = x - c, dy = y - c;
        s0 += v;
        sx += v * dx;
        sy += v * dy;
        sxx += v * dx * dx;
        syy += v * dy * dy;
        sxy += v * dx * dy;
      }
    EXPECT_NEAR(s0, 1.0, 1e-12);
    EXPECT_NEAR(sx, 0.0, 1e-12);
    EXPECT_NEAR(sy, 0.0, 1e-12);
    EXPECT_NEAR(sxx / s0, sigma * sigma, 0.01 * sigma * sigma) << sigma;
    EXPECT_NEAR(syy / s0, sigma * sigma, 0.01 * sigma * sigma) << sigma;
    EXPECT_NEAR(sxy / s0, 0.0, 1e-12);
    std::printf("  psf sigma %.1f: second moments x %.6f y %.6f (sigma^2 %.6f)\n", sigma,
                sxx / s0, syy / s0, sigma * sigma);
    // Profile ratios are those of the Gaussian.
    for (int k = 1; k <= 3; ++k) {
      EXPECT_NEAR(b[c * n + c + k] / b[c * n + c], std::exp(-k * k / (2 * sigma * sigma)), 1e-12);
      EXPECT_NEAR(b[(c + k) * n + c + k] / b[c * n + c], std::exp(-k * k / (sigma * sigma)),
                  1e-12);
    }
    // Nothing beyond the kernel radius.
    const int r = static_cast<int>(std::ceil(4 * sigma));
    EXPECT_EQ(b[c * n + c + r + 1], 0.0);
    EXPECT_GT(b[c * n + c + r], 0.0);
  }
  // expose() applies the same blur before quantising.
  SensorSpec s;
  s.noise = false;
  s.bits = 16;
  s.psf_sigma_px = 1.5;
  s.exposure = 5;
  const SensorImage e = expose(img, n, n, s, 0);
  const std::vector<double> b = gaussian_blur(img, n, n, 1.5);
  for (size_t i = 0; i < b.size(); ++i)
    ASSERT_EQ(e.dn[i], std::round(std::clamp(b[i] * 5, 0.0, 1.0) * 65535)) << i;
}

SensorImage busy_frame(int threads) {
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, threads);
  const int w = 333, h = 211;
  const CounterRng rng(77);
  std::vector<float> irr(static_cast<size_t>(w) * h);
  for (size_t i = 0; i < irr.size(); ++i) irr[i] = static_cast<float>(rng.uniform(i) * 1.1);
  for (size_t i = 0; i < irr.size(); i += 7) irr[i] = 0.0005f;  // the exact-Poisson branch
  SensorSpec s;
  s.psf_sigma_px = 1.2;
  s.bits = 12;
  return expose(irr, w, h, s, stream_key(1, 2, "sensor"));
}

TEST(Sensor, IdenticalForAnyThreadCount) {
  const SensorImage one = busy_frame(1);
  const SensorImage two = busy_frame(2);
  const SensorImage three = busy_frame(3);
  EXPECT_TRUE(one.dn == two.dn);
  EXPECT_TRUE(one.dn == three.dn);
}

TEST(Sensor, SameKeySameBytesDifferentKeyDiffers) {
  SensorSpec s;
  s.bits = 16;
  const std::vector<float> irr(128 * 128, 0.3f);
  const SensorImage a = expose(irr, 128, 128, s, stream_key(1, 5, "sensor"));
  const SensorImage b = expose(irr, 128, 128, s, stream_key(1, 5, "sensor"));
  const SensorImage c = expose(irr, 128, 128, s, stream_key(1, 6, "sensor"));
  EXPECT_TRUE(a.dn == b.dn);
  size_t differ = 0;
  for (size_t i = 0; i < a.dn.size(); ++i) differ += a.dn[i] != c.dn[i];
  // sigma ~ 78 e- ~ 255 DN at 16 bits: nearly every pixel differs.
  EXPECT_GT(differ, a.dn.size() * 9 / 10);
}

TEST(Sensor, InvalidSpecThrowsNamingTheField) {
  const std::vector<float> irr(4, 0.5f);
  auto expect_field = [&](const SensorSpec& s, const std::string& field) {
    try {
      expose(irr, 2, 2, s, 0);
      ADD_FAILURE() << "no exception for " << field;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
  };
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  for (const int bits : {0, 1, 10, 14, 32, -8}) {
    SensorSpec s;
    s.bits = bits;
    expect_field(s, "bits");
  }
  for (const double bad : {-1.0, nan, inf}) {
    SensorSpec s;
    s.exposure = bad;
    expect_field(s, "exposure");
    s = {};
    s.read_noise_e = bad;
    expect_field(s, "read_noise_e");
    s = {};
    s.psf_sigma_px = bad;
    expect_field(s, "psf_sigma_px");
    s = {};
    s.full_well_e = bad;
    expect_field(s, "full_well_e");
  }
  SensorSpec s;
  s.full_well_e = 0;
  expect_field(s, "full_well_e");
  EXPECT_NO_THROW(validate(SensorSpec{}));
  SensorSpec zero;
  zero.exposure = 0;
  zero.read_noise_e = 0;
  EXPECT_NO_THROW(validate(zero));

  // Bad images.
  EXPECT_THROW(expose(irr, 3, 2, SensorSpec{}, 0), std::invalid_argument);
  EXPECT_THROW(expose(irr, 0, 0, SensorSpec{}, 0), std::invalid_argument);
  std::vector<float> with_nan = irr;
  with_nan[3] = std::numeric_limits<float>::quiet_NaN();
  try {
    expose(with_nan, 2, 2, SensorSpec{}, 0);
    ADD_FAILURE();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("(1, 1)"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace mastsim::render
