#pragma once
// Intermittence-aware LQ control (docs/theory.md §2.6): the modified Riccati equation for
// Bernoulli losses and the coupled Riccati equations for Markov losses.
//
// Model. x_{k+1} = A x_k + B u_k + w_k, w_k ~ (0, W) white. The switch gamma_k is a
// two-state chain over (ON, OFF) with T = [[1-p, p], [q, 1-q]] (p = P(ON -> OFF),
// q = P(OFF -> ON)); Bernoulli losses with P(OFF) = p are the chain with q = 1 - p.
// ON: the state arrives and u_k = -L x_k; OFF: the loop is open, u_k = 0. The mode is
// known when u_k is chosen. Cost: the average per step
//     J(L) = lim (1/K) E sum_k x_k^T Q x_k + 1{ON at k} u_k^T R u_k.
//
// Coupled Riccati equations (Costa, Fragoso & Marques, Discrete-Time Markov Jump
// Linear Systems, 2005, ch. 4, eq. (4.13) with B_OFF = 0), E_ON = (1-p) S_ON + p S_OFF,
// E_OFF = q S_ON + (1-q) S_OFF:
//     S_ON  = Q + A^T E_ON A - A^T E_ON B (R + B^T E_ON B)^{-1} B^T E_ON A,
//     S_OFF = Q + A^T E_OFF A,           L = (R + B^T E_ON B)^{-1} B^T E_ON A,
// J = pi_ON tr(S_ON W) + pi_OFF tr(S_OFF W). For Bernoulli losses E_ON = E_OFF = S and
// S solves the modified Riccati equation (Schenato et al., Proc. IEEE 95(1), 2007,
// eq. (16), their "TCP-like" case)
//     S = Q + A^T S A - (1-p) A^T S B (R + B^T S B)^{-1} B^T S A,   J = tr(S W).
// For Q > 0 a stabilizing solution exists iff some gain is mean-square stabilizing at
// these losses, i.e. iff p < p_c (Bernoulli); p_c = 1/prod|lambda_u(A)|^2 for one input
// (Elia 2005), p_c <= 1/rho(A)^2 always.
//
// Method. Value iteration from S = 0 (monotone nondecreasing; converges iff a solution
// exists), with the iterate's gain tested for mean-square stability on a geometric
// schedule; the first stabilizing gain starts policy iteration (Hewer/Kleinman Newton:
// evaluate the gain exactly by the coupled Lyapunov equations, update the gain), which
// converges quadratically and keeps every gain stabilizing. Non-existence is a status:
// certified at once when p rho(A)^2 >= 1 (Bernoulli) or (1-q) rho(A)^2 >= 1 (Markov:
// the OFF mode alone diverges), otherwise reported when the value iteration's trace
// exceeds `divergence_factor` times its first iterate's.
//
// Size: the policy evaluation is a dense solve of the 2 n(n+1)/2 svec system, so gain
// design is for n <= kMaxDesignStates.
#include <optional>
#include <string>

#include "covop/core/model.hpp"
#include "covop/core/network.hpp"
#include "covop/core/summary.hpp"
#include "covop/core/types.hpp"

namespace covop::design {

/// Largest state dimension the dense policy evaluation accepts.
inline constexpr int kMaxDesignStates = 20;

/// The losses the policy evaluation and the coupled Riccati equations take: a LossSpec of
/// model bernoulli (the two-state chain with q = 1 - p) or markov. p, q in [0, 1],
/// p + q > 0 (a chain that never moves has no average cost); std::invalid_argument
/// naming the rule otherwise.
void validate_two_state_loss(const LossSpec& loss);

/// The policy evaluation of one gain: exact mean-square stability, the average cost
/// and, on request, its gradient
///     dJ/dL = 2 [(R + B^T E_ON B) L - B^T E_ON A] X_ON,
/// X_ON = lim E[x x^T 1{ON}] (the Lagrangian of J = <C, X> subject to the steady-state
/// equation; zero exactly at the coupled Riccati gain).
struct LqEvaluation {
  double rho = 0;             ///< spectral radius of the mode-coupled covariance operator
  bool mean_square_stable = false;
  std::optional<double> cost; ///< average cost per step; nullopt when rho >= 1
  Matrix S_closed, S_open;    ///< cost-to-go weights S_ON, S_OFF (when stable)
  Matrix X_closed, X_open;    ///< lim E[x x^T 1{ON}], lim E[x x^T 1{OFF}] (when stable)
  Matrix gradient;            ///< m x n, when requested and stable
};

/// Evaluates u = -L x. Shapes must agree (std::invalid_argument); n <= kMaxDesignStates.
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
  /// Stop when ||S_{k+1} - S_k||_F <= tolerance ||S_{k+1}||_F (policy iteration
  /// converges quadratically, so the last step lands near round-off).
  double tolerance = 1e3 * 2.220446049250313e-16;
  /// Divergence: tr S_k > divergence_factor tr S_1. Below p_c the solution grows like
  /// 1/(p_c - p) (~1e7 tr S_1 at p = (1 - 1e-6) p_c), far below this.
  double divergence_factor = 1e14;
  void validate() const;  ///< std::invalid_argument naming the field
};

struct IntermittentLqResult {
  Matrix L;                   ///< optimal gain (empty unless converged)
  Matrix S_closed, S_open;    ///< S_ON, S_OFF
  /// Bernoulli: the modified Riccati solution S (= E_ON = E_OFF); Markov: E_ON.
  Matrix S;
  std::optional<double> cost; ///< optimal average cost per step
  double rho = -1;            ///< of the optimal gain's covariance operator
  /// method_used: "value iteration + policy iteration" (or "value iteration");
  /// iterations: value-iteration steps + policy steps; relative_residual: the coupled
  /// Riccati residual ||S - Ric(S)||_F / ||S||_F over both modes. kNoSolution with the
  /// reason when no stabilizing solution exists; kMaxIterations when undecided.
  Summary summary;
};

/// Q symmetric PSD, R symmetric PD, W symmetric PSD, shapes consistent
/// (std::invalid_argument naming the argument otherwise).
IntermittentLqResult intermittent_lqr(const Matrix& A, const Matrix& B, const Matrix& Q,
                                      const Matrix& R, const Matrix& W, const LossSpec& loss,
                                      const IntermittentLqOptions& options = {});

/// The modified Riccati equation (Bernoulli losses, P(OFF) = p).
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

/// p_c = sup{p : the modified Riccati equation has a stabilizing solution} (Bernoulli)
/// bracketed by bisection: `lower` is certified by a mean-square stabilizing gain found
/// at that p; `upper` by divergence of the iteration (or by p rho(A)^2 >= 1).
struct RiccatiCriticalProbability {
  double lower = 0;
  double upper = 1;
  Matrix gain_at_lower;       ///< the modified Riccati gain at `lower`
  Summary summary;            ///< iterations: bisection steps
};

/// Bisection to relative width `relative_width`, Q = I, R = I. Probes near p_c need
/// many value-iteration steps (the iteration slows like 1/(p_c - p)); a probe that
/// exhausts `options.max_iterations` undecided ends the bisection (kMaxIterations).
RiccatiCriticalProbability riccati_critical_probability(const Matrix& A, const Matrix& B,
                                                        double relative_width = 1e-4,
                                                        const IntermittentLqOptions& options = {});

}  // namespace covop::design
