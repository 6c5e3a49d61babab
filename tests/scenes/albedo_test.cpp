// The procedural albedo of terrain and rocks (scenes/albedo.hpp) against independent computations:
// its statistics (noise rms, pebble cover, mean, range) over many points, the footprint filter
// keeping the mean, and determinism (the cache is a pure speed-up, the same seed the same bits).
#include "scenes/albedo.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/random.hpp"

namespace mastsim::scenes {
namespace {

// N uniform points over a square of `side` metres (and, in 3-D, a cube).
struct Points {
  std::vector<double> x, y, z;
};
Points points(int n, double side, uint64_t seed) {
  const CounterRng rng(stream_key(seed, 0, "test.albedo.points"));
  Points p;
  for (int k = 0; k < n; ++k) {
    p.x.push_back(side * (rng.uniform(k, 0) - 0.5));
    p.y.push_back(side * (rng.uniform(k, 1) - 0.5));
    p.z.push_back(side * (rng.uniform(k, 2) - 0.5));
  }
  return p;
}

AlbedoSpec noise_only(int dims) {
  AlbedoSpec s = dims == 2 ? AlbedoSpec::terrain(11) : AlbedoSpec::rock(11);
  s.pebble_cover = 0;
  s.dust = 0;
  s.min = 0, s.max = 1;  // no clamping: the noise itself
  return s;
}

// The rms of the noise over all octaves is noise_std. Each octave's rms comes from
// unit_noise_rms (measured inside the model on one lattice); here it is estimated again from
// 40000 random points of another seed over 200 m (2-D) or 20 m (3-D). The coarsest octave (2 m or
// 0.3 m cells) then spans 10^4 or more independent cells, so the estimate of the total variance
// scatters by about 2 % (1 % in rms), and the octaves of the two seeds differ only in their
// lattice hashes: a 5 % tolerance on the rms is several standard errors.
TEST(ProceduralAlbedo, NoiseRmsIsNoiseStd) {
  for (const int dims : {2, 3}) {
    const AlbedoSpec spec = noise_only(dims);
    const ProceduralAlbedo a(spec, dims);
    const Points p = points(40000, dims == 2 ? 200.0 : 20.0, 3);
    double s1 = 0, s2 = 0;
    for (size_t k = 0; k < p.x.size(); ++k) {
      const double d = a.at(p.x[k], p.y[k], p.z[k]) - spec.mean;
      s1 += d;
      s2 += d * d;
    }
    const double n = static_cast<double>(p.x.size());
    const double rms = std::sqrt(s2 / n - (s1 / n) * (s1 / n));
    EXPECT_NEAR(rms / spec.noise_std, 1.0, 0.05) << dims << "-D";
    EXPECT_NEAR(s1 / n, 0.0, 0.1 * spec.noise_std) << dims << "-D";  // gradient noise has mean 0
  }
}

// Pebbles alone: the fraction of points inside a pebble (albedo != mean) is pebble_cover. The
// model derives each class's cell occupancy from the classes' combined cover assuming they fall
// independently (1 - (1 - cover)^(1/classes) each); its pebbles' radii and positions come from 12-bit
// hash fields and the occupancy from a 16-bit threshold, which move the cover by < 0.1 %. With
// 40000 points the binomial standard error is 0.23 % (cover 0.3), so a tolerance of 0.015 absolute
// is 6 standard errors.
TEST(ProceduralAlbedo, PebblesCoverTheirFraction) {
  for (const int dims : {2, 3}) {
    AlbedoSpec spec = dims == 2 ? AlbedoSpec::terrain(5) : AlbedoSpec::rock(5);
    spec.noise_std = 0;
    spec.dust = 0;
    spec.min = 0, spec.max = 1;
    const ProceduralAlbedo a(spec, dims);
    ASSERT_GT(a.pebble_classes(), 1u);
    const Points p = points(40000, dims == 2 ? 50.0 : 5.0, 4);
    int inside = 0, brighter = 0;
    for (size_t k = 0; k < p.x.size(); ++k) {
      const double v = a.at(p.x[k], p.y[k], p.z[k]);
      inside += v != spec.mean;
      brighter += v > spec.mean;
    }
    const double n = static_cast<double>(p.x.size());
    EXPECT_NEAR(inside / n, spec.pebble_cover, 0.015) << dims << "-D";
    // Overlapping classes add offsets, so sign counts are a little blurred; the bright share is
    // pebble_bright_fraction within a few per cent (binomial error 0.4 % on ~12000 points).
    EXPECT_NEAR(brighter / static_cast<double>(inside), spec.pebble_bright_fraction, 0.03) << dims << "-D";
  }
}

// The default terrain: the albedo stays in the documented range, its mean is the soil mean plus
// the pebbles' expected offset (cover × E[offset] = 0.3 × 0.7 × 0.12 × (2 · 0.4 - 1) = -0.005),
// and its contrast is that of both parts: sqrt(noise_std² + pebble variance) before clamping,
// where a pebble's offset has E[o²] = contrast² · E[(0.4 + 0.6 U)²] = 0.52 contrast², so
// 0.3 · 0.52 · 0.12² = 0.0022 and the total rms sqrt(0.035² + 0.0022) = 0.058. Clamping to
// [0.12, 0.40] trims the tails a little: 0.045 .. 0.060 is that figure with room for the trim.
TEST(ProceduralAlbedo, DefaultTerrainIsInRangeWithItsMeanAndContrast) {
  const AlbedoSpec spec = AlbedoSpec::terrain(7);
  const ProceduralAlbedo a(spec, 2);
  const Points p = points(40000, 100.0, 6);
  double s1 = 0, s2 = 0;
  for (size_t k = 0; k < p.x.size(); ++k) {
    const double v = a.at(p.x[k], p.y[k], 0);
    ASSERT_GE(v, spec.min);
    ASSERT_LE(v, spec.max);
    s1 += v;
    s2 += v * v;
  }
  const double n = static_cast<double>(p.x.size());
  const double mean = s1 / n, rms = std::sqrt(s2 / n - mean * mean);
  const double expected_mean = spec.mean + spec.pebble_cover * 0.7 * spec.pebble_contrast * (2 * spec.pebble_bright_fraction - 1);
  // 0.004: the clamp's pull on the mean (the low tail is cut more) plus the sampling error
  // (rms / sqrt(n) = 0.0003).
  EXPECT_NEAR(mean, expected_mean, 0.004);
  EXPECT_GT(rms, 0.045);
  EXPECT_LT(rms, 0.060);
}

// The footprint filter replaces what a pixel cannot resolve by its mean: the mean albedo over a
// region is the same at every footprint, while the point-to-point contrast falls as the footprint
// grows. Tolerance 0.003: the sampling error of each mean (rms / sqrt(20000) = 0.0004) and the
// clamp acting on the unfiltered tails, which filtering removes.
TEST(ProceduralAlbedo, FootprintKeepsTheMeanAndLowersTheContrast) {
  const ProceduralAlbedo a(AlbedoSpec::terrain(9), 2);
  const Points p = points(20000, 60.0, 7);
  double last_rms = 1;
  double mean0 = 0;
  for (const double fp : {0.0, 0.002, 0.008, 0.03, 0.1}) {
    double s1 = 0, s2 = 0;
    for (size_t k = 0; k < p.x.size(); ++k) {
      const double v = a.at(p.x[k], p.y[k], 0, fp);
      s1 += v;
      s2 += v * v;
    }
    const double n = static_cast<double>(p.x.size());
    const double mean = s1 / n, rms = std::sqrt(s2 / n - mean * mean);
    if (fp == 0) mean0 = mean;
    EXPECT_NEAR(mean, mean0, 0.003) << fp;
    EXPECT_LT(rms, last_rms) << fp;
    last_rms = rms;
  }
}

// Dust brightens faces turned up by dust · cos², and only them.
TEST(ProceduralAlbedo, DustBrightensFacesTurnedUp) {
  AlbedoSpec spec = AlbedoSpec::rock(2);
  spec.min = 0, spec.max = 1;
  const ProceduralAlbedo a(spec, 3);
  for (const double x : {0.01, 0.07, 0.2}) {
    const double side = a.at(x, 0.03, -0.1, 0, 0), top = a.at(x, 0.03, -0.1, 0, 1), half = a.at(x, 0.03, -0.1, 0, 0.5);
    EXPECT_NEAR(top - side, spec.dust, 1e-15);
    EXPECT_NEAR(half - side, 0.25 * spec.dust, 1e-15);
    EXPECT_EQ(a.at(x, 0.03, -0.1, 0, -0.7), side);
  }
}

// A pure function of (spec, point): the same seed gives the same bits with or without the cache
// of lattice cells, in any order of evaluation; another seed gives another texture.
TEST(ProceduralAlbedo, DeterministicCacheIsAPureSpeedUpAndSeedsDiffer) {
  for (const int dims : {2, 3}) {
    const AlbedoSpec spec = dims == 2 ? AlbedoSpec::terrain(3) : AlbedoSpec::rock(3);
    const ProceduralAlbedo a(spec, dims), b(spec, dims);
    AlbedoSpec other = spec;
    other.seed = 4;
    const ProceduralAlbedo c(other, dims);
    AlbedoCache cache;
    int differ = 0;
    // A path of close points (cache hits) then back in reverse (other hits).
    std::vector<double> fwd, rev;
    for (int k = 0; k < 3000; ++k) {
      const double x = 0.3 + 0.0007 * k, y = -1.2 + 0.0003 * k, z = 0.05 - 0.0002 * k, fp = 0.0005 * (k % 7);
      const double v = a.at(x, y, z, fp, 0.3, cache);
      const double w = b.at(x, y, z, fp, 0.3);
      ASSERT_EQ(std::memcmp(&v, &w, sizeof v), 0) << k;
      fwd.push_back(v);
      differ += c.at(x, y, z, fp, 0.3) != v;
    }
    for (int k = 2999; k >= 0; --k) {
      const double x = 0.3 + 0.0007 * k, y = -1.2 + 0.0003 * k, z = 0.05 - 0.0002 * k, fp = 0.0005 * (k % 7);
      const double v = a.at(x, y, z, fp, 0.3, cache);
      ASSERT_EQ(std::memcmp(&v, &fwd[static_cast<size_t>(k)], sizeof v), 0) << k;
    }
    EXPECT_GT(differ, 2900) << dims;
  }
}

TEST(ProceduralAlbedo, BadSpecsNameTheField) {
  struct Case {
    const char* field;
    void (*breaker)(AlbedoSpec&);
  };
  const Case cases[] = {
      {"mean", [](AlbedoSpec& s) { s.mean = 1.5; }},
      {"max", [](AlbedoSpec& s) { s.max = 0.1; }},
      {"noise_std", [](AlbedoSpec& s) { s.noise_std = NAN; }},
      {"octave_gain", [](AlbedoSpec& s) { s.octave_gain = 0; }},
      {"finest_m", [](AlbedoSpec& s) { s.finest_m = 5; }},
      {"finest_m", [](AlbedoSpec& s) { s.finest_m = 1e-14; }},  // more than 21 octaves
      {"pebble_max_m", [](AlbedoSpec& s) { s.pebble_max_m = 0.0005; }},
      // One class (24 mm) covers 29 % at most; no octave's cell / 1.3 lies in 30-50 mm.
      {"pebble_cover", [](AlbedoSpec& s) { s.pebble_cover = 0.5, s.pebble_min_m = 0.02, s.pebble_max_m = 0.03; }},
      {"pebble_min_m", [](AlbedoSpec& s) { s.pebble_min_m = 0.03, s.pebble_max_m = 0.05; }},
      {"pebble_contrast", [](AlbedoSpec& s) { s.pebble_contrast = -0.1; }},
      {"dust", [](AlbedoSpec& s) { s.dust = 2; }},
  };
  for (const Case& c : cases) {
    AlbedoSpec s = AlbedoSpec::terrain(1);
    c.breaker(s);
    try {
      ProceduralAlbedo a(s, 2);
      ADD_FAILURE() << c.field << ": no error";
    } catch (const std::invalid_argument& e) {
      EXPECT_EQ(std::string(e.what()).rfind(std::string("AlbedoSpec.") + c.field + " ", 0), 0u) << e.what();
    }
  }
  EXPECT_THROW(ProceduralAlbedo(AlbedoSpec::terrain(1), 4), std::invalid_argument);
}

}  // namespace
}  // namespace mastsim::scenes
