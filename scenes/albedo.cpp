#include "scenes/albedo.hpp"

#include <cstdio>
#include <stdexcept>

#include "core/random.hpp"

namespace mastsim::scenes {
namespace {

constexpr double kPi = 3.141592653589793;
constexpr double kOctaveRatio = 4.0;  // cell of an octave over that of the next finer one
constexpr double kCellPerDiameter = 1.5;  // a pebble class's cell over its largest diameter
constexpr double kMaxRadius = 0.5 / kCellPerDiameter;  // in cells
// E[r²] of a pebble in cells: r = R (0.25 + 0.75 U), E[(0.25 + 0.75 U)²] = 0.4375.
constexpr double kMeanR2 = 0.4375 * kMaxRadius * kMaxRadius;
// E[r³] in cells: E[(0.25 + 0.75 U)³] = (1 - 0.25⁴) / 3.
constexpr double kMeanR3 = (1.0 - 0.25 * 0.25 * 0.25 * 0.25) / 3.0 * kMaxRadius * kMaxRadius * kMaxRadius;
// The fraction of a surface that one class covers when every cell holds a pebble: the disc's area
// in 2-D; in 3-D the balls' volume fraction (a plane through a field of balls cuts sections whose
// area fraction is the volume fraction). 0.153 and 0.051 (an ellipse has the area of the disc of
// its radius: its axes are that radius times sqrt(e) and 1 / sqrt(e)).
double full_class_cover(int dims) { return dims == 2 ? kPi * kMeanR2 : 4.0 / 3.0 * kPi * kMeanR3; }
// E[(0.4 + 0.6 U)] of the offset's size, in units of pebble_contrast.
constexpr double kMeanSize = 0.7;
constexpr int kMaxOctaves = AlbedoCache::kMaxOctaves;

int octave_count(const AlbedoSpec& s) {
  int n = 1;
  while (n < kMaxOctaves + 1 && s.largest_m / std::pow(kOctaveRatio, n) >= s.finest_m * (1 - 1e-12)) ++n;
  return n;
}

// Whether octave o holds a pebble class.
bool pebble_octave(const AlbedoSpec& s, int o) {
  const double d = s.largest_m / std::pow(kOctaveRatio, o) / kCellPerDiameter;
  return s.pebble_cover > 0 && d >= s.pebble_min_m * (1 - 1e-9) && d <= s.pebble_max_m * (1 + 1e-9);
}

int pebble_class_count(const AlbedoSpec& s) {
  int n = 0;
  for (int o = 0; o < std::min(octave_count(s), kMaxOctaves); ++o) n += pebble_octave(s, o);
  return n;
}

// The cover of one class such that `classes` independent ones cover `cover` together.
double class_cover(double cover, int classes) { return 1.0 - std::pow(1.0 - cover, 1.0 / classes); }

// Unit value noise on the integer lattice (no cache).
double value_noise(uint32_t key, int dims, double u, double v, double w) {
  using namespace albedo_detail;
  const int32_t i = ifloor(u), j = ifloor(v), k = dims == 2 ? 0 : ifloor(w);
  double c[8];
  for (int q = 0; q < (dims == 2 ? 4 : 8); ++q) c[q] = lattice_value(hash(key, i + (q & 1), j + (q >> 1 & 1), k + (q >> 2)));
  const double dx = u - i, dy = v - j, dz = w - k;
  const double sx = dx * dx * (3 - 2 * dx), sy = dy * dy * (3 - 2 * dy), sz = dz * dz * (3 - 2 * dz);
  const double a0 = lerp(lerp(c[0], c[1], sx), lerp(c[2], c[3], sx), sy);
  if (dims == 2) return a0;
  return lerp(a0, lerp(lerp(c[4], c[5], sx), lerp(c[6], c[7], sx), sy), sz);
}

}  // namespace

AlbedoSpec AlbedoSpec::terrain(uint64_t seed) {
  AlbedoSpec s;
  s.seed = seed;
  return s;
}

AlbedoSpec AlbedoSpec::rock(uint64_t seed) {
  AlbedoSpec s;
  s.seed = seed;
  s.mean = 0.22;
  s.noise_std = 0.035;
  s.largest_m = 0.3;
  s.finest_m = 0.001;
  s.pebble_cover = 0.08;
  s.pebble_min_m = 0.002;   // grains of up to 12.5 and 3.1 mm
  s.pebble_max_m = 0.02;
  s.pebble_contrast = 0.10;
  s.pebble_bright_fraction = 0.5;
  s.dust = 0.06;
  return s;
}

void check_albedo_spec(const AlbedoSpec& s, int dims) {
  auto bad = [](const char* field, const std::string& rule) {
    throw std::invalid_argument(std::string("AlbedoSpec.") + field + " must be " + rule);
  };
  if (!(s.mean >= 0 && s.mean <= 1)) bad("mean", "in [0, 1]");
  if (!(s.min >= 0 && s.min <= 1)) bad("min", "in [0, 1]");
  if (!(s.max >= s.min && s.max <= 1)) bad("max", "in [min, 1]");
  if (!(s.noise_std >= 0 && s.noise_std <= 0.5)) bad("noise_std", "in [0, 0.5]");
  if (!(s.octave_gain > 0 && s.octave_gain <= 2)) bad("octave_gain", "in (0, 2]");
  if (!(s.largest_m > 0 && s.largest_m <= 1e4)) bad("largest_m", "in (0, 10000]");
  if (!(s.finest_m > 0 && s.finest_m <= s.largest_m)) bad("finest_m", "in (0, largest_m]");
  if (octave_count(s) > kMaxOctaves) bad("finest_m", "at least largest_m / 4^20 (at most 21 octaves)");
  if (!(s.pebble_cover >= 0 && s.pebble_cover <= 0.9)) bad("pebble_cover", "in [0, 0.9]");
  if (!(s.pebble_min_m > 0 && s.pebble_min_m <= 1e3)) bad("pebble_min_m", "in (0, 1000]");
  if (!(s.pebble_max_m >= s.pebble_min_m && s.pebble_max_m <= 1e3)) bad("pebble_max_m", "in [pebble_min_m, 1000]");
  if (dims != 2 && dims != 3) throw std::invalid_argument("ProceduralAlbedo: dims must be 2 or 3");
  const int classes = pebble_class_count(s);
  if (s.pebble_cover > 0 && classes == 0) {
    bad("pebble_min_m", "at most, and pebble_max_m at least, the diameter of one pebble class (largest_m / 4^o / 1.3 "
                        "for an octave o: " + std::to_string(s.largest_m / kCellPerDiameter) + " m / 4^o, 2/3 of its cell)");
  }
  if (s.pebble_cover > 0 && class_cover(s.pebble_cover, classes) > full_class_cover(dims)) {
    char limit[32];
    std::snprintf(limit, sizeof limit, "%.3f", 1.0 - std::pow(1.0 - full_class_cover(dims), classes));
    bad("pebble_cover", std::string("at most ") + limit + " with " + std::to_string(classes) +
                            " pebble classes (a wider range of pebble diameters has more classes)");
  }
  if (!(s.pebble_contrast >= 0 && s.pebble_contrast <= 1)) bad("pebble_contrast", "in [0, 1]");
  if (!(s.pebble_bright_fraction >= 0 && s.pebble_bright_fraction <= 1)) bad("pebble_bright_fraction", "in [0, 1]");
  if (!(s.dust >= 0 && s.dust <= 1)) bad("dust", "in [0, 1]");
}

double ProceduralAlbedo::unit_noise_rms(int dims) {
  // 2^18 points on a regular grid of 1/8 (2-D) or 1/4 (3-D) of a cell, offset off the lattice,
  // over 64 × 64 or 16 × 16 × 16 cells: the rms to about 0.3 % (cells are nearly independent).
  auto measure = [](int d) {
    const uint32_t key = 0x9e3779b9U;
    double s2 = 0;
    long n = 0;
    for (int i = 0; i < (d == 2 ? 512 : 64); ++i) {
      for (int j = 0; j < (d == 2 ? 512 : 64); ++j) {
        for (int k = 0; k < (d == 2 ? 1 : 64); ++k) {
          const double step = d == 2 ? 8.0 : 4.0;
          const double v = value_noise(key, d, (i + 0.37) / step, (j + 0.61) / step, (k + 0.23) / step);
          s2 += v * v;
          ++n;
        }
      }
    }
    return std::sqrt(s2 / static_cast<double>(n));
  };
  static const double rms2 = measure(2), rms3 = measure(3);
  return dims == 2 ? rms2 : rms3;
}

size_t ProceduralAlbedo::pebble_classes() const {
  size_t n = 0;
  for (const Layer& l : layers_) n += l.pebbles;
  return n;
}

ProceduralAlbedo::ProceduralAlbedo(const AlbedoSpec& spec, int dims) : spec_(spec), dims_(dims) {
  check_albedo_spec(spec, dims);
  const CounterRng rng(stream_key(spec.seed, static_cast<uint64_t>(dims), "albedo"));
  // A layer's lattice frame: a random rotation (about z in 2-D; uniform over rotations in 3-D,
  // from a random unit quaternion), scaled by 1 / cell, and an offset of up to 1000 cells.
  auto layer = [&](uint64_t id, double cell) {
    Layer l{};
    l.cell = cell;
    l.inv_cell = 1.0 / cell;
    double r[3][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
    if (dims == 2) {
      const double t = 2 * kPi * rng.uniform(id, 0);
      r[0][0] = std::cos(t), r[0][1] = -std::sin(t);
      r[1][0] = std::sin(t), r[1][1] = std::cos(t);
    } else {
      const double u1 = rng.uniform(id, 0), u2 = rng.uniform(id, 1), u3 = rng.uniform(id, 2);
      const double a = std::sqrt(1 - u1), b = std::sqrt(u1);
      const double w = a * std::sin(2 * kPi * u2), x = a * std::cos(2 * kPi * u2);
      const double y = b * std::sin(2 * kPi * u3), z = b * std::cos(2 * kPi * u3);
      const double m[3][3] = {{1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)},
                              {2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)},
                              {2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)}};
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) r[i][j] = m[i][j];
    }
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) l.r[i][j] = r[i][j] / cell;
      l.off[i] = 1000.0 * rng.uniform(id, 3 + static_cast<uint64_t>(i));
    }
    l.key = static_cast<uint32_t>(rng.bits(id, 7));
    return l;
  };

  const int n_oct = octave_count(spec);
  double sum2 = 0;
  for (int o = 0; o < n_oct; ++o) sum2 += std::pow(spec.octave_gain, 2.0 * o);
  const double scale = sum2 > 0 ? spec.noise_std / (std::sqrt(sum2) * unit_noise_rms(dims)) : 0.0;
  const int classes = pebble_class_count(spec);
  const double cover = classes > 0 ? class_cover(spec.pebble_cover, classes) : 0.0;
  const double p = cover / full_class_cover(dims);  // probability that a cell holds a pebble (<= 1, checked)
  const double mean_offset = spec.pebble_contrast * kMeanSize * (2.0 * spec.pebble_bright_fraction - 1.0);
  for (int o = 0; o < n_oct; ++o) {
    Layer l = layer(static_cast<uint64_t>(o), spec.largest_m / std::pow(kOctaveRatio, o));
    l.amp = scale * std::pow(spec.octave_gain, o);
    l.pebbles = pebble_octave(spec, o);
    l.diameter = l.cell / kCellPerDiameter;
    l.max_radius = kMaxRadius;
    if (l.pebbles) {
      l.occupied = static_cast<uint32_t>(std::lround(std::min(p, 1.0) * 65536.0));
      l.mean = static_cast<double>(l.occupied) / 65536.0 * full_class_cover(dims) * mean_offset;
    }
    layers_.push_back(l);
  }
  double tail = 0;
  for (size_t o = layers_.size(); o-- > 0;) tail = layers_[o].tail = tail + layers_[o].mean;
}

}  // namespace mastsim::scenes
