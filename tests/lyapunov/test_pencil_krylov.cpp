// The large-n paths of stability.hpp against their references: pencil-krylov critical
// probabilities and admissible sets against the dense QZ pencil (the small-n reference,
// forced at any n), Schur-basis Arnoldi spectral radii against the dense eigensolve of the
// n(n+1)/2 form, and the closed forms rho(T) = rho(F)^2 on defective and nilpotent loops.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "covop/core/linalg.hpp"
#include "covop/design/dare.hpp"
#include "covop/lyapunov/markov.hpp"
#include "covop/lyapunov/stability.hpp"
#include "support/random_loops.hpp"
#include "support/tolerances.hpp"

namespace covop::lyapunov {
namespace {

using testing::random_loop;
using testing::RandomLoop;
using covop::testing::kAgreement;
using covop::testing::kArnoldiEnclosure;
using covop::testing::kCriticalClosedForm;
using covop::testing::kCrossingRoot;
using covop::testing::kJordanClosedForm;
using covop::testing::kStructuredClosedForm;

double relative(double a, double b) { return std::abs(a - b) / std::max(std::abs(b), 1e-300); }

void expect_same_sets(const CriticalProbability& got, const CriticalProbability& reference,
                      const std::string& what) {
  EXPECT_EQ(got.stable_at_zero, reference.stable_at_zero) << what;
  EXPECT_LE(relative(got.critical_p, reference.critical_p), kAgreement)
      << what << ": " << got.critical_p << " vs " << reference.critical_p;
  ASSERT_EQ(got.admissible.size(), reference.admissible.size()) << what;
  for (std::size_t i = 0; i < got.admissible.size(); ++i) {
    EXPECT_LE(relative(got.admissible[i].lower, reference.admissible[i].lower), kAgreement) << what;
    EXPECT_LE(relative(got.admissible[i].upper, reference.admissible[i].upper), kAgreement) << what;
    EXPECT_EQ(got.admissible[i].lower_closed, reference.admissible[i].lower_closed) << what;
    EXPECT_EQ(got.admissible[i].upper_closed, reference.admissible[i].upper_closed) << what;
  }
  // Every reported crossing is a root of rho = 1 to 1e-9 (the summary's residual is the
  // largest |rho - 1| over the interval ends inside (0, 1)).
  EXPECT_TRUE(got.summary.converged()) << what << ": " << got.summary.brief();
  EXPECT_LE(got.summary.relative_residual, kCrossingRoot) << what;
}

CriticalProbability with_method(const Matrix& A, const Matrix& G, CriticalMethod method) {
  CriticalProbabilityOptions options;
  options.method = method;
  options.spectral.dense_max_n = 40;  // the dense reference's own rho evaluations
  return critical_loss_probability(A, G, options);
}

struct Case {
  int n, m;
  std::uint64_t seed;
};

class PencilKrylovAgainstDense : public ::testing::TestWithParam<Case> {};

TEST_P(PencilKrylovAgainstDense, SameCriticalProbabilityAndAdmissibleSet) {
  const Case c = GetParam();
  const RandomLoop loop = random_loop(c.n, c.m, c.seed);
  const std::string what = "n = " + std::to_string(c.n) + ", m = " + std::to_string(c.m) +
                           ", seed " + std::to_string(c.seed);
  const CriticalProbability krylov = with_method(loop.A, loop.G, CriticalMethod::kPencilKrylov);
  EXPECT_EQ(krylov.summary.method_used, "pencil-krylov") << what << ": " << krylov.summary.message;
  EXPECT_GT(krylov.summary.stein_solves, 0) << what;
  const CriticalProbability dense = with_method(loop.A, loop.G, CriticalMethod::kPencil);
  expect_same_sets(krylov, dense, what);
  // A nontrivial p*: the LQR loop is stable at p = 0 and A is unstable.
  EXPECT_TRUE(krylov.stable_at_zero);
  EXPECT_GT(krylov.critical_p, 0.0);
  EXPECT_LT(krylov.critical_p, 1.0);
}

INSTANTIATE_TEST_SUITE_P(SeededPlants, PencilKrylovAgainstDense,
                         ::testing::Values(Case{5, 1, 11}, Case{5, 2, 12}, Case{10, 1, 13},
                                           Case{10, 2, 14}, Case{20, 1, 15}, Case{20, 2, 16},
                                           Case{30, 1, 17}));

TEST(PencilKrylov, SeededPlantsHaveComplexTopEigenvalues) {
  // The seeded plants above include complex top eigenvalues of A (a complex pair sets
  // rho(T_1) = |lambda|^2 with a rank-2 Perron vector); checked, not assumed.
  int complex_top = 0;
  for (const Case c : {Case{5, 1, 11}, Case{5, 2, 12}, Case{10, 1, 13}, Case{10, 2, 14},
                       Case{20, 1, 15}, Case{20, 2, 16}, Case{30, 1, 17}}) {
    const RandomLoop loop = random_loop(c.n, c.m, c.seed);
    const auto values = eigenvalues(loop.A);
    const auto top = *std::max_element(values.begin(), values.end(),
                                       [](auto a, auto b) { return std::abs(a) < std::abs(b); });
    if (std::abs(top.imag()) > 1e-8) ++complex_top;
  }
  EXPECT_GE(complex_top, 2);
}

/// A = [[0, a], [0, 0]] and G = [[0, 0], [a, 0]] (both nilpotent) with a stable block
/// beside them: on the 2 x 2 block, diag(X) -> (p a^2 x22, (1 - p) a^2 x11), so rho(T_p) =
/// a^2 sqrt(p (1 - p)) there, and rho = 1 at p (1 - p) = 1 / a^4. For a^2 = 4 the
/// admissible set is [0, p1) u (p2, 1] with p1,2 = (1 -+ sqrt(1 - 4 / a^4)) / 2.
TEST(PencilKrylov, TwoAdmissibleIntervalsFromTheClosedForm) {
  const int n = 14;
  std::mt19937_64 rng(21);
  const Matrix stable = testing::random_with_spectral_radius(n - 2, 0.5, rng);
  Matrix A = Matrix::Zero(n, n), G = Matrix::Zero(n, n);
  A(0, 1) = 2.0;
  G(1, 0) = 2.0;
  A.bottomRightCorner(n - 2, n - 2) = stable;
  G.bottomRightCorner(n - 2, n - 2) = stable;
  const double p1 = 0.5 * (1 - std::sqrt(1 - 4.0 / 16.0)), p2 = 0.5 * (1 + std::sqrt(1 - 4.0 / 16.0));
  for (CriticalMethod method : {CriticalMethod::kPencilKrylov, CriticalMethod::kAuto}) {
    const CriticalProbability result = with_method(A, G, method);
    ASSERT_EQ(result.admissible.size(), 2u) << result.summary.brief();
    EXPECT_EQ(result.summary.method_used, "pencil-krylov");
    EXPECT_NEAR(result.critical_p, p1, kCriticalClosedForm);
    EXPECT_NEAR(result.admissible[0].upper, p1, kCriticalClosedForm);
    EXPECT_TRUE(result.admissible[0].lower_closed);
    EXPECT_NEAR(result.admissible[1].lower, p2, kCriticalClosedForm);
    EXPECT_TRUE(result.admissible[1].upper_closed);
  }
}

/// G with an eigenvalue on the unit circle has lambda_i lambda_j = 1: its Stein equation is
/// singular, so the mirrored pencil in the Schur basis of A runs. A stable, G marginal:
/// unstable at p = 0, stable at p = 1.
TEST(PencilKrylov, MirroredPencilWhenTheClosedLoopIsMarginal) {
  const int n = 8;
  std::mt19937_64 rng(22);
  const Matrix A = testing::random_with_spectral_radius(n, 0.6, rng);
  Matrix G = testing::random_with_spectral_radius(n, 0.5, rng);
  G.row(0).setZero();
  G.col(0).setZero();
  G(0, 0) = 1.0;
  const CriticalProbability krylov = with_method(A, G, CriticalMethod::kPencilKrylov);
  EXPECT_EQ(krylov.summary.method_used, "pencil-krylov") << krylov.summary.message;
  EXPECT_FALSE(krylov.stable_at_zero);
  EXPECT_EQ(krylov.critical_p, 0.0);
  const CriticalProbability dense = with_method(A, G, CriticalMethod::kPencil);
  expect_same_sets(krylov, dense, "marginal closed loop");
  ASSERT_FALSE(krylov.admissible.empty());
  EXPECT_TRUE(krylov.admissible.back().upper_closed);
}

TEST(SpectralRadiusLarge, SchurArnoldiAgreesWithDenseAndBracketsIt) {
  for (const Case c : {Case{13, 1, 31}, Case{20, 2, 32}, Case{30, 1, 33}}) {
    const RandomLoop loop = random_loop(c.n, c.m, c.seed);
    for (double p : {0.05, 0.3}) {
      const BernoulliOperator op(loop.A, loop.G, p);
      const SpectralRadius fast = spectral_radius(op);
      SpectralRadiusOptions dense_options;
      dense_options.dense_max_n = 40;
      const SpectralRadius dense = spectral_radius(op, dense_options);
      EXPECT_EQ(fast.summary.method_used, "arnoldi") << fast.summary.message;
      EXPECT_EQ(dense.summary.method_used, "dense");
      EXPECT_LE(relative(fast.value, dense.value), kAgreement) << "n = " << c.n << ", p = " << p;
      EXPECT_GT(fast.summary.operator_applications, 0);
      // The Perron vector of these irreducible maps is positive definite: a bracket exists
      // and contains the dense value (its width grows like the eigenpair's residual over
      // the Perron vector's smallest eigenvalue, which is small for these plants).
      ASSERT_TRUE(fast.lower && fast.upper) << "n = " << c.n;
      EXPECT_LE(*fast.lower, dense.value * (1 + kArnoldiEnclosure));
      EXPECT_GE(*fast.upper, dense.value * (1 - kArnoldiEnclosure));
    }
  }
}

TEST(SpectralRadiusLarge, MarkovSchurArnoldiAgreesWithDense) {
  const RandomLoop loop = random_loop(14, 1, 34);
  const MarkovOperator op(loop.A, loop.G, 0.1, 0.4);
  const SpectralRadius fast = spectral_radius(op);
  SpectralRadiusOptions dense_options;
  dense_options.dense_max_n = 40;
  const SpectralRadius dense = spectral_radius(op, dense_options);
  EXPECT_EQ(fast.summary.method_used, "arnoldi") << fast.summary.message;
  EXPECT_LE(relative(fast.value, dense.value), kAgreement);
}

/// Jordan blocks J_n(lambda): T = G(x)G when A = G, so rho = lambda^2 exactly, though the
/// n(n+1)/2 form has Jordan chains of length 2n - 1 (an eigensolver's error grows like
/// eps^(1/(2n-1))). The same at p = 0 for any A.
TEST(SpectralRadiusHard, JordanBlockClosedLoopsAreExact) {
  for (int n : {4, 10, 100}) {
    Matrix J = 0.99 * Matrix::Identity(n, n);
    for (int i = 0; i + 1 < n; ++i) J(i, i + 1) = 1.0;
    const SpectralRadius same = spectral_radius(BernoulliOperator(J, J, 0.4));
    EXPECT_NEAR(same.value, 0.99 * 0.99, kJordanClosedForm) << "n = " << n;
    EXPECT_EQ(same.summary.method_used, "closed-form");
    Matrix A = J;
    A(n - 1, 0) = 0.5;
    const SpectralRadius at_zero = spectral_radius(BernoulliOperator(A, J, 0.0));
    EXPECT_NEAR(at_zero.value, 0.99 * 0.99, kJordanClosedForm) << "n = " << n;
  }
}

/// G = J_n(0.99) and A = G + 0.1 e_n e_n^T, both upper triangular: T_p is triangular in
/// the basis E_ij with eigenvalues p a_i a_j + (1 - p) g_i g_j, the largest at i = j = n:
/// rho(T_p) = 1.09^2 p + 0.99^2 (1 - p), and p* solves it = 1: p* = (1 - 0.99^2) / (1.09^2 -
/// 0.99^2) = 0.0199 / 0.208. Krylov methods on this non-normal operator returned 2.2 (n = 30)
/// and 3.3 (n = 100) for rho(T_0.1) = 1.0009.
TEST(SpectralRadiusHard, JordanBlockPairsAreExactAtAnyP) {
  for (int n : {4, 10, 30, 100}) {
    Matrix G = 0.99 * Matrix::Identity(n, n);
    for (int i = 0; i + 1 < n; ++i) G(i, i + 1) = 1.0;
    Matrix A = G;
    A(n - 1, n - 1) += 0.1;
    for (double p : {0.05, 0.1, 0.5}) {
      const SpectralRadius r = spectral_radius(BernoulliOperator(A, G, p));
      EXPECT_NEAR(r.value, 1.09 * 1.09 * p + 0.99 * 0.99 * (1 - p), kStructuredClosedForm) << "n = " << n;
    }
    const CriticalProbability critical = critical_loss_probability(A, G);
    EXPECT_TRUE(critical.summary.converged()) << critical.summary.brief();
    EXPECT_NEAR(critical.critical_p, 0.0199 / 0.208, kStructuredClosedForm) << "n = " << n;
    ASSERT_EQ(critical.admissible.size(), 1u);
  }
}

/// The shift matrix S (ones on the superdiagonal) is nilpotent: rho(S(x)S) = 0.
TEST(SpectralRadiusHard, NilpotentClosedLoopHasZeroRadius) {
  for (int n : {20, 50}) {
    Matrix S = Matrix::Zero(n, n);
    for (int i = 0; i + 1 < n; ++i) S(i, i + 1) = 1.0;
    const SpectralRadius r = spectral_radius(BernoulliOperator(S, S, 0.5));
    EXPECT_EQ(r.value, 0.0) << "n = " << n;
    EXPECT_TRUE(r.summary.converged());
  }
}

/// A = 0: T_p = (1 - p) G(x)G, so rho = (1 - p) rho(G)^2 and every p is admissible for a
/// stable G (Krylov spaces collapse on the zero operator; no path may fail on it).
TEST(SpectralRadiusHard, ZeroOpenLoop) {
  const int n = 16;
  std::mt19937_64 rng(23);
  const Matrix G = testing::random_with_spectral_radius(n, 0.7, rng);
  const Matrix A = Matrix::Zero(n, n);
  const SpectralRadius r = spectral_radius(BernoulliOperator(A, G, 0.25));
  EXPECT_NEAR(r.value, 0.75 * 0.49, kStructuredClosedForm);
  const CriticalProbability critical = critical_loss_probability(A, G);
  EXPECT_TRUE(critical.summary.converged()) << critical.summary.brief();
  EXPECT_EQ(critical.critical_p, 1.0);
  ASSERT_EQ(critical.admissible.size(), 1u);
  EXPECT_TRUE(critical.admissible[0].lower_closed && critical.admissible[0].upper_closed);
}

}  // namespace
}  // namespace covop::lyapunov
