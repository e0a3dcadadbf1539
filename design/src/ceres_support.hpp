#pragma once
// covop's one Ceres wrapper (as nlopt_driver.hpp is NLopt's): every least-squares solve of
// the design library (growth_fit.cpp, identify.cpp, subspace.cpp) states its settings in a
// CeresSettings, runs through solve_least_squares, and reports Ceres' termination as a
// Summary's. Internal to the design library.
#include <optional>

#include <ceres/ceres.h>

#include "covop/core/summary.hpp"

namespace covop::design::internal {

/// What a solve asks of Ceres' Levenberg-Marquardt; everything else is Ceres' default,
/// silent and single-threaded (covop's parallelism is across solves, not inside one).
struct CeresSettings {
  ceres::LinearSolverType linear_solver = ceres::DENSE_QR;
  int max_iterations = 50;
  /// The three stopping tolerances (each solve names its own in tolerances.hpp).
  double function_tolerance = 0;
  double gradient_tolerance = 0;
  double parameter_tolerance = 0;
  /// Unset: Ceres' default (1e4). The largest Ceres allows (1e16) makes the first step the
  /// Gauss-Newton one, for problems that are (nearly) linear or badly scaled.
  std::optional<double> initial_trust_region_radius;
};

/// Ceres' options for `settings`.
inline ceres::Solver::Options ceres_options(const CeresSettings& settings) {
  ceres::Solver::Options options;
  options.linear_solver_type = settings.linear_solver;
  options.max_num_iterations = settings.max_iterations;
  options.function_tolerance = settings.function_tolerance;
  options.gradient_tolerance = settings.gradient_tolerance;
  options.parameter_tolerance = settings.parameter_tolerance;
  if (settings.initial_trust_region_radius) options.initial_trust_region_radius = *settings.initial_trust_region_radius;
  options.logging_type = ceres::SILENT;
  options.minimizer_progress_to_stdout = false;
  options.num_threads = 1;
  return options;
}

/// Solves `problem` (again from its current parameters when called twice).
inline ceres::Solver::Summary solve_least_squares(ceres::Problem& problem, const CeresSettings& settings) {
  ceres::Solver::Summary summary;
  ceres::Solve(ceres_options(settings), &problem, &summary);
  return summary;
}

/// CONVERGENCE, USER_SUCCESS -> converged; NO_CONVERGENCE -> max_iterations; FAILURE,
/// USER_FAILURE -> numerical_failure.
inline Termination termination_from_ceres(ceres::TerminationType type) {
  switch (type) {
    case ceres::CONVERGENCE:
    case ceres::USER_SUCCESS: return Termination::kConverged;
    case ceres::NO_CONVERGENCE: return Termination::kMaxIterations;
    case ceres::FAILURE:
    case ceres::USER_FAILURE: return Termination::kNumericalFailure;
  }
  return Termination::kNumericalFailure;
}

/// Levenberg-Marquardt steps taken, accepted or not (a Summary's iterations).
inline int steps_taken(const ceres::Solver::Summary& summary) {
  return summary.num_successful_steps + summary.num_unsuccessful_steps;
}

}  // namespace covop::design::internal
