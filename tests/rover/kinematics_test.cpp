// Mast kinematics against transforms written out by hand from the paper's equations (7) and (8),
// the sign conventions of pan and tilt, pan/tilt recovered from the rotation, and the rig's
// rover-frame camera models.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <vector>

#include "camera/camera_model.hpp"
#include "core/random.hpp"
#include "rover/measurement.hpp"
#include "rover/rig.hpp"

namespace mastsim::rover {
namespace {

using geometry::Mat3d;

// Rx(a)·Ry(b)·Rz(c), multiplied out by hand:
//   Rx·Ry    = [cb 0 sb; sa·sb ca -sa·cb; -ca·sb sa ca·cb]
//   (Rx·Ry)·Rz = below.
Mat3d hand_rx_ry_rz(double a, double b, double c) {
  const double ca = std::cos(a), sa = std::sin(a), cb = std::cos(b), sb = std::sin(b), cc = std::cos(c),
               sc = std::sin(c);
  Mat3d m;
  m << cb * cc, -cb * sc, sb,                                   //
      sa * sb * cc + ca * sc, -sa * sb * sc + ca * cc, -sa * cb,  //
      -ca * sb * cc + sa * sc, ca * sb * sc + sa * cc, ca * cb;
  return m;
}

// Rz(p)·Ry(t) = [cp -sp 0; sp cp 0; 0 0 1]·[ct 0 st; 0 1 0; -st 0 ct].
Mat3d hand_rz_ry(double p, double t) {
  const double cp = std::cos(p), sp = std::sin(p), ct = std::cos(t), st = std::sin(t);
  Mat3d m;
  m << cp * ct, -sp, cp * st,  //
      sp * ct, cp, sp * st,    //
      -st, 0, ct;
  return m;
}

double max_abs(const Mat3d& m) { return m.cwiseAbs().maxCoeff(); }

TEST(MastKinematics, RoverFromMastIsTableIvByHand) {
  const MastParams mast;  // defaults: the paper's Table IV
  // Table IV: t_xm, t_ym, t_zm = 0.3443, -0.0043, -1.4572 m; θ_xm, θ_ym, θ_zm = -0.0088, -0.0181, 0.0027 rad.
  const Rigid3 t = mast.rover_from_mast();
  EXPECT_EQ(t.translation, Vec3d(0.3443, -0.0043, -1.4572));
  EXPECT_LT(max_abs(t.rotation - hand_rx_ry_rz(-0.0088, -0.0181, 0.0027)), 1e-15);
  // Orthonormal and proper.
  EXPECT_LT(max_abs(t.rotation * t.rotation.transpose() - Mat3d::Identity()), 1e-15);
  EXPECT_NEAR(t.rotation.determinant(), 1.0, 1e-15);

  // Another set, with large angles, so that every term of the product matters.
  MastParams other;
  other.translation = Vec3d(0.1, 0.2, -1.0);
  other.rotation = Vec3d(0.4, -0.7, 1.1);
  EXPECT_LT(max_abs(other.rover_from_mast().rotation - hand_rx_ry_rz(0.4, -0.7, 1.1)), 1e-15);
  EXPECT_EQ(other.rover_from_mast().translation, Vec3d(0.1, 0.2, -1.0));
}

TEST(MastKinematics, MastFromMastheadByHandWithOffsets) {
  struct Case {
    double pan, tilt, pan_offset, tilt_offset;
  };
  const std::vector<Case> cases = {{0, 0, 0, 0},       {0.5, 0, 0, 0},      {0, -0.4, 0, 0},   {-1.2, 0.3, 0, 0},
                                   {2.9, -1.3, 0, 0},  {0.5, -0.4, 0.01, -0.02}, {-2.0, 0.6, -0.3, 0.15},
                                   {0, 0, 0.25, -0.1}};
  for (const Case& c : cases) {
    MastParams mast;
    mast.pan_offset = c.pan_offset;
    mast.tilt_offset = c.tilt_offset;
    const Rigid3 t = mast.mast_from_masthead(c.pan, c.tilt);
    const Mat3d hand = hand_rz_ry(c.pan + c.pan_offset, c.tilt + c.tilt_offset);
    EXPECT_LT(max_abs(t.rotation - hand), 1e-15) << c.pan << " " << c.tilt;
    EXPECT_EQ(t.translation, Vec3d::Zero());
    // The whole chain, composed by hand: rover_from_masthead = Trans·Rx·Ry·Rz·Rz(pan')·Ry(tilt').
    const Rigid3 chain = mast.rover_from_masthead(c.pan, c.tilt);
    const Mat3d hand_chain = hand_rx_ry_rz(-0.0088, -0.0181, 0.0027) * hand;
    EXPECT_LT(max_abs(chain.rotation - hand_chain), 1e-15);
    EXPECT_EQ(chain.translation, Vec3d(0.3443, -0.0043, -1.4572));
  }
}

TEST(MastKinematics, PositivePanLooksRightNegativeTiltLooksDown) {
  const MastParams mast;
  const Vec3d ahead = Vec3d::UnitX();  // a point on the masthead +x axis, 1 m out
  {
    // Pan +0.5 rad: the point swings to the right (+y) of the mast axis.
    const Vec3d p = mast.rover_from_masthead(0.5, 0) * ahead - mast.rover_from_mast().translation;
    EXPECT_GT(p.y(), 0.4);
    EXPECT_GT(p.x(), 0.8);
    EXPECT_NEAR(std::atan2(p.y(), p.x()), 0.5, 0.02);  // up to the small mast tilts
  }
  {
    // Tilt -0.4 rad: the point drops below (+z, down) the masthead origin.
    const Vec3d p = mast.rover_from_masthead(0, -0.4) * ahead - mast.rover_from_mast().translation;
    EXPECT_GT(p.z(), 0.35);
    EXPECT_NEAR(std::atan2(p.z(), p.x()), 0.4, 0.02);
  }
  {
    // Both: right and down.
    const Vec3d p = mast.rover_from_masthead(0.5, -0.4) * ahead - mast.rover_from_mast().translation;
    EXPECT_GT(p.y(), 0);
    EXPECT_GT(p.z(), 0);
  }
  {
    // With an ideal mast the directions are exact: (cos p cos t, sin p cos t, -sin t).
    MastParams ideal;
    ideal.rotation = Vec3d::Zero();
    ideal.translation = Vec3d::Zero();
    const Vec3d p = ideal.rover_from_masthead(0.5, -0.4) * ahead;
    EXPECT_NEAR(p.x(), std::cos(0.5) * std::cos(-0.4), 1e-15);
    EXPECT_NEAR(p.y(), std::sin(0.5) * std::cos(-0.4), 1e-15);
    EXPECT_NEAR(p.z(), -std::sin(-0.4), 1e-15);
  }
}

// From R = Rz(p)·Ry(t) = [cp·ct -sp cp·st; sp·ct cp sp·st; -st 0 ct]:
//   t = atan2(-R20, R22)   (ct > 0 for |t| < π/2, which the tilt limits guarantee)
//   p = atan2(-R01, R11)   (|p| < π)
// and, with offsets, these are pan + pan_offset and tilt + tilt_offset.
TEST(MastKinematics, PanTiltRecoveredFromTheRotation) {
  const PanTiltModel limits;
  const CounterRng rng(stream_key(7, 0, "pan_tilt_round_trip"));
  for (const double offset_scale : {0.0, 1.0}) {
    MastParams mast;
    mast.pan_offset = 0.05 * offset_scale;
    mast.tilt_offset = -0.03 * offset_scale;
    double worst = 0;
    for (uint64_t i = 0; i < 2000; ++i) {
      const double pan = limits.pan.min_rad + (limits.pan.max_rad - limits.pan.min_rad) * rng.uniform(i, 0);
      const double tilt = limits.tilt.min_rad + (limits.tilt.max_rad - limits.tilt.min_rad) * rng.uniform(i, 1);
      ASSERT_TRUE(limits.pan.within_limits(pan) && limits.tilt.within_limits(tilt));
      const Mat3d r = mast.mast_from_masthead(pan, tilt).rotation;
      const double tilt_back = std::atan2(-r(2, 0), r(2, 2)) - mast.tilt_offset;
      const double pan_back = std::atan2(-r(0, 1), r(1, 1)) - mast.pan_offset;
      EXPECT_NEAR(pan_back, pan, 1e-12) << i;
      EXPECT_NEAR(tilt_back, tilt, 1e-12) << i;
      EXPECT_NEAR(r(2, 1), 0.0, 1e-15);  // the tilt axis stays horizontal in the mast frame
      worst = std::max({worst, std::abs(pan_back - pan), std::abs(tilt_back - tilt)});
    }
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.3g", worst);
    RecordProperty(offset_scale == 0 ? "worst_error_rad" : "worst_error_with_offsets_rad", buf);
    std::printf("pan/tilt round trip (offsets %s): worst error %s rad over 2000 poses\n",
                offset_scale == 0 ? "0" : "0.05, -0.03", buf);
  }
}

// Points in front of a camera, in its model's frame: along the rays of a pixel grid, 1.5-30 m out.
std::vector<Vec3d> points_in_view(const camera::CameraModel& m) {
  std::vector<Vec3d> out;
  int k = 0;
  for (int i = 0; i <= 4; ++i) {
    for (int j = 0; j <= 4; ++j) {
      const camera::Vec2d px(m.width * (0.05 + 0.225 * i), m.height * (0.05 + 0.225 * j));
      const auto ray = camera::unproject(m, px);
      if (!ray) continue;
      const double range = 1.5 + 28.5 * ((k++ * 7) % 25) / 24.0;
      out.push_back(ray->origin + range * ray->direction);
    }
  }
  return out;
}

TEST(RigModels, MastheadCameraInRoverFrameMatchesTheMovedPoints) {
  const Rig rig = default_rig();
  int checked = 0;
  for (const RigCamera& cam : rig.cameras) {
    if (cam.mount != Mount::masthead) continue;
    const std::vector<Vec3d> in_masthead = points_in_view(cam.model);
    ASSERT_GE(in_masthead.size(), 20u) << cam.name;
    for (const auto& [pan, tilt] : std::vector<std::pair<double, double>>{{0, 0}, {0.5, -0.4}, {-2.1, 0.6}, {2.9, -1.3}}) {
      const camera::CameraModel in_rover = rig.model_in_rover(cam, pan, tilt);
      const Rigid3 rover_from_masthead = rig.mast.rover_from_masthead(pan, tilt);
      for (const Vec3d& pm : in_masthead) {
        const Vec3d p_in_rover = rover_from_masthead * pm;
        const auto q_rover = camera::project(in_rover, p_in_rover);
        const auto q_masthead = camera::project(cam.model, rover_from_masthead.inverse() * p_in_rover);
        ASSERT_TRUE(q_rover && q_masthead) << cam.name;
        EXPECT_LT((*q_rover - *q_masthead).norm(), 1e-9) << cam.name << " pan " << pan << " tilt " << tilt;
        ++checked;
      }
      // Panning moves the camera: at a different pose the same rover point lands elsewhere.
      if (pan != 0) {
        const camera::CameraModel at_zero = rig.model_in_rover(cam, 0, 0);
        EXPECT_GT((at_zero.c() - in_rover.c()).norm(), 1e-3) << cam.name;
      }
    }
  }
  EXPECT_GE(checked, 4 * 4 * 20);
}

TEST(RigModels, BodyCamerasDoNotMoveWithPanTilt) {
  const Rig rig = default_rig();
  int bodies = 0;
  for (const RigCamera& cam : rig.cameras) {
    if (cam.mount != Mount::body) continue;
    ++bodies;
    const std::vector<Vec3d> pts = points_in_view(cam.model);
    for (const auto& [pan, tilt] : std::vector<std::pair<double, double>>{{0, 0}, {0.5, -0.4}, {-2.1, 0.6}}) {
      const camera::CameraModel m = rig.model_in_rover(cam, pan, tilt);
      EXPECT_EQ(m.c(), cam.model.c());
      EXPECT_EQ(m.a(), cam.model.a());
      EXPECT_EQ(m.h(), cam.model.h());
      EXPECT_EQ(m.v(), cam.model.v());
      for (const Vec3d& p : pts) {
        const auto q = camera::project(m, p), q0 = camera::project(cam.model, p);
        ASSERT_TRUE(q && q0);
        EXPECT_EQ(*q, *q0);
      }
    }
  }
  EXPECT_EQ(bodies, 2);
}

TEST(RigModels, UnknownCameraNamesTheKnownOnes) {
  const Rig rig = default_rig();
  try {
    (void)rig.camera("nope");
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    const std::string what = e.what();
    for (const char* n : {"nope", "pancam_left", "navcam_right", "hazcam_left"}) {
      EXPECT_NE(what.find(n), std::string::npos) << what;
    }
  }
}

}  // namespace
}  // namespace mastsim::rover
