#include "rover/mechanics.hpp"

#include <cmath>

#include <Eigen/Geometry>

namespace mastsim::rover {

using geometry::Mat3d;
using geometry::Vec3d;

double Transmission::error(double angle) const {
  double e = once_amp * std::sin(angle + once_phase);
  if (mesh_per_rev > 0) e += mesh_amp * std::sin(mesh_per_rev * angle + mesh_phase);
  return e;
}

bool MastMechanics::active() const {
  return pan_te.once_amp != 0 || pan_te.mesh_amp != 0 || tilt_te.once_amp != 0 || tilt_te.mesh_amp != 0 ||
         pan_backlash != 0 || tilt_preload != 0 || sag != 0 || pan_wobble != 0 || tilt_wobble != 0;
}

MastMechanics::Angles MastMechanics::physical(double pan, double tilt, int pan_approach) const {
  Angles a;
  const double dir = pan_approach > 0 ? 1.0 : pan_approach < 0 ? -1.0 : 0.0;
  a.pan = pan + pan_te.error(pan) - dir * pan_backlash / 2;
  a.tilt = tilt + tilt_te.error(tilt) + tilt_preload - sag * std::cos(tilt);
  return a;
}

Mat3d MastMechanics::mast_from_masthead(double pan, double tilt, int pan_approach, double pan_offset,
                                        double tilt_offset) const {
  const Angles a = physical(pan, tilt, pan_approach);
  const double wp = 2 * pan + pan_wobble_phase, wt = 2 * tilt + tilt_wobble_phase;
  const Mat3d w_pan = Eigen::AngleAxisd(pan_wobble, Vec3d(std::cos(wp), std::sin(wp), 0)).toRotationMatrix();
  const Mat3d w_tilt = Eigen::AngleAxisd(tilt_wobble, Vec3d(std::cos(wt), 0, std::sin(wt))).toRotationMatrix();
  return w_pan * geometry::rot_z(a.pan + pan_offset) * w_tilt * geometry::rot_y(a.tilt + tilt_offset);
}

int approach_after(int approach, double from, double to) { return to > from ? 1 : to < from ? -1 : approach; }

}  // namespace mastsim::rover
