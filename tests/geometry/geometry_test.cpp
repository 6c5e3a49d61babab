#include <gtest/gtest.h>

#include <random>

#include "geometry/rigid.hpp"
#include "geometry/triangulate.hpp"

namespace mastsim::geometry {
namespace {

TEST(Rotation, QuaternionMatchesJplRotq) {
  // A quarter turn about z: (w, z) = (cos 45°, sin 45°) maps x to y.
  Mat3d r;
  ASSERT_TRUE(rotation_from_quaternion_wxyz(std::sqrt(0.5), 0, 0, std::sqrt(0.5), r));
  EXPECT_LT((r * Vec3d::UnitX() - Vec3d::UnitY()).norm(), 1e-15);
  EXPECT_LT((r - rot_z(M_PI / 2)).norm(), 1e-15);
  // Not normalised on input: scaled the same.
  Mat3d r2;
  ASSERT_TRUE(rotation_from_quaternion_wxyz(2 * std::sqrt(0.5), 0, 0, 2 * std::sqrt(0.5), r2));
  EXPECT_LT((r - r2).norm(), 1e-15);
  EXPECT_FALSE(rotation_from_quaternion_wxyz(0, 0, 0, 0, r2));
  EXPECT_FALSE(rotation_from_quaternion_wxyz(NAN, 0, 0, 1, r2));
}

TEST(Rotation, VectorFormIsRodrigues) {
  const Vec3d axis = Vec3d(1, -2, 0.5).normalized();
  EXPECT_LT((rotation_from_vector(0.7 * axis) - Eigen::AngleAxisd(0.7, axis).toRotationMatrix()).norm(), 1e-15);
  EXPECT_EQ(rotation_from_vector(Vec3d::Zero()), Mat3d::Identity());
}

TEST(Rigid, ComposesRightToLeftAndInverts) {
  const Rigid3 b_from_c{rot_x(0.3), Vec3d(1, 2, 3)};
  const Rigid3 a_from_b{rot_z(-1.1), Vec3d(-4, 0.5, 2)};
  const Vec3d p_in_c(0.2, -0.7, 5);
  const Rigid3 a_from_c = a_from_b * b_from_c;
  EXPECT_LT((a_from_c * p_in_c - a_from_b * (b_from_c * p_in_c)).norm(), 1e-14);
  EXPECT_LT((a_from_c.inverse() * (a_from_c * p_in_c) - p_in_c).norm(), 1e-14);
}

TEST(Triangulate, MidpointOfSkewRays) {
  const Vec3d target(3, 1, -2);
  const Vec3d o0(0, 0, 0), o1(0, 0.3, 0);
  // Rays to the target, the second nudged 1 mm off it perpendicular to both rays.
  const Vec3d d0 = target - o0, d1 = target - o1;
  const Vec3d n = d0.cross(d1).normalized();
  const auto r = triangulate_midpoint(o0, d0, o1 + 1e-3 * n, d1);
  ASSERT_TRUE(r);
  EXPECT_LT((r->point - (target + 0.5e-3 * n)).norm(), 1e-12);
  EXPECT_NEAR(r->gap, 1e-3, 1e-12);
  EXPECT_NEAR(r->range0, d0.norm(), 1e-9);
  // Parallel rays, and a point behind a camera, give no value.
  EXPECT_FALSE(triangulate_midpoint(o0, d0, o1, d0));
  EXPECT_FALSE(triangulate_midpoint(o0, -d0, o1, -d1));
}

TEST(AbsoluteOrientation, RecoversTheTransformAndResidual) {
  std::mt19937_64 rng(5);
  std::normal_distribution<double> n(0, 1);
  const Rigid3 truth{Eigen::AngleAxisd(0.8, Vec3d(0.2, 1, -0.4).normalized()).toRotationMatrix(), Vec3d(10, -3, 1)};
  std::vector<Vec3d> from, to;
  for (int i = 0; i < 4; ++i) {
    from.emplace_back(n(rng) * 0.3, n(rng) * 0.3, n(rng) * 0.3);
    to.push_back(truth * from.back());
  }
  const auto fit = absolute_orientation(from, to);
  ASSERT_TRUE(fit);
  EXPECT_LT((fit->to_from_from.rotation - truth.rotation).norm(), 1e-12);
  EXPECT_LT((fit->to_from_from.translation - truth.translation).norm(), 1e-12);
  EXPECT_LT(fit->rms_residual, 1e-12);
  // Collinear points leave a rotation free.
  std::vector<Vec3d> line = {Vec3d(0, 0, 0), Vec3d(1, 0, 0), Vec3d(2, 0, 0)};
  EXPECT_FALSE(absolute_orientation(line, line));
  EXPECT_FALSE(absolute_orientation({Vec3d::Zero(), Vec3d::UnitX()}, {Vec3d::Zero(), Vec3d::UnitX()}));
}

}  // namespace
}  // namespace mastsim::geometry
