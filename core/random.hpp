#pragma once
// Counter-based randomness: every value is a pure function of (seed, stream, counters), so output
// never depends on thread count, tile order or sharding. A stream is derived from a master seed,
// an item id and a stream name; a pixel sample from (stream, pixel, sample, dimension).
#include <cmath>
#include <cstdint>
#include <string_view>

namespace mastsim {

// SplitMix64 finaliser: a bijective 64-bit mix with good avalanche.
constexpr uint64_t mix64(uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

// FNV-1a of a name, for stream names.
constexpr uint64_t hash_name(std::string_view s) {
  uint64_t h = 0xcbf29ce484222325ULL;
  for (const char c : s) h = (h ^ static_cast<unsigned char>(c)) * 0x100000001b3ULL;
  return h;
}

// Order matters: hash_combine(a, b) != hash_combine(b, a), so (seed, item) and (item, seed) differ.
constexpr uint64_t hash_combine(uint64_t a, uint64_t b) {
  return mix64(mix64(a) + 0x632be59bd9b4e019ULL * (b ^ 0xd6e8feb86659fd93ULL));
}

// The key of an item's stream: (master seed, item id, stream name).
constexpr uint64_t stream_key(uint64_t seed, uint64_t item, std::string_view name) {
  return hash_combine(hash_combine(mix64(seed), item), hash_name(name));
}

// Random values addressed by counters within a stream.
class CounterRng {
 public:
  explicit constexpr CounterRng(uint64_t key) : key_(key) {}

  constexpr uint64_t bits(uint64_t a, uint64_t b = 0, uint64_t c = 0) const {
    return hash_combine(hash_combine(hash_combine(key_, a), b), c);
  }
  // Uniform in [0, 1), 53 random bits.
  double uniform(uint64_t a, uint64_t b = 0, uint64_t c = 0) const {
    return static_cast<double>(bits(a, b, c) >> 11) * 0x1.0p-53;
  }
  // Standard normal (Box-Muller on two independent uniforms).
  double normal(uint64_t a, uint64_t b = 0, uint64_t c = 0) const {
    const double u1 = 1.0 - uniform(a, b, 2 * c);  // (0, 1]
    const double u2 = uniform(a, b, 2 * c + 1);
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
  }

 private:
  uint64_t key_;
};

}  // namespace mastsim
