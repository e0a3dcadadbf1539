#pragma once
// LQG over lossy links with acknowledgements ("TCP-like"): the separation principle of
// Schenato, Sinopoli, Franceschetti, Poolla & Sastry ("Foundations of control and
// estimation over lossy networks", Proc. IEEE 95(1), 2007), docs/theory.md §2.9.
//
// Loop. x_{k+1} = A x_k + nu_k B u_k + w_k, y_k = C x_k + v_k, w ~ (0, W), v ~ (0, V),
// V > 0. The sensor link delivers y_k with probability lambda (gamma_k ~ Bernoulli), the
// actuator link delivers the command with probability nu (nu_k ~ Bernoulli), both i.i.d.
// and independent; a lost command applies u = 0, and the controller learns whether its
// command arrived (the acknowledgement). Cost: the average per step
//     J = lim (1/N) E sum_k x_k^T Q x_k + nu_k u_k^T R u_k.
// With acknowledgements the optimal controller separates:
//   - the estimator is the Kalman filter with intermittent observations (its error
//     covariance P_{k|k} random, design/estimation.hpp), fed the applied inputs;
//   - the controller is u_k = -L xh_{k|k} with L = (R + B^T S B)^{-1} B^T S A and S the
//     modified Riccati equation of the actuator link (design/riccati.hpp)
//         S = Q + A^T S A - nu A^T S B (R + B^T S B)^{-1} B^T S A,
//     which has a stabilizing solution iff nu > nu_c (for the actuator's loss
//     probability 1 - nu: below riccati_critical_probability's p_c);
//   - its cost is J = tr(S W) + tr(M lim E[P_{k|k}]), M = A^T S A + Q - S
//     (= nu L^T (R + B^T S B) L, the price of acting on the estimate).
// lim E[P_{k|k}] obeys no linear equation; what is known about it bounds J:
//     J_min = tr(S W) + (1 - lambda) tr(M Sl),
//     J_max = tr(S W) + tr(M (Pb - lambda Pb C^T (C Pb C^T + V)^{-1} C Pb)),
// Sl = (1 - lambda) A Sl A^T + W (the lower bound of lim E[P_{k|k-1}]) and Pb the MARE's
// fixed point (its upper bound): the correction P -> P - lambda P C^T (C P C^T + V)^{-1} C P
// is concave and increasing, so Jensen's inequality carries the bound of the prediction to
// the filtered covariance, and P_{k|k} >= (1 - gamma_k) P_{k|k-1}.
// The loop's cost is bounded iff nu > nu_c and lambda > lambda_c; nu_c is the modified
// Riccati equation's own critical value (bracketed by bisection, exact up to the bracket),
// lambda_c is only bounded (design/estimation.hpp) except where a theorem gives it.
// Without acknowledgements ("UDP-like") the estimator cannot know the applied input and
// separation fails in general; fixed-gain (L, K) pairs are designed on the exact jump
// system instead (design/network_design.hpp).
#include <optional>
#include <string>
#include <string_view>

#include "covop/core/network.hpp"
#include "covop/core/summary.hpp"
#include "covop/core/types.hpp"
#include "covop/design/estimation.hpp"
#include "covop/design/loop.hpp"
#include "covop/design/riccati.hpp"

namespace covop::design {

struct SeparatedLqgProblem {
  Matrix A, B, C, W, V;  ///< plant; W PSD, V PD
  Matrix Q, R;           ///< cost weights; Q PSD, R PD
  double sensor_loss = 0;    ///< 1 - lambda, in [0, 1]
  double actuator_loss = 0;  ///< 1 - nu, in [0, 1]
};

/// Whether the separated LQG loop's cost is bounded at the problem's losses.
enum class LqgVerdict { kBounded, kUnbounded, kUndetermined };
std::string_view to_string(LqgVerdict verdict);  ///< "bounded" | "unbounded" | "undetermined"

struct SeparatedLqg {
  double sensor_arrival = 1;    ///< lambda
  double actuator_arrival = 1;  ///< nu
  /// lambda_c: bounds, and the exact value where a theorem gives it.
  CriticalArrival estimator;
  /// The actuator link's critical loss probability p_c = 1 - nu_c of the modified Riccati
  /// equation, bracketed: at `lower` a stabilizing solution exists, at `upper` none does.
  RiccatiCriticalProbability controller;
  LqgVerdict verdict = LqgVerdict::kUndetermined;
  std::string reason;  ///< why the verdict is what it is
  /// The modified Riccati equation at the actuator's loss: L, S (when it converged).
  IntermittentLqResult control;
  /// lim E[P_{k|k-1}] between `prediction.lower` and `prediction.upper` at lambda.
  ExpectedCovarianceBounds prediction;
  /// lim E[P_{k|k}] between these (when the prediction's bounds exist).
  std::optional<Matrix> filtered_lower, filtered_upper;
  /// J_min, J_max (see the header comment); nullopt where the bound does not exist.
  std::optional<double> cost_lower, cost_upper;
  /// tr(S W): the optimal cost with the state measured exactly on every step (the
  /// state-feedback optimum over the same actuator link), a floor for J.
  std::optional<double> cost_state_feedback;
};

/// Why separation does not apply to a network ("" when it does): no acknowledgements,
/// links that are not i.i.d. (Bernoulli), or an actuator that holds its input on a loss.
std::string separation_inapplicable(const NetworkSpec& network);

/// Throws std::invalid_argument naming the argument for inconsistent shapes, losses
/// outside [0, 1], or V / R not positive definite.
SeparatedLqg separated_lqg(const SeparatedLqgProblem& problem);

/// The separated design of a resolved loop (its plant, cost weights and network):
/// `result` is empty where separation does not apply, and `reason` says why
/// (separation_inapplicable, or a cost whose R is not positive definite).
struct LoopLqg {
  std::optional<SeparatedLqg> result;
  std::string reason;
};
LoopLqg separated_lqg(const Loop& loop);

}  // namespace covop::design
