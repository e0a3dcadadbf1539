// Tests for design::fit_growth (Ceres fit of m_k = s + c rho^(k - r) to Monte Carlo curves).
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>

#include "covop/design/growth_fit.hpp"
#include "support/tolerances.hpp"

namespace covop::design {
namespace {

using covop::testing::kSandwichIdentity;

/// m_k = s + c rho^k with Gaussian noise of relative size `noise`, k = 1..K.
void synthetic(double s, double c, double rho, double noise, int K, std::vector<double>& ks,
               std::vector<double>& m, std::vector<double>& se, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  ks.clear(); m.clear(); se.clear();
  for (int k = 1; k <= K; ++k) {
    const double truth = s + c * std::pow(rho, k);
    const double sigma = noise * truth;
    ks.push_back(k);
    m.push_back(std::max(0.0, truth + sigma * normal(rng)));
    se.push_back(sigma);
  }
}

TEST(GrowthFit, RecoversADecayWithinThreeStandardErrors) {
  std::vector<double> k, m, se;
  synthetic(3.0, 2.0, 0.7, 1e-4, 60, k, m, se, 1);
  GrowthFitOptions options;
  options.start_fraction = 0;
  const GrowthFit fit = fit_growth(k, m, se, options);
  ASSERT_TRUE(std::isfinite(fit.rho_se)) << fit.summary.message;
  EXPECT_LE(std::abs(fit.rho - 0.7), 3 * fit.rho_se) << fit.rho << " +/- " << fit.rho_se;
  EXPECT_LE(std::abs(fit.asymptote - 3.0), 3 * fit.asymptote_se);
  EXPECT_LT(fit.rho_se, 0.01);
}

TEST(GrowthFit, RecoversGrowthOverThirtyDecades) {
  std::vector<double> k, m, se;
  synthetic(0.0, 1.0, 1.25, 1e-3, 300, k, m, se, 2);  // 1.25^300 ~ 1e29
  const GrowthFit fit = fit_growth(k, m, se);
  ASSERT_TRUE(std::isfinite(fit.rho_se));
  EXPECT_LE(std::abs(fit.rho - 1.25), 3 * fit.rho_se) << fit.rho << " +/- " << fit.rho_se;
  EXPECT_LE(std::abs(fit.asymptote), 3 * fit.asymptote_se);  // s = 0 in the data
}

TEST(GrowthFit, FlatCurveDoesNotIdentifyTheRate) {
  std::vector<double> k, m, se;
  synthetic(5.0, 0.0, 0.5, 1e-2, 50, k, m, se, 3);
  const GrowthFit fit = fit_growth(k, m, se);
  EXPECT_TRUE(std::isinf(fit.rho_se));
  EXPECT_NEAR(fit.asymptote, 5.0, 3 * fit.asymptote_se);
}

TEST(GrowthFit, ReportsDegreesOfFreedomAndIdentityCorrelationChangesNothing) {
  std::vector<double> k, m, se;
  synthetic(3.0, 2.0, 0.7, 1e-4, 60, k, m, se, 2);
  GrowthFitOptions options;
  options.start_fraction = 0;
  const GrowthFit independent = fit_growth(k, m, se, options);
  EXPECT_EQ(independent.degrees_of_freedom, 60 - 3);  // 60 points, 3 parameters
  EXPECT_EQ(independent.standard_errors, "independent steps");
  // The sandwich with C = I is (J^T J)^-1 J^T J (J^T J)^-1 = (J^T J)^-1: the same errors.
  options.correlation = Matrix::Identity(60, 60);
  const GrowthFit sandwich = fit_growth(k, m, se, options);
  EXPECT_NE(sandwich.standard_errors.find("sandwich"), std::string::npos);
  EXPECT_NEAR(sandwich.rho_se, independent.rho_se, kSandwichIdentity * independent.rho_se);
  EXPECT_NEAR(sandwich.asymptote_se, independent.asymptote_se, kSandwichIdentity * independent.asymptote_se);
  options.correlation = Matrix::Identity(59, 59);
  EXPECT_THROW(fit_growth(k, m, se, options), std::invalid_argument);
}

TEST(GrowthFit, SandwichErrorsFollowCorrelatedNoise) {
  // Noise correlated between steps like estimates from the same paths: an AR(1) process with
  // coefficient phi = 0.9 in the standardised errors (correlation phi^|i - j|). Over 200
  // replications the spread of rho_fitted must match the sandwich standard error (within
  // 30%, the sampling error of a spread from 200 draws is ~5%), while the independent-steps
  // error understates it by about sqrt((1 + phi)/(1 - phi)) ~ 4.4 (the variance of a mean of
  // AR(1) terms).
  constexpr double phi = 0.9, s = 3.0, c = 2.0, rho = 0.97, noise = 1e-3;
  constexpr int K = 60, kReplications = 200;
  Matrix C(K, K);
  for (int i = 0; i < K; ++i)
    for (int j = 0; j < K; ++j) C(i, j) = std::pow(phi, std::abs(i - j));
  std::mt19937_64 rng(7);
  std::normal_distribution<double> normal;
  std::vector<double> fitted;
  double mean_sandwich = 0, mean_independent = 0;
  for (int r = 0; r < kReplications; ++r) {
    std::vector<double> k, m, se;
    double e = normal(rng);
    for (int i = 1; i <= K; ++i) {
      const double truth = s + c * std::pow(rho, i);
      if (i > 1) e = phi * e + std::sqrt(1 - phi * phi) * normal(rng);
      k.push_back(i);
      se.push_back(noise * truth);
      m.push_back(truth + noise * truth * e);
    }
    GrowthFitOptions options;
    options.start_fraction = 0;
    const GrowthFit independent = fit_growth(k, m, se, options);
    options.correlation = C;
    const GrowthFit sandwich = fit_growth(k, m, se, options);
    fitted.push_back(sandwich.rho);
    mean_sandwich += sandwich.rho_se / kReplications;
    mean_independent += independent.rho_se / kReplications;
  }
  double mean = 0, spread = 0;
  for (double f : fitted) mean += f / kReplications;
  for (double f : fitted) spread += (f - mean) * (f - mean) / (kReplications - 1);
  spread = std::sqrt(spread);
  EXPECT_NEAR(mean_sandwich, spread, 0.3 * spread) << "independent-steps se " << mean_independent;
  EXPECT_LT(mean_independent, 0.5 * spread);
}

TEST(GrowthFit, BadInputThrows) {
  EXPECT_THROW(fit_growth({1, 2, 3}, {1, 2}, {1, 1, 1}), std::invalid_argument);
  EXPECT_THROW(fit_growth({1, 2, 3, 4}, {1, 2, 3, 4}, {1, 1, 1, 1}), std::invalid_argument);  // < 4 after 5%? no: k=1 cut
  EXPECT_THROW(fit_growth({1, 3, 2, 4, 5}, {1, 1, 1, 1, 1}, {1, 1, 1, 1, 1}), std::invalid_argument);
  EXPECT_THROW(fit_growth({1, 2, 3, 4, 5}, {1, -1, 1, 1, 1}, {1, 1, 1, 1, 1}), std::invalid_argument);
  GrowthFitOptions bad;
  bad.start_fraction = 1;
  EXPECT_THROW(bad.validate(), std::invalid_argument);
}

}  // namespace
}  // namespace covop::design
