// The paper's closed forms and the exact scalar results, against the reference values
// of the paper's example (paper-bernoulli-scalar.json: alpha = 3.3, b = 1, l = 2.9, C = 6, p = 0.05,
// sigma_w^2 = 1, epsilon = 1e-6) and hand-derived closed forms.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <numbers>

#include "covop/lyapunov/paper.hpp"
#include "lyapunov/fixtures.hpp"
#include "support/tolerances.hpp"

namespace covop::lyapunov {
namespace {

using covop::testing::kCancellingClosedForm;
using covop::testing::kFewRoundings;
using covop::testing::kGridBelowOptimum;
using covop::testing::kGridResolution;
using covop::testing::kQuoted11Decimals;
using covop::testing::kQuoted12Digits;
using covop::testing::kQuotedIterative;
using covop::testing::kRootEquationResidual;
using covop::testing::kSmallSolveClosedForm;
using covop::testing::kTailIndexAtCritical;

constexpr double kAlpha = 3.3, kClosed = 0.4, kB = 1.0, kL = 2.9, kCapacity = 6.0, kP = 0.05;
constexpr double kStepEpsilon = 1e-6;  // the paper's small constant in the step-size recursion (an input)

TEST(Paper, Theorem4FiniteCapacity) {
  // eta = 2 pi e / 2^12, G = 2.9^2 / 12; p < (1 - 0.16 - eta G) / (10.89 - 0.16 - eta G).
  const double eta_g = paper::eta(kCapacity) * paper::quant_weight(kB, 2.9);
  EXPECT_NEAR(paper::theorem4_critical_p(kAlpha, kB, kL, kCapacity),
              (1 - 0.16 - eta_g) / (10.89 - 0.16 - eta_g), kQuoted12Digits);
  EXPECT_NEAR(paper::theorem4_critical_p(kAlpha, kB, kL, kCapacity), 0.0780340831305,
              kQuoted12Digits);
  EXPECT_NEAR(*paper::theorem4_variance(kAlpha, kB, kL, kP, kCapacity, kStepEpsilon, 1.0),
              3.32531282347, kQuoted11Decimals);
  EXPECT_NEAR(paper::theorem4_floor_bits(kAlpha), 1.97708035929, kQuoted12Digits);
}

TEST(Paper, Theorem4InfiniteCapacityIsTheExactScalarAnswer) {
  EXPECT_NEAR(paper::theorem4_critical_p(kAlpha, kB, kL, INFINITY), 0.078285181733458,
              kQuoted12Digits);
  EXPECT_NEAR(scalar_exact::critical_p(kAlpha, kClosed), 0.078285181733458, kQuoted12Digits);
  EXPECT_NEAR(*paper::theorem4_variance(kAlpha, kB, kL, kP, INFINITY, kStepEpsilon, 1.0),
              3.294892915980, kQuoted12Digits);
}

TEST(Paper, Theorem4BelowTheFloorAndAboveTheBound) {
  // Part 3: C <= floor is "always unstable"; the variance formula has no value there,
  // nor above the p bound.
  EXPECT_EQ(paper::theorem4_critical_p(kAlpha, kB, kL, 1.9), 0.0);
  EXPECT_FALSE(paper::theorem4_variance(kAlpha, kB, kL, kP, 1.9, kStepEpsilon, 1.0).has_value());
  EXPECT_FALSE(paper::theorem4_variance(kAlpha, kB, kL, 0.2, kCapacity, kStepEpsilon, 1.0).has_value());
}

TEST(Paper, Theorem7) {
  // Scalar: (1 - c^2) / (alpha^2 - c^2), the same as Theorem 4 part 1.
  const covop::testing::PaperScalar loop;
  const paper::Theorem7 t = paper::theorem7(loop.A, loop.G);
  ASSERT_TRUE(t.applies);
  EXPECT_NEAR(*t.bound, 0.078285181733458, kQuoted12Digits);
  // Pendulum: ||A - BL||_2 = 1.741887705921 > 1, so it does not apply.
  const covop::testing::Pendulum pendulum;
  const paper::Theorem7 tp = paper::theorem7(pendulum.A, pendulum.G);
  EXPECT_FALSE(tp.applies);
  EXPECT_FALSE(tp.bound.has_value());
  EXPECT_NEAR(tp.A_spectral_norm, 1.756487401454, kQuoted12Digits);
  EXPECT_NEAR(tp.closed_loop_spectral_norm, 1.741887705921, kQuotedIterative);
}

TEST(ScalarExact, DataRateAndAlmostSureBounds) {
  // Data-rate theorem: p < (1/alpha^2 - 2^-12) / (1 - 2^-12) = 0.0916055885753.
  EXPECT_NEAR(scalar_exact::erasure_critical_p(kAlpha, kCapacity),
              (1 / 10.89 - std::exp2(-12)) / (1 - std::exp2(-12)), kQuoted12Digits);
  EXPECT_NEAR(scalar_exact::erasure_critical_p(kAlpha, kCapacity), 0.0916055885753, kQuoted12Digits);
  // At infinite capacity it is 1 / alpha^2 (Elia 2005's single-input limit).
  EXPECT_NEAR(scalar_exact::erasure_critical_p(kAlpha, INFINITY), 1 / 10.89, kQuoted12Digits);
  // Almost sure: p < -log|c| / (log|alpha| - log|c|) = 0.434217135844.
  EXPECT_NEAR(scalar_exact::almost_sure_critical_p(kAlpha, kClosed),
              -std::log(0.4) / (std::log(3.3) - std::log(0.4)), kQuoted12Digits);
  EXPECT_NEAR(scalar_exact::almost_sure_critical_p(kAlpha, kClosed), 0.434217135844, kQuoted12Digits);
}

TEST(ScalarExact, TailIndex) {
  // kappa solves 0.05 * 3.3^k + 0.95 * 0.4^k = 1; docs/theory.md §2.5 quotes kappa ~ 2.4.
  const auto kappa = scalar_exact::tail_index(kAlpha, kClosed, kP);
  ASSERT_TRUE(kappa.has_value());
  EXPECT_NEAR(kP * std::pow(kAlpha, *kappa) + (1 - kP) * std::pow(kClosed, *kappa), 1.0, kRootEquationResidual);
  EXPECT_NEAR(*kappa, 2.4, 0.05);
  // kappa > 2 <=> E x^2 finite <=> p < p*: at p* exactly kappa = 2.
  EXPECT_NEAR(*scalar_exact::tail_index(kAlpha, kClosed, 0.078285181733458), 2.0, kTailIndexAtCritical);
  // Not almost surely stable: no stationary law, no tail index.
  EXPECT_FALSE(scalar_exact::tail_index(kAlpha, kClosed, 0.5).has_value());
}

// The paper's verdict on its own loop, by closed forms: with A = diag(1.2, 0.5), B = I and
// L = diag(1, 0), G = A - BL = diag(0.2, 0.5), so ||G||_2 = 0.5 and ||A||_2 = 1.2; Theorem 7
// bounds p by (1 - 0.25)/(1.44 - 0.25) = 0.75/1.19, Theorems 13/16 bound p/q by
// (1 - 0.25)/(1.44 - 1) = 0.75/0.44. A gain with ||A - BL||_2 >= 1 gets no verdict, and the
// scalar plant at finite capacity is judged by Theorem 4 (its part-2 bound).
TEST(PaperVerdict, TheTheoremThatAppliesAndItsBound) {
  const Matrix A = (Matrix(2, 2) << 1.2, 0.0, 0.0, 0.5).finished();
  const Matrix B = Matrix::Identity(2, 2);
  const Matrix L = (Matrix(2, 2) << 1.0, 0.0, 0.0, 0.0).finished();
  const double inf = std::numeric_limits<double>::infinity();
  const paper::Verdict stable = paper::verdict(A, B, L, 0.5, std::nullopt, inf);
  ASSERT_TRUE(stable.bound.has_value());
  EXPECT_NEAR(*stable.bound, 0.75 / 1.19, kSmallSolveClosedForm);
  EXPECT_EQ(stable.verdict, paper::PaperVerdict::kStable);
  EXPECT_NE(stable.rule.find("Theorem 7"), std::string::npos);
  EXPECT_EQ(paper::verdict(A, B, L, 0.7, std::nullopt, inf).verdict, paper::PaperVerdict::kUnstable);
  const paper::Verdict markov = paper::verdict(A, B, L, 0.1, 0.5, inf);
  ASSERT_TRUE(markov.bound.has_value());
  EXPECT_NEAR(*markov.bound, 0.75 / 0.44, kCancellingClosedForm);
  EXPECT_EQ(markov.verdict, paper::PaperVerdict::kStable);  // p/q = 0.2
  EXPECT_EQ(paper::verdict(A, B, L, 0.9, 0.5, inf).verdict, paper::PaperVerdict::kUnstable);  // p/q = 1.8
  const paper::Verdict none = paper::verdict(A, B, Matrix::Zero(2, 2), 0.1, std::nullopt, inf);
  EXPECT_EQ(none.verdict, paper::PaperVerdict::kNone);  // ||A||_2 = 1.2 >= 1: Theorem 7's premise fails
  // The names that verify's outputs carry.
  EXPECT_EQ(to_string(paper::PaperVerdict::kStable), "stable");
  EXPECT_EQ(to_string(paper::PaperVerdict::kUnstable), "unstable");
  EXPECT_EQ(to_string(paper::PaperVerdict::kNone), "none");
  EXPECT_FALSE(none.bound.has_value());
  const Matrix a = Matrix::Constant(1, 1, 3.3), b = Matrix::Constant(1, 1, 1.0), l = Matrix::Constant(1, 1, 2.9);
  const paper::Verdict scalar = paper::verdict(a, b, l, 0.05, std::nullopt, 6.0);
  EXPECT_NE(scalar.rule.find("Theorem 4"), std::string::npos);
  ASSERT_TRUE(scalar.bound.has_value());
  EXPECT_EQ(*scalar.bound, paper::theorem4_critical_p(3.3, 1.0, 2.9, 6.0));
}

// Theorem 4's model with the best scalar gain: no gain l on a fine grid does better than
// the closed form, and the best grid gain comes within the grid's resolution; at infinite
// capacity it is 1/alpha^2 (the deadbeat gain); below the floor no gain works.
TEST(PaperVerdict, BestGainCriticalProbabilityIsTheMaximumOverGains) {
  const double alpha = 3.3;
  for (const double C : {4.0, 6.0, 10.0}) {
    const std::optional<double> best = paper::theorem4_best_gain_critical_p(alpha, C);
    ASSERT_TRUE(best.has_value()) << C;
    double grid = 0;
    for (int i = 0; i <= 20000; ++i) grid = std::max(grid, paper::theorem4_critical_p(alpha, 1.0, 2.0 + 1.5 * i / 20000, C));
    EXPECT_LE(grid, *best * (1 + kGridBelowOptimum)) << C;
    EXPECT_GE(grid, *best * (1 - kGridResolution)) << C;
  }
  EXPECT_NEAR(*paper::theorem4_best_gain_critical_p(alpha, std::numeric_limits<double>::infinity()), 1 / (alpha * alpha), kFewRoundings);
  EXPECT_FALSE(paper::theorem4_best_gain_critical_p(alpha, 1.0).has_value());
}

}  // namespace
}  // namespace covop::lyapunov
