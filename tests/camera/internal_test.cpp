#include <gtest/gtest.h>

#include "camera/internal.hpp"
#include "tests/camera/test_util.hpp"

namespace mastsim::camera {
namespace {

TEST(Internal, MatchesTheConstructionOfRandomModels) {
  // An unskewed model built from hs, hc, vs, vc and orthonormal axes gives them back.
  const Mat3d r = Eigen::AngleAxisd(0.3, Vec3d(1, 2, 3).normalized()).toRotationMatrix();
  const Vec3d hp = r.col(0), vp = r.col(1), a = r.col(2);
  const InternalParams ip = internal_params(a, 1200 * hp + 515 * a, 1201 * vp + 380 * a);
  EXPECT_NEAR(ip.hs, 1200, 1e-9);
  EXPECT_NEAR(ip.hc, 515, 1e-9);
  EXPECT_NEAR(ip.vs, 1201, 1e-9);
  EXPECT_NEAR(ip.vc, 380, 1e-9);
  EXPECT_NEAR(ip.theta, -kPi / 2, 1e-14);  // orthogonal right-handed model
  EXPECT_LT((ip.h_prime - hp).norm(), 1e-14);
  EXPECT_LT((ip.v_prime - vp).norm(), 1e-14);
}

TEST(Internal, ThetaMeasuresSkew) {
  std::mt19937_64 rng(2);
  for (int i = 0; i < 50; ++i) {
    const CameraModel m = random_model(rng, {ModelKind::cahv});
    const InternalParams ip = internal_params(m.a(), m.h(), m.v());
    EXPECT_NEAR(ip.h_prime.dot(ip.v_prime), std::cos(ip.theta), 1e-14);
    EXPECT_LT(std::abs(ip.theta + kPi / 2), 0.05 * kPi / 180 + 1e-12);
  }
}

TEST(Internal, KrtRoundTrip) {
  std::mt19937_64 rng(3);
  for (int i = 0; i < 100; ++i) {
    const auto m = std::get<Cahv<double>>(random_model(rng, {ModelKind::cahv}).params);
    const PinholeKRt krt = krt_from_cahv(m);
    EXPECT_LT((krt.r * krt.r.transpose() - Mat3d::Identity()).norm(), 1e-14);
    EXPECT_GT(krt.r.determinant(), 0);
    EXPECT_EQ(krt.k(1, 0), 0);
    const Cahv<double> back = cahv_from_krt(krt);
    EXPECT_LT((back.c - m.c).norm(), 1e-12);
    EXPECT_LT((back.a - m.a).norm(), 1e-14);
    EXPECT_LT((back.h - m.h).norm(), 1e-11 * m.h.norm());
    EXPECT_LT((back.v - m.v).norm(), 1e-11 * m.v.norm());
    // Same pixels through K[R|t] as through CAHV.
    const Vec3d p = m.c + 5 * m.a + Vec3d(0.3, -0.2, 0.1);
    const Vec3d pc = krt.k * (krt.r * p + krt.t);
    const auto q = project(m, p);
    ASSERT_TRUE(q);
    EXPECT_LT((Vec2d(pc.x() / pc.z(), pc.y() / pc.z()) - *q).norm(), 1e-9);
  }
}

}  // namespace
}  // namespace mastsim::camera
