// calib/body_fit: the Hazcam pair placed by one rigid correction, recovered from exact and from
// noisy images of points in front of it, and refused where the points cannot determine it.
#include "calib/body_fit.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include <Eigen/Geometry>

#include "camera/move.hpp"
#include "geometry/rotation.hpp"
#include "rover/rig.hpp"

namespace mastsim::calib {
namespace {

using geometry::Rigid3;
using geometry::Vec3d;

// The default rig's Hazcam pair (CAHVORE fish-eyes, rover frame) and three boards' worth of
// points 1.3-2.1 m ahead of it, where the mast-cal plan puts its Hazcam boards.
struct Pair {
  std::vector<camera::CameraModel> models;
  std::vector<Vec3d> points;
};

Pair hazcams() {
  const rover::Rig rig = rover::default_rig();
  Pair p{{rig.camera("hazcam_left").model, rig.camera("hazcam_right").model}, {}};
  for (const Vec3d& centre : {Vec3d(1.6, -0.55, -0.35), Vec3d(1.8, 0.45, -0.35), Vec3d(2.1, 0.0, -0.35)}) {
    for (int i = 0; i < 10; ++i) {
      for (int j = 0; j < 10; ++j) p.points.push_back(centre + Vec3d(0.02 * (i - 4.5), 0.05 * (j - 4.5), 0.05 * (i - 4.5)));
    }
  }
  return p;
}

// The true correction: 2 mrad about a skew axis and (1, -2, 0.5) mm, about the rover origin.
const Rigid3 kTrue{geometry::rotation_from_vector(Vec3d(1.6e-3, -0.9e-3, 0.7e-3)), Vec3d(1e-3, -2e-3, 0.5e-3)};

std::vector<BodyObservation> observe(const Pair& p, double noise_px, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0.0, 1.0);
  std::vector<BodyObservation> obs;
  for (size_t k = 0; k < p.models.size(); ++k) {
    const camera::CameraModel placed = camera::move_model(p.models[k], kTrue);
    for (const Vec3d& x : p.points) {
      const auto q = camera::project(placed, x);
      if (!q || (*q)[0] < 0 || (*q)[1] < 0 || (*q)[0] > placed.width - 1 || (*q)[1] > placed.height - 1) continue;
      obs.push_back({static_cast<int>(k), x, *q + noise_px * Eigen::Vector2d(n(rng), n(rng)), std::max(noise_px, 0.1)});
    }
  }
  return obs;
}

// The rotation vector of R.
Vec3d rotation_vector(const geometry::Mat3d& r) {
  const Eigen::AngleAxisd aa(r);
  return aa.angle() * aa.axis();
}

double rotation_error(const Rigid3& a, const Rigid3& b) { return rotation_vector(a.rotation * b.rotation.transpose()).norm(); }

TEST(BodyFit, ExactImagesGiveTheCorrection) {
  const Pair p = hazcams();
  const auto obs = observe(p, 0, 1);
  ASSERT_GT(obs.size(), 400u);  // both cameras see all three boards
  std::string why;
  const auto fit = fit_body_pose(p.models, obs, 2.0, &why);
  ASSERT_TRUE(fit) << why;
  // Exact projections: the solver's tolerance, far below a microradian and a micrometre.
  EXPECT_LT(rotation_error(fit->correction, kTrue), 1e-9);
  EXPECT_LT((fit->correction.translation - kTrue.translation).norm(), 1e-9);
  for (size_t k = 0; k < 2; ++k) EXPECT_LT(fit->residual_max_px[k], 1e-6);
  EXPECT_TRUE(fit->outliers.empty());
  // Applying the correction reproduces the placed models' projections.
  const camera::CameraModel placed = camera::move_model(p.models[0], fit->correction);
  const camera::CameraModel truth = camera::move_model(p.models[0], kTrue);
  EXPECT_LT((*camera::project(placed, p.points[7]) - *camera::project(truth, p.points[7])).norm(), 1e-6);
}

// With 0.3 px of image noise, the correction's error is what its covariance says: every component
// within 4 σ (a 6-component test that fails by chance about once in 2500), and sigma0 the noise's
// σ over the given 0.3 px to within 10 % (about 1000 residuals).
TEST(BodyFit, ItsCovarianceDescribesItsError) {
  const Pair p = hazcams();
  const auto obs = observe(p, 0.3, 7);
  std::string why;
  const auto fit = fit_body_pose(p.models, obs, 2.0, &why);
  ASSERT_TRUE(fit) << why;
  EXPECT_NEAR(fit->sigma0, 1.0, 0.1);
  // The error as the covariance parametrises it: the correction's inverse as X ↦ R(w)(X − c) + c + τ,
  // so w is the inverse's rotation vector and τ where it takes the centre c, less c.
  const Rigid3 inv_true = kTrue.inverse(), inv_fit = fit->correction.inverse();
  const Vec3d w = rotation_vector(inv_fit.rotation * inv_true.rotation.transpose());
  const Vec3d tc = inv_fit * fit->centre - inv_true * fit->centre;
  for (int i = 0; i < 3; ++i) {
    EXPECT_LT(std::abs(w[i]), 4 * std::sqrt(fit->covariance(i, i))) << "rotation " << i;
    EXPECT_LT(std::abs(tc[i]), 4 * std::sqrt(fit->covariance(3 + i, 3 + i))) << "translation " << i;
  }
  // Three boards at 0.3 px determine it to better than the survey's frame error that it replaces
  // (a milliradian, a millimetre), though rotation and translation are correlated (measured:
  // σ 0.14-0.36 mrad and 0.17-0.55 mm per component).
  for (int i = 0; i < 3; ++i) {
    EXPECT_LT(std::sqrt(fit->covariance(i, i)), 1e-3) << "rotation " << i;
    EXPECT_LT(std::sqrt(fit->covariance(3 + i, 3 + i)), 1e-3) << "translation " << i;
  }
  // What they determine well is the projection where the boards are: six parameters from about
  // a thousand residuals of 0.3 px leave about 0.3·√(6/1000) = 0.02 px; the bound is 0.06 px.
  double sum2 = 0;
  int n = 0;
  for (size_t k = 0; k < 2; ++k) {
    const camera::CameraModel placed = camera::move_model(p.models[k], fit->correction), truth = camera::move_model(p.models[k], kTrue);
    for (const Vec3d& x : p.points) {
      const auto a = camera::project(placed, x), b = camera::project(truth, x);
      if (a && b) sum2 += (*a - *b).squaredNorm(), ++n;
    }
  }
  EXPECT_LT(std::sqrt(sum2 / n), 0.06);
}

TEST(BodyFit, RefusesWhatCannotDetermineIt) {
  const Pair p = hazcams();
  std::string why;
  // Every point on one line of sight: the rotations about it and along it are free.
  const Vec3d c = p.models[0].c(), a = p.models[0].a();
  std::vector<BodyObservation> line;
  for (int i = 0; i < 20; ++i) line.push_back({0, c + (1.0 + 0.1 * i) * a, *camera::project(p.models[0], c + a), 0.1});
  EXPECT_FALSE(fit_body_pose(p.models, line, 2.0, &why));
  EXPECT_NE(why.find("do not determine"), std::string::npos) << why;
  auto obs = observe(p, 0, 1);
  obs.resize(5);
  EXPECT_FALSE(fit_body_pose(p.models, obs, 2.0, &why));
  EXPECT_NE(why.find("fewer than six"), std::string::npos) << why;
  obs = observe(p, 0, 1);
  obs[3].camera = 2;
  EXPECT_FALSE(fit_body_pose(p.models, obs, 2.0, &why));
  EXPECT_NE(why.find("out of range"), std::string::npos) << why;
  obs[3].camera = 0;
  obs[4].q[0] = std::nan("");
  EXPECT_FALSE(fit_body_pose(p.models, obs, 2.0, &why));
  EXPECT_NE(why.find("not finite"), std::string::npos) << why;
}

}  // namespace
}  // namespace mastsim::calib
