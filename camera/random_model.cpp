#include "camera/random_model.hpp"

#include <cmath>

namespace mastsim::camera {
namespace {

double uniform(std::mt19937_64& rng, double lo, double hi) {
  return std::uniform_real_distribution<double>(lo, hi)(rng);
}

double random_sign(std::mt19937_64& rng) { return uniform(rng, 0, 1) < 0.5 ? -1.0 : 1.0; }

Mat3d random_rotation(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0, 1);
  Eigen::Quaterniond q(n(rng), n(rng), n(rng), n(rng));
  q.normalize();
  return q.toRotationMatrix();
}

Vec3d random_unit_perpendicular(std::mt19937_64& rng, const Vec3d& a) {
  std::normal_distribution<double> n(0, 1);
  Vec3d v(n(rng), n(rng), n(rng));
  v -= v.dot(a) * a;
  return v.normalized();
}

}  // namespace

CameraModel random_model(std::mt19937_64& rng, const RandomModelSpec& spec) {
  CameraModel m;
  int type = spec.cahvore_type;
  if (spec.kind == ModelKind::cahvore && type == 0) type = 1 + static_cast<int>(uniform(rng, 0, 3));
  double linearity = 1;
  if (spec.kind == ModelKind::cahvore) linearity = type == 1 ? 1.0 : type == 2 ? 0.0 : uniform(rng, 0.1, 0.9);
  const bool fisheye = spec.kind == ModelKind::cahvore && type != 1;

  static const int kWidths[] = {640, 1024, 1280, 2048};
  const int w = spec.width > 0 ? spec.width : fisheye ? kWidths[1 + static_cast<int>(uniform(rng, 0, 3))]
                        : kWidths[static_cast<int>(uniform(rng, 0, 4))];
  m.width = w;
  m.height = w * 3 / 4;

  // θ -> χ of the model, to size the focal length and the distortion.
  double f;
  if (fisheye) {
    const double half_fov = 0.5 * uniform(rng, 90, 130) * kPi / 180;
    f = 0.5 * w / detail::cahvore_chi(half_fov, linearity);
  } else {
    f = uniform(rng, 400, 4000);
  }
  const double hs = f, vs = f * (1 + uniform(rng, -2e-3, 2e-3));
  const double hc = (w - 1) / 2.0 + random_sign(rng) * uniform(rng, 5, 30);
  const double vc = (m.height - 1) / 2.0 + random_sign(rng) * uniform(rng, 5, 30);

  const Mat3d axes = random_rotation(rng);
  const Vec3d a = axes.col(2), hp = axes.col(0);
  const double skew = spec.skew ? uniform(rng, -0.05, 0.05) * kPi / 180 : 0.0;
  const Vec3d vp = std::cos(skew) * axes.col(1) + std::sin(skew) * hp;
  const Vec3d c(uniform(rng, -spec.max_offset_m, spec.max_offset_m),
                uniform(rng, -spec.max_offset_m, spec.max_offset_m),
                uniform(rng, -spec.max_offset_m, spec.max_offset_m));
  const Vec3d h = hs * hp + hc * a, v = vs * vp + vc * a;
  if (spec.kind == ModelKind::cahv) {
    m.params = Cahv<double>{c, a, h, v};
    return m;
  }

  const double tilt = uniform(rng, 0.2, 3.0) * kPi / 180;
  const Vec3d o = Eigen::AngleAxisd(tilt, random_unit_perpendicular(rng, a)) * a;
  // Distortion: μ at the image corner moves it by D = 3..40 px radially.
  const double corner_px = std::hypot(0.5 * w + 30, 0.5 * m.height + 30);
  // Both models put a ray of distorted tangent χ at about f·χ pixels from the principal point.
  const double chi_c = corner_px / f;
  const double t_c = chi_c * chi_c;  // τ (CAHVOR) or χ² (CAHVORE) at the corner
  const double mu_c = random_sign(rng) * uniform(rng, 3, 40) / corner_px;
  const double k = uniform(rng, -0.3, 0.3);
  const double r1 = mu_c / (t_c * (1 + k));
  const Vec3d r(uniform(rng, -1e-3, 1e-3), r1, k * r1 / t_c);
  if (spec.kind == ModelKind::cahvor) {
    m.params = Cahvor<double>{c, a, h, v, o, r};
    return m;
  }
  Vec3d e = Vec3d::Zero();
  if (spec.pupil) e = Vec3d(uniform(rng, -0.02, 0.02), uniform(rng, -0.01, 0.01), uniform(rng, -0.005, 0.005));
  m.params = Cahvore<double>{c, a, h, v, o, r, e, type, type == 3 ? linearity : 0.0};
  return m;
}

}  // namespace mastsim::camera
