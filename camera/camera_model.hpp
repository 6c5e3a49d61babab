#pragma once
// A camera model chosen at run time: CAHV, CAHVOR or CAHVORE parameters plus image size and the
// optional covariances a JPL model file carries.
#include <cmath>
#include <optional>
#include <string>
#include <variant>

#include "camera/cahvore.hpp"

namespace mastsim::camera {

// The pixel convention every metadata file states (docs/conventions.md).
inline constexpr const char* kPixelConvention = "(0,0) is the centre of the top-left pixel; x right, y down";

enum class ModelKind { cahv, cahvor, cahvore };

using ModelParams = std::variant<Cahv<double>, Cahvor<double>, Cahvore<double>>;

// A lens's decentering, the Brown–Conrady tangential terms P1 and P2, which no JPL model can
// represent. It acts on the model's image in the CAHV part's normalised coordinates
// x = (u − hc)/hs, y = (v − vc)/vs (camera/internal.hpp):
//   x' = x + 2·P1·x·y + P2·(r² + 2x²),   y' = y + P1·(r² + 2y²) + 2·P2·x·y,   r² = x² + y².
// Only the simulation's true lenses carry it (error profile rocky8, docs/errors.md): a model
// file cannot, so every model read from one has none, and the solvers never fit it.
struct Decentering {
  double p1 = 0, p2 = 0;
  bool active() const { return p1 != 0 || p2 != 0; }
  // The formula above's offset d(x, y) = (x' − x, y' − y), the one place it is written.
  [[gnu::always_inline]] void offset(double x, double y, double& dx, double& dy) const {
    const double r2 = x * x + y * y;
    dx = 2 * p1 * x * y + p2 * (r2 + 2 * x * x);
    dy = p1 * (r2 + 2 * y * y) + 2 * p2 * x * y;
  }
};

namespace detail {

// One Newton step on x + d(x) = t at (u, v): the step taken (su, sv), and false where the
// Jacobian 1 + ∂d/∂x is not positive definite (far outside any image).
[[gnu::always_inline]] inline bool undecenter_newton_step(const Decentering& d, double tx, double ty, double& u, double& v,
                                                          double& su, double& sv) {
  double dx, dy;
  d.offset(u, v, dx, dy);
  const double fx = u + dx - tx, fy = v + dy - ty;
  const double a = 1 + 2 * d.p1 * v + 6 * d.p2 * u, b = 2 * d.p1 * u + 2 * d.p2 * v, c = 1 + 6 * d.p1 * v + 2 * d.p2 * u;
  const double det = a * c - b * b;
  if (!(det > 0)) return false;
  const double inv = 1 / det;
  su = (c * fx - b * fy) * inv;
  sv = (a * fy - b * fx) * inv;
  u -= su;
  v -= sv;
  return true;
}

// Solves x + d(x) = t for the normalised coordinates x by Newton's method from x = t (the offset
// is a small fraction of x in any image). False where it does not converge, far outside any
// image. Shared by unproject() and the ray table.
inline bool undecenter_normalised(const Decentering& d, double tx, double ty, double& u, double& v) {
  u = tx;
  v = ty;
  for (int it = 0; it < 20; ++it) {
    double su, sv;
    if (!undecenter_newton_step(d, tx, ty, u, v, su, sv)) return false;
    // A few ulps: the quadratic convergence reaches rounding in three or four steps.
    if (std::abs(su) + std::abs(sv) <= 4e-16 * (1 + std::abs(u) + std::abs(v))) return true;
  }
  return false;
}

// The same inverse in two fixed steps, for the ray table's inner loop: one fixed-point step
// x = t − d(t), then one Newton step. The first leaves an error of about |∂d/∂x|·|d|, the second
// squares it: for |P| ≤ 1e-3 and |x| ≤ 3 (a fish-eye's corner) under 1e-11 in normalised
// coordinates, 1e-8 px at these focal lengths; the ray table's measure_error includes it. The
// Jacobian is near 1 wherever the fixed-point step lands, so the step's check is not needed.
[[gnu::always_inline]] inline void undecenter_normalised_fast(const Decentering& d, double tx, double ty, double& u, double& v) {
  double dx, dy, su, sv;
  d.offset(tx, ty, dx, dy);
  u = tx - dx;
  v = ty - dy;
  undecenter_newton_step(d, tx, ty, u, v, su, sv);
}

}  // namespace detail

struct CameraModel {
  ModelParams params;
  Decentering decentering;  // the true lens's, beyond the JPL model (zero: none)
  int width = 0;   // pixels; 0 when the file gave no Dimensions
  int height = 0;
  // S: covariance of the parameters in file order (12, 18 or 21 square).
  std::optional<Eigen::MatrixXd> covariance;
  // S internal: covariance of (hs, hc, vs, vc, theta).
  std::optional<Eigen::Matrix<double, 5, 5>> internal_covariance;

  ModelKind kind() const { return static_cast<ModelKind>(params.index()); }
  int num_params() const;
  const Vec3d& c() const;
  const Vec3d& a() const;
  const Vec3d& h() const;
  const Vec3d& v() const;
  bool has_size() const { return width > 0 && height > 0; }
  // ((W-1)/2, (H-1)/2): the image centre in the pixel-centre convention.
  Vec2d image_centre() const { return {(width - 1) / 2.0, (height - 1) / 2.0}; }
};

// "CAHV", "CAHVOR" or "CAHVORE".
std::string kind_name(ModelKind kind);

// The model's projection, then its decentering; unproject inverts the decentering first
// (detail::undecenter_normalised, to rounding).
std::optional<Vec2d> project(const CameraModel& m, const Vec3d& p);
std::optional<Ray> unproject(const CameraModel& m, const Vec2d& q);

// The decentering alone, on an image point of the model (the identity when it is inactive), and
// its inverse.
Vec2d decenter(const CameraModel& m, const Vec2d& q);
std::optional<Vec2d> undecenter(const CameraModel& m, const Vec2d& q);

}  // namespace mastsim::camera
