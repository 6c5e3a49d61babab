#pragma once
// Internal to calib/: the Ceres headers (their warnings silenced), and the solver settings every
// fit here uses: single-threaded (results independent of the machine), silent, and run to tight
// tolerances (the noise-free tests expect recovery to ~1e-12).
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wshadow"
#pragma GCC diagnostic ignored "-Wpedantic"
#include <ceres/autodiff_cost_function.h>
#include <ceres/covariance.h>
#include <ceres/crs_matrix.h>
#include <ceres/dynamic_autodiff_cost_function.h>
#include <ceres/jet.h>
#include <ceres/loss_function.h>
#include <ceres/manifold.h>
#include <ceres/numeric_diff_cost_function.h>
#include <ceres/problem.h>
#include <ceres/rotation.h>
#include <ceres/solver.h>
#include <ceres/normal_prior.h>
#include <ceres/product_manifold.h>
#include <ceres/sphere_manifold.h>
#pragma GCC diagnostic pop

namespace mastsim::calib::detail {

// Function and gradient tolerance `tolerance`, parameter tolerance 10·tolerance.
inline ceres::Solver::Options solver_options(int max_iterations, ceres::LinearSolverType linear_solver,
                                             double tolerance = 1e-16) {
  ceres::Solver::Options so;
  so.linear_solver_type = linear_solver;
  so.max_num_iterations = max_iterations;
  so.function_tolerance = tolerance;
  so.gradient_tolerance = tolerance;
  so.parameter_tolerance = 10 * tolerance;
  so.logging_type = ceres::SILENT;
  so.minimizer_progress_to_stdout = false;
  so.num_threads = 1;
  return so;
}

}  // namespace mastsim::calib::detail
