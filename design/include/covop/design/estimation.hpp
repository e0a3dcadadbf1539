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
#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "covop/core/network.hpp"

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

/// The same bounds after k steps from P_0 (not only in the limit): E[P_k] lies between
/// S_k and X_k with S_{k+1} = (1 - lambda) A S_k A^T + W and X_{k+1} = A X_k A^T + W -
/// lambda A X_k C^T (C X_k C^T + V)^{-1} C X_k A^T, S_0 = X_0 = P_0 (E[P_{k+1}] >= (1 - lambda)
/// A E[P_k] A^T + W because the correction never removes more than A P A^T; <= the MARE map
/// of E[P_k] because that map is concave and increasing: Jensen). Shapes as above, k >= 0.
struct TransientCovarianceBounds {
  Matrix lower, upper;
};
TransientCovarianceBounds expected_covariance_bounds_at(const Matrix& A, const Matrix& C, const Matrix& W,
                                                        const Matrix& V, const Matrix& P0, double lambda, int k);

/// Plain Monte Carlo of the random Riccati recursion P_{k+1} above from P_0, the arrivals
/// gamma_k drawn from the sensor link's loss process (its chain state s_0 ~ initial,
/// gamma_k = 1 with probability 1 - loss(s_k), then s_{k+1} ~ transition(s_k, .)).
/// Counter-based: path t uses Philox stream t of `seed` (counter 0: s_0; 2k + 1: gamma_k;
/// 2k + 2: s_{k+1}), so the result is the same bits for any `threads`. At each step of
/// `record` (increasing, in 1..steps): the mean of tr P_k with its standard error, the
/// median and the fraction of paths with tr P_k > threshold (the distribution's tail, which
/// matters more than the mean when E[(tr P_k)^2] is infinite).
struct RiccatiMonteCarlo {
  std::vector<int> k;
  std::vector<double> mean, standard_error, median, exceedance;
  /// At the last recorded step: the 5%, 25%, 50%, 75% and 95% quantiles of tr P_k (the
  /// order statistic at floor(q (N - 1))).
  std::vector<double> final_quantiles;
  bool diverged = false;  ///< some path left the double range
  double diverged_fraction = 0;  ///< of the paths, at the last recorded step
  double seconds = 0;
};
RiccatiMonteCarlo random_riccati_monte_carlo(const Matrix& A, const Matrix& C, const Matrix& W, const Matrix& V,
                                             const Matrix& P0, const SwitchProcess& arrivals, int steps,
                                             int trajectories, std::uint64_t seed, int threads,
                                             const std::vector<int>& record, double threshold);

/// Whether E[(tr P_k)^2] grows without bound: runs of r losses multiply P by A^r (.) A^rT,
/// so it does when the chance of staying in losing states times rho(A)^4 reaches 1 — for
/// i.i.d. arrivals (1 - lambda) rho(A)^4 >= 1. Evaluated as the spectral radius of
/// rho(A)^4 D_loss T restricted to losses (D_loss = diag(loss)), exact for i.i.d. links.
bool riccati_second_moment_infinite(const Matrix& A, const SwitchProcess& arrivals);

}  // namespace covop::design
