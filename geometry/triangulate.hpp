#pragma once
// Two-ray triangulation and absolute orientation (rigid fit of point sets).
#include <optional>
#include <vector>

#include "geometry/rigid.hpp"

namespace mastsim::geometry {

struct RayPair {
  Vec3d point;       // midpoint of the common normal
  double gap;        // length of the common normal (distance between the rays), metres
  double range0;     // distance along ray 0 (unit direction) to its closest point
  double range1;     // distance along ray 1
};

// Midpoint of the shortest segment between rays o0 + s d0 and o1 + t d1 (directions need not be
// unit). No value when the rays are parallel (sin of their angle below 1e-12) or when the closest
// points lie behind either origin.
std::optional<RayPair> triangulate_midpoint(const Vec3d& o0, const Vec3d& d0, const Vec3d& o1,
                                            const Vec3d& d1);

struct AbsoluteOrientation {
  Rigid3 to_from_from;  // maps `from` points onto `to` points
  double rms_residual;  // metres
};

// Least-squares rigid transform (no scale) with to[i] ≈ T * from[i] (Horn/Umeyama via SVD).
// No value with fewer than 3 point pairs, mismatched sizes, or (nearly) collinear points.
std::optional<AbsoluteOrientation> absolute_orientation(const std::vector<Vec3d>& from,
                                                        const std::vector<Vec3d>& to);

}  // namespace mastsim::geometry
