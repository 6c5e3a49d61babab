#include "camera/internal.hpp"

#include <cmath>

namespace mastsim::camera {

InternalParams internal_params(const Vec3d& a, const Vec3d& h, const Vec3d& v) {
  InternalParams ip;
  ip.hc = a.dot(h);
  ip.hs = a.cross(h).norm();
  ip.h_prime = (h - ip.hc * a) / ip.hs;
  ip.vc = a.dot(v);
  ip.vs = a.cross(v).norm();
  ip.v_prime = (v - ip.vc * a) / ip.vs;
  ip.theta = std::atan2(v.cross(h).dot(a), a.cross(v).dot(a.cross(h)));
  return ip;
}

PinholeKRt krt_from_cahv(const Cahv<double>& m) {
  // RQ factorisation of the matrix with rows H, V, A (A is taken as the unit third row).
  const Vec3d a = m.a.normalized();
  const double cy = m.v.dot(a);
  const Vec3d vperp = m.v - cy * a;
  const double fy = vperp.norm();
  const Vec3d r2 = vperp / fy;
  const double cx = m.h.dot(a);
  const double s = (m.h - cx * a).dot(r2);
  const Vec3d hperp = m.h - cx * a - s * r2;
  const double fx = hperp.norm();
  const Vec3d r1 = hperp / fx;
  PinholeKRt out;
  out.k << fx, s, cx, 0, fy, cy, 0, 0, 1;
  out.r.row(0) = r1.transpose();
  out.r.row(1) = r2.transpose();
  out.r.row(2) = a.transpose();
  out.t = -out.r * m.c;
  return out;
}

Cahv<double> cahv_from_krt(const PinholeKRt& krt) {
  const Mat3d rows = krt.k * krt.r;  // rows H, V, A
  Cahv<double> m;
  m.c = -krt.r.transpose() * krt.t;
  m.h = rows.row(0).transpose();
  m.v = rows.row(1).transpose();
  m.a = rows.row(2).transpose();
  return m;
}

}  // namespace mastsim::camera
