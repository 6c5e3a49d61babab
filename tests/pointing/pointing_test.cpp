// Exact pointing (pointing/pointing.hpp) against ground truth: the target, projected through the
// true model moved into the rover frame at the solved joints (camera::move_model, a path the
// solver does not use), lands on the aim pixel; constructed joint states are recovered; every
// unreachable case reports its reason.
#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <cmath>
#include <cstdio>
#include <map>
#include <random>

#include "camera/move.hpp"
#include "camera/random_model.hpp"
#include "pointing/pointing.hpp"

namespace mastsim::pointing {
namespace {

using camera::CameraModel;
using camera::ModelKind;

constexpr double kPi = 3.14159265358979323846;

// The acceptance bound of issue 6: the target lands within 1e-6 px of the aim pixel. Double
// rounding through unprojection, the closed form and projection gives ~1e-10 px at f = 4000 px,
// so 1e-6 px leaves four orders of margin and still catches any approximation (the paper's
// pinhole offset correction, eq. 19-22, is off by whole pixels on distorted lenses).
constexpr double kLandingTolPx = 1e-6;

double uniform(std::mt19937_64& rng, double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(rng); }

// Independent landing pixel: the masthead model moved into the rover frame at the joints, then
// projected (the solver itself projects in the masthead frame).
std::optional<Vec2d> landing(const rover::MastParams& mast, const CameraModel& masthead_model, const Vec3d& target,
                             double pan, double tilt) {
  return camera::project(camera::move_model(masthead_model, mast.rover_from_masthead(pan, tilt)), target);
}

// Table IV-like mast parameters with perturbations, and pan/tilt offsets.
rover::MastParams random_mast(std::mt19937_64& rng) {
  rover::MastParams m;
  m.translation += Vec3d(uniform(rng, -0.1, 0.1), uniform(rng, -0.1, 0.1), uniform(rng, -0.2, 0.2));
  m.rotation += Vec3d(uniform(rng, -0.05, 0.05), uniform(rng, -0.05, 0.05), uniform(rng, -0.3, 0.3));
  m.pan_offset = uniform(rng, -0.2, 0.2);
  m.tilt_offset = uniform(rng, -0.2, 0.2);
  return m;
}

// A random masthead camera: either camera/random_model.hpp (axes in any direction: arbitrarily
// misaligned with the masthead; principal point 5-30 px off centre; CAHV, CAHVOR or CAHVORE of
// every type with pupil terms) placed within 30 cm of the masthead origin, or a rig-style camera
// (rover::make_camera_model) turned by up to ±40° yaw and ±30° pitch.
CameraModel random_camera(std::mt19937_64& rng, int i) {
  static const ModelKind kKinds[] = {ModelKind::cahv, ModelKind::cahvor, ModelKind::cahvore};
  const ModelKind kind = kKinds[i % 3];
  if ((i / 3) % 2 == 0) {
    camera::RandomModelSpec spec;
    spec.kind = kind;
    spec.max_offset_m = 0.3;
    return camera::random_model(rng, spec);
  }
  rover::CameraSpec s;
  s.name = "random";
  s.kind = kind;
  s.cahvore_type = 1 + static_cast<int>(rng() % 3);
  s.focal_mm = kind == ModelKind::cahvore && s.cahvore_type != 1 ? uniform(rng, 1.5, 3) : uniform(rng, 3, 20);
  s.position = Vec3d(uniform(rng, -0.2, 0.2), uniform(rng, -0.2, 0.2), uniform(rng, -0.2, 0.2));
  s.yaw = uniform(rng, -40, 40) * kPi / 180;
  s.pitch = uniform(rng, -30, 30) * kPi / 180;
  s.distortion_px = uniform(rng, 2, 30);
  s.seed = rng();
  return rover::make_camera_model(s);
}

Vec3d random_direction(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0, 1);
  Vec3d v(n(rng), n(rng), n(rng));
  return v.normalized();
}

// Independent of the closed form: the smallest angle, over all joints, between the aim ray's
// direction and the direction from its origin to the target (zero exactly when some joints put
// the target on the aim ray). A 720 × 720 grid over (pan, tilt), then a pattern search (steps
// halved down to 1e-13 rad) from the best grid point.
double min_aim_angle(const rover::MastParams& mast, const AimRay& aim, const Vec3d& target) {
  auto angle = [&](double p, double t) {
    const Vec3d x = mast.rover_from_masthead(p, t).inverse() * target - aim.origin;
    return std::atan2(x.cross(aim.direction).norm(), x.dot(aim.direction));
  };
  double bp = 0, bt = 0, best = 10;
  for (int i = 0; i < 720; ++i)
    for (int j = 0; j < 720; ++j) {
      const double p = -kPi + (i + 0.5) * kPi / 360, t = -kPi + (j + 0.5) * kPi / 360;
      const double a = angle(p, t);
      if (a < best) {
        best = a;
        bp = p;
        bt = t;
      }
    }
  for (double step = kPi / 360; step > 1e-13;) {
    bool moved = false;
    for (const auto& [dp, dt] : {std::pair{1.0, 0.0}, {-1.0, 0.0}, {0.0, 1.0}, {0.0, -1.0}, {1.0, 1.0}, {-1.0, -1.0},
                                 {1.0, -1.0}, {-1.0, 1.0}}) {
      const double a = angle(bp + dp * step, bt + dt * step);
      if (a < best) {
        best = a;
        bp += dp * step;
        bt += dt * step;
        moved = true;
      }
    }
    if (!moved) step *= 0.5;
  }
  return best;
}

rover::PanTiltModel wide_limits() {
  rover::PanTiltModel l;
  l.pan = {-kPi, kPi, 0, 0};
  l.tilt = {-kPi, kPi, 0, 0};
  return l;
}

// Thousands of random targets (1-30 m from the masthead, any direction), mast parameters,
// cameras and aim pixels. With limits covering every angle, a solve fails only for a
// geometric reason; every success lands within kLandingTolPx, and so does every other solution
// the solver calls exact.
TEST(Pointing, RandomTargetsLandOnTheAimPixel) {
  std::mt19937_64 rng(20240611);
  const int n = 6000;
  int solved = 0, exact_solutions = 0, checked_failures = 0;
  double max_err = 0;
  std::map<std::string, int> failures;
  for (int i = 0; i < n; ++i) {
    const rover::MastParams mast = random_mast(rng);
    const CameraModel cam = random_camera(rng, i);
    const Vec2d aim(uniform(rng, 0, cam.width - 1), uniform(rng, 0, cam.height - 1));
    const Vec3d head = mast.rover_from_mast().translation;
    const Vec3d target = head + uniform(rng, 1, 30) * random_direction(rng);
    const Joints current{uniform(rng, -1, 1), uniform(rng, -0.5, 0.5)};
    const Result r = solve(mast, cam, aim, target, wide_limits(), current);
    if (!r.ok()) {
      ++failures[failure_name(r.failure)];
      EXPECT_FALSE(r.reason.empty());
      // The verdict checked by brute force (for the first 25 failures: the search is slow): no
      // joints put the target on the aim ray. 1e-7 rad: the search reaches ~1e-12 rad on
      // reachable targets (RecoversConstructedJoints' cases), and an unreachable one stays
      // clearly away from zero.
      if (++checked_failures <= 25) {
        const auto ray = aim_ray(cam, aim);
        ASSERT_TRUE(ray.has_value());
        EXPECT_GT(min_aim_angle(mast, *ray, target), 1e-7) << "case " << i << ": " << r.reason;
      }
      continue;
    }
    ++solved;
    for (size_t k = 0; k < r.solutions.size(); ++k) {
      const Solution& s = r.solutions[k];
      if (!s.exact()) continue;
      ++exact_solutions;
      const auto q = landing(mast, cam, target, s.pan, s.tilt);
      ASSERT_TRUE(q.has_value()) << "case " << i << " solution " << k;
      const double err = (*q - aim).norm();
      max_err = std::max(max_err, err);
      ASSERT_LE(err, kLandingTolPx) << "case " << i << " solution " << k << " kind "
                                    << camera::kind_name(cam.kind()) << " range " << s.range_m;
    }
    // The chosen one is the exact solution nearest the current joints.
    for (const Solution& s : r.solutions) {
      if (!s.exact() || !s.in_limits) continue;
      EXPECT_LE(std::hypot(r.best().pan - current.pan, r.best().tilt - current.tilt),
                std::hypot(s.pan - current.pan, s.tilt - current.tilt) + 1e-15);
    }
  }
  std::printf("[ pointing ] %d/%d solved, %d exact solutions, max landing error %.3g px\n", solved, n,
              exact_solutions, max_err);
  for (const auto& [name, count] : failures) std::printf("[ pointing ]   %s: %d\n", name.c_str(), count);
  RecordProperty("max_landing_error_px", std::to_string(max_err));
  // Most random cases are reachable: failures need the aim ray to lie near the tilt axis (the
  // random_model cameras point in any direction) or a target inside the camera's offset sphere.
  // The bound keeps the test from passing vacuously.
  EXPECT_GT(solved, n * 3 / 4);
  EXPECT_GE(exact_solutions, solved);
}

// Completeness: joints drawn at random, the target put on the aim ray at a random range; the
// solver returns those joints among its solutions and, started from them, chooses them. Joint
// tolerance 1e-7 rad: the closed form recovers the angles to ~1e-12 rad; targets nearer than
// 0.5 m to the pan axis (where pan is ill-conditioned) are not drawn.
TEST(Pointing, RecoversConstructedJoints) {
  std::mt19937_64 rng(7);
  const rover::PanTiltModel limits;  // the rig's: pan -3..3, tilt -1.4..0.7
  int n = 0;
  for (int i = 0; n < 3000; ++i) {
    const rover::MastParams mast = random_mast(rng);
    const CameraModel cam = random_camera(rng, i);
    const Vec2d aim(uniform(rng, 0, cam.width - 1), uniform(rng, 0, cam.height - 1));
    const auto ray = aim_ray(cam, aim);
    ASSERT_TRUE(ray.has_value());
    const double pan = uniform(rng, limits.pan.min_rad, limits.pan.max_rad);
    const double tilt = uniform(rng, limits.tilt.min_rad, limits.tilt.max_rad);
    const double lambda = uniform(rng, 1, 30);
    const Vec3d target = mast.rover_from_masthead(pan, tilt) * (ray->origin + lambda * ray->direction);
    const Vec3d in_mast = mast.rover_from_mast().inverse() * target;
    if (std::hypot(in_mast.x(), in_mast.y()) < 0.5) continue;
    ++n;
    const Result r = solve(mast, cam, *ray, target, limits, Joints{pan, tilt});
    ASSERT_TRUE(r.ok()) << "case " << i << ": " << r.reason;
    // The brute-force search that vouches for the unreachable verdicts above finds these.
    if (n <= 5) {
      EXPECT_LT(min_aim_angle(mast, *ray, target), 1e-9) << "case " << i;
    }
    EXPECT_NEAR(r.best().pan, pan, 1e-7) << "case " << i;
    EXPECT_NEAR(r.best().tilt, tilt, 1e-7) << "case " << i;
    EXPECT_NEAR(r.best().range_m, lambda, 1e-6 * lambda) << "case " << i;
    const auto q = landing(mast, cam, target, r.best().pan, r.best().tilt);
    ASSERT_TRUE(q.has_value());
    EXPECT_LE((*q - aim).norm(), kLandingTolPx) << "case " << i;
  }
}

// By hand: an ideal camera at the pan/tilt centre looking along the masthead's +x, aimed at its
// principal point (an ideal camera's principal point is the image centre), and a target at
// Rz(p)·Ry(t)·(R, 0, 0) in the mast frame: the joints must be exactly (p, t), to rounding.
TEST(Pointing, IdealCameraOnTheAxesByHand) {
  rover::CameraSpec s;
  s.name = "ideal";
  s.kind = ModelKind::cahv;
  s.imperfect = false;
  s.position = Vec3d::Zero();
  const CameraModel cam = rover::make_camera_model(s);
  rover::MastParams mast;
  for (const double p : {-1.0, 0.0, 0.4, 2.5})
    for (const double t : {-1.2, -0.3, 0.0, 0.5}) {
      const double range = 7.5;
      const Vec3d in_mast(range * std::cos(t) * std::cos(p), range * std::cos(t) * std::sin(p), -range * std::sin(t));
      const Vec3d target = mast.rover_from_mast() * in_mast;
      const Result r = solve(mast, cam, cam.image_centre(), target, rover::PanTiltModel{}, Joints{p, t});
      ASSERT_TRUE(r.ok()) << r.reason;
      EXPECT_NEAR(r.best().pan, p, 1e-12);
      EXPECT_NEAR(r.best().tilt, t, 1e-12);
      EXPECT_NEAR(r.best().range_m, range, 1e-12);
    }
}

// Offsets: pan_offset and tilt_offset only shift the joints: the solution with offsets is the one
// without, minus the offsets (to 1e-12 rad: the same closed form, one more subtraction).
TEST(Pointing, OffsetsShiftTheJoints) {
  const rover::Rig rig = rover::default_rig();
  const CameraModel& cam = rig.camera("navcam_left").model;
  rover::MastParams with = rig.mast;
  with.pan_offset = 0.05;
  with.tilt_offset = -0.03;
  const Vec3d target(6.0, 1.2, 0.1);
  const Result a = solve(rig.mast, cam, cam.image_centre(), target);
  const Result b = solve(with, cam, cam.image_centre(), target);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_NEAR(b.best().pan, a.best().pan - 0.05, 1e-12);
  EXPECT_NEAR(b.best().tilt, a.best().tilt + 0.03, 1e-12);
  const auto q = landing(with, cam, target, b.best().pan, b.best().tilt);
  ASSERT_TRUE(q);
  EXPECT_LE((*q - cam.image_centre()).norm(), kLandingTolPx);
}

// The rig overload: default aim = image centre; an unknown or body camera is an input error.
TEST(Pointing, RigCamerasAndInputErrors) {
  const rover::Rig rig = rover::default_rig();
  for (const char* name : {"pancam_left", "pancam_right", "navcam_left", "navcam_right"}) {
    const rover::RigCamera& c = rig.camera(name);
    const Vec3d target(10.0, -2.0, 0.0);
    const Result r = solve(rig, name, target);
    ASSERT_TRUE(r.ok()) << name << ": " << r.reason;
    const auto q = landing(rig.mast, c.model, target, r.best().pan, r.best().tilt);
    ASSERT_TRUE(q);
    EXPECT_LE((*q - c.model.image_centre()).norm(), kLandingTolPx) << name;
    // The first pointing of the paper's experiment looks down at the ground ahead.
    EXPECT_LT(r.best().tilt, 0) << name;
  }
  EXPECT_THROW(solve(rig, "hazcam_left", Vec3d(3, 0, 0)), std::invalid_argument);
  EXPECT_THROW(solve(rig, "no_such_camera", Vec3d(3, 0, 0)), std::invalid_argument);
  EXPECT_THROW(solve(rig, "navcam_left", Vec3d(NAN, 0, 0)), std::invalid_argument);
}

// With the pan's lost motion in the rig (a calibrated backlash), the command lands the target on
// the aim pixel through the mechanics' own law (rover::Rig::model_in_rover with the move's sign,
// a path the solver does not use), to kLandingTolPx, on both sides of a reversal. The plain
// solve, blind to the backlash, misses by half the lost motion: at the Navcam's 0.78 mrad per
// pixel, 0.3 mrad of lost motion is about 0.2 px, far beyond kLandingTolPx.
TEST(Pointing, BacklashAwareCommandsLandOnBothSidesOfAReversal) {
  rover::Rig rig = rover::default_rig();
  const double b = 0.3e-3;
  rig.mechanics.pan_backlash = b;
  const std::string cam = "navcam_left";
  const Vec2d aim = rig.camera(cam).model.image_centre();
  const auto lands = [&](const Joints& j, int approach, const Vec3d& target) {
    return camera::project(rig.model_in_rover(rig.camera(cam), j.pan, j.tilt, approach), target);
  };
  const Joints current{0.2, -0.3};
  for (const int from_approach : {1, -1}) {
    for (const double y : {-3.0, 3.0}) {  // a target to the right (pan down) and to the left (pan up)
      const Vec3d target(8.0, y, -1.0);
      const BacklashAwareResult r = solve_with_backlash(rig, cam, target, aim, {}, current, from_approach);
      ASSERT_TRUE(r.result.ok()) << r.result.reason;
      EXPECT_TRUE(r.consistent);
      const Joints j{r.result.best().pan, r.result.best().tilt};
      EXPECT_EQ(r.approach, j.pan > current.pan ? 1 : -1);
      const auto q = lands(j, r.approach, target);
      ASSERT_TRUE(q);
      EXPECT_LE((*q - aim).norm(), kLandingTolPx) << from_approach << " " << y;
      const Result plain = solve(rig, cam, target, aim, {}, current);
      const auto q0 = lands({plain.best().pan, plain.best().tilt}, r.approach, target);
      ASSERT_TRUE(q0);
      EXPECT_GT((*q0 - aim).norm(), 0.1) << "the plain solve should miss by half the lost motion";
    }
  }
  // Targets a tenth of the lost motion either way of where the last (positive) move left the aim
  // ray. Ahead: going on by 0.1 b (reversing by 0.9 b would do too; no reversal is kept). Behind:
  // a reversal by 1.1 b, the lost motion taken up first.
  const int keep = 1;
  const auto ray = camera::unproject(rig.model_in_rover(rig.camera(cam), current.pan, current.tilt, keep), aim);
  ASSERT_TRUE(ray);
  const Vec3d here = ray->origin + 6.0 * ray->direction;
  const Vec3d axis_origin = rig.mast.rover_from_mast().translation;
  const Vec3d axis = rig.mast.rover_from_mast().rotation * Vec3d::UnitZ();
  for (const double k : {0.1, -0.1}) {
    const Vec3d target = axis_origin + Eigen::AngleAxisd(k * b, axis) * (here - axis_origin);
    const BacklashAwareResult r = solve_with_backlash(rig, cam, target, aim, {}, current, keep);
    ASSERT_TRUE(r.result.ok());
    EXPECT_TRUE(r.consistent);
    const double move = r.result.best().pan - current.pan;
    EXPECT_NEAR(move, k > 0 ? k * b : k * b - b, 1e-9) << k;
    EXPECT_EQ(r.approach, k > 0 ? 1 : -1);
    const auto q = lands({r.result.best().pan, r.result.best().tilt}, r.approach, target);
    ASSERT_TRUE(q);
    EXPECT_LE((*q - aim).norm(), kLandingTolPx) << k;
  }
  EXPECT_THROW(solve_with_backlash(rig, cam, here, aim, {}, current, 0), std::invalid_argument);
}

// Each unreachable case reports its reason, with no chosen solution.
TEST(Pointing, UnreachableTargetsSayWhy) {
  const rover::Rig rig = rover::default_rig();
  const rover::MastParams& mast = rig.mast;
  const CameraModel& nav = rig.camera("navcam_left").model;
  const Vec2d centre = nav.image_centre();
  auto rover_of = [&](const Vec3d& in_mast) { return mast.rover_from_mast() * in_mast; };

  // On the pan axis, 3 m below the mast head.
  Result r = solve(mast, nav, centre, rover_of(Vec3d(0, 0, 3)));
  EXPECT_EQ(r.failure, Failure::on_pan_axis) << r.reason;
  EXPECT_FALSE(r.ok());

  // 5 cm from the pan/tilt centre; navcam_left's ray passes ~11 cm from it.
  r = solve(mast, nav, centre, rover_of(Vec3d(0.03, 0.03, 0.03)));
  EXPECT_EQ(r.failure, Failure::too_close) << r.reason;

  // High above: the tilt needed (~ +1.3 rad) exceeds the 0.7 rad limit; with wider limits it is
  // reachable and lands on the aim pixel.
  const Vec3d high = rover_of(Vec3d(2, 0.3, -8));
  r = solve(mast, nav, centre, high);
  EXPECT_EQ(r.failure, Failure::out_of_limits) << r.reason;
  EXPECT_FALSE(r.solutions.empty());
  const Result wide = solve(mast, nav, centre, high, wide_limits());
  ASSERT_TRUE(wide.ok()) << wide.reason;
  EXPECT_GT(wide.best().tilt, 0.7);
  const auto q = landing(mast, nav, high, wide.best().pan, wide.best().tilt);
  ASSERT_TRUE(q);
  EXPECT_LE((*q - centre).norm(), kLandingTolPx);

  // A camera 0.5 m out on the masthead's +y axis looking further out (+y): a target 0.3 m from
  // the centre would need λ = -0.5 ± 0.3 < 0, behind the camera.
  rover::CameraSpec side;
  side.name = "side";
  side.kind = ModelKind::cahv;
  side.imperfect = false;
  side.position = Vec3d(0, 0.5, 0);
  side.yaw = kPi / 2;
  const CameraModel sidecam = rover::make_camera_model(side);
  r = solve(mast, sidecam, sidecam.image_centre(), rover_of(Vec3d(0.1, 0.2, 0.2)), wide_limits());
  EXPECT_EQ(r.failure, Failure::behind) << r.reason;

  // The same sideways camera at 10 cm ahead of the centre: its ray runs along the tilt axis, so
  // tilt moves it within 10 cm of the pan axis's height: a target 5 m below is out of reach.
  side.position = Vec3d(0.1, 0, 0);
  const CameraModel sidecam2 = rover::make_camera_model(side);
  r = solve(mast, sidecam2, sidecam2.image_centre(), rover_of(Vec3d(0, 10, 5)), wide_limits());
  EXPECT_EQ(r.failure, Failure::out_of_tilt_reach) << r.reason;

  // A fish-eye has no ray for a pixel far outside its image.
  rover::CameraSpec fe;
  fe.name = "fisheye";
  fe.kind = ModelKind::cahvore;
  fe.cahvore_type = 2;
  fe.focal_mm = 2.3;
  fe.pixel_um = 7.5;
  const CameraModel fisheye = rover::make_camera_model(fe);
  r = solve(mast, fisheye, Vec2d(1e6, 1e6), rover_of(Vec3d(5, 0, 1)));
  EXPECT_EQ(r.failure, Failure::no_aim_ray) << r.reason;

  for (const Failure f : {Failure::on_pan_axis, Failure::too_close, Failure::out_of_limits, Failure::behind,
                          Failure::out_of_tilt_reach, Failure::no_aim_ray})
    EXPECT_NE(failure_name(f), "?");
}

// Several solutions: with unlimited joints a target ahead is reached two ways (the second by
// "flipping" over the top); both land on the aim pixel, and the chosen one follows the current
// joints.
TEST(Pointing, AllSolutionsAndTheChoice) {
  const rover::Rig rig = rover::default_rig();
  const CameraModel& nav = rig.camera("navcam_left").model;
  const Vec3d target(8.0, 2.0, 0.0);
  const Result r = solve(rig.mast, nav, nav.image_centre(), target, wide_limits(), Joints{0, 0});
  ASSERT_TRUE(r.ok());
  int exact = 0;
  for (const Solution& s : r.solutions) {
    if (!s.exact()) continue;
    ++exact;
    const auto q = landing(rig.mast, nav, target, s.pan, s.tilt);
    ASSERT_TRUE(q);
    EXPECT_LE((*q - nav.image_centre()).norm(), kLandingTolPx);
  }
  EXPECT_GE(exact, 2);
  const Solution near_zero = r.best();
  EXPECT_LT(std::abs(near_zero.pan), 0.5);
  // Starting near the other exact solution chooses it instead.
  for (const Solution& s : r.solutions) {
    if (!s.exact() || std::abs(s.pan - near_zero.pan) < 1e-9) continue;
    const Result other = solve(rig.mast, nav, nav.image_centre(), target, wide_limits(), Joints{s.pan, s.tilt});
    ASSERT_TRUE(other.ok());
    EXPECT_NEAR(other.best().pan, s.pan, 1e-12);
    EXPECT_NEAR(other.best().tilt, s.tilt, 1e-12);
  }
}

}  // namespace
}  // namespace mastsim::pointing
