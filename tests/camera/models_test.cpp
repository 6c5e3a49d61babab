// Property tests of CAHV / CAHVOR / CAHVORE over many random realistic models, and the worked
// example of docs/ref/cahvor.md §7.2.
#include <gtest/gtest.h>

#include "camera/cahvore.hpp"
#include "camera/camera_model.hpp"
#include "camera/model_file.hpp"
#include "camera/move.hpp"
#include "tests/camera/test_util.hpp"

namespace mastsim::camera {
namespace {

using testing::all_kinds;
using testing::image_samples;
using testing::kind_label;

// Round trip tolerance of the issue: Newton converges quadratically past JPL's 1e-8 stop, so the
// remaining error is rounding (about 1e-11 px at f = 4000 px and ranges up to 100 m).
constexpr double kRoundTripPx = 1e-8;
constexpr int kModelsPerKind = 60;

TEST(CahvorExample, ProjectsTheReferencePoints) {
  // cahvor.md §7.2: the three points are 7 m along the rays of pixels (0,0), (511.5,511.5) and
  // (1023,1023), rounded to 1e-9 m; the reference prints their projections to 1e-10 px.
  const CameraModel m = parse_model(R"(Model = CAHVOR = perspective, distortion
Dimensions = 1024 1024
C =     0.660199541893     0.448264134476    -1.993681634521
A =    -0.428796634862     0.893277374499    -0.134866519713
H = -2366.089988898845  -559.386785665605   -97.557760446182
V =  -376.140003292240   721.660028069208  2305.373580224866
O =    -0.445168604224     0.885690514715    -0.131822706530
R =     0.001982001134     0.148125841082     0.085275674363
)", "example");
  const struct {
    Vec3d p;
    Vec2d q;
  } proj[] = {{{-0.804530209, 6.916837276, -4.232459932}, {0.0000001369, -0.0000001140}},
              {{-2.300946861, 6.727531403, -2.889457582}, {511.4999999850, 511.5000000122}},
              {{-3.557519879, 6.010212743, -1.468733484}, {1023.0000001051, 1022.9999999769}}};
  for (const auto& c : proj) {
    const auto q = project(m, c.p);
    ASSERT_TRUE(q);
    EXPECT_NEAR(q->x(), c.q.x(), 1e-9);  // the reference's last printed digit
    EXPECT_NEAR(q->y(), c.q.y(), 1e-9);
  }
  const struct {
    Vec2d q;
    Vec3d d;
  } unproj[] = {{{0, 0}, {-0.209247107233604, 0.924081877427885, -0.319825471036509}},
                {{511.5, 511.5}, {-0.423020914717231, 0.897038181241890, -0.127967992506095}},
                {{1023, 1023}, {-0.602531345821252, 0.794564086972512, 0.074992592943366}}};
  for (const auto& c : unproj) {
    const auto r = unproject(m, c.q);
    ASSERT_TRUE(r);
    // 15 printed digits; the two ports differ in the last one or two (about 1e-13).
    EXPECT_LT((r->direction - c.d).norm(), 5e-13);
    EXPECT_EQ(r->origin, m.c());
  }
}

TEST(Models, ProjectUnprojectRoundTripOverTheWholeImage) {
  std::mt19937_64 rng(20261213);
  for (const auto& kc : all_kinds()) {
    double worst = 0;
    for (int i = 0; i < kModelsPerKind; ++i) {
      const CameraModel m = random_model(rng, {kc.kind, kc.type});
      for (const Vec2d& q : image_samples(m, rng)) {
        const auto ray = unproject(m, q);
        ASSERT_TRUE(ray) << kind_label(kc.kind, kc.type) << " model " << i << " pixel " << q.transpose();
        EXPECT_NEAR(ray->direction.norm(), 1.0, 1e-14);
        // Non-central CAHVORE: every point along the ray lands on q (ranges past 0.1 m, where
        // realistic models are single-valued; cahvor.md §4.2).
        for (const double range : {0.5, 3.0, 20.0, 100.0}) {
          const auto back = project(m, Vec3d(ray->origin + range * ray->direction));
          ASSERT_TRUE(back) << kind_label(kc.kind, kc.type) << " model " << i << " range " << range;
          const double err = (*back - q).norm();
          worst = std::max(worst, err);
          EXPECT_LT(err, kRoundTripPx) << kind_label(kc.kind, kc.type) << " model " << i
                                       << " pixel " << q.transpose() << " range " << range;
        }
      }
    }
    RecordProperty(std::string("worst_px_") + kind_label(kc.kind, kc.type), std::to_string(worst));
  }
}

TEST(Models, PupilMovesTheRayOrigin) {
  std::mt19937_64 rng(7);
  const CameraModel m = random_model(rng, {ModelKind::cahvore, 2});
  const auto& e = std::get<Cahvore<double>>(m.params);
  // Far off axis the origin is C + s(θ)O with s from the pupil polynomial.
  const auto ray = unproject(m, Vec2d(0, 0));
  ASSERT_TRUE(ray);
  const double theta = std::acos(std::clamp(ray->direction.dot(e.o.normalized()), -1.0, 1.0));
  const Vec3d shift = ray->origin - e.c;
  EXPECT_GT(shift.norm(), 1e-5);
  EXPECT_LT((shift - cahvore_pupil_shift(theta, e.e) * e.o).norm(), 1e-9);
  // On the axis it stays at C.
  const auto centre = unproject(m, Vec2d(e.o.dot(e.h) / e.o.dot(e.a), e.o.dot(e.v) / e.o.dot(e.a)));
  ASSERT_TRUE(centre);
  EXPECT_LT((centre->origin - e.c).norm(), 1e-9);
}

TEST(Models, CahvoreType1WithoutPupilEqualsCahvor) {
  // cahvor.md §4.2: for L = 1 and E = 0, ζ' = ζ and χ² = τ, so CAHVORE1 is CAHVOR.
  std::mt19937_64 rng(11);
  for (int i = 0; i < 20; ++i) {
    const CameraModel m = random_model(rng, {ModelKind::cahvore, 1, true, false});
    const auto& e = std::get<Cahvore<double>>(m.params);
    const Cahvor<double> r{e.c, e.a, e.h, e.v, e.o, e.r};
    for (const Vec2d& q : image_samples(m, rng, 5, 8)) {
      const auto ray = unproject(m, q);
      ASSERT_TRUE(ray);
      const Vec3d p = ray->origin + 10.0 * ray->direction;
      const auto a = project(e, p), b = project(r, p);
      ASSERT_TRUE(a && b);
      EXPECT_LT((*a - *b).norm(), 1e-9);
    }
  }
}

TEST(Models, PointsBehindTheCameraHaveNoImage) {
  std::mt19937_64 rng(3);
  for (const auto& kc : all_kinds()) {
    // A fish-eye with pupil terms has several θ roots for points far behind it (cahvor.md §4.2):
    // test the behind-the-lens cases without them.
    const CameraModel m = random_model(rng, {kc.kind, kc.type, true, false});
    const Vec3d behind = m.c() - 5.0 * m.a();
    if (kc.kind == ModelKind::cahvore && kc.type != 1) {
      // A fish-eye with L < 1 images points past 90° from O (as cmod does), but not θ = π.
      const Vec3d o = std::get<Cahvore<double>>(m.params).o;
      EXPECT_FALSE(project(m, Vec3d(m.c() - 5.0 * o))) << kind_label(kc.kind, kc.type);
      continue;
    }
    EXPECT_FALSE(project(m, behind)) << kind_label(kc.kind, kc.type);
    EXPECT_FALSE(project(m, m.c())) << kind_label(kc.kind, kc.type);
    // In the camera plane (90° off A), and just behind it.
    const Vec3d side = m.h() - m.h().dot(m.a()) * m.a();
    EXPECT_FALSE(project(m, Vec3d(m.c() + side.normalized() - 1e-3 * m.a())))
        << kind_label(kc.kind, kc.type);
  }
}

TEST(Models, CahvoreAngleBound) {
  // Type 3 with L = 0.5 maps θ only up to π/(2L) = π: pick L = 0.9 so the bound is 100°.
  std::mt19937_64 rng(5);
  CameraModel m = random_model(rng, {ModelKind::cahvore, 3, true, false});
  auto& e = std::get<Cahvore<double>>(m.params);
  e.parameter = 0.9;
  const double bound = kPi / 2 / 0.9;
  const Vec3d o = e.o.normalized();
  const Vec3d perp = (e.h - e.h.dot(o) * o).normalized();
  auto at = [&](double theta) { return Vec3d(e.c + 4.0 * (std::cos(theta) * o + std::sin(theta) * perp)); };
  EXPECT_TRUE(project(e, at(bound - 0.05)));
  EXPECT_FALSE(project(e, at(bound + 1e-6)));
}

TEST(Models, MovedModelWithMovedPointsGivesTheSamePixels) {
  std::mt19937_64 rng(17);
  std::normal_distribution<double> n(0, 1);
  for (const auto& kc : all_kinds()) {
    for (int i = 0; i < 20; ++i) {
      const CameraModel m = random_model(rng, {kc.kind, kc.type});
      Eigen::Quaterniond q(n(rng), n(rng), n(rng), n(rng));
      const geometry::Rigid3 t{q.normalized().toRotationMatrix(), Vec3d(n(rng), n(rng), n(rng)) * 10};
      const CameraModel moved = move_model(m, t);
      for (const Vec2d& px : image_samples(m, rng, 5, 8)) {
        const auto ray = unproject(m, px);
        ASSERT_TRUE(ray);
        const Vec3d p = ray->origin + 7.0 * ray->direction;
        const auto a = project(m, p), b = project(moved, Vec3d(t * p));
        ASSERT_TRUE(a && b);
        EXPECT_LT((*a - *b).norm(), 1e-8) << kind_label(kc.kind, kc.type);
        // And the moved ray is the moved original ray.
        const auto moved_ray = unproject(moved, px);
        ASSERT_TRUE(moved_ray);
        EXPECT_LT((moved_ray->direction - t.rotate(ray->direction)).norm(), 1e-12);
        EXPECT_LT((moved_ray->origin - t * ray->origin).norm(), 1e-9);
      }
    }
  }
}

TEST(Models, FlightModelsRoundTrip) {
  // Real models: skewed, |A| and |O| up to 4e-4 from 1, CAHVORE with pupil terms. JPL's forward
  // and inverse formulas are exact inverses only for a unit O (λ = d - ωO is then ⊥ O), so: with
  // O normalised the round trip holds to kRoundTripPx; as written, the gap is what |O| ≠ 1 costs
  // (largest, 5e-3 px, at the corners of the M2020 fish-eye Navcam with |O| - 1 = 7.6e-6).
  const std::filesystem::path dir = std::filesystem::path(MASTSIM_SOURCE_DIR) / "data/flight-models";
  int files = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    const auto ext = entry.path().extension();
    if (ext != ".cahvor" && ext != ".cahvore") continue;
    ++files;
    const CameraModel as_written = read_model_file(entry.path());
    ASSERT_TRUE(as_written.has_size()) << entry.path();
    CameraModel unit_o = as_written;
    std::visit([](auto& p) {
      if constexpr (requires { p.o; }) p.o.normalize();
    }, unit_o.params);
    for (const bool normalised : {false, true}) {
      const CameraModel& m = normalised ? unit_o : as_written;
      std::mt19937_64 rng(1);
      double worst = 0;
      for (const Vec2d& q : image_samples(m, rng, 9, 16)) {
        const auto ray = unproject(m, q);
        if (!ray) continue;  // a fish-eye's corners can lie outside its valid region
        const auto back = project(m, Vec3d(ray->origin + 20.0 * ray->direction));
        ASSERT_TRUE(back) << entry.path() << " " << q.transpose();
        worst = std::max(worst, (*back - q).norm());
      }
      // Rounding of the points themselves: the LCAM EDL model sits 3.4e6 m from its frame origin,
      // where doubles are 5e-10 m apart.
      const double rounding = 4 * 2.2e-16 * m.c().norm() / 20.0 * m.h().norm();
      EXPECT_LT(worst, (normalised ? kRoundTripPx : 1e-2) + rounding) << entry.path();
    }
  }
  EXPECT_GE(files, 20);
}

}  // namespace
}  // namespace mastsim::camera
