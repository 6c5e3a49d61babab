// Each statement of docs/conventions.md, pinned.
#include <gtest/gtest.h>

#include "camera/internal.hpp"
#include "geometry/rigid.hpp"
#include "harness/cmod_tools.hpp"

namespace mastsim {
namespace {

using camera::Vec2d;
using geometry::Mat3d;
using geometry::Vec3d;

// Rover frame x forward, y right, z down: positive pan turns the view right, negative tilt
// looks down; mast_from_masthead = Rz(pan) · Ry(tilt) applied to the masthead's forward axis.
TEST(Conventions, PanRightTiltDown) {
  const Vec3d forward = Vec3d::UnitX();
  const Vec3d panned = geometry::rot_z(0.5) * forward;
  EXPECT_GT(panned.y(), 0);  // +y is right
  const Vec3d tilted = geometry::rot_y(-0.3) * forward;
  EXPECT_GT(tilted.z(), 0);  // +z is down: negative tilt looks down
  const Mat3d mast_from_masthead = geometry::rot_z(0.5) * geometry::rot_y(-0.3);
  const Vec3d look = mast_from_masthead * forward;
  EXPECT_NEAR(std::atan2(look.y(), look.x()), 0.5, 1e-15);                      // pan
  EXPECT_NEAR(std::atan2(-look.z(), std::hypot(look.x(), look.y())), -0.3, 1e-15);  // tilt
}

// Transforms are target_from_source and compose right to left.
TEST(Conventions, TargetFromSourceComposesRightToLeft) {
  const geometry::Rigid3 site_from_rover{geometry::rot_z(1.0), Vec3d(100, 50, 0)};
  const geometry::Rigid3 rover_from_mast{Mat3d::Identity(), Vec3d(0.2, 0, -1.0)};
  const Vec3d p_in_mast(0, 0, 0);
  const Vec3d p_in_rover = rover_from_mast * p_in_mast;
  EXPECT_EQ(p_in_rover, Vec3d(0.2, 0, -1.0));  // the mast head is up (negative z)
  const Vec3d p_in_site = (site_from_rover * rover_from_mast) * p_in_mast;
  EXPECT_LT((p_in_site - site_from_rover * p_in_rover).norm(), 1e-12);
}

// Camera x right, y down, z forward; pixels: (0,0) is the centre of the top-left pixel, x right,
// y down; the image centre is ((W-1)/2, (H-1)/2) and the image spans [-0.5, W-0.5].
TEST(Conventions, CameraAxesAndPixelCentres) {
  const int w = 1024, h = 768;
  const double f = 16e-3 / 4.69e-6;  // the paper's Pancam: 16 mm lens, 4.69 µm pixels
  camera::PinholeKRt krt;
  krt.k << f, 0, (w - 1) / 2.0, 0, f, (h - 1) / 2.0, 0, 0, 1;
  krt.r.setIdentity();
  krt.t.setZero();
  camera::CameraModel m;
  m.params = camera::cahv_from_krt(krt);
  m.width = w;
  m.height = h;
  const auto centre = camera::project(m, Vec3d(0, 0, 5));
  ASSERT_TRUE(centre);
  EXPECT_LT((*centre - m.image_centre()).norm(), 1e-12);
  EXPECT_EQ(m.image_centre(), Vec2d(511.5, 383.5));
  const auto right = camera::project(m, Vec3d(0.1, 0, 5)), down = camera::project(m, Vec3d(0, 0.1, 5));
  EXPECT_GT(right->x(), centre->x());
  EXPECT_GT(down->y(), centre->y());
  // The field of view spans whole edge pixels: 2·atan(W/(2f)), the paper's 17° × 13°.
  const auto [hfov, vfov] = harness::field_of_view(m);
  EXPECT_NEAR(hfov, 2 * std::atan(w / (2 * f)), 1e-12);
  EXPECT_NEAR(vfov, 2 * std::atan(h / (2 * f)), 1e-12);
  EXPECT_NEAR(hfov * 180 / M_PI, 17.1, 0.1);
  EXPECT_NEAR(vfov * 180 / M_PI, 12.9, 0.1);
}

// Units: metres, radians, pixels; a value in degrees carries _deg in its name.
TEST(Conventions, DegreesAreNamed) {
  camera::CameraModel m;
  m.params = camera::Cahv<double>{Vec3d::Zero(), Vec3d::UnitZ(), Vec3d(1000, 0, 511.5), Vec3d(0, 1000, 383.5)};
  m.width = 1024;
  m.height = 768;
  const auto j = harness::cmod_info(m);
  EXPECT_NEAR(j["theta"].get<double>(), -M_PI / 2, 1e-15);
  EXPECT_NEAR(j["theta_deg"].get<double>(), -90, 1e-12);
  EXPECT_NEAR(j["hfov_deg"].get<double>(), j["hfov"].get<double>() * 180 / M_PI, 1e-12);
}

}  // namespace
}  // namespace mastsim
