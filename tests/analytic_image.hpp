#pragma once
// An analytic scene's image, point-sampled without the renderer: each pixel of a window is what its
// ray sees, for the matcher's and the tracker's tests against exact geometry.
#include <cmath>
#include <optional>

#include "camera/camera_model.hpp"
#include "match/match.hpp"

namespace mastsim::testing_util {

// The (2·half + 1)² window of `m`'s image around `at` (rounded to whole pixels). `shade(ray)`
// gives a ray's value, none where it sees nothing (0 there).
template <class Shade>
match::GreyWindow point_sampled(const camera::CameraModel& m, const camera::Vec2d& at, int half, const Shade& shade) {
  match::GreyWindow g;
  g.x0 = static_cast<int>(std::lround(at.x())) - half;
  g.y0 = static_cast<int>(std::lround(at.y())) - half;
  g.width = g.height = 2 * half + 1;
  g.v.assign(static_cast<size_t>(g.width) * g.height, 0.f);
  for (int y = 0; y < g.height; ++y)
    for (int x = 0; x < g.width; ++x) {
      const auto r = camera::unproject(m, camera::Vec2d(g.x0 + x, g.y0 + y));
      const std::optional<double> v = r ? shade(*r) : std::nullopt;
      g.v[static_cast<size_t>(y) * g.width + x] = v ? static_cast<float>(*v) : 0.f;
    }
  return g;
}

}  // namespace mastsim::testing_util
