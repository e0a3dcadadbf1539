#pragma once
/** \file
 * \brief Fixed-gain output feedback over lossy links: the pair \f$(L, K)\f$ of controller and
 * predictor/corrector estimator, evaluated exactly and designed on the loop's jump system.
 *
 * Fixed-gain output feedback over lossy links: the pair \f$(L, K)\f$ of the controller
 * \f$c_k = -L \hat x_{k|k}\f$ and the predictor/corrector estimator
 * \f[ \hat x_{k|k} = \bar x_k + \gamma_k K (y_k - C \bar x_k), \qquad
 *     \bar x_{k+1} = A \hat x_{k|k} + B v_k \f]
 * (\f$v\f$ the applied input with acknowledgements, the commanded one without), designed on the
 * loop's exact Markov jump system (core/network.hpp with OutputFeedback; docs/theory.md
 * §2.8–2.9).
 *
 * **Why**: without acknowledgements ("UDP-like") the separation principle fails — the
 * estimator does not know which inputs were applied, and the optimal controller is
 * nonlinear in general — and even with them the time-varying Kalman filter's cost is only
 * bounded. A fixed pair makes the loop linear with Markov jumps, so its cost is exact and
 * can be optimised directly.
 *
 * **The separated design**, the reference: \f$L\f$ the modified Riccati gain of the actuator
 * link (design/riccati.hpp; the optimal state-feedback controller over that link when its
 * losses are i.i.d. and a lost command applies zero input, otherwise the loss-free LQR
 * gain) and \f$K\f$ the steady-state Kalman gain of \f$(A, C, W, V)\f$ without losses.
 *
 * **The design**: minimise
 * \f$J(L, K) = \lim \mathrm{E}[x^{\mathsf T} Q x + u^{\mathsf T} R u]\f$ (jump_lq_cost, the applied
 * input, measurement noise included) over the \f$m n + n p\f$ entries of \f$(L, K)\f$ with NLopt's
 * derivative-free Subplex from the separated pair (and from the spec's pair, when it has
 * one), \f$J = +\infty\f$ where the jump system is not mean-square stable. With a required loss
 * tolerance \f$t_{\mathrm{req}}\f$ along one loss parameter path, the constraint
 * \f$t^*(L, K) \ge t_{\mathrm{req}}\f$ (lyapunov::jump_critical_parameter on the loop's family
 * along the path, exact) is added and COBYLA runs instead. The winner is re-evaluated:
 * \f$\rho\f$, \f$J\f$ and \f$t^*\f$ are exact.
 */
#include <optional>
#include <string>
#include <vector>

#include "covop/core/network.hpp"
#include "covop/core/summary.hpp"
#include "covop/core/types.hpp"

namespace covop::design {

struct OutputFeedbackDesignProblem {
  Matrix A, B, C, W, V;   ///< plant (V positive definite)
  Matrix Q, R;            ///< LQ weights
  NetworkSpec network;    ///< both links and the acknowledgements
  /// The loss parameter path \f$t^*\f$ is reported along (and constrained along with
  /// `required`); one of network.parameter_paths(), or empty for none.
  std::string along;
  std::optional<double> required;  ///< \f$t^*(L, K) \ge\f$ required, in \f$(0, 1]\f$
  /// The spec's own pair, a second starting point.
  std::optional<Matrix> spec_L, spec_K;
  int max_evaluations = 2000;      ///< per NLopt run
  double max_seconds = 60;         ///< per NLopt run
};

/// One (L, K) pair, evaluated exactly.
struct OutputFeedbackPair {
  Matrix L, K;
  double rho = 0;               ///< of the jump operator
  std::optional<double> cost;   ///< nullopt when \f$\rho \ge 1\f$
  std::optional<double> critical;  ///< \f$t^*\f$ along `along` (nullopt when along is empty)
  bool critical_certified = false;
};

struct OutputFeedbackDesign {
  OutputFeedbackPair separated;
  std::string separated_L_source;  ///< "modified Riccati of the actuator link" | "LQR (loss-free)"
  OutputFeedbackPair designed;     ///< the best feasible pair found (the separated one if none beats it)
  bool found = false;              ///< designed is mean-square stable (and meets `required`)
  /// \f$1 - J_{\mathrm{designed}} / J_{\mathrm{separated}}\f$ (when both costs exist).
  std::optional<double> improvement;
  std::vector<std::string> starts;  ///< "separated: <NLopt result>, J = ...", one per start
  std::vector<std::string> warnings;
  Summary summary;                  ///< the winning NLopt run (method, evaluations, termination)
};

/// The exact evaluation of one pair (K n x p, L m x n).
OutputFeedbackPair evaluate_output_feedback(const OutputFeedbackDesignProblem& problem, const Matrix& L,
                                            const Matrix& K);

/// The steady-state Kalman gain \f$P C^{\mathsf T} (C P C^{\mathsf T} + V)^{-1}\f$ of
/// \f$(A, C, W, V)\f$, \f$P\f$ the filter's Riccati equation (the control DARE of
/// \f$(A^{\mathsf T}, C^{\mathsf T})\f$ with weights \f$(W, V)\f$); nullopt when it has no
/// stabilizing solution (\f$(A, C)\f$ not detectable).
std::optional<Matrix> steady_state_kalman_gain(const Matrix& A, const Matrix& C, const Matrix& W, const Matrix& V);

/// Throws std::invalid_argument for inconsistent shapes or an unknown `along`.
OutputFeedbackDesign design_output_feedback(const OutputFeedbackDesignProblem& problem);

}  // namespace covop::design
