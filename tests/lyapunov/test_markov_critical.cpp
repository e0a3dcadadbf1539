// markov_critical_probability (markov.hpp): the matrix-free pencil-Krylov boundary p_bar(q)
// against the dense QZ pencil (the small-n reference, forced at any n) and the grid scan,
// the closed forms at the ends, and the scalar boundary in closed form.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>

#include "covop/core/linalg.hpp"
#include "covop/lyapunov/markov.hpp"
#include "covop/lyapunov/stability.hpp"
#include "support/random_loops.hpp"
#include "support/tolerances.hpp"

namespace covop::lyapunov {
namespace {

using testing::random_loop;
using testing::RandomLoop;
using covop::testing::kAgreement;
using covop::testing::kCriticalClosedForm;
using covop::testing::kCrossingRoot;

double relative(double a, double b) { return std::abs(a - b) / std::max(std::abs(b), 1e-300); }

CriticalProbabilityOptions forced(CriticalMethod method) {
  CriticalProbabilityOptions options;
  options.method = method;
  return options;
}

/// rho of the Markov operator by the dense eigensolve of its 2 n(n+1)/2 matrix: an
/// evaluation independent of the Krylov machinery.
double dense_rho(const Matrix& A, const Matrix& G, double p, double q) {
  SpectralRadiusOptions options;
  options.dense_max_n = 1000;
  return spectral_radius(MarkovOperator(A, G, p, q), options).value;
}

// Seeded random loops (the benchmark's: rho(A) = 1.2, LQR gain), one and two inputs,
// several recovery probabilities: the Krylov boundary equals the dense pencil's to 1e-10
// relative, is certified, and rho there is 1 to 1e-9 by the dense eigensolve.
TEST(MarkovCritical, KrylovMatchesTheDensePencil) {
  for (const int n : {5, 10, 20}) {
    for (const int m : {1, 2}) {
      const RandomLoop loop = random_loop(n, m, 100 + 7 * n + m);
      for (const double q : {0.45, 0.6, 0.9, 1.0}) {
        const std::string what = "n = " + std::to_string(n) + ", m = " + std::to_string(m) + ", q = " + std::to_string(q);
        const MarkovCriticalProbability krylov =
            markov_critical_probability(loop.A, loop.G, q, forced(CriticalMethod::kPencilKrylov));
        const MarkovCriticalProbability dense =
            markov_critical_probability(loop.A, loop.G, q, forced(CriticalMethod::kPencil));
        EXPECT_EQ(dense.summary.method_used, "pencil") << what;
        EXPECT_TRUE(krylov.summary.converged()) << what << ": " << krylov.summary.brief();
        EXPECT_TRUE(krylov.certified) << what;
        EXPECT_LE(relative(krylov.critical_p, dense.critical_p), kAgreement)
            << what << ": " << krylov.critical_p << " vs " << dense.critical_p;
        if (krylov.critical_p > 0 && krylov.critical_p < 1) {
          EXPECT_EQ(krylov.summary.method_used, "pencil-krylov") << what;
          EXPECT_GT(krylov.summary.operator_applications, 0) << what;
          EXPECT_LE(std::abs(dense_rho(loop.A, loop.G, krylov.critical_p, q) - 1), kCrossingRoot) << what;
          // Just below the boundary the loop is stable, just above it is not.
          const double below = krylov.critical_p * (1 - 1e-6), above = std::min(1.0, krylov.critical_p * (1 + 1e-6));
          EXPECT_LT(dense_rho(loop.A, loop.G, below, q), 1) << what;
          EXPECT_GT(dense_rho(loop.A, loop.G, above, q), 1) << what;
        }
      }
    }
  }
}

// At n = 30 (dense pencil 930 x 930 is too slow for a unit test) the grid scan with root
// search is the independent reference: a single unstable stretch, so both find its start.
TEST(MarkovCritical, KrylovMatchesTheScanAtThirtyStates) {
  const RandomLoop loop = random_loop(30, 1, 31);
  for (const double q : {0.5, 0.8}) {
    const MarkovCriticalProbability krylov = markov_critical_probability(loop.A, loop.G, q);
    const MarkovCriticalProbability scan =
        markov_critical_probability(loop.A, loop.G, q, forced(CriticalMethod::kBisection));
    EXPECT_EQ(krylov.summary.method_used, "pencil-krylov");
    EXPECT_EQ(scan.summary.method_used, "bisection");
    EXPECT_TRUE(krylov.certified) << krylov.summary.brief();
    EXPECT_GT(krylov.critical_p, 0);
    EXPECT_LT(krylov.critical_p, 1);
    EXPECT_LE(relative(krylov.critical_p, scan.critical_p), kAgreement) << krylov.critical_p << " vs " << scan.critical_p;
  }
}

// The ends, from the block-triangular closed forms: at p = 0, rho = max(rho(G)^2,
// (1 - q) rho(A)^2); at q = 0 (OFF absorbing), rho = max((1 - p) rho(G)^2, rho(A)^2).
TEST(MarkovCritical, EndsFromTheClosedForms) {
  const RandomLoop loop = random_loop(14, 1, 5);  // rho(A) = 1.2
  // (1 - q) 1.44 >= 1 for q <= 1 - 1/1.44 = 0.3056: the OFF mode alone diverges.
  const MarkovCriticalProbability off_diverges = markov_critical_probability(loop.A, loop.G, 0.3);
  EXPECT_EQ(off_diverges.critical_p, 0.0);
  EXPECT_EQ(off_diverges.summary.method_used, "closed-form");
  // An unstable closed loop: unstable at p = 0.
  EXPECT_EQ(markov_critical_probability(loop.A, loop.A, 0.9).critical_p, 0.0);
  // q = 0 with a stable open loop: stable for every p.
  const Matrix A_stable = 0.5 * loop.A;
  const MarkovCriticalProbability stable = markov_critical_probability(A_stable, loop.G, 0.0);
  EXPECT_EQ(stable.critical_p, 1.0);
  EXPECT_TRUE(stable.certified);
  EXPECT_LT(dense_rho(A_stable, loop.G, 1.0, 0.0), 1);
}

// Scalar plant, closed form: with c = a - b l, (1 - (1-p) c^2)(1 - (1-q) a^2) = p q c^2 a^2
// (markov_scalar_mean_square_stable's boundary) is linear in p:
//     p_bar = (1 - c^2) k / (c^2 (q a^2 - k)),  k = 1 - (1 - q) a^2.
// A 12-state block-diagonal copy (decoupled identical scalar loops, same boundary) runs
// the Krylov path on it.
TEST(MarkovCritical, DecoupledScalarLoopsMatchTheClosedForm) {
  const double a = 1.3, c = 0.8, q = 0.6;
  const double k = 1 - (1 - q) * a * a;
  const double expected = (1 - c * c) * k / (c * c * (q * a * a - k));
  ASSERT_GT(expected, 0);
  ASSERT_LT(expected, 1);
  const int n = 12;
  const Matrix A = a * Matrix::Identity(n, n), G = c * Matrix::Identity(n, n);
  for (const CriticalMethod method : {CriticalMethod::kPencil, CriticalMethod::kPencilKrylov}) {
    const MarkovCriticalProbability r = markov_critical_probability(A, G, q, forced(method));
    EXPECT_LE(relative(r.critical_p, expected), kAgreement) << r.summary.method_used << ": " << r.critical_p;
    EXPECT_TRUE(r.summary.converged()) << r.summary.brief();
  }
  EXPECT_LE(relative(markov_critical_probability(Matrix::Constant(1, 1, a), Matrix::Constant(1, 1, c), q).critical_p,
                     expected),
            kCriticalClosedForm);
}

TEST(MarkovCritical, RejectsBadInput) {
  const Matrix A = Matrix::Identity(2, 2);
  EXPECT_THROW(markov_critical_probability(A, A, 1.5), std::invalid_argument);
  EXPECT_THROW(markov_critical_probability(A, Matrix::Identity(3, 3), 0.5), std::invalid_argument);
}

}  // namespace
}  // namespace covop::lyapunov
