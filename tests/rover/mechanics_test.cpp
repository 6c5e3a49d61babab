// The mast's mechanics (rover/mechanics.hpp) against their laws written out by hand: backlash
// moves the output by its size on a reversal, the transmission error is the stated periodic
// function, the head droops by sag·cos(tilt), an axis' twice-per-revolution wobble turns the head
// about a horizontal axis at twice the joint angle; zero mechanics leave the kinematic model
// exact; the rocky8 profile's draws are deterministic and its magnitudes the documented ones.
#include <gtest/gtest.h>

#include <functional>

#include <cmath>

#include <Eigen/Geometry>

#include "camera/model_file.hpp"
#include "camera/move.hpp"
#include "rover/error_profile.hpp"
#include "rover/rig.hpp"

namespace mastsim::rover {
namespace {

using geometry::Mat3d;
constexpr double kPi = 3.14159265358979323846;
constexpr double arcmin = kPi / (180 * 60);

// The rotation taking the ideal head (the kinematic model at the commanded joints) to the
// mechanics' head, in the mast frame.
Mat3d head_error(const MastMechanics& m, double pan, double tilt, int approach) {
  const Mat3d ideal = geometry::rot_z(pan) * geometry::rot_y(tilt);
  return m.mast_from_masthead(pan, tilt, approach, 0, 0) * ideal.transpose();
}

// Without mechanics a rig's models are the kinematic model's, whatever the approach (same text).
TEST(Mechanics, ZeroLeavesTheKinematicModelExact) {
  const Rig rig = default_rig();
  ASSERT_FALSE(rig.mechanics.active());
  const RigCamera& cam = rig.camera("pancam_left");
  const std::string ideal = camera::format_model(camera::move_model(cam.model, rig.mast.rover_from_masthead(0.3, -0.4)), {});
  for (int approach : {-1, 0, 1}) EXPECT_EQ(camera::format_model(rig.model_in_rover(cam, 0.3, -0.4, approach), {}), ideal);
}

// A reversal moves the pan output by the whole lost motion b (the output lags the motor by b/2
// against the move), about the pan axis; the tilt drive's lost motion is a constant, the same for
// either approach. Exact to rounding (1e-12 rad).
TEST(Mechanics, BacklashMovesThePanByItsSizeOnAReversal) {
  MastMechanics m;
  m.pan_backlash = 1.0 * arcmin;
  m.tilt_preload = 0.5 * arcmin;
  for (const double pan : {-1.2, 0.0, 0.7}) {
    const auto up = m.physical(pan, -0.3, +1), down = m.physical(pan, -0.3, -1), mid = m.physical(pan, -0.3, 0);
    EXPECT_NEAR(down.pan - up.pan, m.pan_backlash, 1e-15);
    EXPECT_NEAR(mid.pan, pan, 1e-15);
    EXPECT_NEAR(up.pan, pan - m.pan_backlash / 2, 1e-15);
    EXPECT_EQ(up.tilt, down.tilt);
    EXPECT_NEAR(up.tilt, -0.3 + m.tilt_preload, 1e-15);
    // The head turns about the mast's z axis by the lost motion between the two approaches.
    const Eigen::AngleAxisd d(m.mast_from_masthead(pan, -0.3, -1, 0, 0) * m.mast_from_masthead(pan, -0.3, +1, 0, 0).transpose());
    EXPECT_NEAR(d.angle(), m.pan_backlash, 1e-12);
    EXPECT_NEAR(std::abs(d.axis().z()), 1.0, 1e-9);
  }
  EXPECT_EQ(approach_after(-1, 0.1, 0.2), 1);
  EXPECT_EQ(approach_after(1, 0.2, 0.1), -1);
  EXPECT_EQ(approach_after(-1, 0.2, 0.2), -1);  // no move: the drive stays on its side
  EXPECT_EQ(approach_after(1, 0.2, 0.2), 1);
}

// e(θ) = a1 sin(θ + φ1) + a2 sin(200 θ + φ2), evaluated by hand; periodic in 2π, its ripple in
// 2π/200.
TEST(Mechanics, TransmissionErrorIsItsPeriodicLaw) {
  Transmission t;
  t.once_amp = 0.5 * arcmin;
  t.once_phase = 0.3;
  t.mesh_amp = 0.25 * arcmin;
  t.mesh_phase = 1.1;
  t.mesh_per_rev = 200;
  for (const double a : {-2.0, -0.01, 0.0, 0.4, 1.3}) {
    const double hand = 0.5 * arcmin * std::sin(a + 0.3) + 0.25 * arcmin * std::sin(200 * a + 1.1);
    EXPECT_NEAR(t.error(a), hand, 1e-18);
    EXPECT_NEAR(t.error(a + 2 * kPi), t.error(a), 1e-15);
  }
  Transmission ripple = t;
  ripple.once_amp = 0;
  EXPECT_NEAR(ripple.error(0.4 + 2 * kPi / 200), ripple.error(0.4), 1e-15);
  MastMechanics m;
  m.pan_te = t;
  m.tilt_te = t;
  const auto a = m.physical(0.4, -0.2, 0);
  EXPECT_NEAR(a.pan - 0.4, t.error(0.4), 1e-15);
  EXPECT_NEAR(a.tilt + 0.2, t.error(-0.2), 1e-15);
}

// The head droops (tilt down, negative) by sag·cos(tilt), about the tilt axis: looking level it
// is the whole sag, looking 60° down half of it.
TEST(Mechanics, BendingFollowsTheCosineOfTilt) {
  MastMechanics m;
  m.sag = 0.3e-3;
  for (const double tilt : {0.0, -0.5, -kPi / 3, 0.4}) {
    EXPECT_NEAR(m.physical(0.2, tilt, 0).tilt - tilt, -m.sag * std::cos(tilt), 1e-15);
    const Eigen::AngleAxisd e(head_error(m, 0.2, tilt, 0));
    EXPECT_NEAR(e.angle(), m.sag * std::cos(tilt), 1e-12);
  }
  EXPECT_NEAR(m.physical(0, -kPi / 3, 0).tilt + kPi / 3, -0.5 * m.sag, 1e-15);
}

// The pan axis' wobble: the head turns by w about the horizontal axis at azimuth 2·pan + φ. In
// the head's own frame that error changes with the pan (so no fixed mount misalignment can take
// it up); in the mast frame it comes back after half a turn.
TEST(Mechanics, PanWobbleTurnsTheHeadAboutAHorizontalAxisAtTwiceThePan) {
  MastMechanics m;
  m.pan_wobble = 15.0 / 3600 * kPi / 180;
  m.pan_wobble_phase = 0.7;
  for (const double pan : {-1.0, 0.0, 0.5, 2.0}) {
    const Eigen::AngleAxisd e(head_error(m, pan, -0.3, 0));
    EXPECT_NEAR(e.angle(), m.pan_wobble, 1e-12);
    EXPECT_NEAR(std::abs(e.axis().z()), 0, 1e-9);
    const double az = std::atan2(e.axis().y(), e.axis().x());
    EXPECT_NEAR(std::abs(std::sin(az - (2 * pan + 0.7))), 0, 1e-9);
  }
  auto in_head = [&](double pan) {
    const Mat3d ideal = geometry::rot_z(pan) * geometry::rot_y(-0.3);
    return Mat3d(ideal.transpose() * m.mast_from_masthead(pan, -0.3, 0, 0, 0));
  };
  // A quarter turn apart, the head-frame errors differ by √2·w (their axes a quarter turn apart).
  EXPECT_NEAR(Eigen::AngleAxisd(in_head(kPi / 2) * in_head(0.0).transpose()).angle(), std::sqrt(2.0) * m.pan_wobble, 1e-9);
  EXPECT_LT((head_error(m, 0.5, -0.3, 0) - head_error(m, 0.5 + kPi, -0.3, 0)).norm(), 1e-12);
  // The tilt axis wobbles the same way about an axis in the head's x-z plane.
  MastMechanics t;
  t.tilt_wobble = 10.0 / 3600 * kPi / 180;
  const Eigen::AngleAxisd e(geometry::rot_z(0.3).transpose() * head_error(t, 0.3, -0.4, 0) * geometry::rot_z(0.3));
  EXPECT_NEAR(e.angle(), t.tilt_wobble, 1e-12);
  EXPECT_NEAR(e.axis().y(), 0, 1e-9);
}

// rocky8: the same seed, the same rover; another seed, other phases; the documented magnitudes;
// off and default have no mechanics; an unknown name is refused naming the profiles.
TEST(ErrorProfile, Rocky8IsDeterministicWithTheDocumentedMagnitudes) {
  const ErrorProfile a = make_error_profile("rocky8", 1), b = make_error_profile("rocky8", 1), c = make_error_profile("rocky8", 2);
  EXPECT_TRUE(a.noise);
  EXPECT_TRUE(a.mechanics.active());
  EXPECT_EQ(a.mechanics.pan_te.once_phase, b.mechanics.pan_te.once_phase);
  EXPECT_NE(a.mechanics.pan_te.once_phase, c.mechanics.pan_te.once_phase);
  EXPECT_DOUBLE_EQ(a.mechanics.pan_te.once_amp, 0.5 * arcmin);
  EXPECT_DOUBLE_EQ(a.mechanics.pan_te.mesh_amp, 0.25 * arcmin);
  EXPECT_EQ(a.mechanics.pan_te.mesh_per_rev, 200);
  EXPECT_DOUBLE_EQ(a.mechanics.pan_backlash, 1.0 * arcmin);
  EXPECT_DOUBLE_EQ(a.mechanics.sag, 0.3e-3);
  EXPECT_DOUBLE_EQ(a.click_aim_px, 1.0);
  EXPECT_EQ(make_error_profile("default", 1).click_aim_px, 0.0);
  EXPECT_FALSE(make_error_profile("default", 1).mechanics.active());
  EXPECT_TRUE(make_error_profile("default", 1).noise);
  EXPECT_FALSE(make_error_profile("off", 1).noise);
  try {
    make_error_profile("mars", 1);
    FAIL() << "accepted an unknown profile";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("rocky8"), std::string::npos);
  }
}

// An error budget's profiles: each source of rocky8 kept alone or dropped, with rocky8's own
// values (its own streams), the other sources zero or kept; bad selections refused by name.
TEST(ErrorProfile, SourcesAloneAndWithoutKeepRocky8sValues) {
  const ErrorProfile full = make_error_profile("rocky8", 4);
  // What each source contributes, as a number that is zero without it.
  const std::vector<std::pair<std::string, std::function<double(const ErrorProfile&)>>> probe = {
      {"transmission", [](const ErrorProfile& p) { return p.mechanics.pan_te.once_amp + p.mechanics.tilt_te.mesh_amp; }},
      {"backlash", [](const ErrorProfile& p) { return p.mechanics.pan_backlash + p.mechanics.tilt_preload; }},
      {"sag", [](const ErrorProfile& p) { return p.mechanics.sag; }},
      {"wobble", [](const ErrorProfile& p) { return p.mechanics.pan_wobble + p.mechanics.tilt_wobble; }},
      {"centring", [](const ErrorProfile& p) { return p.prism_centring_m + p.tape_aim_m; }},
      {"mount-shift", [](const ErrorProfile& p) { return p.mount_shift_mast_rad + p.mount_shift_body_rad; }},
      {"aim", [](const ErrorProfile& p) { return p.click_aim_px; }},
      {"settling", [](const ErrorProfile& p) { return p.settle_tilt_rad + p.settle_yaw_rad; }},
      {"lens", [](const ErrorProfile& p) { return p.lens_decentering; }},
  };
  ASSERT_EQ(probe.size(), rocky8_sources().size());
  for (size_t i = 0; i < probe.size(); ++i) {
    ASSERT_EQ(probe[i].first, rocky8_sources()[i]);
    const ErrorProfile only = make_error_profile("rocky8:only=" + probe[i].first, 4);
    const ErrorProfile without = make_error_profile("rocky8:without=" + probe[i].first, 4);
    EXPECT_TRUE(only.noise && without.noise);
    EXPECT_EQ(only.name, "rocky8:only=" + probe[i].first);
    for (size_t j = 0; j < probe.size(); ++j) {
      const double f = probe[j].second(full);
      ASSERT_GT(f, 0);
      EXPECT_EQ(probe[j].second(only), i == j ? f : 0.0) << probe[i].first << " alone, " << probe[j].first;
      EXPECT_EQ(probe[j].second(without), i == j ? 0.0 : f) << "without " << probe[i].first << ", " << probe[j].first;
    }
  }
  // The drawn phases are rocky8's, whatever is kept.
  EXPECT_EQ(make_error_profile("rocky8:only=transmission", 4).mechanics.pan_te.once_phase, full.mechanics.pan_te.once_phase);
  EXPECT_EQ(make_error_profile("rocky8:without=transmission,sag", 4).mechanics.tilt_wobble_phase, full.mechanics.tilt_wobble_phase);
  // Two sources at once; every source dropped is the default profile's noise alone.
  const ErrorProfile two = make_error_profile("rocky8:only=sag,aim", 4);
  EXPECT_EQ(two.mechanics.sag, full.mechanics.sag);
  EXPECT_EQ(two.click_aim_px, full.click_aim_px);
  EXPECT_EQ(two.mechanics.pan_backlash, 0.0);
  std::string all;
  for (const std::string& s : rocky8_sources()) all += (all.empty() ? "" : ",") + s;
  EXPECT_FALSE(make_error_profile("rocky8:without=" + all, 4).mechanics.active());
  for (const std::string bad : {"rocky8:only=", "rocky8:only=gears", "rocky8:without=sag,,aim", "rocky8:only=sag,sag", "rocky8:some=sag", "rocky8:"}) {
    EXPECT_FALSE(is_error_profile(bad)) << bad;
    try {
      make_error_profile(bad, 1);
      ADD_FAILURE() << "accepted " << bad;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(bad), std::string::npos) << e.what();
    }
  }
  EXPECT_TRUE(is_error_profile("rocky8:without=mount-shift"));
}

// Each lens's decentering: drawn once per camera name and seed from its own stream, the same in
// every profile that keeps it, none in the others; over many lenses the draws have rocky8's σ.
TEST(ErrorProfile, EachLensDrawsItsOwnDecentering) {
  const ErrorProfile r8 = make_error_profile("rocky8", 4);
  EXPECT_EQ(r8.lens_decentering, 2e-4);
  const camera::Decentering a = lens_decentering(r8, 4, "navcam_left");
  EXPECT_TRUE(a.active());
  const camera::Decentering again = lens_decentering(make_error_profile("rocky8:only=lens", 4), 4, "navcam_left");
  EXPECT_EQ(again.p1, a.p1);
  EXPECT_EQ(again.p2, a.p2);
  EXPECT_FALSE(lens_decentering(make_error_profile("rocky8:without=lens", 4), 4, "navcam_left").active());
  EXPECT_FALSE(lens_decentering(make_error_profile("default", 4), 4, "navcam_left").active());
  EXPECT_NE(lens_decentering(r8, 4, "navcam_right").p1, a.p1);
  EXPECT_NE(lens_decentering(r8, 5, "navcam_left").p1, a.p1);
  // 2000 lenses (names × seeds): the sample σ of 4000 normal draws is within 5 % of 2e-4 at
  // about 4.5 of its standard errors (σ/√(2n) = 1.1 %), the mean within 4.5 standard errors.
  double sum = 0, sum2 = 0;
  int n = 0;
  for (uint64_t seed = 0; seed < 500; ++seed)
    for (const char* cam : {"pancam_left", "pancam_right", "navcam_left", "hazcam_right"}) {
      const camera::Decentering d = lens_decentering(r8, seed, cam);
      for (const double x : {d.p1, d.p2}) {
        sum += x;
        sum2 += x * x;
        ++n;
      }
    }
  const double mean = sum / n, sigma = std::sqrt(sum2 / n - mean * mean);
  EXPECT_NEAR(sigma, 2e-4, 0.05 * 2e-4);
  EXPECT_LT(std::abs(mean), 4.5 * 2e-4 / std::sqrt(n));
}

}  // namespace
}  // namespace mastsim::rover
