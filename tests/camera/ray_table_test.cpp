#include <gtest/gtest.h>

#include "camera/ray_table.hpp"
#include "tests/camera/test_util.hpp"

namespace mastsim::camera {
namespace {

// Stated accuracy of the ray table (docs/camera.md). CAHV uses the exact ray field. CAHVOR and
// CAHVORE interpolate smooth 1-D functions by cubic Hermite on 4096 intervals, whose error
// (h⁴/384 · |f''''|) is far below double-precision rounding of the projection at f = 4000 px,
// about 1e-11 px; the bound leaves room for that rounding.
constexpr double kTableCahvPx = 1e-9;
constexpr double kTablePx = 1e-9;

TEST(RayTable, StatedErrorHoldsForEveryKind) {
  std::mt19937_64 rng(12);
  for (const auto& kc : testing::all_kinds()) {
    double worst = 0;
    for (int i = 0; i < 4; ++i) {
      CameraModel m = random_model(rng, {kc.kind, kc.type});
      const RayTable table(m);
      const RayTable::Error e = table.measure_error(3);
      EXPECT_GT(e.samples, 1000);
      worst = std::max(worst, e.max_pixel);
      // Random sub-pixel points against exact unprojection.
      for (const Vec2d& q : testing::image_samples(m, rng, 9, 300)) {
        Ray t;
        ASSERT_TRUE(table.lookup(q.x(), q.y(), t));
        const auto exact = unproject(m, q);
        ASSERT_TRUE(exact);
        const auto back = project(m, Vec3d(t.origin + 10.0 * t.direction));
        ASSERT_TRUE(back);
        worst = std::max(worst, (*back - q).norm());
        // The unnormalised ray is the same ray.
        Ray u;
        ASSERT_TRUE(table.lookup_unnormalized(q.x(), q.y(), u));
        EXPECT_EQ(u.origin, t.origin);
        EXPECT_LT((u.direction.normalized() - t.direction).norm(), 1e-15);
      }
    }
    const double bound = kc.kind == ModelKind::cahv ? kTableCahvPx : kTablePx;
    EXPECT_LT(worst, bound) << testing::kind_label(kc.kind, kc.type);
    RecordProperty(std::string("table_px_") + testing::kind_label(kc.kind, kc.type), std::to_string(worst));
    std::printf("ray table %-9s worst %.3g px\n", testing::kind_label(kc.kind, kc.type), worst);
  }
}

TEST(RayTable, OutsideTheTableFallsBackToExact) {
  std::mt19937_64 rng(1);
  const CameraModel m = random_model(rng, {ModelKind::cahvor});
  const RayTable table(m, 2);
  Ray r;
  // Beyond the padded image the table falls back to exact unprojection.
  ASSERT_TRUE(table.lookup(-40, m.height + 40.0, r));
  const auto exact = unproject(m, Vec2d(-40, m.height + 40.0));
  ASSERT_TRUE(exact);
  EXPECT_LT((r.direction - exact->direction).norm(), 1e-15);
  EXPECT_FALSE(table.lookup(std::nan(""), 0, r));
}

}  // namespace
}  // namespace mastsim::camera
