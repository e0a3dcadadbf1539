// LQG over lossy links with acknowledgements: the separated controller, its stability
// verdict and its cost bounds, checked against closed forms and an independent Monte
// Carlo simulation of the loop written here from its definition (design/lqg.hpp).
#include "covop/design/lqg.hpp"
#include "support/tolerances.hpp"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

namespace covop::design {
namespace {

using covop::testing::kAgreement;
using covop::testing::kBisectionBracket;
using covop::testing::kFewRoundings;
using covop::testing::kScalarRiccatiClosedForm;
using covop::testing::kUndecidedProbes;
using covop::testing::kUndecidedProbesSlow;

Matrix M1(double v) { return Matrix::Constant(1, 1, v); }

SeparatedLqgProblem Scalar(double a, double sensor_loss, double actuator_loss) {
  SeparatedLqgProblem p;
  p.A = M1(a);
  p.B = M1(1);
  p.C = M1(1);
  p.W = M1(1);
  p.V = M1(1);
  p.Q = M1(1);
  p.R = M1(1);
  p.sensor_loss = sensor_loss;
  p.actuator_loss = actuator_loss;
  return p;
}

/// The positive root of the scalar modified Riccati equation S = 1 + a^2 S - nu a^2 S^2 / (1 + S)
/// (b = q = r = 1); times (1 + S) it is (1 - a^2 + nu a^2) S^2 - a^2 S - 1 = 0.
double ScalarControlRiccati(double a, double nu) {
  const double c2 = 1 - a * a + nu * a * a, c1 = -a * a, c0 = -1;
  return (-c1 + std::sqrt(c1 * c1 - 4 * c2 * c0)) / (2 * c2);
}

/// The MARE's fixed point for c = W = V = 1, X = a^2 X + 1 - lambda a^2 X^2 / (X + 1): the
/// same quadratic with lambda for nu (Sinopoli et al.'s upper bound for a scalar plant).
double ScalarMare(double a, double lambda) { return ScalarControlRiccati(a, lambda); }

/// Average cost per step of the TCP-like loop, simulated from its definition: the time-
/// varying Kalman filter with intermittent observations, fed the applied input, and
/// u = -L xh_{k|k} delivered with probability nu. Returns {mean, standard error} over
/// independent paths (each path's time average after a burn-in).
std::pair<double, double> SimulatedCost(double a, double lambda, double nu, double L, int paths, int steps,
                                        std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  std::bernoulli_distribution arrive(lambda), deliver(nu);
  const int burn_in = 200;
  double sum = 0, sum2 = 0;
  for (int t = 0; t < paths; ++t) {
    double x = 0, xh = 0, P = 1, cost = 0;  // xh = xh_{k|k-1}, P = P_{k|k-1}
    for (int k = 0; k < burn_in + steps; ++k) {
      const double y = x + normal(rng);
      double xf = xh, Pf = P;
      if (arrive(rng)) {
        const double gain = P / (P + 1);
        xf = xh + gain * (y - xh);
        Pf = P - gain * P;
      }
      const double u = deliver(rng) ? -L * xf : 0.0;
      if (k >= burn_in) cost += x * x + u * u;
      x = a * x + u + normal(rng);
      xh = a * xf + u;
      P = a * a * Pf + 1;
    }
    const double average = cost / steps;
    sum += average;
    sum2 += average * average;
  }
  const double mean = sum / paths;
  return {mean, std::sqrt((sum2 / paths - mean * mean) / (paths - 1))};
}

TEST(SeparatedLqg, ScalarClosedFormsAndBounds) {
  // a = 1.5, lambda = nu = 0.9: both critical values are 1 - 1/a^2 = 0.5556 (scalar:
  // Sinopoli et al. for the filter, the scalar modified Riccati equation for the control).
  const double a = 1.5, lambda = 0.9, nu = 0.9;
  const SeparatedLqg r = separated_lqg(Scalar(a, 1 - lambda, 1 - nu));
  EXPECT_EQ(r.verdict, LqgVerdict::kBounded) << r.reason;
  ASSERT_TRUE(r.estimator.exact);
  EXPECT_NEAR(*r.estimator.exact, 1 - 1 / (a * a), kFewRoundings);
  EXPECT_LE(r.controller.lower, 1 / (a * a));
  EXPECT_GE(r.controller.upper, 1 / (a * a) - kBisectionBracket);
  EXPECT_LT(r.controller.upper - r.controller.lower, kUndecidedProbes);
  // The controller: the closed-form root of the scalar modified Riccati equation, and
  // L = S a / (1 + S).
  const double S = ScalarControlRiccati(a, nu);
  ASSERT_TRUE(r.control.summary.converged());
  EXPECT_NEAR(r.control.S(0, 0), S, kAgreement * S);
  EXPECT_NEAR(r.control.L(0, 0), S * a / (1 + S), kAgreement);
  // The bounds, from their closed forms: Sl = W / (1 - (1 - lambda) a^2), Pb the MARE root,
  // the filtered ones (1 - lambda) Sl and Pb - lambda Pb^2 / (Pb + 1), and
  // J = tr(S W) + M E[P_{k|k}] with M = a^2 S + 1 - S.
  const double Sl = 1 / (1 - (1 - lambda) * a * a), Pb = ScalarMare(a, lambda);
  const double M = a * a * S + 1 - S;
  ASSERT_TRUE(r.cost_lower && r.cost_upper && r.cost_state_feedback);
  EXPECT_NEAR(*r.cost_state_feedback, S, kAgreement * S);
  EXPECT_NEAR(*r.cost_lower, S + M * (1 - lambda) * Sl, kScalarRiccatiClosedForm);
  EXPECT_NEAR(*r.cost_upper, S + M * (Pb - lambda * Pb * Pb / (Pb + 1)), kScalarRiccatiClosedForm);
  EXPECT_LT(*r.cost_lower, *r.cost_upper);
  // The loop itself, simulated: its average cost lies between the bounds (4 standard errors
  // of slack; (1 - lambda) a^4 = 0.51 < 1, so the cost has a finite variance).
  const auto [mean, se] = SimulatedCost(a, lambda, nu, r.control.L(0, 0), 400, 2000, 7);
  EXPECT_GT(mean, *r.cost_lower - 4 * se);
  EXPECT_LT(mean, *r.cost_upper + 4 * se);
  EXPECT_LT(se, 0.02 * mean);
}

TEST(SeparatedLqg, NoSensorLossIsTheSteadyStateLqgCost) {
  // lambda = 1: the filter converges to the steady-state Kalman filter, E[P_{k|k}] is the
  // DARE's filtered covariance, and J_max is the exact cost (J_min drops the error term).
  const double a = 1.5, nu = 0.8;
  const SeparatedLqg r = separated_lqg(Scalar(a, 0, 1 - nu));
  ASSERT_TRUE(r.cost_upper);
  const double S = ScalarControlRiccati(a, nu), P = ScalarMare(a, 1), Pf = P - P * P / (P + 1);
  EXPECT_NEAR(*r.cost_upper, S + (a * a * S + 1 - S) * Pf, kScalarRiccatiClosedForm);
  const auto [mean, se] = SimulatedCost(a, 1, nu, r.control.L(0, 0), 400, 2000, 11);
  EXPECT_NEAR(mean, *r.cost_upper, 4 * se);
}

TEST(SeparatedLqg, VerdictsOnBothSidesOfBothCriticalValues) {
  const double a = 1.5, critical = 1 - 1 / (a * a);  // 0.5556 for both links
  // The actuator's arrival below nu_c: no controller keeps the cost bounded.
  EXPECT_EQ(separated_lqg(Scalar(a, 0.1, 1 - (critical - 0.02))).verdict, LqgVerdict::kUnbounded);
  // The sensor's arrival below lambda_c: the estimation error diverges.
  const SeparatedLqg sensor = separated_lqg(Scalar(a, 1 - (critical - 0.02), 0.1));
  EXPECT_EQ(sensor.verdict, LqgVerdict::kUnbounded);
  EXPECT_FALSE(sensor.cost_lower);
  // Just above both: bounded, with both cost bounds.
  const SeparatedLqg above = separated_lqg(Scalar(a, 1 - (critical + 0.02), 1 - (critical + 0.02)));
  EXPECT_EQ(above.verdict, LqgVerdict::kBounded) << above.reason;
  EXPECT_TRUE(above.cost_upper);
}

TEST(SeparatedLqg, DegenerateFilterBetweenTheBoundsIsUndetermined) {
  // A = diag(2, -2), C = [1, 1]: lambda_c lies in [0.75, 15/16] and no theorem gives it;
  // at lambda = 0.85 the verdict cannot be decided (B = I: the control side is fine,
  // its critical loss probability 1/rho(A)^2 = 0.25 > 0.1).
  SeparatedLqgProblem p;
  p.A = Matrix{{2, 0}, {0, -2}};
  p.B = Matrix::Identity(2, 2);
  p.C = Matrix{{1, 1}};
  p.W = p.Q = p.R = Matrix::Identity(2, 2);
  p.V = M1(1);
  p.sensor_loss = 0.15;
  p.actuator_loss = 0.1;
  const SeparatedLqg r = separated_lqg(p);
  EXPECT_EQ(r.verdict, LqgVerdict::kUndetermined);
  EXPECT_NE(r.reason.find("between the bounds"), std::string::npos) << r.reason;
  EXPECT_TRUE(r.cost_lower);
  EXPECT_FALSE(r.cost_upper);  // the MARE has no fixed point at 0.85 < 15/16
}

TEST(SeparatedLqg, ControllerCriticalValueIsElias) {
  // One input: p_c = 1 / prod |unstable eigenvalues|^2 (Elia 2005) = 1 / (1.2^2 1.1^2).
  SeparatedLqgProblem p;
  p.A = Matrix{{1.2, 1}, {0, 1.1}};
  p.B = Matrix{{0}, {1}};
  p.C = Matrix{{1, 0}};
  p.W = p.Q = Matrix::Identity(2, 2);
  p.V = p.R = M1(1);
  const SeparatedLqg r = separated_lqg(p);
  const double elia = 1 / (1.44 * 1.21);
  EXPECT_LE(r.controller.lower, elia);
  EXPECT_GE(r.controller.upper, elia);
  // Probes within ~1e-4 of p_c stay undecided within their iteration budget here (the
  // value iteration slows like 1/|p - p_c|): the bracket is as narrow as the probes decided.
  EXPECT_LT(r.controller.upper - r.controller.lower, kUndecidedProbesSlow);
}

TEST(SeparatedLqg, RejectsBadInput) {
  SeparatedLqgProblem p = Scalar(1.5, 0.1, 0.1);
  p.V = M1(0);
  EXPECT_THROW(separated_lqg(p), std::invalid_argument);
  p = Scalar(1.5, 1.5, 0.1);
  EXPECT_THROW(separated_lqg(p), std::invalid_argument);
  p = Scalar(1.5, 0.1, 0.1);
  p.C = Matrix::Identity(2, 2);
  EXPECT_THROW(separated_lqg(p), std::invalid_argument);
}

}  // namespace
}  // namespace covop::design
