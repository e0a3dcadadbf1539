// Tests of core/linalg: every expected value is a closed form or a hand computation,
// stated next to it.
#include <gtest/gtest.h>

#include <cmath>
#include <complex>
#include <limits>

#include "covop/core/linalg.hpp"
#include "support/tolerances.hpp"

using covop::testing::kSmallSolveTolerance;

namespace covop {
namespace {

constexpr double kEps = std::numeric_limits<double>::epsilon();

Matrix M2(double a, double b, double c, double d) {
  Matrix M(2, 2);
  M << a, b, c, d;
  return M;
}

Matrix Column(double a, double b) {
  Matrix M(2, 1);
  M << a, b;
  return M;
}

Matrix Diagonal(std::initializer_list<double> values) {
  Vector v(static_cast<Eigen::Index>(values.size()));
  Eigen::Index i = 0;
  for (const double x : values) v(i++) = x;
  return v.asDiagonal();
}

TEST(LinalgFinite, DetectsNanAndInf) {
  EXPECT_TRUE(all_finite(M2(1, 2, 3, 4)));
  EXPECT_FALSE(all_finite(M2(1, std::numeric_limits<double>::quiet_NaN(), 3, 4)));
  EXPECT_FALSE(all_finite(M2(1, 2, -std::numeric_limits<double>::infinity(), 4)));
}

TEST(LinalgSymmetry, ToleratesRoundOffOnly) {
  EXPECT_TRUE(is_symmetric(M2(1, 2, 2, 1)));
  // kPsdTolerance = 1e3 eps ~ 2.2e-13 relative to max|M_ij| = 1: 1e-15 is round-off, 1e-6 is not.
  const Matrix round_off = M2(1, 0.5, 0.5 + 1e-15, 1), asymmetric = M2(1, 0.5, 0.5 + 1e-6, 1);
  EXPECT_TRUE(is_symmetric(round_off));
  EXPECT_FALSE(is_symmetric(asymmetric));
  EXPECT_FALSE(is_symmetric(Matrix::Ones(2, 3)));  // not square
}

TEST(LinalgSymmetry, SymmetrizeAveragesWithTranspose) {
  // (M + M^T)/2 of [[1, 2], [4, 3]] = [[1, 3], [3, 3]], exact in binary.
  EXPECT_EQ(symmetrize(M2(1, 2, 4, 3)), M2(1, 3, 3, 3));
}

TEST(LinalgDefiniteness, MinEigenvalueUsesSymmetricPart) {
  // [[2, 1], [1, 2]] has eigenvalues 2 -+ 1 = {1, 3}.
  EXPECT_NEAR(min_symmetric_eigenvalue(M2(2, 1, 1, 2)), 1.0, kSmallSolveTolerance);
  // The symmetric part of [[0, 2], [0, 0]] is [[0, 1], [1, 0]], eigenvalues -+1.
  EXPECT_NEAR(min_symmetric_eigenvalue(M2(0, 2, 0, 0)), -1.0, kSmallSolveTolerance);
}

TEST(LinalgDefiniteness, SemidefiniteAndDefinite) {
  EXPECT_TRUE(is_positive_definite(M2(2, 1, 1, 2)));        // eigenvalues {1, 3}
  EXPECT_TRUE(is_positive_semidefinite(Diagonal({1, 0})));  // eigenvalue 0 allowed
  EXPECT_FALSE(is_positive_definite(Diagonal({1, 0})));     // ... but not definite
  EXPECT_FALSE(is_positive_semidefinite(Diagonal({1, -0.5})));
  // [[1, 2], [2, 1]] has eigenvalues 1 -+ 2 = {-1, 3}.
  EXPECT_FALSE(is_positive_semidefinite(M2(1, 2, 2, 1)));
  // PSD requires symmetry: [[1, 1], [0, 1]] has a PD symmetric part but is not symmetric.
  EXPECT_FALSE(is_positive_semidefinite(M2(1, 1, 0, 1)));
}

TEST(LinalgDefiniteness, ToleranceIsRelativeToScale) {
  // Threshold kPsdTolerance * ||M||_2 ~ 2.2e-13 for ||M||_2 = 1.
  const Matrix unit_round_off = Diagonal({1, -1e-14}), unit_negative = Diagonal({1, -1e-12});
  EXPECT_TRUE(is_positive_semidefinite(unit_round_off));
  EXPECT_FALSE(is_positive_semidefinite(unit_negative));
  // At scale 1e6 the threshold is ~2.2e-7, so -1e-8 is round-off.
  const Matrix large_round_off = Diagonal({1e6, -1e-8});
  EXPECT_TRUE(is_positive_semidefinite(large_round_off));
  // At scale 1e-12 it is ~2.2e-25: -1e-20 is a relative -1e-8, not round-off (an absolute
  // floor of 1 would have let it pass).
  const Matrix tiny_round_off = Diagonal({1e-12, -1e-26}), tiny_negative = Diagonal({1e-12, -1e-20});
  EXPECT_TRUE(is_positive_semidefinite(tiny_round_off));
  EXPECT_FALSE(is_positive_semidefinite(tiny_negative));
}

TEST(LinalgDefiniteness, EveryAnswerIsInvariantToScaling) {
  // Multiplying M by c > 0 multiplies its eigenvalues and entries by c: each verdict
  // below is the one of the unscaled matrix (the hand-computed eigenvalues are stated
  // in SemidefiniteAndDefinite), from 1e-13 to 1e12.
  for (const double c : {1e-13, 1e-12, 1e-6, 1.0, 1e6, 1e12}) {
    SCOPED_TRACE("scale " + std::to_string(c));
    EXPECT_TRUE(is_positive_definite(c * M2(2, 1, 1, 2)));         // {1, 3}
    EXPECT_TRUE(is_positive_semidefinite(c * Diagonal({1, 0})));   // {0, 1}
    EXPECT_FALSE(is_positive_definite(c * Diagonal({1, 0})));
    EXPECT_FALSE(is_positive_semidefinite(c * M2(1, 2, 2, 1)));    // {-1, 3}
    EXPECT_FALSE(is_positive_definite(c * M2(1, 2, 2, 1)));
    EXPECT_TRUE(is_symmetric(c * M2(1, 0.5, 0.5, 1)));
    EXPECT_FALSE(is_symmetric(c * M2(1, 1, 0, 1)));                 // not symmetric at any scale
    EXPECT_FALSE(is_positive_semidefinite(c * M2(1, 1, 0, 1)));
    EXPECT_TRUE(is_positive_definite(Matrix::Constant(1, 1, c)));   // a positive scalar
  }
}

TEST(LinalgDefiniteness, ZeroMatrixIsSemidefiniteNotDefinite) {
  EXPECT_TRUE(is_symmetric(Matrix::Zero(2, 2)));
  EXPECT_TRUE(is_positive_semidefinite(Matrix::Zero(2, 2)));
  EXPECT_FALSE(is_positive_definite(Matrix::Zero(2, 2)));
  EXPECT_FALSE(is_positive_definite(Matrix::Zero(1, 1)));
}

TEST(LinalgDefiniteness, IllConditionedDefiniteIsDefinite) {
  // Threshold kDefiniteTolerancePerDimension * n * ||M||_2 = 10 * 2 * eps ~ 4.4e-15 for
  // n = 2, ||M||_2 = 1: condition numbers of 1e13 and 1e14 pass (the former limit,
  // 1e3 eps, refused anything above 4.5e12).
  const Matrix cond_1e13 = Diagonal({1, 1e-13});
  const Matrix cond_1e14 = Diagonal({1e6, 1e-8});  // ||M||_2 = 1e6
  EXPECT_TRUE(is_positive_definite(cond_1e13));
  EXPECT_TRUE(is_positive_definite(cond_1e14));
  // [[1, 1], [1, 1 + d]] with d = 2^-42 (exact in binary): eigenvalues
  // (2 + d -+ sqrt(4 + d^2)) / 2, the smaller ~ d/2 = 1.1e-13, cond ~ 1.8e13.
  const double d = std::ldexp(1.0, -42);
  EXPECT_TRUE(is_positive_definite(M2(1, 1, 1, 1 + d)));
  // Genuinely singular or indefinite: refused at any scale.
  const Matrix below_round_off = Diagonal({1, 1e-17}), indefinite = Diagonal({1, -1e-13});
  for (const double c : {1e-13, 1.0, 1e6}) {
    EXPECT_FALSE(is_positive_definite(c * M2(1, 1, 1, 1)));  // eigenvalues {0, 2}
    EXPECT_FALSE(is_positive_definite(c * below_round_off));
    EXPECT_FALSE(is_positive_definite(c * indefinite));
  }
}

TEST(LinalgNorms, SpectralNorm) {
  // [[3, 0], [4, 0]] has rank 1; its singular value is the column norm 5.
  EXPECT_NEAR(spectral_norm(M2(3, 0, 4, 0)), 5.0, 5 * kSmallSolveTolerance);
  // [[1, 2], [3, 4]]: M^T M = [[10, 14], [14, 20]], trace 30, det 4, so
  // sigma_max^2 = 15 + sqrt(221).
  EXPECT_NEAR(spectral_norm(M2(1, 2, 3, 4)), std::sqrt(15 + std::sqrt(221.0)),
              6 * kSmallSolveTolerance);
}

TEST(LinalgNorms, SpectralRadius) {
  // [[0, -2], [2, 0]] = 2 * rotation by 90 degrees: eigenvalues +-2i.
  EXPECT_NEAR(spectral_radius(M2(0, -2, 2, 0)), 2.0, 2 * kSmallSolveTolerance);
  EXPECT_EQ(spectral_radius(Matrix::Constant(1, 1, -3.0)), 3.0);  // 1x1: |a| exactly
  // Triangular: eigenvalues are the diagonal {0.5, -0.9}, although the norm exceeds 100.
  EXPECT_NEAR(spectral_radius(M2(0.5, 100, 0, -0.9)), 0.9, kSmallSolveTolerance);
}

TEST(LinalgNorms, EigenvaluesOfRotation) {
  const auto values = eigenvalues(M2(0, -2, 2, 0));  // +-2i, see above
  ASSERT_EQ(values.size(), 2u);
  for (const auto& lambda : values) {
    EXPECT_NEAR(lambda.real(), 0.0, 2 * kSmallSolveTolerance);
    EXPECT_NEAR(std::abs(lambda.imag()), 2.0, 2 * kSmallSolveTolerance);
  }
  EXPECT_NEAR(std::abs(values[0].imag() + values[1].imag()), 0.0, 2 * kSmallSolveTolerance);
}

TEST(LinalgStabilizability, UnstableModeMustBeReachable) {
  const Matrix A = Diagonal({2, 0.5});
  // The mode 2 lives in the first coordinate: B = [0; 1] cannot touch it.
  EXPECT_FALSE(is_stabilizable(A, Column(0, 1)));
  EXPECT_TRUE(is_stabilizable(A, Column(1, 0)));
}

TEST(LinalgStabilizability, StableModesNeedNoInput) {
  EXPECT_TRUE(is_stabilizable(Diagonal({0.5, -0.2}), Matrix::Zero(2, 1)));
}

TEST(LinalgStabilizability, MarginalModesCount) {
  // |lambda| = 1 is not asymptotically stable, so it must be controllable.
  EXPECT_FALSE(is_stabilizable(Matrix::Identity(1, 1), Matrix::Zero(1, 1)));
  EXPECT_FALSE(is_stabilizable(M2(0, -1, 1, 0), Matrix::Zero(2, 1)));  // eigenvalues +-i
}

TEST(LinalgStabilizability, JordanBlock) {
  // A = [[1, 1], [0, 1]]: the input must enter the chain's last state (Kalman rank test:
  // [B, AB] = [[0, 1], [1, 1]] is full rank; for B = [1; 0] it is [[1, 1], [0, 0]]).
  const Matrix A = M2(1, 1, 0, 1);
  EXPECT_TRUE(is_stabilizable(A, Column(0, 1)));
  EXPECT_FALSE(is_stabilizable(A, Column(1, 0)));
}

TEST(LinalgDetectability, DualOfStabilizability) {
  const Matrix A = Diagonal({2, 0.5});
  Matrix sees_unstable(1, 2), sees_stable(1, 2);
  sees_unstable << 1, 0;
  sees_stable << 0, 1;
  EXPECT_TRUE(is_detectable(sees_unstable, A));
  EXPECT_FALSE(is_detectable(sees_stable, A));  // the mode 2 is invisible
}

TEST(LinalgStabilizability, InvariantToScalingTheInput) {
  // (A, c B) has the controllable modes of (A, B) for every c != 0 (the PBH matrix
  // [A - lambda I, c B] has the row rank of [A - lambda I, B]). The pendulum plant
  // A = [[1.2, 1], [0, 1.1]], B = [0; 1] is controllable ([B, AB] = [[0, 1], [1, 1.1]]);
  // B = [1; 0] leaves the mode 1.1 unreachable ([B, AB] = [[1, 1.2], [0, 0]]).
  const Matrix A = M2(1.2, 1, 0, 1.1);
  for (const double c : {1e-14, 1e-12, 1e-6, 1.0, 1e8, 1e12}) {
    SCOPED_TRACE("scale " + std::to_string(c));
    EXPECT_TRUE(is_stabilizable(A, c * Column(0, 1)));
    EXPECT_FALSE(is_stabilizable(A, c * Column(1, 0)));
  }
}

TEST(LinalgDetectability, InvariantToScalingTheWeight) {
  // (c Q, A) is detectable iff (Q, A) is, for c > 0: Q = c I sees every mode of the
  // pendulum A (eigenvalues 1.2, 1.1); Q = c diag(1, 0) misses the mode 2 of diag(0.5, 2).
  const Matrix pendulum = M2(1.2, 1, 0, 1.1);
  for (const double c : {1e-14, 1e-12, 1e-6, 1.0, 1e8, 1e12}) {
    SCOPED_TRACE("scale " + std::to_string(c));
    EXPECT_TRUE(is_detectable(c * Matrix::Identity(2, 2), pendulum));
    EXPECT_FALSE(is_detectable(c * Diagonal({1, 0}), Diagonal({0.5, 2})));
  }
}

TEST(LinalgDataRate, SumsLogsOfUnstableModes) {
  // log2 2 + log2 4 = 1 + 2; the stable 0.5 contributes nothing.
  EXPECT_NEAR(data_rate_floor_bits(Diagonal({2, 0.5, -4})), 3.0, kSmallSolveTolerance);
  // +-2i: two modes of modulus 2, one bit each.
  EXPECT_NEAR(data_rate_floor_bits(M2(0, -2, 2, 0)), 2.0, 4 * kSmallSolveTolerance);
  EXPECT_EQ(data_rate_floor_bits(Diagonal({0.9, -0.3})), 0.0);        // stable: no rate needed
  EXPECT_EQ(data_rate_floor_bits(Matrix::Constant(1, 1, 1.0)), 0.0);  // log2 1 = 0
}

}  // namespace
}  // namespace covop
