// The visual tracker against analytic geometry and rendered truth: the predicted warp of a
// fronto-parallel plane under pure approach is the exact scale, a rendered terrain point is
// followed to a fraction of a pixel over a 1 m step, and a search region that misses the target
// is reported lost, never as a position.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "camera/move.hpp"
#include "harness/handoff_dataset.hpp"
#include "pointing/pointing.hpp"
#include "render/renderer.hpp"
#include "render/world.hpp"
#include "rover/rig.hpp"
#include "scenes/scene.hpp"
#include "tests/analytic_image.hpp"
#include "tracking/tracker.hpp"

namespace mastsim::tracking {
namespace {

camera::CameraModel ideal_camera() {
  rover::CameraSpec s;
  s.name = "ideal";
  s.imperfect = false;
  s.distortion_px = 0;
  return rover::make_camera_model(s);
}

// Moving straight towards a plane facing the camera scales the image about the principal point by
// Z / (Z - d), exactly (a pinhole with no distortion). The warp comes from central differences of
// a transfer that is linear here: exact to rounding, 1e-9.
TEST(Predict, ApproachingAFrontoParallelPlaneScalesByTheRangeRatio) {
  const camera::CameraModel cam = ideal_camera();
  const Vec2d c((cam.width - 1) / 2.0, (cam.height - 1) / 2.0);
  const auto ray = camera::unproject(cam, c);
  ASSERT_TRUE(ray);
  const double Z = 8, d = 1.5;
  const Vec3d target = ray->origin + Z * ray->direction;
  // The camera moved forward by d along its axis: points move back by d in the new frame.
  const Rigid3 next_from_prev = Rigid3::from_translation(-d * ray->direction);
  const Prediction p = predict(cam, c, target, cam, next_from_prev);
  ASSERT_TRUE(p.ok) << p.reason;
  EXPECT_NEAR((p.pixel - c).norm(), 0, 1e-9);
  const double scale = Z / (Z - d);
  EXPECT_NEAR(p.warp(0, 0), scale, 1e-9);
  EXPECT_NEAR(p.warp(1, 1), scale, 1e-9);
  EXPECT_NEAR(p.warp(0, 1), 0, 1e-9);
  EXPECT_NEAR(p.warp(1, 0), 0, 1e-9);
}

TEST(Predict, ATargetBehindTheNewViewIsNotPredicted) {
  const camera::CameraModel cam = ideal_camera();
  const Vec2d c((cam.width - 1) / 2.0, (cam.height - 1) / 2.0);
  const auto ray = camera::unproject(cam, c);
  const Vec3d target = ray->origin + 3 * ray->direction;
  const Prediction p = predict(cam, c, target, cam, Rigid3::from_translation(-5 * ray->direction));
  EXPECT_FALSE(p.ok);
  EXPECT_FALSE(p.reason.empty());
}

// Two noiseless renders of the default scene's terrain through the Navcam, the rover 1 m closer
// in the second; a ground point 5 m ahead is tracked from the first to the second with the
// rover's exact motion. Bound 0.1 px: the matcher's floor on this texture is ~0.02 px (the
// handoff benchmark's oracle figures); the terrain is a plane at the template's scale.
struct TerrainViews : ::testing::Test {
  scenes::Scene scene = scenes::default_scene();
  render::RenderOptions opt = [] {
    render::RenderOptions o;
    o.spp = 4;
    o.sensor.noise = false;
    o.threads = 0;
    return o;
  }();

  match::GreyWindow render_at(const scenes::Scene& s, const camera::CameraModel& site_model, const Vec2d& at) {
    render::World world(s, site_model.c());
    const int w = 200, h = 200;
    const int x0 = static_cast<int>(std::lround(at.x())) - w / 2, y0 = static_cast<int>(std::lround(at.y())) - h / 2;
    const render::Frame f = render::render_frame(world, camera::subframe(site_model, x0, y0, w, h), opt);
    match::GreyWindow g;
    g.x0 = x0;
    g.y0 = y0;
    g.width = w;
    g.height = h;
    g.v.assign(f.image.dn.begin(), f.image.dn.end());
    return g;
  }
};

TEST_F(TerrainViews, AGroundPointIsFollowedOverAOneMetreStep) {
  const double pan = 0.25, tilt = -0.35;
  // A ground point 5 m ahead, 1.3 m right (clear of the bricks and boards).
  const Vec3d ground(5.0, 1.3, scene.ground_z(5.0, 1.3));
  scenes::Scene s1 = scene, s2 = scene;
  s2.rover.site_from_rover = Rigid3::from_translation(Vec3d(1.0, 0, 0)) * scene.rover.site_from_rover;
  const rover::Rig& rig = scene.rover.rig;
  const camera::CameraModel m1 = rig.model_in_rover(rig.camera("navcam_left"), pan, tilt);
  const camera::CameraModel m2 = rig.model_in_rover(rig.camera("navcam_left"), pan, tilt);
  const Vec3d x1 = s1.rover.site_from_rover.inverse() * ground, x2 = s2.rover.site_from_rover.inverse() * ground;
  const auto q1 = camera::project(m1, x1), q2 = camera::project(m2, x2);
  ASSERT_TRUE(q1 && q2);
  const match::GreyWindow w1 = render_at(s1, camera::move_model(m1, s1.rover.site_from_rover), *q1);
  const match::GreyWindow w2 = render_at(s2, camera::move_model(m2, s2.rover.site_from_rover), *q2);
  const Rigid3 next_from_prev = s2.rover.site_from_rover.inverse() * s1.rover.site_from_rover;
  const Prediction p = predict(m1, *q1, x1, m2, next_from_prev);
  ASSERT_TRUE(p.ok) << p.reason;
  // The prediction is exact (exact motion and depth); the tracker must still find it in the image.
  EXPECT_NEAR((p.pixel - *q2).norm(), 0, 1e-9);
  Prediction off = p;
  off.pixel += Vec2d(3.4, -2.1);  // as a drifting pose estimate would place it
  TrackOptions o;
  o.search_px = 8;
  const Track t = track(w1, *q1, w2, off, o);
  ASSERT_EQ(t.status, Status::ok) << t.reason;
  EXPECT_LT((t.pixel - *q2).norm(), 0.1) << "tracked " << t.pixel.transpose() << " truth " << q2->transpose();
  EXPECT_GT(t.ncc, 0.95);

  // The same search centred 40 px away, radius 8: the target is outside, and the tracker says so.
  Prediction far = p;
  far.pixel += Vec2d(40, 0);
  const Track lost = track(w1, *q1, w2, far, o);
  EXPECT_NE(lost.status, Status::ok);
  if (lost.status != Status::lost) {
    // A match elsewhere on the texture may correlate, but never as a confident one near the truth.
    EXPECT_GT((lost.pixel - *q2).norm(), 20);
  }
}



// A textured sphere of radius 15 cm whose nearest point, 1 m from the left Hazcam along a ray 40
// px below its image centre, is the target; images point-sampled from it (no renderer).
struct TexturedSphere {
  static constexpr double kR = 0.15;
  rover::Rig rig = rover::default_rig();
  camera::CameraModel left = rig.model_in_rover(rig.camera("hazcam_left"), 0, 0);
  camera::CameraModel right = rig.model_in_rover(rig.camera("hazcam_right"), 0, 0);
  Vec2d lp{(left.width - 1) / 2.0, (left.height - 1) / 2.0 + 40};
  Vec3d centre = Vec3d::Zero(), target = Vec3d::Zero();

  TexturedSphere() {
    const auto ray = camera::unproject(left, lp);
    if (!ray) throw std::runtime_error("the Hazcam pixel has no ray");
    centre = ray->origin + (1.0 + kR) * ray->direction;
    target = ray->origin + 1.0 * ray->direction;
  }
  std::optional<Vec3d> hit(const camera::Ray& r) const {
    const Vec3d oc = r.origin - centre;
    const double b = oc.dot(r.direction), c = oc.squaredNorm() - kR * kR, disc = b * b - c;
    if (disc < 0) return std::nullopt;
    return r.origin + (-b - std::sqrt(disc)) * r.direction;
  }
  // Broadband solid texture: 48 sinusoids in as many 3-D directions, periods 1.5 to 12 cm (5 to
  // 37 Hazcam pixels at 1 m).
  static double texture(const Vec3d& x) {
    double v = 0.5;
    for (int k = 0; k < 48; ++k) {
      const double z = 1 - (k + 0.5) / 24.0, rho = std::sqrt(std::max(0.0, 1 - z * z)), th = 2.399963 * k;
      const Vec3d d(rho * std::cos(th), rho * std::sin(th), z);
      v += 0.03 * std::sin(2 * M_PI * d.dot(x) / (0.015 * std::pow(1.045, k)) + 1.7 * k * k);
    }
    return v;
  }
  match::GreyWindow image(const camera::CameraModel& m, const Vec2d& at, int half) const {
    return testing_util::point_sampled(m, at, half, [&](const camera::Ray& r) -> std::optional<double> {
      const auto p = hit(r);
      return p ? std::optional<double>(texture(*p)) : std::nullopt;
    });
  }
};

// The right point matched from the left one on the sphere. stereo_match warps the left patch by a
// plane facing the left camera, and the affine refinement centres on the mean disparity over the
// template, which on a convex surface is below the centre's. The bias grows with the template's
// area: 31 × 31 (10 cm across here) against TrackOptions::stereo_half's 19 × 19, measured
// 0.233 px and 0.070 px along the baseline (the right point too far right: the range too long).
// Bounds: above 0.15 px for 31 × 31, below 0.1 px and 0.4 of it for 19 × 19 (the area ratio is
// 2.7).
TEST(StereoMatch, ASmallerTemplateIsLessBiasedOnACurvedSurface) {
  const TexturedSphere s;
  const auto rp = camera::project(s.right, s.target);
  ASSERT_TRUE(rp);
  const match::GreyWindow li = s.image(s.left, s.lp, 60), ri = s.image(s.right, *rp, 60);
  double err[2];
  int k = 0;
  for (const int half : {15, TrackOptions().stereo_half}) {
    TrackOptions o;
    o.match.half = half;
    const Track t = stereo_match(li, s.left, s.lp, ri, s.right, *rp + Vec2d(0.7, -0.4), 1.0, 3, o);
    ASSERT_NE(t.status, Status::lost) << t.reason;
    err[k++] = (t.pixel - *rp).norm();
    std::printf("[ stereo ] %d x %d: %.4f px from truth (%.4f, %.4f)\n", 2 * half + 1, 2 * half + 1, err[k - 1], (t.pixel - *rp).x(),
                (t.pixel - *rp).y());
  }
  EXPECT_GT(err[0], 0.15);
  EXPECT_LT(err[1], 0.1);
  EXPECT_LT(err[1], 0.4 * err[0]);
}

// finer_point: the Navcams, pointed at the sphere's target from the mast (1.73 m away, 85 px of
// disparity per metre), see it in stereo (SGBM); Hazcam rays around the target, started 5 cm off
// in range, are carried to that stereo's surface. SGBM's points on this texture are about 0.15 px
// of disparity off, 2 mm. Both layouts of the stereo (the handoffs' full one, and the tracker's
// compact, left-referenced one, StereoPatch::Layout). Bounds, each: at least 95 % of the 81 rays
// settle (measured 79), the median within 3 mm and all within 8 mm of the ray's exact meeting
// with the sphere (measured 1.96 and 4.57 mm, full). Against the Hazcam pair's own stereo at 1 m,
// 31 px/m, this is 2.8 times finer. The left-referenced layout has no right-camera points.
TEST(FinerPoint, CarriesAnotherCamerasRaysToTheStereoSurface) {
  const TexturedSphere s;
  const pointing::Result aim = pointing::solve(s.rig, "navcam_left", s.target);
  ASSERT_TRUE(aim.ok()) << aim.reason;
  const camera::CameraModel nl = s.rig.model_in_rover(s.rig.camera("navcam_left"), aim.best().pan, aim.best().tilt);
  const camera::CameraModel nr = s.rig.model_in_rover(s.rig.camera("navcam_right"), aim.best().pan, aim.best().tilt);
  const auto ql = camera::project(nl, s.target), qr = camera::project(nr, s.target);
  ASSERT_TRUE(ql && qr);
  const match::GreyWindow li = s.image(nl, *ql, 110), ri = s.image(nr, *qr, 110);
  handoff::StereoPatch::Layout tracker_layout;
  tracker_layout.compact = true;
  tracker_layout.right = false;
  for (const bool compact : {false, true}) {
    const handoff::StereoPatch stereo(nl, nr, li, ri, s.target, 60, 60, compact ? 0.05 : 0.3,
                                      compact ? tracker_layout : handoff::StereoPatch::Layout{});
    ASSERT_TRUE(stereo.ok()) << stereo.reason();
    EXPECT_EQ(stereo.point(1, *qr).has_value(), !compact);
    std::vector<double> err;
    int rays = 0;
    for (int dy = -8; dy <= 8; dy += 2)
      for (int dx = -8; dx <= 8; dx += 2) {
        const auto ray = camera::unproject(s.left, s.lp + Vec2d(dx, dy));
        ASSERT_TRUE(ray);
        const auto exact = s.hit(*ray);
        ASSERT_TRUE(exact);
        ++rays;
        const auto x = finer_point(stereo, nl, *ray, (*exact - ray->origin).norm() + 0.05);
        if (x) err.push_back((*x - *exact).norm());
      }
    ASSERT_GE(err.size(), static_cast<size_t>(0.95 * rays)) << err.size() << " of " << rays;
    std::sort(err.begin(), err.end());
    std::printf("[ finer ] %s: %zu of %d rays settled; median %.2f mm, max %.2f mm from the sphere (Navcam range %.2f m, %.1f px/m)\n",
                compact ? "compact, left-referenced" : "full", err.size(), rays, 1e3 * err[err.size() / 2], 1e3 * err.back(),
                (s.target - nl.c()).norm(), handoff::disparity_per_metre(nl, nr, s.target));
    EXPECT_LT(err[err.size() / 2], 3e-3);
    EXPECT_LT(err.back(), 8e-3);
  }
}

}  // namespace
}  // namespace mastsim::tracking
