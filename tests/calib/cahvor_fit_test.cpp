// Camera-model fitting on synthetic data without rendering: random realistic models, 3D points on
// 8 board-like planes at 2-10 m covering the image, scored by calibrated-vs-true projections over a
// dense grid of points at 1-20 m.
#include "calib/cahvor_fit.hpp"

#include <gtest/gtest.h>

#include <Eigen/Dense>

#include <cmath>
#include <limits>
#include <random>
#include <set>

#include "camera/random_model.hpp"

namespace mastsim::calib {
namespace {

using camera::CameraModel;
using camera::ModelKind;

struct Data {
  std::vector<Vec3d> p;
  std::vector<Vec2d> q;
  std::vector<int> board;  // which board each point is on
};

bool inside(const CameraModel& m, const Vec2d& q) {
  return q[0] >= -0.5 && q[0] <= m.width - 0.5 && q[1] >= -0.5 && q[1] <= m.height - 0.5;
}

// Eight boards: each a plane through the point seen at a board-centre pixel at a random range of
// 2-10 m, tilted up to 35° from facing the camera; its points are where the rays of a 10x10 pixel
// grid (14x14, like a dot board) around that centre meet the plane. q is the true projection of each point.
Data make_boards(const CameraModel& m, std::mt19937_64& rng, int grid = 14) {
  std::uniform_real_distribution<double> u01(0, 1);
  const double centres[8][2] = {{0.22, 0.22}, {0.5, 0.2}, {0.78, 0.22}, {0.2, 0.5},
                                {0.8, 0.5},   {0.22, 0.78}, {0.5, 0.8}, {0.78, 0.78}};
  Data d;
  int board = -1;
  for (const auto& cn : centres) {
    ++board;
    const Vec2d c(cn[0] * (m.width - 1), cn[1] * (m.height - 1));
    const auto ray = camera::unproject(m, c);
    if (!ray) continue;
    const double range = 2 + 8 * u01(rng);
    const Vec3d x0 = ray->origin + range * ray->direction;
    Vec3d axis = Vec3d(u01(rng) - 0.5, u01(rng) - 0.5, u01(rng) - 0.5).cross(ray->direction);
    const Vec3d n = Eigen::AngleAxisd(35.0 * camera::kPi / 180 * u01(rng), axis.normalized()) *
                    (-ray->direction);
    for (int j = 0; j < grid; ++j) {
      for (int i = 0; i < grid; ++i) {
        const Vec2d px = c + Vec2d((i / (grid - 1.0) - 0.5) * 0.5 * m.width,
                                   (j / (grid - 1.0) - 0.5) * 0.5 * m.height);
        const auto r = camera::unproject(m, px);
        if (!r) continue;
        const double den = n.dot(r->direction);
        if (std::abs(den) < 1e-6) continue;
        const double t = n.dot(x0 - r->origin) / den;
        if (!(t > 0.5)) continue;
        const Vec3d p = r->origin + t * r->direction;
        const auto q = camera::project(m, p);
        if (!q || !inside(m, *q)) continue;
        d.p.push_back(p);
        d.q.push_back(*q);
        d.board.push_back(board);
      }
    }
  }
  return d;
}

Data first_board(const Data& d) {
  Data out;
  for (size_t i = 0; i < d.p.size(); ++i) {
    if (d.board[i] != d.board[0]) continue;
    out.p.push_back(d.p[i]);
    out.q.push_back(d.q[i]);
    out.board.push_back(d.board[i]);
  }
  return out;
}

// Points seen at a 32x24 pixel grid covering the whole image, at 1, 2, 4, 7, 10, 15 and 20 m
// (those at min_range or more).
std::vector<Vec3d> dense_grid(const CameraModel& m, double min_range = 1.0) {
  std::vector<Vec3d> out;
  for (int j = 0; j < 24; ++j) {
    for (int i = 0; i < 32; ++i) {
      const Vec2d px(-0.5 + m.width * i / 31.0, -0.5 + m.height * j / 23.0);
      const auto r = camera::unproject(m, px);
      if (!r) continue;
      for (const double range : {1.0, 2.0, 4.0, 7.0, 10.0, 15.0, 20.0}) {
        if (range >= min_range) out.push_back(r->origin + range * r->direction);
      }
    }
  }
  return out;
}

struct Score {
  double rms = 0, max = 0;
};

Score projection_error(const CameraModel& fit, const CameraModel& truth,
                       const std::vector<Vec3d>& pts) {
  Score s;
  double sum = 0;
  int count = 0;
  for (const auto& p : pts) {
    const auto qt = camera::project(truth, p);
    if (!qt) continue;
    const auto qf = camera::project(fit, p);
    if (!qf) return {std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity()};
    const double e = (*qf - *qt).norm();
    sum += e * e;
    s.max = std::max(s.max, e);
    ++count;
  }
  s.rms = std::sqrt(sum / std::max(1, count));
  return s;
}

CameraModel truth_model(ModelKind kind, uint64_t seed) {
  std::mt19937_64 rng(seed);
  camera::RandomModelSpec spec;
  spec.kind = kind;
  spec.skew = false;
  spec.cahvore_type = 2;
  spec.pupil = false;
  return camera::random_model(rng, spec);
}

FitOptions options_for(ModelKind kind) {
  FitOptions o;
  o.kind = kind;
  o.cahvore_type = 2;
  return o;
}

void add_noise(Data& d, std::mt19937_64& rng, double sigma) {
  std::normal_distribution<double> n(0, sigma);
  for (auto& q : d.q) q += Vec2d(n(rng), n(rng));
}

struct KindName {
  ModelKind kind;
  const char* name;
};
const KindName kKinds[] = {{ModelKind::cahvor, "CAHVOR"}, {ModelKind::cahvore, "CAHVORE2"}};

TEST(LinearCahv, ExactOnCahvData) {
  for (uint64_t seed = 1; seed <= 5; ++seed) {
    const CameraModel m = truth_model(ModelKind::cahv, seed);
    std::mt19937_64 rng(seed + 100);
    const Data d = make_boards(m, rng);
    const auto lin = linear_cahv(d.p, d.q);
    ASSERT_TRUE(lin) << seed;
    EXPECT_LT((lin->c - m.c()).norm(), 1e-8) << seed;
    EXPECT_LT((lin->a - m.a()).norm(), 1e-10) << seed;
    EXPECT_LT((lin->h - m.h()).norm() / m.h().norm(), 1e-10) << seed;
    EXPECT_LT((lin->v - m.v()).norm() / m.v().norm(), 1e-10) << seed;
  }
}

TEST(CahvorFit, Rho0GaugeIsExact) {
  for (const auto& k : kKinds) {
    const CameraModel m = truth_model(k.kind, 41);
    const CameraModel g = with_rho0(m, 0.0), g2 = with_rho0(m, 0.01);
    const std::vector<Vec3d> pts = dense_grid(m);
    EXPECT_LT(projection_error(g, m, pts).max, 1e-9) << k.name;
    EXPECT_LT(projection_error(g2, m, pts).max, 1e-9) << k.name;
    EXPECT_NEAR(g.a().norm(), 1.0, 1e-15);
    EXPECT_GT((g.h() - m.h()).norm(), 1e-6);  // a genuinely different parameter vector
  }
}

TEST(LinearCahv, RejectsDegenerateInput) {
  const CameraModel m = truth_model(ModelKind::cahv, 3);
  std::mt19937_64 rng(7);
  const Data d = make_boards(m, rng);
  // Five points.
  EXPECT_FALSE(linear_cahv({d.p.begin(), d.p.begin() + 5}, {d.q.begin(), d.q.begin() + 5}));
  // One board: coplanar.
  const Data one = first_board(d);
  ASSERT_GT(one.p.size(), 30u);
  EXPECT_FALSE(linear_cahv(one.p, one.q));
  // Collinear.
  std::vector<Vec3d> line;
  std::vector<Vec2d> lq;
  for (int i = 0; i < 20; ++i) {
    line.push_back(m.c() + (2.0 + i) * m.a());
    lq.push_back(Vec2d(i, 2 * i));
  }
  EXPECT_FALSE(linear_cahv(line, lq));
  // NaN.
  auto bad = d.q;
  bad[3][0] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(linear_cahv(d.p, bad));
  // Size mismatch.
  EXPECT_FALSE(linear_cahv(d.p, {d.q.begin(), d.q.end() - 1}));
}

TEST(CahvorFit, NoiseFreeRecoversModel) {
  for (const auto& k : kKinds) {
    for (uint64_t seed = 1; seed <= 4; ++seed) {
      const CameraModel m = truth_model(k.kind, seed);
      std::mt19937_64 rng(seed + 200);
      const Data d = make_boards(m, rng);
      ASSERT_GT(d.p.size(), 500u);
      std::string why;
      const auto fit = fit_model(d.p, d.q, m.width, m.height, options_for(k.kind), &why);
      ASSERT_TRUE(fit) << k.name << " " << seed << ": " << why;
      const Score s = projection_error(fit->model, m, dense_grid(m));
      std::printf("[noise-free %s seed %d] w %d residual rms %.2e %.2e, grid rms %.2e max %.2e px, %d it\n",
                  k.name, static_cast<int>(seed), m.width, fit->residual_rms_px[0],
                  fit->residual_rms_px[1], s.rms, s.max, fit->iterations);
      // Exact data: the solver's tolerances (1e-16 relative cost, 1e-15 relative step) leave the
      // fit at rounding level; 1e-6 px over 1-20 m allows for the conditioning of far extrapolation.
      EXPECT_LT(s.max, 1e-6) << k.name << " " << seed;
      EXPECT_LT(fit->residual_rms_px.maxCoeff(), 1e-8) << k.name << " " << seed;
      EXPECT_TRUE(fit->outliers.empty());
      EXPECT_EQ(fit->model.kind(), k.kind);
      const int np = fit->model.num_params();
      ASSERT_GE(np, 18);
      std::vector<double> a(21), b(21);  // room for any kind
      std::visit([&](const auto& x) { x.to_params(a.data()); }, fit->model.params);
      // The fit holds ρ0 = 0: compare with the truth's equivalent model in that gauge.
      const CameraModel m0 = with_rho0(m, 0.0);
      std::visit([&](const auto& x) { x.to_params(b.data()); }, m0.params);
      for (int i = 0; i < 3; ++i) {
        EXPECT_NEAR(a[i], b[i], 1e-6) << "C " << k.name << " " << seed;
        EXPECT_NEAR(a[3 + i], b[3 + i], 1e-8) << "A " << k.name << " " << seed;
        EXPECT_NEAR(a[6 + i], b[6 + i], 1e-5 * m.h().norm()) << "H " << k.name << " " << seed;
        EXPECT_NEAR(a[9 + i], b[9 + i], 1e-5 * m.v().norm()) << "V " << k.name << " " << seed;
        EXPECT_NEAR(a[12 + i], b[12 + i], 1e-6) << "O " << k.name << " " << seed;
        EXPECT_NEAR(a[15 + i], b[15 + i], 1e-6 * (1 + std::abs(b[15 + i]))) << "R " << k.name;
      }
    }
  }
}

TEST(CahvorFit, GaussianNoise) {
  for (const auto& k : kKinds) {
    for (uint64_t seed = 11; seed <= 13; ++seed) {
      const CameraModel m = truth_model(k.kind, seed);
      std::mt19937_64 rng(seed + 300);
      Data d = make_boards(m, rng);
      add_noise(d, rng, 0.3);
      std::string why;
      const auto fit = fit_model(d.p, d.q, m.width, m.height, options_for(k.kind), &why);
      ASSERT_TRUE(fit) << k.name << " " << seed << ": " << why;
      const Score s = projection_error(fit->model, m, dense_grid(m));
      const Score s2 = projection_error(fit->model, m, dense_grid(m, 2.0));
      std::printf("[0.3 px %s seed %d] residual rms %.3f %.3f, grid 1-20 m rms %.4f max %.4f px, "
                  "2-20 m rms %.4f max %.4f px\n",
                  k.name, static_cast<int>(seed), fit->residual_rms_px[0], fit->residual_rms_px[1],
                  s.rms, s.max, s2.rms, s2.max);
      EXPECT_NEAR(fit->residual_rms_px[0], 0.3, 0.06) << k.name << " " << seed;
      EXPECT_NEAR(fit->residual_rms_px[1], 0.3, 0.06) << k.name << " " << seed;
      // Inside and beyond the calibrated volume (boards at 2-10 m) the fit is within 0.1 px rms.
      // At 1 m (an extrapolation) the uncertainty of C along A (narrow cameras, f up to 4000 px)
      // and of the CAHVORE pupil terms E shows: up to 0.3 px rms there, so 0.15 px over 1-20 m.
      EXPECT_LT(s2.rms, 0.1) << k.name << " " << seed;
      EXPECT_LT(s.rms, 0.15) << k.name << " " << seed;
      EXPECT_TRUE(fit->outliers.empty());
    }
  }
}

TEST(CahvorFit, GrossOutliers) {
  for (const auto& k : kKinds) {
    for (uint64_t seed = 21; seed <= 23; ++seed) {
      const CameraModel m = truth_model(k.kind, seed);
      std::mt19937_64 rng(seed + 400);
      Data d = make_boards(m, rng);
      add_noise(d, rng, 0.3);
      std::set<int> bad;
      std::uniform_real_distribution<double> u01(0, 1);
      const int n = static_cast<int>(d.p.size());
      while (static_cast<int>(bad.size()) < n / 20) {
        const int i = static_cast<int>(u01(rng) * n) % n;
        if (!bad.insert(i).second) continue;
        const double ang = 2 * camera::kPi * u01(rng), mag = 10 + 40 * u01(rng);
        d.q[static_cast<size_t>(i)] += mag * Vec2d(std::cos(ang), std::sin(ang));
      }
      std::string why;
      const auto fit = fit_model(d.p, d.q, m.width, m.height, options_for(k.kind), &why);
      ASSERT_TRUE(fit) << k.name << " " << seed << ": " << why;
      const Score s = projection_error(fit->model, m, dense_grid(m));
      const std::set<int> flagged(fit->outliers.begin(), fit->outliers.end());
      std::printf("[outliers %s seed %d] %zu of %d flagged %zu, residual rms %.3f %.3f, grid rms %.4f px\n",
                  k.name, static_cast<int>(seed), bad.size(), n, flagged.size(),
                  fit->residual_rms_px[0], fit->residual_rms_px[1], s.rms);
      EXPECT_LT(s.rms, 0.15) << k.name << " " << seed;
      EXPECT_EQ(flagged, bad) << k.name << " " << seed;
    }
  }
}

TEST(CahvorFit, DegenerateInputReturnsNone) {
  const CameraModel m = truth_model(ModelKind::cahvor, 5);
  std::mt19937_64 rng(9);
  const Data d = make_boards(m, rng);
  std::string why;
  const FitOptions o = options_for(ModelKind::cahvor);
  EXPECT_FALSE(fit_model({d.p.begin(), d.p.begin() + 5}, {d.q.begin(), d.q.begin() + 5}, m.width,
                         m.height, o, &why));
  EXPECT_FALSE(why.empty());
  std::vector<Vec3d> line;
  std::vector<Vec2d> lq;
  for (int i = 0; i < 30; ++i) {
    line.push_back(m.c() + (2.0 + i) * m.a());
    lq.push_back(*camera::project(m, line.back()));
  }
  why.clear();
  EXPECT_FALSE(fit_model(line, lq, m.width, m.height, o, &why));
  EXPECT_FALSE(why.empty());
  auto bad = d.p;
  bad[10][2] = std::numeric_limits<double>::quiet_NaN();
  why.clear();
  EXPECT_FALSE(fit_model(bad, d.q, m.width, m.height, o, &why));
  EXPECT_FALSE(why.empty());
  // One board only: coplanar.
  why.clear();
  const Data one = first_board(d);
  EXPECT_FALSE(fit_model(one.p, one.q, m.width, m.height, o, &why));
  EXPECT_FALSE(why.empty());
}

TEST(CahvorFit, CovarianceMatchesScatter) {
  const CameraModel m = truth_model(ModelKind::cahvor, 31);
  std::mt19937_64 rng(531);
  const Data clean = make_boards(m, rng);
  const int trials = 20;
  std::vector<Eigen::VectorXd> est;
  Eigen::MatrixXd cov;
  for (int t = 0; t < trials; ++t) {
    Data d = clean;
    add_noise(d, rng, 0.3);
    const auto fit = fit_model(d.p, d.q, m.width, m.height, options_for(ModelKind::cahvor));
    ASSERT_TRUE(fit);
    Eigen::VectorXd x21(21);  // room for any kind
    std::visit([&](const auto& mm) { mm.to_params(x21.data()); }, fit->model.params);
    const Eigen::VectorXd x = x21.head(18);
    est.push_back(x);
    if (t == 0) {
      cov = fit->covariance;
      ASSERT_EQ(cov.rows(), 18);
      EXPECT_LT((cov - cov.transpose()).norm(), 1e-12 * cov.norm());
      const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(0.5 * (cov + cov.transpose()));
      EXPECT_GT(eig.eigenvalues().minCoeff(), -1e-9 * eig.eigenvalues().maxCoeff());
    }
  }
  Eigen::VectorXd mean = Eigen::VectorXd::Zero(18);
  for (const auto& x : est) mean += x;
  mean /= trials;
  Eigen::VectorXd var = Eigen::VectorXd::Zero(18);
  for (const auto& x : est) var += (x - mean).cwiseProduct(x - mean);
  var /= trials - 1;
  // C, H and V: the predicted standard deviation within a factor of 2 of the scatter (20 trials
  // estimate a standard deviation to about ±16%).
  for (const int i : {0, 1, 2, 6, 7, 8, 9, 10, 11}) {
    const double predicted = std::sqrt(cov(i, i)), observed = std::sqrt(var[i]);
    std::printf("[covariance] param %2d predicted sd %.3e observed %.3e\n", i, predicted, observed);
    EXPECT_GT(predicted, 0.5 * observed) << i;
    EXPECT_LT(predicted, 2.0 * observed) << i;
  }
}

}  // namespace
}  // namespace mastsim::calib
