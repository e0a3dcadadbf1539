// Fixed-gain output-feedback design (design/output_feedback_design.hpp): the optimiser
// against the separation theorem where it holds, its gain over the separated pair where it
// does not, and the loss-tolerance constraint.
#include "covop/design/output_feedback_design.hpp"

#include <cmath>

#include <gtest/gtest.h>

#include "covop/design/lqg.hpp"
#include "support/tolerances.hpp"

namespace covop::design {
namespace {

using covop::testing::kConstraintSlack;
using covop::testing::kCostAcrossSolvers;
using covop::testing::kNoImprovement;
using covop::testing::kOutputFeedbackCost;
using covop::testing::kOutputFeedbackGain;
using covop::testing::kScalarClosedForm;

/// A = [[1.2, 1], [0, 1.1]] (two unstable modes), one input, the first state measured.
OutputFeedbackDesignProblem Plant(double sensor_loss, double actuator_loss, bool acknowledged) {
  OutputFeedbackDesignProblem p;
  p.A = Matrix{{1.2, 1.0}, {0.0, 1.1}};
  p.B = Matrix{{0.0}, {1.0}};
  p.C = Matrix{{1.0, 0.0}};
  p.W = Matrix::Identity(2, 2);
  p.V = Matrix::Constant(1, 1, 0.1);
  p.Q = Matrix::Identity(2, 2);
  p.R = Matrix::Identity(1, 1);
  p.network.sensor.loss = LossSpec::bernoulli(sensor_loss);
  p.network.actuator.loss = LossSpec::bernoulli(actuator_loss);
  p.network.acknowledged = acknowledged;
  p.along = "network.sensor.loss.p";
  return p;
}

TEST(OutputFeedbackDesign, ReproducesTheSeparationOptimumWhereItHolds) {
  // Acknowledged links, no sensor losses: the separated pair (the modified Riccati gain of
  // the actuator link, the steady-state Kalman gain) is the optimal LQG controller over
  // every causal policy, and its cost is the separated design's exact cost
  // tr(SW) + tr(M P_f) (design/lqg.hpp at lambda = 1). The optimiser cannot beat it.
  const OutputFeedbackDesignProblem p = Plant(0.0, 0.1, true);
  const OutputFeedbackDesign d = design_output_feedback(p);
  ASSERT_TRUE(d.found);
  ASSERT_TRUE(d.separated.cost && d.designed.cost);
  EXPECT_EQ(d.separated_L_source, "modified Riccati of the actuator link");
  SeparatedLqgProblem lqg{p.A, p.B, p.C, p.W, p.V, p.Q, p.R, 0.0, 0.1};
  const SeparatedLqg separated = separated_lqg(lqg);
  ASSERT_TRUE(separated.cost_upper);
  EXPECT_NEAR(*d.separated.cost, *separated.cost_upper, kCostAcrossSolvers * *separated.cost_upper);
  EXPECT_GE(*d.designed.cost, *d.separated.cost * (1 - kOutputFeedbackCost));
  ASSERT_TRUE(d.improvement);
  EXPECT_LT(std::abs(*d.improvement), kNoImprovement);
}

TEST(OutputFeedbackDesign, WithAcknowledgementsTheBestFixedPairCostsJmax) {
  // With acknowledgements the estimation error does not depend on the control, and the best
  // time-invariant filter gain under i.i.d. arrivals is K = X C^T (C X C^T + V)^{-1} with X the
  // MARE's fixed point (its error covariance): the best fixed pair costs exactly the separated
  // LQG design's upper bound J_max (design/lqg.hpp). An independent check of the jump-system
  // cost with measurement noise and of the optimiser.
  const OutputFeedbackDesignProblem p = Plant(0.2, 0.1, true);
  const OutputFeedbackDesign d = design_output_feedback(p);
  ASSERT_TRUE(d.found && d.designed.cost);
  const SeparatedLqg lqg = separated_lqg(SeparatedLqgProblem{p.A, p.B, p.C, p.W, p.V, p.Q, p.R, 0.2, 0.1});
  ASSERT_TRUE(lqg.cost_upper && lqg.prediction.upper);
  EXPECT_NEAR(*d.designed.cost, *lqg.cost_upper, kOutputFeedbackCost * *lqg.cost_upper);
  const Matrix& X = *lqg.prediction.upper;
  const Matrix K = X * p.C.transpose() * (p.C * X * p.C.transpose() + p.V).inverse();
  EXPECT_LT((d.designed.K - K).norm(), kOutputFeedbackGain * K.norm()) << d.designed.K.transpose() << " vs " << K.transpose();
  EXPECT_LT((d.designed.L - lqg.control.L).norm(), kOutputFeedbackGain * lqg.control.L.norm());
  // And the pair (modified Riccati L, that K) evaluated directly costs J_max to round-off.
  const OutputFeedbackPair exact = evaluate_output_feedback(p, lqg.control.L, K);
  ASSERT_TRUE(exact.cost);
  EXPECT_NEAR(*exact.cost, *lqg.cost_upper, kCostAcrossSolvers * *lqg.cost_upper);
}

TEST(OutputFeedbackDesign, BeatsTheSeparatedPairWithoutAcknowledgements) {
  // UDP-like with sensor losses: the separated pair is not optimal among fixed pairs (the
  // Kalman gain ignores the losses, the controller the estimator's errors); the design
  // lowers the exact cost, stays mean-square stable, and sits at a stationary point (no
  // coordinate step of 1e-4 lowers its cost by more than the optimiser's tolerance).
  const OutputFeedbackDesignProblem p = Plant(0.15, 0.1, false);
  const OutputFeedbackDesign d = design_output_feedback(p);
  ASSERT_TRUE(d.found);
  ASSERT_TRUE(d.separated.cost && d.designed.cost);
  EXPECT_LT(d.designed.rho, 1.0);
  EXPECT_LT(*d.designed.cost, *d.separated.cost);
  ASSERT_TRUE(d.improvement);
  EXPECT_GT(*d.improvement, 0.01) << "designed " << *d.designed.cost << " vs separated " << *d.separated.cost;
  const double J = *d.designed.cost;
  for (int i = 0; i < 4; ++i)
    for (const double step : {-1e-4, 1e-4}) {
      Matrix L = d.designed.L, K = d.designed.K;
      if (i < 2) L(0, i) += step; else K(i - 2, 0) += step;
      const OutputFeedbackPair moved = evaluate_output_feedback(p, L, K);
      ASSERT_TRUE(moved.cost);
      EXPECT_GE(*moved.cost, J * (1 - kOutputFeedbackCost)) << "coordinate " << i << " step " << step;
    }
  // The reported numbers are the pair's own exact evaluation.
  const OutputFeedbackPair again = evaluate_output_feedback(p, d.designed.L, d.designed.K);
  EXPECT_EQ(*again.cost, *d.designed.cost);
  ASSERT_TRUE(again.critical);
  EXPECT_GT(*again.critical, 0.15);  // stable at the spec's sensor loss
  // At p = 0.3 the separated pair is not mean-square stable (its critical sensor loss is
  // about 0.21): the design first finds a stable pair (min rho), then minimises the cost.
  const OutputFeedbackDesign far = design_output_feedback(Plant(0.3, 0.1, false));
  EXPECT_FALSE(far.separated.cost);
  ASSERT_TRUE(far.found);
  EXPECT_LT(far.designed.rho, 1.0);
  ASSERT_TRUE(far.designed.critical);
  EXPECT_GT(*far.designed.critical, 0.3);
  EXPECT_FALSE(far.improvement);
}

TEST(OutputFeedbackDesign, RequiredLossToleranceIsMet) {
  // The separated pair's critical sensor loss, then a requirement above it: the designed
  // pair meets it (exactly, by the jump system's pencil), at a higher cost than the
  // unconstrained design.
  OutputFeedbackDesignProblem p = Plant(0.1, 0.0, false);
  const OutputFeedbackDesign free = design_output_feedback(p);
  ASSERT_TRUE(free.found && free.separated.critical);
  const double required = *free.separated.critical + 0.05;
  ASSERT_LT(required, 1 / (1.2 * 1.2));  // below the necessary bound 1/rho(A)^2 on the sensor loss (0.694)
  p.required = required;
  const OutputFeedbackDesign tolerant = design_output_feedback(p);
  ASSERT_TRUE(tolerant.found) << (tolerant.warnings.empty() ? "" : tolerant.warnings.front());
  ASSERT_TRUE(tolerant.designed.critical);
  EXPECT_GE(*tolerant.designed.critical, required - kConstraintSlack);
  EXPECT_GE(*tolerant.designed.cost, *free.designed.cost * (1 - kOutputFeedbackCost));
}

TEST(OutputFeedbackDesign, SteadyStateKalmanGainIsTheFilterDare) {
  // Scalar a = 1.5, c = W = V = 1: P = the positive root of P^2 - a^2 P - 1 = 0 (the MARE
  // quadratic at lambda = 1), K = P / (P + 1).
  const double a = 1.5, P = (a * a + std::sqrt(a * a * a * a + 4)) / 2;
  const std::optional<Matrix> K = steady_state_kalman_gain(Matrix::Constant(1, 1, a), Matrix::Constant(1, 1, 1),
                                                           Matrix::Constant(1, 1, 1), Matrix::Constant(1, 1, 1));
  ASSERT_TRUE(K);
  EXPECT_NEAR((*K)(0, 0), P / (P + 1), kScalarClosedForm);
  // Not detectable: an unstable mode C does not see.
  EXPECT_FALSE(steady_state_kalman_gain(Matrix{{2.0, 0.0}, {0.0, 0.5}}, Matrix{{0.0, 1.0}}, Matrix::Identity(2, 2),
                                        Matrix::Identity(1, 1)));
}

TEST(OutputFeedbackDesign, RejectsBadProblems) {
  OutputFeedbackDesignProblem p = Plant(0.1, 0.1, false);
  p.along = "network.sensor.loss.q";
  EXPECT_THROW(design_output_feedback(p), std::invalid_argument);
  p = Plant(0.1, 0.1, false);
  p.V = Matrix::Zero(1, 1);
  EXPECT_THROW(design_output_feedback(p), std::invalid_argument);
}

}  // namespace
}  // namespace covop::design
