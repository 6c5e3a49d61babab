#include "rover/measurement.hpp"

#include <cmath>

namespace mastsim::rover {

double JointModel::read(double true_angle, double normal) const {
  const double noisy = noise_rad != 0 ? true_angle + noise_rad * normal : true_angle;
  if (resolution_rad <= 0) return noisy;
  // std::round rounds halfway cases away from zero.
  return std::round(noisy / resolution_rad) * resolution_rad;
}

Vec3d TotalStation::measure(const Vec3d& p_in_site, const CounterRng& rng, uint64_t counter) const {
  const Vec3d truth = to_station(p_in_site);
  if (noise_m == 0) return truth;
  return truth + noise_m * Vec3d(rng.normal(counter, 0), rng.normal(counter, 1), rng.normal(counter, 2));
}

std::vector<Vec3d> cad_prisms(const std::vector<Vec3d>& true_prisms_in_rover, double cad_error_m,
                              const CounterRng& rng) {
  std::vector<Vec3d> out = true_prisms_in_rover;
  if (cad_error_m == 0) return out;
  for (size_t i = 0; i < out.size(); ++i) {
    const uint64_t k = i;
    out[i] += cad_error_m * Vec3d(rng.normal(k, 0), rng.normal(k, 1), rng.normal(k, 2));
  }
  return out;
}

}  // namespace mastsim::rover
