// Tests for design::fit_growth (Ceres fit of m_k = s + c rho^(k - r) to Monte Carlo curves).
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>

#include "covop/design/growth_fit.hpp"

namespace covop::design {
namespace {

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
