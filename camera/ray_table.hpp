#pragma once
// Pixel -> ray without a Newton solve per ray.
//
// Every model's ray starts from the CAHV ray field w(x, y) = n0 - x·n1 - y·n2 (the cross product
// (V - yA) × (H - xA), expanded once per camera), which is exact and costs six multiply-adds.
// CAHVOR's Newton root u depends on the pixel only through τ = |λ|²/ω², and CAHVORE's angle θ (and
// so sinθ, cosθ and the pupil shift s) only through χ' = |λ'|/ζ'. RayTable tabulates those 1-D
// functions once per camera on a uniform grid (4096 intervals by default), with exact values and
// exact derivatives at the nodes, and evaluates them by cubic Hermite interpolation. Its error
// against exact unprojection is below 1e-9 px for realistic models (docs/camera.md, tested in
// tests/camera/ray_table_test.cpp); measure_error() reports it for any model.
#include <vector>

#include "camera/camera_model.hpp"

namespace mastsim::camera {

class RayTable {
 public:
  // Covers the image plus `pad` pixels on each side; pixels beyond fall back to exact unprojection.
  explicit RayTable(const CameraModel& m, double pad = 2.0, int intervals = 4096);

  // The ray of pixel (x, y). False where the model has no ray.
  bool lookup(double x, double y, Ray& out) const;
  // The same ray with a direction of some positive length, for ray casters that do not need unit
  // directions (Embree): saves the square root and division of normalisation.
  bool lookup_unnormalized(double x, double y, Ray& out) const;

  struct Error {
    double max_direction_rad = 0;  // largest angle between table and exact ray
    double max_origin_m = 0;       // largest origin distance (CAHVORE)
    double max_pixel = 0;          // largest |project(table ray point at 1 m and 1 km) - q|
    int samples = 0;
  };
  // Compares lookup() with exact unprojection on a grid of every `stride`-th pixel, offset by
  // half a pixel and by a third of a pixel so samples fall between table nodes.
  Error measure_error(int stride = 1) const;

  const CameraModel& model() const { return model_; }

 private:
  template <bool kUnit>
  bool lookup_impl(double x, double y, Ray& out) const;
  const double* basis(double t, double w[4]) const;

  CameraModel model_;
  ModelKind kind_;
  Vec3d n0_, n1_, n2_;  // the CAHV ray field, sign-corrected to point out of the camera
  Vec3d c_, o_;
  double linearity_ = 1;
  double t_max_ = 0;        // the table covers t in [0, t_max]
  double inv_step_ = 0;     // intervals / t_max
  int intervals_ = 0;
  int channels_ = 0;        // CAHVOR: u; CAHVORE: sinθ, cosθ, s
  std::vector<double> nodes_;  // per node, per channel: value, step·derivative
};

}  // namespace mastsim::camera
