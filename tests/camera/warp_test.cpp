// Linearisation and stereo rectification.
#include <gtest/gtest.h>

#include "camera/internal.hpp"
#include "camera/move.hpp"
#include "camera/warp.hpp"
#include "tests/camera/test_util.hpp"

namespace mastsim::camera {
namespace {

using testing::all_kinds;
using testing::kind_label;

// A stereo partner: the same kind of camera, `baseline` metres along the left camera's rows,
// with its own random intrinsics and an orientation up to ~1° different.
CameraModel partner(std::mt19937_64& rng, const CameraModel& left, const testing::KindCase& kc,
                    double baseline) {
  RandomModelSpec spec{kc.kind, kc.type};
  spec.width = left.width;
  CameraModel r = random_model(rng, spec);
  // Re-aim it: rotate so its A matches the left A, then a small random turn.
  const Mat3d align = Eigen::Quaterniond::FromTwoVectors(r.a(), left.a()).toRotationMatrix();
  std::normal_distribution<double> n(0, 0.01);
  const Mat3d wiggle = geometry::rotation_from_vector(Vec3d(n(rng), n(rng), n(rng)));
  // Roll about A so its rows run like the left camera's.
  const InternalParams il = internal_params(left.a(), left.h(), left.v());
  const Vec3d a = align * r.a();
  const InternalParams ir = internal_params(r.a(), r.h(), r.v());
  const Vec3d hr = align * ir.h_prime;
  const double roll = std::atan2(hr.cross(il.h_prime).dot(a), hr.dot(il.h_prime));
  const Mat3d rot = wiggle * Eigen::AngleAxisd(roll, a).toRotationMatrix() * align;
  const Vec3d c = left.c() + baseline * il.h_prime;
  return move_model(r, {rot, c - rot * r.c()});
}

TEST(Rectify, EpipolarLinesAreImageRows) {
  std::mt19937_64 rng(31);
  for (const auto& kc : all_kinds()) {
    for (int i = 0; i < 12; ++i) {
      const CameraModel l = random_model(rng, {kc.kind, kc.type});
      const CameraModel r = partner(rng, l, kc, 0.1 + 0.02 * i);
      std::pair<CameraModel, CameraModel> pair;
      try {
        pair = rectify(l, r);
      } catch (const std::exception& ex) {
        FAIL() << kind_label(kc.kind, kc.type) << " pair " << i << ": " << ex.what();
      }
      const auto& [rl, rr] = pair;
      ASSERT_EQ(rl.kind(), ModelKind::cahv);
      EXPECT_EQ(rl.a(), rr.a());
      EXPECT_EQ(rl.h(), rr.h());
      EXPECT_EQ(rl.v(), rr.v());
      EXPECT_EQ(rl.c(), l.c());
      EXPECT_EQ(rr.c(), r.c());
      std::uniform_real_distribution<double> ux(0, rl.width - 1), uy(0, rl.height - 1), ur(0.5, 50);
      double worst = 0;
      for (int k = 0; k < 200; ++k) {
        const auto ray = unproject(rl, Vec2d(ux(rng), uy(rng)));
        ASSERT_TRUE(ray);
        const Vec3d p = ray->origin + ur(rng) * ray->direction;
        const auto ql = project(rl, p), qr = project(rr, p);
        ASSERT_TRUE(ql && qr);
        worst = std::max(worst, std::abs(ql->y() - qr->y()));
        EXPECT_LE(qr->x(), ql->x() + 1e-6);  // the right camera sees the point further left
      }
      EXPECT_LT(worst, 1e-6) << kind_label(kc.kind, kc.type) << " pair " << i;
      // Rectified axes are orthogonal (no skew) and the image is upright like the input.
      const InternalParams ip = internal_params(rl.a(), rl.h(), rl.v());
      EXPECT_NEAR(ip.theta, -kPi / 2, 1e-12);
      EXPECT_GT(ip.h_prime.dot(internal_params(l.a(), l.h(), l.v()).h_prime), 0.9);
    }
  }
}

TEST(Linearize, MinFovOutputSeesOnlyThroughTheInputImage) {
  std::mt19937_64 rng(41);
  for (const auto& kc : all_kinds()) {
    for (int i = 0; i < 10; ++i) {
      const CameraModel m = random_model(rng, {kc.kind, kc.type});
      const CameraModel lin = linearize(m);
      ASSERT_EQ(lin.kind(), ModelKind::cahv);
      EXPECT_EQ(lin.c(), m.c());
      EXPECT_EQ(lin.width, m.width);
      // Every output edge pixel's ray falls inside the input image (up to kEdgePx: the limits come
      // from edge pixels one apart, and a distorted edge can bulge slightly between them).
      constexpr double kEdgePx = 1e-3;
      double max_x = -1e9, min_x = 1e9;
      const int w = lin.width, h = lin.height;
      for (int k = 0; k < w; k += 7) {
        for (const double y : {0.0, h - 1.0}) {
          const auto ray = unproject(lin, Vec2d(k, y));
          ASSERT_TRUE(ray);
          const auto q = project(m, Vec3d(ray->origin + 1e7 * ray->direction));  // far: no pupil parallax
          ASSERT_TRUE(q) << kind_label(kc.kind, kc.type);
          EXPECT_GT(q->y(), -kEdgePx);
          EXPECT_LT(q->y(), m.height - 1 + kEdgePx);
        }
      }
      for (int k = 0; k < h; k += 7) {
        for (const double x : {0.0, w - 1.0}) {
          const auto ray = unproject(lin, Vec2d(x, k));
          ASSERT_TRUE(ray);
          const auto q = project(m, Vec3d(ray->origin + 1e7 * ray->direction));  // far: no pupil parallax
          ASSERT_TRUE(q);
          EXPECT_GT(q->x(), -kEdgePx);
          EXPECT_LT(q->x(), m.width - 1 + kEdgePx);
          max_x = std::max(max_x, q->x());
          min_x = std::min(min_x, q->x());
        }
      }
      // The narrowest row touches an input edge: the output is as wide as it can be.
      EXPECT_TRUE(min_x < 1.0 || max_x > m.width - 2.0) << kind_label(kc.kind, kc.type);
    }
  }
}

TEST(Rectify, RejectsCoincidentCentres) {
  std::mt19937_64 rng(1);
  const CameraModel m = random_model(rng, {ModelKind::cahvor});
  EXPECT_THROW(rectify(m, m), std::invalid_argument);
}

}  // namespace
}  // namespace mastsim::camera
