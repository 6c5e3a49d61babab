#include "rover/error_profile.hpp"

#include <algorithm>
#include <stdexcept>

#include "camera/camera_model.hpp"
#include "core/random.hpp"
#include "geometry/rotation.hpp"

namespace mastsim::rover {

const std::vector<std::string>& error_profile_names() {
  static const std::vector<std::string> names = {"off", "default", "rocky8"};
  return names;
}

const std::vector<std::string>& rocky8_sources() {
  static const std::vector<std::string> names = {"transmission", "backlash", "sag", "wobble", "centring", "mount-shift", "aim", "settling", "lens"};
  return names;
}

void check_rocky8_sources(const std::vector<std::string>& names) {
  const auto& all = rocky8_sources();
  for (size_t i = 0; i < names.size(); ++i) {
    if (std::find(all.begin(), all.end(), names[i]) == all.end()) {
      std::string known;
      for (const std::string& a : all) known += (known.empty() ? "" : ", ") + a;
      throw std::invalid_argument("'" + names[i] + "' is not a rocky8 source (" + known + ")");
    }
    if (std::find(names.begin(), names.begin() + static_cast<long>(i), names[i]) != names.begin() + static_cast<long>(i))
      throw std::invalid_argument("'" + names[i] + "' is named twice");
  }
}

namespace {

ErrorProfile make_rocky8(uint64_t seed);

// Zero source `s` of a rocky8 profile.
void drop_source(ErrorProfile& p, const std::string& s) {
  MastMechanics& m = p.mechanics;
  if (s == "transmission") m.pan_te = m.tilt_te = Transmission{};
  else if (s == "backlash") m.pan_backlash = m.tilt_preload = 0;
  else if (s == "sag") m.sag = 0;
  else if (s == "wobble") m.pan_wobble = m.tilt_wobble = 0;
  else if (s == "centring") p.prism_centring_m = p.tape_aim_m = 0;
  else if (s == "mount-shift") p.mount_shift_mast_rad = p.mount_shift_body_rad = 0;
  else if (s == "aim") p.click_aim_px = 0;
  else if (s == "settling") p.settle_tilt_rad = p.settle_yaw_rad = 0;
  else if (s == "lens") p.lens_decentering = 0;
}

}  // namespace

ErrorProfile make_error_profile(const std::string& name, uint64_t seed) {
  ErrorProfile p;
  p.name = name;
  if (name == "off") {
    p.noise = false;
    return p;
  }
  if (name == "default") return p;
  if (name == "rocky8") return make_rocky8(seed);
  const std::string only = "rocky8:only=", without = "rocky8:without=";
  const bool is_only = name.rfind(only, 0) == 0;
  if (!is_only && name.rfind(without, 0) != 0)
    throw std::invalid_argument("'" + name + "' is not off, default, rocky8, rocky8:only=SOURCES or rocky8:without=SOURCES");
  const std::string list = name.substr(is_only ? only.size() : without.size());
  std::vector<std::string> chosen;
  for (size_t at = 0;;) {
    const size_t comma = list.find(',', at);
    chosen.push_back(list.substr(at, comma == std::string::npos ? std::string::npos : comma - at));
    if (comma == std::string::npos) break;
    at = comma + 1;
  }
  try {
    check_rocky8_sources(chosen);
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument("'" + name + "': " + e.what());
  }
  p = make_rocky8(seed);
  p.name = name;
  for (const std::string& s : rocky8_sources())
    if ((std::find(chosen.begin(), chosen.end(), s) != chosen.end()) != is_only) drop_source(p, s);
  return p;
}

geometry::Mat3d settling(const ErrorProfile& profile, uint64_t seed) {
  if (profile.settle_tilt_rad == 0 && profile.settle_yaw_rad == 0) return geometry::Mat3d::Identity();
  const CounterRng rng(stream_key(seed, 0, "rocky8/settling"));
  return geometry::rotation_from_vector(
      {profile.settle_tilt_rad * rng.normal(0, 0), profile.settle_tilt_rad * rng.normal(0, 1), profile.settle_yaw_rad * rng.normal(0, 2)});
}

bool is_error_profile(const std::string& name) {
  try {
    make_error_profile(name, 0);
    return true;
  } catch (const std::invalid_argument&) {
    return false;
  }
}

namespace {

ErrorProfile make_rocky8(uint64_t seed) {
  ErrorProfile p;
  p.name = "rocky8";
  // The magnitudes and their sources: docs/errors.md. Phases are uniform, from the seed.
  const CounterRng rng(stream_key(seed, 0, "rocky8/mechanics"));
  int k = 0;
  auto phase = [&] { return 2 * camera::kPi * rng.uniform(k++); };
  constexpr double arcmin = camera::kPi / (180 * 60);
  MastMechanics& m = p.mechanics;
  // Harmonic drive, size 11-17 at ratio 100: transmission accuracy 1.5 arcmin peak to peak over
  // an output revolution (the maker's standard grade): a once-per-output-revolution term and the
  // ripple at twice per wave-generator revolution.
  for (Transmission* t : {&m.pan_te, &m.tilt_te}) {
    t->once_amp = 0.5 * arcmin;
    t->once_phase = phase();
    t->mesh_amp = 0.25 * arcmin;
    t->mesh_per_rev = 200;
    t->mesh_phase = phase();
  }
  m.pan_backlash = 1.0 * arcmin;   // lost motion of the pan drive
  m.tilt_preload = 0.5 * arcmin;   // half the tilt drive's, taken up by the head's weight
  m.sag = 0.3e-3;                  // head droop at tilt 0: gear wind-up and mast bending
  constexpr double arcsec = arcmin / 60;
  m.pan_wobble = 15 * arcsec;      // bearing tilt error motion
  m.pan_wobble_phase = phase();
  m.tilt_wobble = 10 * arcsec;
  m.tilt_wobble_phase = phase();
  // A hand on a mouse at 1:1 display marks a good target to 1-3 px (PhotoModeler's guidance for
  // manual marking); 1 px per axis, before the integer pixel.
  p.click_aim_px = 1.0;
  // Leica gives 1.0 mm for the centring of its round GPR1 prism (0.3 mm for the GPH1P precision
  // prism); the rover's prisms are taken as round prisms on poles, set up anew for each session.
  // A tape's centre, picked by the crosshair, 0.5 mm.
  p.prism_centring_m = 1.0e-3;
  p.tape_aim_m = 0.5e-3;
  // [estimate] A 10 K swing across an aluminium bracket, or 10-20 µm of bolt slip across a 40 mm
  // pattern: 0.25-0.5 mrad.
  p.mount_shift_mast_rad = 0.3e-3;
  p.mount_shift_body_rad = 0.5e-3;
  // [estimate] A rover standing on a lab floor between sessions: its tyres and suspension creep
  // by some 0.1 mm over a 0.5-0.7 m track and wheelbase, 0.2 mrad in roll and pitch; half that in
  // yaw, which only wheel slip can turn.
  p.settle_tilt_rad = 0.2e-3;
  p.settle_yaw_rad = 0.1e-3;
  // [estimate] Decentering from lens elements assembled off-axis: consumer lenses calibrate to
  // P1, P2 of about 1e-3 (OpenCV's convention, normalised by the focal length); metric and
  // scientific lenses are assembled to a few times tighter tolerances, "much smaller than radial"
  // (PhotoModeler). 2e-4: 0.07 px at a Pancam corner, 0.19 px at a Navcam's.
  p.lens_decentering = 2e-4;
  return p;
}

}  // namespace

camera::Decentering lens_decentering(const ErrorProfile& profile, uint64_t seed, const std::string& name) {
  if (profile.lens_decentering == 0) return {};
  const CounterRng rng(stream_key(seed, 0, "rocky8/lens/" + name));
  return {profile.lens_decentering * rng.normal(0), profile.lens_decentering * rng.normal(1)};
}

geometry::Mat3d mount_shift(const ErrorProfile& profile, uint64_t seed, const std::string& name, bool body) {
  const double s = body ? profile.mount_shift_body_rad : profile.mount_shift_mast_rad;
  if (s == 0) return geometry::Mat3d::Identity();
  const CounterRng rng(stream_key(seed, 0, "rocky8/mount-shift/" + name));
  return geometry::rot_x(s * rng.normal(0)) * geometry::rot_y(s * rng.normal(1)) * geometry::rot_z(s * rng.normal(2));
}

}  // namespace mastsim::rover
