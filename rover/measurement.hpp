#pragma once
// What a lab measures: joint encoders on the pan/tilt unit, and a total station that surveys
// points (tape targets, prisms) in its own frame. Randomness comes from counter-addressed
// streams (core/random.hpp), so every measurement is a pure function of (seed, item, counter).
#include <optional>
#include <vector>

#include "core/random.hpp"
#include "geometry/rigid.hpp"

namespace mastsim::rover {

using geometry::Rigid3;
using geometry::Vec3d;

// A pan or tilt joint: limits, encoder quantisation and encoder noise.
struct JointModel {
  double min_rad = -3.0;
  double max_rad = 3.0;
  double resolution_rad = 0;  // encoder step; 0 = continuous
  double noise_rad = 0;       // standard deviation of the reading, before quantisation

  bool within_limits(double angle) const { return angle >= min_rad && angle <= max_rad; }
  // The encoder reading of a true angle: true + noise·N(0,1), rounded to the nearest step.
  // `normal` is the N(0,1) draw to use (the caller owns the random stream).
  double read(double true_angle, double normal) const;
};

struct PanTiltModel {
  JointModel pan{-3.0, 3.0, 0, 0};
  JointModel tilt{-1.4, 0.7, 0, 0};
};

// A total station at site_from_station measuring points in its own frame (same axis convention
// as the site: x north-ish at zero yaw, y east, z down), with isotropic Gaussian noise of
// noise_m per axis.
struct TotalStation {
  Rigid3 site_from_station;
  double noise_m = 0.002;  // the paper's Leica TCRA 1103: 2 mm

  // The true point in the station frame.
  Vec3d to_station(const Vec3d& p_in_site) const { return site_from_station.inverse() * p_in_site; }
  // A noisy measurement: to_station(p) + noise_m·(N, N, N), the three normals taken from `rng`
  // at counters (counter, 0..2).
  Vec3d measure(const Vec3d& p_in_site, const CounterRng& rng, uint64_t counter) const;
};

// The prism positions a calibration is given: the true (rover-frame) positions plus an optional
// CAD error, isotropic Gaussian of cad_error_m per axis, drawn from `rng` (counters i, 0..2).
std::vector<Vec3d> cad_prisms(const std::vector<Vec3d>& true_prisms_in_rover, double cad_error_m,
                              const CounterRng& rng);

}  // namespace mastsim::rover
