#include "calib/mast_fit.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <memory>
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
// states' corrections (pan, tilt), then (when the models are refined) each camera's K_o in file
// order. Ceres orders a covariance's parameter blocks by their addresses, so one buffer keeps
// that order, and the covariance to its last bit, the same in every run.
struct Params {
  std::vector<double> x;
  size_t num_boards = 0;
  std::vector<size_t> model_start;  // per camera, when the models are refined
  Params(const Psi& psi, const std::vector<BoardPrior>& boards, size_t joint_states,
         const std::vector<MastCamera>* models)
      : x(12 + 6 * boards.size() + 2 * joint_states, 0.0), num_boards(boards.size()) {
    set_psi(psi);
    for (size_t b = 0; b < boards.size(); ++b) {
      const detail::BoardPoseBlock p = detail::pose_params(boards[b].rover_from_board);
      std::copy(p.begin(), p.end(), pose(b));
    }
    for (size_t k = 0; models && k < models->size(); ++k) {
      const camera::CameraModel& m = (*models)[k].model_in_rover;
      model_start.push_back(x.size());
      x.resize(x.size() + static_cast<size_t>(m.num_params()));
      std::visit([&](const auto& mp) { mp.to_params(x.data() + model_start.back()); }, m.params);
    }
  }
  double* psi() { return x.data(); }
  const double* psi() const { return x.data(); }
  double* pose(size_t b) { return x.data() + 12 + 6 * b; }
  const double* pose(size_t b) const { return x.data() + 12 + 6 * b; }
  double* joint(size_t j) { return x.data() + 12 + 6 * num_boards + 2 * j; }
  const double* joint(size_t j) const { return x.data() + 12 + 6 * num_boards + 2 * j; }
  double* model(size_t k) { return x.data() + model_start[k]; }
  const double* model(size_t k) const { return x.data() + model_start[k]; }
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

// The residual of one observation, (project(K_o, C · (R_m G R_mᵀ (X - t) + t)) - q) / σ, for the
// parameter block (ψ, C) with C = (R(w), τ) the inverse of the rig-pose correction (identity
// when it is held); X is a fixed rover-frame point or a point on a board whose pose is a
// parameter too, and G is the joint motion at the readings or, when the joints are refined, at
// the readings plus the joint state's correction d = (d_pan, d_tilt):
//   G = Rz(pan_Ko + po) · Ry(tilt_Ko - tilt - d_tilt) · Rz(-pan - po - d_pan).
// K_o is the caller's camera (which outlives the solve) or, when the models are refined, of that
// kind with its parameters a block of the solve.
struct MastCost {
  const camera::ModelParams* model;
  Mat3d g;  // G at the readings
  Vec3d p;  // the rover-frame point, or (board >= 0) the point in its board's frame
  Vec2d q;
  double inv_sigma;
  int board = -1;
  int joint = -1;             // the joint state whose correction G takes, or -1: G at the readings
  int camera = -1;            // the camera whose refined model projects, or -1: *model as given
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
  // (project(m, y) - q) / σ for y in the frame of the model m.
  template <class T, class M>
  bool project_residual(const M& m, const Vec3<T>& y, T* res) const {
    const std::optional<Vec2<T>> r = camera::project(m, y);
    if (!r) return false;
    res[0] = ((*r)[0] - T(q[0])) * T(inv_sigma);
    res[1] = ((*r)[1] - T(q[1])) * T(inv_sigma);
    return true;
  }
  // The whitened residual at y (in K_o's frame) for the model of m's kind with parameters k, and
  // its derivatives by y and by k: one pass of Jets over y and k together.
  template <class M>
  bool residual_by_point_and_model(const M& m, const double* k, const Vec3d& y, double* res,
                                   Eigen::Matrix<double, 2, 3>& by_y,
                                   Eigen::Matrix<double, 2, M::kNumParams>& by_k) const {
    using K = ceres::Jet<double, 3 + M::kNumParams>;
    std::array<K, M::kNumParams> kk;
    for (int i = 0; i < M::kNumParams; ++i) kk[static_cast<size_t>(i)] = K(k[i], 3 + i);
    K r[2];
    if (!project_residual(with_params(m, kk.data()), Vec3<K>(K(y[0], 0), K(y[1], 1), K(y[2], 2)), r)) return false;
    for (int row = 0; row < 2; ++row) {
      res[row] = r[row].a;
      by_y.row(row) = r[row].v.template head<3>().transpose();
      by_k.row(row) = r[row].v.template tail<M::kNumParams>().transpose();
    }
    return true;
  }
  // The whitened residual at the blocks' values: pose null for a fixed point, d null for G at
  // the readings, k (K_o's parameters) null for *model as given; false when the point has no image.
  bool value(const double* psi, const double* pose, const double* d, const double* k, double* res) const {
    const Vec3d y = moved(psi, pose ? detail::board_point(pose, p) : p, d);
    return std::visit([&](const auto& m) { return k ? project_residual(with_params(m, k), y, res) : project_residual(m, y, res); },
                      *model);
  }
  // X at the parameters x.
  Vec3d point(const Params& x) const { return board < 0 ? p : detail::board_point(x.pose(static_cast<size_t>(board)), p); }
  // The joint correction at x, or null when G is at the readings.
  const double* correction(const Params& x) const { return joint < 0 ? nullptr : x.joint(static_cast<size_t>(joint)); }
  // K_o's parameters at x, or null when K_o is held.
  const double* model_params(const Params& x) const { return camera < 0 ? nullptr : x.model(static_cast<size_t>(camera)); }
  // The whitened residual at x, or no value when the point has no image.
  std::optional<Vec2d> eval(const Params& x) const {
    Vec2d r;
    if (!value(x.psi(), board < 0 ? nullptr : x.pose(static_cast<size_t>(board)), correction(x), model_params(x), r.data())) {
      return std::nullopt;
    }
    return r;
  }
  // Adds the residual to the problem: on (ψ, C), on the board's pose for a board point, on the
  // joint state's correction when the joints are refined and on K_o when the models are.
  ceres::ResidualBlockId add_to(ceres::Problem& problem, ceres::LossFunction* loss, Params& x) const;
};

// An observation's residual as a Ceres cost on its parameter blocks: (ψ, C), then its board's
// pose when it is on a board, then its joint state's correction when the joints are refined,
// then K_o when the models are. Its derivatives come by the chain rule from two passes of Ceres'
// Jets: the moved point y (in K_o's frame) by the blocks before K_o (20 dimensions: 12, 6, 2),
// then the projection by y and, when it is a block, K_o (3 + its 12, 18 or 21). Carrying every
// parameter through the projection instead, the solver's inner loop, costs several times more.
class ObservationCost final : public ceres::CostFunction {
 public:
  explicit ObservationCost(const MastCost& c) : c_(c) {
    set_num_residuals(2);
    std::vector<int32_t>& sizes = *mutable_parameter_block_sizes();
    sizes.push_back(12);
    if (c.board >= 0) sizes.push_back(6);
    if (c.joint >= 0) sizes.push_back(2);
    if (c.camera >= 0) sizes.push_back(std::visit([](const auto& m) { return std::decay_t<decltype(m)>::kNumParams; }, *c.model));
  }

  bool Evaluate(double const* const* b, double* res, double** jac) const override {
    size_t at = 1;
    const int pose_at = c_.board >= 0 ? static_cast<int>(at++) : -1;
    const int d_at = c_.joint >= 0 ? static_cast<int>(at++) : -1;
    const int k_at = c_.camera >= 0 ? static_cast<int>(at) : -1;
    const double* k = k_at >= 0 ? b[k_at] : nullptr;
    if (!jac) return c_.value(b[0], pose_at >= 0 ? b[pose_at] : nullptr, d_at >= 0 ? b[d_at] : nullptr, k, res);
    // y and its derivatives by ψ, C (0-11), the pose (12-17) and the joint correction (18-19).
    using J = ceres::Jet<double, 20>;
    std::array<J, 12> psi;
    std::array<J, 6> pose;
    std::array<J, 2> d;
    for (int i = 0; i < 12; ++i) psi[static_cast<size_t>(i)] = J(b[0][i], i);
    for (int i = 0; pose_at >= 0 && i < 6; ++i) pose[static_cast<size_t>(i)] = J(b[pose_at][i], 12 + i);
    for (int i = 0; d_at >= 0 && i < 2; ++i) d[static_cast<size_t>(i)] = J(b[d_at][i], 18 + i);
    const Vec3<J> x = pose_at >= 0 ? detail::board_point(pose.data(), c_.p) : Vec3<J>(c_.p.cast<J>());
    const Vec3<J> y = c_.moved(psi.data(), x, d_at >= 0 ? d.data() : nullptr);
    // The residual's derivatives by y, and by K_o when it is a block (whitened).
    Eigen::Matrix<double, 2, 3> by_y;
    const bool ok = std::visit(
        [&](const auto& m) {
          using M = std::decay_t<decltype(m)>;
          if (k) {
            Eigen::Matrix<double, 2, M::kNumParams> by_k;
            if (!c_.residual_by_point_and_model(m, k, Vec3d(y[0].a, y[1].a, y[2].a), res, by_y, by_k)) return false;
            if (jac[k_at]) {
              Eigen::Map<Eigen::Matrix<double, 2, M::kNumParams, Eigen::RowMajor>> out(jac[k_at]);
              out = by_k;
            }
          } else {
            using K = ceres::Jet<double, 3>;
            K r[2];
            if (!c_.project_residual(m.template cast<K>(), Vec3<K>(K(y[0].a, 0), K(y[1].a, 1), K(y[2].a, 2)), r)) return false;
            for (int row = 0; row < 2; ++row) {
              res[row] = r[row].a;
              by_y.row(row) = r[row].v.transpose();
            }
          }
          return true;
        },
        *c_.model);
    if (!ok) return false;
    Eigen::Matrix<double, 3, 20> y_by;
    for (int r = 0; r < 3; ++r) y_by.row(r) = y[r].v.transpose();
    const Eigen::Matrix<double, 2, 20> chained = by_y * y_by;
    const auto put = [&](int block, int from, int size) {
      if (block < 0 || !jac[block]) return;
      for (int row = 0; row < 2; ++row) {
        for (int col = 0; col < size; ++col) jac[block][row * size + col] = chained(row, from + col);
      }
    };
    put(0, 0, 12);
    put(pose_at, 12, 6);
    put(d_at, 18, 2);
    return true;
  }

 private:
  MastCost c_;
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
  std::vector<double*> blocks{x.psi()};
  if (board >= 0) blocks.push_back(x.pose(static_cast<size_t>(board)));
  if (joint >= 0) blocks.push_back(x.joint(static_cast<size_t>(joint)));
  if (camera >= 0) blocks.push_back(x.model(static_cast<size_t>(camera)));
  return problem.AddResidualBlock(new ObservationCost(*this), loss, blocks);
}

// With refine_joints, observations with a joint state take its correction; with refine_models,
// their camera's model block.
std::vector<MastCost> make_costs(const std::vector<MastCamera>& cameras,
                                 const std::vector<MastObservation>& obs,
                                 const rover::MastParams& offsets, bool refine_joints, bool refine_models) {
  std::vector<MastCost> costs;
  costs.reserve(obs.size());
  for (const MastObservation& o : obs) {
    const MastCamera& c = cameras[static_cast<size_t>(o.camera)];
    costs.push_back({&c.model_in_rover.params, joint_motion(offsets, c.cal_pan, c.cal_tilt, o.pan, o.tilt),
                     o.board >= 0 ? o.p_in_board : o.p_in_rover, o.q, 1.0 / o.sigma_px, o.board,
                     refine_joints ? o.joint_state : -1, refine_models ? o.camera : -1,
                     c.cal_pan + offsets.pan_offset, c.cal_tilt - o.tilt,
                     -o.pan - offsets.pan_offset});
  }
  return costs;
}

// d(whitened residual)/d(K_o parameters in file order) of one observation at ψ (2 x 12, 18 or 21);
// no value when the point has no image.
std::optional<Eigen::MatrixXd> residual_by_model(const MastCost& c, const Params& params) {
  const Vec3d y = c.moved(params.psi(), c.point(params), c.correction(params));  // K_o held: c.camera < 0
  return std::visit(
      [&](const auto& m) -> std::optional<Eigen::MatrixXd> {
        constexpr int n = std::decay_t<decltype(m)>::kNumParams;
        std::array<double, n> k{};
        m.to_params(k.data());
        double res[2];
        Eigen::Matrix<double, 2, 3> by_y;
        Eigen::Matrix<double, 2, n> by_k;
        if (!c.residual_by_point_and_model(m, k.data(), y, res, by_y, by_k)) return std::nullopt;
        return Eigen::MatrixXd(by_k);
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

// The manifold of a model block of n parameters (12 CAHV, 18 CAHVOR, 21 CAHVORE, file order):
// A and O unit vectors, ρ0 held.
ceres::Manifold* model_manifold(int n) {
  using E3 = ceres::EuclideanManifold<3>;
  using E6 = ceres::EuclideanManifold<6>;
  using S3 = ceres::SphereManifold<3>;
  using Rho = ceres::SubsetManifold;
  if (n == 12) return new ceres::ProductManifold<E3, S3, E6>(E3{}, S3{}, E6{});
  if (n == 18) return new ceres::ProductManifold<E3, S3, E6, S3, Rho>(E3{}, S3{}, E6{}, S3{}, Rho(3, {0}));
  return new ceres::ProductManifold<E3, S3, E6, S3, Rho, E3>(E3{}, S3{}, E6{}, S3{}, Rho(3, {0}), E3{});
}

// An orthonormal basis of a model's tangent space (its manifold's: A and O on their spheres, ρ0
// held), rows in file order, with the coordinates' names as the Jacobian's columns have them.
struct Tangent {
  Eigen::MatrixXd basis;
  std::vector<std::string> names;
};

Tangent tangent_of(const Eigen::VectorXd& k) {
  const auto n = static_cast<int>(k.size());
  std::vector<Eigen::VectorXd> cols;
  Tangent t;
  const auto axis = [&](int i, const std::string& name) {
    cols.push_back(Eigen::VectorXd::Unit(n, i));
    t.names.push_back(name);
  };
  const auto sphere = [&](int at, const std::string& name) {
    const Vec3d u = k.segment<3>(at).normalized();
    const Vec3d e1 = u.unitOrthogonal();
    const Vec3d e2 = u.cross(e1);
    for (const auto& [e, suffix] : {std::pair{e1, "1"}, std::pair{e2, "2"}}) {
      cols.push_back(Eigen::VectorXd::Zero(n));
      cols.back().segment<3>(at) = e;
      t.names.push_back(name + suffix);
    }
  };
  for (int i = 0; i < 3; ++i) axis(i, std::string("C_") + "xyz"[i]);
  sphere(3, "A_");
  for (int i = 0; i < 3; ++i) axis(6 + i, std::string("H_") + "xyz"[i]);
  for (int i = 0; i < 3; ++i) axis(9 + i, std::string("V_") + "xyz"[i]);
  if (n >= 18) {
    sphere(12, "O_");
    axis(16, "R_1");
    axis(17, "R_2");
  }
  for (int i = 18; i < n; ++i) axis(i, "E_" + std::to_string(i - 18));
  t.basis.resize(n, static_cast<Eigen::Index>(cols.size()));
  for (size_t c = 0; c < cols.size(); ++c) t.basis.col(static_cast<Eigen::Index>(c)) = cols[c];
  return t;
}

// The camera calibration's knowledge of the models, as a Gaussian: their calibrated parameters
// and their joint covariance (each model's S, and between models fitted together their
// cross-covariance; zero between the others).
struct ModelPriors {
  std::vector<Eigen::VectorXd> b;     // per camera, file order
  std::vector<Tangent> tangent;       // per camera
  std::vector<Eigen::Index> start;    // per camera: where its parameters begin in `covariance`
  Eigen::MatrixXd covariance;         // every camera's parameters, one after the other
};

// The prior on the cameras `cams` (the models of the others marginalised: their rows and
// columns dropped): the residual a (k - b) over their parameters k one after the other, with
// aᵀa = B Σ_t⁻¹ Bᵀ, B the tangent bases and Σ_t = Bᵀ Σ B (where a fit with these manifolds has a
// non-singular covariance). No value when Σ_t is not positive definite.
struct PriorFactor {
  Eigen::MatrixXd a;
  Eigen::VectorXd b;
  std::vector<int32_t> sizes;  // parameters per camera
};

std::optional<PriorFactor> prior_factor(const ModelPriors& p, const std::vector<size_t>& cams) {
  Eigen::Index n = 0, t = 0;
  for (const size_t k : cams) {
    n += p.b[k].size();
    t += p.tangent[k].basis.cols();
  }
  PriorFactor f;
  f.b.resize(n);
  Eigen::MatrixXd basis = Eigen::MatrixXd::Zero(n, t), sigma(n, n);
  Eigen::Index row = 0, col = 0;
  for (const size_t k : cams) {
    const Eigen::Index nk = p.b[k].size(), tk = p.tangent[k].basis.cols();
    f.b.segment(row, nk) = p.b[k];
    basis.block(row, col, nk, tk) = p.tangent[k].basis;
    f.sizes.push_back(static_cast<int32_t>(nk));
    Eigen::Index other = 0;
    for (const size_t j : cams) {
      const Eigen::Index nj = p.b[j].size();
      sigma.block(row, other, nk, nj) = p.covariance.block(p.start[k], p.start[j], nk, nj);
      other += nj;
    }
    row += nk;
    col += tk;
  }
  // Σ_t scaled to unit diagonal (metres, unit vectors and pixels differ by orders of magnitude),
  // then a = L⁻¹ D⁻¹ Bᵀ with L Lᵀ the scaled Σ_t.
  const Eigen::MatrixXd st = basis.transpose() * sigma * basis;
  const Eigen::VectorXd d = st.diagonal().cwiseMax(0).cwiseSqrt();
  if (!(d.minCoeff() > 0)) return std::nullopt;
  const Eigen::MatrixXd corr = d.cwiseInverse().asDiagonal() * st * d.cwiseInverse().asDiagonal();
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(corr, Eigen::EigenvaluesOnly);
  const Eigen::LLT<Eigen::MatrixXd> llt(corr);
  // Below 1e-12 the scaled covariance is singular to double precision.
  if (llt.info() != Eigen::Success || !(eig.eigenvalues()[0] > 1e-12 * eig.eigenvalues()[eig.eigenvalues().size() - 1])) {
    return std::nullopt;
  }
  f.a = llt.matrixL().solve(Eigen::MatrixXd(d.cwiseInverse().asDiagonal() * basis.transpose()));
  return f;
}

// The priors of every camera; no value, with the reason, for a model without a usable covariance
// or cross-covariances of the wrong size or not finite.
std::optional<ModelPriors> model_priors(const std::vector<MastCamera>& cameras,
                                        const std::map<std::pair<int, int>, Eigen::MatrixXd>& cross, std::string* why) {
  ModelPriors p;
  Eigen::Index n = 0;
  for (size_t k = 0; k < cameras.size(); ++k) {
    const camera::CameraModel& m = cameras[k].model_in_rover;
    const int nk = m.num_params();
    const std::string cam = "camera " + std::to_string(k) + " ('" + cameras[k].name + "'): ";
    if (!m.covariance || m.covariance->rows() != nk || m.covariance->cols() != nk || !m.covariance->allFinite()) {
      *why = cam + "cannot refine its model: it has no covariance (S) of " + std::to_string(nk) + " x " + std::to_string(nk) +
             " finite values";
      return std::nullopt;
    }
    Eigen::VectorXd b(nk);
    std::visit([&](const auto& mp) { mp.to_params(b.data()); }, m.params);
    p.tangent.push_back(tangent_of(b));
    p.b.push_back(std::move(b));
    p.start.push_back(n);
    n += nk;
  }
  p.covariance = Eigen::MatrixXd::Zero(n, n);
  for (size_t k = 0; k < cameras.size(); ++k) {
    const Eigen::Index nk = p.b[k].size();
    p.covariance.block(p.start[k], p.start[k], nk, nk) = *cameras[k].model_in_rover.covariance;
  }
  for (const auto& [pair, c] : cross) {
    const auto [i, j] = pair;
    if (i < 0 || j < 0 || i >= static_cast<int>(cameras.size()) || j >= static_cast<int>(cameras.size()) || i >= j) {
      *why = "model cross-covariance (" + std::to_string(i) + ", " + std::to_string(j) + "): needs two camera indices, the first smaller";
      return std::nullopt;
    }
    const Eigen::Index ni = p.b[static_cast<size_t>(i)].size(), nj = p.b[static_cast<size_t>(j)].size();
    if (c.rows() != ni || c.cols() != nj || !c.allFinite()) {
      *why = "model cross-covariance of '" + cameras[static_cast<size_t>(i)].name + "' and '" + cameras[static_cast<size_t>(j)].name +
             "': must be " + std::to_string(ni) + " x " + std::to_string(nj) + " finite values";
      return std::nullopt;
    }
    p.covariance.block(p.start[static_cast<size_t>(i)], p.start[static_cast<size_t>(j)], ni, nj) = c;
    p.covariance.block(p.start[static_cast<size_t>(j)], p.start[static_cast<size_t>(i)], nj, ni) = c.transpose();
  }
  for (size_t k = 0; k < cameras.size(); ++k) {
    if (!prior_factor(p, {k})) {
      *why = "camera " + std::to_string(k) + " ('" + cameras[k].name + "'): cannot refine its model: its covariance (S) is not "
             "positive definite on the model's tangent space";
      return std::nullopt;
    }
  }
  std::vector<size_t> all(cameras.size());
  for (size_t k = 0; k < all.size(); ++k) all[k] = k;
  if (!prior_factor(p, all)) {
    *why = "the models' covariances with their cross-covariances are not positive definite together";
    return std::nullopt;
  }
  return p;
}

// The prior as a Ceres cost on the models' blocks: a (k - b), linear.
class ModelPriorCost final : public ceres::CostFunction {
 public:
  explicit ModelPriorCost(PriorFactor f) : f_(std::move(f)) {
    set_num_residuals(static_cast<int>(f_.a.rows()));
    *mutable_parameter_block_sizes() = f_.sizes;
  }
  bool Evaluate(double const* const* blocks, double* res, double** jac) const override {
    Eigen::VectorXd k(f_.b.size());
    Eigen::Index at = 0;
    for (size_t i = 0; i < f_.sizes.size(); ++i) {
      k.segment(at, f_.sizes[i]) = Eigen::Map<const Eigen::VectorXd>(blocks[i], f_.sizes[i]);
      at += f_.sizes[i];
    }
    Eigen::Map<Eigen::VectorXd>(res, f_.a.rows()) = f_.a * (k - f_.b);
    at = 0;
    for (size_t i = 0; jac && i < f_.sizes.size(); ++i) {
      if (jac[i]) {
        Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(jac[i], f_.a.rows(), f_.sizes[i]) =
            f_.a.middleCols(at, f_.sizes[i]);
      }
      at += f_.sizes[i];
    }
    return true;
  }

 private:
  PriorFactor f_;
};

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
  double model2 = 0;       // the model priors' whitened sum of squares (their residuals and
                           // tangent parameters are as many)
  // Per camera whose model is refined: its covariance (ambient, file order, unscaled).
  std::map<size_t, Eigen::MatrixXd> model_covariance;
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
// then `joints` joint corrections, then the refined models' tangent coordinates): empty when
// fine, else a description of the free direction. `models`: the names of the refined models' tangent coordinates, in the columns' order. When
// observable, also the covariance (JᵀJ)⁻¹ of the columns' parameters, from the same QR of the
// column-scaled J (the columns span metres, radians, unit vectors and pixels: unscaled, JᵀJ
// of a well-determined problem can look singular to double precision).
std::string observability(Eigen::MatrixXd j, int params, bool rig, int boards, int joints,
                          const std::vector<std::string>& models, Eigen::MatrixXd* covariance) {
  std::vector<std::string> names;
  for (const int i : free_params(params, rig)) names.push_back(kParamNames[i]);
  for (int b = 0; b < boards; ++b) {
    for (const char* c : {"w_x", "w_y", "w_z", "t_x", "t_y", "t_z"}) names.push_back("board " + std::to_string(b) + " " + c);
  }
  for (int k = 0; k < joints; ++k) {
    for (const char* c : {"pan", "tilt"}) names.push_back("joint state " + std::to_string(k) + " " + c);
  }
  names.insert(names.end(), models.begin(), models.end());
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
  if (rcond >= kMinReciprocalCondition) {
    // JᵀJ = D Rᵀ R D with D the column norms: (JᵀJ)⁻¹ = D⁻¹ R⁻¹ R⁻ᵀ D⁻¹.
    const Eigen::MatrixXd r_inv = r.triangularView<Eigen::Upper>().solve(Eigen::MatrixXd::Identity(n, n));
    const Eigen::VectorXd d_inv = norms.cwiseInverse();
    *covariance = d_inv.asDiagonal() * (r_inv * r_inv.transpose()) * d_inv.asDiagonal();
    return {};
  }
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
                         const std::vector<BoardPrior>& boards, size_t joint_states,
                         const ModelPriors* model_priors, const MastFitOptions& opt, Final* final) {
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
  // The camera calibration's prior on the refined models that have points in the solve, jointly.
  int models = 0, model_blocks = 0;  // models in the solve; prior residual blocks (0 or 1)
  std::vector<size_t> model_cams;
  std::vector<std::string> model_names;
  for (size_t k = 0; model_priors && k < model_priors->b.size(); ++k) {
    if (!problem.HasParameterBlock(x.model(k))) continue;
    blocks.push_back(x.model(k));
    problem.SetManifold(x.model(k), model_manifold(static_cast<int>(model_priors->b[k].size())));
    model_cams.push_back(k);
    for (const std::string& name : model_priors->tangent[k].names) model_names.push_back("camera " + std::to_string(k) + " " + name);
    ++models;
  }
  if (!model_cams.empty()) {
    std::optional<PriorFactor> f = prior_factor(*model_priors, model_cams);
    if (!f) {  // every camera's alone and all together were checked: a subset is a marginal of those
      StageOutcome out;
      out.message = "the models' prior is not positive definite";
      return out;
    }
    std::vector<double*> mb;
    for (const size_t k : model_cams) mb.push_back(x.model(k));
    ids.push_back(problem.AddResidualBlock(new ModelPriorCost(std::move(*f)), nullptr, mb));
    model_blocks = 1;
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
  final->boards = static_cast<int>(blocks.size()) - 1 - joints - models;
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
  final->tape2 = sum_of_squares(ids.cend() - model_blocks - joints - tapes, tapes);
  final->joint2 = sum_of_squares(ids.cend() - model_blocks - joints, joints);
  final->model2 = sum_of_squares(ids.cend() - model_blocks, model_blocks);
  Eigen::MatrixXd cov;  // tangent space: the free parameters of (ψ, C), the poses, the joints, the models
  final->degenerate = observability(*j, opt.params, opt.refine_rig_pose, final->boards, joints, model_names, &cov);
  if (!final->degenerate.empty()) return out;
  if (!cov.allFinite()) {
    final->degenerate = "non-finite covariance";
    return out;
  }
  // Back to the ambient parameters: held ones of (ψ, C) get zero rows; a model's block is
  // P Σ_t Pᵀ with P its manifold's Plus Jacobian at the solution (as ceres::Covariance has it).
  const std::vector<int> free = free_params(opt.params, opt.refine_rig_pose);
  for (size_t a = 0; a < free.size(); ++a) {
    for (size_t c = 0; c < free.size(); ++c) {
      final->covariance(free[a], free[c]) = cov(static_cast<Eigen::Index>(a), static_cast<Eigen::Index>(c));
    }
  }
  Eigen::Index col = cov.rows();
  for (auto it = model_cams.rbegin(); it != model_cams.rend(); ++it) {
    const size_t k = *it;
    const int n = static_cast<int>(model_priors->b[k].size());
    const std::unique_ptr<ceres::Manifold> manifold(model_manifold(n));
    const int t = manifold->TangentSize();
    col -= t;
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> plus(n, t);
    manifold->PlusJacobian(x.model(k), plus.data());
    final->model_covariance[k] = plus * cov.block(col, col, t, t) * plus.transpose();
  }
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
      if (!fresh && !options.shared_joint_corrections && (it->second.first != o.pan || it->second.second != o.tilt)) {
        set_error(error, "observation " + std::to_string(i) + ": joint state " + std::to_string(o.joint_state) +
                             " has other readings in an earlier observation");
        return std::nullopt;
      }
      joint_states = std::max(joint_states, static_cast<size_t>(o.joint_state) + 1);
    }
  }
  // The models' priors from their calibration covariances.
  std::optional<ModelPriors> model_prior;
  if (options.refine_models) {
    std::string why;
    model_prior = model_priors(cameras, options.model_cross_covariance, &why);
    if (!model_prior) {
      set_error(error, why);
      return std::nullopt;
    }
  }
  const ModelPriors* priors_of_models = model_prior ? &*model_prior : nullptr;
  const rover::MastParams& offsets = options.start;
  const int n_free = options.params + (options.refine_rig_pose ? 6 : 0);
  std::vector<MastCost> costs = make_costs(cameras, obs, offsets, refine_joints, options.refine_models);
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
  // The boards at their surveyed poses, the joints at their readings, the models as calibrated.
  Params x(psi, boards, joint_states, options.refine_models ? &cameras : nullptr);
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
  StageOutcome st = solve_stage(x, costs, use, boards, joint_states, priors_of_models, options, nullptr);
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
  const bool estimate_sigma = !boards.empty() || refine_joints || options.refine_models;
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
    st = solve_stage(x, costs, use, boards, joint_states, priors_of_models, options, pass + 1 == passes ? &fin : nullptr);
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
  // Degrees of freedom: image, tape, joint-prior and model-prior residuals less (ψ, C), the
  // boards' poses, the joint corrections and the models' tangent coordinates (the last two as
  // many as their priors).
  const double variance = (white2 + fin.tape2 + fin.joint2 + fin.model2) /
                          static_cast<double>(2 * static_cast<int>(use.size()) + 3 * fin.tapes - n_free - 6 * fin.boards);
  res.sigma0 = std::sqrt(variance);
  res.covariance = variance * fin.covariance.topLeftCorner<6, 6>();
  // K_o's own uncertainty, to first order: ψ moves by D δK with D = -(JᵀJ)⁻¹ JᵀJ_K per camera.
  // Refined models are parameters with their priors: their part is in the covariance already.
  res.covariance_total = res.covariance;
  if (!options.refine_models) {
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
  res.model_in_rover.reserve(nc);
  res.model_in_masthead.reserve(nc);
  for (size_t k = 0; k < nc; ++k) {
    const MastCamera& c = cameras[k];
    camera::CameraModel m = c.model_in_rover;
    if (options.refine_models) {
      std::visit([&](const auto& mp) { m.params = with_params(mp, x.model(k)); }, c.model_in_rover.params);
      const auto cov = fin.model_covariance.find(k);
      if (cov != fin.model_covariance.end()) {
        m.covariance = variance * cov->second;
      } else {
        m.covariance.reset();  // no points of this camera in the solve: its model is unchanged and unknown
      }
      m.internal_covariance.reset();
    }
    res.model_in_masthead.push_back(camera::move_model(camera::move_model(m, res.rig_correction),
                                                       res.mast.rover_from_masthead(c.cal_pan, c.cal_tilt).inverse()));
    res.model_in_rover.push_back(std::move(m));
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
