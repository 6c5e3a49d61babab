#pragma once
// A pixel -> ray table, so that millions of rays do not each run a Newton solve.
//
// Nodes sit at every integer pixel from -pad to W-1+pad (and H). Each node holds the exact ray
// of its pixel; lookup() interpolates bilinearly between the four nodes around (x, y). For the
// central models the stored direction is scaled so that its component along A is 1: for CAHV
// that field is exactly affine in (x, y), so bilinear interpolation is exact, and for CAHVOR /
// CAHVORE only the small distortion part is interpolated. Wide fish-eye models (a node more than
// 75° off A) store unit directions. CAHVORE also interpolates the ray origin.
// measure_error() reports the largest deviation from exact unprojection; docs/camera.md gives
// the figures and tests/camera/ray_table_test.cpp bounds them.
#include <cmath>
#include <vector>

#include "camera/camera_model.hpp"

namespace mastsim::camera {

class RayTable {
 public:
  explicit RayTable(const CameraModel& m, int pad = 2);

  // Ray at (x, y); false outside the table or where a surrounding node could not be unprojected.
  bool lookup(double x, double y, Ray& out) const {
    const double fx = x + pad_, fy = y + pad_;
    if (!(fx >= 0 && fy >= 0)) return false;
    const int ix = static_cast<int>(fx), iy = static_cast<int>(fy);
    if (ix >= nx_ - 1 || iy >= ny_ - 1) return false;
    const double tx = fx - ix, ty = fy - iy;
    const size_t i00 = static_cast<size_t>(iy) * nx_ + ix;
    const size_t i10 = i00 + 1, i01 = i00 + nx_, i11 = i01 + 1;
    const double w00 = (1 - tx) * (1 - ty), w10 = tx * (1 - ty), w01 = (1 - tx) * ty, w11 = tx * ty;
    const double* d = dir_.data();
    Vec3d v;
    for (int k = 0; k < 3; ++k) {
      v[k] = w00 * d[3 * i00 + k] + w10 * d[3 * i10 + k] + w01 * d[3 * i01 + k] + w11 * d[3 * i11 + k];
    }
    if (!std::isfinite(v[0])) return false;
    out.direction = v / v.norm();
    if (origin_.empty()) {
      out.origin = centre_;
    } else {
      const double* o = origin_.data();
      for (int k = 0; k < 3; ++k) {
        out.origin[k] = w00 * o[3 * i00 + k] + w10 * o[3 * i10 + k] + w01 * o[3 * i01 + k] +
                        w11 * o[3 * i11 + k];
      }
    }
    return true;
  }

  struct Error {
    double max_direction_rad = 0;  // largest angle between table and exact ray
    double max_origin_m = 0;       // largest origin distance (CAHVORE)
    double max_pixel = 0;          // largest |project(table point at 1 m ... 1 km) - q|
    int samples = 0;
  };
  // Compares lookup() with exact unprojection at cell centres (where bilinear error peaks) on a
  // grid of every `stride`-th cell, and at the image corners.
  Error measure_error(int stride = 1) const;

  const CameraModel& model() const { return model_; }
  int pad() const { return pad_; }

 private:
  CameraModel model_;
  int pad_;
  int nx_ = 0, ny_ = 0;
  Vec3d centre_;
  std::vector<double> dir_;     // 3 per node; NaN where unprojection failed
  std::vector<double> origin_;  // 3 per node, CAHVORE only
};

}  // namespace mastsim::camera
