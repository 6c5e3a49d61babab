// Analytic Jacobians of project() against central differences and against Ceres autodiff
// (which differentiates the same templated code with Jets).
#include <ceres/autodiff_cost_function.h>
#include <gtest/gtest.h>

#include "camera/camera_model.hpp"
#include "tests/camera/test_util.hpp"

namespace mastsim::camera {
namespace {

using testing::all_kinds;
using testing::image_samples;
using testing::kind_label;

template <class Model>
Model model_from(const double* p, const Model& like) {
  if constexpr (std::is_same_v<Model, Cahvore<double>>) {
    return Model::from_params(p, like.type, like.parameter);
  } else {
    return Model::from_params(p);
  }
}

// Residual = pixel; parameter blocks: model parameters (N) and point (3).
template <class Model>
struct ProjectFunctor {
  Model model;
  template <class T>
  bool operator()(const T* params, const T* point, T* q) const {
    using TModel = decltype(model.template cast<T>());
    TModel m;
    if constexpr (std::is_same_v<TModel, Cahvore<T>>) {
      m = TModel::from_params(params, model.type, model.parameter);
    } else {
      m = TModel::from_params(params);
    }
    const auto r = project(m, Vec3<T>(point[0], point[1], point[2]));
    if (!r) return false;
    q[0] = (*r)[0];
    q[1] = (*r)[1];
    return true;
  }
};

// Central-difference step for a value of size |x|: balances truncation (h²) against rounding
// (eps/h) for smooth functions of relative curvature ~1.
double step(double x) { return 1e-6 * std::max(1.0, std::abs(x)); }

template <class Model>
void check_model(const Model& model, const std::vector<Vec3d>& points, const std::string& label) {
  constexpr int N = Model::kNumParams;
  double params[N];
  model.to_params(params);
  ceres::AutoDiffCostFunction<ProjectFunctor<Model>, 2, N, 3> autodiff(new ProjectFunctor<Model>{model});
  for (const Vec3d& p : points) {
    Eigen::Matrix<double, 2, 3> dq_dp;
    Eigen::Matrix<double, 2, N> dq_dparams;
    const auto q = project(model, p, &dq_dp, &dq_dparams);
    ASSERT_TRUE(q) << label;
    // Same value with and without Jacobians.
    const auto q0 = project(model, p);
    ASSERT_TRUE(q0);
    EXPECT_EQ(*q, *q0);

    // Ceres autodiff: exact derivatives of the same code, so agreement is to rounding.
    double point[3] = {p.x(), p.y(), p.z()};
    const double* blocks[2] = {params, point};
    double residual[2];
    Eigen::Matrix<double, 2, N, Eigen::RowMajor> j_params;
    Eigen::Matrix<double, 2, 3, Eigen::RowMajor> j_point;
    double* jac[2] = {j_params.data(), j_point.data()};
    ASSERT_TRUE(autodiff.Evaluate(blocks, residual, jac)) << label;
    EXPECT_NEAR(residual[0], q->x(), 1e-9);
    EXPECT_NEAR(residual[1], q->y(), 1e-9);
    const double scale_p = dq_dp.norm(), scale_m = dq_dparams.norm();
    EXPECT_LT((j_point - dq_dp).norm(), 1e-9 * scale_p) << label << " d/dpoint vs autodiff";
    EXPECT_LT((j_params - dq_dparams).norm(), 1e-9 * scale_m) << label << " d/dparams vs autodiff";

    // Central differences: truncation and rounding leave about 1e-7 relative.
    Eigen::Matrix<double, 2, 3> fd_p;
    for (int k = 0; k < 3; ++k) {
      Vec3d a = p, b = p;
      const double h = step(p[k]);
      a[k] += h;
      b[k] -= h;
      const auto qa = project(model, a), qb = project(model, b);
      ASSERT_TRUE(qa && qb);
      fd_p.col(k) = (*qa - *qb) / (2 * h);
    }
    EXPECT_LT((fd_p - dq_dp).norm(), 1e-6 * scale_p) << label << " d/dpoint vs differences";
    Eigen::Matrix<double, 2, N> fd_m;
    for (int k = 0; k < N; ++k) {
      double pa[N], pb[N];
      std::copy(params, params + N, pa);
      std::copy(params, params + N, pb);
      const double h = step(params[k]);
      pa[k] += h;
      pb[k] -= h;
      const auto qa = project(model_from(pa, model), p), qb = project(model_from(pb, model), p);
      ASSERT_TRUE(qa && qb);
      fd_m.col(k) = (*qa - *qb) / (2 * h);
    }
    for (int k = 0; k < N; ++k) {
      EXPECT_LT((fd_m.col(k) - dq_dparams.col(k)).norm(), 1e-6 * scale_m + 1e-6 * dq_dparams.col(k).norm())
          << label << " d/dparam " << k << " vs differences";
    }
  }
}

TEST(Jacobians, MatchCentralDifferencesAndCeresAutodiff) {
  std::mt19937_64 rng(99);
  for (const auto& kc : all_kinds()) {
    for (int i = 0; i < 25; ++i) {
      const CameraModel m = random_model(rng, {kc.kind, kc.type});
      std::vector<Vec3d> points;
      std::uniform_real_distribution<double> range(0.5, 30);
      for (const Vec2d& q : image_samples(m, rng, 4, 6)) {
        const auto ray = unproject(m, q);
        ASSERT_TRUE(ray);
        points.push_back(ray->origin + range(rng) * ray->direction);
      }
      const std::string label = std::string(kind_label(kc.kind, kc.type)) + " model " + std::to_string(i);
      std::visit([&](const auto& model) { check_model(model, points, label); }, m.params);
    }
  }
}

}  // namespace
}  // namespace mastsim::camera
