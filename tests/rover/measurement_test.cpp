// Joint encoders, the total station and CAD prism errors: exact quantisation, noise statistics
// over 100k draws with stated tolerances, and counter-based determinism.
//
// Statistical tolerances (n draws of N(0, σ²), all 4 sigma of the estimator, so a correct
// implementation fails with probability ~6e-5 per check; the streams are fixed, so the tests are
// deterministic anyway):
//   sample mean:            |mean| < 4 σ / √n
//   sample std:             |s − σ| < 4 σ / √(2(n−1))
//   sample correlation:     |ρ| < 4 / √n
//   mean squared 3-D error: |m − 3σ²| < 4 σ² √(6/n)   (|e|²/σ² is χ²(3): mean 3, variance 6)
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "core/random.hpp"
#include "rover/measurement.hpp"
#include "rover/rig.hpp"

namespace mastsim::rover {
namespace {

using geometry::rot_x;
using geometry::rot_y;
using geometry::rot_z;

constexpr int kN = 100000;

struct Moments {
  double mean = 0, std = 0;
};

Moments moments(const std::vector<double>& x) {
  double s = 0;
  for (const double v : x) s += v;
  Moments m;
  m.mean = s / static_cast<double>(x.size());
  double ss = 0;
  for (const double v : x) ss += (v - m.mean) * (v - m.mean);
  m.std = std::sqrt(ss / static_cast<double>(x.size() - 1));
  return m;
}

double correlation(const std::vector<double>& x, const std::vector<double>& y) {
  const Moments mx = moments(x), my = moments(y);
  double sxy = 0;
  for (size_t i = 0; i < x.size(); ++i) sxy += (x[i] - mx.mean) * (y[i] - my.mean);
  return sxy / static_cast<double>(x.size() - 1) / (mx.std * my.std);
}

double mean_tol(double sigma, size_t n) { return 4 * sigma / std::sqrt(static_cast<double>(n)); }
double std_tol(double sigma, size_t n) { return 4 * sigma / std::sqrt(2.0 * static_cast<double>(n - 1)); }

// ---- JointModel ----

TEST(JointModel, QuantisationIsExact) {
  const CounterRng rng(stream_key(3, 0, "joint_truth"));
  for (const double step : {1e-3, 2 * 3.141592653589793 / 16384, 0.0173}) {
    const JointModel j{-3.0, 3.0, step, 0};
    double worst = 0;
    for (uint64_t i = 0; i < kN; ++i) {
      const double truth = -3.0 + 6.0 * rng.uniform(i);
      const double r = j.read(truth, rng.normal(i, 1));  // noise_rad = 0: the draw must not matter
      const double k = std::round(r / step);
      EXPECT_EQ(r, k * step) << "not a multiple of the step: " << r;
      EXPECT_LE(std::abs(r - truth), step / 2 * (1 + 1e-12)) << truth;
      worst = std::max(worst, std::abs(r - truth) / step);
      if (::testing::Test::HasFailure()) return;
    }
    EXPECT_GT(worst, 0.499);  // the whole half-step range is reached
  }
}

TEST(JointModel, RoundsHalfAwayFromZero) {
  const JointModel j{-3.0, 3.0, 0.25, 0};  // binary-exact steps and halves
  EXPECT_EQ(j.read(0.125, 0), 0.25);
  EXPECT_EQ(j.read(-0.125, 0), -0.25);
  EXPECT_EQ(j.read(0.375, 0), 0.5);
  EXPECT_EQ(j.read(-0.375, 0), -0.5);
  EXPECT_EQ(j.read(0.124, 0), 0.0);
  EXPECT_EQ(j.read(0.5, 0), 0.5);
  EXPECT_EQ(j.read(-1.0, 0), -1.0);
}

TEST(JointModel, ContinuousWithoutNoiseIsTheTruth) {
  const JointModel j{-3.0, 3.0, 0, 0};
  for (const double a : {-2.9, -0.3, 0.0, 1e-17, 0.7, 2.999}) EXPECT_EQ(j.read(a, 1.7), a);
}

TEST(JointModel, NoiseThenQuantise) {
  const JointModel j{-3.0, 3.0, 1e-3, 4e-3};
  const CounterRng rng(stream_key(5, 0, "joint_noise"));
  for (uint64_t i = 0; i < 1000; ++i) {
    const double truth = -3.0 + 6.0 * rng.uniform(i, 0), n = rng.normal(i, 1);
    EXPECT_EQ(j.read(truth, n), std::round((truth + 4e-3 * n) / 1e-3) * 1e-3);
  }
}

TEST(JointModel, NoiseStatistics) {
  const double sigma = 2e-3;
  const JointModel j{-3.0, 3.0, 0, sigma};
  const CounterRng rng(stream_key(9, 0, "joint_noise"));
  std::vector<double> err;
  err.reserve(kN);
  for (uint64_t i = 0; i < kN; ++i) {
    const double truth = -1.0 + 2.0 * rng.uniform(i, 0);
    err.push_back(j.read(truth, rng.normal(i, 1)) - truth);
  }
  const Moments m = moments(err);
  EXPECT_LT(std::abs(m.mean), mean_tol(sigma, err.size())) << m.mean;
  EXPECT_LT(std::abs(m.std - sigma), std_tol(sigma, err.size())) << m.std;
  std::printf("joint noise: n %d mean %.3g rad (tol %.3g) std %.6g rad vs %.6g (tol %.3g)\n", kN, m.mean,
              mean_tol(sigma, err.size()), m.std, sigma, std_tol(sigma, err.size()));

  // With an encoder step of σ/4 the reading stays unbiased and its variance is σ² + step²/12.
  const JointModel q{-3.0, 3.0, sigma / 4, sigma};
  std::vector<double> qerr;
  for (uint64_t i = 0; i < kN; ++i) {
    const double truth = -1.0 + 2.0 * rng.uniform(i, 0);
    qerr.push_back(q.read(truth, rng.normal(i, 1)) - truth);
  }
  const Moments mq = moments(qerr);
  const double sq = std::sqrt(sigma * sigma + sigma * sigma / 16 / 12);
  EXPECT_LT(std::abs(mq.mean), mean_tol(sq, qerr.size())) << mq.mean;
  EXPECT_LT(std::abs(mq.std - sq), std_tol(sq, qerr.size())) << mq.std;
}

TEST(JointModel, Limits) {
  const JointModel j{-1.4, 0.7, 0, 0};
  EXPECT_TRUE(j.within_limits(-1.4));
  EXPECT_TRUE(j.within_limits(0.7));
  EXPECT_TRUE(j.within_limits(0));
  EXPECT_FALSE(j.within_limits(std::nextafter(-1.4, -2.0)));
  EXPECT_FALSE(j.within_limits(std::nextafter(0.7, 1.0)));
  EXPECT_FALSE(j.within_limits(NAN));
  const PanTiltModel pt;
  EXPECT_EQ(pt.pan.min_rad, -3.0);
  EXPECT_EQ(pt.pan.max_rad, 3.0);
  EXPECT_EQ(pt.tilt.min_rad, -1.4);
  EXPECT_EQ(pt.tilt.max_rad, 0.7);
  EXPECT_TRUE(pt.tilt.within_limits(-0.5));  // negative tilt looks down: most of the range
  EXPECT_FALSE(pt.tilt.within_limits(1.0));
}

// ---- TotalStation ----

TotalStation station(double noise) {
  TotalStation ts;
  ts.site_from_station = {rot_z(0.7) * rot_y(0.05) * rot_x(-0.02), Vec3d(12.0, -5.0, -1.6)};
  ts.noise_m = noise;
  return ts;
}

Vec3d random_point(const CounterRng& rng, uint64_t i) {
  return {-10 + 20 * rng.uniform(i, 0), -10 + 20 * rng.uniform(i, 1), -3 + 4 * rng.uniform(i, 2)};
}

TEST(TotalStation, DefaultsToTwoMillimetres) { EXPECT_EQ(TotalStation{}.noise_m, 0.002); }

TEST(TotalStation, NoiselessIsExact) {
  const TotalStation ts = station(0);
  const CounterRng pts(stream_key(1, 0, "points")), noise(stream_key(1, 0, "ts"));
  for (uint64_t i = 0; i < 10000; ++i) {
    const Vec3d p = random_point(pts, i);
    EXPECT_EQ(ts.measure(p, noise, i), ts.to_station(p));
    EXPECT_LT((ts.site_from_station * ts.to_station(p) - p).norm(), 1e-12);
  }
}

TEST(TotalStation, NoiseIsZeroMeanIsotropicAndUncorrelated) {
  const double sigma = 0.002;
  const TotalStation ts = station(sigma);
  const CounterRng pts(stream_key(2, 0, "points")), noise(stream_key(2, 0, "ts"));
  std::array<std::vector<double>, 3> res;
  for (auto& r : res) r.reserve(kN);
  for (uint64_t i = 0; i < kN; ++i) {
    const Vec3d p = random_point(pts, i);
    const Vec3d e = ts.measure(p, noise, i) - ts.to_station(p);
    for (int a = 0; a < 3; ++a) res[static_cast<size_t>(a)].push_back(e[a]);
  }
  const double corr_tol = 4 / std::sqrt(static_cast<double>(kN));
  for (size_t a = 0; a < 3; ++a) {
    const Moments m = moments(res[a]);
    EXPECT_LT(std::abs(m.mean), mean_tol(sigma, kN)) << "axis " << a << " mean " << m.mean;
    EXPECT_LT(std::abs(m.std - sigma), std_tol(sigma, kN)) << "axis " << a << " std " << m.std;
    const double rho = correlation(res[a], res[(a + 1) % 3]);
    EXPECT_LT(std::abs(rho), corr_tol) << "axes " << a << "," << (a + 1) % 3;
    std::printf("total station axis %zu: mean %.3g m (tol %.3g) std %.6g m vs %.6g (tol %.3g) corr(%zu,%zu) %.3g (tol %.3g)\n",
                a, m.mean, mean_tol(sigma, kN), m.std, sigma, std_tol(sigma, kN), a, (a + 1) % 3, rho, corr_tol);
  }
}

TEST(TotalStation, NormalsComeFromTheCounter) {
  const TotalStation ts = station(0.002);
  const CounterRng rng(stream_key(4, 0, "ts"));
  const Vec3d p(3, 1, -0.5);
  for (const uint64_t c : {0u, 1u, 17u, 123456u}) {
    const Vec3d expect = ts.to_station(p) + 0.002 * Vec3d(rng.normal(c, 0), rng.normal(c, 1), rng.normal(c, 2));
    EXPECT_EQ(ts.measure(p, rng, c), expect);
  }
}

TEST(TotalStation, Deterministic) {
  const TotalStation ts = station(0.002);
  const CounterRng a(stream_key(4, 0, "ts")), a_again(stream_key(4, 0, "ts")), b(stream_key(4, 1, "ts"));
  const Vec3d p(3, 1, -0.5);
  EXPECT_EQ(ts.measure(p, a, 5), ts.measure(p, a, 5));
  EXPECT_EQ(ts.measure(p, a, 5), ts.measure(p, a_again, 5));
  EXPECT_NE(ts.measure(p, a, 5), ts.measure(p, a, 6));
  EXPECT_NE(ts.measure(p, a, 5), ts.measure(p, b, 5));
  // All three axes differ between counters (the draws are not shared).
  const Vec3d d = ts.measure(p, a, 5) - ts.measure(p, a, 6);
  for (int k = 0; k < 3; ++k) EXPECT_NE(d[k], 0.0);
}

// ---- cad_prisms ----

TEST(CadPrisms, ZeroErrorIsTheTruth) {
  const Rig rig = default_rig();
  const CounterRng rng(stream_key(1, 0, "cad"));
  EXPECT_EQ(cad_prisms(rig.prisms_in_rover, 0, rng), rig.prisms_in_rover);
  EXPECT_TRUE(cad_prisms({}, 0.01, rng).empty());
}

TEST(CadPrisms, RmsErrorIsSigmaRootThree) {
  const double sigma = 0.005;
  const Rig rig = default_rig();
  ASSERT_EQ(rig.prisms_in_rover.size(), 4u);
  // Many rigs' worth of the four prisms, each rig from its own stream.
  double sum_sq = 0;
  size_t n = 0;
  std::array<std::vector<double>, 3> axis;
  for (uint64_t item = 0; item < kN / 4; ++item) {
    const CounterRng rng(stream_key(6, item, "cad"));
    const std::vector<Vec3d> cad = cad_prisms(rig.prisms_in_rover, sigma, rng);
    ASSERT_EQ(cad.size(), 4u);
    for (size_t i = 0; i < 4; ++i) {
      const Vec3d e = cad[i] - rig.prisms_in_rover[i];
      if (item == 0) {  // the draws are at counters (i, 0..2)
        const Vec3d expect =
            rig.prisms_in_rover[i] + sigma * Vec3d(rng.normal(i, 0), rng.normal(i, 1), rng.normal(i, 2));
        EXPECT_EQ(cad[i], expect);
      }
      sum_sq += e.squaredNorm();
      ++n;
      for (int k = 0; k < 3; ++k) axis[static_cast<size_t>(k)].push_back(e[k]);
    }
  }
  const double ms = sum_sq / static_cast<double>(n);
  const double ms_tol = 4 * sigma * sigma * std::sqrt(6.0 / static_cast<double>(n));
  EXPECT_LT(std::abs(ms - 3 * sigma * sigma), ms_tol);
  const double rms = std::sqrt(ms);
  std::printf("cad prisms: n %zu rms %.6g m vs sigma*sqrt(3) %.6g m (mean-square tol %.3g m^2)\n", n, rms,
              sigma * std::sqrt(3.0), ms_tol);
  for (size_t k = 0; k < 3; ++k) {
    const Moments m = moments(axis[k]);
    EXPECT_LT(std::abs(m.mean), mean_tol(sigma, n)) << k;
    EXPECT_LT(std::abs(m.std - sigma), std_tol(sigma, n)) << k;
  }
  // Deterministic: the same stream gives the same prisms, another stream others.
  const CounterRng r1(stream_key(6, 0, "cad")), r2(stream_key(6, 1, "cad"));
  EXPECT_EQ(cad_prisms(rig.prisms_in_rover, sigma, r1), cad_prisms(rig.prisms_in_rover, sigma, r1));
  EXPECT_NE(cad_prisms(rig.prisms_in_rover, sigma, r1), cad_prisms(rig.prisms_in_rover, sigma, r2));
}

}  // namespace
}  // namespace mastsim::rover
