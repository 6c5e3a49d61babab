#pragma once
// The true mast's departures from the kinematic model of rig.hpp (docs/errors.md). The model a
// calibration fits is
//   mast_from_masthead = Rz(pan + pan_offset) · Ry(tilt + tilt_offset)
// with pan and tilt the encoder readings. A real pan/tilt unit differs from it in four ways:
//
//  - transmission error: the output of a gear train lags or leads its input by a periodic error,
//    once per output revolution (eccentricity of the output stage) and at the gear mesh (twice per
//    wave-generator revolution for a harmonic drive: 2·ratio per output revolution);
//  - backlash (lost motion): the output lags the motor by half the lost motion against the
//    direction of the last move. The encoders read the motor side, so they do not see it. The
//    tilt drive is held against one flank by the head's weight (its centre of mass ahead of the
//    tilt axis: a torque of one sign over the whole tilt range), so its lost motion is a constant
//    offset, which the tilt offset absorbs; the pan axis is vertical and has no such preload;
//  - bending under gravity: the head droops about the tilt axis by sag·cos(tilt) (the weight's
//    moment arm about the axis goes as the cosine of the tilt);
//  - axis wobble: each axis tilts as it turns (bearing error motion). The part that turns rigidly
//    with the axis is a fixed misalignment the calibration absorbs; the twice-per-revolution part
//    is modelled: a rotation by wobble about an axis perpendicular to the joint's, at angle
//    2·angle + phase.
//
// Zero by default: the kinematic model is exact.
#include "geometry/rigid.hpp"

namespace mastsim::rover {

struct Transmission {
  double once_amp = 0, once_phase = 0;  // once per output revolution, radians
  double mesh_amp = 0, mesh_phase = 0;  // at the mesh frequency, radians
  int mesh_per_rev = 0;                 // mesh cycles per output revolution (harmonic drive: 2 × ratio)
  // The output angle minus the input angle at output angle `angle`.
  double error(double angle) const;
};

struct MastMechanics {
  Transmission pan_te, tilt_te;
  double pan_backlash = 0;   // the pan drive's full lost motion, radians
  double tilt_preload = 0;   // half the tilt drive's lost motion, taken up by the head's weight (constant)
  double sag = 0;            // droop about the tilt axis at tilt 0, radians (head down)
  double pan_wobble = 0, pan_wobble_phase = 0;    // the pan axis' twice-per-revolution tilt, radians
  double tilt_wobble = 0, tilt_wobble_phase = 0;  // the tilt axis' twice-per-revolution tilt, radians

  bool active() const;

  // The physical joint angles for the commanded (motor-side, as the encoders read) angles, with
  // `pan_approach` the sign of the last pan move (+1, -1; 0: unknown, mid-backlash).
  struct Angles {
    double pan = 0, tilt = 0;
  };
  Angles physical(double pan, double tilt, int pan_approach) const;

  // mast_from_masthead's rotation with these departures, for the kinematic offsets given.
  geometry::Mat3d mast_from_masthead(double pan, double tilt, int pan_approach, double pan_offset, double tilt_offset) const;
};

// The pan approach (the sign of the last pan move, which side of the backlash the drive rests on)
// after a move from `from` to `to`: +1 or -1 by the move's sign, `approach` for no move.
int approach_after(int approach, double from, double to);

}  // namespace mastsim::rover
