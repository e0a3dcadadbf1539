// The AVX2/FMA congruence kernels (lyapunov/src/simd_gemm.hpp) against the portable Eigen
// path of the same SchurPair::congruences_lower, on sizes that are and are not multiples
// of the kernels' 8 x 4 tiles, with real Schur forms that have 2 x 2 blocks (the
// quasi-triangular skip) — and the public spectral radius with and without them.
#include <gtest/gtest.h>

#include <random>

#include "../../lyapunov/src/schur_pair.hpp"
#include "../../lyapunov/src/simd_gemm.hpp"
#include "covop/lyapunov/operator.hpp"
#include "covop/lyapunov/stability.hpp"
#include "support/random_systems.hpp"
#include "support/tolerances.hpp"

namespace covop::lyapunov::internal {
namespace {

using covop::testing::kAgreement;
using covop::testing::kReorderedSums;

/// Restores the kernels' setting at scope exit.
struct SimdSetting {
  explicit SimdSetting(bool on) : previous(simd::set_enabled(on)) {}
  ~SimdSetting() { simd::set_enabled(previous); }
  bool previous;
};

Matrix lower_of(const Matrix& Y) { return Y.triangularView<Eigen::Lower>(); }

TEST(SimdCongruence, MatchesThePortableProducts) {
  bool available = false;
  {
    SimdSetting probe(true);
    available = simd::enabled();
  }
  if (!available) GTEST_SKIP() << "no AVX2/FMA on this processor, or built without the kernels";
  std::mt19937_64 rng(11);
  for (const int n : {1, 3, 5, 8, 9, 13, 31, 40}) {
    // A random G has complex eigenvalue pairs: its real Schur form has 2 x 2 blocks.
    const Matrix A = testing::random_matrix(n, n, rng), G = 0.5 * testing::random_matrix(n, n, rng);
    const Matrix S = testing::random_matrix(n, n, rng);
    const Matrix X = S + S.transpose();
    const SchurPair pair(A, G);
    for (const auto& [a, g] : {std::pair{0.3, 0.7}, std::pair{1.0, 0.0}, std::pair{0.0, 1.0}}) {
      Matrix portable, kernels;
      {
        SimdSetting off(false);
        pair.congruences_lower(X, a, g, portable);
      }
      {
        SimdSetting on(true);
        pair.congruences_lower(X, a, g, kernels);
      }
      // Reference in closed form from the pair's own factors.
      const Matrix exact = a * pair.A_hat() * X * pair.A_hat().transpose() + g * pair.T() * X * pair.T().transpose();
      const double scale = exact.norm() + 1e-300;
      EXPECT_LE((lower_of(kernels) - lower_of(exact)).norm() / scale, kReorderedSums) << "n = " << n << ", a = " << a;
      EXPECT_LE((lower_of(kernels) - lower_of(portable)).norm() / scale, kReorderedSums) << "n = " << n << ", a = " << a;
    }
  }
}

// The matrix-free spectral radius (Arnoldi on the Schur-basis product) is the same number
// with and without the kernels, and the dense eigensolve's (n = 20 > dense_max_n = 12).
TEST(SimdCongruence, SpectralRadiusAgreesWithAndWithoutKernels) {
  std::mt19937_64 rng(5);
  const int n = 20;
  const Matrix A = testing::random_with_spectral_radius(n, 1.1, rng);
  const Matrix G = testing::random_with_spectral_radius(n, 0.9, rng);
  const BernoulliOperator op(A, G, 0.2);
  double with_kernels = 0, without = 0;
  {
    SimdSetting on(true);
    with_kernels = spectral_radius(op).value;
  }
  {
    SimdSetting off(false);
    without = spectral_radius(op).value;
  }
  SpectralRadiusOptions dense;
  dense.dense_max_n = 1000;
  const double reference = spectral_radius(op, dense).value;
  EXPECT_NEAR(with_kernels, reference, kAgreement * reference);
  EXPECT_NEAR(without, reference, kAgreement * reference);
}

}  // namespace
}  // namespace covop::lyapunov::internal
