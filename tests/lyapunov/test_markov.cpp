// Markov-jump analysis: the public reference values, the scalar closed form against the
// matrix route, the dense Kronecker cross-check, and the paper's (approximate) tests.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>
#include <utility>

#include "covop/core/linalg.hpp"
#include "covop/lyapunov/markov.hpp"
#include "covop/lyapunov/stability.hpp"
#include "lyapunov/fixtures.hpp"
#include "support/random_systems.hpp"
#include "support/tolerances.hpp"

namespace covop::lyapunov {
namespace {

using covop::testing::kAgreement;
using covop::testing::kIllConditionedMarkov;
using covop::testing::kPathEnumeration;
using covop::testing::kQuoted12Digits;
using covop::testing::kQuoted12DigitsSlack;
using covop::testing::kQuotedIterative;
using covop::testing::kQuotedSteadyState;
using covop::testing::kSolverResidual;
using covop::testing::kTransientConverged;
using covop::testing::kTwoRecursions;

constexpr double kEigenvalue = covop::testing::kSmallEigenvalue;

TEST(Markov, IidChainMatchesBernoulli) {
  // paper-markov-scalar.json: p + q = 1 makes the chain i.i.d. with P(OFF) = 0.05, so
  // rho = 0.05 * 3.3^2 + 0.95 * 0.4^2 = 0.6965 and the paper's test is exact.
  const covop::testing::PaperScalar loop;
  const MarkovOperator op(loop.A, loop.G, 0.05, 0.95);
  EXPECT_NEAR(spectral_radius(op).value, 0.6965, kEigenvalue);
  EXPECT_NEAR(markov_scalar_spectral_radius(3.3, 0.4, 0.05, 0.95), 0.6965, kEigenvalue);
  const paper::MarkovRatioTest t = paper::markov_ratio_test(loop.A, loop.G, 0.05, 0.95);
  ASSERT_TRUE(t.applies);
  EXPECT_TRUE(t.mean_square_stable);
  // Steady state: the Bernoulli value 1 / (1 - 0.6965); the paper's formula agrees.
  const MarkovSteadyState ss = markov_steady_state(op, Matrix::Identity(1, 1));
  ASSERT_TRUE(ss.summary.converged());
  EXPECT_NEAR(ss.total(0, 0), 1.0 / (1.0 - 0.6965), kQuoted12Digits);
  EXPECT_NEAR((*paper::markov_steady_state_paper(loop.A, loop.G, 0.05, 0.95, Matrix::Identity(1, 1)))(0, 0),
              1.0 / (1.0 - 0.6965), kQuoted12Digits);
}

TEST(Markov, BurstyLossesBreakThePaperTest) {
  // paper-markov-scalar-bursty.json: exact rho = 1.16630239098 (unstable), while
  // p/q = 0.0556 < (1 - 0.16) / (10.89 - 1) = 0.0849 makes the paper say stable.
  const covop::testing::PaperScalar loop;
  EXPECT_NEAR(spectral_radius(MarkovOperator(loop.A, loop.G, 0.05, 0.9)).value, 1.16630239098, kQuotedIterative);
  EXPECT_FALSE(markov_scalar_mean_square_stable(3.3, 0.4, 0.05, 0.9));
  EXPECT_TRUE(paper::markov_ratio_test(loop.A, loop.G, 0.05, 0.9).mean_square_stable);
  EXPECT_NEAR(*paper::markov_ratio_test(loop.A, loop.G, 0.05, 0.9).ratio_bound, 0.84 / 9.89,
              kQuoted12Digits);
}

TEST(Markov, PaperSaysUnstableWhereTheLoopIsStable) {
  // (p, q) = (0.5, 1.0): exact rho = 0.974237657130, steady E x^2 = 95.4234972678.
  const covop::testing::PaperScalar loop;
  const MarkovOperator op(loop.A, loop.G, 0.5, 1.0);
  EXPECT_NEAR(spectral_radius(op).value, 0.974237657130, kQuoted12DigitsSlack);
  EXPECT_TRUE(markov_scalar_mean_square_stable(3.3, 0.4, 0.5, 1.0));
  const MarkovSteadyState ss = markov_steady_state(op, Matrix::Identity(1, 1));
  ASSERT_TRUE(ss.summary.converged()) << ss.summary.brief();
  EXPECT_NEAR(ss.total(0, 0), 95.4234972678, kQuotedSteadyState);
  EXPECT_LE(ss.summary.relative_residual, kSolverResidual);
  EXPECT_FALSE(paper::markov_ratio_test(loop.A, loop.G, 0.5, 1.0).mean_square_stable);
}

TEST(Markov, ScalarClosedFormMatchesMatrixRoute) {
  // The closed-form test and the 2x2 Perron root against the operator's spectral radius.
  const covop::testing::PaperScalar loop;
  for (int i = 1; i <= 20; ++i)
    for (int j = 1; j <= 20; ++j) {
      const double p = i / 20.0, q = j / 20.0;
      const double rho = spectral_radius(MarkovOperator(loop.A, loop.G, p, q)).value;
      EXPECT_NEAR(markov_scalar_spectral_radius(3.3, 0.4, p, q), rho, kEigenvalue * rho);
      if (std::abs(rho - 1.0) > 1e-9) {
        EXPECT_EQ(markov_scalar_mean_square_stable(3.3, 0.4, p, q), rho < 1.0) << p << ", " << q;
      }
    }
}

TEST(Markov, LongOffBurstsAreUnstableWhateverP) {
  // docs/theory.md §2.2: (1-q) alpha^2 >= 1 for q <= 1 - 1/alpha^2 ~ 0.9082: unstable for all p > 0.
  const covop::testing::PaperScalar loop;
  for (double q = 0.01; q <= 1.0 - 1.0 / 10.89; q += 0.01)
    for (double p = 0.01; p <= 1.0; p += 0.07)
      EXPECT_GE(spectral_radius(MarkovOperator(loop.A, loop.G, p, q)).value, 1.0) << p << ", " << q;
}

TEST(Markov, PendulumReference) {
  // Pendulum-2x2.json as Markov with p = 0.1, q = 0.6: exact rho = 0.857187724620.
  const covop::testing::Pendulum loop;
  EXPECT_NEAR(spectral_radius(MarkovOperator(loop.A, loop.G, 0.1, 0.6)).value, 0.857187724620, kQuotedIterative);
}

TEST(Markov, VectorSteadyStateAgreesWithDenseKronecker) {
  // n = 13 uses the block splitting; the dense svec solve of the same equation is the
  // independent reference (with the stationary pi).
  std::mt19937_64 rng(3);
  const int n = 13;
  const Matrix A = covop::testing::random_with_spectral_radius(n, 1.05, rng);
  const Matrix G = covop::testing::random_with_spectral_radius(n, 0.5, rng);
  const MarkovOperator op(A, G, 0.1, 0.6);
  ASSERT_LT(spectral_radius(op).value, 1.0);
  const Matrix W = covop::testing::random_spd(n, rng);
  const MarkovSteadyState ss = markov_steady_state(op, W);
  ASSERT_TRUE(ss.summary.converged()) << ss.summary.brief();
  EXPECT_EQ(ss.summary.method_used, "splitting");
  const Matrix M = op.to_dense_svec();
  const Eigen::Index d = M.rows() / 2;
  Vector rhs(2 * d);
  rhs << (0.6 / 0.7) * svec(W), (0.1 / 0.7) * svec(W);
  const Vector x = (Matrix::Identity(2 * d, 2 * d) - M).partialPivLu().solve(rhs);
  const Matrix total = smat(Vector(x.head(d)), n) + smat(Vector(x.tail(d)), n);
  EXPECT_LE((ss.total - total).norm() / total.norm(), kAgreement);
  EXPECT_TRUE(is_positive_semidefinite(ss.total));
}

TEST(Markov, TransientConvergesToTheSteadyState) {
  const covop::testing::Pendulum loop;
  const MarkovOperator op(loop.A, loop.G, 0.1, 0.6);
  const Matrix W = Matrix::Identity(2, 2);
  const std::vector<Matrix> path = markov_transient(op, W, Matrix::Identity(2, 2), 0.0, 400);
  const MarkovSteadyState ss = markov_steady_state(op, W);
  // rho = 0.857: after 400 steps the transient is below 0.857^400 ~ 1e-27 of P0.
  EXPECT_LE((path.back() - ss.total).norm() / ss.total.norm(), kAgreement);
  EXPECT_EQ(path.front(), Matrix::Identity(2, 2));
}

TEST(Markov, NoStationaryLawOrUnstable) {
  const covop::testing::PaperScalar loop;
  EXPECT_EQ(markov_steady_state(MarkovOperator(loop.A, loop.G, 0.0, 0.0), Matrix::Identity(1, 1))
                .summary.termination,
            Termination::kNoSolution);
  EXPECT_EQ(markov_steady_state(MarkovOperator(loop.A, loop.G, 0.05, 0.9), Matrix::Identity(1, 1))
                .summary.termination,
            Termination::kNoSolution);
  EXPECT_THROW(MarkovOperator(loop.A, loop.G, 0.5, 1.5), std::invalid_argument);
}

TEST(MarkovPaper, Theorem13FiniteCapacity) {
  // Theorem 13 part 2 with the proof's floor (1/2) log2(pi e alpha^2 / 6) = 1.97708035929:
  // p/q < (1 - 0.16 - eta G) / (10.89 - 1), eta = 2 pi e / 2^12, G = 2.9^2 / 12.
  const double eta_g = 2 * M_PI * M_E / 4096.0 * 2.9 * 2.9 / 12.0;
  EXPECT_NEAR(*paper::theorem13_ratio_bound(3.3, 1.0, 2.9, 6.0), (0.84 - eta_g) / 9.89, kQuoted12Digits);
  EXPECT_FALSE(paper::theorem13_ratio_bound(3.3, 1.0, 2.9, 1.9).has_value());
  // Variance at p/q = 0.05/0.95 (the paper's example), eps = 1e-6:
  const double r = 0.05 / 0.95;
  const double step_epsilon = 1e-6;
  const double expected = ((1 + r) + step_epsilon * 2.9 * 2.9 / 12.0) / ((1 + r) - (10.89 * r + 0.16 + eta_g));
  EXPECT_NEAR(*paper::theorem13_variance(3.3, 1.0, 2.9, 0.05, 0.95, 6.0, step_epsilon, 1.0), expected,
              kQuoted12Digits);
}

TEST(MarkovPaper, Theorem13Floors) {
  // The proof's floor equals Theorem 4's, 1.97708035929 bits at alpha = 3.3;
  // the printed (1/2) log2(alpha^2 / (6 pi e)) is negative there: -1.0607... bits.
  EXPECT_NEAR(paper::theorem13_floor_bits(3.3), 1.97708035929, kQuoted12Digits);
  EXPECT_NEAR(paper::theorem13_floor_bits_as_printed(3.3), 0.5 * std::log2(10.89 / (6 * M_PI * M_E)),
              kQuoted12Digits);
  EXPECT_LT(paper::theorem13_floor_bits_as_printed(3.3), 0.0);
}

TEST(MarkovExact, ConditionalCovarianceAveragesToTheExactMoment) {
  // Lemma 14 averaged over all 2^K switch sequences, weighted by the chain's path
  // probabilities, is the exact E x_K x_K^T of the Markov-jump recursion (K = 8).
  const covop::testing::Pendulum loop;
  const double p = 0.2, q = 0.6, pi0 = 0.25;
  const int K = 8;
  const Matrix W = Matrix::Identity(2, 2), P0 = Matrix::Identity(2, 2);
  Matrix average = Matrix::Zero(2, 2);
  for (int mask = 0; mask < (1 << K); ++mask) {
    std::vector<int> gammas(K);
    double weight = 1.0;
    for (int k = 0; k < K; ++k) {
      gammas[k] = (mask >> k) & 1;
      if (k == 0) weight *= gammas[0] ? pi0 : 1.0 - pi0;
      else if (gammas[k - 1] == 0) weight *= gammas[k] ? p : 1.0 - p;
      else weight *= gammas[k] ? 1.0 - q : q;
    }
    // P_{K|gamma} uses gamma_0..gamma_{K-1}.
    average += weight * conditional_covariance(loop.A, loop.G, W, P0, gammas).back();
  }
  const Matrix exact = markov_transient(MarkovOperator(loop.A, loop.G, p, q), W, P0, pi0, K).back();
  EXPECT_LE((average - exact).norm() / exact.norm(), kPathEnumeration);
}

TEST(MarkovPaper, TransientsConvergeToThePaperSteadyStates) {
  // Lemma 15 / Lemma 10 at p + q = 1 converge to Theorem 13's variance
  // (1 + p/q) / (1 - c^2 - (p/q)(alpha^2 - 1)) = 1 / (1 - 0.6965) at (0.05, 0.95).
  const covop::testing::PaperScalar loop;
  const auto vector_path = paper::markov_transient_paper(loop.A, loop.G, 0.05, 0.95, Matrix::Identity(1, 1),
                                                         Matrix::Identity(1, 1), 0.0, 300);
  const auto scalar_path =
      paper::markov_variance_transient_paper(3.3, 1.0, 2.9, 0.05, 0.95, 0.0, 1.0, 1.0, INFINITY, 1e-6, 300);
  EXPECT_NEAR(vector_path.back()(0, 0), 1.0 / (1.0 - 0.6965), kQuoted12Digits);
  EXPECT_NEAR(scalar_path.back(), 1.0 / (1.0 - 0.6965), kQuoted12Digits);
  for (std::size_t k = 0; k < scalar_path.size(); ++k)
    EXPECT_NEAR(scalar_path[k], vector_path[k](0, 0), kTwoRecursions * scalar_path[k]);
  // With p + q = 1 the paper's recursion is exact: it matches the Markov-jump transient.
  const auto exact = markov_transient(MarkovOperator(loop.A, loop.G, 0.05, 0.95), Matrix::Identity(1, 1),
                                      Matrix::Identity(1, 1), 0.0, 300);
  for (std::size_t k = 0; k < exact.size(); ++k)
    EXPECT_NEAR(exact[k](0, 0), vector_path[k](0, 0), kTwoRecursions * exact[k](0, 0));
  // Finite capacity: the limit is Theorem 13 part 2's variance.
  const double step_epsilon = 1e-6;
  const auto finite =
      paper::markov_variance_transient_paper(3.3, 1.0, 2.9, 0.05, 0.95, 0.0, 1.0, 1.0, 6.0, step_epsilon, 400);
  EXPECT_NEAR(finite.back(), *paper::theorem13_variance(3.3, 1.0, 2.9, 0.05, 0.95, 6.0, step_epsilon, 1.0),
              kTransientConverged);
}


TEST(MarkovHard, RankDeficientSteadyStateIsKept) {
  // Both modes equal G = A = diag(0.5, 0.3): the total P_k = Q_ON + Q_OFF then follows
  // P_{k+1} = G P_k G^T + W whatever the chain, so with W = e1 e1^T the stationary total is
  // e1 e1^T / (1 - 0.25) = diag(4/3, 0), rank 1: kept, converged.
  const Matrix G = Eigen::Vector2d(0.5, 0.3).asDiagonal();
  Matrix W = Matrix::Zero(2, 2);
  W(0, 0) = 1;
  const Matrix expected = W / 0.75;
  for (const auto& [p, q] : {std::pair{0.3, 0.6}, std::pair{0.05, 0.9}}) {
    const MarkovSteadyState ss = markov_steady_state(MarkovOperator(G, G, p, q), W);
    ASSERT_TRUE(ss.summary.converged()) << ss.summary.brief();
    EXPECT_LE((ss.total - expected).norm() / expected.norm(), kSolverResidual);
  }
}

TEST(MarkovHard, IllConditionedDenseSystemIsCrossChecked) {
  // Both modes G = A = Q [[0.5, 1e4], [0, 0.3]] Q^T, Q the rotation by 0.3, W = b b^T with
  // b = Q e1: G b = 0.5 b, so the total is (4/3) b b^T as above. The dense system has
  // reciprocal condition ~1e-19 (its answer was once reported as "block splitting did not
  // reach the tolerance" although no splitting had run); the block splitting solves it.
  // The residual cannot be evaluated below ~1e-8 relative here (products 1e8 ||P||; the
  // splitting's own floor is ~4e-7), so the answer is judged by its backward error;
  // measured error 5.5e-7, bar 1e-5.
  const double theta = 0.3;
  const Matrix Q = (Matrix(2, 2) << std::cos(theta), -std::sin(theta), std::sin(theta), std::cos(theta)).finished();
  const Matrix G = Q * (Matrix(2, 2) << 0.5, 1e4, 0, 0.3).finished() * Q.transpose();
  const Vector b = Q.col(0);
  const Matrix W = b * b.transpose();
  const MarkovSteadyState ss = markov_steady_state(MarkovOperator(G, G, 0.3, 0.6), W);
  ASSERT_TRUE(ss.summary.converged()) << ss.summary.brief();
  EXPECT_LE((ss.total - (4.0 / 3.0) * W).norm() / W.norm(), kIllConditionedMarkov);
  EXPECT_EQ(ss.summary.message.find("rho >= 1"), std::string::npos) << ss.summary.message;
}

}  // namespace
}  // namespace covop::lyapunov
