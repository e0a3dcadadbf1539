#pragma once
/** \file
 * \brief LQG over lossy links with acknowledgements (TCP-like): the separated design and
 * bounds on its cost.
 *
 * LQG over lossy links with acknowledgements ("TCP-like"): the separation principle of
 * Schenato, Sinopoli, Franceschetti, Poolla & Sastry ("Foundations of control and
 * estimation over lossy networks", Proc. IEEE 95(1), 2007), docs/theory.md §2.9.
 *
 * **Loop.** \f$x_{k+1} = A x_k + \nu_k B u_k + w_k\f$, \f$y_k = C x_k + v_k\f$,
 * \f$w \sim (0, W)\f$, \f$v \sim (0, V)\f$, \f$V > 0\f$. The sensor link delivers \f$y_k\f$ with
 * probability \f$\lambda\f$ (\f$\gamma_k \sim\f$ Bernoulli), the actuator link delivers the command
 * with probability \f$\nu\f$ (\f$\nu_k \sim\f$ Bernoulli), both i.i.d. and independent; a lost
 * command applies \f$u = 0\f$, and the controller learns whether its command arrived (the
 * acknowledgement). Cost: the average per step
 * \f[ J = \lim \frac{1}{N}\, \mathrm{E} \sum_k x_k^{\mathsf T} Q x_k + \nu_k u_k^{\mathsf T} R u_k. \f]
 * With acknowledgements the optimal controller separates:
 * - the estimator is the Kalman filter with intermittent observations (its error
 *   covariance \f$P_{k|k}\f$ random, design/estimation.hpp), fed the applied inputs;
 * - the controller is \f$u_k = -L \hat x_{k|k}\f$ with
 *   \f$L = (R + B^{\mathsf T} S B)^{-1} B^{\mathsf T} S A\f$ and \f$S\f$ the modified Riccati
 *   equation of the actuator link (design/riccati.hpp)
 *   \f[ S = Q + A^{\mathsf T} S A - \nu\, A^{\mathsf T} S B\, (R + B^{\mathsf T} S B)^{-1}
 *       B^{\mathsf T} S A, \f]
 *   which has a stabilizing solution iff \f$\nu > \nu_c\f$ (for the actuator's loss
 *   probability \f$1 - \nu\f$: below riccati_critical_probability's \f$p_c\f$);
 * - its cost is \f$J = \mathrm{tr}(S W) + \mathrm{tr}(M \lim \mathrm{E}[P_{k|k}])\f$,
 *   \f$M = A^{\mathsf T} S A + Q - S\f$ (\f$= \nu L^{\mathsf T} (R + B^{\mathsf T} S B) L\f$, the price
 *   of acting on the estimate).
 *
 * \f$\lim \mathrm{E}[P_{k|k}]\f$ obeys no linear equation; what is known about it bounds \f$J\f$:
 * \f[ J_{\min} = \mathrm{tr}(S W) + (1 - \lambda)\, \mathrm{tr}(M S_l), \qquad
 *     J_{\max} = \mathrm{tr}(S W) + \mathrm{tr}\left(M \left(\bar P - \lambda \bar P C^{\mathsf T}
 *     (C \bar P C^{\mathsf T} + V)^{-1} C \bar P\right)\right), \f]
 * \f$S_l = (1 - \lambda)\, A S_l A^{\mathsf T} + W\f$ (the lower bound of
 * \f$\lim \mathrm{E}[P_{k|k-1}]\f$) and \f$\bar P\f$ the MARE's fixed point (its upper bound): the
 * correction \f$P \mapsto P - \lambda P C^{\mathsf T} (C P C^{\mathsf T} + V)^{-1} C P\f$ is concave
 * and increasing, so Jensen's inequality carries the bound of the prediction to the filtered
 * covariance, and \f$P_{k|k} \ge (1 - \gamma_k)\, P_{k|k-1}\f$.
 *
 * The loop's cost is bounded iff \f$\nu > \nu_c\f$ and \f$\lambda > \lambda_c\f$; \f$\nu_c\f$ is the
 * modified Riccati equation's own critical value (bracketed by bisection, exact up to the
 * bracket), \f$\lambda_c\f$ is only bounded (design/estimation.hpp) except where a theorem gives
 * it. Without acknowledgements ("UDP-like") the estimator cannot know the applied input and
 * separation fails in general; fixed-gain \f$(L, K)\f$ pairs are designed on the exact jump
 * system instead (design/network_design.hpp).
 */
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
  double sensor_loss = 0;    ///< \f$1 - \lambda\f$, in \f$[0, 1]\f$
  double actuator_loss = 0;  ///< \f$1 - \nu\f$, in \f$[0, 1]\f$
};

/// Whether the separated LQG loop's cost is bounded at the problem's losses.
enum class LqgVerdict { kBounded, kUnbounded, kUndetermined };
std::string_view to_string(LqgVerdict verdict);  ///< "bounded" | "unbounded" | "undetermined"

struct SeparatedLqg {
  double sensor_arrival = 1;    ///< \f$\lambda\f$
  double actuator_arrival = 1;  ///< \f$\nu\f$
  /// \f$\lambda_c\f$: bounds, and the exact value where a theorem gives it.
  CriticalArrival estimator;
  /// The actuator link's critical loss probability \f$p_c = 1 - \nu_c\f$ of the modified Riccati
  /// equation, bracketed: at `lower` a stabilizing solution exists, at `upper` none does.
  RiccatiCriticalProbability controller;
  LqgVerdict verdict = LqgVerdict::kUndetermined;
  std::string reason;  ///< why the verdict is what it is
  /// The modified Riccati equation at the actuator's loss: \f$L\f$, \f$S\f$ (when it converged).
  IntermittentLqResult control;
  /// \f$\lim \mathrm{E}[P_{k|k-1}]\f$ between `prediction.lower` and `prediction.upper` at
  /// \f$\lambda\f$.
  ExpectedCovarianceBounds prediction;
  /// \f$\lim \mathrm{E}[P_{k|k}]\f$ between these (when the prediction's bounds exist).
  std::optional<Matrix> filtered_lower, filtered_upper;
  /// \f$J_{\min}\f$, \f$J_{\max}\f$ (see the header comment); nullopt where the bound does not
  /// exist.
  std::optional<double> cost_lower, cost_upper;
  /// \f$\mathrm{tr}(S W)\f$: the optimal cost with the state measured exactly on every step
  /// (the state-feedback optimum over the same actuator link), a floor for \f$J\f$.
  std::optional<double> cost_state_feedback;
};

/// Why separation does not apply to a network ("" when it does): no acknowledgements,
/// links that are not i.i.d. (Bernoulli), or an actuator that holds its input on a loss.
std::string separation_inapplicable(const NetworkSpec& network);

/// Throws std::invalid_argument naming the argument for inconsistent shapes, losses
/// outside \f$[0, 1]\f$, or \f$V\f$ / \f$R\f$ not positive definite.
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
