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

#include "camera/internal.hpp"
#include "camera/move.hpp"
#include "camera/random_model.hpp"
#include "calib/scoring.hpp"
#include "geometry/triangulate.hpp"
#include "tests/calib/calib_test_util.hpp"

namespace mastsim::calib {
namespace {

using camera::CameraModel;
using camera::ModelKind;

struct Data {
  std::vector<Vec3d> p;
  std::vector<Vec2d> q;
  std::vector<int> board;  // which board each point is on
};

using test_util::inside;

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

using test_util::Score;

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

// A stereo pair (0.3 m baseline) sees nine shared boards at 3-8 m; each board's three tapes are
// surveyed with 2 mm noise per axis, its dots are seen with 0.02 px noise. Fitted one camera at a
// time, each camera inherits the tape errors of its own estimates of the board poses, so the
// pair's relative pose is off by about a millimetre; fitted jointly, a shared board has one pose
// and the relative pose comes from the images.
struct StereoBoards {
  CameraModel left, right;
  std::vector<BoardPrior> boards;
  BoardFitCamera cam[2];
};

// The linear part's pose (ρ0 = 0 gauge): camera_from_world as (R, t).
std::pair<camera::Mat3d, Vec3d> pose_of_model(const CameraModel& m) {
  const auto c = std::get<camera::Cahvor<double>>(with_rho0(m, 0).params);
  const camera::PinholeKRt krt = camera::krt_from_cahv(camera::Cahv<double>{c.c, c.a, c.h, c.v});
  return {krt.r, krt.t};
}

// The pair's frame-aligned projection error: one rigid transform fitted to both cameras' grids
// (as if the whole rig were off by one frame error), then each camera's rms over its grid.
std::pair<double, double> aligned_rms(const CameraModel& fl, const CameraModel& fr, const CameraModel& tl,
                                      const CameraModel& tr) {
  const std::vector<Projector> fitted = {projector(fl), projector(fr)};
  const std::vector<std::vector<GridPoint>> grids = {truth_grid(tl), truth_grid(tr)};
  const Rigid3 t = align_frames(fitted, grids);
  return {score_projection(fitted[0], grids[0], t).rms_px, score_projection(fitted[1], grids[1], t).rms_px};
}

StereoBoards stereo_boards(uint64_t seed) {
  StereoBoards s;
  std::mt19937_64 rng(seed);
  camera::RandomModelSpec spec;
  spec.kind = ModelKind::cahvor;
  spec.skew = false;
  spec.width = 1024;
  spec.max_offset_m = 1.0;
  s.left = camera::random_model(rng, spec);
  // right: left moved 0.3 m along its own x axis and turned 2 mrad about its own y axis.
  const camera::Mat3d r_left = pose_of_model(s.left).first;
  const Vec3d c_left = std::get<camera::Cahvor<double>>(s.left.params).c;
  const camera::Mat3d turn = Eigen::AngleAxisd(2e-3, r_left.transpose() * Vec3d(0, 1, 0)).toRotationMatrix();
  s.right = camera::move_model(s.left, geometry::Rigid3(turn, c_left + r_left.transpose() * Vec3d(0.3, 0, 0) - turn * c_left));
  std::uniform_real_distribution<double> u01(0, 1);
  std::normal_distribution<double> survey(0, 0.002), pixel(0, 0.02);
  for (auto& c : s.cam) {
    c.width = s.left.width, c.height = s.left.height;
    c.options = options_for(ModelKind::cahvor);
  }
  for (int b = 0; b < 9; ++b) {
    const Vec2d centre((0.2 + 0.3 * (b % 3)) * (s.left.width - 1), (0.2 + 0.3 * (b / 3)) * (s.left.height - 1));
    const auto ray = camera::unproject(s.left, centre);
    if (!ray) continue;
    const double range = 3 + 5 * u01(rng);
    // Board frame: z toward the camera, tilted up to 30°; origin at the board's centre. Its size
    // is set so it covers about a quarter of the image's width at that range.
    const Vec3d axis = Vec3d(u01(rng) - 0.5, u01(rng) - 0.5, u01(rng) - 0.5).cross(ray->direction).normalized();
    const Vec3d z = Eigen::AngleAxisd(0.52 * u01(rng), axis) * (-ray->direction);
    const Vec3d x = z.cross(Vec3d(0, 0, 1)).normalized(), y = z.cross(x);
    geometry::Rigid3 pose;
    pose.rotation.col(0) = x, pose.rotation.col(1) = y, pose.rotation.col(2) = z;
    pose.translation = ray->origin + range * ray->direction;
    const auto hv = camera::internal_params(std::get<camera::Cahvor<double>>(s.left.params).a,
                                            std::get<camera::Cahvor<double>>(s.left.params).h,
                                            std::get<camera::Cahvor<double>>(s.left.params).v);
    const double pitch = 0.25 * s.left.width * range / hv.hs / 9;
    BoardPrior prior;
    prior.sigma_m = 0.002;
    for (const Vec3d& t : {Vec3d(-5.5, -5.5, 0), Vec3d(5.5, -5.5, 0), Vec3d(-5.5, 5.5, 0)}) {
      prior.tapes_in_board.push_back(pitch * t);
      prior.tapes_in_rover.push_back(pose * (pitch * t) + Vec3d(survey(rng), survey(rng), survey(rng)));
    }
    prior.rover_from_board = geometry::absolute_orientation(prior.tapes_in_board, prior.tapes_in_rover)->to_from_from;
    s.boards.push_back(prior);
    for (int i = 0; i < 10; ++i) {
      for (int j = 0; j < 10; ++j) {
        const Vec3d dot = pitch * Vec3d(i - 4.5, j - 4.5, 0);
        for (int c = 0; c < 2; ++c) {
          const auto q = camera::project(c ? s.right : s.left, pose * dot);
          if (!q || !inside(s.left, *q)) continue;
          s.cam[c].dots_in_board.push_back(dot);
          s.cam[c].board_of.push_back(static_cast<int>(s.boards.size()) - 1);
          s.cam[c].q.push_back(*q + Vec2d(pixel(rng), pixel(rng)));
        }
      }
    }
  }
  return s;
}

TEST(BoardFit, JointFitTiesAStereoPairByItsImages) {
  double sum_apart = 0, sum_joint = 0;
  for (const uint64_t seed : {11, 12, 13}) {
    const StereoBoards s = stereo_boards(seed);
    ASSERT_GE(s.boards.size(), 8u);
    std::string why;
    const auto left = fit_model_with_boards(s.cam[0].dots_in_board, s.cam[0].board_of, s.cam[0].q, s.boards, s.left.width,
                                            s.left.height, s.cam[0].options, &why);
    const auto right = fit_model_with_boards(s.cam[1].dots_in_board, s.cam[1].board_of, s.cam[1].q, s.boards, s.left.width,
                                             s.left.height, s.cam[1].options, &why);
    const auto joint = fit_models_with_boards({s.cam[0], s.cam[1]}, s.boards, &why);
    ASSERT_TRUE(left && right && joint) << why;
    ASSERT_EQ(joint->size(), 2u);
    const auto apart = aligned_rms(left->fit.model, right->fit.model, s.left, s.right);
    const auto together = aligned_rms((*joint)[0].fit.model, (*joint)[1].fit.model, s.left, s.right);
    std::printf("[stereo] seed %d frame-aligned rms left, right (px): apart %.3f %.3f, joint %.3f %.3f\n",
                static_cast<int>(seed), apart.first, apart.second, together.first, together.second);
    // Both cameras' board poses are one set.
    for (size_t b = 0; b < s.boards.size(); ++b) {
      EXPECT_LT(((*joint)[0].rover_from_board[b].translation - (*joint)[1].rover_from_board[b].translation).norm(), 1e-15);
    }
    // Jointly, the pair is one rigid body to within what 0.02 px on ~900 dots per camera leaves
    // (a few hundredths of a pixel over the 1-20 m grid); 0.08 px is twice the worst seen.
    EXPECT_LT(std::max(together.first, together.second), 0.08);
    sum_apart += apart.first + apart.second;
    sum_joint += together.first + together.second;
    // Each camera's own residuals stay at the pixel noise.
    for (const auto& r : *joint) EXPECT_LT(r.fit.residual_rms_px.norm(), 0.02 * std::sqrt(2.0) * 1.2);
    // The cross-covariances: one per camera, its own block the model's covariance, the pair's
    // blocks each other's transpose (one covariance computation).
    for (size_t c = 0; c < 2; ++c) {
      ASSERT_EQ((*joint)[c].cross_covariance.size(), 2u);
      EXPECT_EQ((*joint)[c].cross_covariance[c], (*joint)[c].fit.covariance);
    }
    EXPECT_EQ((*joint)[0].cross_covariance[1], (*joint)[1].cross_covariance[0].transpose());
    // The survey's error moves the pair as one body: their centres' errors are correlated almost
    // fully, axis by axis, which a prior on each camera alone would lose.
    for (int i = 0; i < 3; ++i) {
      const double corr = (*joint)[0].cross_covariance[1](i, i) /
                          std::sqrt((*joint)[0].fit.covariance(i, i) * (*joint)[1].fit.covariance(i, i));
      std::printf("    centre %c: left-right correlation %.4f\n", "xyz"[i], corr);
      EXPECT_GT(corr, 0.9) << i;
    }
  }
  // Fitted apart, each camera's pose carries its own share of the 2 mm survey error, which no one
  // frame transform removes: over the seeds, several times the joint error.
  EXPECT_LT(sum_joint, 0.5 * sum_apart);
}

}  // namespace
}  // namespace mastsim::calib
