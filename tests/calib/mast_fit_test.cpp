// Mast calibration (calib/mast_fit.hpp) on synthetic data without rendering: the default rig with
// a tilted "true" mast, K_o = the true rover-frame models at the calibration joints (or models
// fitted from noisy camera-calibration boards), and 10x10-dot boards at 1.5-10 m seen at many pan
// and tilt angles, projected through the true models. Scored against the true mast and against
// the true rover-frame projections at joints outside the calibration range.
#include "calib/mast_fit.hpp"

#include <gtest/gtest.h>

#include <Eigen/Dense>

#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <set>

#include "calib/cahvor_fit.hpp"
#include "camera/move.hpp"
#include "geometry/triangulate.hpp"
#include "core/random.hpp"
#include "tests/calib/calib_test_util.hpp"

namespace mastsim::calib {
namespace {

using camera::CameraModel;
using geometry::Mat3d;
using rover::MastParams;

// A mast tilted like the paper's Rocky8 (Table IV: 8.8 and 18.1 mrad) but not equal to the
// Table IV values the fit starts from: 1-2 cm and 3-6 mrad away from them.
MastParams true_mast() {
  MastParams m;
  m.translation = Vec3d(0.3443 + 0.021, -0.0043 - 0.013, -1.4572 + 0.017);
  m.rotation = Vec3d(-0.0088 - 0.006, -0.0181 + 0.004, 0.0027 + 0.003);
  return m;
}

using test_util::inside;

// Unit direction of masthead +x at (pan, tilt) for an upright mast: Rz(pan) Ry(tilt) x.
Vec3d look(double pan, double tilt) {
  return {std::cos(tilt) * std::cos(pan), std::cos(tilt) * std::sin(pan), -std::sin(tilt)};
}

// The pose (rover_from_board) of a board centred at `centre` facing `eye`, then turned by `yaw`
// about the vertical and `pitch` about its horizontal axis; its dots are 10x10, `spacing` apart.
geometry::Rigid3 board_pose(const Vec3d& centre, const Vec3d& eye, double yaw, double pitch) {
  const Vec3d n0 = (eye - centre).normalized();
  const Vec3d u0 = Vec3d::UnitZ().cross(n0).normalized();
  const Mat3d turn = Eigen::AngleAxisd(yaw, Vec3d::UnitZ()).toRotationMatrix() *
                     Eigen::AngleAxisd(pitch, u0).toRotationMatrix();
  geometry::Rigid3 t;
  t.rotation.col(0) = turn * u0;
  t.rotation.col(2) = turn * n0;
  t.rotation.col(1) = t.rotation.col(2).cross(t.rotation.col(0));
  t.translation = centre;
  return t;
}

Vec3d dot_in_board(int k, double spacing) { return spacing * Vec3d(k % 10 - 4.5, k / 10 - 4.5, 0); }

// The board's dots in the rover frame (board_pose · dot_in_board).
std::vector<Vec3d> board_dots(const Vec3d& centre, const Vec3d& eye, double spacing, double yaw,
                              double pitch) {
  const Vec3d n0 = (eye - centre).normalized();
  const Vec3d u0 = Vec3d::UnitZ().cross(n0).normalized();
  const Mat3d turn = Eigen::AngleAxisd(yaw, Vec3d::UnitZ()).toRotationMatrix() *
                     Eigen::AngleAxisd(pitch, u0).toRotationMatrix();
  const Vec3d n = turn * n0, u = turn * u0, v = n.cross(u);
  std::vector<Vec3d> out;
  for (int j = 0; j < 10; ++j) {
    for (int i = 0; i < 10; ++i) out.push_back(centre + spacing * ((i - 4.5) * u + (j - 4.5) * v));
  }
  return out;
}

struct Scenario {
  rover::Rig truth;
  std::vector<MastCamera> cameras;
  std::vector<MastObservation> obs;  // board and p_in_board set too (fit_mast without boards ignores them)
  std::vector<geometry::Rigid3> boards;  // true poses
};

struct ScenarioSpec {
  std::vector<std::string> names{"pancam_left", "navcam_left"};
  MastParams mast = true_mast();
  int shots_per_board = 3;  // joint states per board and camera (the board at different image places)
  bool navcam_cahvore = false;
};

// Calibration joints as in the paper's Table II: Pancam at tilt -0.1 (~ -5°), Navcam at -0.17.
double cal_tilt_of(const std::string& name) { return name.rfind("pancam", 0) == 0 ? -0.10 : -0.17; }

Scenario make_scenario(const ScenarioSpec& spec) {
  Scenario s;
  s.truth = rover::default_rig();
  s.truth.mast = spec.mast;
  if (spec.navcam_cahvore) {
    for (rover::CameraSpec cs : rover::default_camera_specs()) {
      if (cs.name != "navcam_left") continue;
      cs.kind = camera::ModelKind::cahvore;
      cs.cahvore_type = 1;  // perspective with entrance-pupil terms: non-central
      for (rover::RigCamera& c : s.truth.cameras) {
        if (c.name == cs.name) c.model = rover::make_camera_model(cs);
      }
    }
  }
  for (const std::string& name : spec.names) {
    const rover::RigCamera& cam = s.truth.camera(name);
    MastCamera mc{name, {}, 0.0, cal_tilt_of(name)};
    mc.model_in_rover = s.truth.model_in_rover(cam, mc.cal_pan, mc.cal_tilt);
    s.cameras.push_back(mc);
  }
  // Eight board positions (paper Fig. 4): three far ones for Pancam at 5.5-9.5 m and five near
  // ones for Navcam at 1.6-4.8 m, over pan -1..1 and tilt -0.1..-0.5 from the mast head.
  struct Pose {
    double pan, tilt, range, spacing, yaw, pitch;
  };
  const Pose poses[8] = {{-0.80, -0.12, 9.5, 0.10, 0.3, -0.2},  {0.05, -0.10, 7.0, 0.10, -0.2, 0.3},
                         {0.85, -0.15, 5.5, 0.10, 0.1, 0.25},   {-1.00, -0.45, 2.0, 0.05, -0.3, 0.1},
                         {-0.45, -0.30, 3.5, 0.05, 0.25, -0.3}, {0.00, -0.50, 1.6, 0.05, 0.1, 0.2},
                         {0.50, -0.25, 4.8, 0.05, -0.15, -0.1}, {0.95, -0.38, 2.6, 0.05, 0.2, 0.3}};
  const Vec3d head = spec.mast.translation;
  for (const Pose& b : poses) {
    const Vec3d centre = head + b.range * look(b.pan, b.tilt);
    const std::vector<Vec3d> dots = board_dots(centre, head, b.spacing, b.yaw, b.pitch);
    s.boards.push_back(board_pose(centre, head, b.yaw, b.pitch));
    for (size_t k = 0; k < s.cameras.size(); ++k) {
      const rover::RigCamera& cam = s.truth.camera(s.cameras[k].name);
      const CameraModel& m = cam.model;
      const double f = m.a().cross(m.h()).norm();
      const double hx = 0.3 * m.width / (2 * f), hy = 0.25 * m.height / (2 * f);  // angle offsets
      const double offsets[3][2] = {{0, 0}, {hx, hy}, {-hx, -hy}};
      for (int shot = 0; shot < spec.shots_per_board; ++shot) {
        const double pan = b.pan + offsets[shot][0], tilt = b.tilt + offsets[shot][1];
        const CameraModel at = s.truth.model_in_rover(cam, pan, tilt);
        for (size_t d = 0; d < dots.size(); ++d) {
          const std::optional<Vec2d> q = camera::project(at, dots[d]);
          if (!q || !inside(at, *q)) continue;
          s.obs.push_back({static_cast<int>(k), pan, tilt, dots[d], *q, 1.0, static_cast<int>(s.boards.size()) - 1,
                           dot_in_board(static_cast<int>(d), b.spacing)});
        }
      }
    }
  }
  return s;
}

void add_noise(std::vector<MastObservation>& obs, double sigma, uint64_t seed) {
  for (size_t i = 0; i < obs.size(); ++i) {
    const CounterRng rng(stream_key(seed, i, "mast-fit-test:pixel-noise"));
    obs[i].q += sigma * Vec2d(rng.normal(0), rng.normal(1));
  }
}

Eigen::Matrix<double, 6, 1> psi_error(const MastParams& fit, const MastParams& truth) {
  Eigen::Matrix<double, 6, 1> e;
  e << fit.translation - truth.translation, fit.rotation - truth.rotation;
  return e;
}

// eᵀ Σ⁻¹ e over the free parameters (the normalised error; χ² with `params` degrees of freedom),
// Σ = r.covariance, or r.covariance_total with `total`.
double chi2(const MastFitResult& r, const MastParams& truth, int params, bool total = false) {
  const Eigen::Matrix<double, 6, 6>& cov = total ? r.covariance_total : r.covariance;
  const Eigen::Matrix<double, 6, 1> e = psi_error(r.mast, truth);
  const std::vector<int> idx = params == 4 ? std::vector<int>{0, 1, 2, 5} : std::vector<int>{0, 1, 2, 3, 4, 5};
  const int n = static_cast<int>(idx.size());
  Eigen::MatrixXd c(n, n);
  Eigen::VectorXd x(n);
  for (int i = 0; i < n; ++i) {
    x[i] = e[idx[static_cast<size_t>(i)]];
    for (int j = 0; j < n; ++j) c(i, j) = cov(idx[static_cast<size_t>(i)], idx[static_cast<size_t>(j)]);
  }
  return x.dot(c.ldlt().solve(x));
}

using test_util::Score;

// Rover-frame projections of the fitted rig (fitted_rig + Rig::model_in_rover) against the true
// ones at joints outside the calibration range, for points at 1-20 m over the whole image.
Score prediction_error(const Scenario& s, const MastFitResult& r) {
  const rover::Rig fitted = fitted_rig(s.cameras, r);
  const double joints[3][2] = {{-1.5, -0.6}, {1.3, 0.2}, {0.4, -0.9}};
  Score sc;
  double sum = 0;
  int count = 0;
  for (const MastCamera& c : s.cameras) {
    for (const auto& j : joints) {
      const CameraModel truth = s.truth.model_in_rover(s.truth.camera(c.name), j[0], j[1]);
      const CameraModel fit = fitted.model_in_rover(fitted.camera(c.name), j[0], j[1]);
      for (int y = 0; y < 12; ++y) {
        for (int x = 0; x < 16; ++x) {
          const Vec2d px(-0.5 + truth.width * x / 15.0, -0.5 + truth.height * y / 11.0);
          const std::optional<camera::Ray> ray = camera::unproject(truth, px);
          if (!ray) continue;
          for (const double range : {1.0, 3.0, 10.0, 20.0}) {
            const Vec3d p = ray->origin + range * ray->direction;
            const auto qt = camera::project(truth, p);
            const auto qf = camera::project(fit, p);
            if (!qt) continue;
            if (!qf) return {std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity()};
            const double e = (*qf - *qt).norm();
            sum += e * e;
            sc.max = std::max(sc.max, e);
            ++count;
          }
        }
      }
    }
  }
  sc.rms = std::sqrt(sum / std::max(1, count));
  return sc;
}

// The fitted masthead models against the true ones, for points in the masthead frame at 1-20 m.
double masthead_model_error(const Scenario& s, const MastFitResult& r) {
  double worst = 0;
  for (size_t k = 0; k < s.cameras.size(); ++k) {
    const CameraModel& truth = s.truth.camera(s.cameras[k].name).model;
    for (int y = 0; y < 12; ++y) {
      for (int x = 0; x < 16; ++x) {
        const Vec2d px(-0.5 + truth.width * x / 15.0, -0.5 + truth.height * y / 11.0);
        const std::optional<camera::Ray> ray = camera::unproject(truth, px);
        if (!ray) continue;
        for (const double range : {1.0, 3.0, 10.0, 20.0}) {
          const Vec3d p = ray->origin + range * ray->direction;
          const auto qt = camera::project(truth, p);
          const auto qf = camera::project(r.model_in_masthead[k], p);
          if (!qt) continue;
          if (!qf) return std::numeric_limits<double>::infinity();
          worst = std::max(worst, (*qf - *qt).norm());
        }
      }
    }
  }
  return worst;
}

void print_fit(const char* label, const MastFitResult& r, const MastParams& truth) {
  const Eigen::Matrix<double, 6, 1> e = psi_error(r.mast, truth);
  std::printf("[%s] start %s, %d it, |dt| %.2e m, |dθ| %.2e rad, σ(t) %.1e %.1e %.1e m, "
              "σ(θ) %.1e %.1e %.1e rad\n",
              label, r.start.c_str(), r.iterations, e.head<3>().cwiseAbs().maxCoeff(),
              e.tail<3>().cwiseAbs().maxCoeff(), std::sqrt(r.covariance(0, 0)),
              std::sqrt(r.covariance(1, 1)), std::sqrt(r.covariance(2, 2)),
              std::sqrt(r.covariance(3, 3)), std::sqrt(r.covariance(4, 4)),
              std::sqrt(r.covariance(5, 5)));
  for (size_t k = 0; k < r.residual_rms_px.size(); ++k) {
    std::printf("    camera %zu: %d inliers, rms x %.4g y %.4g px, max %.4g px\n", k,
                r.num_inliers[k], r.residual_rms_px[k][0], r.residual_rms_px[k][1],
                r.residual_max_px[k]);
  }
}

// Exact data: the solver's tolerances (1e-16 relative cost change, 1e-15 relative step) leave ψ
// at rounding level (~1e-12); 1e-6 m / 1e-6 rad and 1e-6 px leave room for conditioning.
constexpr double kExactPsi = 1e-6;
constexpr double kExactPx = 1e-6;

TEST(MastFit, NoiseFreeRecoversMast) {
  const Scenario s = make_scenario({});
  ASSERT_GT(s.obs.size(), 3000u);
  std::string why;
  const auto r = fit_mast(s.cameras, s.obs, {}, &why);
  ASSERT_TRUE(r) << why;
  print_fit("noise-free", *r, s.truth.mast);
  const Eigen::Matrix<double, 6, 1> e = psi_error(r->mast, s.truth.mast);
  EXPECT_LT(e.head<3>().cwiseAbs().maxCoeff(), kExactPsi);
  EXPECT_LT(e.tail<3>().cwiseAbs().maxCoeff(), kExactPsi);
  for (size_t k = 0; k < s.cameras.size(); ++k) {
    EXPECT_LT(r->residual_rms_px[k].maxCoeff(), kExactPx) << k;
    EXPECT_LT(r->residual_max_px[k], kExactPx) << k;
    EXPECT_GT(r->num_inliers[k], 1000) << k;
  }
  EXPECT_TRUE(r->outliers.empty());
  EXPECT_TRUE(r->converged);
  EXPECT_EQ(r->mast.pan_offset, 0.0);
  EXPECT_EQ(r->mast.tilt_offset, 0.0);
  const double mh = masthead_model_error(s, *r);
  const Score pred = prediction_error(s, *r);
  std::printf("    masthead models max %.2e px; rover-frame prediction at new joints max %.2e px\n",
              mh, pred.max);
  EXPECT_LT(mh, kExactPx);
  EXPECT_LT(pred.max, kExactPx);
  EXPECT_TRUE(r->covariance.allFinite());
}

TEST(MastFit, ConvergesFromPerturbedStart) {
  const Scenario s = make_scenario({});
  MastFitOptions o;
  o.closed_form_start = false;  // only the given start
  o.start = s.truth.mast;
  o.start.translation += Vec3d(0.05, -0.05, 0.05);
  o.start.rotation += Vec3d(0.03, -0.03, 0.03);
  std::string why;
  const auto r = fit_mast(s.cameras, s.obs, o, &why);
  ASSERT_TRUE(r) << why;
  print_fit("perturbed start", *r, s.truth.mast);
  EXPECT_EQ(r->start, "given");
  const Eigen::Matrix<double, 6, 1> e = psi_error(r->mast, s.truth.mast);
  EXPECT_LT(e.head<3>().cwiseAbs().maxCoeff(), kExactPsi);
  EXPECT_LT(e.tail<3>().cwiseAbs().maxCoeff(), kExactPsi);
  EXPECT_TRUE(r->outliers.empty());
  for (size_t k = 0; k < s.cameras.size(); ++k) EXPECT_LT(r->residual_rms_px[k].maxCoeff(), kExactPx);
}

TEST(MastFit, ClosedFormStartNeedsNoGuess) {
  Scenario s = make_scenario({});
  std::string why;
  const auto cf = mast_closed_form(s.cameras, s.obs, {}, 6, &why);
  ASSERT_TRUE(cf) << why;
  const Eigen::Matrix<double, 6, 1> e = psi_error(*cf, s.truth.mast);
  std::printf("[closed form, noise-free] |dt| %.2e m, |dθ| %.2e rad\n",
              e.head<3>().cwiseAbs().maxCoeff(), e.tail<3>().cwiseAbs().maxCoeff());
  // Exact central models and exact points: PnP and hand-eye are exact up to SQPnP's and the
  // LM refinement's convergence, far below 1e-6.
  EXPECT_LT(e.head<3>().cwiseAbs().maxCoeff(), kExactPsi);
  EXPECT_LT(e.tail<3>().cwiseAbs().maxCoeff(), kExactPsi);

  // A start 1.5 m and all angles off (a zero MastParams): the fit starts from the closed form.
  MastFitOptions o;
  o.start.translation.setZero();
  o.start.rotation.setZero();
  add_noise(s.obs, 0.3, 5);
  const auto cfn = mast_closed_form(s.cameras, s.obs, {}, 6, &why);
  ASSERT_TRUE(cfn) << why;
  const Eigen::Matrix<double, 6, 1> en = psi_error(*cfn, s.truth.mast);
  std::printf("[closed form, 0.3 px] |dt| %.2e m, |dθ| %.2e rad\n",
              en.head<3>().cwiseAbs().maxCoeff(), en.tail<3>().cwiseAbs().maxCoeff());
  // With noise it only has to land well inside the convergence basin shown above (5 cm, 30 mrad).
  EXPECT_LT(en.head<3>().cwiseAbs().maxCoeff(), 0.01);
  EXPECT_LT(en.tail<3>().cwiseAbs().maxCoeff(), 0.003);
  const auto r = fit_mast(s.cameras, s.obs, o, &why);
  ASSERT_TRUE(r) << why;
  print_fit("zero start, 0.3 px", *r, s.truth.mast);
  EXPECT_EQ(r->start, "closed-form");
  // χ²(6) 99.99% quantile: 27.86.
  EXPECT_LT(chi2(*r, s.truth.mast, 6), 27.86);
}

TEST(MastFit, CovarianceMatchesScatter) {
  // Exact K_o and 0.3 px Gaussian noise: the normalised error eᵀΣ⁻¹e is χ² with 6 degrees of
  // freedom when the covariance is right. Each of 20 seeds stays below the 99.99% quantile
  // (27.86), and their mean is 6 within 3 standard errors (sd of χ²(6) is √12, /√20 → 0.77).
  const Scenario base = make_scenario({});
  double sum = 0;
  const int seeds = 20;
  for (int seed = 1; seed <= seeds; ++seed) {
    Scenario s = base;
    add_noise(s.obs, 0.3, static_cast<uint64_t>(seed));
    std::string why;
    const auto r = fit_mast(s.cameras, s.obs, {}, &why);
    ASSERT_TRUE(r) << seed << ": " << why;
    const double x = chi2(*r, s.truth.mast, 6);
    if (seed == 1) print_fit("0.3 px, exact K_o", *r, s.truth.mast);
    EXPECT_LT(x, 27.86) << seed;
    sum += x;
    // Residual rms of the noise itself: 0.3 px, ±10% (thousands of samples per camera give ~2%).
    for (size_t k = 0; k < s.cameras.size(); ++k) {
      EXPECT_NEAR(r->residual_rms_px[k][0], 0.3, 0.03) << seed;
      EXPECT_NEAR(r->residual_rms_px[k][1], 0.3, 0.03) << seed;
    }
    EXPECT_NEAR(r->sigma0, 0.3, 0.03) << seed;
    EXPECT_EQ(r->covariance_total, r->covariance) << seed;  // the true K_o carry no covariance
    EXPECT_TRUE(r->outliers.empty()) << seed;  // |r| > 3 px at σ = 0.3 px: p ~ e^-50
  }
  const double mean = sum / seeds;
  std::printf("[0.3 px, exact K_o] mean normalised error χ² %.2f over %d seeds (expect 6)\n", mean, seeds);
  EXPECT_NEAR(mean, 6.0, 3 * std::sqrt(12.0 / seeds));
}

// K_o as a real pipeline has it: fitted (calib::fit_model) from 0.3 px noisy dots on 8 boards at
// two ranges, seen at the calibration joints, with the board points in the rover frame.
CameraModel calibrated_model(const CameraModel& truth, double near, double far, uint64_t seed) {
  std::vector<Vec3d> p;
  std::vector<Vec2d> q;
  const double targets[8][3] = {{0.25, 0.25, near}, {0.75, 0.25, near}, {0.25, 0.75, near},
                                {0.75, 0.75, near}, {0.5, 0.5, far},    {0.2, 0.5, far},
                                {0.8, 0.5, far},    {0.5, 0.2, far}};
  const double f = truth.a().cross(truth.h()).norm();
  int b = 0;
  for (const auto& t : targets) {
    const Vec2d px(t[0] * (truth.width - 1), t[1] * (truth.height - 1));
    const auto ray = camera::unproject(truth, px);
    if (!ray) continue;
    const Vec3d centre = ray->origin + t[2] * ray->direction;
    const double spacing = t[2] * 0.45 * truth.width / f / 9;  // the board spans ~45% of the width
    ++b;
    for (const Vec3d& x :
         board_dots(centre, ray->origin, spacing, 0.3 * ((b % 3) - 1), 0.25 * ((b % 2) ? 1 : -1))) {
      const auto qq = camera::project(truth, x);
      if (!qq || !inside(truth, *qq)) continue;
      const CounterRng rng(stream_key(seed, p.size(), "mast-fit-test:camera-cal-noise"));
      p.push_back(x);
      q.push_back(*qq + 0.3 * Vec2d(rng.normal(0), rng.normal(1)));
    }
  }
  std::string why;
  const auto fit = fit_model(p, q, truth.width, truth.height, {}, &why);
  EXPECT_TRUE(fit) << why;
  return fit ? fit->model : truth;
}

// Every camera's K_o replaced by calibrated_model at the paper's Table II ranges: Pancam boards at
// ~5 and ~10 m, Navcam at ~3 and ~6 m (noise seeds seed, seed + 1, ...).
void calibrate_models(Scenario& s, uint64_t seed) {
  for (size_t k = 0; k < s.cameras.size(); ++k) {
    const bool pancam = s.cameras[k].name.rfind("pancam", 0) == 0;
    s.cameras[k].model_in_rover = calibrated_model(s.cameras[k].model_in_rover, pancam ? 5.0 : 3.0,
                                                   pancam ? 10.0 : 6.0, seed + k);
  }
}

TEST(MastFit, NoisyWithCalibratedModelsAndFourParameterVariant) {
  Scenario s = make_scenario({});
  calibrate_models(s, 100);
  add_noise(s.obs, 0.3, 77);
  std::string why;
  const auto r6 = fit_mast(s.cameras, s.obs, {}, &why);
  ASSERT_TRUE(r6) << why;
  print_fit("0.3 px, fitted K_o, 6 params", *r6, s.truth.mast);
  const double x6_noise = chi2(*r6, s.truth.mast, 6);
  const double x6 = chi2(*r6, s.truth.mast, 6, true);
  const Score pred = prediction_error(s, *r6);
  std::printf("    σ_total(t) %.1e %.1e %.1e m, σ_total(θ) %.1e %.1e %.1e rad\n",
              std::sqrt(r6->covariance_total(0, 0)), std::sqrt(r6->covariance_total(1, 1)),
              std::sqrt(r6->covariance_total(2, 2)), std::sqrt(r6->covariance_total(3, 3)),
              std::sqrt(r6->covariance_total(4, 4)), std::sqrt(r6->covariance_total(5, 5)));
  std::printf("    normalised error χ² %.2f with K_o's covariance (%.1f image noise only); "
              "rover-frame prediction at new joints rms %.3f max %.3f px\n",
              x6, x6_noise, pred.rms, pred.max);
  // K_o's calibration error, not the mast images' noise, dominates ψ's error: with the K_o
  // covariances propagated, ψ is within a few σ (χ²(6) 99.99% quantile 27.86).
  EXPECT_LT(x6, 27.86);
  EXPECT_GT(r6->covariance_total.trace(), 2 * r6->covariance.trace());
  for (size_t k = 0; k < s.cameras.size(); ++k) {
    // The noise level, plus a little of K_o's own error (which the mast cannot absorb).
    EXPECT_GT(r6->residual_rms_px[k].minCoeff(), 0.27) << k;
    EXPECT_LT(r6->residual_rms_px[k].maxCoeff(), 0.36) << k;
  }
  EXPECT_TRUE(r6->outliers.empty());
  // Predictions at joints outside the calibrated range (pan ±1.5, tilt +0.2..-0.9) for 1-20 m:
  // dominated by K_o's calibration error (a 0.3 px fit extrapolated), well under a pixel.
  EXPECT_LT(pred.rms, 0.5);

  // Paper Table V: with θ_xm = θ_ym = 0 held on a tilted mast the residuals grow several times.
  MastFitOptions o4;
  o4.params = 4;
  o4.huber_px = 100;  // the misfit is systematic, not outliers: keep every point in the fit
  const auto r4 = fit_mast(s.cameras, s.obs, o4, &why);
  ASSERT_TRUE(r4) << why;
  print_fit("0.3 px, fitted K_o, 4 params", *r4, s.truth.mast);
  EXPECT_EQ(r4->mast.rotation[0], 0.0);
  EXPECT_EQ(r4->mast.rotation[1], 0.0);
  EXPECT_EQ(r4->covariance.row(3).norm() + r4->covariance.row(4).norm(), 0.0);
  for (size_t k = 0; k < s.cameras.size(); ++k) {
    EXPECT_GT(r4->residual_rms_px[k].norm(), 3 * r6->residual_rms_px[k].norm()) << k;
  }
}

TEST(MastFit, FourParametersExactOnUprightMast) {
  ScenarioSpec spec;
  spec.mast.rotation[0] = spec.mast.rotation[1] = 0;  // an exactly vertical mast
  const Scenario s = make_scenario(spec);
  MastFitOptions o;
  o.params = 4;
  std::string why;
  const auto r = fit_mast(s.cameras, s.obs, o, &why);
  ASSERT_TRUE(r) << why;
  print_fit("4 params, upright mast", *r, s.truth.mast);
  const Eigen::Matrix<double, 6, 1> e = psi_error(r->mast, s.truth.mast);
  EXPECT_LT(e.cwiseAbs().maxCoeff(), kExactPsi);
  for (size_t k = 0; k < s.cameras.size(); ++k) EXPECT_LT(r->residual_rms_px[k].maxCoeff(), kExactPx);
}

TEST(MastFit, FlagsGrossOutliers) {
  Scenario s = make_scenario({});
  add_noise(s.obs, 0.3, 9);
  std::set<int> bad;
  const CounterRng rng(stream_key(3, 0, "mast-fit-test:outliers"));
  for (int k = 0; k < 12; ++k) {
    const int i = static_cast<int>(rng.uniform(static_cast<uint64_t>(k), 0) * s.obs.size());
    if (!bad.insert(i).second) continue;
    // 10-40 px in a random direction: a mismatched dot or a detection on a glint.
    const double a = 6.283185307179586 * rng.uniform(static_cast<uint64_t>(k), 1);
    s.obs[static_cast<size_t>(i)].q += (10 + 30 * rng.uniform(static_cast<uint64_t>(k), 2)) *
                                       Vec2d(std::cos(a), std::sin(a));
  }
  std::string why;
  const auto r = fit_mast(s.cameras, s.obs, {}, &why);
  ASSERT_TRUE(r) << why;
  print_fit("0.3 px + outliers", *r, s.truth.mast);
  // Every gross error is flagged and nothing else: a 0.3 px inlier beyond 3 px has p ~ e^-50.
  EXPECT_EQ(std::set<int>(r->outliers.begin(), r->outliers.end()), bad);
  EXPECT_LT(chi2(*r, s.truth.mast, 6), 27.86);
  for (size_t k = 0; k < s.cameras.size(); ++k) EXPECT_LT(r->residual_rms_px[k].maxCoeff(), 0.33);
}

TEST(MastFit, PanOffsetIsThetaZAndTiltOffsetCancels) {
  const Scenario s = make_scenario({});
  const auto r0 = fit_mast(s.cameras, s.obs);
  ASSERT_TRUE(r0);
  MastFitOptions o;
  o.start.pan_offset = 0.02;
  o.start.tilt_offset = -0.05;
  std::string why;
  const auto r = fit_mast(s.cameras, s.obs, o, &why);
  ASSERT_TRUE(r) << why;
  EXPECT_EQ(r->mast.pan_offset, 0.02);
  EXPECT_EQ(r->mast.tilt_offset, -0.05);
  // θ_zm absorbs the pan offset, the rest of ψ does not move.
  EXPECT_NEAR(r->mast.rotation[2], s.truth.mast.rotation[2] - 0.02, kExactPsi);
  EXPECT_LT((r->mast.translation - s.truth.mast.translation).cwiseAbs().maxCoeff(), kExactPsi);
  EXPECT_NEAR(r->mast.rotation[0], s.truth.mast.rotation[0], kExactPsi);
  EXPECT_NEAR(r->mast.rotation[1], s.truth.mast.rotation[1], kExactPsi);
  // Different masthead frames, identical rover-frame predictions.
  EXPECT_GT((r->model_in_masthead[0].a() - r0->model_in_masthead[0].a()).norm(), 0.01);
  EXPECT_LT(prediction_error(s, *r).max, kExactPx);
}

TEST(MastFit, CahvoreMastCamera) {
  ScenarioSpec spec;
  spec.navcam_cahvore = true;
  const Scenario s = make_scenario(spec);
  ASSERT_EQ(s.cameras[1].model_in_rover.kind(), camera::ModelKind::cahvore);
  std::string why;
  const auto r = fit_mast(s.cameras, s.obs, {}, &why);
  ASSERT_TRUE(r) << why;
  print_fit("noise-free, CAHVORE Navcam", *r, s.truth.mast);
  const Eigen::Matrix<double, 6, 1> e = psi_error(r->mast, s.truth.mast);
  EXPECT_LT(e.cwiseAbs().maxCoeff(), kExactPsi);
  EXPECT_LT(r->residual_max_px[1], kExactPx);
  EXPECT_LT(masthead_model_error(s, *r), kExactPx);
}

// Two cameras calibrated at different joints (tilt -0.1 and -0.17) differ by a tilt motion, so
// images at a single joint state of both already determine ψ: accepted, and exact on exact data.
TEST(MastFit, OneJointStateSufficesForCamerasCalibratedAtDifferentJoints) {
  const Scenario s = make_scenario({});
  std::vector<MastObservation> one;
  for (size_t k = 0; k < s.cameras.size(); ++k) {
    const CameraModel at = s.truth.model_in_rover(s.truth.camera(s.cameras[k].name), 0.3, -0.25);
    for (MastObservation o : s.obs) {
      if (o.camera != static_cast<int>(k)) continue;
      const auto q = camera::project(at, o.p_in_rover);
      if (!q || !inside(at, *q)) continue;
      o.pan = 0.3;
      o.tilt = -0.25;
      o.q = *q;
      one.push_back(o);
    }
  }
  ASSERT_GT(one.size(), 500u);
  std::string why;
  const auto r = fit_mast(s.cameras, one, {}, &why);
  ASSERT_TRUE(r) << why;
  print_fit("one joint state, two calibration joints", *r, s.truth.mast);
  EXPECT_LT(psi_error(r->mast, s.truth.mast).cwiseAbs().maxCoeff(), kExactPsi);
}

// σ per observation: Navcam points with 0.6 px noise declared as σ = 0.6 weigh a quarter as much;
// the whitened residuals (sigma0) are then at 1 for both cameras and the covariance stays right.
TEST(MastFit, SigmaWeightsObservations) {
  Scenario s = make_scenario({});
  for (size_t i = 0; i < s.obs.size(); ++i) {
    MastObservation& o = s.obs[i];
    const double sigma = o.camera == 0 ? 0.3 : 0.6;
    const CounterRng rng(stream_key(21, i, "mast-fit-test:pixel-noise"));
    o.q += sigma * Vec2d(rng.normal(0), rng.normal(1));
    o.sigma_px = sigma;
  }
  std::string why;
  const auto r = fit_mast(s.cameras, s.obs, {}, &why);
  ASSERT_TRUE(r) << why;
  print_fit("σ 0.3 / 0.6 px", *r, s.truth.mast);
  // Thousands of samples: the rms values are within a few per cent of the noise.
  EXPECT_NEAR(r->sigma0, 1.0, 0.05);
  EXPECT_NEAR(r->residual_rms_px[0].norm() / std::sqrt(2.0), 0.3, 0.015);
  EXPECT_NEAR(r->residual_rms_px[1].norm() / std::sqrt(2.0), 0.6, 0.03);
  EXPECT_LT(chi2(*r, s.truth.mast, 6), 27.86);  // χ²(6) 99.99% quantile
  // huber_px is in pixels whatever σ: 3 px at σ = 0.6 px is 5σ, p ~ e^-12.5 per point.
  EXPECT_TRUE(r->outliers.empty());
}

TEST(MastFit, RejectsDegenerateInput) {
  const Scenario s = make_scenario({});
  auto rejects = [&](const std::vector<MastCamera>& cams, const std::vector<MastObservation>& obs,
                     const MastFitOptions& o, const std::string& phrase) {
    std::string why;
    const auto r = fit_mast(cams, obs, o, &why);
    EXPECT_FALSE(r) << phrase;
    EXPECT_NE(why.find(phrase), std::string::npos) << "'" << why << "' lacks '" << phrase << "'";
  };
  rejects({}, s.obs, {}, "no cameras");
  rejects(s.cameras, {}, {}, "no observations");
  for (const int bad_index : {-1, 2}) {
    auto obs = s.obs;
    obs[17].camera = bad_index;
    rejects(s.cameras, obs, {}, "out of range");
  }
  {
    auto obs = s.obs;
    obs[5].q[1] = std::numeric_limits<double>::quiet_NaN();
    rejects(s.cameras, obs, {}, "non-finite");
    obs = s.obs;
    obs[6].sigma_px = 0;
    rejects(s.cameras, obs, {}, "sigma_px");
  }
  {
    MastFitOptions o;
    o.params = 5;
    rejects(s.cameras, s.obs, o, "params");
    o.params = 6;
    o.huber_px = 0;
    rejects(s.cameras, s.obs, o, "huber_px");
  }
  // One camera, every image at one pan/tilt: G is one rotation, ψ has two free directions.
  const std::vector<MastCamera> pancam{s.cameras[0]};
  std::vector<MastObservation> one_joint;
  for (MastObservation o : s.obs) {
    if (o.camera != 0) continue;
    const CameraModel at = s.truth.model_in_rover(s.truth.camera("pancam_left"), 0.3, -0.25);
    const auto q = camera::project(at, o.p_in_rover);
    if (!q || !inside(at, *q)) continue;
    o.pan = 0.3;
    o.tilt = -0.25;
    o.q = *q;
    one_joint.push_back(o);
  }
  ASSERT_GT(one_joint.size(), 50u);
  rejects(pancam, one_joint, {}, "not observable");
  // Pan only, at the calibration tilt: rotations about the mast axis leave t_zm and θ_zm free.
  std::vector<MastObservation> pan_only;
  for (const double pan : {-0.9, -0.4, 0.2, 0.7}) {
    const CameraModel at = s.truth.model_in_rover(s.truth.camera("pancam_left"), pan, -0.10);
    for (MastObservation o : s.obs) {
      if (o.camera != 0) continue;
      const auto q = camera::project(at, o.p_in_rover);
      if (!q || !inside(at, *q)) continue;
      o.pan = pan;
      o.tilt = -0.10;
      o.q = *q;
      pan_only.push_back(o);
    }
  }
  ASSERT_GT(pan_only.size(), 100u);
  rejects(pancam, pan_only, {}, "not observable");
  // Every image at the calibration joints: no information on the mast at all.
  std::vector<MastObservation> at_cal;
  for (MastObservation o : s.obs) {
    if (o.camera != 0) continue;
    const auto q = camera::project(s.cameras[0].model_in_rover, o.p_in_rover);
    if (!q || !inside(s.cameras[0].model_in_rover, *q)) continue;
    o.pan = s.cameras[0].cal_pan;
    o.tilt = s.cameras[0].cal_tilt;
    o.q = *q;
    at_cal.push_back(o);
  }
  ASSERT_GT(at_cal.size(), 50u);
  rejects(pancam, at_cal, {}, "no information");
}

// The camera calibration places the cameras as one group, off by the survey's common error E (a
// milliradian and millimetres) while their relative poses are exact. With the rig pose refined,
// the mast fit finds ψ and the correction E⁻¹ exactly (noise-free); with it held, ψ has to absorb
// E, which it cannot do at joints away from the calibration joints.
TEST(MastFit, RigPoseCorrectionRemovesACommonCameraPoseError) {
  Scenario s = make_scenario({});
  const geometry::Rigid3 e(geometry::Mat3d(Eigen::AngleAxisd(1.2e-3, Vec3d(0.3, -0.8, 0.5).normalized())), Vec3d(2e-3, -1.5e-3, 1e-3));
  for (MastCamera& c : s.cameras) c.model_in_rover = camera::move_model(c.model_in_rover, e);
  std::string why;
  MastFitOptions opt;
  const auto held = fit_mast(s.cameras, s.obs, opt, &why);
  ASSERT_TRUE(held) << why;
  opt.refine_rig_pose = true;
  const auto refined = fit_mast(s.cameras, s.obs, opt, &why);
  ASSERT_TRUE(refined) << why;
  print_fit("rig pose held", *held, s.truth.mast);
  print_fit("rig pose refined", *refined, s.truth.mast);
  const Eigen::Matrix<double, 6, 1> err = psi_error(refined->mast, s.truth.mast);
  EXPECT_LT(err.cwiseAbs().maxCoeff(), kExactPsi);
  const geometry::Rigid3 left = refined->rig_correction * e;  // identity when the correction is exact
  EXPECT_LT(left.translation.norm(), kExactPsi);
  EXPECT_LT(Eigen::AngleAxisd(left.rotation).angle(), kExactPsi);
  EXPECT_LT(prediction_error(s, *refined).max, kExactPx);
  for (size_t k = 0; k < s.cameras.size(); ++k) EXPECT_LT(refined->residual_rms_px[k].maxCoeff(), kExactPx) << k;
  // Held, the same data leave ψ off and the predictions at new joints off by pixels.
  EXPECT_GT(psi_error(held->mast, s.truth.mast).cwiseAbs().maxCoeff(), 100 * kExactPsi);
  EXPECT_GT(prediction_error(s, *held).rms, 0.5);
  EXPECT_TRUE(held->rig_correction.translation.isZero(0) && held->rig_correction.rotation.isIdentity(0));
}

// Survey errors. Each board's three tapes are surveyed at σ = 2 mm, which puts a fixed board
// milliradians off; its dots at the tape-fitted pose then carry that error into ψ. With the boards
// as parameters, held to their tapes, the images at three joint states per board tie the boards to
// each other and to the mast, and the predictions at new joints improve several times over.
TEST(MastFit, BoardPosesAsParametersRemoveTheSurveyError) {
  Scenario s = make_scenario({});
  add_noise(s.obs, 0.1, 41);
  constexpr double kSurveySigma = 0.002;  // total station, per axis (docs/dataset.md)
  const std::vector<Vec3d> tapes_in_board = {{-0.3, -0.3, 0}, {0.3, -0.3, 0}, {0, 0.3, 0}};
  std::vector<BoardPrior> boards;
  for (size_t b = 0; b < s.boards.size(); ++b) {
    BoardPrior prior;
    prior.sigma_m = kSurveySigma;
    prior.tapes_in_board = tapes_in_board;
    std::vector<Vec3d> measured;
    for (size_t k = 0; k < tapes_in_board.size(); ++k) {
      const CounterRng rng(stream_key(7, b * 3 + k, "mast-fit-test:survey"));
      measured.push_back(s.boards[b] * tapes_in_board[k] + kSurveySigma * Vec3d(rng.normal(0), rng.normal(1), rng.normal(2)));
    }
    prior.tapes_in_rover = measured;
    const auto fit = geometry::absolute_orientation(tapes_in_board, measured);
    ASSERT_TRUE(fit);
    prior.rover_from_board = fit->to_from_from;
    boards.push_back(prior);
  }
  // The fixed-point fit sees every dot where the survey put it.
  std::vector<MastObservation> surveyed = s.obs;
  for (MastObservation& o : surveyed) o.p_in_rover = boards[static_cast<size_t>(o.board)].rover_from_board * o.p_in_board;
  std::string why;
  MastFitOptions opt;
  opt.huber_px = 2.0;
  const auto fixed = fit_mast(s.cameras, surveyed, opt, &why);
  ASSERT_TRUE(fixed) << why;
  const auto refined = fit_mast(s.cameras, surveyed, boards, opt, &why);
  ASSERT_TRUE(refined) << why;
  print_fit("boards fixed", *fixed, s.truth.mast);
  print_fit("boards refined", *refined, s.truth.mast);
  const Score e_fixed = prediction_error(s, *fixed), e_refined = prediction_error(s, *refined);
  std::printf("prediction rms: boards fixed %.3f px, refined %.3f px; refined residual rms %.3f px, image sigma %.3f px, "
              "tape rms %.2f mm\n", e_fixed.rms, e_refined.rms, refined->residual_rms_px[1].norm() / std::sqrt(2.0),
              refined->sigma_px[1], refined->tape_rms_residual_m * 1e3);
  // The refined residuals are the image noise alone (0.1 px per axis; 10 % for the fit's dof and
  // the estimate's scatter); the fixed ones carry the survey's pixels.
  for (size_t k = 0; k < s.cameras.size(); ++k) {
    EXPECT_NEAR(refined->residual_rms_px[k].norm() / std::sqrt(2.0), 0.1, 0.01) << k;
    EXPECT_NEAR(refined->sigma_px[k], 0.1, 0.01) << k;
    EXPECT_GT(fixed->residual_rms_px[k].norm() / std::sqrt(2.0), 0.2) << k;
  }
  EXPECT_LT(e_refined.rms, e_fixed.rms / 3);
  // The boards moved towards their true poses (their tapes no further than the survey put them).
  double before = 0, after = 0;
  for (size_t b = 0; b < boards.size(); ++b) {
    before += (boards[b].rover_from_board.translation - s.boards[b].translation).squaredNorm();
    after += (refined->rover_from_board[b].translation - s.boards[b].translation).squaredNorm();
  }
  EXPECT_LT(after, before);
  EXPECT_LT(refined->tape_rms_residual_m, 3 * kSurveySigma);
  // A board index out of range, or a board with two tapes, is refused.
  std::vector<MastObservation> bad = surveyed;
  bad[0].board = static_cast<int>(boards.size());
  EXPECT_FALSE(fit_mast(s.cameras, bad, boards, opt, &why));
  EXPECT_NE(why.find("board index"), std::string::npos) << why;
  std::vector<BoardPrior> two = boards;
  two[0].tapes_in_board.pop_back();
  two[0].tapes_in_rover.pop_back();
  EXPECT_FALSE(fit_mast(s.cameras, surveyed, two, opt, &why));
  EXPECT_NE(why.find("three or more"), std::string::npos) << why;
}

// Encoder readings with 0.1 mrad errors (Pancam: a third of a pixel) and 0.05 px image noise:
// held as exact, the readings' errors pass into ψ; as parameters held to the readings, the joints
// come out of the images.
TEST(MastFit, JointsAsParametersRemoveTheEncoderError) {
  Scenario s = make_scenario({});
  add_noise(s.obs, 0.05, 43);
  constexpr double kJointSigma = 1e-4;  // rad, per reading
  // One joint state per (pan, tilt): both cameras of a shot share it.
  std::map<std::pair<double, double>, int> state_of;
  std::vector<Eigen::Vector2d> truth_joints, reading;
  for (MastObservation& o : s.obs) {
    const auto [it, fresh] = state_of.try_emplace({o.pan, o.tilt}, static_cast<int>(state_of.size()));
    if (fresh) {
      const CounterRng rng(stream_key(11, static_cast<uint64_t>(it->second), "mast-fit-test:encoders"));
      truth_joints.emplace_back(o.pan, o.tilt);
      reading.push_back(truth_joints.back() + kJointSigma * Eigen::Vector2d(rng.normal(0), rng.normal(1)));
    }
    o.joint_state = it->second;
    o.pan = reading[static_cast<size_t>(o.joint_state)][0];
    o.tilt = reading[static_cast<size_t>(o.joint_state)][1];
  }
  std::string why;
  MastFitOptions opt;
  const auto held = fit_mast(s.cameras, s.obs, opt, &why);
  ASSERT_TRUE(held) << why;
  opt.joint_sigma_pan = opt.joint_sigma_tilt = kJointSigma;
  const auto refined = fit_mast(s.cameras, s.obs, opt, &why);
  ASSERT_TRUE(refined) << why;
  print_fit("joints held", *held, s.truth.mast);
  print_fit("joints refined", *refined, s.truth.mast);
  const Score e_held = prediction_error(s, *held), e_refined = prediction_error(s, *refined);
  ASSERT_EQ(refined->joint_correction.size(), reading.size());
  EXPECT_TRUE(held->joint_correction.empty());
  double read2 = 0, fit2 = 0;
  for (size_t k = 0; k < reading.size(); ++k) {
    read2 += (reading[k] - truth_joints[k]).squaredNorm();
    fit2 += (reading[k] + refined->joint_correction[k] - truth_joints[k]).squaredNorm();
  }
  const double read_rms = std::sqrt(read2 / (2.0 * reading.size())), fit_rms = std::sqrt(fit2 / (2.0 * reading.size()));
  std::printf("prediction rms: joints held %.3f px, refined %.3f px; joint error rms %.4f -> %.4f mrad; refined residual "
              "rms %.3f px, image sigma %.3f px\n", e_held.rms, e_refined.rms, read_rms * 1e3, fit_rms * 1e3,
              refined->residual_rms_px[0].norm() / std::sqrt(2.0), refined->sigma_px[0]);
  // The refined residuals are the image noise (0.05 px per axis, 10 % for the estimate's scatter
  // and the fit's dof); held joints leave the readings' error in them.
  for (size_t k = 0; k < s.cameras.size(); ++k) {
    EXPECT_NEAR(refined->residual_rms_px[k].norm() / std::sqrt(2.0), 0.05, 0.005) << k;
    EXPECT_NEAR(refined->sigma_px[k], 0.05, 0.005) << k;
  }
  EXPECT_GT(held->residual_rms_px[0].norm() / std::sqrt(2.0), 0.1);  // the Pancam: 0.34 px per 0.1 mrad
  EXPECT_LT(e_refined.rms, e_held.rms / 3);
  // Hundreds of dots per image fix its joints far better than the 0.1 mrad encoder.
  EXPECT_LT(fit_rms, read_rms / 3);
  // One σ alone, or a joint state with two readings, is refused.
  MastFitOptions one = opt;
  one.joint_sigma_tilt = 0;
  EXPECT_FALSE(fit_mast(s.cameras, s.obs, one, &why));
  EXPECT_NE(why.find("both be positive"), std::string::npos) << why;
  std::vector<MastObservation> bad = s.obs;
  bad.back().pan += 1e-3;
  EXPECT_FALSE(fit_mast(s.cameras, bad, opt, &why));
  EXPECT_NE(why.find("other readings"), std::string::npos) << why;
}

// The backlash-aware joint model: the pan drive lags its encoder by half its lost motion b
// against the direction of the last move (from pan 0). One pan correction per direction, shared by
// every image of that direction (tilt held), recovers b from the images, where the readings held
// as exact leave it in the residuals.
TEST(MastFit, SharedPanCorrectionsRecoverTheBacklash) {
  Scenario s = make_scenario({});
  add_noise(s.obs, 0.05, 47);
  constexpr double kLostMotion = 0.3e-3;  // rad: a harmonic drive's arc-minute
  // The shots in the order the mast took them, and the direction of the move to each.
  std::map<std::pair<double, double>, int> direction_of;
  int approach = 1, moves[2] = {0, 0};
  double last = 0;
  for (const MastObservation& o : s.obs) {
    if (direction_of.count({o.pan, o.tilt})) continue;
    if (o.pan != last) approach = o.pan > last ? 1 : -1;
    last = o.pan;
    direction_of[{o.pan, o.tilt}] = approach;
    ++moves[approach > 0 ? 0 : 1];
  }
  ASSERT_GT(moves[0], 1);
  ASSERT_GT(moves[1], 1);  // the scenario reverses the pan
  // The true pan is the reading plus approach · b/2 (the drive trails the motor-side encoder).
  for (MastObservation& o : s.obs) {
    const int a = direction_of.at({o.pan, o.tilt});
    o.pan -= a * kLostMotion / 2;
    o.joint_state = a > 0 ? 0 : 1;
  }
  std::string why;
  MastFitOptions opt;
  const auto held = fit_mast(s.cameras, s.obs, opt, &why);
  ASSERT_TRUE(held) << why;
  opt.joint_sigma_pan = 1e-2;
  opt.joint_sigma_tilt = 1e-7;
  EXPECT_FALSE(fit_mast(s.cameras, s.obs, opt, &why)) << "shared corrections need the option";
  opt.shared_joint_corrections = true;
  const auto fitted = fit_mast(s.cameras, s.obs, opt, &why);
  ASSERT_TRUE(fitted) << why;
  ASSERT_EQ(fitted->joint_correction.size(), 2u);
  const double b = fitted->joint_correction[0].x() - fitted->joint_correction[1].x();
  std::printf("lost motion %.4f mrad (true %.4f); residual rms %.3f px held, %.3f px fitted\n", b * 1e3, kLostMotion * 1e3,
              held->residual_rms_px[0].norm() / std::sqrt(2.0), fitted->residual_rms_px[0].norm() / std::sqrt(2.0));
  // Thousands of dots at 0.05 px fix the difference to a few µrad (1 µrad moves a Pancam dot
  // by 0.003 px).
  EXPECT_NEAR(b, kLostMotion, 5e-6);
  EXPECT_NEAR(fitted->joint_correction[0].y(), 0, 1e-6);  // the tilt as read
  for (size_t k = 0; k < s.cameras.size(); ++k) EXPECT_NEAR(fitted->residual_rms_px[k].norm() / std::sqrt(2.0), 0.05, 0.005) << k;
  EXPECT_GT(held->residual_rms_px[0].norm() / std::sqrt(2.0), 0.15);
}

TEST(MastFit, ModelsAsParametersHeldToTheirCalibration) {
  // K_o fitted to 0.3 px camera-calibration images (with their covariance), and mast images
  // with 0.05 px noise: the mast images know the models better than their calibration does.
  Scenario s = make_scenario({});
  calibrate_models(s, 200);
  for (const MastCamera& c : s.cameras) ASSERT_TRUE(c.model_in_rover.covariance) << c.name;
  add_noise(s.obs, 0.05, 91);
  std::string why;
  MastFitOptions opt;
  const auto held = fit_mast(s.cameras, s.obs, opt, &why);
  ASSERT_TRUE(held) << why;
  opt.refine_models = true;
  const auto refined = fit_mast(s.cameras, s.obs, opt, &why);
  ASSERT_TRUE(refined) << why;
  print_fit("models held", *held, s.truth.mast);
  print_fit("models refined", *refined, s.truth.mast);
  const Score e_held = prediction_error(s, *held), e_refined = prediction_error(s, *refined);
  const double x2 = chi2(*refined, s.truth.mast, 6);
  std::printf("prediction rms: models held %.3f px, refined %.3f px; masthead models max %.3f -> %.3f px; "
              "refined χ² %.2f, residual rms %.4f px\n", e_held.rms, e_refined.rms, masthead_model_error(s, *held),
              masthead_model_error(s, *refined), x2, refined->residual_rms_px[0].norm() / std::sqrt(2.0));
  EXPECT_LT(e_refined.rms, e_held.rms / 2);
  EXPECT_LT(masthead_model_error(s, *refined), masthead_model_error(s, *held) / 2);
  // The models' uncertainty is in the refined covariance: ψ within it (χ²(6) 99.99 % 27.86).
  EXPECT_LT(x2, 27.86);
  EXPECT_EQ(refined->covariance, refined->covariance_total);
  // The residuals come down to the image noise (0.05 px per axis, 10 % for the σ estimate and dof).
  for (size_t k = 0; k < s.cameras.size(); ++k) {
    EXPECT_NEAR(refined->residual_rms_px[k].norm() / std::sqrt(2.0), 0.05, 0.005) << k;
    ASSERT_TRUE(refined->model_in_rover[k].covariance) << k;
    // The posterior is tighter than the prior on every diagonal element the prior has.
    const Eigen::MatrixXd& prior = *s.cameras[k].model_in_rover.covariance;
    const Eigen::MatrixXd& post = *refined->model_in_rover[k].covariance;
    for (Eigen::Index i = 0; i < prior.rows(); ++i) EXPECT_LE(post(i, i), prior(i, i) * (1 + 1e-9)) << k << " " << i;
  }
  // A model without a covariance cannot be refined; the message names the camera.
  std::vector<MastCamera> bare = s.cameras;
  bare[1].model_in_rover.covariance.reset();
  EXPECT_FALSE(fit_mast(bare, s.obs, opt, &why));
  EXPECT_NE(why.find("'navcam_left'"), std::string::npos) << why;
  EXPECT_NE(why.find("covariance"), std::string::npos) << why;
  // So are cross-covariances of the wrong size or for a pair out of order.
  MastFitOptions cross = opt;
  cross.model_cross_covariance[{0, 1}] = Eigen::MatrixXd::Zero(18, 12);
  EXPECT_FALSE(fit_mast(s.cameras, s.obs, cross, &why));
  EXPECT_NE(why.find("must be 18 x 18"), std::string::npos) << why;
  cross.model_cross_covariance.clear();
  cross.model_cross_covariance[{1, 0}] = Eigen::MatrixXd::Zero(18, 18);
  EXPECT_FALSE(fit_mast(s.cameras, s.obs, cross, &why));
  EXPECT_NE(why.find("the first smaller"), std::string::npos) << why;
  // A zero cross-covariance is the same prior as none: the same solution.
  cross.model_cross_covariance.clear();
  cross.model_cross_covariance[{0, 1}] = Eigen::MatrixXd::Zero(18, 18);
  const auto zero = fit_mast(s.cameras, s.obs, cross, &why);
  ASSERT_TRUE(zero) << why;
  EXPECT_LT((zero->mast.translation - refined->mast.translation).norm(), 1e-9);
  EXPECT_LT((zero->mast.rotation - refined->mast.rotation).norm(), 1e-9);
}

}  // namespace
}  // namespace mastsim::calib
