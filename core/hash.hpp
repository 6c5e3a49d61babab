#pragma once
// A 64-bit content hash for dataset manifests (change detection for --resume and merge, not
// security): 8-byte words through the SplitMix64 mix, seeded with the length.
#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>

#include "core/random.hpp"

namespace mastsim {

inline uint64_t hash_bytes(std::string_view data) {
  uint64_t h = mix64(data.size() ^ 0x6d617374736d3031ULL);
  size_t i = 0;
  for (; i + 8 <= data.size(); i += 8) {
    uint64_t w;
    std::memcpy(&w, data.data() + i, 8);
    h = mix64(h ^ w) * 0x9e3779b97f4a7c15ULL;
  }
  uint64_t tail = 0;
  std::memcpy(&tail, data.data() + i, data.size() - i);
  return mix64(h ^ tail ^ (static_cast<uint64_t>(data.size() - i) << 56));
}

// "m64:" and 16 hex digits.
inline std::string hash_hex(uint64_t h) {
  static const char* digits = "0123456789abcdef";
  std::string s = "m64:";
  for (int i = 60; i >= 0; i -= 4) s += digits[(h >> i) & 15];
  return s;
}

}  // namespace mastsim
