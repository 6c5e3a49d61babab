#pragma once
// Error profiles (`--noise`; docs/errors.md): what departs from the ideal in a simulated
// campaign, each source named, with a physically justified magnitude, drawn from the dataset's
// counter-based seed (the same seed: the same rover in every dataset of a campaign).
//
//   off      nothing: exact images, joints and survey;
//   default  the sensor (shot and read noise, 12-bit), the total station (2 mm per axis) and the
//            encoders (5e-5 rad before 1e-4 rad steps);
//   rocky8   default, plus the mast's mechanics (rover/mechanics.hpp): transmission error,
//            backlash, bending under gravity and axis wobble, at the sizes of a small harmonic-
//            drive pan/tilt unit; a person's aim when clicking a target (1 px at 1:1); and the
//            survey targets' centring (prisms 1 mm per session, tapes 0.5 mm per shot); and
//            the cameras' mount shift after the camera calibration (0.3 mrad masthead, 0.5 body);
//            and the rover's settling after it (0.2 mrad roll and pitch, 0.1 mrad yaw); and each
//            lens's decentering, which the JPL models cannot represent (P1, P2: 2e-4).
#include <cstdint>
#include <string>
#include <vector>

#include "camera/camera_model.hpp"
#include "rover/mechanics.hpp"

namespace mastsim::rover {

struct ErrorProfile {
  std::string name = "default";
  bool noise = true;         // the default profile's sensor, survey and encoder noise
  MastMechanics mechanics;   // zero unless rocky8
  // A person's click on a target: the aim's σ (px, per axis) before the integer pixel. 0: the
  // click is the nearest pixel (quantisation only).
  double click_aim_px = 0;
  // The survey's targets beyond the instrument's noise: a prism sits over its mount point to
  // within this (σ per axis, metres; fixed for a session: one dataset), and the instrument's
  // crosshair finds a tape's centre to within this (σ per axis, every shot).
  double prism_centring_m = 0;
  double tape_aim_m = 0;
  // Each camera's mount turns a little between the camera-calibration session and the sessions
  // after it (handling, thermal): a rotation about its optical centre, σ per axis (radians),
  // drawn once per camera.
  double mount_shift_mast_rad = 0;
  double mount_shift_body_rad = 0;
  // The rover settles on its wheels between the camera-calibration session and the sessions after
  // it (tyres and suspension taking up the load, the floor giving): a turn about its origin on the
  // ground, σ per axis (radians) for roll and pitch and for yaw, drawn once per seed. It moves
  // the prisms with the rover, so it matters where a later session takes an earlier session's
  // rover frame (the same prism measurements: calibrate mast).
  double settle_tilt_rad = 0;
  double settle_yaw_rad = 0;
  // Each true lens's decentering (camera::Decentering, Brown–Conrady's tangential terms in OpenCV's
  // convention): P1 and P2 drawn once per camera with this σ, the same in every session. The
  // solvers still fit CAHVOR or CAHVORE, which cannot represent it.
  double lens_decentering = 0;
};

// The mount shift of camera `name` (a rotation to apply in its mount frame about its centre).
geometry::Mat3d mount_shift(const ErrorProfile& profile, uint64_t seed, const std::string& name, bool body);

// The decentering of camera `name`'s true lens (inactive when the profile has none).
camera::Decentering lens_decentering(const ErrorProfile& profile, uint64_t seed, const std::string& name);

// The settling of the rover after the camera calibration: the rotation R with
// site_from_rover(settled) = site_from_rover · (R, 0), from the profile's σ and the seed (the
// identity when both σ are zero).
geometry::Mat3d settling(const ErrorProfile& profile, uint64_t seed);

// The profile names, in order.
const std::vector<std::string>& error_profile_names();

// rocky8's sources beyond the default noise, by name (docs/errors.md): transmission, backlash
// (the pan's lost motion and the tilt's preload), sag, wobble, centring (prisms and tapes),
// mount-shift, aim, settling and lens.
const std::vector<std::string>& rocky8_sources();
// std::invalid_argument ("'x' is not a rocky8 source (…)", "'x' is named twice") unless every
// name is one of rocky8_sources(), each once.
void check_rocky8_sources(const std::vector<std::string>& names);

// The profile `name` for `seed`; std::invalid_argument naming the profiles for another name.
// An error budget runs rocky8 with some of its sources: `rocky8:only=a,b` keeps only those
// (on top of the default noise), `rocky8:without=a,b` drops them. Every source keeps the values
// it has in rocky8 (its draws come from its own streams), so the runs share their random numbers.
ErrorProfile make_error_profile(const std::string& name, uint64_t seed);

// Whether `name` is a profile make_error_profile accepts.
bool is_error_profile(const std::string& name);

}  // namespace mastsim::rover
