#pragma once
// Fixed-gain output feedback over lossy links: the pair (L, K) of the controller
// c_k = -L xh_{k|k} and the predictor/corrector estimator
//     xh_{k|k} = xb_k + gamma_k K (y_k - C xb_k),   xb_{k+1} = A xh_{k|k} + B v_k
// (v the applied input with acknowledgements, the commanded one without), designed on the
// loop's exact Markov jump system (core/network.hpp with OutputFeedback; docs/theory.md
// §2.8–2.9).
//
// Why: without acknowledgements ("UDP-like") the separation principle fails — the
// estimator does not know which inputs were applied, and the optimal controller is
// nonlinear in general — and even with them the time-varying Kalman filter's cost is only
// bounded. A fixed pair makes the loop linear with Markov jumps, so its cost is exact and
// can be optimised directly.
//
// The separated design, the reference: L the modified Riccati gain of the actuator link
// (design/riccati.hpp; the optimal state-feedback controller over that link when its
// losses are i.i.d. and a lost command applies zero input, otherwise the loss-free LQR
// gain) and K the steady-state Kalman gain of (A, C, W, V) without losses.
//
// The design: minimise J(L, K) = lim E[x^T Q x + u^T R u] (jump_lq_cost, the applied
// input, measurement noise included) over the m n + n p entries of (L, K) with NLopt's
// derivative-free Subplex from the separated pair (and from the spec's pair, when it has
// one), J = +inf where the jump system is not mean-square stable. With a required loss
// tolerance t_req along one loss parameter path, the constraint t*(L, K) >= t_req
// (lyapunov::jump_critical_parameter on the loop's family along the path, exact) is
// added and COBYLA runs instead. The winner is re-evaluated: rho, J and t* are exact.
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
  /// The loss parameter path t* is reported along (and constrained along with
  /// `required`); one of network.parameter_paths(), or empty for none.
  std::string along;
  std::optional<double> required;  ///< t*(L, K) >= required, in (0, 1]
  /// The spec's own pair, a second starting point.
  std::optional<Matrix> spec_L, spec_K;
  int max_evaluations = 2000;      ///< per NLopt run
  double max_seconds = 60;         ///< per NLopt run
};

/// One (L, K) pair, evaluated exactly.
struct OutputFeedbackPair {
  Matrix L, K;
  double rho = 0;               ///< of the jump operator
  std::optional<double> cost;   ///< nullopt when rho >= 1
  std::optional<double> critical;  ///< t* along `along` (nullopt when along is empty)
  bool critical_certified = false;
};

struct OutputFeedbackDesign {
  OutputFeedbackPair separated;
  std::string separated_L_source;  ///< "modified Riccati of the actuator link" | "LQR (loss-free)"
  OutputFeedbackPair designed;     ///< the best feasible pair found (the separated one if none beats it)
  bool found = false;              ///< designed is mean-square stable (and meets `required`)
  /// 1 - J_designed / J_separated (when both costs exist).
  std::optional<double> improvement;
  std::vector<std::string> starts;  ///< "separated: <NLopt result>, J = ...", one per start
  std::vector<std::string> warnings;
  Summary summary;                  ///< the winning NLopt run (method, evaluations, termination)
};

/// The exact evaluation of one pair (K n x p, L m x n).
OutputFeedbackPair evaluate_output_feedback(const OutputFeedbackDesignProblem& problem, const Matrix& L,
                                            const Matrix& K);

/// The steady-state Kalman gain P C^T (C P C^T + V)^{-1} of (A, C, W, V), P the filter's
/// Riccati equation (the control DARE of (A^T, C^T) with weights (W, V)); nullopt when it
/// has no stabilizing solution ((A, C) not detectable).
std::optional<Matrix> steady_state_kalman_gain(const Matrix& A, const Matrix& C, const Matrix& W, const Matrix& V);

/// Throws std::invalid_argument for inconsistent shapes or an unknown `along`.
OutputFeedbackDesign design_output_feedback(const OutputFeedbackDesignProblem& problem);

}  // namespace covop::design
