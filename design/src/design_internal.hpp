#pragma once
// Internal to the design library: the pieces gain_design.cpp (the paper's loop) and
// network_design.cpp (any network) share: gains as NLopt vectors, starting gains, and one
// optimiser stage on a start.
#include <cstdio>
#include <functional>
#include <utility>
#include <vector>
#include <string>

#include <Eigen/LU>

#include "covop/core/linalg.hpp"
#include "covop/core/text.hpp"
#include "covop/core/types.hpp"
#include "covop/design/gain_design.hpp"
#include "covop/design/nlopt_driver.hpp"

namespace covop::design::internal {

/// "r x c", for messages about shapes.
inline std::string shape(const Matrix& M) { return std::to_string(M.rows()) + " x " + std::to_string(M.cols()); }

/// A number in a message: 12 significant digits for the designs' numbers, 6 (format_short)
/// for the solvers' diagnostics.
inline std::string format_number(double value) { return significant(value, 12); }
inline std::string format_short(double value) { return significant(value, 6); }

/// A gain as NLopt's vector (column-major) and back.
inline Vector to_vector(const Matrix& L) { return Eigen::Map<const Vector>(L.data(), L.size()); }
inline Matrix to_gain(const Vector& x, Eigen::Index m, Eigen::Index n) { return Eigen::Map<const Matrix>(x.data(), m, n); }

/// Ackermann's formula for one input: the gain placing every eigenvalue of A - B L at 0,
/// L = e_n^T C^{-1} A^n with C the controllability matrix. Empty when C is singular.
inline Matrix deadbeat_gain(const Matrix& A, const Matrix& B) {
  const Eigen::Index n = A.rows();
  if (B.cols() != 1) return {};
  Matrix C(n, n);
  Matrix column = B;
  for (Eigen::Index i = 0; i < n; ++i) {
    C.col(i) = column;
    column = A * column;
  }
  const Eigen::FullPivLU<Matrix> lu(C);
  if (!lu.isInvertible()) return {};
  Matrix power = Matrix::Identity(n, n);
  for (Eigen::Index i = 0; i < n; ++i) power = power * A;
  const Matrix last_row = lu.solve(Matrix::Identity(n, n)).row(n - 1);
  return last_row * power;
}

/// The gain on the segment from L_min (inside the ball ||A - BL||_2 <= bound) to L that is
/// closest to L and still inside (bisection on the segment, 60 halvings); L itself when it
/// is inside. `inside` says which.
inline Matrix pull_into_norm_ball(const Matrix& A, const Matrix& B, const Matrix& L_min, const Matrix& L, double bound,
                                  bool& inside) {
  double lo = 0, hi = 1;  // t: (1 - t) L_min + t L
  const auto blend = [&](double t) { return Matrix((1 - t) * L_min + t * L); };
  if (spectral_norm(A - B * L) <= bound) lo = 1;
  for (int i = 0; i < 60 && lo < 1; ++i) {
    const double mid = 0.5 * (lo + hi);
    (spectral_norm(A - B * blend(mid)) <= bound ? lo : hi) = mid;
  }
  inside = lo == 1;
  return blend(lo);
}

/// The constraint ||A - BL||_2 - bound <= 0 with its gradient (norm-constrained-lqr).
inline void add_norm_constraint(OptimizationProblem& op, const Matrix& A, const Matrix& B, double bound) {
  const Eigen::Index m = B.cols(), n = A.rows();
  op.inequality_constraints.push_back([A, B, bound, m, n](const Vector& x, Vector* g) {
    Matrix grad;
    const double s = spectral_norm_with_gradient(A, B, to_gain(x, m, n), g ? &grad : nullptr);
    if (g) *g = to_vector(grad);
    return s - bound;
  });
  op.constraint_names.push_back("||A - BL||_2 <= 1 - delta");
}

/// The min-norm objective's closed-form result as the winning start.
inline void add_min_norm_start(DesignSummary& summary, const MinNormGain& gain) {
  DesignStart start;
  start.name = "pseudo-inverse";
  start.initial_gain = start.final_gain = gain.L;
  start.initial_value = start.final_value = gain.spectral_norm;
  start.feasible = true;
  start.result = "closed form";
  summary.starts.push_back(std::move(start));
  summary.winner = "pseudo-inverse";
}

inline void add_start(DesignSummary& summary, std::string name, const Matrix& L, double value) {
  DesignStart start;
  start.name = std::move(name);
  start.initial_gain = L;
  start.initial_value = value;
  start.final_gain = L;
  start.final_value = value;
  summary.starts.push_back(std::move(start));
}

/// Runs one NLopt stage on a start, keeping the better of the start and the result.
inline void optimise_start(DesignStart& start, const OptimizationProblem& problem, const OptimizationOptions& options,
                           Eigen::Index m, Eigen::Index n) {
  const OptimizationResult r = minimize(problem, to_vector(start.final_gain), options);
  start.evaluations += r.evaluations;
  start.result += (start.result.empty() ? "" : " + ") + options.algorithm + ": " + r.nlopt_result;
  const bool improves = r.feasible && (!start.feasible || r.value < start.final_value);
  if (improves) {
    start.final_gain = to_gain(r.x, m, n);
    start.final_value = r.value;
    start.feasible = true;
  }
}

}  // namespace covop::design::internal

namespace covop::design::internal {

/// max-loss-tolerance's search over the usable gains (gain_design.hpp), shared by the
/// paper's loop and networks: maximise the tolerance over the gains with rho(A - BL) <=
/// 1 - margin and J(L) <= cost_bound.
struct UsableSearch {
  Matrix A, B;
  /// J(L) (+inf where undefined), and its gradient into `gradient` when non-null (left
  /// empty where there is none).
  std::function<double(const Matrix&, Matrix*)> cost;
  /// The tolerance (p*, the Markov region's area, t* along a path) of a gain that
  /// stabilises the loss-free loop.
  std::function<double(const Matrix&)> tolerance;
  /// The tolerance with its analytic gradient (empty where it does not exist), for a final
  /// SLSQP polish; unset: no polish.
  std::function<std::pair<double, Matrix>(const Matrix&)> tolerance_with_gradient;
  double margin = 0;      ///< rho(A - BL) <= 1 - margin
  double cost_bound = 0;  ///< J(L) <= cost_bound
  double limit = 1;       ///< once a start reaches it, the others are not run

  /// Minimised: minus the tolerance for a gain that stabilises the loss-free loop,
  /// rho(A - BL)^2 - 1 >= 0 otherwise (a slope toward stability where it is flat at 0).
  double objective(const Matrix& L) const;
  /// The constraints, <= 0 when satisfied (the cost one relative to its bound, capped for
  /// COBYLA), with their gradients when asked.
  double rho_violation(const Matrix& L, Matrix* gradient) const;
  double cost_violation(const Matrix& L, Matrix* gradient) const;
  bool usable(const Matrix& L) const;       ///< both constraints (1e-10, 1e-9 slack)
  bool stabilising(const Matrix& L) const;  ///< rho(A - BL) < 1
};

/// Adds the starting gains to summary.starts with their tolerance and usability.
void add_usable_starts(DesignSummary& summary, const UsableSearch& search,
                       const std::vector<std::pair<std::string, Matrix>>& gains);

/// Runs every start of summary.starts best first: Subplex on an extreme barrier (every
/// unusable gain scores above every usable one), COBYLA with both constraints explicit,
/// then the polish; then rescores the starts (feasible: usable and stabilising; value: the
/// tolerance of the final gain) and names the winner, the usable start of largest value
/// (ties to 1e-12 go to the start that moved least: it was already optimal), marking in
/// `constraints` which constraint it sits on (to 1e-6 relative). `progress` receives the
/// fraction of this search done. Returns false when no start is usable.
bool run_usable_search(DesignSummary& summary, const UsableSearch& search, OptimizationOptions nl,
                       const std::function<void(double)>& progress, UsableGainConstraints& constraints);

}  // namespace covop::design::internal
