#include "calib/body_fit.hpp"

#include <cmath>
#include <memory>
#include <set>
#include <variant>

#include <Eigen/Dense>

#include "calib/ceres_util.hpp"
#include "camera/move.hpp"

namespace mastsim::calib {
namespace {

using camera::Vec3;
using geometry::Rigid3;
using geometry::Vec3d;

// The whitened residual of one point, (project(K, R(w)(X − c) + c + τ) − q) / σ, for the
// parameters x = (w, τ): the correction's inverse maps the target frame's points into the frame
// of K, about the cameras' centre c so that w and τ are nearly independent.
struct BodyCost {
  const camera::ModelParams* model;
  Vec3d p_rel;  // X − c
  Vec3d centre;
  Eigen::Vector2d q;
  double inv_sigma;

  template <class T>
  bool operator()(const T* x, T* res) const {
    const T p[3] = {T(p_rel[0]), T(p_rel[1]), T(p_rel[2])};
    T r[3];
    ceres::AngleAxisRotatePoint(x, p, r);
    const Vec3<T> y(r[0] + T(centre[0]) + x[3], r[1] + T(centre[1]) + x[4], r[2] + T(centre[2]) + x[5]);
    return std::visit(
        [&](const auto& m) {
          const auto uv = camera::project(m.template cast<T>(), y);
          if (!uv) return false;
          res[0] = ((*uv)[0] - T(q[0])) * T(inv_sigma);
          res[1] = ((*uv)[1] - T(q[1])) * T(inv_sigma);
          return true;
        },
        *model);
  }
};

std::nullopt_t fail(std::string* error, const std::string& why) {
  if (error) *error = why;
  return std::nullopt;
}

}  // namespace

std::optional<BodyFitResult> fit_body_pose(const std::vector<camera::CameraModel>& models,
                                           const std::vector<BodyObservation>& observations, double huber_px,
                                           std::string* error) {
  if (models.empty()) return fail(error, "no cameras");
  if (!(huber_px > 0)) return fail(error, "the Huber scale must be positive");
  for (size_t i = 0; i < observations.size(); ++i) {
    const auto& o = observations[i];
    if (o.camera < 0 || o.camera >= static_cast<int>(models.size())) {
      return fail(error, "observation " + std::to_string(i) + ": camera " + std::to_string(o.camera) + " out of range");
    }
    if (!o.p.allFinite() || !o.q.allFinite() || !(o.sigma_px > 0) || !std::isfinite(o.sigma_px)) {
      return fail(error, "observation " + std::to_string(i) + ": a value is not finite or its sigma is not positive");
    }
  }
  BodyFitResult res;
  for (const auto& m : models) res.centre += m.c();
  res.centre /= static_cast<double>(models.size());

  std::array<double, 6> x{};  // (w, τ): identity
  std::set<int> dropped;
  int iterations = 0;
  bool converged = false;
  std::vector<ceres::ResidualBlockId> blocks;
  std::vector<int> used;  // observation index of each block
  // One robust solve over the observations not dropped; false when too few have an image.
  const auto solve = [&](ceres::Problem& problem) {
    blocks.clear();
    used.clear();
    for (size_t i = 0; i < observations.size(); ++i) {
      if (dropped.count(static_cast<int>(i))) continue;
      const auto& o = observations[i];
      const auto& m = models[static_cast<size_t>(o.camera)];
      // Only points the start sees: a point behind a camera has no residual to minimise.
      if (!camera::project(m, o.p)) continue;
      BodyCost c{&m.params, o.p - res.centre, res.centre, o.q, 1.0 / o.sigma_px};
      auto* cost = new ceres::AutoDiffCostFunction<BodyCost, 2, 6>(new BodyCost(c));
      blocks.push_back(problem.AddResidualBlock(cost, new ceres::HuberLoss(huber_px / o.sigma_px), x.data()));
      used.push_back(static_cast<int>(i));
    }
    if (used.size() < 6) return false;
    ceres::Solver::Summary summary;
    ceres::Solve(detail::solver_options(100, ceres::DENSE_QR, 1e-14), &problem, &summary);
    iterations += static_cast<int>(summary.iterations.size());
    converged = summary.termination_type == ceres::CONVERGENCE;
    return true;
  };

  auto problem = std::make_unique<ceres::Problem>();
  if (!solve(*problem)) return fail(error, "fewer than six points have an image");
  // Outliers: more than 3 Huber scales off the robust fit; then the inliers again.
  for (size_t b = 0; b < blocks.size(); ++b) {
    const auto& o = observations[static_cast<size_t>(used[b])];
    BodyCost c{&models[static_cast<size_t>(o.camera)].params, o.p - res.centre, res.centre, o.q, 1.0};
    double r[2];
    if (!c(x.data(), r) || std::hypot(r[0], r[1]) > 3 * huber_px) dropped.insert(used[b]);
  }
  if (!dropped.empty()) {
    problem = std::make_unique<ceres::Problem>();
    if (!solve(*problem)) return fail(error, "fewer than six points have an image after the outliers");
  }
  res.outliers.assign(dropped.begin(), dropped.end());
  res.iterations = iterations;
  res.converged = converged;

  // Residual statistics and the normal matrix at the solution (plain least squares weights).
  Eigen::Matrix<double, 6, 6> jtj = Eigen::Matrix<double, 6, 6>::Zero();
  const size_t nc = models.size();
  std::vector<Eigen::Vector2d> sum2(nc, Eigen::Vector2d::Zero());
  res.residual_max_px.assign(nc, 0.0);
  res.num_inliers.assign(nc, 0);
  double chi2 = 0;
  for (const int i : used) {
    const auto& o = observations[static_cast<size_t>(i)];
    const size_t k = static_cast<size_t>(o.camera);
    BodyCost c{&models[k].params, o.p - res.centre, res.centre, o.q, 1.0 / o.sigma_px};
    using J = ceres::Jet<double, 6>;
    std::array<J, 6> xj;
    for (int d = 0; d < 6; ++d) xj[static_cast<size_t>(d)] = J(x[static_cast<size_t>(d)], d);
    J r[2];
    if (!c(xj.data(), r)) continue;
    Eigen::Matrix<double, 2, 6> jac;
    jac.row(0) = r[0].v.transpose();
    jac.row(1) = r[1].v.transpose();
    jtj += jac.transpose() * jac;
    chi2 += r[0].a * r[0].a + r[1].a * r[1].a;
    const Eigen::Vector2d px(r[0].a * o.sigma_px, r[1].a * o.sigma_px);
    sum2[k] += px.cwiseAbs2();
    res.residual_max_px[k] = std::max(res.residual_max_px[k], px.norm());
    ++res.num_inliers[k];
  }
  res.residual_rms_px.assign(nc, Eigen::Vector2d::Zero());
  int inliers = 0;
  for (size_t k = 0; k < nc; ++k) {
    if (res.num_inliers[k] > 0) res.residual_rms_px[k] = (sum2[k] / res.num_inliers[k]).cwiseSqrt();
    inliers += res.num_inliers[k];
  }
  res.sigma0 = 2 * inliers > 6 ? std::sqrt(chi2 / (2 * inliers - 6)) : 0.0;
  // Observability: the normal matrix with unit-scaled columns.
  const Eigen::Matrix<double, 6, 1> scale = jtj.diagonal().cwiseMax(1e-300).cwiseSqrt().cwiseInverse();
  const Eigen::Matrix<double, 6, 6> scaled = scale.asDiagonal() * jtj * scale.asDiagonal();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> eig(scaled);
  if (!(eig.eigenvalues()(0) > 1e-12 * eig.eigenvalues()(5))) {
    return fail(error, "the points do not determine the correction (" + std::to_string(inliers) +
                           " points: too few boards, or all on one line of sight)");
  }
  res.covariance = scale.asDiagonal() * scaled.inverse() * scale.asDiagonal() * (res.sigma0 * res.sigma0);

  // The correction: the inverse of X ↦ R(w)(X − c) + c + τ.
  Rigid3 inv;
  ceres::AngleAxisToRotationMatrix(x.data(), ceres::ColumnMajorAdapter3x3(inv.rotation.data()));
  inv.translation = res.centre + Vec3d(x[3], x[4], x[5]) - inv.rotation * res.centre;
  res.correction = inv.inverse();
  return res;
}

}  // namespace mastsim::calib
