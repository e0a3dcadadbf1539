#pragma once
/** \file
 * \brief NLopt, wrapped once: OptimizationProblem in, OptimizationResult with a Summary out,
 * constraints re-checked at the returned point.
 *
 * NLopt, wrapped once (after Drake's `nlopt_solver.cc`). Every
 * `nlopt::result` and every exception NLopt or a callback throws maps onto an
 * OptimizationResult with a Summary; after the optimiser stops, the constraints are
 * re-evaluated at the returned point, whatever NLopt's result says.
 */
#include <functional>
#include <string>
#include <vector>

#include "covop/core/summary.hpp"
#include "covop/core/types.hpp"
#include "covop/design/tolerances.hpp"

namespace covop::design {

/// `f(x, gradient)`: the value at \f$x\f$; when `gradient` is non-null, writes \f$df/dx\f$ into
/// it (already sized). Return \f$+\infty\f$ where \f$f\f$ is undefined (e.g. an unstable gain):
/// the driver hands NLopt a large finite penalty instead (\f$10^{30}\f$, zero gradient), and the
/// re-check after the stop reports the point as undefined.
using ScalarFunction = std::function<double(const Vector& x, Vector* gradient)>;

struct OptimizationProblem {
  int dimension = 0;
  ScalarFunction objective;          ///< minimised
  std::vector<ScalarFunction> inequality_constraints;  ///< \f$c_i(x) \le 0\f$
  std::vector<std::string> constraint_names;           ///< for messages, same length
};

struct OptimizationOptions {
  /// NLopt's name without the NLOPT_ prefix: "LD_SLSQP", "LD_MMA", "LN_COBYLA",
  /// "LN_SBPLX", "LN_NELDERMEAD", "LN_BOBYQA", ...
  std::string algorithm = "LD_SLSQP";
  double xtol_rel = kNloptXtolRel;
  double ftol_rel = kNloptFtolRel;
  int max_evaluations = 5000;
  double max_seconds = 60;
  /// NLopt's constraint tolerance, and the re-check's: \f$c_i(x) \le\f$ constraint_tolerance.
  double constraint_tolerance = kNloptConstraintTolerance;
  /// Initial step for derivative-free algorithms (relative to \f$\max(1, \|x_0\|_\infty)\f$).
  double initial_step = 0.05;
  void validate() const;  ///< InputError "Struct.member: rule, got value" (covop::option_error)
};

struct OptimizationResult {
  Vector x;                  ///< the best point NLopt returned (also after failures)
  double value = 0;          ///< objective at x (re-evaluated)
  std::string nlopt_result;  ///< "XTOL_REACHED", "ROUNDOFF_LIMITED", "FORCED_STOP: <why>", ...
  int evaluations = 0;       ///< objective evaluations
  bool feasible = false;     ///< every constraint re-checked at x and value finite
  double max_violation = 0;  ///< \f$\max_i c_i(x)\f$ (\f$\le 0\f$ when feasible)
  /// method_used: the algorithm; iterations: evaluations; termination: kConverged for a
  /// tolerance stop at a feasible point, kMaxIterations for MAXEVAL/MAXTIME,
  /// kNumericalFailure for ROUNDOFF_LIMITED/FAILURE/exceptions, kNoSolution when the
  /// returned point violates a constraint. message says which and why.
  Summary summary;
};

/// Runs NLopt from \f$x_0\f$ (size = problem.dimension). Never throws for NLopt failures; throws
/// std::invalid_argument for a malformed problem (sizes, unknown algorithm).
OptimizationResult minimize(const OptimizationProblem& problem, const Vector& x0,
                            const OptimizationOptions& options = {});

/// Central finite differences of \f$f\f$ at \f$x\f$ with step \f$h\f$ (relative to
/// \f$\max(1, |x_i|)\f$), for
/// checking analytic gradients.
Vector finite_difference_gradient(const ScalarFunction& f, const Vector& x, double h = kFiniteDifferenceStep);

}  // namespace covop::design
