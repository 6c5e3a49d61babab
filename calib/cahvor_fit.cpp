#include "calib/cahvor_fit.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <set>

#include <Eigen/Dense>

#include "calib/board_pose.hpp"
#include "calib/ceres_util.hpp"

namespace mastsim::calib {

using camera::Mat3d;
using camera::ModelKind;
using camera::Vec2;
using camera::Vec3;

namespace {

bool all_finite(const std::vector<Vec3d>& p, const std::vector<Vec2d>& q) {
  for (const auto& x : p) {
    if (!x.allFinite()) return false;
  }
  for (const auto& x : q) {
    if (!x.allFinite()) return false;
  }
  return true;
}

void set_error(std::string* error, const std::string& why) {
  if (error) *error = why;
}

// project(model, p) - q through the templated model, so Jets flow through; false when the point
// has no image.
template <class Model, class T>
bool image_residual(const Model& m, const Vec3<T>& p, const Vec2d& q, T* res) {
  const std::optional<Vec2<T>> x = camera::project(m, p);
  if (!x) return false;
  res[0] = (*x)[0] - T(q[0]);
  res[1] = (*x)[1] - T(q[1]);
  return true;
}

template <class T>
camera::Cahvor<T> cahvor_of(const T* c, const T* a, const T* h, const T* v, const T* o, const T* r) {
  camera::Cahvor<T> m;
  m.c = Eigen::Map<const Vec3<T>>(c);
  m.a = Eigen::Map<const Vec3<T>>(a);
  m.h = Eigen::Map<const Vec3<T>>(h);
  m.v = Eigen::Map<const Vec3<T>>(v);
  m.o = Eigen::Map<const Vec3<T>>(o);
  m.r = Eigen::Map<const Vec3<T>>(r);
  return m;
}

template <class T>
camera::Cahvore<T> cahvore_of(const T* c, const T* a, const T* h, const T* v, const T* o, const T* r, const T* e,
                              int type, double parameter) {
  const camera::Cahvor<T> b = cahvor_of(c, a, h, v, o, r);
  return camera::Cahvore<T>{b.c, b.a, b.h, b.v, b.o, b.r, Eigen::Map<const Vec3<T>>(e), type, parameter};
}

// Residual of one point for CAHVOR parameter blocks C, A, H, V, O, R.
struct CahvorCost {
  Vec3d p;
  Vec2d q;
  template <class T>
  bool operator()(const T* c, const T* a, const T* h, const T* v, const T* o, const T* r,
                  T* res) const {
    return image_residual(cahvor_of(c, a, h, v, o, r), Vec3<T>(p.cast<T>()), q, res);
  }
  static ceres::CostFunction* Create(const Vec3d& p, const Vec2d& q) {
    return new ceres::AutoDiffCostFunction<CahvorCost, 2, 3, 3, 3, 3, 3, 3>(new CahvorCost{p, q});
  }
};

struct CahvoreCost {
  Vec3d p;
  Vec2d q;
  int type;
  double parameter;
  template <class T>
  bool operator()(const T* c, const T* a, const T* h, const T* v, const T* o, const T* r,
                  const T* e, T* res) const {
    return image_residual(cahvore_of(c, a, h, v, o, r, e, type, parameter), Vec3<T>(p.cast<T>()), q, res);
  }
  static ceres::CostFunction* Create(const Vec3d& p, const Vec2d& q, int type, double parameter) {
    return new ceres::AutoDiffCostFunction<CahvoreCost, 2, 3, 3, 3, 3, 3, 3, 3>(
        new CahvoreCost{p, q, type, parameter});
  }
};

enum Block { kC, kA, kH, kV, kO, kR, kE, kNumBlocks };

// The parameters of the model being fitted, in file order, and how to turn them into a model.
struct State {
  std::array<double, 21> x{};
  ModelKind kind = ModelKind::cahvor;
  int type = 2;
  double parameter = 0;

  double* block(int b) { return x.data() + 3 * b; }
  int num_blocks() const { return kind == ModelKind::cahvore ? 7 : 6; }
  camera::ModelParams params() const {
    switch (kind) {
      case ModelKind::cahv:
        return camera::Cahv<double>::from_params(x.data());
      case ModelKind::cahvor:
        return camera::Cahvor<double>::from_params(x.data());
      default:
        return camera::Cahvore<double>::from_params(x.data(), type, parameter);
    }
  }
  // The model used by the cost functions (CAHV is fitted as CAHVOR with R = 0).
  std::optional<Vec2d> project(const Vec3d& p) const {
    if (kind == ModelKind::cahvore) {
      return camera::project(camera::Cahvore<double>::from_params(x.data(), type, parameter), p);
    }
    return camera::project(camera::Cahvor<double>::from_params(x.data()), p);
  }
};

struct StageOutcome {
  bool usable = false;
  bool converged = false;
  int iterations = 0;
  std::string message;
};

// Covariance of the models' parameter blocks from a solved problem, with any other blocks (board
// poses) marginalised; NaN when Ceres cannot compute it. Each model is (x, number of blocks): its
// blocks of 3 at x, x + 3, ... in file order; the result has the models one after the other.
// Ceres orders a covariance's parameter blocks by their addresses, and that order sets the
// rounding of its SVD: a problem's blocks must therefore lie in one buffer, in a fixed order, for
// the result to be the same to the last bit in every run.
bool models_covariance(ceres::Problem& problem, const std::vector<std::pair<double*, int>>& models, Eigen::MatrixXd* covariance) {
  std::vector<double*> blocks;
  for (const auto& [x, num_blocks] : models) {
    for (int i = 0; i < num_blocks; ++i) blocks.push_back(x + 3 * i);
  }
  const auto num_blocks = static_cast<int>(blocks.size());
  ceres::Covariance::Options co;
  co.algorithm_type = ceres::DENSE_SVD;
  co.null_space_rank = -1;
  co.min_reciprocal_condition_number = 1e-14;
  co.num_threads = 1;
  ceres::Covariance cov(co);
  std::vector<std::pair<const double*, const double*>> pairs;
  for (int i = 0; i < num_blocks; ++i) {
    for (int j = i; j < num_blocks; ++j) pairs.emplace_back(blocks[static_cast<size_t>(i)], blocks[static_cast<size_t>(j)]);
  }
  const int n = 3 * num_blocks;
  covariance->setZero(n, n);
  if (!cov.Compute(pairs, &problem)) {
    covariance->setConstant(std::numeric_limits<double>::quiet_NaN());
    return false;
  }
  for (int i = 0; i < num_blocks; ++i) {
    for (int j = i; j < num_blocks; ++j) {
      Eigen::Matrix<double, 3, 3, Eigen::RowMajor> blk;
      cov.GetCovarianceBlock(blocks[static_cast<size_t>(i)], blocks[static_cast<size_t>(j)], blk.data());
      covariance->block<3, 3>(3 * i, 3 * j) = blk;
      covariance->block<3, 3>(3 * j, 3 * i) = blk.transpose();
    }
  }
  return true;
}

// One Levenberg-Marquardt solve over the points in `use` with the blocks in `free` varied.
StageOutcome solve_stage(State& s, const std::vector<Vec3d>& p, const std::vector<Vec2d>& q,
                         const std::vector<int>& use, const std::array<bool, kNumBlocks>& free,
                         const FitOptions& opt, Eigen::MatrixXd* covariance) {
  ceres::Problem problem;
  ceres::LossFunction* loss = new ceres::HuberLoss(opt.huber_px);  // shared; owned by problem
  std::vector<double*> blocks;
  for (int b = 0; b < s.num_blocks(); ++b) blocks.push_back(s.block(b));
  for (const int i : use) {
    if (s.kind == ModelKind::cahvore) {
      problem.AddResidualBlock(CahvoreCost::Create(p[i], q[i], s.type, s.parameter), loss, blocks);
    } else {
      problem.AddResidualBlock(CahvorCost::Create(p[i], q[i]), loss, blocks);
    }
  }
  // Components held by the caller, per block.
  std::array<std::vector<int>, kNumBlocks> held;
  for (const int k : opt.fixed) {
    if (k >= 0 && k < 3 * s.num_blocks()) held[k / 3].push_back(k % 3);
  }
  if (opt.fix_rho0) held[kR].push_back(0);
  for (int b = 0; b < s.num_blocks(); ++b) {
    std::sort(held[b].begin(), held[b].end());
    held[b].erase(std::unique(held[b].begin(), held[b].end()), held[b].end());
    const bool unit = b == kA || b == kO;
    if (!free[b] || held[b].size() == 3 || (unit && !held[b].empty())) {
      problem.SetParameterBlockConstant(s.block(b));
      continue;
    }
    if (unit) {
      problem.SetManifold(s.block(b), new ceres::SphereManifold<3>());
    } else if (!held[b].empty()) {
      problem.SetManifold(s.block(b), new ceres::SubsetManifold(3, held[b]));
    }
  }

  const ceres::Solver::Options so = detail::solver_options(opt.max_iterations, ceres::DENSE_QR);
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);

  StageOutcome out;
  out.usable = summary.IsSolutionUsable() && std::all_of(s.x.begin(), s.x.end(), [](double v) {
    return std::isfinite(v);
  });
  out.converged = summary.termination_type == ceres::CONVERGENCE;
  out.iterations = static_cast<int>(summary.iterations.size());
  out.message = summary.message;
  if (!out.usable || !covariance) return out;

  if (!models_covariance(problem, {{s.x.data(), s.num_blocks()}}, covariance)) out.message = "covariance computation failed";
  return out;
}

}  // namespace

std::optional<camera::Cahv<double>> linear_cahv(const std::vector<Vec3d>& p,
                                                const std::vector<Vec2d>& q) {
  const size_t n = p.size();
  if (n < 6 || q.size() != n || !all_finite(p, q)) return std::nullopt;

  // Hartley normalisation: centroid at the origin, mean distance sqrt(3) (3D) and sqrt(2) (2D).
  Vec3d m3 = Vec3d::Zero();
  Vec2d m2 = Vec2d::Zero();
  for (size_t i = 0; i < n; ++i) {
    m3 += p[i];
    m2 += q[i];
  }
  m3 /= static_cast<double>(n);
  m2 /= static_cast<double>(n);
  double d3 = 0, d2 = 0;
  Mat3d scatter = Mat3d::Zero();
  for (size_t i = 0; i < n; ++i) {
    d3 += (p[i] - m3).norm();
    d2 += (q[i] - m2).norm();
    scatter += (p[i] - m3) * (p[i] - m3).transpose();
  }
  d3 /= static_cast<double>(n);
  d2 /= static_cast<double>(n);
  if (!(d3 > 0) || !(d2 > 0)) return std::nullopt;
  // Coplanar (and collinear) points leave the DLT undetermined.
  const Eigen::SelfAdjointEigenSolver<Mat3d> eig(scatter);
  const Vec3d ev = eig.eigenvalues();  // ascending
  if (!(ev[0] > 1e-8 * ev[2])) return std::nullopt;

  const double s3 = std::sqrt(3.0) / d3, s2 = std::sqrt(2.0) / d2;
  Eigen::Matrix4d t3 = Eigen::Matrix4d::Identity();
  t3.topLeftCorner<3, 3>() *= s3;
  t3.topRightCorner<3, 1>() = -s3 * m3;
  Eigen::Matrix3d t2inv = Eigen::Matrix3d::Identity();
  t2inv.topLeftCorner<2, 2>() /= s2;
  t2inv.topRightCorner<2, 1>() = m2;

  Eigen::MatrixXd design = Eigen::MatrixXd::Zero(2 * static_cast<Eigen::Index>(n), 12);
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector4d x(s3 * (p[i] - m3)[0], s3 * (p[i] - m3)[1], s3 * (p[i] - m3)[2], 1.0);
    const Vec2d u = s2 * (q[i] - m2);
    const auto r = static_cast<Eigen::Index>(2 * i);
    design.block<1, 4>(r, 0) = x.transpose();
    design.block<1, 4>(r, 8) = -u[0] * x.transpose();
    design.block<1, 4>(r + 1, 4) = x.transpose();
    design.block<1, 4>(r + 1, 8) = -u[1] * x.transpose();
  }
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(design, Eigen::ComputeFullV);
  const Eigen::VectorXd sv = svd.singularValues();
  // A second (near) null vector means the points do not fix the projection.
  if (!(sv[10] > 1e-9 * sv[0])) return std::nullopt;
  const Eigen::VectorXd pv = svd.matrixV().col(11);
  Eigen::Matrix<double, 3, 4> pn;
  pn << pv.segment<4>(0).transpose(), pv.segment<4>(4).transpose(), pv.segment<4>(8).transpose();
  const Eigen::Matrix<double, 3, 4> pm = t2inv * pn * t3;

  const Mat3d mm = pm.leftCols<3>();
  const Eigen::FullPivLU<Mat3d> lu(mm);
  if (!lu.isInvertible() || !(mm.row(2).norm() > 0)) return std::nullopt;
  const Vec3d c = -lu.solve(pm.col(3));
  double scale = 1.0 / mm.row(2).norm();
  // Sign: points in front, (P - C)·A > 0 for the majority.
  double front = 0;
  for (size_t i = 0; i < n; ++i) front += ((p[i] - c).dot(mm.row(2).transpose()) > 0) ? 1 : -1;
  if (front < 0) scale = -scale;
  camera::Cahv<double> out{c, scale * mm.row(2).transpose(), scale * mm.row(0).transpose(),
                           scale * mm.row(1).transpose()};
  if (!out.c.allFinite() || !out.h.allFinite() || !out.v.allFinite()) return std::nullopt;
  return out;
}

namespace {
template <class M>
void apply_rho0(M& m, double rho0) {
  const double k = (1 + m.r[0]) / (1 + rho0);
  const Mat3d nm = k * Mat3d::Identity() + (1 - k) * m.o * m.o.transpose();
  const double sc = 1.0 / (nm * m.a).norm();
  m.a = sc * nm * m.a;
  m.h = sc * nm * m.h;
  m.v = sc * nm * m.v;
  m.r = Vec3d(rho0, m.r[1] / k, m.r[2] / k);
}
}  // namespace

camera::CameraModel with_rho0(const camera::CameraModel& m, double rho0) {
  camera::CameraModel out = m;
  if (auto* x = std::get_if<camera::Cahvor<double>>(&out.params)) apply_rho0(*x, rho0);
  if (auto* x = std::get_if<camera::Cahvore<double>>(&out.params)) apply_rho0(*x, rho0);
  return out;
}

std::optional<FitResult> fit_model(const std::vector<Vec3d>& p, const std::vector<Vec2d>& q,
                                   int width, int height, const FitOptions& options,
                                   std::string* error) {
  if (p.size() != q.size()) {
    set_error(error, "point counts differ");
    return std::nullopt;
  }
  const int dof = options.kind == ModelKind::cahv      ? 10
                  : options.kind == ModelKind::cahvor ? 16
                                                      : 19;
  if (2 * static_cast<int>(p.size()) <= dof + 2 || p.size() < 6) {
    set_error(error, "too few points: " + std::to_string(p.size()));
    return std::nullopt;
  }
  if (!all_finite(p, q)) {
    set_error(error, "non-finite input point");
    return std::nullopt;
  }
  if (!(options.huber_px > 0)) {
    set_error(error, "huber_px must be positive");
    return std::nullopt;
  }
  const std::optional<camera::Cahv<double>> lin = linear_cahv(p, q);
  if (!lin) {
    set_error(error, "linear CAHV estimate failed (degenerate or coplanar points)");
    return std::nullopt;
  }

  State s;
  s.kind = options.kind;
  s.type = options.cahvore_type;
  s.parameter = options.cahvore_parameter;
  lin->to_params(s.x.data());
  for (int i = 0; i < 3; ++i) s.x[12 + i] = lin->a[i];  // O = A, R = 0, E = 0
  const int n = static_cast<int>(p.size());
  std::vector<int> use(static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) use[static_cast<size_t>(i)] = i;
  for (int i = 0; i < n; ++i) {
    if (!s.project(p[i])) {
      set_error(error, "a point does not project through the linear start model");
      return std::nullopt;
    }
  }

  std::array<bool, kNumBlocks> free{true, true, true, true, false, false, false};
  std::vector<std::array<bool, kNumBlocks>> stages{free};
  if (s.kind != ModelKind::cahv) {
    free[kO] = free[kR] = true;
    stages.push_back(free);
  }
  if (s.kind == ModelKind::cahvore) {
    free[kE] = true;
    stages.push_back(free);
  }

  FitResult res;
  res.iterations = 0;
  StageOutcome last;
  for (const auto& st : stages) {
    last = solve_stage(s, p, q, use, st, options, nullptr);
    res.iterations += last.iterations;
    if (!last.usable) {
      set_error(error, "solve failed: " + last.message);
      return std::nullopt;
    }
  }
  // Outliers of the robust fit; drop them and solve the last stage again.
  for (int i = 0; i < n; ++i) {
    const std::optional<Vec2d> x = s.project(p[i]);
    if (!x || (*x - q[i]).norm() > 3 * options.huber_px) res.outliers.push_back(i);
  }
  use.clear();
  for (int i = 0, k = 0; i < n; ++i) {
    if (k < static_cast<int>(res.outliers.size()) && res.outliers[k] == i) {
      ++k;
    } else {
      use.push_back(i);
    }
  }
  if (2 * static_cast<int>(use.size()) <= dof + 2) {
    set_error(error, "too few inliers: " + std::to_string(use.size()));
    return std::nullopt;
  }
  Eigen::MatrixXd cov;
  last = solve_stage(s, p, q, use, stages.back(), options, &cov);
  res.iterations += last.iterations;
  if (!last.usable) {
    set_error(error, "solve failed: " + last.message);
    return std::nullopt;
  }
  res.converged = last.converged;
  // Keep the unit vectors exactly unit.
  for (const int b : {1, 4}) {
    Eigen::Map<Vec3d> u(s.block(b));
    u.normalize();
  }

  Eigen::Vector2d sum2 = Eigen::Vector2d::Zero();
  for (const int i : use) {
    const std::optional<Vec2d> x = s.project(p[i]);
    if (!x) {
      set_error(error, "an inlier does not project through the fitted model");
      return std::nullopt;
    }
    const Vec2d r = *x - q[i];
    sum2 += r.cwiseProduct(r);
    res.max_residual_px = std::max(res.max_residual_px, r.norm());
  }
  const double m = static_cast<double>(use.size());
  res.residual_rms_px = (sum2 / m).cwiseSqrt();
  int free_dof = dof;
  for (const int k : options.fixed) {
    if (k >= 0 && k < 3 * s.num_blocks()) --free_dof;  // approximate for A/O components
  }
  if (options.fix_rho0 && s.kind != ModelKind::cahv) --free_dof;
  const double variance = (sum2[0] + sum2[1]) / std::max(1.0, 2 * m - std::max(0, free_dof));
  const int np = s.kind == ModelKind::cahv ? 12 : s.kind == ModelKind::cahvor ? 18 : 21;
  res.covariance = variance * cov.topLeftCorner(np, np);

  res.model.params = s.params();
  res.model.width = width;
  res.model.height = height;
  res.model.covariance = res.covariance;
  return res;
}

namespace {

// A board dot through the board's pose (angle-axis w, translation t) and the camera.
struct BoardDotCost {
  Vec3d pb;
  Vec2d q;
  double inv_sigma;
  int type;
  double parameter;
  bool eore;
  template <class T>
  bool operator()(T const* const* x, T* res) const {
    const Vec3<T> p = detail::board_point(x[0], pb);
    const bool ok = eore ? image_residual(cahvore_of(x[1], x[2], x[3], x[4], x[5], x[6], x[7], type, parameter), p, q, res)
                         : image_residual(cahvor_of(x[1], x[2], x[3], x[4], x[5], x[6]), p, q, res);
    res[0] *= T(inv_sigma);
    res[1] *= T(inv_sigma);
    return ok;
  }
};

}  // namespace

std::optional<std::vector<BoardFitResult>> fit_models_with_boards(const std::vector<BoardFitCamera>& cameras,
                                                                   const std::vector<BoardPrior>& boards, std::string* error) {
  if (cameras.empty()) {
    set_error(error, "no camera to fit");
    return std::nullopt;
  }
  for (const auto& c : cameras) {
    const size_t n = c.dots_in_board.size();
    if (c.board_of.size() != n || c.q.size() != n) {
      set_error(error, "point counts differ");
      return std::nullopt;
    }
    for (const int b : c.board_of) {
      if (b < 0 || b >= static_cast<int>(boards.size())) {
        set_error(error, "a point's board index is out of range");
        return std::nullopt;
      }
    }
  }
  for (const auto& b : boards) {
    if (b.tapes_in_board.size() != b.tapes_in_rover.size() || b.tapes_in_board.size() < 3 || !(b.sigma_m > 0)) {
      set_error(error, "each board needs three or more measured tapes and a positive survey sigma");
      return std::nullopt;
    }
  }
  const size_t nc = cameras.size();
  // Start: each camera's fixed-point fit on the tape-fitted poses.
  std::vector<State> s(nc);
  std::vector<std::set<int>> outliers(nc);
  std::vector<double> sigma_px(nc);
  int iterations = 0;
  for (size_t c = 0; c < nc; ++c) {
    const BoardFitCamera& cam = cameras[c];
    std::vector<Vec3d> p(cam.dots_in_board.size());
    for (size_t i = 0; i < p.size(); ++i) p[i] = boards[static_cast<size_t>(cam.board_of[i])].rover_from_board * cam.dots_in_board[i];
    std::string why;
    std::optional<FitResult> start = fit_model(p, cam.q, cam.width, cam.height, cam.options, &why);
    if (!start) {
      set_error(error, (cam.name.empty() ? "" : cam.name + ": ") + why);
      return std::nullopt;
    }
    s[c].kind = cam.options.kind == ModelKind::cahvore ? ModelKind::cahvore : ModelKind::cahvor;
    s[c].type = cam.options.cahvore_type;
    s[c].parameter = cam.options.cahvore_parameter;
    std::visit([&](const auto& m) { m.to_params(s[c].x.data()); }, start->model.params);
    outliers[c].insert(start->outliers.begin(), start->outliers.end());
    // Image σ: first guess from the start's residuals (an upper bound: they also carry the
    // poses' errors), then from the joint solve's own image residuals.
    sigma_px[c] = std::max(0.01, start->residual_rms_px.norm() / std::sqrt(2.0));
    iterations += start->iterations;
  }
  // Every parameter block of the problem in one buffer, the cameras' (as State::x) and then the
  // boards' poses, so that their addresses, by which Ceres orders the covariance, keep one order.
  constexpr size_t kStateSize = std::tuple_size_v<decltype(State::x)>;
  std::vector<double> blocks_store(kStateSize * nc + 6 * boards.size());
  auto camera_x = [&](size_t c) { return blocks_store.data() + kStateSize * c; };
  auto pose_x = [&](size_t b) { return blocks_store.data() + kStateSize * nc + 6 * b; };
  for (size_t c = 0; c < nc; ++c) std::copy(s[c].x.begin(), s[c].x.end(), camera_x(c));
  for (size_t b = 0; b < boards.size(); ++b) {
    const detail::BoardPoseBlock x = detail::pose_params(boards[b].rover_from_board);
    std::copy(x.begin(), x.end(), pose_x(b));
  }
  auto pose_at = [&](size_t b) {
    detail::BoardPoseBlock x;
    std::copy(pose_x(b), pose_x(b) + 6, x.begin());
    return detail::pose_of(x);
  };

  Eigen::MatrixXd joint_cov;  // every camera's parameters, one after the other
  bool converged = false;
  for (int pass = 0; pass < 3; ++pass) {
    ceres::Problem problem;
    for (size_t c = 0; c < nc; ++c) {
      const BoardFitCamera& cam = cameras[c];
      const State& sc = s[c];
      std::vector<double*> camera_blocks;
      for (int b = 0; b < sc.num_blocks(); ++b) camera_blocks.push_back(camera_x(c) + 3 * b);
      ceres::LossFunction* loss = nullptr;  // one per camera, shared by its residuals, owned by the problem
      for (size_t i = 0; i < cam.q.size(); ++i) {
        if (outliers[c].count(static_cast<int>(i))) continue;
        if (!loss) loss = new ceres::HuberLoss(cam.options.huber_px / sigma_px[c]);
        auto* f = new ceres::DynamicAutoDiffCostFunction<BoardDotCost, 8>(new BoardDotCost{
            cam.dots_in_board[i], cam.q[i], 1.0 / sigma_px[c], sc.type, sc.parameter, sc.kind == ModelKind::cahvore});
        f->AddParameterBlock(6);
        for (int b = 0; b < sc.num_blocks(); ++b) f->AddParameterBlock(3);
        f->SetNumResiduals(2);
        std::vector<double*> blocks{pose_x(static_cast<size_t>(cam.board_of[i]))};
        blocks.insert(blocks.end(), camera_blocks.begin(), camera_blocks.end());
        problem.AddResidualBlock(f, loss, blocks);
      }
      if (!loss) {
        set_error(error, (cam.name.empty() ? "a camera" : cam.name) + " has no inlier points in the joint board solve");
        return std::nullopt;
      }
      problem.SetManifold(camera_x(c) + 3 * kA, new ceres::SphereManifold<3>());
      problem.SetManifold(camera_x(c) + 3 * kO, new ceres::SphereManifold<3>());
      if (cam.options.fix_rho0) problem.SetManifold(camera_x(c) + 3 * kR, new ceres::SubsetManifold(3, {0}));
    }
    for (size_t b = 0; b < boards.size(); ++b) {
      if (!problem.HasParameterBlock(pose_x(b))) continue;  // a board with no inlier dots
      for (size_t k = 0; k < boards[b].tapes_in_board.size(); ++k) {
        problem.AddResidualBlock(detail::TapeCost::Create(boards[b].tapes_in_board[k], boards[b].tapes_in_rover[k], boards[b].sigma_m),
                                 nullptr, pose_x(b));
      }
    }
    const ceres::Solver::Options so = detail::solver_options(cameras.front().options.max_iterations, ceres::DENSE_SCHUR, 1e-14);
    ceres::Solver::Summary summary;
    const std::vector<double> before = blocks_store;
    ceres::Solve(so, &problem, &summary);
    iterations += static_cast<int>(summary.iterations.size());
    // A second start for the first pass: every CAHVOR camera's distortion reset (O = A, R = 0).
    // A fixed-point fit on survey-placed boards can bend O and R to absorb the boards' pose
    // errors, and the joint solve can then stay in that basin (measured on a seed-2 camera-cal:
    // a Pancam at 0.10 px residuals and 1.1 px against truth from the bent start, 0.016 px and
    // 0.04 px from the reset one). The start with the lower cost of the same problem is kept; the
    // reset one only when it is lower by more than rounding, so that a fit that finds the same
    // minimum either way keeps its bytes.
    if (pass == 0 && std::any_of(s.begin(), s.end(), [](const State& sc) { return sc.kind == ModelKind::cahvor; })) {
      // In place: the problem holds the blocks' addresses.
      const std::vector<double> first = blocks_store;
      std::copy(before.begin(), before.end(), blocks_store.begin());
      for (size_t c = 0; c < nc; ++c) {
        if (s[c].kind != ModelKind::cahvor) continue;
        double* x = camera_x(c);
        std::copy(x + 3 * kA, x + 3 * kA + 3, x + 3 * kO);
        std::fill(x + 3 * kR, x + 3 * kR + 3, 0.0);
      }
      ceres::Solver::Summary reset;
      ceres::Solve(so, &problem, &reset);
      iterations += static_cast<int>(reset.iterations.size());
      if (reset.IsSolutionUsable() && reset.final_cost < summary.final_cost * (1 - 1e-6)) {
        summary = reset;
      } else {
        std::copy(first.begin(), first.end(), blocks_store.begin());
      }
    }
    converged = summary.termination_type == ceres::CONVERGENCE;
    for (size_t c = 0; c < nc; ++c) std::copy(camera_x(c), camera_x(c) + kStateSize, s[c].x.begin());
    bool finite = true;
    for (const State& sc : s) finite = finite && std::all_of(sc.x.begin(), sc.x.end(), [](double v) { return std::isfinite(v); });
    if (!summary.IsSolutionUsable() || !finite) {
      set_error(error, "joint board solve failed: " + summary.message);
      return std::nullopt;
    }
    // New σ per camera from its inlier image residuals; new outliers beyond 3 huber_px.
    bool settled = true;
    for (size_t c = 0; c < nc; ++c) {
      const BoardFitCamera& cam = cameras[c];
      double sum = 0;
      int m = 0;
      outliers[c].clear();
      for (size_t i = 0; i < cam.q.size(); ++i) {
        const auto x = s[c].project(pose_at(static_cast<size_t>(cam.board_of[i])) * cam.dots_in_board[i]);
        if (!x || (*x - cam.q[i]).norm() > 3 * cam.options.huber_px) {
          outliers[c].insert(static_cast<int>(i));
          continue;
        }
        sum += (*x - cam.q[i]).squaredNorm();
        ++m;
      }
      if (m < 10) {
        set_error(error, "too few inliers in the joint board solve" + (cam.name.empty() ? "" : " for " + cam.name));
        return std::nullopt;
      }
      const double new_sigma = std::max(1e-4, std::sqrt(sum / (2.0 * m)));
      settled = settled && std::abs(new_sigma - sigma_px[c]) < 0.05 * sigma_px[c];
      sigma_px[c] = new_sigma;
    }
    if (settled || pass == 2) {
      std::vector<std::pair<double*, int>> models;
      for (size_t c = 0; c < nc; ++c) models.emplace_back(camera_x(c), s[c].num_blocks());
      models_covariance(problem, models, &joint_cov);
      break;
    }
  }

  std::vector<geometry::Rigid3> rover_from_board;
  for (size_t b = 0; b < boards.size(); ++b) rover_from_board.push_back(pose_at(b));
  double tape2 = 0;
  int nt = 0;
  for (size_t b = 0; b < boards.size(); ++b) {
    for (size_t k = 0; k < boards[b].tapes_in_board.size(); ++k) {
      tape2 += (rover_from_board[b] * boards[b].tapes_in_board[k] - boards[b].tapes_in_rover[k]).squaredNorm();
      ++nt;
    }
  }
  std::vector<Eigen::Index> start(nc + 1, 0);
  for (size_t c = 0; c < nc; ++c) start[c + 1] = start[c] + 3 * s[c].num_blocks();
  std::vector<BoardFitResult> out(nc);
  for (size_t c = 0; c < nc; ++c) {
    const BoardFitCamera& cam = cameras[c];
    for (const int b : {kA, kO}) Eigen::Map<Vec3d>(s[c].block(b)).normalize();
    BoardFitResult& o = out[c];
    o.sigma_px = sigma_px[c];
    o.rover_from_board = rover_from_board;
    o.tape_rms_residual_m = nt ? std::sqrt(tape2 / nt) : 0;
    FitResult& r = o.fit;
    r.iterations = iterations;
    r.converged = converged;
    r.outliers.assign(outliers[c].begin(), outliers[c].end());
    Eigen::Vector2d sum2 = Eigen::Vector2d::Zero();
    int m = 0;
    for (size_t i = 0; i < cam.q.size(); ++i) {
      if (outliers[c].count(static_cast<int>(i))) continue;
      const auto x = s[c].project(rover_from_board[static_cast<size_t>(cam.board_of[i])] * cam.dots_in_board[i]);
      const Vec2d d = *x - cam.q[i];
      sum2 += d.cwiseProduct(d);
      r.max_residual_px = std::max(r.max_residual_px, d.norm());
      ++m;
    }
    r.residual_rms_px = (sum2 / m).cwiseSqrt();
    const auto block = [&](size_t a, size_t b) -> Eigen::MatrixXd {
      return joint_cov.block(start[a], start[b], start[a + 1] - start[a], start[b + 1] - start[b]);
    };
    r.covariance = block(c, c);
    for (size_t k = 0; k < nc; ++k) o.cross_covariance.push_back(block(c, k));
    r.model.params = s[c].params();
    r.model.width = cam.width;
    r.model.height = cam.height;
    r.model.covariance = r.covariance;
  }
  return out;
}

std::optional<BoardFitResult> fit_model_with_boards(const std::vector<Vec3d>& dots_in_board, const std::vector<int>& board_of,
                                                    const std::vector<Vec2d>& q, const std::vector<BoardPrior>& boards,
                                                    int width, int height, const FitOptions& options, std::string* error) {
  auto fit = fit_models_with_boards({{"", dots_in_board, board_of, q, width, height, options}}, boards, error);
  if (!fit) return std::nullopt;
  return std::move(fit->front());
}

}  // namespace mastsim::calib
