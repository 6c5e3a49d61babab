#pragma once
// Internal parameters of the CAHV part (cmod_cahv_internal) and CAHV <-> (K, R, t).
#include "camera/cahv.hpp"

namespace mastsim::camera {

struct InternalParams {
  double hs, hc, vs, vc;
  double theta;   // -π/2 for orthogonal H', V' (right-handed, no skew)
  Vec3d h_prime;  // unit
  Vec3d v_prime;  // unit
};

// hc = A·H, hs = |A×H|, H' = (H - hc A)/hs; the same for V; θ = atan2((V×H)·A, (A×V)·(A×H)).
InternalParams internal_params(const Vec3d& a, const Vec3d& h, const Vec3d& v);

// Pinhole form: p_cam = R p + t (camera x right, y down, z forward), q ~ K p_cam with
// K = [fx s cx; 0 fy cy; 0 0 1].
struct PinholeKRt {
  Mat3d k;
  Mat3d r;
  Vec3d t;
};

PinholeKRt krt_from_cahv(const Cahv<double>& m);
Cahv<double> cahv_from_krt(const PinholeKRt& krt);

}  // namespace mastsim::camera
