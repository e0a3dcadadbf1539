#pragma once
/** \file
 * \brief The Summary every covop solver returns, and its Termination status.
 *
 * The Summary every covop solver returns (after Ceres' `Solver::Summary`).
 * Sentinel defaults mean "not run": iterations = -1, relative_residual = -1, seconds = -1.
 */
#include <string>
#include <string_view>

namespace covop {

enum class Termination {
  kNotRun,            ///< the solver was not called
  kConverged,         ///< the stopping tolerance was met
  kMaxIterations,     ///< the iteration budget ran out before the tolerance was met
  kDiverged,          ///< the iteration grew without bound (e.g. an unstable operator)
  kNoSolution,        ///< the problem has no (unique, PSD) solution, e.g. \f$\rho \ge 1\f$
  kNumericalFailure,  ///< a factorization or eigensolve failed or produced non-finite values
  /// An answer was computed, but its residual stays above the solver's tolerance (after
  /// any refinement): it is returned as an estimate, with the residual and the reason.
  kInaccurate,
};

std::string_view to_string(Termination termination);

struct Summary {
  std::string method_requested;   ///< what the caller asked for ("auto", "krylov", ...)
  std::string method_used;        ///< what actually ran
  Termination termination = Termination::kNotRun;
  std::string message;            ///< human-readable reason for the termination
  int iterations = -1;            ///< sweeps, Krylov iterations, doublings, ...; -1: not run
  double relative_residual = -1;  ///< method-specific, documented by each solver; -1: not run
  double seconds = -1;            ///< wall-clock time of the solve; -1: not run
  /// Matrix-free work, for solvers that count it (-1: not counted): applications of a
  /// second-moment operator or congruence, and Stein (Bartels-Stewart) solves.
  long operator_applications = -1;
  long stein_solves = -1;

  bool converged() const { return termination == Termination::kConverged; }
  /// One line: "krylov: converged in 14 iterations, residual 3.1e-15, 0.0021 s".
  std::string brief() const;
  /// Several lines, one field each, for reports.
  std::string full() const;
};

}  // namespace covop
