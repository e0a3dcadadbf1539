#include "covop/core/statistics.hpp"

#include <cmath>
#include <limits>
#include <vector>

#include <gtest/gtest.h>

#include "covop/core/errors.hpp"
#include "support/tolerances.hpp"

using covop::testing::kInverseNormalTolerance;
using covop::testing::kSmallSum;

namespace covop {
namespace {

using testing::kEps;

TEST(Statistics, MeanAndStandardErrorOfAKnownSample) {
  // Hand computation: mean 5, sum of squared deviations 32, s^2 = 32/7, se = sqrt(32/7/8).
  const std::vector<double> values = {2, 4, 4, 4, 5, 5, 7, 9};
  EXPECT_EQ(sample_mean(values), 5.0);
  EXPECT_NEAR(standard_error(values), std::sqrt(32.0 / 7.0 / 8.0), kSmallSum);
}

TEST(Statistics, StandardErrorIsInfiniteNotNaNForDegenerateInput) {
  const std::vector<double> one = {3};
  EXPECT_EQ(standard_error(one), std::numeric_limits<double>::infinity());
  const double inf = std::numeric_limits<double>::infinity();
  const std::vector<double> diverged = {1, inf, 2};
  EXPECT_EQ(sample_mean(diverged), inf);
  EXPECT_EQ(standard_error(diverged), inf);
  const std::vector<double> huge = {1e300, -1e300, 1e300};
  EXPECT_FALSE(std::isnan(standard_error(huge)));
}

TEST(Statistics, Type7QuantilesMatchHandValues) {
  // Type 7 (R's default): h = (N - 1) p. For 1..10 (N = 10): Q(0.25) at h = 2.25 -> 3.25,
  // Q(0.05) at h = 0.45 -> 1.45, median 5.5, Q(0.95) at h = 8.55 -> 9.55, Q(1) = 10.
  const std::vector<double> values = {7, 3, 10, 1, 5, 9, 2, 8, 6, 4};
  const std::vector<double> probs = {0, 0.05, 0.25, 0.5, 0.75, 0.95, 1};
  const std::vector<double> q = quantiles(values, probs);
  const std::vector<double> expected = {1, 1.45, 3.25, 5.5, 7.75, 9.55, 10};
  for (std::size_t i = 0; i < q.size(); ++i) EXPECT_NEAR(q[i], expected[i], 16 * kEps) << probs[i];
  EXPECT_EQ(median(values), 5.5);
  const std::vector<double> odd = {3, 1, 2};
  EXPECT_EQ(median(odd), 2.0);
  EXPECT_EQ(quantile(odd, 0.25), 1.5);
}

TEST(Statistics, QuantilesRejectBadProbabilities) {
  const std::vector<double> values = {1, 2};
  EXPECT_THROW(quantile(values, 1.5), InputError);
  const std::vector<double> unsorted = {0.5, 0.25};
  EXPECT_THROW(quantiles(values, unsorted), InputError);
  EXPECT_THROW(quantile(std::vector<double>{}, 0.5), InputError);
}

TEST(Statistics, HillRecoversTheIndexOfAnExactParetoSample) {
  // X_i = (i / (N + 1))^(-1/alpha), i = 1..N: the exact quantile grid of a Pareto(alpha)
  // law. For the top k of this grid, 1/alpha_hat = (1/k) sum log(X_(i)/X_(k+1))
  // = (1/alpha) (1/k) sum log((k+1)/i) -> 1/alpha (1 - O(log k / k)); with k = 1000 the
  // bias is below 0.4% (computed: sum_{i<=k} log((k+1)/i) / k = 0.99655... for k = 1000).
  constexpr double kAlpha = 2.4;
  constexpr int kN = 100000;
  std::vector<double> values(kN);
  for (int i = 1; i <= kN; ++i) values[i - 1] = std::pow(static_cast<double>(i) / (kN + 1), -1 / kAlpha);
  const auto alpha = hill_tail_index(values, 1000);
  ASSERT_TRUE(alpha.has_value());
  EXPECT_NEAR(*alpha, kAlpha, 0.01 * kAlpha);
  EXPECT_EQ(default_hill_top(kN), 316);
  EXPECT_EQ(default_hill_top(10000), 100);
  EXPECT_FALSE(hill_tail_index(values, 0).has_value());
  EXPECT_FALSE(hill_tail_index(values, kN).has_value());
  const std::vector<double> flat = {1, 1, 1, 1};
  EXPECT_FALSE(hill_tail_index(flat, 2).has_value());
}

TEST(Statistics, InverseNormalCdfMatchesKnownQuantiles) {
  // Reference: Python 3.11 statistics.NormalDist().inv_cdf (Wichura's AS241, ~1e-16).
  struct Case {
    double p, z;
  };
  const Case cases[] = {{0.5, 0.0},
                        {0.975, 1.9599639845400536},
                        {0.995, 2.5758293035489},
                        {0.9999, 3.7190164854557084},
                        {1e-10, -6.361340902404056},
                        {0.02425, -1.9729610513118845},
                        {0.9875, 2.2414027276049464},
                        {0.99375, 2.4977054744123737}};
  for (const auto& c : cases)
    EXPECT_NEAR(inverse_normal_cdf(c.p), c.z, kInverseNormalTolerance * std::max(1.0, std::fabs(c.z))) << c.p;
  EXPECT_EQ(inverse_normal_cdf(0), -std::numeric_limits<double>::infinity());
  EXPECT_EQ(inverse_normal_cdf(1), std::numeric_limits<double>::infinity());
  EXPECT_THROW(inverse_normal_cdf(-0.1), InputError);
  // Property: Phi(Phi^{-1}(p)) = p across the lower tail (the upper one follows by symmetry).
  // The relative condition number of Phi at x is x phi(x) / Phi(x) ~ 1 + x^2, so a quantile
  // good to a few ulps gives p back to a few (1 + x^2) ulps.
  for (double p = 1e-300; p < 0.5; p *= 7.3) {
    const double x = inverse_normal_cdf(p);
    EXPECT_NEAR(normal_cdf(x), p, 8 * (1 + x * x) * kEps * p) << p;
  }
}

TEST(Statistics, BonferroniIntervalsWidenWithTheFamily) {
  // m = 1: the ordinary 95% interval, z = 1.959963984540054; m = 4: z = Phi^{-1}(1 - 0.05/8)
  // = 2.4977054744123737 (AS241 values as above).
  EXPECT_NEAR(bonferroni_z(1, 0.95), 1.9599639845400536, kInverseNormalTolerance * 2);
  EXPECT_NEAR(bonferroni_z(4, 0.95), 2.4977054744123737, kInverseNormalTolerance * 3);
  const std::vector<double> means = {1, 2, std::numeric_limits<double>::infinity(), 3};
  const std::vector<double> errors = {0.1, 0.2, std::numeric_limits<double>::infinity(),
                                      std::numeric_limits<double>::infinity()};
  const auto intervals = bonferroni_normal_intervals(means, errors, 0.95);
  ASSERT_EQ(intervals.size(), 4u);
  const double z = bonferroni_z(4, 0.95);
  EXPECT_EQ(intervals[0].first, 1 - z * 0.1);
  EXPECT_EQ(intervals[1].second, 2 + z * 0.2);
  EXPECT_EQ(intervals[2].first, std::numeric_limits<double>::infinity());
  EXPECT_EQ(intervals[3].first, -std::numeric_limits<double>::infinity());
  EXPECT_EQ(intervals[3].second, std::numeric_limits<double>::infinity());
  EXPECT_THROW(bonferroni_z(0, 0.95), InputError);
  EXPECT_THROW(bonferroni_z(2, 1.0), InputError);
}

}  // namespace
}  // namespace covop
