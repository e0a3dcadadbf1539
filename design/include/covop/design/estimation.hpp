#pragma once
/** \file
 * \brief Kalman filtering with intermittent observations: the critical arrival probability,
 * bounds on the expected error covariance, and Monte Carlo of the random Riccati recursion.
 *
 * Kalman filtering with intermittent observations (Sinopoli, Schenato, Franceschetti,
 * Poolla, Jordan & Sastry, "Kalman filtering with intermittent observations", IEEE TAC
 * 2004). The plant \f$x^+ = A x + w\f$, \f$y = C x + v\f$, \f$w \sim (0, W)\f$, \f$v \sim (0, V)\f$,
 * \f$V > 0\f$; the sensor link delivers \f$y_k\f$ with probability \f$\lambda\f$
 * (\f$\lambda = 1 - p\f$, i.i.d.). The filter's error covariance follows the random Riccati
 * recursion
 * \f[ P_{k+1} = A P_k A^{\mathsf T} + W - \gamma_k\, A P_k C^{\mathsf T} (C P_k C^{\mathsf T} + V)^{-1}
 *     C P_k A^{\mathsf T}, \f]
 * whose mean obeys no linear equation. What is known, and what covop reports:
 * - a critical arrival probability \f$\lambda_c\f$ with \f$\mathrm{E}[P_k]\f$ bounded for every
 *   \f$P_0\f$ iff \f$\lambda > \lambda_c\f$, bracketed by
 *   \f$\lambda_{\min} = 1 - 1/\rho(A)^2 \le \lambda_c \le \bar\lambda\f$, \f$\bar\lambda\f$ the
 *   smallest \f$\lambda\f$ at which the modified algebraic Riccati equation (MARE)
 *   \f[ X = A X A^{\mathsf T} + W - \lambda\, A X C^{\mathsf T} (C X C^{\mathsf T} + V)^{-1}
 *       C X A^{\mathsf T} \f]
 *   has a solution (its iteration from \f$X = 0\f$ converges); both are bounds, not values;
 * - \f$\lambda_c\f$ itself where a theorem gives it: \f$A\f$ Schur (\f$\lambda_c = 0\f$), a scalar
 *   plant and \f$C\f$ invertible (Sinopoli et al. 2004: \f$\lambda_c = \lambda_{\min}\f$), and the
 *   non-degenerate systems of Mo & Sinopoli ("Kalman filtering with intermittent
 *   observations: tail distribution and critical value", IEEE TAC 2012:
 *   \f$\lambda_c = \lambda_{\min}\f$) — among them every detectable system with one unstable
 *   eigenvalue;
 * - for \f$\lambda\f$ above the bounds, \f$S \le \lim \mathrm{E}[P_k] \le X\f$ with
 *   \f$S = (1 - \lambda)\, A S A^{\mathsf T} + W\f$ (the lower bound, Sinopoli et al.) and \f$X\f$
 *   the MARE's fixed point (the upper bound).
 *
 * The MARE is the modified Riccati equation of control (design/riccati.hpp) of the dual
 * system \f$(A^{\mathsf T}, C^{\mathsf T})\f$ with weights \f$(W, V)\f$ and loss probability
 * \f$1 - \lambda\f$, which is how it is solved here.
 */
#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "covop/core/network.hpp"

#include "covop/core/summary.hpp"
#include "covop/core/types.hpp"
#include "covop/design/tolerances.hpp"

namespace covop::design {

struct CriticalArrival {
  /// \f$\lambda_{\min} = \max(0, 1 - 1/\rho(A)^2)\f$: below it \f$\mathrm{E}[P_k]\f$ diverges (a
  /// necessary bound).
  double lower = 0;
  /// The MARE's critical value, bracketed: at `upper` the MARE iteration converges (a
  /// fixed point with relative residual upper_residual), at upper_bracket.first it
  /// diverges. \f$\mathrm{E}[P_k]\f$ is bounded for every \f$\lambda >\f$ upper (a sufficient bound).
  double upper = 1;
  std::pair<double, double> upper_bracket{0, 1};  ///< {diverges, converges}
  double upper_residual = -1;                     ///< the fixed point's \f$\|X - g(X)\| / \|X\|\f$
  /// \f$\lambda_c\f$ where a theorem gives it (then `theorem` names it), else nullopt and
  /// `reason` says why not.
  std::optional<double> exact;
  std::string theorem, reason;
  /// The MARE bisection: method, steps, termination (kMaxIterations when a probe stayed
  /// undecided: the bracket is then wider than asked).
  Summary summary;
};

/// \f$(A, C)\f$ detectable and \f$V > 0\f$ are the setting of the bounds (std::invalid_argument on
/// mismatched shapes). `relative_width`: of the MARE bracket.
CriticalArrival critical_arrival_probability(const Matrix& A, const Matrix& C,
                                             double relative_width = kArrivalBracketWidth);

/// Whether \f$(A, C)\f$ is non-degenerate in the sense of Mo & Sinopoli on its unstable part:
/// \f$A\f$ diagonalizable on the eigenvalues with \f$|\lambda| \ge 1\f$ and, for every group of
/// them of equal modulus (an equiblock), \f$C\f$ times their eigenvectors of full column rank
/// (one-step observable). nullopt when A's unstable eigenvectors are too ill-conditioned to decide.
std::optional<bool> non_degenerate(const Matrix& A, const Matrix& C);

struct ExpectedCovarianceBounds {
  std::optional<Matrix> lower;  ///< \f$S = (1 - \lambda)\, A S A^{\mathsf T} + W\f$; nullopt
                                ///< when \f$(1 - \lambda)\, \rho(A)^2 \ge 1\f$
  std::optional<Matrix> upper;  ///< the MARE fixed point; nullopt when the MARE has none at
                                ///< \f$\lambda\f$
  Summary lower_summary, upper_summary;
};

/// The bounds \f$S \le \lim \mathrm{E}[P_k] \le X\f$ at arrival probability
/// \f$\lambda \in [0, 1]\f$. \f$W\f$ PSD, \f$V\f$ PD
/// (std::invalid_argument otherwise).
ExpectedCovarianceBounds expected_covariance_bounds(const Matrix& A, const Matrix& C, const Matrix& W, const Matrix& V,
                                                    double lambda);

/// The same bounds after \f$k\f$ steps from \f$P_0\f$ (not only in the limit):
/// \f$\mathrm{E}[P_k]\f$ lies between \f$S_k\f$ and \f$X_k\f$ with
/// \f[ S_{k+1} = (1 - \lambda)\, A S_k A^{\mathsf T} + W, \qquad
///     X_{k+1} = A X_k A^{\mathsf T} + W - \lambda\, A X_k C^{\mathsf T} (C X_k C^{\mathsf T} + V)^{-1}
///     C X_k A^{\mathsf T}, \f]
/// \f$S_0 = X_0 = P_0\f$
/// (\f$\mathrm{E}[P_{k+1}] \ge (1 - \lambda)\, A\, \mathrm{E}[P_k]\, A^{\mathsf T} + W\f$ because
/// the correction never removes more than \f$A P A^{\mathsf T}\f$; \f$\le\f$ the MARE map of
/// \f$\mathrm{E}[P_k]\f$ because that map is concave and increasing: Jensen). Shapes as above,
/// \f$k \ge 0\f$.
struct TransientCovarianceBounds {
  Matrix lower, upper;
};
TransientCovarianceBounds expected_covariance_bounds_at(const Matrix& A, const Matrix& C, const Matrix& W,
                                                        const Matrix& V, const Matrix& P0, double lambda, int k);

/// Plain Monte Carlo of the random Riccati recursion \f$P_{k+1}\f$ above from \f$P_0\f$, the
/// arrivals \f$\gamma_k\f$ drawn from the sensor link's loss process (its chain state
/// \f$s_0 \sim\f$ initial, \f$\gamma_k = 1\f$ with probability \f$1 - \mathrm{loss}(s_k)\f$, then
/// \f$s_{k+1} \sim\f$ `transition(s_k, .)`).
/// Counter-based: path \f$t\f$ uses Philox stream \f$t\f$ of `seed` (counter 0: \f$s_0\f$;
/// \f$2k + 1\f$: \f$\gamma_k\f$; \f$2k + 2\f$: \f$s_{k+1}\f$), so the result is the same bits for any
/// `threads`. At each step of `record` (increasing, in 1..steps): the mean of
/// \f$\mathrm{tr}\, P_k\f$ with its standard error, the median and the fraction of paths with
/// \f$\mathrm{tr}\, P_k >\f$ threshold (the distribution's tail, which matters more than the mean
/// when \f$\mathrm{E}[(\mathrm{tr}\, P_k)^2]\f$ is infinite).
struct RiccatiMonteCarlo {
  std::vector<int> k;
  std::vector<double> mean, standard_error, median, exceedance;
  /// At the last recorded step: the 5%, 25%, 50%, 75% and 95% quantiles of
  /// \f$\mathrm{tr}\, P_k\f$ (the order statistic at \f$\lfloor q\, (N - 1) \rfloor\f$).
  std::vector<double> final_quantiles;
  bool diverged = false;  ///< some path left the double range
  double diverged_fraction = 0;  ///< of the paths, at the last recorded step
  double seconds = 0;
};
RiccatiMonteCarlo random_riccati_monte_carlo(const Matrix& A, const Matrix& C, const Matrix& W, const Matrix& V,
                                             const Matrix& P0, const SwitchProcess& arrivals, int steps,
                                             int trajectories, std::uint64_t seed, int threads,
                                             const std::vector<int>& record, double threshold);

/// Whether \f$\mathrm{E}[(\mathrm{tr}\, P_k)^2]\f$ grows without bound: runs of \f$r\f$ losses
/// multiply \f$P\f$ by \f$A^r (\cdot) A^{r\mathsf T}\f$, so it does when the chance of staying in
/// losing states times \f$\rho(A)^4\f$ reaches 1 — for i.i.d. arrivals
/// \f$(1 - \lambda)\, \rho(A)^4 \ge 1\f$. Evaluated as the spectral radius of
/// \f$\rho(A)^4 D_{\mathrm{loss}} T\f$ restricted to losses
/// (\f$D_{\mathrm{loss}} = \mathrm{diag}(\mathrm{loss})\f$), exact for i.i.d. links.
bool riccati_second_moment_infinite(const Matrix& A, const SwitchProcess& arrivals);

}  // namespace covop::design
