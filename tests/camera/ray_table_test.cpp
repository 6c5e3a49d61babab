#include <gtest/gtest.h>

#include <filesystem>

#include "camera/model_file.hpp"
#include "camera/ray_table.hpp"
#include "tests/camera/test_util.hpp"

namespace mastsim::camera {
namespace {

// Stated accuracy of the ray table (camera/ray_table.hpp, docs/camera.md): table vs exact
// unprojection within 1e-6 px of reprojection and 1e-9 rad of direction. The interpolation error
// of the quadratic per interval is h³/6·|f‴|·max|f(f - 1/2)(f - 1)| = h³|f‴|/124 on 4096
// intervals: a few 1e-13 in P and Q for the strongest random distortions, measured up to 2e-13
// rad and 2e-10 px, so the bounds hold with a margin of 1e3-1e4 and still catch any real error
// (a wrong channel or interval is orders of magnitude larger).
constexpr double kTablePx = 1e-6;
constexpr double kTableRad = 1e-9;
// The pupil shift S is in metres and at most a few cm: the same relative accuracy.
constexpr double kTableOriginM = 1e-9;
// Unit directions: a ray caster's depth is tfar·|direction|, so this is its relative error; 1e-10
// is 1e-8 m at 100 m, far below the renderer's float rays (6e-8). The interpolated normalisation
// g is good to a few 1e-12 (measured 3e-12).
constexpr double kUnitError = 1e-10;

void expect_within_stated(const RayTable::Error& e, const std::string& label) {
  EXPECT_LT(e.max_pixel, kTablePx) << label;
  EXPECT_LT(e.max_direction_rad, kTableRad) << label;
  EXPECT_LT(e.max_origin_m, kTableOriginM) << label;
  EXPECT_LT(e.max_unit_error, kUnitError) << label;
}

TEST(RayTable, StatedErrorHoldsForEveryKind) {
  std::mt19937_64 rng(12);
  for (const auto& kc : testing::all_kinds()) {
    const std::string label = testing::kind_label(kc.kind, kc.type);
    RayTable::Error worst;
    double worst_truth = 0;
    for (int i = 0; i < 6; ++i) {
      CameraModel m = random_model(rng, {kc.kind, kc.type});
      const RayTable table(m);
      const RayTable::Error e = table.measure_error(3);
      EXPECT_GT(e.samples, 1000);
      expect_within_stated(e, label);
      worst.max_pixel = std::max(worst.max_pixel, e.max_pixel);
      worst.max_direction_rad = std::max(worst.max_direction_rad, e.max_direction_rad);
      worst.max_origin_m = std::max(worst.max_origin_m, e.max_origin_m);
      worst.max_unit_error = std::max(worst.max_unit_error, e.max_unit_error);
      // Against the truth itself: a point on the table's ray projects back to the pixel, over a
      // grid reaching the image's outer corners and random sub-pixel positions.
      for (const Vec2d& q : testing::image_samples(m, rng, 9, 300)) {
        Ray t;
        ASSERT_TRUE(table.lookup(q.x(), q.y(), t));
        const auto back = project(m, Vec3d(t.origin + 10.0 * t.direction));
        ASSERT_TRUE(back);
        worst_truth = std::max(worst_truth, (*back - q).norm());
        // The unnormalised ray is the same ray (to rounding of the normalisation, for CAHV).
        Ray u;
        ASSERT_TRUE(table.lookup_unnormalized(q.x(), q.y(), u));
        EXPECT_EQ(u.origin, t.origin);
        EXPECT_LT(u.direction.cross(t.direction).norm() / u.direction.norm(), 1e-15);
        EXPECT_GT(u.direction.dot(t.direction), 0);
      }
    }
    // The exact round trip adds its own 1e-12 px or so (docs/camera.md).
    EXPECT_LT(worst_truth, kTablePx) << label;
    RecordProperty("table_px_" + label, std::to_string(worst.max_pixel));
    std::printf("ray table %-9s vs exact: %.2g px %.2g rad %.2g m, |d|-1 %.2g; vs truth %.2g px\n",
                label.c_str(), worst.max_pixel, worst.max_direction_rad, worst.max_origin_m,
                worst.max_unit_error, worst_truth);
  }
}

TEST(RayTable, StatedErrorHoldsForFlightModels) {
  // Real models: skewed, |A| and |O| up to 4e-4 from 1 (the table's normalisation g covers a
  // non-unit O exactly), CAHVORE fish-eyes with pupil terms, C up to 3.4e6 m from the origin.
  const std::filesystem::path dir = std::filesystem::path(MASTSIM_SOURCE_DIR) / "data/flight-models";
  int files = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    const auto ext = entry.path().extension();
    if (ext != ".cahvor" && ext != ".cahvore") continue;
    ++files;
    const CameraModel m = read_model_file(entry.path());
    const RayTable table(m);
    // About 60 000 samples per model.
    const int stride = std::max(1, static_cast<int>(std::sqrt(2.0 * m.width * m.height / 6e4)));
    const RayTable::Error e = table.measure_error(stride);
    EXPECT_GT(e.samples, 10000) << entry.path();
    // A far C (the LCAM EDL model sits 3.4e6 m from its frame's origin, where doubles are 4.7e-10
    // m apart) rounds both origins C + S·O, table and exact, to neighbouring doubles whenever S
    // differs in the last bits: allow two of those steps, and what they move a point at 1 m in
    // the image (at most |H| px per metre).
    const double rounding_m = 2 * 2.2e-16 * m.c().norm();
    EXPECT_LT(e.max_pixel, kTablePx + rounding_m * m.h().norm()) << entry.path();
    EXPECT_LT(e.max_direction_rad, kTableRad) << entry.path();
    EXPECT_LT(e.max_origin_m, kTableOriginM + rounding_m) << entry.path();
    EXPECT_LT(e.max_unit_error, kUnitError) << entry.path();
    std::printf("ray table %-40s %.2g px %.2g rad %.2g m\n", entry.path().filename().c_str(), e.max_pixel,
                e.max_direction_rad, e.max_origin_m);
  }
  EXPECT_GE(files, 20);
}

TEST(RayTable, ErrorShrinksAsTheCubeOfTheInterval) {
  // The error is the quadratic's interpolation error, not something else: 8 times more
  // intervals make it about 8³ = 512 times smaller (at least 250, for the part of the fine
  // table's error that is rounding).
  std::mt19937_64 rng(5);
  for (const auto& kc : testing::all_kinds()) {
    if (kc.kind == ModelKind::cahv) continue;
    const CameraModel m = random_model(rng, {kc.kind, kc.type});
    const double coarse = RayTable(m, 2.0, 32).measure_error(7).max_direction_rad;
    const double fine = RayTable(m, 2.0, 256).measure_error(7).max_direction_rad;
    EXPECT_GT(coarse, 250 * fine) << testing::kind_label(kc.kind, kc.type);
    EXPECT_LT(fine, kTableRad) << testing::kind_label(kc.kind, kc.type);
  }
}

TEST(RayTable, OutsideTheTableFallsBackToExact) {
  std::mt19937_64 rng(1);
  for (const auto& kc : testing::all_kinds()) {
    const CameraModel m = random_model(rng, {kc.kind, kc.type});
    const RayTable table(m, 2);
    Ray r;
    // Beyond the padded image the table falls back to exact unprojection.
    const Vec2d q(-40, m.height + 40.0);
    ASSERT_TRUE(table.lookup(q.x(), q.y(), r));
    const auto exact = unproject(m, q);
    ASSERT_TRUE(exact);
    EXPECT_LT((r.direction - exact->direction).norm(), 1e-15);
    EXPECT_LT((r.origin - exact->origin).norm(), 1e-15);
    EXPECT_FALSE(table.lookup(std::nan(""), 0, r));
    EXPECT_FALSE(table.lookup_unnormalized(0, std::nan(""), r));
  }
}

}  // namespace
}  // namespace mastsim::camera
