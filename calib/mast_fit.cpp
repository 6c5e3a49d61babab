#include "calib/mast_fit.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <tuple>
#include <type_traits>

#include <Eigen/Dense>
#include <opencv2/calib3d.hpp>

#include "camera/internal.hpp"
#include "camera/move.hpp"

#include "calib/board_pose.hpp"
#include "calib/ceres_util.hpp"

namespace mastsim::calib {

using camera::Mat3d;
using camera::Vec2;
using camera::Vec3;
using geometry::Mat3;
using geometry::Rigid3;

namespace {

// ψ, then the rig-pose correction (rotation vector w, translation τ; see MastFitOptions).
constexpr const char* kParamNames[12] = {"t_xm", "t_ym", "t_zm", "θ_xm", "θ_ym", "θ_zm",
                                         "rig w_x", "rig w_y", "rig w_z", "rig τ_x", "rig τ_y", "rig τ_z"};
// Reciprocal condition number of the column-scaled Jacobian below which ψ counts as unobservable.
// Structural degeneracies (one joint state, pan only) give ~1e-15; real data sets give > 1e-3.
constexpr double kMinReciprocalCondition = 1e-8;

void set_error(std::string* error, const std::string& why) {
  if (error) *error = why;
}

// ψ (6) and the rig-pose correction (6), one parameter block.
using Psi = std::array<double, 12>;

// Every parameter of a solve in one buffer: (ψ, C), then the boards' poses, then the joint
// states' corrections (pan, tilt). Ceres orders a covariance's parameter blocks by their
// addresses, so one buffer keeps that order, and the covariance to its last bit, the same in
// every run.
struct Params {
  std::vector<double> x;
  size_t num_boards = 0;
  Params(const Psi& psi, const std::vector<BoardPrior>& boards, size_t joint_states)
      : x(12 + 6 * boards.size() + 2 * joint_states, 0.0), num_boards(boards.size()) {
    set_psi(psi);
    for (size_t b = 0; b < boards.size(); ++b) {
      const detail::BoardPoseBlock p = detail::pose_params(boards[b].rover_from_board);
      std::copy(p.begin(), p.end(), pose(b));
    }
  }
  double* psi() { return x.data(); }
  const double* psi() const { return x.data(); }
  double* pose(size_t b) { return x.data() + 12 + 6 * b; }
  const double* pose(size_t b) const { return x.data() + 12 + 6 * b; }
  double* joint(size_t j) { return x.data() + 12 + 6 * num_boards + 2 * j; }
  const double* joint(size_t j) const { return x.data() + 12 + 6 * num_boards + 2 * j; }
  Psi psi_values() const {
    Psi p;
    std::copy(x.begin(), x.begin() + 12, p.begin());
    return p;
  }
  void set_psi(const Psi& p) { std::copy(p.begin(), p.end(), x.begin()); }
  Rigid3 board_pose(size_t b) const {
    detail::BoardPoseBlock p;
    std::copy(pose(b), pose(b) + 6, p.begin());
    return detail::pose_of(p);
  }
};

Psi psi_of(const rover::MastParams& m) {
  return {m.translation[0], m.translation[1], m.translation[2], m.rotation[0], m.rotation[1], m.rotation[2], 0, 0, 0, 0, 0, 0};
}

rover::MastParams mast_of(const Psi& psi, const rover::MastParams& offsets) {
  rover::MastParams m = offsets;
  m.translation = Vec3d(psi[0], psi[1], psi[2]);
  m.rotation = Vec3d(psi[3], psi[4], psi[5]);
  return m;
}

// G = mast_from_masthead(cal) · mast_from_masthead(image)⁻¹, in the mast frame.
Mat3d joint_motion(const rover::MastParams& offsets, double cal_pan, double cal_tilt, double pan,
                   double tilt) {
  return offsets.mast_from_masthead(cal_pan, cal_tilt).rotation *
         offsets.mast_from_masthead(pan, tilt).rotation.transpose();
}

// Elementary rotations of a vector, R_axis(a) v, with R_x, R_y, R_z as geometry::rot_x, rot_y, rot_z.
template <class T, class A>
Vec3<T> turn_x(const A& a, const Vec3<T>& v) {
  using std::cos;
  using std::sin;
  const A c = cos(a), s = sin(a);
  return {v[0], c * v[1] - s * v[2], s * v[1] + c * v[2]};
}
template <class T, class A>
Vec3<T> turn_y(const A& a, const Vec3<T>& v) {
  using std::cos;
  using std::sin;
  const A c = cos(a), s = sin(a);
  return {c * v[0] + s * v[2], v[1], c * v[2] - s * v[0]};
}
template <class T, class A>
Vec3<T> turn_z(const A& a, const Vec3<T>& v) {
  using std::cos;
  using std::sin;
  const A c = cos(a), s = sin(a);
  return {c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]};
}

// The residual of one observation, (project(K_o, C · (R_m G R_mᵀ (X - t) + t)) - q) / σ, for the
// parameter block (ψ, C) with C = (R(w), τ) the inverse of the rig-pose correction (identity
// when it is held); X is a fixed rover-frame point or a point on a board whose pose is a
// parameter too, and G is the joint motion at the readings or, when the joints are refined, at
// the readings plus the joint state's correction d = (d_pan, d_tilt):
//   G = Rz(pan_Ko + po) · Ry(tilt_Ko - tilt - d_tilt) · Rz(-pan - po - d_pan).
// The model pointer refers to the caller's camera, which outlives the solve.
struct MastCost {
  const camera::ModelParams* model;
  Mat3d g;  // G at the readings
  Vec3d p;  // the rover-frame point, or (board >= 0) the point in its board's frame
  Vec2d q;
  double inv_sigma;
  int board = -1;
  int joint = -1;             // the joint state whose correction G takes, or -1: G at the readings
  double gz = 0, gy = 0, gp = 0;  // G's angles at the readings: pan_Ko + po, tilt_Ko - tilt, -pan - po

  // X in the frame of K_o: C · (R_m G R_mᵀ (X - t) + t), applied as one elementary rotation of
  // the vector after another (the solver's inner loop: far cheaper in Jets than building and
  // multiplying the matrices).
  template <class T>
  Vec3<T> moved(const T* psi, const Vec3<T>& x, const T* d) const {
    const Vec3<T> t(psi[0], psi[1], psi[2]);
    Vec3<T> v = x - t;
    v = turn_z(-psi[5], turn_y(-psi[4], turn_x(-psi[3], v)));  // R_mᵀ
    if (d) {
      v = turn_z(gz, turn_y(T(gy) - d[1], turn_z(T(gp) - d[0], v)));
    } else {
      const Vec3<T> w = v;
      for (int r = 0; r < 3; ++r) v[r] = g(r, 0) * w[0] + g(r, 1) * w[1] + g(r, 2) * w[2];
    }
    const Vec3<T> y = turn_x(psi[3], turn_y(psi[4], turn_z(psi[5], v))) + t;  // R_m, then + t
    Vec3<T> z;
    ceres::AngleAxisRotatePoint(psi + 6, y.data(), z.data());
    return z + Vec3<T>(psi[9], psi[10], psi[11]);
  }
  template <class T>
  bool residual(const T* psi, const Vec3<T>& x, const T* d, T* res) const {
    const Vec3<T> y = moved(psi, x, d);
    return std::visit(
        [&](const auto& m) {
          const std::optional<Vec2<T>> r = camera::project(m.template cast<T>(), y);
          if (!r) return false;
          res[0] = ((*r)[0] - T(q[0])) * T(inv_sigma);
          res[1] = ((*r)[1] - T(q[1])) * T(inv_sigma);
          return true;
        },
        *model);
  }
  // X at the parameters x.
  Vec3d point(const Params& x) const { return board < 0 ? p : detail::board_point(x.pose(static_cast<size_t>(board)), p); }
  // The joint correction at x, or null when G is at the readings.
  const double* correction(const Params& x) const { return joint < 0 ? nullptr : x.joint(static_cast<size_t>(joint)); }
  // The whitened residual at x, or no value when the point has no image.
  std::optional<Vec2d> eval(const Params& x) const {
    Vec2d r;
    if (!residual(x.psi(), point(x), correction(x), r.data())) return std::nullopt;
    return r;
  }
  // Adds the residual to the problem: on (ψ, C), on the board's pose for a board point, and on
  // the joint state's correction when the joints are refined.
  ceres::ResidualBlockId add_to(ceres::Problem& problem, ceres::LossFunction* loss, Params& x) const;
};

// The four parameter layouts of an observation: (ψ, C), then its board's pose when it is on a
// board, then its joint state's correction when the joints are refined.
struct FixedPointCost {
  MastCost c;
  template <class T>
  bool operator()(const T* psi, T* res) const {
    return c.residual(psi, Vec3<T>(c.p.cast<T>()), static_cast<const T*>(nullptr), res);
  }
};
struct BoardPointCost {
  MastCost c;
  template <class T>
  bool operator()(const T* psi, const T* pose, T* res) const {
    return c.residual(psi, detail::board_point(pose, c.p), static_cast<const T*>(nullptr), res);
  }
};
struct FixedPointJointCost {
  MastCost c;
  template <class T>
  bool operator()(const T* psi, const T* d, T* res) const {
    return c.residual(psi, Vec3<T>(c.p.cast<T>()), d, res);
  }
};
struct BoardPointJointCost {
  MastCost c;
  template <class T>
  bool operator()(const T* psi, const T* pose, const T* d, T* res) const {
    return c.residual(psi, detail::board_point(pose, c.p), d, res);
  }
};

// A joint state's readings as a measurement: d / σ per axis.
struct JointPriorCost {
  double inv_pan, inv_tilt;
  template <class T>
  bool operator()(const T* d, T* res) const {
    res[0] = d[0] * inv_pan;
    res[1] = d[1] * inv_tilt;
    return true;
  }
};

ceres::ResidualBlockId MastCost::add_to(ceres::Problem& problem, ceres::LossFunction* loss, Params& x) const {
  const auto b = static_cast<size_t>(board);
  const auto j = static_cast<size_t>(joint);
  if (board < 0 && joint < 0) {
    return problem.AddResidualBlock(new ceres::AutoDiffCostFunction<FixedPointCost, 2, 12>(new FixedPointCost{*this}), loss,
                                    x.psi());
  }
  if (joint < 0) {
    return problem.AddResidualBlock(new ceres::AutoDiffCostFunction<BoardPointCost, 2, 12, 6>(new BoardPointCost{*this}), loss,
                                    x.psi(), x.pose(b));
  }
  if (board < 0) {
    return problem.AddResidualBlock(new ceres::AutoDiffCostFunction<FixedPointJointCost, 2, 12, 2>(new FixedPointJointCost{*this}),
                                    loss, x.psi(), x.joint(j));
  }
  return problem.AddResidualBlock(new ceres::AutoDiffCostFunction<BoardPointJointCost, 2, 12, 6, 2>(new BoardPointJointCost{*this}),
                                  loss, x.psi(), x.pose(b), x.joint(j));
}

// With refine_joints, observations with a joint state take its correction.
std::vector<MastCost> make_costs(const std::vector<MastCamera>& cameras,
                                 const std::vector<MastObservation>& obs,
                                 const rover::MastParams& offsets, bool refine_joints) {
  std::vector<MastCost> costs;
  costs.reserve(obs.size());
  for (const MastObservation& o : obs) {
    const MastCamera& c = cameras[static_cast<size_t>(o.camera)];
    costs.push_back({&c.model_in_rover.params, joint_motion(offsets, c.cal_pan, c.cal_tilt, o.pan, o.tilt),
                     o.board >= 0 ? o.p_in_board : o.p_in_rover, o.q, 1.0 / o.sigma_px, o.board,
                     refine_joints ? o.joint_state : -1, c.cal_pan + offsets.pan_offset, c.cal_tilt - o.tilt,
                     -o.pan - offsets.pan_offset});
  }
  return costs;
}

// A model of the same kind as `m` with scalar type T and parameters k (file order).
template <class T>
camera::Cahv<T> with_params(const camera::Cahv<double>&, const T* k) {
  return camera::Cahv<T>::from_params(k);
}
template <class T>
camera::Cahvor<T> with_params(const camera::Cahvor<double>&, const T* k) {
  return camera::Cahvor<T>::from_params(k);
}
template <class T>
camera::Cahvore<T> with_params(const camera::Cahvore<double>& m, const T* k) {
  return camera::Cahvore<T>::from_params(k, m.type, m.parameter);
}

// d(whitened residual)/d(K_o parameters in file order) of one observation at ψ (2 x 12, 18 or 21);
// no value when the point has no image.
std::optional<Eigen::MatrixXd> residual_by_model(const MastCost& c, const Params& params) {
  const Vec3d y = c.moved(params.psi(), c.point(params), c.correction(params));
  return std::visit(
      [&](const auto& m) -> std::optional<Eigen::MatrixXd> {
        constexpr int n = std::decay_t<decltype(m)>::kNumParams;
        using J = ceres::Jet<double, n>;
        std::array<double, n> x{};
        m.to_params(x.data());
        std::array<J, n> k;
        for (int i = 0; i < n; ++i) k[static_cast<size_t>(i)] = J(x[static_cast<size_t>(i)], i);
        const auto q = camera::project(with_params(m, k.data()), Vec3<J>(y.cast<J>()));
        if (!q) return std::nullopt;
        Eigen::MatrixXd out(2, n);
        out.row(0) = (*q)[0].v.transpose() * c.inv_sigma;
        out.row(1) = (*q)[1].v.transpose() * c.inv_sigma;
        return out;
      },
      *c.model);
}

// Median whitened residual norm at ψ; points without an image count as infinitely far.
double median_residual(const std::vector<MastCost>& costs, const Params& x) {
  std::vector<double> r;
  r.reserve(costs.size());
  for (const MastCost& c : costs) {
    const std::optional<Vec2d> e = c.eval(x);
    r.push_back(e ? e->norm() : std::numeric_limits<double>::infinity());
  }
  if (r.empty()) return std::numeric_limits<double>::infinity();
  std::nth_element(r.begin(), r.begin() + static_cast<long>(r.size() / 2), r.end());
  return r[r.size() / 2];
}

Psi angles_of(const Mat3d& r) {
  // R = Rx(a) Ry(b) Rz(c): R02 = sin b, R12 = -sin a cos b, R22 = cos a cos b,
  // R01 = -cos b sin c, R00 = cos b cos c.
  Psi out{};
  out[4] = std::asin(std::clamp(r(0, 2), -1.0, 1.0));
  out[3] = std::atan2(-r(1, 2), r(2, 2));
  out[5] = std::atan2(-r(0, 1), r(0, 0));
  return out;
}

struct Final {
  Eigen::Matrix<double, 12, 12> covariance = Eigen::Matrix<double, 12, 12>::Zero();  // ambient, held rows zero
  // Whitened residuals (the images' in `use` order, then the tapes', then the joint priors') by
  // free parameters ((ψ, C), then the poses of the boards in the problem, then the corrections of
  // the joint states in it, each in index order).
  Eigen::MatrixXd jacobian;
  std::string degenerate;  // non-empty: ψ is not observable, and why
  int boards = 0;          // board poses in the problem
  int tapes = 0;           // tape residuals (3 each)
  double tape2 = 0;        // their whitened sum of squares
  int joints = 0;          // joint corrections in the problem (2 parameters and 2 prior residuals each)
  double joint2 = 0;       // the priors' whitened sum of squares
};

struct StageOutcome {
  bool usable = false;
  bool converged = false;
  int iterations = 0;
  std::string message;
};

// Free parameter indices of (ψ, C), in order.
std::vector<int> free_params(int params, bool rig) {
  std::vector<int> out = params == 4 ? std::vector<int>{0, 1, 2, 5} : std::vector<int>{0, 1, 2, 3, 4, 5};
  if (rig) {
    for (int i = 6; i < 12; ++i) out.push_back(i);
  }
  return out;
}

// The held ones.
std::vector<int> held_params(int params, bool rig) {
  const std::vector<int> free = free_params(params, rig);
  std::vector<int> out;
  for (int i = 0; i < 12; ++i) {
    if (std::find(free.begin(), free.end(), i) == free.end()) out.push_back(i);
  }
  return out;
}

// The Jacobian of the whitened residuals (no loss function) by the free parameters of `blocks`,
// rows in the order of `residuals`.
std::optional<Eigen::MatrixXd> jacobian_of(ceres::Problem& problem, const std::vector<double*>& blocks,
                                           const std::vector<ceres::ResidualBlockId>& residuals) {
  ceres::Problem::EvaluateOptions eo;
  eo.apply_loss_function = false;
  eo.parameter_blocks = blocks;
  eo.residual_blocks = residuals;
  ceres::CRSMatrix crs;
  double cost = 0;
  if (!problem.Evaluate(eo, &cost, nullptr, nullptr, &crs)) return std::nullopt;
  Eigen::MatrixXd j = Eigen::MatrixXd::Zero(crs.num_rows, crs.num_cols);
  for (int r = 0; r < crs.num_rows; ++r) {
    for (int k = crs.rows[static_cast<size_t>(r)]; k < crs.rows[static_cast<size_t>(r) + 1]; ++k) {
      j(r, crs.cols[static_cast<size_t>(k)]) = crs.values[static_cast<size_t>(k)];
    }
  }
  if (!j.allFinite()) return std::nullopt;
  return j;
}

// Observability of ψ from the Jacobian (free parameters of (ψ, C), then `boards` board poses,
// then `joints` joint corrections): empty when fine, else a description of the free direction.
std::string observability(Eigen::MatrixXd j, int params, bool rig, int boards, int joints) {
  std::vector<std::string> names;
  for (const int i : free_params(params, rig)) names.push_back(kParamNames[i]);
  for (int b = 0; b < boards; ++b) {
    for (const char* c : {"w_x", "w_y", "w_z", "t_x", "t_y", "t_z"}) names.push_back("board " + std::to_string(b) + " " + c);
  }
  for (int k = 0; k < joints; ++k) {
    for (const char* c : {"pan", "tilt"}) names.push_back("joint state " + std::to_string(k) + " " + c);
  }
  const int n = static_cast<int>(names.size());
  if (j.cols() != n) return "unexpected Jacobian size";
  const Eigen::VectorXd norms = j.colwise().norm().transpose();
  // A metre or a radian of any parameter moving no point by a micro-pixel: no information.
  if (!(norms.maxCoeff() > 1e-6)) {
    return "the observations carry no information on the mast parameters";
  }
  for (int c = 0; c < n; ++c) {
    if (norms[c] > 0) j.col(c) /= norms[c];
  }
  if (j.rows() < n) {
    return "the mast parameters are not observable from these observations (" + std::to_string(j.rows()) +
           " residuals for " + std::to_string(n) + " parameters)";
  }
  // J = Q R: R (n x n) has J's singular values and right singular vectors, at a fraction of the
  // cost of an SVD of the tall J.
  const Eigen::HouseholderQR<Eigen::MatrixXd> qr(j);
  const Eigen::MatrixXd r = qr.matrixQR().topRows(n).triangularView<Eigen::Upper>();
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(r, Eigen::ComputeFullV);
  const Eigen::VectorXd sv = svd.singularValues();
  const double rcond = sv[n - 1] / sv[0];
  if (rcond >= kMinReciprocalCondition) return {};
  int rank = 0;
  for (int c = 0; c < n; ++c) rank += sv[c] > kMinReciprocalCondition * sv[0] ? 1 : 0;
  std::string dir;
  const Eigen::VectorXd v = svd.matrixV().col(n - 1);
  for (int c = 0; c < n; ++c) {
    if (std::abs(v[c]) > 0.3) {
      dir += (dir.empty() ? "" : ", ") + names[static_cast<size_t>(c)];
    }
  }
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.1e", rcond);
  return "the mast parameters are not observable from these observations (Jacobian rank " +
         std::to_string(rank) + " of " + std::to_string(n) + ", reciprocal condition " + buf +
         "; free direction mainly " + dir +
         "): use images at several pan and tilt angles away from the calibration joints";
}

// Ceres' relative tolerances (function; gradient; step ×10): the solves before the last only
// settle the outliers and σ, and the last one starts at their solution. 1e-12 of a cost of
// thousands of whitened residuals leaves the parameters within 1e-4 σ of the minimum.
constexpr double kStageTolerance = 1e-10;
constexpr double kFinalTolerance = 1e-12;

// One Levenberg-Marquardt solve of ψ over the observations in `use`. With `final`, also the
// observability test and the (unscaled) covariance at the solution.
StageOutcome solve_stage(Params& x, const std::vector<MastCost>& costs, const std::vector<int>& use,
                         const std::vector<BoardPrior>& boards, size_t joint_states, const MastFitOptions& opt,
                         Final* final) {
  ceres::Problem problem;
  // Huber at huber_px pixels: huber_px/σ on the whitened residual. One loss per σ, shared; the
  // problem owns them.
  std::map<double, ceres::LossFunction*> losses;
  std::vector<ceres::ResidualBlockId> ids;
  for (const int i : use) {
    const MastCost& c = costs[static_cast<size_t>(i)];
    ceres::LossFunction*& loss = losses[c.inv_sigma];
    if (!loss) loss = new ceres::HuberLoss(opt.huber_px * c.inv_sigma);
    ids.push_back(c.add_to(problem, loss, x));
  }
  // The survey's prior on every board that has points in the solve.
  std::vector<double*> blocks{x.psi()};
  int tapes = 0;
  for (size_t b = 0; b < boards.size(); ++b) {
    if (!problem.HasParameterBlock(x.pose(b))) continue;
    blocks.push_back(x.pose(b));
    for (size_t k = 0; k < boards[b].tapes_in_board.size(); ++k) {
      ids.push_back(problem.AddResidualBlock(
          detail::TapeCost::Create(boards[b].tapes_in_board[k], boards[b].tapes_in_rover[k], boards[b].sigma_m), nullptr, x.pose(b)));
      ++tapes;
    }
  }
  // The readings' prior on every joint state that has points in the solve.
  int joints = 0;
  for (size_t k = 0; k < joint_states; ++k) {
    if (!problem.HasParameterBlock(x.joint(k))) continue;
    blocks.push_back(x.joint(k));
    ids.push_back(problem.AddResidualBlock(new ceres::AutoDiffCostFunction<JointPriorCost, 2, 2>(new JointPriorCost{
                                               1.0 / opt.joint_sigma_pan, 1.0 / opt.joint_sigma_tilt}),
                                           nullptr, x.joint(k)));
    ++joints;
  }
  if (const std::vector<int> held = held_params(opt.params, opt.refine_rig_pose); !held.empty()) {
    problem.SetManifold(x.psi(), new ceres::SubsetManifold(12, held));
  }

  ceres::Solver::Options so =
      detail::solver_options(opt.max_iterations, blocks.size() > 1 ? ceres::DENSE_SCHUR : ceres::DENSE_QR,
                             final ? kFinalTolerance : kStageTolerance);
  so.max_num_consecutive_invalid_steps = 20;
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);

  StageOutcome out;
  // Near the minimum of a far-from-linear fit (the 4-parameter model on a tilted mast) a step can
  // move a point off a camera's image; Ceres then stops with "invalid steps" but keeps the last
  // accepted ψ, which is what we want.
  const bool stopped_at_invalid = summary.termination_type == ceres::FAILURE && summary.iterations.size() > 1 &&
                                  std::isfinite(summary.final_cost);
  out.usable = (summary.IsSolutionUsable() || stopped_at_invalid) &&
               std::all_of(x.x.begin(), x.x.end(), [](double v) { return std::isfinite(v); });
  out.converged = summary.termination_type == ceres::CONVERGENCE;
  out.iterations = static_cast<int>(summary.iterations.size());
  out.message = summary.message;
  if (!out.usable || !final) return out;

  const std::optional<Eigen::MatrixXd> j = jacobian_of(problem, blocks, ids);
  if (!j) {
    final->degenerate = "Jacobian evaluation failed";
    return out;
  }
  final->jacobian = *j;
  final->boards = static_cast<int>(blocks.size()) - 1 - joints;
  final->tapes = tapes;
  final->joints = joints;
  // The whitened sums of squares at the solution of the tapes and of the joint priors.
  const auto sum_of_squares = [&](std::vector<ceres::ResidualBlockId>::const_iterator from, int count) {
    if (count == 0) return 0.0;
    ceres::Problem::EvaluateOptions eo;
    eo.apply_loss_function = false;
    eo.residual_blocks.assign(from, from + count);
    double cost = 0;
    return problem.Evaluate(eo, &cost, nullptr, nullptr, nullptr) ? 2 * cost : 0.0;
  };
  final->tape2 = sum_of_squares(ids.cend() - joints - tapes, tapes);
  final->joint2 = sum_of_squares(ids.cend() - joints, joints);
  final->degenerate = observability(*j, opt.params, opt.refine_rig_pose, final->boards, joints);
  if (!final->degenerate.empty()) return out;
  ceres::Covariance::Options co;
  co.algorithm_type = ceres::DENSE_SVD;
  co.apply_loss_function = false;  // the plain least-squares covariance of the inliers
  co.num_threads = 1;
  ceres::Covariance cov(co);
  const std::vector<std::pair<const double*, const double*>> pairs{{x.psi(), x.psi()}};
  if (!cov.Compute(pairs, &problem)) {
    final->degenerate = "covariance computation failed (rank-deficient problem)";
    return out;
  }
  Eigen::Matrix<double, 12, 12, Eigen::RowMajor> c;
  cov.GetCovarianceBlock(x.psi(), x.psi(), c.data());
  final->covariance = c;
  return out;
}

// The input's checks; with `boards` null, the observations' board fields are not used and not checked.
std::string check_input(const std::vector<MastCamera>& cameras, const std::vector<MastObservation>& obs,
                        const std::vector<BoardPrior>* boards) {
  if (cameras.empty()) return "no cameras";
  if (obs.empty()) return "no observations";
  for (size_t k = 0; k < cameras.size(); ++k) {
    const MastCamera& c = cameras[k];
    if (!std::isfinite(c.cal_pan) || !std::isfinite(c.cal_tilt)) {
      return "camera " + std::to_string(k) + " ('" + c.name + "'): non-finite calibration joints";
    }
  }
  for (size_t i = 0; i < obs.size(); ++i) {
    const MastObservation& o = obs[i];
    const std::string at = "observation " + std::to_string(i) + ": ";
    if (o.camera < 0 || o.camera >= static_cast<int>(cameras.size())) {
      return at + "camera index " + std::to_string(o.camera) + " out of range (" +
             std::to_string(cameras.size()) + " cameras)";
    }
    if (!std::isfinite(o.pan) || !std::isfinite(o.tilt) || !o.p_in_rover.allFinite() ||
        !o.q.allFinite()) {
      return at + "non-finite value";
    }
    if (!(o.sigma_px > 0) || !std::isfinite(o.sigma_px)) return at + "sigma_px must be positive";
    if (boards && o.board >= static_cast<int>(boards->size())) {
      return at + "board index " + std::to_string(o.board) + " out of range (" + std::to_string(boards->size()) + " boards)";
    }
    if (boards && o.board >= 0 && !o.p_in_board.allFinite()) return at + "non-finite value";
  }
  for (size_t b = 0; boards && b < boards->size(); ++b) {
    const BoardPrior& p = (*boards)[b];
    if (p.tapes_in_board.size() != p.tapes_in_rover.size() || p.tapes_in_board.size() < 3 || !(p.sigma_m > 0)) {
      return "board " + std::to_string(b) + ": needs three or more measured tapes and a positive survey sigma";
    }
  }
  return {};
}

}  // namespace

std::optional<rover::MastParams> mast_closed_form(const std::vector<MastCamera>& cameras,
                                                  const std::vector<MastObservation>& obs,
                                                  const rover::MastParams& offsets, int params,
                                                  std::string* error) {
  if (const std::string bad = check_input(cameras, obs, nullptr); !bad.empty()) {
    set_error(error, bad);
    return std::nullopt;
  }
  // Images: observations sharing camera and joints.
  std::map<std::tuple<int, double, double>, std::vector<int>> images;
  for (size_t i = 0; i < obs.size(); ++i) {
    images[{obs[i].camera, obs[i].pan, obs[i].tilt}].push_back(static_cast<int>(i));
  }
  std::vector<Vec3d> r_g, r_e;    // rotation vectors of G (mast frame) and E (rover frame)
  std::vector<Rigid3> motions;    // E
  for (const auto& [key, members] : images) {
    const auto& [cam, pan, tilt] = key;
    const MastCamera& c = cameras[static_cast<size_t>(cam)];
    const Mat3d g = joint_motion(offsets, c.cal_pan, c.cal_tilt, pan, tilt);
    const Eigen::AngleAxisd g_aa(g);
    if (members.size() < 6 || g_aa.angle() < 0.02) continue;
    // Normalised image coordinates of the K_o rays in its camera frame (x right, y down, z along A).
    const camera::PinholeKRt krt =
        camera::krt_from_cahv(camera::Cahv<double>{c.model_in_rover.c(), c.model_in_rover.a(),
                                                   c.model_in_rover.h(), c.model_in_rover.v()});
    const double focal = krt.k(0, 0);
    std::vector<cv::Point3d> x3;
    std::vector<cv::Point2d> x2;
    std::vector<double> sigma;
    Vec3d centroid = Vec3d::Zero();
    for (const int i : members) centroid += obs[static_cast<size_t>(i)].p_in_rover;
    centroid /= static_cast<double>(members.size());
    for (const int i : members) {
      const MastObservation& o = obs[static_cast<size_t>(i)];
      const std::optional<camera::Ray> ray = camera::unproject(c.model_in_rover, o.q);
      if (!ray) continue;
      const Vec3d u = krt.r * ray->direction;
      if (!(u[2] > 1e-6)) continue;
      const Vec3d x = o.p_in_rover - centroid;
      x3.emplace_back(x[0], x[1], x[2]);
      x2.emplace_back(u[0] / u[2], u[1] / u[2]);
      sigma.push_back(o.sigma_px);
    }
    if (x3.size() < 6) continue;
    const cv::Mat eye = cv::Mat::eye(3, 3, CV_64F);
    cv::Mat rvec, tvec;
    bool ok = false;
    for (int pass = 0; pass < 2; ++pass) {
      try {
        ok = cv::solvePnP(x3, x2, eye, cv::noArray(), rvec, tvec, false, cv::SOLVEPNP_SQPNP);
        if (ok) cv::solvePnPRefineLM(x3, x2, eye, cv::noArray(), rvec, tvec);
      } catch (const cv::Exception&) {  // degenerate point sets (e.g. collinear dots)
        ok = false;
      }
      if (!ok) break;
      if (pass == 1) break;
      // Drop the points far off this pose (whitened pixels) and solve once more.
      std::vector<cv::Point2d> back;
      cv::projectPoints(x3, rvec, tvec, eye, cv::noArray(), back);
      std::vector<double> r(x3.size());
      for (size_t k = 0; k < x3.size(); ++k) {
        r[k] = focal * std::hypot(back[k].x - x2[k].x, back[k].y - x2[k].y) / sigma[k];
      }
      std::vector<double> sorted = r;
      std::nth_element(sorted.begin(), sorted.begin() + static_cast<long>(sorted.size() / 2), sorted.end());
      const double limit = std::max(5 * sorted[sorted.size() / 2], 1.0);
      size_t keep = 0;
      for (size_t k = 0; k < x3.size(); ++k) {
        if (r[k] > limit) continue;
        x3[keep] = x3[k];
        x2[keep] = x2[k];
        sigma[keep] = sigma[k];
        ++keep;
      }
      if (keep == x3.size() || keep < 6) break;
      x3.resize(keep);
      x2.resize(keep);
      sigma.resize(keep);
    }
    if (!ok) continue;
    Eigen::Vector3d rv(rvec.at<double>(0), rvec.at<double>(1), rvec.at<double>(2));
    Eigen::Vector3d tv(tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2));
    if (!rv.allFinite() || !tv.allFinite()) continue;
    // p_cam = R_p (X - centroid) + t_p = R_cam (E X - C)  =>  E = (R_camᵀ R_p, R_camᵀ (t_p - R_p centroid) + C).
    const Mat3d rp = geometry::rotation_from_vector(rv);
    const Rigid3 e{krt.r.transpose() * rp,
                   krt.r.transpose() * (tv - rp * centroid) + c.model_in_rover.c()};
    const Eigen::AngleAxisd e_aa(e.rotation);
    r_g.push_back(g_aa.angle() * g_aa.axis());
    r_e.push_back(e_aa.angle() * e_aa.axis());
    motions.push_back(e);
  }
  if (motions.size() < 2) {
    set_error(error, "closed-form start: fewer than two images with 6 or more points away from "
                     "the calibration joints");
    return std::nullopt;
  }
  // Kabsch: R_m minimising Σ |r_E - R_m r_G|².
  Mat3d h = Mat3d::Zero();
  for (size_t k = 0; k < r_g.size(); ++k) h += r_g[k] * r_e[k].transpose();
  const Eigen::JacobiSVD<Mat3d> svd(h, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Vector3d s = svd.singularValues();
  if (!(s[1] > 1e-3 * s[0])) {
    set_error(error, "closed-form start: the joint motions all turn about one axis (vary both pan "
                     "and tilt)");
    return std::nullopt;
  }
  Mat3d d = Mat3d::Identity();
  d(2, 2) = (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0 ? -1 : 1;
  const Mat3d rm = svd.matrixV() * d * svd.matrixU().transpose();
  // t: (I - R_E) t = t_E for every motion.
  Mat3d ata = Mat3d::Zero();
  Vec3d atb = Vec3d::Zero();
  for (const Rigid3& e : motions) {
    const Mat3d a = Mat3d::Identity() - e.rotation;
    ata += a.transpose() * a;
    atb += a.transpose() * e.translation;
  }
  const Eigen::SelfAdjointEigenSolver<Mat3d> eig(ata);
  if (!(eig.eigenvalues()[0] > 1e-6 * eig.eigenvalues()[2])) {
    set_error(error, "closed-form start: the mast position is not determined by the joint motions");
    return std::nullopt;
  }
  const Vec3d t = eig.eigenvectors() *
                  (eig.eigenvectors().transpose() * atb).cwiseQuotient(eig.eigenvalues());
  Psi psi = angles_of(rm);
  psi[0] = t[0];
  psi[1] = t[1];
  psi[2] = t[2];
  if (params == 4) psi[3] = psi[4] = 0;
  if (!std::all_of(psi.begin(), psi.end(), [](double v) { return std::isfinite(v); })) {
    set_error(error, "closed-form start: non-finite result");
    return std::nullopt;
  }
  return mast_of(psi, offsets);
}

std::optional<MastFitResult> fit_mast(const std::vector<MastCamera>& cameras,
                                      const std::vector<MastObservation>& obs,
                                      const MastFitOptions& options, std::string* error) {
  // Every point fixed where p_in_rover puts it: board indices, if any, are not used here.
  std::vector<MastObservation> fixed = obs;
  for (MastObservation& o : fixed) o.board = -1;
  return fit_mast(cameras, fixed, {}, options, error);
}

std::optional<MastFitResult> fit_mast(const std::vector<MastCamera>& cameras,
                                      const std::vector<MastObservation>& obs,
                                      const std::vector<BoardPrior>& boards,
                                      const MastFitOptions& options, std::string* error) {
  if (const std::string bad = check_input(cameras, obs, &boards); !bad.empty()) {
    set_error(error, bad);
    return std::nullopt;
  }
  if (options.params != 4 && options.params != 6) {
    set_error(error, "params must be 4 or 6, not " + std::to_string(options.params));
    return std::nullopt;
  }
  if (!(options.huber_px > 0)) {
    set_error(error, "huber_px must be positive");
    return std::nullopt;
  }
  if (!options.start.translation.allFinite() || !options.start.rotation.allFinite() ||
      !std::isfinite(options.start.pan_offset) || !std::isfinite(options.start.tilt_offset)) {
    set_error(error, "non-finite start");
    return std::nullopt;
  }
  const bool refine_joints = options.joint_sigma_pan > 0 || options.joint_sigma_tilt > 0;
  if (refine_joints && !(options.joint_sigma_pan > 0 && options.joint_sigma_tilt > 0 &&
                         std::isfinite(options.joint_sigma_pan) && std::isfinite(options.joint_sigma_tilt))) {
    set_error(error, "joint_sigma_pan and joint_sigma_tilt must both be positive to refine the joints");
    return std::nullopt;
  }
  // The joint states: observations of one state must share its readings.
  size_t joint_states = 0;
  if (refine_joints) {
    std::map<int, std::pair<double, double>> readings;
    for (size_t i = 0; i < obs.size(); ++i) {
      const MastObservation& o = obs[i];
      if (o.joint_state < 0) continue;
      if (o.joint_state >= static_cast<int>(obs.size())) {
        set_error(error, "observation " + std::to_string(i) + ": joint state " + std::to_string(o.joint_state) +
                             " out of range (at most one per observation)");
        return std::nullopt;
      }
      const auto [it, fresh] = readings.try_emplace(o.joint_state, o.pan, o.tilt);
      if (!fresh && (it->second.first != o.pan || it->second.second != o.tilt)) {
        set_error(error, "observation " + std::to_string(i) + ": joint state " + std::to_string(o.joint_state) +
                             " has other readings in an earlier observation");
        return std::nullopt;
      }
      joint_states = std::max(joint_states, static_cast<size_t>(o.joint_state) + 1);
    }
  }
  const rover::MastParams& offsets = options.start;
  const int n_free = options.params + (options.refine_rig_pose ? 6 : 0);
  std::vector<MastCost> costs = make_costs(cameras, obs, offsets, refine_joints);
  const int n = static_cast<int>(obs.size());
  double largest_motion = 0;
  for (const MastCost& c : costs) largest_motion = std::max(largest_motion, Eigen::AngleAxisd(c.g).angle());
  if (!(largest_motion > 1e-9)) {
    set_error(error, "the observations carry no information on the mast parameters: every image "
                     "is at its camera's calibration joints");
    return std::nullopt;
  }

  // Start: the given values, or the closed form when its median residual is smaller.
  MastFitResult res;
  Psi psi = psi_of(options.start);
  if (options.params == 4) psi[3] = psi[4] = 0;
  Params x(psi, boards, joint_states);  // the boards at their surveyed poses, the joints at their readings
  res.start = "given";
  if (options.closed_form_start) {
    if (const auto cf = mast_closed_form(cameras, obs, offsets, options.params)) {
      Params alt = x;
      alt.set_psi(psi_of(*cf));
      if (median_residual(costs, alt) < median_residual(costs, x)) {
        x = alt;
        res.start = "closed-form";
      }
    }
  }

  // Robust solve over the observations that have an image at the start.
  std::vector<int> use;
  for (int i = 0; i < n; ++i) {
    if (costs[static_cast<size_t>(i)].eval(x)) use.push_back(i);
  }
  if (2 * use.size() < static_cast<size_t>(n) || 2 * static_cast<int>(use.size()) <= n_free) {
    set_error(error, "the start leaves " + std::to_string(n - static_cast<int>(use.size())) +
                         " of " + std::to_string(n) + " points without an image");
    return std::nullopt;
  }
  StageOutcome st = solve_stage(x, costs, use, boards, joint_states, options, nullptr);
  res.iterations += st.iterations;
  if (!st.usable) {
    set_error(error, "solve failed: " + st.message);
    return std::nullopt;
  }

  // Outliers of the robust fit; the inliers are solved again. With boards or joints as parameters
  // (whose priors have their own σ), each camera's image σ is first estimated from its inliers
  // (the given σ scaled by their whitened rms), and the outliers and σ are settled over three
  // solves.
  const size_t nc = cameras.size();
  std::vector<double> sigma_scale(nc, 1.0);
  const bool estimate_sigma = !boards.empty() || refine_joints;
  const int passes = estimate_sigma ? 3 : 1;
  Final fin;
  for (int pass = 0; pass < passes; ++pass) {
    use.clear();
    res.outliers.clear();
    std::vector<double> sum2(nc, 0.0);
    std::vector<int> count(nc, 0);
    for (int i = 0; i < n; ++i) {
      const MastCost& c = costs[static_cast<size_t>(i)];
      const std::optional<Vec2d> r = c.eval(x);
      if (!r || r->norm() / c.inv_sigma > 3 * options.huber_px) {
        res.outliers.push_back(i);
      } else {
        use.push_back(i);
        const auto k = static_cast<size_t>(obs[static_cast<size_t>(i)].camera);
        sum2[k] += r->squaredNorm();
        ++count[k];
      }
    }
    if (2 * static_cast<int>(use.size()) <= n_free) {
      set_error(error, "too few inliers: " + std::to_string(use.size()));
      return std::nullopt;
    }
    if (estimate_sigma) {
      for (size_t k = 0; k < nc; ++k) {
        if (count[k] == 0) continue;
        // Floor: 1e-3 of the given σ, so that noise-free data cannot make the weights infinite.
        const double scale = std::max(1e-3, std::sqrt(sum2[k] / (2.0 * count[k])));
        sigma_scale[k] *= scale;
        for (size_t i = 0; i < costs.size(); ++i) {
          if (obs[i].camera == static_cast<int>(k)) costs[i].inv_sigma /= scale;
        }
      }
    }
    st = solve_stage(x, costs, use, boards, joint_states, options, pass + 1 == passes ? &fin : nullptr);
    res.iterations += st.iterations;
    if (!st.usable) {
      set_error(error, "solve failed: " + st.message);
      return std::nullopt;
    }
  }
  if (!fin.degenerate.empty()) {
    set_error(error, fin.degenerate);
    return std::nullopt;
  }
  res.converged = st.converged;

  // Residual statistics (pixels per camera; whitened for the variance factor).
  std::vector<Eigen::Vector2d> sum2(nc, Eigen::Vector2d::Zero());
  res.residual_max_px.assign(nc, 0.0);
  res.num_inliers.assign(nc, 0);
  double white2 = 0;
  for (const int i : use) {
    const MastObservation& o = obs[static_cast<size_t>(i)];
    const std::optional<Vec2d> r = costs[static_cast<size_t>(i)].eval(x);
    if (!r) {
      set_error(error, "an inlier has no image at the solution");
      return std::nullopt;
    }
    const Vec2d px = *r / costs[static_cast<size_t>(i)].inv_sigma;
    const auto k = static_cast<size_t>(o.camera);
    sum2[k] += px.cwiseProduct(px);
    res.residual_max_px[k] = std::max(res.residual_max_px[k], px.norm());
    ++res.num_inliers[k];
    white2 += r->squaredNorm();
  }
  res.residual_rms_px.resize(nc);
  for (size_t k = 0; k < nc; ++k) {
    res.residual_rms_px[k] =
        res.num_inliers[k] > 0 ? Eigen::Vector2d((sum2[k] / res.num_inliers[k]).cwiseSqrt())
                               : Eigen::Vector2d::Zero();
  }
  // Degrees of freedom: image, tape and joint-prior residuals less (ψ, C), the boards' poses and
  // the joint corrections (as many as their priors).
  const double variance = (white2 + fin.tape2 + fin.joint2) /
                          static_cast<double>(2 * static_cast<int>(use.size()) + 3 * fin.tapes - n_free - 6 * fin.boards);
  res.sigma0 = std::sqrt(variance);
  res.covariance = variance * fin.covariance.topLeftCorner<6, 6>();
  // K_o's own uncertainty, to first order: ψ moves by D δK with D = -(JᵀJ)⁻¹ JᵀJ_K per camera.
  res.covariance_total = res.covariance;
  {
    const std::vector<int> idx = free_params(options.params, options.refine_rig_pose);
    const Eigen::MatrixXd& jp = fin.jacobian;
    const Eigen::MatrixXd ainv = (jp.transpose() * jp).inverse();
    Eigen::MatrixXd added = Eigen::MatrixXd::Zero(jp.cols(), jp.cols());
    for (size_t k = 0; k < nc; ++k) {
      const camera::CameraModel& m = cameras[k].model_in_rover;
      if (!m.covariance || m.covariance->rows() != m.num_params() || !m.covariance->allFinite()) {
        continue;
      }
      Eigen::MatrixXd b = Eigen::MatrixXd::Zero(jp.cols(), m.num_params());
      for (size_t row = 0; row < use.size(); ++row) {
        const size_t i = static_cast<size_t>(use[row]);
        if (obs[i].camera != static_cast<int>(k)) continue;
        const std::optional<Eigen::MatrixXd> jk = residual_by_model(costs[i], x);
        if (!jk) continue;
        b += jp.middleRows(static_cast<Eigen::Index>(2 * row), 2).transpose() * *jk;
      }
      const Eigen::MatrixXd d = -ainv * b;
      added += d * *m.covariance * d.transpose();
    }
    for (size_t a = 0; a < idx.size() && idx[a] < 6; ++a) {
      for (size_t c = 0; c < idx.size() && idx[c] < 6; ++c) {
        res.covariance_total(idx[a], idx[c]) +=
            added(static_cast<Eigen::Index>(a), static_cast<Eigen::Index>(c));
      }
    }
  }
  if (!res.covariance.allFinite() || !res.covariance_total.allFinite()) {
    set_error(error, "non-finite covariance");
    return std::nullopt;
  }

  psi = x.psi_values();
  res.mast = mast_of(psi, offsets);
  {
    Rigid3 c_inv;  // C = (R(w), τ) maps points to the frame of K_o; the models move by C⁻¹
    ceres::AngleAxisToRotationMatrix(psi.data() + 6, ceres::ColumnMajorAdapter3x3(c_inv.rotation.data()));
    c_inv.translation = Vec3d(psi[9], psi[10], psi[11]);
    res.rig_correction = c_inv.inverse();
  }
  res.sigma_px.resize(nc);
  for (size_t k = 0; k < nc; ++k) {
    const auto first = std::find_if(obs.begin(), obs.end(), [&](const MastObservation& o) { return o.camera == static_cast<int>(k); });
    res.sigma_px[k] = first == obs.end() ? 0.0 : first->sigma_px * sigma_scale[k];
  }
  double tape2 = 0;
  int tapes = 0;
  for (size_t b = 0; b < boards.size(); ++b) {
    res.rover_from_board.push_back(x.board_pose(b));
    for (size_t k = 0; k < boards[b].tapes_in_board.size(); ++k) {
      tape2 += (res.rover_from_board.back() * boards[b].tapes_in_board[k] - boards[b].tapes_in_rover[k]).squaredNorm();
      ++tapes;
    }
  }
  res.tape_rms_residual_m = tapes ? std::sqrt(tape2 / tapes) : 0;
  for (size_t k = 0; k < joint_states; ++k) res.joint_correction.emplace_back(x.joint(k)[0], x.joint(k)[1]);
  res.model_in_masthead.reserve(nc);
  for (const MastCamera& c : cameras) {
    res.model_in_masthead.push_back(camera::move_model(camera::move_model(c.model_in_rover, res.rig_correction),
                                                       res.mast.rover_from_masthead(c.cal_pan, c.cal_tilt).inverse()));
  }
  return res;
}

rover::Rig fitted_rig(const std::vector<MastCamera>& cameras, const MastFitResult& result) {
  rover::Rig rig;
  rig.mast = result.mast;
  for (size_t k = 0; k < cameras.size() && k < result.model_in_masthead.size(); ++k) {
    rig.cameras.push_back({cameras[k].name, rover::Mount::masthead, result.model_in_masthead[k]});
  }
  return rig;
}

}  // namespace mastsim::calib
