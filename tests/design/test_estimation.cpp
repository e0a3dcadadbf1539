// Tests for design/estimation.hpp: the intermittent Kalman filter's critical arrival
// probability bounds and expected-covariance bounds, against closed forms (the scalar
// MARE is a quadratic, the lower bound a geometric series), the theorems' exact cases, and
// a Monte Carlo of the random Riccati recursion itself.
#include <gtest/gtest.h>

#include <cmath>

#include "covop/design/estimation.hpp"
#include "support/tolerances.hpp"

namespace covop::design {
namespace {

using covop::testing::kBisectionBracket;
using covop::testing::kFewRoundings;
using covop::testing::kMareFixedPointResidual;
using covop::testing::kQuoted12DigitsSlack;
using covop::testing::kUndecidedProbes;

Matrix M(std::initializer_list<std::initializer_list<double>> rows) {
  Matrix out(static_cast<Eigen::Index>(rows.size()), static_cast<Eigen::Index>(rows.begin()->size()));
  Eigen::Index i = 0;
  for (const auto& row : rows) {
    Eigen::Index j = 0;
    for (const double v : row) out(i, j++) = v;
    ++i;
  }
  return out;
}

// a = 1.5, c = 1, W = V = 1: lambda_c = 1 - 1/a^2 exactly (both bounds); at lambda = 0.8
// the MARE's fixed point is the positive root of (c^2 - a^2 c^2 + lambda a^2 c^2) X^2 +
// (V - a^2 V - W c^2) X - W V = 0, i.e. 0.55 X^2 - 2.25 X - 1 = 0: X = 4.495365996039; the
// lower bound W / (1 - (1 - lambda) a^2) = 1 / 0.55 = 1.818181818182.
TEST(IntermittentKalman, ScalarBoundsAndClosedForms) {
  const Matrix A = M({{1.5}}), C = M({{1.0}}), W = M({{1.0}}), V = M({{1.0}});
  const CriticalArrival c = critical_arrival_probability(A, C);
  EXPECT_NEAR(c.lower, 1 - 1 / 2.25, kFewRoundings);
  ASSERT_TRUE(c.exact.has_value()) << c.reason;
  EXPECT_NEAR(*c.exact, 1 - 1 / 2.25, kFewRoundings);
  EXPECT_NE(c.theorem.find("scalar"), std::string::npos);
  // The MARE bound equals it to the bisection's width, and its bracket is certified: the
  // iteration converges at the upper end (a fixed point to round-off), diverges at the lower.
  EXPECT_LE(c.upper_bracket.first, c.upper_bracket.second);
  EXPECT_EQ(c.upper, c.upper_bracket.second);
  EXPECT_LE(c.upper_bracket.first, 1 - 1 / 2.25 + kBisectionBracket);
  EXPECT_NEAR(c.upper, 1 - 1 / 2.25, kUndecidedProbes);
  EXPECT_GE(c.upper_residual, 0);
  EXPECT_LE(c.upper_residual, kMareFixedPointResidual);
  EXPECT_TRUE(c.summary.converged()) << c.summary.message;

  const ExpectedCovarianceBounds b = expected_covariance_bounds(A, C, W, V, 0.8);
  ASSERT_TRUE(b.lower && b.upper);
  EXPECT_NEAR((*b.lower)(0, 0), 1.818181818182, kQuoted12DigitsSlack);
  EXPECT_NEAR((*b.upper)(0, 0), 4.495365996039, kQuoted12DigitsSlack);
  // Below lambda_min neither exists.
  const ExpectedCovarianceBounds none = expected_covariance_bounds(A, C, W, V, 0.5);
  EXPECT_FALSE(none.lower);
  EXPECT_FALSE(none.upper);
}

// The random Riccati recursion P+ = a^2 P + W - gamma a^2 P^2 c^2 / (c^2 P + V), gamma ~
// Bernoulli(lambda): its mean at a large step lies between the two bounds (1.818... and
// 4.495...), the median too, and the result is the same bits for any thread count.
TEST(IntermittentKalman, MonteCarloMeanLiesBetweenTheBounds) {
  const Matrix A = M({{1.5}}), C = M({{1.0}}), I1 = M({{1.0}});
  const std::vector<int> record = {1, 50, 200};
  const RiccatiMonteCarlo one = random_riccati_monte_carlo(A, C, I1, I1, I1, SwitchProcess::bernoulli(0.2), 200, 40000,
                                                           7, 1, record, 4.495365996039);
  const RiccatiMonteCarlo two = random_riccati_monte_carlo(A, C, I1, I1, I1, SwitchProcess::bernoulli(0.2), 200, 40000,
                                                           7, 2, record, 4.495365996039);
  EXPECT_EQ(one.mean, two.mean);
  EXPECT_EQ(one.median, two.median);
  ASSERT_EQ(one.k, record);
  EXPECT_GT(one.mean.back(), 1.818181818182);
  EXPECT_LT(one.mean.back(), 4.495365996039);
  EXPECT_GT(one.exceedance.back(), 0.0);  // the tail reaches past the upper bound of the mean
  EXPECT_LT(one.exceedance.back(), 0.5);
  EXPECT_FALSE(one.diverged);
  // Step 1 from P_0 = 1: P_1 = a^2 + 1 - gamma a^2 / 2, a two-point law: mean
  // 3.25 - 0.8 * 1.125 = 2.35, within 4 standard errors.
  EXPECT_NEAR(one.mean.front(), 3.25 - 0.8 * 1.125, 4 * one.standard_error.front());
  // (1 - lambda) a^4 = 0.2 * 5.0625 > 1: E[P_k^2] grows without bound; at lambda = 0.9, 0.506 < 1.
  EXPECT_TRUE(riccati_second_moment_infinite(A, SwitchProcess::bernoulli(0.2)));
  EXPECT_FALSE(riccati_second_moment_infinite(A, SwitchProcess::bernoulli(0.1)));
}

// C invertible: A = [[1.25, 0], [1, 1.1]], C = I: both bounds are 1 - 1/1.25^2 = 0.36.
TEST(IntermittentKalman, InvertibleCGivesEqualBounds) {
  const CriticalArrival c = critical_arrival_probability(M({{1.25, 0}, {1, 1.1}}), M({{1, 0}, {0, 1}}));
  EXPECT_NEAR(c.lower, 0.36, kFewRoundings);
  ASSERT_TRUE(c.exact.has_value());
  EXPECT_NEAR(*c.exact, 0.36, kFewRoundings);
  EXPECT_NE(c.theorem.find("C invertible"), std::string::npos);
  EXPECT_NEAR(c.upper, 0.36, kUndecidedProbes);
  EXPECT_LE(c.upper_bracket.first, 0.36 + kBisectionBracket);
}

// One unstable eigenvalue: non-degenerate, lambda_c = 1 - 1/1.5^2. A = diag(2, -2) with
// C = [1, 1] is degenerate (the equiblock {2, -2} is not one-step observable through one
// output): no exact value, the reason says so, and the MARE bound lies above the lower one.
TEST(IntermittentKalman, DegenerateSystemsGetBoundsOnly) {
  const CriticalArrival one = critical_arrival_probability(M({{1.5, 0.3}, {0, 0.5}}), M({{1, 0}}));
  ASSERT_TRUE(one.exact.has_value()) << one.reason;
  EXPECT_NEAR(*one.exact, 1 - 1 / 2.25, kFewRoundings);
  EXPECT_NE(one.theorem.find("non-degenerate"), std::string::npos);
  EXPECT_EQ(non_degenerate(M({{2, 0}, {0, -2}}), M({{1, 1}})), std::optional<bool>(false));
  EXPECT_EQ(non_degenerate(M({{2, 0}, {0, -2}}), M({{1, 0}, {0, 1}})), std::optional<bool>(true));
  const CriticalArrival degenerate = critical_arrival_probability(M({{2, 0}, {0, -2}}), M({{1, 1}}));
  EXPECT_FALSE(degenerate.exact.has_value());
  EXPECT_NE(degenerate.reason.find("degenerate"), std::string::npos);
  EXPECT_NEAR(degenerate.lower, 0.75, kFewRoundings);
  EXPECT_GE(degenerate.upper, degenerate.lower);
  // A Schur: every arrival probability keeps E[P_k] bounded.
  const CriticalArrival schur = critical_arrival_probability(M({{0.5, 1}, {0, 0.9}}), M({{1, 0}}));
  ASSERT_TRUE(schur.exact.has_value());
  EXPECT_EQ(*schur.exact, 0.0);
  EXPECT_EQ(schur.lower, 0.0);
}

}  // namespace
}  // namespace covop::design
