#include "covop/design/lqg.hpp"

#include <stdexcept>

#include <Eigen/Cholesky>

#include "covop/core/linalg.hpp"
#include "covop/design/tolerances.hpp"
#include "design_internal.hpp"

namespace covop::design {

namespace {

using internal::format_number;

/// Value-iteration steps one probe of the actuator's critical bisection may take: as for
/// the estimator's MARE, a probe within ~1e-5 of p_c stays undecided and the bisection
/// reports the bracket it reached.
constexpr int kProbeIterations = 100000;

void check(const SeparatedLqgProblem& p) {
  using internal::shape;
  const Eigen::Index n = p.A.rows();
  if (p.A.cols() != n || n == 0) throw std::invalid_argument("separated_lqg: A must be square, got " + shape(p.A));
  if (p.B.rows() != n || p.B.cols() == 0) throw std::invalid_argument("separated_lqg: B must be n x m, got " + shape(p.B));
  if (p.C.cols() != n || p.C.rows() == 0) throw std::invalid_argument("separated_lqg: C must be p x n, got " + shape(p.C));
  if (p.W.rows() != n || p.W.cols() != n) throw std::invalid_argument("separated_lqg: W must be n x n, got " + shape(p.W));
  if (p.V.rows() != p.C.rows() || !is_positive_definite(p.V))
    throw std::invalid_argument("separated_lqg: V must be p x p and positive definite");
  if (p.Q.rows() != n || p.Q.cols() != n) throw std::invalid_argument("separated_lqg: Q must be n x n, got " + shape(p.Q));
  if (p.R.rows() != p.B.cols() || !is_positive_definite(p.R))
    throw std::invalid_argument("separated_lqg: R must be m x m and positive definite");
  for (const auto& [name, value] : {std::pair{"sensor_loss", p.sensor_loss}, std::pair{"actuator_loss", p.actuator_loss}})
    if (!(value >= 0 && value <= 1))
      throw std::invalid_argument(std::string("separated_lqg: ") + name + " must be in [0, 1], got " + format_number(value));
}

/// P - lambda P C^T (C P C^T + V)^{-1} C P, symmetrized.
Matrix corrected(const Matrix& P, const Matrix& C, const Matrix& V, double lambda) {
  const Matrix PC = P * C.transpose();
  const Matrix G = (C * PC + V).ldlt().solve(PC.transpose());
  const Matrix out = P - lambda * PC * G;
  return 0.5 * (out + out.transpose());
}

}  // namespace

std::string_view to_string(LqgVerdict verdict) {
  switch (verdict) {
    case LqgVerdict::kBounded: return "bounded";
    case LqgVerdict::kUnbounded: return "unbounded";
    case LqgVerdict::kUndetermined: return "undetermined";
  }
  return "undetermined";
}

std::string separation_inapplicable(const NetworkSpec& network) {
  if (!network.acknowledged)
    return "UDP-like (network.acknowledged false): the filter cannot know the applied input and separation does not "
           "hold; the output-feedback design objective designs a fixed-gain (L, K) pair instead";
  if (network.sensor.loss.model != LossModel::kBernoulli || network.actuator.loss.model != LossModel::kBernoulli)
    return "the separated design's bounds are for i.i.d. links (Bernoulli); this loop has " +
           std::string(to_string(network.sensor.loss.model)) + " sensor and " +
           std::string(to_string(network.actuator.loss.model)) + " actuator losses";
  if (network.actuator.on_loss != OnLoss::kZero)
    return "the actuator holds its last input on a loss: the separated controller is for zero input on a loss";
  return "";
}

SeparatedLqg separated_lqg(const SeparatedLqgProblem& problem) {
  check(problem);
  const SeparatedLqgProblem& p = problem;
  SeparatedLqg out;
  out.sensor_arrival = 1 - p.sensor_loss;
  out.actuator_arrival = 1 - p.actuator_loss;
  const double lambda = out.sensor_arrival;

  out.estimator = critical_arrival_probability(p.A, p.C, internal::kLqgCriticalWidth);
  IntermittentLqOptions probe;
  probe.max_iterations = kProbeIterations;
  out.controller = riccati_critical_probability(p.A, p.B, internal::kLqgCriticalWidth, probe);
  out.control = modified_riccati(p.A, p.B, p.Q, p.R, p.W, p.actuator_loss);
  out.prediction = expected_covariance_bounds(p.A, p.C, p.W, p.V, lambda);

  // The verdict: each half from the evidence at the point itself where there is some (a
  // converged modified Riccati equation, a MARE fixed point), else from the bounds.
  const bool control_bounded = out.control.summary.converged();
  const bool control_unbounded = out.control.summary.termination == Termination::kNoSolution;
  const bool estimate_bounded =
      out.prediction.upper.has_value() || (out.estimator.exact && lambda > *out.estimator.exact);
  const bool estimate_unbounded = !out.prediction.lower.has_value() ||
                                  (out.estimator.exact && lambda <= *out.estimator.exact);
  const std::string nu = "nu = " + format_number(out.actuator_arrival);
  const std::string lam = "lambda = " + format_number(lambda);
  if (control_unbounded) {
    out.verdict = LqgVerdict::kUnbounded;
    out.reason = "the actuator link's modified Riccati equation has no stabilizing solution at " + nu +
                 " (no controller keeps the cost bounded)";
  } else if (estimate_unbounded) {
    out.verdict = LqgVerdict::kUnbounded;
    out.reason = "the expected estimation error diverges at " + lam +
                 (out.prediction.lower ? " (below the exact critical arrival probability)"
                                       : " ((1 - lambda) rho(A)^2 >= 1)");
  } else if (control_bounded && estimate_bounded) {
    out.verdict = LqgVerdict::kBounded;
    out.reason = out.prediction.upper ? "the modified Riccati equation and the MARE both have solutions at " + nu + ", " + lam
                                      : "lambda is above the exact critical arrival probability (" +
                                            out.estimator.theorem + "), though below the MARE bound";
  } else {
    out.verdict = LqgVerdict::kUndetermined;
    out.reason = !control_bounded ? "the actuator's modified Riccati equation stayed undecided at " + nu + ": " +
                                        out.control.summary.message
                                  : lam + " lies between the bounds of the critical arrival probability (" +
                                        out.estimator.reason + ")";
  }

  if (out.prediction.lower) out.filtered_lower = (1 - lambda) * *out.prediction.lower;
  if (out.prediction.upper) out.filtered_upper = corrected(*out.prediction.upper, p.C, p.V, lambda);
  if (control_bounded) {
    const Matrix& S = out.control.S;
    const Matrix M = p.A.transpose() * S * p.A + p.Q - S;
    out.cost_state_feedback = (S * p.W).trace();
    if (out.filtered_lower) out.cost_lower = *out.cost_state_feedback + (M * *out.filtered_lower).trace();
    if (out.filtered_upper) out.cost_upper = *out.cost_state_feedback + (M * *out.filtered_upper).trace();
  }
  return out;
}

LoopLqg separated_lqg(const Loop& loop) {
  LoopLqg out;
  const NetworkSpec& network = loop.network;
  out.reason = separation_inapplicable(network);
  if (!out.reason.empty()) return out;
  SeparatedLqgProblem problem;
  problem.A = loop.plant.A;
  problem.B = loop.plant.B;
  problem.C = loop.plant.C;
  problem.W = loop.plant.W;
  problem.V = loop.plant.V;
  problem.Q = loop.cost.Q;
  problem.R = loop.cost.R;
  problem.sensor_loss = network.sensor.loss.p;
  problem.actuator_loss = network.actuator.loss.p;
  if (!is_positive_definite(problem.R)) {
    out.reason = "the cost's R is not positive definite (" + loop.cost_source + "): the separated controller needs R > 0";
    return out;
  }
  out.result = separated_lqg(problem);
  return out;
}

}  // namespace covop::design
