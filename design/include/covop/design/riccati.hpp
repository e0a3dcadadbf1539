#pragma once
/** \file
 * \brief Intermittence-aware LQ control: the modified Riccati equation (Bernoulli losses),
 * the coupled Riccati equations (Markov losses), exact policy evaluation and the critical
 * probability \f$p_c\f$.
 *
 * Intermittence-aware LQ control (docs/theory.md §2.6): the modified Riccati equation for
 * Bernoulli losses and the coupled Riccati equations for Markov losses.
 *
 * **Model.** \f$x_{k+1} = A x_k + B u_k + w_k\f$, \f$w_k \sim (0, W)\f$ white. The switch
 * \f$\gamma_k\f$ is a two-state chain over (ON, OFF) with
 * \f$T = \left[\begin{array}{cc} 1-p & p \\ q & 1-q \end{array}\right]\f$
 * (\f$p = P(\mathrm{ON} \to \mathrm{OFF})\f$, \f$q = P(\mathrm{OFF} \to \mathrm{ON})\f$); Bernoulli
 * losses with \f$P(\mathrm{OFF}) = p\f$ are the chain with \f$q = 1 - p\f$. ON: the state arrives
 * and \f$u_k = -L x_k\f$; OFF: the loop is open, \f$u_k = 0\f$. The mode is known when \f$u_k\f$ is
 * chosen. Cost: the average per step
 * \f[ J(L) = \lim \frac{1}{K}\, \mathrm{E} \sum_k x_k^{\mathsf T} Q x_k
 *     + \mathbf{1}\{\mathrm{ON\ at\ } k\}\, u_k^{\mathsf T} R u_k. \f]
 *
 * **Coupled Riccati equations** (Costa, Fragoso & Marques, Discrete-Time Markov Jump
 * Linear Systems, 2005, ch. 4, eq. (4.13) with \f$B_{\mathrm{OFF}} = 0\f$),
 * \f$E_{\mathrm{ON}} = (1-p)\, S_{\mathrm{ON}} + p\, S_{\mathrm{OFF}}\f$,
 * \f$E_{\mathrm{OFF}} = q\, S_{\mathrm{ON}} + (1-q)\, S_{\mathrm{OFF}}\f$:
 * \f[ S_{\mathrm{ON}} = Q + A^{\mathsf T} E_{\mathrm{ON}} A - A^{\mathsf T} E_{\mathrm{ON}} B\,
 *     (R + B^{\mathsf T} E_{\mathrm{ON}} B)^{-1} B^{\mathsf T} E_{\mathrm{ON}} A, \f]
 * \f[ S_{\mathrm{OFF}} = Q + A^{\mathsf T} E_{\mathrm{OFF}} A, \qquad
 *     L = (R + B^{\mathsf T} E_{\mathrm{ON}} B)^{-1} B^{\mathsf T} E_{\mathrm{ON}} A, \f]
 * \f$J = \pi_{\mathrm{ON}}\, \mathrm{tr}(S_{\mathrm{ON}} W) + \pi_{\mathrm{OFF}}\,
 * \mathrm{tr}(S_{\mathrm{OFF}} W)\f$. For Bernoulli losses
 * \f$E_{\mathrm{ON}} = E_{\mathrm{OFF}} = S\f$ and \f$S\f$ solves the modified Riccati equation
 * (Schenato et al., Proc. IEEE 95(1), 2007, eq. (16), their "TCP-like" case)
 * \f[ S = Q + A^{\mathsf T} S A - (1-p)\, A^{\mathsf T} S B\, (R + B^{\mathsf T} S B)^{-1}
 *     B^{\mathsf T} S A, \qquad J = \mathrm{tr}(S W). \f]
 * For \f$Q > 0\f$ a stabilizing solution exists iff some gain is mean-square stabilizing at
 * these losses, i.e. iff \f$p < p_c\f$ (Bernoulli); \f$p_c = 1/\prod|\lambda_u(A)|^2\f$ for one
 * input (Elia 2005), \f$p_c \le 1/\rho(A)^2\f$ always.
 *
 * **Method.** Value iteration from \f$S = 0\f$ (monotone nondecreasing; converges iff a
 * solution exists), with the iterate's gain tested for mean-square stability on a geometric
 * schedule; the first stabilizing gain starts policy iteration (Hewer/Kleinman Newton:
 * evaluate the gain exactly by the coupled Lyapunov equations, update the gain), which
 * converges quadratically and keeps every gain stabilizing. Non-existence is a status:
 * certified at once when \f$p\, \rho(A)^2 \ge 1\f$ (Bernoulli) or \f$(1-q)\, \rho(A)^2 \ge 1\f$
 * (Markov: the OFF mode alone diverges), otherwise reported when the value iteration's trace
 * exceeds `divergence_factor` times its first iterate's.
 *
 * **Size**: the policy evaluation is a dense solve of the \f$2\, n(n+1)/2\f$ svec system, so
 * gain design is for \f$n \le\f$ kMaxDesignStates.
 */
#include <optional>
#include <string>

#include "covop/core/model.hpp"
#include "covop/core/network.hpp"
#include "covop/core/summary.hpp"
#include "covop/core/types.hpp"
#include "covop/design/tolerances.hpp"

namespace covop::design {

/// Largest state dimension the dense policy evaluation accepts.
inline constexpr int kMaxDesignStates = 20;

/// The losses the policy evaluation and the coupled Riccati equations take: a LossSpec of
/// model bernoulli (the two-state chain with \f$q = 1 - p\f$) or markov. \f$p, q \in [0, 1]\f$,
/// \f$p + q > 0\f$ (a chain that never moves has no average cost); std::invalid_argument
/// naming the rule otherwise.
void validate_two_state_loss(const LossSpec& loss);

/// The policy evaluation of one gain: exact mean-square stability, the average cost
/// and, on request, its gradient
/// \f[ \frac{dJ}{dL} = 2 \left[(R + B^{\mathsf T} E_{\mathrm{ON}} B)\, L
///     - B^{\mathsf T} E_{\mathrm{ON}} A\right] X_{\mathrm{ON}}, \f]
/// \f$X_{\mathrm{ON}} = \lim \mathrm{E}[x x^{\mathsf T} \mathbf{1}\{\mathrm{ON}\}]\f$ (the
/// Lagrangian of \f$J = \langle C, X \rangle\f$ subject to the steady-state equation; zero
/// exactly at the coupled Riccati gain).
struct LqEvaluation {
  double rho = 0;             ///< spectral radius of the mode-coupled covariance operator
  bool mean_square_stable = false;
  std::optional<double> cost; ///< average cost per step; nullopt when \f$\rho \ge 1\f$
  Matrix S_closed, S_open;    ///< cost-to-go weights \f$S_{\mathrm{ON}}, S_{\mathrm{OFF}}\f$
                              ///< (when stable)
  Matrix X_closed, X_open;    ///< \f$\lim \mathrm{E}[x x^{\mathsf T} \mathbf{1}\{\mathrm{ON}\}]\f$,
                              ///< \f$\lim \mathrm{E}[x x^{\mathsf T} \mathbf{1}\{\mathrm{OFF}\}]\f$
                              ///< (when stable)
  Matrix gradient;            ///< m x n, when requested and stable
};

/// Evaluates \f$u = -L x\f$. Shapes must agree (std::invalid_argument); \f$n \le\f$
/// kMaxDesignStates.
LqEvaluation evaluate_lq(const Matrix& A, const Matrix& B, const Matrix& Q, const Matrix& R,
                         const Matrix& W, const LossSpec& loss, const Matrix& L,
                         bool with_gradient = false);

namespace internal {
/// evaluate_lq without the input checks (PSD tests cost eigensolves), for optimiser
/// loops over inputs that were validated once: same shapes, finite L.
LqEvaluation evaluate_lq_unchecked(const Matrix& A, const Matrix& B, const Matrix& Q, const Matrix& R,
                                   const Matrix& W, const LossSpec& loss, const Matrix& L,
                                   bool with_gradient = false);
}  // namespace internal

struct IntermittentLqOptions {
  int max_iterations = 1'000'000;   ///< value-iteration steps
  int max_newton_steps = 100;       ///< policy-iteration steps
  /// Stop when \f$\|S_{k+1} - S_k\|_F \le \mathrm{tolerance}\, \|S_{k+1}\|_F\f$ (policy iteration
  /// converges quadratically, so the last step lands near round-off).
  double tolerance = kRiccatiTolerance;
  /// Divergence: \f$\mathrm{tr}\, S_k >\f$ divergence_factor \f$\mathrm{tr}\, S_1\f$. Below \f$p_c\f$
  /// the solution grows like \f$1/(p_c - p)\f$ (\f$\approx 10^7\, \mathrm{tr}\, S_1\f$ at
  /// \f$p = (1 - 10^{-6})\, p_c\f$), far below this.
  double divergence_factor = 1e14;
  void validate() const;  ///< InputError "Struct.member: rule, got value" (covop::option_error)
};

struct IntermittentLqResult {
  Matrix L;                   ///< optimal gain (empty unless converged)
  Matrix S_closed, S_open;    ///< \f$S_{\mathrm{ON}}, S_{\mathrm{OFF}}\f$
  /// Bernoulli: the modified Riccati solution \f$S\f$ (\f$= E_{\mathrm{ON}} = E_{\mathrm{OFF}}\f$);
  /// Markov: \f$E_{\mathrm{ON}}\f$.
  Matrix S;
  std::optional<double> cost; ///< optimal average cost per step
  double rho = -1;            ///< of the optimal gain's covariance operator
  /// method_used: "value iteration + policy iteration" (or "value iteration");
  /// iterations: value-iteration steps + policy steps; relative_residual: the coupled
  /// Riccati residual \f$\|S - \mathrm{Ric}(S)\|_F / \|S\|_F\f$ over both modes. kNoSolution with the
  /// reason when no stabilizing solution exists; kMaxIterations when undecided.
  Summary summary;
};

/// Q symmetric PSD, R symmetric PD, W symmetric PSD, shapes consistent
/// (std::invalid_argument naming the argument otherwise).
IntermittentLqResult intermittent_lqr(const Matrix& A, const Matrix& B, const Matrix& Q,
                                      const Matrix& R, const Matrix& W, const LossSpec& loss,
                                      const IntermittentLqOptions& options = {});

/// The modified Riccati equation (Bernoulli losses, \f$P(\mathrm{OFF}) = p\f$).
inline IntermittentLqResult modified_riccati(const Matrix& A, const Matrix& B, const Matrix& Q,
                                             const Matrix& R, const Matrix& W, double p,
                                             const IntermittentLqOptions& options = {}) {
  return intermittent_lqr(A, B, Q, R, W, LossSpec::bernoulli(p), options);
}

/// The coupled Riccati equations (Markov losses).
inline IntermittentLqResult coupled_riccati(const Matrix& A, const Matrix& B, const Matrix& Q,
                                            const Matrix& R, const Matrix& W, double p, double q,
                                            const IntermittentLqOptions& options = {}) {
  return intermittent_lqr(A, B, Q, R, W, LossSpec::markov(p, q), options);
}

/// \f$p_c = \sup\{p : \mbox{the modified Riccati equation has a stabilizing solution}\}\f$
/// (Bernoulli) bracketed by bisection: `lower` is certified by a mean-square stabilizing gain
/// found at that \f$p\f$; `upper` by divergence of the iteration (or by
/// \f$p\, \rho(A)^2 \ge 1\f$).
struct RiccatiCriticalProbability {
  double lower = 0;
  double upper = 1;
  Matrix gain_at_lower;       ///< the modified Riccati gain at `lower`
  Summary summary;            ///< iterations: bisection steps
};

/// Bisection to relative width `relative_width`, \f$Q = I\f$, \f$R = I\f$. Probes near \f$p_c\f$
/// need many value-iteration steps (the iteration slows like \f$1/(p_c - p)\f$); a probe that
/// exhausts `options.max_iterations` undecided ends the bisection (kMaxIterations).
RiccatiCriticalProbability riccati_critical_probability(const Matrix& A, const Matrix& B,
                                                        double relative_width = kRiccatiBracketWidth,
                                                        const IntermittentLqOptions& options = {});

}  // namespace covop::design
