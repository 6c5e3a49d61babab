// A true lens beyond its JPL model: Brown–Conrady decentering (camera::Decentering) applied to the
// model's image, checked against the formula written out here from the model's vectors, its
// inverse, the ray table built on it, and a model file that says it cannot hold it.
#include <gtest/gtest.h>

#include <random>

#include "camera/camera_model.hpp"
#include "camera/model_file.hpp"
#include "camera/move.hpp"
#include "camera/ray_table.hpp"
#include "geometry/rotation.hpp"
#include "tests/camera/test_util.hpp"

namespace mastsim::camera {
namespace {

using testing::all_kinds;
using testing::image_samples;
using testing::kind_label;

// Larger than rocky8's σ (2e-4), so the offsets are several pixels at a wide lens's corner.
constexpr Decentering kLens{6e-4, -4e-4};

// The offset written out independently: normalised coordinates from C, A, H, V (hc = A·H,
// hs = |A×H|; cahvor.md §2), OpenCV's tangential terms, back to pixels.
Vec2d expected_image(const CameraModel& m, const Vec2d& q, const Decentering& d) {
  const double hc = m.a().dot(m.h()), vc = m.a().dot(m.v());
  const double hs = m.a().cross(m.h()).norm(), vs = m.a().cross(m.v()).norm();
  const double x = (q.x() - hc) / hs, y = (q.y() - vc) / vs, r2 = x * x + y * y;
  const double dx = 2 * d.p1 * x * y + d.p2 * (r2 + 2 * x * x);
  const double dy = d.p1 * (r2 + 2 * y * y) + 2 * d.p2 * x * y;
  return {q.x() + hs * dx, q.y() + vs * dy};
}

TEST(Decentering, ProjectAddsTheBrownConradyOffset) {
  std::mt19937_64 rng(20261225);
  for (const auto& kc : all_kinds()) {
    double largest = 0;
    for (int i = 0; i < 20; ++i) {
      const CameraModel plain = random_model(rng, {kc.kind, kc.type});
      CameraModel lens = plain;
      lens.decentering = kLens;
      for (const Vec2d& q : image_samples(plain, rng)) {
        const auto ray = unproject(plain, q);
        ASSERT_TRUE(ray);
        const Vec3d p = ray->origin + 5.0 * ray->direction;
        const auto with = project(lens, p);
        ASSERT_TRUE(with) << kind_label(kc.kind, kc.type);
        // Rounding only: the two computations differ in the order of a few operations on
        // coordinates of up to a few thousand pixels.
        EXPECT_LT((*with - expected_image(plain, q, kLens)).norm(), 1e-9) << kind_label(kc.kind, kc.type) << " " << q.transpose();
        largest = std::max(largest, (*with - q).norm());
      }
    }
    // The term is not negligible: at the corners it moves the image by pixels.
    EXPECT_GT(largest, 0.5) << kind_label(kc.kind, kc.type);
  }
}

TEST(Decentering, UnprojectInvertsItOverTheWholeImage) {
  std::mt19937_64 rng(12);
  for (const auto& kc : all_kinds()) {
    int checked = 0;
    for (int i = 0; i < 20; ++i) {
      CameraModel m = random_model(rng, {kc.kind, kc.type});
      m.decentering = kLens;
      CameraModel plain = m;
      plain.decentering = {};
      for (const Vec2d& q : image_samples(m, rng)) {
        const auto u = undecenter(m, q);
        ASSERT_TRUE(u) << kind_label(kc.kind, kc.type) << " " << q.transpose();
        EXPECT_LT((decenter(m, *u) - q).norm(), 1e-9);
        // A few random models fold over at their outermost pixels and have no ray there (and so
        // none through the lens either).
        const auto ray = unproject(m, q);
        EXPECT_EQ(ray.has_value(), unproject(plain, *u).has_value());
        if (!ray) continue;
        for (const double range : {0.5, 3.0, 20.0}) {
          const auto back = project(m, Vec3d(ray->origin + range * ray->direction));
          ASSERT_TRUE(back);
          // Newton's stop (a few ulps) and the model's own round trip (1e-8 px, models_test).
          EXPECT_LT((*back - q).norm(), 1e-8) << kind_label(kc.kind, kc.type) << " " << q.transpose() << " at " << range;
        }
        ++checked;
      }
      // The principal point does not move: both terms vanish at x = y = 0.
      const double hc = m.a().dot(m.h()), vc = m.a().dot(m.v());
      EXPECT_EQ(decenter(m, Vec2d(hc, vc)), Vec2d(hc, vc));
    }
    EXPECT_GT(checked, 20 * 300) << kind_label(kc.kind, kc.type);
  }
}

TEST(Decentering, MovingTheCameraKeepsItsLens) {
  std::mt19937_64 rng(3);
  CameraModel m = random_model(rng, {ModelKind::cahvor, 0});
  m.decentering = kLens;
  const geometry::Rigid3 t{geometry::rot_z(0.4) * geometry::rot_x(-0.2), Vec3d(1.0, -2.0, 0.5)};
  const CameraModel moved = move_model(m, t);
  EXPECT_EQ(moved.decentering.p1, kLens.p1);
  EXPECT_EQ(moved.decentering.p2, kLens.p2);
  for (const Vec2d& q : image_samples(m, rng, 5, 0)) {
    const auto ray = unproject(m, q);
    ASSERT_TRUE(ray);
    const auto back = project(moved, t * Vec3d(ray->origin + 4.0 * ray->direction));
    ASSERT_TRUE(back);
    EXPECT_LT((*back - q).norm(), 1e-8);
  }
}

TEST(Decentering, TheRayTableRendersThroughIt) {
  std::mt19937_64 rng(5);
  for (const auto& kc : all_kinds()) {
    CameraModel m = random_model(rng, {kc.kind, kc.type});
    m.decentering = kLens;
    const RayTable table(m);
    for (const Vec2d& q : image_samples(m, rng, 9, 100)) {
      Ray t;
      ASSERT_TRUE(table.lookup(q.x(), q.y(), t));
      const auto back = project(m, Vec3d(t.origin + 10.0 * t.direction));
      ASSERT_TRUE(back);
      // The table's stated interpolation error (ray_table_test's kTablePx).
      EXPECT_LT((*back - q).norm(), 1e-6) << kind_label(kc.kind, kc.type) << " " << q.transpose();
    }
  }
}

TEST(Decentering, AModelFileSaysItCannotHoldIt) {
  std::mt19937_64 rng(8);
  CameraModel m = random_model(rng, {ModelKind::cahvor, 0});
  m.decentering = kLens;
  const std::string text = format_model(m);
  EXPECT_NE(text.find("Brown-Conrady decentering"), std::string::npos) << text;
  const CameraModel back = parse_model(text, "lens.cahvor");
  EXPECT_FALSE(back.decentering.active());
  CameraModel plain = m;
  plain.decentering = {};
  EXPECT_EQ(format_model(back), format_model(plain));
}

}  // namespace
}  // namespace mastsim::camera
