// Spectral radius and exact critical probabilities: reference values, closed forms,
// complex top eigenvalues, backends that agree, and the exact-vs-Theorem 7 property.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>

#include "covop/core/linalg.hpp"
#include "covop/lyapunov/paper.hpp"
#include "covop/lyapunov/stability.hpp"
#include "lyapunov/fixtures.hpp"
#include "support/random_systems.hpp"
#include "support/tolerances.hpp"

namespace covop::lyapunov {
namespace {

using covop::testing::kAgreement;
using covop::testing::kConstructedRadius;
using covop::testing::kCriticalRootResidual;
using covop::testing::kQuoted12Digits;
using covop::testing::kQuoted5Decimals;
using covop::testing::kQuotedIterative;
using covop::testing::kSolverResidual;
using covop::testing::kTinyCriticalRelative;
using covop::testing::kTwoCriticalAlgorithms;

constexpr double kEigenvalue = covop::testing::kSmallEigenvalue;

TEST(SpectralRadius, PaperScalarClosedForm) {
  // Scalar: rho(T_p) = p alpha^2 + (1-p) c^2 = 0.05 * 10.89 + 0.95 * 0.16 = 0.6965.
  const covop::testing::PaperScalar loop;
  EXPECT_NEAR(spectral_radius(BernoulliOperator(loop.A, loop.G, 0.05)).value, 0.6965, kEigenvalue);
}

TEST(SpectralRadius, PendulumReference) {
  // Rho(T_0.1) = 0.457334334497 for pendulum-2x2.json (gain quoted to 12 digits).
  const covop::testing::Pendulum loop;
  const SpectralRadius r = spectral_radius(BernoulliOperator(loop.A, loop.G, 0.1));
  ASSERT_TRUE(r.summary.converged());
  EXPECT_NEAR(r.value, 0.457334334497, kQuotedIterative);
}

TEST(SpectralRadius, SharedTopModulusAtPZero) {
  // At p = 0, T_0 = G (x) G; the pendulum's G has a complex pair, so the svec form has
  // three eigenvalues of modulus rho(G)^2 = 0.19355 (docs/theory.md §2.1). rho(T_0) = rho(G)^2.
  const covop::testing::Pendulum loop;
  const double expected = std::pow(covop::spectral_radius(loop.G), 2);
  EXPECT_NEAR(expected, 0.19355, kQuoted5Decimals);
  EXPECT_NEAR(spectral_radius(BernoulliOperator(loop.A, loop.G, 0.0)).value, expected, kEigenvalue);
}

TEST(SpectralRadius, ArnoldiMatchesClosedFormWithComplexTopEigenvalues) {
  // n = 16 > dense_max_n: G = 0.9 R(0.7) (+) 0.5 * random, with |lambda| = 0.9 on a
  // complex pair, so rho(T_0) = 0.81 is shared by several eigenvalues of G (x) G.
  std::mt19937_64 rng(5);
  const int n = 16;
  Matrix G = Matrix::Zero(n, n);
  G.topLeftCorner(2, 2) << 0.9 * std::cos(0.7), -0.9 * std::sin(0.7), 0.9 * std::sin(0.7),
      0.9 * std::cos(0.7);
  G.bottomRightCorner(n - 2, n - 2) = covop::testing::random_with_spectral_radius(n - 2, 0.5, rng);
  const Matrix A = covop::testing::random_with_spectral_radius(n, 1.1, rng);
  const SpectralRadius r = spectral_radius(BernoulliOperator(A, G, 0.0));
  ASSERT_TRUE(r.summary.converged()) << r.summary.brief();
  EXPECT_NEAR(r.value, 0.81, kConstructedRadius) << r.summary.method_used;
  // And at p = 1, rho(A (x) A) = rho(A)^2 = 1.21.
  EXPECT_NEAR(spectral_radius(BernoulliOperator(A, G, 1.0)).value, 1.21, kConstructedRadius);
}

TEST(SpectralRadius, ArnoldiAgreesWithDense) {
  std::mt19937_64 rng(11);
  for (int n : {13, 16}) {
    const Matrix A = covop::testing::random_with_spectral_radius(n, 1.2, rng);
    const Matrix G = covop::testing::random_with_spectral_radius(n, 0.8, rng);
    const BernoulliOperator op(A, G, 0.1);
    SpectralRadiusOptions dense;
    dense.dense_max_n = 100;
    const double ref = spectral_radius(op, dense).value;
    const SpectralRadius fast = spectral_radius(op);
    EXPECT_NE(fast.summary.method_used, "dense");
    EXPECT_NEAR(fast.value, ref, kAgreement * ref) << "n = " << n;
  }
}

TEST(CriticalProbability, PaperScalarClosedForm) {
  // p* = (1 - c^2) / (alpha^2 - c^2) = (1 - 0.16) / (10.89 - 0.16) = 0.078285181733458.
  const covop::testing::PaperScalar loop;
  const CriticalProbability crit = critical_loss_probability(loop.A, loop.G);
  EXPECT_TRUE(crit.stable_at_zero);
  EXPECT_NEAR(crit.critical_p, (1 - 0.16) / (10.89 - 0.16), kQuoted12Digits);
  EXPECT_NEAR(crit.critical_p, 0.078285181733458, kQuoted12Digits);
  ASSERT_EQ(crit.admissible.size(), 1u);
  EXPECT_TRUE(crit.admissible[0].lower_closed);
  EXPECT_LE(crit.summary.relative_residual, kSolverResidual);
}

TEST(CriticalProbability, PendulumReference) {
  // P* = 0.413218139362 for pendulum-2x2.json.
  const covop::testing::Pendulum loop;
  const CriticalProbability crit = critical_loss_probability(loop.A, loop.G);
  EXPECT_NEAR(crit.critical_p, 0.413218139362, kQuotedIterative);
  EXPECT_EQ(crit.summary.method_used, "pencil");
  // The large-n paths reach the same root: the Krylov pencil (the default above
  // dense_max_n) and the grid scan with bisection.
  CriticalProbabilityOptions large;
  large.dense_max_n = 0;
  const CriticalProbability by_krylov = critical_loss_probability(loop.A, loop.G, large);
  EXPECT_EQ(by_krylov.summary.method_used, "pencil-krylov");
  EXPECT_NEAR(by_krylov.critical_p, crit.critical_p, kTwoCriticalAlgorithms);
  CriticalProbabilityOptions bisect;
  bisect.method = CriticalMethod::kBisection;
  const CriticalProbability by_bisection = critical_loss_probability(loop.A, loop.G, bisect);
  EXPECT_EQ(by_bisection.summary.method_used, "bisection");
  EXPECT_NEAR(by_bisection.critical_p, crit.critical_p, kTwoCriticalAlgorithms);
}

TEST(CriticalProbability, AdmissibleSetAwayFromZero) {
  // alpha = 0.5 (stable open loop), c = 1.5 (unstable closed loop): rho = 0.25 p +
  // 2.25 (1 - p) < 1  <=>  p > 1.25 / 2 = 0.625. So p* = 0 and the set is (0.625, 1].
  const Matrix A = Matrix::Constant(1, 1, 0.5), G = Matrix::Constant(1, 1, 1.5);
  const CriticalProbability crit = critical_loss_probability(A, G);
  EXPECT_FALSE(crit.stable_at_zero);
  EXPECT_EQ(crit.critical_p, 0.0);
  ASSERT_EQ(crit.admissible.size(), 1u);
  EXPECT_NEAR(crit.admissible[0].lower, 0.625, kQuoted12Digits);
  EXPECT_EQ(crit.admissible[0].upper, 1.0);
  EXPECT_TRUE(crit.admissible[0].upper_closed);
  EXPECT_FALSE(crit.admissible[0].lower_closed);
}

TEST(CriticalProbability, ExactIsAtLeastTheorem7WhereItApplies) {
  // Property: Theorem 7 is sufficient, so p* >= its bound whenever ||G|| < 1.
  std::mt19937_64 rng(2026);
  int applied = 0;
  for (int trial = 0; trial < 40; ++trial) {
    const int n = 2 + trial % 5;
    const Matrix A = covop::testing::random_with_spectral_radius(n, 1.0 + 0.05 * (trial % 7), rng);
    Matrix G = covop::testing::random_matrix(n, n, rng);
    G *= 0.9 / spectral_norm(G) * (0.3 + 0.7 * (trial % 3) / 2.0);
    const paper::Theorem7 t7 = paper::theorem7(A, G);
    ASSERT_TRUE(t7.applies);
    ++applied;
    const CriticalProbability crit = critical_loss_probability(A, G);
    EXPECT_GE(crit.critical_p, *t7.bound - kAgreement) << "trial " << trial;
  }
  EXPECT_EQ(applied, 40);
}

TEST(CriticalProbability, RhoCrossesOneAtTheRoot) {
  // The reported p* is a root of rho(T_p) = 1, with rho < 1 just below and >= 1 above.
  const covop::testing::Pendulum loop;
  const double p_star = critical_loss_probability(loop.A, loop.G).critical_p;
  const double below = spectral_radius(BernoulliOperator(loop.A, loop.G, p_star - 1e-6)).value;
  const double above = spectral_radius(BernoulliOperator(loop.A, loop.G, p_star + 1e-6)).value;
  EXPECT_LT(below, 1.0);
  EXPECT_GT(above, 1.0);
}


TEST(CriticalProbability, EveryRootIsRefinedOnRhoItself) {
  // A = diag(1e8, 1e-8), B = [1; 1], L = [1e8, 0]: G = A - BL = [[0, 0], [-1e8, 1e-8]] is
  // nilpotent up to 1e-8 (eigenvalues 0 and 1e-8), so rho(T_p) = rho(p A(x)A + (1-p) G(x)G)
  // is p 1e16 plus terms below 1e-16 relative... A(x)A and G(x)G span 32 orders of
  // magnitude and the pencil's root was off by 57 % (1.57e-16 for a truth of 1e-16,
  // reported as converged). The refined root is a root of rho = 1 to 1e-10, and lies
  // between points where rho is below and above 1.
  const Matrix A = (Matrix(2, 2) << 1e8, 0, 0, 1e-8).finished();
  const Matrix B = (Matrix(2, 1) << 1, 1).finished();
  const Matrix L = (Matrix(1, 2) << 1e8, 0).finished();
  const Matrix G = A - B * L;
  const CriticalProbability crit = critical_loss_probability(A, G);
  ASSERT_TRUE(crit.summary.converged()) << crit.summary.brief();
  EXPECT_LE(crit.summary.relative_residual, kCriticalRootResidual);
  const double p = crit.critical_p;
  EXPECT_NEAR(spectral_radius(BernoulliOperator(A, G, p)).value, 1.0, kCriticalRootResidual);
  EXPECT_LT(spectral_radius(BernoulliOperator(A, G, 0.99 * p)).value, 1.0);
  EXPECT_GT(spectral_radius(BernoulliOperator(A, G, 1.01 * p)).value, 1.0);
  const double p_exact = 1e-16;  // rho ~ p rho(A)^2 = p 1e16
  EXPECT_NEAR(p, p_exact, p_exact * kTinyCriticalRelative);
}

TEST(CriticalProbability, ConvergedOnlyWithASmallResidual) {
  // On every fixture the summary says converged only with |rho(T_c) - 1| <= 1e-10 at the ends.
  std::mt19937_64 rng(5);
  for (int trial = 0; trial < 20; ++trial) {
    const Matrix A = covop::testing::random_with_spectral_radius(3, 1.3, rng);
    const Matrix G = covop::testing::random_with_spectral_radius(3, 0.7, rng);
    const CriticalProbability crit = critical_loss_probability(A, G);
    if (crit.summary.converged()) {
      EXPECT_LE(crit.summary.relative_residual, kCriticalRootResidual) << trial;
    }
  }
}

}  // namespace
}  // namespace covop::lyapunov
