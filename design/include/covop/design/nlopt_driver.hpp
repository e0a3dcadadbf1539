#pragma once
// NLopt, wrapped once (after Drake's nlopt_solver.cc). Every
// nlopt::result and every exception NLopt or a callback throws maps onto an
// OptimizationResult with a Summary; after the optimiser stops, the constraints are
// re-evaluated at the returned point, whatever NLopt's result says.
#include <functional>
#include <string>
#include <vector>

#include "covop/core/summary.hpp"
#include "covop/core/types.hpp"

namespace covop::design {

/// f(x, gradient): the value at x; when `gradient` is non-null, writes df/dx into it
/// (already sized). Return +infinity where f is undefined (e.g. an unstable gain): the
/// driver hands NLopt a large finite penalty instead (1e30, zero gradient), and the
/// re-check after the stop reports the point as undefined.
using ScalarFunction = std::function<double(const Vector& x, Vector* gradient)>;

struct OptimizationProblem {
  int dimension = 0;
  ScalarFunction objective;          ///< minimised
  std::vector<ScalarFunction> inequality_constraints;  ///< c_i(x) <= 0
  std::vector<std::string> constraint_names;           ///< for messages, same length
};

struct OptimizationOptions {
  /// NLopt's name without the NLOPT_ prefix: "LD_SLSQP", "LD_MMA", "LN_COBYLA",
  /// "LN_SBPLX", "LN_NELDERMEAD", "LN_BOBYQA", ...
  std::string algorithm = "LD_SLSQP";
  double xtol_rel = 1e-10;
  double ftol_rel = 1e-14;
  int max_evaluations = 5000;
  double max_seconds = 60;
  /// NLopt's constraint tolerance, and the re-check's: c_i(x) <= constraint_tolerance.
  double constraint_tolerance = 1e-10;
  /// Initial step for derivative-free algorithms (relative to max(1, |x0|_inf)).
  double initial_step = 0.05;
  void validate() const;  ///< std::invalid_argument naming the field
};

struct OptimizationResult {
  Vector x;                  ///< the best point NLopt returned (also after failures)
  double value = 0;          ///< objective at x (re-evaluated)
  std::string nlopt_result;  ///< "XTOL_REACHED", "ROUNDOFF_LIMITED", "FORCED_STOP: <why>", ...
  int evaluations = 0;       ///< objective evaluations
  bool feasible = false;     ///< every constraint re-checked at x and value finite
  double max_violation = 0;  ///< max_i c_i(x) (<= 0 when feasible)
  /// method_used: the algorithm; iterations: evaluations; termination: kConverged for a
  /// tolerance stop at a feasible point, kMaxIterations for MAXEVAL/MAXTIME,
  /// kNumericalFailure for ROUNDOFF_LIMITED/FAILURE/exceptions, kNoSolution when the
  /// returned point violates a constraint. message says which and why.
  Summary summary;
};

/// Runs NLopt from x0 (size = problem.dimension). Never throws for NLopt failures; throws
/// std::invalid_argument for a malformed problem (sizes, unknown algorithm).
OptimizationResult minimize(const OptimizationProblem& problem, const Vector& x0,
                            const OptimizationOptions& options = {});

/// Central finite differences of f at x with step h (relative to max(1, |x_i|)), for
/// checking analytic gradients.
Vector finite_difference_gradient(const ScalarFunction& f, const Vector& x, double h = 1e-6);

}  // namespace covop::design
