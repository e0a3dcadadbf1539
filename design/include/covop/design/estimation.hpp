#pragma once
// Kalman filtering with intermittent observations (Sinopoli, Schenato, Franceschetti,
// Poolla, Jordan & Sastry, "Kalman filtering with intermittent observations", IEEE TAC
// 2004). The plant x+ = A x + w, y = C x + v, w ~ (0, W), v ~ (0, V), V > 0; the sensor
// link delivers y_k with probability lambda (lambda = 1 - p, i.i.d.). The filter's error
// covariance follows the random Riccati recursion
//     P_{k+1} = A P_k A^T + W - gamma_k A P_k C^T (C P_k C^T + V)^{-1} C P_k A^T,
// whose mean obeys no linear equation. What is known, and what covop reports:
//   - a critical arrival probability lambda_c with E[P_k] bounded for every P_0 iff
//     lambda > lambda_c, bracketed by lambda_min = 1 - 1/rho(A)^2 <= lambda_c <= lambda_bar,
//     lambda_bar the smallest lambda at which the modified algebraic Riccati equation (MARE)
//         X = A X A^T + W - lambda A X C^T (C X C^T + V)^{-1} C X A^T
//     has a solution (its iteration from X = 0 converges); both are bounds, not values;
//   - lambda_c itself where a theorem gives it: A Schur (lambda_c = 0), a scalar plant and
//     C invertible (Sinopoli et al. 2004: lambda_c = lambda_min), and the non-degenerate
//     systems of Mo & Sinopoli ("Kalman filtering with intermittent observations: tail
//     distribution and critical value", IEEE TAC 2012: lambda_c = lambda_min) — among them
//     every detectable system with one unstable eigenvalue;
//   - for lambda above the bounds, S <= lim E[P_k] <= X with S = (1 - lambda) A S A^T + W
//     (the lower bound, Sinopoli et al.) and X the MARE's fixed point (the upper bound).
// The MARE is the modified Riccati equation of control (design/riccati.hpp) of the dual
// system (A^T, C^T) with weights (W, V) and loss probability 1 - lambda, which is how it
// is solved here.
#include <optional>
#include <string>
#include <utility>

#include "covop/core/summary.hpp"
#include "covop/core/types.hpp"

namespace covop::design {

struct CriticalArrival {
  /// lambda_min = max(0, 1 - 1/rho(A)^2): below it E[P_k] diverges (a necessary bound).
  double lower = 0;
  /// The MARE's critical value, bracketed: at `upper` the MARE iteration converges (a
  /// fixed point with relative residual upper_residual), at upper_bracket.first it
  /// diverges. E[P_k] is bounded for every lambda > upper (a sufficient bound).
  double upper = 1;
  std::pair<double, double> upper_bracket{0, 1};  ///< {diverges, converges}
  double upper_residual = -1;                     ///< the fixed point's ||X - g(X)|| / ||X||
  /// lambda_c where a theorem gives it (then `theorem` names it), else nullopt and
  /// `reason` says why not.
  std::optional<double> exact;
  std::string theorem, reason;
  /// The MARE bisection: method, steps, termination (kMaxIterations when a probe stayed
  /// undecided: the bracket is then wider than asked).
  Summary summary;
};

/// (A, C) detectable and V > 0 are the setting of the bounds (std::invalid_argument on
/// mismatched shapes). `relative_width`: of the MARE bracket.
CriticalArrival critical_arrival_probability(const Matrix& A, const Matrix& C, double relative_width = 1e-6);

/// Whether (A, C) is non-degenerate in the sense of Mo & Sinopoli on its unstable part:
/// A diagonalizable on the eigenvalues with |lambda| >= 1 and, for every group of them of
/// equal modulus (an equiblock), C times their eigenvectors of full column rank (one-step
/// observable). nullopt when A's unstable eigenvectors are too ill-conditioned to decide.
std::optional<bool> non_degenerate(const Matrix& A, const Matrix& C);

struct ExpectedCovarianceBounds {
  std::optional<Matrix> lower;  ///< S = (1 - lambda) A S A^T + W; nullopt when (1 - lambda) rho(A)^2 >= 1
  std::optional<Matrix> upper;  ///< the MARE fixed point; nullopt when the MARE has none at lambda
  Summary lower_summary, upper_summary;
};

/// The bounds S <= lim E[P_k] <= X at arrival probability lambda in [0, 1]. W PSD, V PD
/// (std::invalid_argument otherwise).
ExpectedCovarianceBounds expected_covariance_bounds(const Matrix& A, const Matrix& C, const Matrix& W, const Matrix& V,
                                                    double lambda);

}  // namespace covop::design
