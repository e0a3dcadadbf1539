// Tests for design/riccati.hpp: the modified Riccati equation (Bernoulli losses), the
// coupled Riccati equations (Markov losses) and the policy evaluation of a gain.
#include <gtest/gtest.h>

#include "support/matrices.hpp"
#include "support/tolerances.hpp"

#include <cmath>
#include <limits>
#include <stdexcept>

#include "covop/design/dare.hpp"
#include "covop/design/nlopt_driver.hpp"
#include "covop/design/riccati.hpp"
#include "covop/lyapunov/generalized.hpp"
#include "covop/lyapunov/markov.hpp"
#include "covop/lyapunov/stability.hpp"

using covop::testing::kAgreement;
using covop::testing::kFiniteDifferenceRiccati;
using covop::testing::kScalarPolicyIteration;

namespace covop::design {
namespace {

using covop::testing::kRequestedBracketWidth;
using covop::testing::kStationaryGradient;
using covop::testing::make;
using covop::testing::scalar;

constexpr double kEps = std::numeric_limits<double>::epsilon();

// Pendulum example (examples/pendulum-2x2.json): one input, unstable eigenvalues 1.2 and
// 1.1, so p_c = 1/(1.2 * 1.1)^2 (Elia 2005; docs/theory.md §2.6).
const Matrix kPendulumA = make(2, 2, {1.2, 1.0, 0.0, 1.1});
const Matrix kPendulumB = make(2, 1, {0.0, 1.0});
const double kPendulumCritical = 1 / ((1.2 * 1.1) * (1.2 * 1.1));

// A two-input 3x3 plant (examples/two-input-3x3-markov.json's A and B).
const Matrix kTwoInputA = make(3, 3, {1.1, 0.3, 0.0, 0.0, 0.8, 0.4, 0.2, 0.0, 1.05});
const Matrix kTwoInputB = make(3, 2, {1.0, 0.0, 0.0, 0.0, 0.0, 1.0});

Matrix I(int n) { return Matrix::Identity(n, n); }

/// Positive root of the scalar modified Riccati equation: with S(r + b^2 S) cleared,
/// (p a^2 - 1) S^2 + (q + (a^2 - 1) r) S + q r = 0 for b = 1 (derived in the comment of
/// ScalarModifiedRiccatiMatchesClosedForm).
double scalar_modified_riccati(double a, double q, double r, double p) {
  const double linear = q + (a * a - 1) * r;
  const double leading = 1 - p * a * a;
  return (linear + std::sqrt(linear * linear + 4 * q * r * leading)) / (2 * leading);
}

TEST(ModifiedRiccati, ScalarModifiedRiccatiMatchesClosedForm) {
  // S = q + a^2 S - (1-p) a^2 S^2/(r + S) (b = 1). Multiplying by (r + S):
  // 0 = q r + (q + (a^2 - 1) r) S + (p a^2 - 1) S^2, positive root when p a^2 < 1.
  const double a = 3.3, q = 1, r = 1, p = 0.05;
  const auto result = modified_riccati(scalar(a), scalar(1), scalar(q), scalar(r), scalar(1), p);
  ASSERT_TRUE(result.summary.converged()) << result.summary.message;
  const double S = scalar_modified_riccati(a, q, r, p);
  EXPECT_NEAR(result.S(0, 0), S, kScalarPolicyIteration * S);
  EXPECT_NEAR(result.L(0, 0), a * S / (r + S), kScalarPolicyIteration * a);  // L = a S/(r + b^2 S)
  ASSERT_TRUE(result.cost);
  EXPECT_NEAR(*result.cost, S, kScalarPolicyIteration * S);  // J = tr(S W), W = 1
  EXPECT_LT(result.summary.relative_residual, kScalarPolicyIteration);
}

TEST(ModifiedRiccati, NoLossesReducesToTheDare) {
  const auto lq = modified_riccati(kPendulumA, kPendulumB, I(2), I(1), I(2), 0.0);
  const auto dare_result = dare(kPendulumA, kPendulumB, I(2), I(1));
  ASSERT_TRUE(lq.summary.converged());
  EXPECT_LT((lq.S - dare_result.S).norm(), kAgreement * dare_result.S.norm());
  EXPECT_LT((lq.L - dare_result.L).norm(), kAgreement * dare_result.L.norm());
}

TEST(ModifiedRiccati, ConvergesJustBelowTheCriticalProbability) {
  // 0.999 p_c: the solution exists (Schenato et al. 2007, Thm 3) and is large, ~1/(p_c - p).
  const double p = 0.999 * kPendulumCritical;
  const auto result = modified_riccati(kPendulumA, kPendulumB, I(2), I(1), I(2), p);
  ASSERT_TRUE(result.summary.converged()) << result.summary.message;
  EXPECT_EQ(result.summary.method_used, "value iteration + policy iteration");
  EXPECT_LT(result.summary.relative_residual, 1e3 * kEps);
  EXPECT_LT(result.rho, 1.0);
  // Re-verified by lyapunov/: the gain is mean-square stabilizing at p.
  const Matrix G = kPendulumA - kPendulumB * result.L;
  EXPECT_LT(lyapunov::spectral_radius(lyapunov::BernoulliOperator(kPendulumA, G, p)).value, 1.0);
  EXPECT_GT(lyapunov::critical_loss_probability(kPendulumA, G).critical_p, p);
}

TEST(ModifiedRiccati, ReportsNonExistenceJustAboveTheCriticalProbability) {
  // 1.001 p_c < 1/rho(A)^2 = 0.694: no shortcut certificate applies, the iteration
  // itself must diverge.
  const double p = 1.001 * kPendulumCritical;
  ASSERT_LT(p * 1.44, 1.0);
  const auto result = modified_riccati(kPendulumA, kPendulumB, I(2), I(1), I(2), p);
  EXPECT_EQ(result.summary.termination, Termination::kNoSolution);
  EXPECT_NE(result.summary.message.find("diverged"), std::string::npos) << result.summary.message;
  EXPECT_EQ(result.L.size(), 0);
  EXPECT_FALSE(result.cost);
}

TEST(ModifiedRiccati, ScalarCriticalProbabilityBothSides) {
  // B invertible: p_c = 1/a^2 (a = 3.3, the paper's scalar plant). Above it the
  // certificate p a^2 >= 1 applies.
  const double a = 3.3, pc = 1 / (a * a);
  const auto below = modified_riccati(scalar(a), scalar(1), scalar(1), scalar(1), scalar(1), 0.999 * pc);
  ASSERT_TRUE(below.summary.converged()) << below.summary.message;
  EXPECT_NEAR(below.S(0, 0), scalar_modified_riccati(a, 1, 1, 0.999 * pc),
              kScalarPolicyIteration * below.S(0, 0) * 1e3);  // S ~ 1e3 here: conditioning ~ 1/(p_c - p)
  const auto above = modified_riccati(scalar(a), scalar(1), scalar(1), scalar(1), scalar(1), 1.001 * pc);
  EXPECT_EQ(above.summary.termination, Termination::kNoSolution);
}

TEST(ModifiedRiccati, CriticalProbabilityBracketContainsEliaLimit) {
  IntermittentLqOptions options;
  options.max_iterations = 200'000;
  const auto bracket = riccati_critical_probability(kPendulumA, kPendulumB, kRequestedBracketWidth, options);
  ASSERT_TRUE(bracket.summary.converged()) << bracket.summary.message;
  EXPECT_LE(bracket.lower, kPendulumCritical);
  EXPECT_GE(bracket.upper, kPendulumCritical);
  EXPECT_LE(bracket.upper - bracket.lower, kRequestedBracketWidth * bracket.upper);
  // The lower end is certified by its gain.
  const Matrix G = kPendulumA - kPendulumB * bracket.gain_at_lower;
  EXPECT_GE(lyapunov::critical_loss_probability(kPendulumA, G).critical_p, bracket.lower);
}

TEST(ModifiedRiccati, SchurPlantToleratesEveryLossProbability) {
  const Matrix A = make(2, 2, {0.5, 0.2, 0.0, 0.7});
  const auto bracket = riccati_critical_probability(A, kPendulumB);
  EXPECT_EQ(bracket.lower, 1.0);
  const auto result = modified_riccati(A, kPendulumB, I(2), I(1), I(2), 1.0);
  EXPECT_TRUE(result.summary.converged()) << result.summary.message;
}

TEST(CoupledRiccati, BernoulliChainEqualsModifiedRiccati) {
  // The Markov chain with q = 1 - p is i.i.d. with P(OFF) = p.
  const double p = 0.3;
  const auto bernoulli = modified_riccati(kTwoInputA, kTwoInputB, I(3), I(2), I(3), p);
  const auto markov = coupled_riccati(kTwoInputA, kTwoInputB, I(3), I(2), I(3), p, 1 - p);
  ASSERT_TRUE(bernoulli.summary.converged());
  ASSERT_TRUE(markov.summary.converged());
  EXPECT_LT((bernoulli.L - markov.L).norm(), kAgreement * bernoulli.L.norm());
  EXPECT_NEAR(*bernoulli.cost, *markov.cost, kAgreement * *bernoulli.cost);
}

TEST(CoupledRiccati, MarkovGainIsStationaryForTheCost) {
  // The coupled Riccati gain minimises J over static gains: the analytic gradient
  // vanishes there and perturbed gains cost more.
  const double p = 0.1, q = 0.6;  // examples/two-input-3x3-markov.json
  const LossSpec loss = LossSpec::markov(p, q);
  const auto result = coupled_riccati(kTwoInputA, kTwoInputB, I(3), I(2), I(3), p, q);
  ASSERT_TRUE(result.summary.converged()) << result.summary.message;
  EXPECT_LT(result.summary.relative_residual, 1e3 * kEps);
  const auto ev = evaluate_lq(kTwoInputA, kTwoInputB, I(3), I(2), I(3), loss, result.L, true);
  ASSERT_TRUE(ev.cost);
  EXPECT_NEAR(*ev.cost, *result.cost, kAgreement * *ev.cost);
  EXPECT_LT(ev.gradient.norm(), kStationaryGradient * *ev.cost);
  for (int i = 0; i < 6; ++i) {
    Matrix perturbed = result.L;
    perturbed(i % 2, i / 2) += 1e-3;
    const auto worse = evaluate_lq(kTwoInputA, kTwoInputB, I(3), I(2), I(3), loss, perturbed);
    ASSERT_TRUE(worse.cost);
    EXPECT_GT(*worse.cost, *result.cost);
  }
}

TEST(CoupledRiccati, OffModeCertificate) {
  // (1 - q) rho(A)^2 >= 1: staying OFF alone diverges, whatever the gain.
  const auto result = coupled_riccati(kPendulumA, kPendulumB, I(2), I(1), I(2), 0.1, 0.2);
  EXPECT_EQ(result.summary.termination, Termination::kNoSolution);
  EXPECT_NE(result.summary.message.find("(1 - q) rho(A)^2"), std::string::npos);
}

TEST(EvaluateLq, BernoulliCostMatchesGeneralizedLyapunov) {
  // Independent: J = tr((Q + (1-p) L^T R L) P_inf), P_inf from lyapunov's Kronecker solve.
  const double p = 0.2;
  const Matrix L = make(1, 2, {0.6, 1.5});
  const Matrix G = kPendulumA - kPendulumB * L;
  lyapunov::GeneralizedOptions options;
  options.method = lyapunov::GeneralizedMethod::kKronecker;
  const auto P = lyapunov::solve_generalized_lyapunov(lyapunov::BernoulliOperator(kPendulumA, G, p), I(2), options);
  ASSERT_TRUE(P.summary.converged());
  const double expected = ((I(2) + (1 - p) * L.transpose() * L) * P.P).trace();
  const auto ev = evaluate_lq(kPendulumA, kPendulumB, I(2), I(1), I(2), LossSpec::bernoulli(p), L);
  ASSERT_TRUE(ev.cost);
  EXPECT_NEAR(*ev.cost, expected, kAgreement * expected);
  EXPECT_LT((ev.X_closed + ev.X_open - P.P).norm(), kAgreement * P.P.norm());
}

TEST(EvaluateLq, MarkovCostMatchesMarkovSteadyState) {
  // Independent: J = tr((Q + L^T R L) X_ON) + tr(Q X_OFF) with lyapunov's Markov steady state.
  const double p = 0.1, q = 0.6;
  const Matrix L = dlqr(kTwoInputA, kTwoInputB, I(3), I(2)).L;
  const Matrix G = kTwoInputA - kTwoInputB * L;
  const auto steady = lyapunov::markov_steady_state(lyapunov::MarkovOperator(kTwoInputA, G, p, q), I(3));
  ASSERT_TRUE(steady.summary.converged());
  const double expected = ((I(3) + L.transpose() * L) * steady.closed).trace() + steady.open.trace();
  const auto ev = evaluate_lq(kTwoInputA, kTwoInputB, I(3), I(2), I(3), LossSpec::markov(p, q), L);
  ASSERT_TRUE(ev.cost);
  EXPECT_NEAR(*ev.cost, expected, kAgreement * expected);
}

TEST(EvaluateLq, UnstableGainHasNoCost) {
  const auto ev = evaluate_lq(kPendulumA, kPendulumB, I(2), I(1), I(2), LossSpec::bernoulli(0.1),
                              Matrix::Zero(1, 2));
  EXPECT_FALSE(ev.mean_square_stable);
  EXPECT_FALSE(ev.cost);
  EXPECT_GE(ev.rho, 1.0);
}

TEST(EvaluateLq, GradientMatchesFiniteDifferences) {
  for (const LossSpec& loss : {LossSpec::bernoulli(0.15), LossSpec::markov(0.1, 0.6)}) {
    const Matrix L0 = dlqr(kTwoInputA, kTwoInputB, I(3), I(2)).L * 0.9;
    const ScalarFunction cost = [&](const Vector& x, Vector*) {
      const Matrix L = Eigen::Map<const Matrix>(x.data(), 2, 3);
      return evaluate_lq(kTwoInputA, kTwoInputB, I(3), I(2), I(3), loss, L).cost.value();
    };
    const auto ev = evaluate_lq(kTwoInputA, kTwoInputB, I(3), I(2), I(3), loss, L0, true);
    const Vector analytic = Eigen::Map<const Vector>(ev.gradient.data(), ev.gradient.size());
    const Vector numeric = finite_difference_gradient(cost, Eigen::Map<const Vector>(L0.data(), L0.size()));
    EXPECT_LT((analytic - numeric).norm(), kFiniteDifferenceRiccati * analytic.norm())
        << "analytic " << analytic.transpose() << "\nnumeric  " << numeric.transpose();
  }
}

TEST(Riccati, BadInputThrowsNamingTheArgument) {
  const auto expect_throw = [](auto&& call, const std::string& fragment) {
    try {
      call();
      ADD_FAILURE() << "no throw, expected " << fragment;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
    }
  };
  expect_throw([] { modified_riccati(kPendulumA, kPendulumB, I(2), -I(1), I(2), 0.1); }, "R must be symmetric positive definite");
  expect_throw([] { modified_riccati(kPendulumA, kPendulumB, -I(2), I(1), I(2), 0.1); }, "Q must be symmetric positive semidefinite");
  expect_throw([] { modified_riccati(kPendulumA, kPendulumB, I(2), I(1), -I(2), 0.1); }, "W must be symmetric positive semidefinite");
  expect_throw([] { modified_riccati(kPendulumA, kPendulumB, I(2), I(1), I(2), 1.5); }, "p must be in [0, 1]");
  expect_throw([] { coupled_riccati(kPendulumA, kPendulumB, I(2), I(1), I(2), 0, 0); }, "p + q must be > 0");
  expect_throw([] { modified_riccati(kPendulumA, make(3, 1, {0, 0, 1}), I(2), I(1), I(2), 0.1); }, "B must be n x m");
  expect_throw([] { evaluate_lq(kPendulumA, kPendulumB, I(2), I(1), I(2), LossSpec::bernoulli(0.1), Matrix::Zero(2, 2)); },
               "L must be m x n");
  expect_throw([] { modified_riccati(Matrix::Identity(21, 21), Matrix::Identity(21, 1), I(21), I(1), I(21), 0.1); },
               "n <= 20");
  IntermittentLqOptions bad;
  bad.tolerance = 0;
  expect_throw([&] { modified_riccati(kPendulumA, kPendulumB, I(2), I(1), I(2), 0.1, bad); }, "tolerance");
}

}  // namespace
}  // namespace covop::design
