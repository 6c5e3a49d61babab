#pragma once
// Procedural albedo of natural surfaces (terrain, rocks), evaluated at the surface point itself in
// the object's own frame: the terrain in its plane coordinates (x, y of the site frame), a rock in
// solid coordinates of its own frame. It is a pure function of (parameters, seed, point), so a
// surface point has the same albedo whichever camera sees it and from whatever range, and there is
// no fixed-resolution map: detail exists from `finest_m` (1 mm by default) up to `largest_m`.
//
// The model (docs/scene.md, "Albedo"), all in linear albedo:
//   a(p) = mean + Σ_o amp_o · n_o(p) + Σ_o pebble_o(p) + dust · max(0, up·n)², clamped to [min, max]
// - Octaves o = 0, 1, ...: lattices of cell largest_m / 4^o down to finest_m, each turned and
//   offset by its own random rotation so no lattice axis is shared.
// - n_o: value noise on octave o's lattice (hashed values uniform in [-1, 1] at the lattice
//   points, smoothstep interpolation); amplitudes fall by octave_gain per octave and are scaled so
//   the noise has rms noise_std over all octaves (each octave's own rms is measured once, below).
//   Value noise rather than gradient noise: a third of the arithmetic, and the renderer evaluates
//   it four times per pixel on the ground.
// - pebble_o: the octaves whose cell / 1.5 lies in [pebble_min_m, pebble_max_m] also hold pebbles,
//   a class per octave (largest diameters 4x apart): a cell holds one pebble with a probability
//   chosen so the classes together cover pebble_cover of the surface (one class covers at most
//   15 % in 2-D, 5 % in 3-D). In 2-D a pebble is an ellipse of the area of a disc of diameter
//   [0.25, 1] · cell / 1.5, axes in the ratio [1, 1.8] turned at random; in 3-D a ball of that
//   diameter, whose section by the surface is a disc. It lies inside its cell, and its albedo
//   offset is +[0.4, 1]·pebble_contrast (a fraction pebble_bright_fraction of them) or
//   −[0.4, 1]·pebble_contrast. Sizes within a class span a factor 4, so the classes together give
//   a continuous range of sizes.
//
// Footprint: the renderer passes the width of surface a pixel sees at the hit (range × pixel
// angle, widened at grazing incidence). An octave whose cell is below the footprint averages out
// inside the pixel, so its noise is faded out (weight 0 at cell <= footprint, 1 at cell >=
// 2·footprint), a pebble class of half a footprint and less is replaced by its mean offset
// (weight 1 from 1.5 footprints), and pebble edges are softened over one footprint. This is what
// the pixel would integrate anyway (the renderer's supersampling only has to resolve what is
// left), it keeps the image free of aliasing noise, and the evaluation stops after the last
// octave that matters. footprint 0 evaluates every octave with hard pebble edges: the albedo of
// the point itself.
//
// Determinism: positions and weights in double, lattice hashing in 32-bit integers, no libm call
// in the evaluation but sqrt (exact in IEEE arithmetic): the same bits on every CPU and instruction
// set, for any thread count.
#include <algorithm>
#include <array>
#include <cmath>
#include <climits>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

namespace mastsim::scenes {

struct AlbedoSpec {
  uint64_t seed = 1;
  double mean = 0.25;              // the soil (or rock body) between pebbles, on average
  double min = 0.12, max = 0.40;   // the albedo is clamped to [min, max]
  double noise_std = 0.035;        // rms of the multi-octave noise, all octaves together
  double octave_gain = 0.85;       // amplitude of an octave over the next coarser one (cells 4x)
  double largest_m = 2.0;          // lattice cell of the coarsest octave
  double finest_m = 0.001;         // no octave finer than this
  double pebble_cover = 0.30;      // fraction of the surface covered by pebbles (grains on rocks)
  double pebble_min_m = 0.001;     // pebble classes: the octaves whose cell / 1.5 is in
  double pebble_max_m = 0.06;      //   [pebble_min_m, pebble_max_m] (with the defaults 21, 5.2, 1.3 mm)
  double pebble_contrast = 0.12;   // a pebble's albedo offset is ±[0.4, 1]·contrast
  double pebble_bright_fraction = 0.4;  // of the pebbles, those brighter than the soil
  double dust = 0.0;               // added on faces turned up: dust · (up · normal)², rocks only

  // The defaults of terrain and of rocks (docs/scene.md).
  static AlbedoSpec terrain(uint64_t seed);
  static AlbedoSpec rock(uint64_t seed);
};

// Throws std::invalid_argument naming the field ("AlbedoSpec.<field> must be ..."); dims as below.
void check_albedo_spec(const AlbedoSpec& spec, int dims);

// Per-thread memory of the lattice cells last visited (their hashed values and pebbles): the
// samples of a pixel, and of its neighbours, mostly fall in the same cells of every octave but the
// finest, so they skip the hashing. A pure speed-up: values are the same with or without it.
struct AlbedoCache {
  static constexpr int kMaxOctaves = 21;
  struct Cell {
    int32_t i = INT32_MIN, j = 0, k = 0;
    double v[8] = {};                                       // the lattice values at the corners
    double radius = 0, cu = 0, cv = 0, cw = 0, offset = 0;  // its pebble, in cells (offset 0: none)
    double qa = 1, qb = 0, qc = 1;  // 2-D: the ellipse's quadratic form (unit determinant)
  };
  Cell octave[kMaxOctaves];
};

class ProceduralAlbedo {
 public:
  // dims: 2 evaluates at (x, y) (a terrain plane), 3 at (x, y, z) (solid texture). Throws
  // std::invalid_argument for a bad spec or dims.
  ProceduralAlbedo(const AlbedoSpec& spec, int dims);

  const AlbedoSpec& spec() const { return spec_; }
  int dims() const { return dims_; }
  size_t octaves() const { return layers_.size(); }
  size_t pebble_classes() const;
  double octave_cell(size_t o) const { return layers_[o].cell; }

  // The albedo at p (object frame, metres) for a pixel footprint footprint_m (0: the point's own
  // albedo, every octave). up_dot_normal: the cosine between the surface normal and up, for dust.
  // `cache` belongs to one thread and one ProceduralAlbedo (see AlbedoCache).
  inline double at(double x, double y, double z, double footprint_m, double up_dot_normal, AlbedoCache& cache) const;
  double at(double x, double y, double z, double footprint_m = 0, double up_dot_normal = 0) const {
    AlbedoCache cache;
    return at(x, y, z, footprint_m, up_dot_normal, cache);
  }

  // The rms of one octave of unit value noise in 2-D or 3-D (measured on a fixed lattice of
  // sample points at first use): the normalisation of the octave amplitudes.
  static double unit_noise_rms(int dims);

 private:
  struct Layer {
    double r[3][3];     // rotation into the layer's lattice frame, divided by the cell
    double off[3];      // offset in cells
    double cell, inv_cell;  // metres
    double amp;         // noise amplitude
    bool pebbles;       // the octave holds a pebble class
    double diameter;    // pebbles: the largest diameter, metres (cell / 1.5)
    double max_radius;  // ... in cells
    double mean;        // pebbles: their mean offset over the surface
    double tail;        // the summed mean offsets of this octave's pebbles and all finer ones
    uint32_t key;
    uint32_t occupied;  // pebbles: a cell holds one when its hash's low 16 bits are below this
  };
  template <int D>
  inline double eval(double x, double y, double z, double footprint_m, double up_dot_normal, AlbedoCache& cache) const;

  AlbedoSpec spec_;
  int dims_;
  std::vector<Layer> layers_;  // the octaves, coarse to fine
};

// ----- inline evaluation (the renderer calls it four times per pixel on natural ground) -----------

namespace albedo_detail {

// lowbias32 (Chris Wellons' integer hash): a bijective 32-bit mix.
inline uint32_t mix32(uint32_t h) {
  h ^= h >> 16;
  h *= 0x7feb352dU;
  h ^= h >> 15;
  h *= 0x846ca68bU;
  h ^= h >> 16;
  return h;
}
inline constexpr uint32_t kK1 = 0x8da6b343U, kK2 = 0xd8163841U, kK3 = 0xcb1ab31fU;
inline uint32_t lattice_key(uint32_t key, int32_t i, int32_t j, int32_t k) {
  return key + static_cast<uint32_t>(i) * kK1 + static_cast<uint32_t>(j) * kK2 + static_cast<uint32_t>(k) * kK3;
}
inline uint32_t hash(uint32_t key, int32_t i, int32_t j, int32_t k) { return mix32(lattice_key(key, i, j, k)); }
// The offsets of a cell's corners (q = a + 2b + 4e) in lattice_key.
inline constexpr uint32_t kCorner[8] = {0, kK1, kK2, kK1 + kK2, kK3, kK1 + kK3, kK2 + kK3, kK1 + kK2 + kK3};

// 64 pebble ellipses of unit determinant: axes in the ratio e = 1 + 0.8·(n % 8 + 0.5) / 8, the long
// one at the angle t = 2 atan(m), m = (n / 8 + 0.5) / 4 - 1 (a half turn); the quadratic form
// (qa, qb, qc) of d² = du·(qa du + 2 qb dv) + qc dv² and the longest semi-axis sqrt(e).
struct Ellipse {
  double qa, qb, qc, reach;
};
inline const Ellipse* ellipses() {
  static const auto table = [] {
    std::array<Ellipse, 64> t{};
    for (int n = 0; n < 64; ++n) {
      const double e = 1.0 + 0.8 * ((n % 8) + 0.5) / 8.0, m = ((n / 8) + 0.5) / 4.0 - 1.0;
      const double ct = (1.0 - m * m) / (1.0 + m * m), st = 2.0 * m / (1.0 + m * m), ie = 1.0 / e;
      t[static_cast<size_t>(n)] = {ie * ct * ct + e * st * st, (ie - e) * ct * st, ie * st * st + e * ct * ct, std::sqrt(e)};
    }
    return t;
  }();
  return table.data();
}
// floor for |t| < 2^31 (the renderer's points are metres within kilometres of the origin).
inline int32_t ifloor(double t) {
  const auto i = static_cast<int32_t>(t);
  return t < i ? i - 1 : i;
}
inline double lerp(double a, double b, double t) { return a + t * (b - a); }

// A lattice value in [-1, 1) from a hash.
inline double lattice_value(uint32_t h) { return static_cast<double>(h >> 8) * (2.0 / 16777216.0) - 1.0; }

// 12 bits of h from bit `at`, as a fraction in [0, 1).
inline double bits12(uint64_t h, int at) { return static_cast<double>((h >> at) & 0xfffU) * (1.0 / 4096.0); }

}  // namespace albedo_detail

template <int D>
inline double ProceduralAlbedo::eval(double x, double y, double z, double footprint_m, double up_dot_normal,
                                     AlbedoCache& cache) const {
  using namespace albedo_detail;
  double a = spec_.mean;
  // Weights: an octave's noise weighs 1 for cells of two footprints and more, 0 at one footprint
  // and less (cell · inv_fp - 1); its pebbles 1 from 1.5 footprints, their mean at half a
  // footprint and less (diameter · inv_fp - 0.5). Without a footprint every weight is 1.
  const bool filtered = footprint_m > 0;
  const double inv_fp = filtered ? 1.0 / footprint_m : 0.0;
  const size_t n = layers_.size();
  for (size_t o = 0; o < n; ++o) {
    const Layer& l = layers_[o];
    const double nw = filtered ? std::min(1.0, l.cell * inv_fp - 1.0) : 1.0;
    const double pw = !l.pebbles ? -1.0 : filtered ? std::min(1.0, l.diameter * inv_fp - 0.5) : 1.0;
    if (nw <= 0 && pw <= 0) {  // coarse to fine: every later octave is finer still
      a += l.tail;
      break;
    }
    double u, v, w = 0;
    if constexpr (D == 2) {
      u = l.r[0][0] * x + l.r[0][1] * y + l.off[0];
      v = l.r[1][0] * x + l.r[1][1] * y + l.off[1];
    } else {
      u = l.r[0][0] * x + l.r[0][1] * y + l.r[0][2] * z + l.off[0];
      v = l.r[1][0] * x + l.r[1][1] * y + l.r[1][2] * z + l.off[1];
      w = l.r[2][0] * x + l.r[2][1] * y + l.r[2][2] * z + l.off[2];
    }
    const int32_t i = ifloor(u), j = ifloor(v), k = D == 2 ? 0 : ifloor(w);
    AlbedoCache::Cell& c = cache.octave[o];
    if (i != c.i || j != c.j || k != c.k) {
      c.i = i, c.j = j, c.k = k;
      // The corners' hashes: hash(key, i + a, j + b, k + e) is mix32 of base + a·K1 + b·K2 + e·K3.
      const uint32_t base = lattice_key(l.key, i, j, k);
      for (int q = 0; q < (D == 2 ? 4 : 8); ++q) c.v[q] = lattice_value(mix32(base + kCorner[q]));
      c.offset = 0;
      if (l.pebbles) {
        const uint32_t h = hash(l.key ^ 0x68e31da4U, i, j, k);
        if ((h & 0xffffU) < l.occupied) {
          // 64 more bits for the pebble: radius, centre, size of the offset, shape; h's upper bits
          // give the sign.
          const uint64_t b = static_cast<uint64_t>(mix32(h ^ 0x5bd1e995U)) << 32 | mix32(h + 0x68e31da4U);
          c.radius = l.max_radius * (0.25 + 0.75 * bits12(b, 0));  // in cells; at most 1/3
          double reach = c.radius;  // its largest semi-axis
          if constexpr (D == 2) {
            // An ellipse of axes radius·sqrt(e) and radius / sqrt(e) (one of 64, `ellipses`).
            const Ellipse& q = ellipses()[b >> 58];
            c.qa = q.qa, c.qb = q.qb, c.qc = q.qc;
            reach = c.radius * q.reach;
          }
          const double span = 1.0 - 2.0 * reach;
          c.cu = i + reach + span * bits12(b, 12);
          c.cv = j + reach + span * bits12(b, 24);
          c.cw = D == 3 ? k + reach + span * bits12(mix32(h ^ 0x2545f491U), 0) : 0.0;
          const double size = spec_.pebble_contrast * (0.4 + 0.6 * bits12(b, 36));
          c.offset = bits12(h, 16) < spec_.pebble_bright_fraction ? size : -size;
        }
      }
    }
    const double dx = u - i, dy = v - j;
    const double sx = dx * dx * (3.0 - 2.0 * dx), sy = dy * dy * (3.0 - 2.0 * dy);
    if (nw > 0) {
      double noise = lerp(lerp(c.v[0], c.v[1], sx), lerp(c.v[2], c.v[3], sx), sy);
      if constexpr (D == 3) {
        const double dz = w - k, sz = dz * dz * (3.0 - 2.0 * dz);
        noise = lerp(noise, lerp(lerp(c.v[4], c.v[5], sx), lerp(c.v[6], c.v[7], sx), sy), sz);
      }
      a += nw * l.amp * noise;
    }
    if (pw > 0) {
      double peb = 0;
      if (c.offset != 0) {
        // The disc's cover of the point, its edge a linear ramp one footprint (edge cells) wide.
        const double du = u - c.cu, dv = v - c.cv;
        double d2;
        if constexpr (D == 2) {
          d2 = du * (c.qa * du + 2.0 * c.qb * dv) + c.qc * dv * dv;
        } else {
          const double dw = w - c.cw;
          d2 = du * du + dv * dv + dw * dw;
        }
        const double edge = footprint_m * l.inv_cell;
        const double reach = c.radius + 0.5 * edge;
        if (d2 < reach * reach) {
          peb = c.offset * (filtered ? std::min(1.0, (c.radius - std::sqrt(d2)) * (l.cell * inv_fp) + 0.5) : 1.0);
        }
      }
      a += pw * peb + (1.0 - pw) * l.mean;
    }
  }
  if (spec_.dust > 0 && up_dot_normal > 0) a += spec_.dust * up_dot_normal * up_dot_normal;
  return std::clamp(a, spec_.min, spec_.max);
}

inline double ProceduralAlbedo::at(double x, double y, double z, double footprint_m, double up_dot_normal,
                                   AlbedoCache& cache) const {
  return dims_ == 2 ? eval<2>(x, y, z, footprint_m, up_dot_normal, cache) : eval<3>(x, y, z, footprint_m, up_dot_normal, cache);
}

}  // namespace mastsim::scenes
