#pragma once
#include <random>
#include <vector>

#include "camera/random_model.hpp"

namespace mastsim::camera::testing {

inline const char* kind_label(ModelKind k, int type) {
  switch (k) {
    case ModelKind::cahv:
      return "CAHV";
    case ModelKind::cahvor:
      return "CAHVOR";
    default:
      return type == 1 ? "CAHVORE1" : type == 2 ? "CAHVORE2" : "CAHVORE3";
  }
}

struct KindCase {
  ModelKind kind;
  int type;
};

inline std::vector<KindCase> all_kinds() {
  return {{ModelKind::cahv, 0},
          {ModelKind::cahvor, 0},
          {ModelKind::cahvore, 1},
          {ModelKind::cahvore, 2},
          {ModelKind::cahvore, 3}};
}

// Pixels covering the whole image: a grid from edge to edge (-0.5 .. W-0.5) including the four
// outer corners, plus random sub-pixel positions.
inline std::vector<Vec2d> image_samples(const CameraModel& m, std::mt19937_64& rng, int grid = 17,
                                        int random = 64) {
  std::vector<Vec2d> out;
  const double w = m.width - 0.5, h = m.height - 0.5;
  for (int j = 0; j < grid; ++j) {
    for (int i = 0; i < grid; ++i) {
      out.emplace_back(-0.5 + (w + 0.5) * i / (grid - 1), -0.5 + (h + 0.5) * j / (grid - 1));
    }
  }
  std::uniform_real_distribution<double> ux(-0.5, w), uy(-0.5, h);
  for (int i = 0; i < random; ++i) out.emplace_back(ux(rng), uy(rng));
  return out;
}

}  // namespace mastsim::camera::testing
