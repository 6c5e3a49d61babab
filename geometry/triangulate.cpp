#include "geometry/triangulate.hpp"

#include <Eigen/SVD>

namespace mastsim::geometry {

std::optional<RayPair> triangulate_midpoint(const Vec3d& o0, const Vec3d& d0_in, const Vec3d& o1,
                                            const Vec3d& d1_in) {
  const double n0 = d0_in.norm(), n1 = d1_in.norm();
  if (!(n0 > 0) || !(n1 > 0)) return std::nullopt;
  const Vec3d d0 = d0_in / n0, d1 = d1_in / n1;
  const double b = d0.dot(d1);
  const double denom = 1.0 - b * b;  // sin² of the angle between the rays
  if (!(denom > 1e-24)) return std::nullopt;
  const Vec3d w = o0 - o1;
  const double d = d0.dot(w), e = d1.dot(w);
  const double s = (b * e - d) / denom;
  const double t = (e - b * d) / denom;
  if (s <= 0 || t <= 0) return std::nullopt;
  const Vec3d p0 = o0 + s * d0, p1 = o1 + t * d1;
  return RayPair{0.5 * (p0 + p1), (p0 - p1).norm(), s, t};
}

std::optional<AbsoluteOrientation> absolute_orientation(const std::vector<Vec3d>& from,
                                                        const std::vector<Vec3d>& to) {
  const size_t n = from.size();
  if (n < 3 || to.size() != n) return std::nullopt;
  Vec3d mf = Vec3d::Zero(), mt = Vec3d::Zero();
  for (size_t i = 0; i < n; ++i) {
    mf += from[i];
    mt += to[i];
  }
  mf /= static_cast<double>(n);
  mt /= static_cast<double>(n);
  Mat3d cov = Mat3d::Zero();
  double spread = 0;
  for (size_t i = 0; i < n; ++i) {
    cov += (to[i] - mt) * (from[i] - mf).transpose();
    spread += (from[i] - mf).squaredNorm();
  }
  Eigen::JacobiSVD<Mat3d> svd(cov, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Vector3d sv = svd.singularValues();
  // Collinear points leave the rotation about their line undetermined.
  if (!(spread > 0) || sv(1) <= 1e-12 * sv(0)) return std::nullopt;
  Mat3d s = Mat3d::Identity();
  if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0) s(2, 2) = -1;
  const Mat3d r = svd.matrixU() * s * svd.matrixV().transpose();
  const Rigid3 t{r, mt - r * mf};
  double ss = 0;
  for (size_t i = 0; i < n; ++i) ss += (t * from[i] - to[i]).squaredNorm();
  return AbsoluteOrientation{t, std::sqrt(ss / static_cast<double>(n))};
}

}  // namespace mastsim::geometry
