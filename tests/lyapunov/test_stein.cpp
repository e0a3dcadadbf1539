// One-term Stein solver: closed forms, residuals, agreement with the Kronecker form.
#include <gtest/gtest.h>

#include <random>

#include "covop/lyapunov/stein.hpp"
#include "support/random_systems.hpp"
#include "support/tolerances.hpp"

namespace covop::lyapunov {
namespace {

using covop::testing::kAgreement;
using covop::testing::kSolverResidual;

TEST(SteinSolver, ScalarClosedForm) {
  // x = s f^2 x + c  =>  x = c / (1 - s f^2).
  const Matrix F = Matrix::Constant(1, 1, 0.9);
  const Matrix C = Matrix::Constant(1, 1, 2.0);
  const SteinSolution sol = solve_stein(F, C, 0.5);
  ASSERT_TRUE(sol.summary.converged());
  EXPECT_NEAR(sol.X(0, 0), 2.0 / (1.0 - 0.5 * 0.81), kSolverResidual);
}

TEST(SteinSolver, MatchesKroneckerSolveOnRandomSystems) {
  // Independent computation: vec(X) = (I - s F (x) F)^{-1} vec(C) by dense LU.
  std::mt19937_64 rng(20261212);
  for (int n : {1, 2, 3, 5, 8, 13}) {
    const Matrix F = covop::testing::random_with_spectral_radius(n, 0.95, rng);
    const Matrix C = covop::testing::random_spd(n, rng);
    const double s = 0.8;
    const SteinSolution sol = solve_stein(F, C, s);
    ASSERT_TRUE(sol.summary.converged()) << sol.summary.brief();
    EXPECT_LE(sol.summary.relative_residual, kSolverResidual) << "n = " << n;
    Matrix K(n * n, n * n);
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) K.block(i * n, j * n, n, n) = F(i, j) * F;
    const Matrix I = Matrix::Identity(n * n, n * n);
    const Vector x = (I - s * K).partialPivLu().solve(C.reshaped());
    EXPECT_LE((sol.X.reshaped() - x).norm() / x.norm(), kAgreement) << "n = " << n;
    EXPECT_LE((sol.X - sol.X.transpose()).norm() / sol.X.norm(), kSolverResidual);
  }
}

TEST(SteinSolver, NonsymmetricRightHandSideAndLargerSizes) {
  std::mt19937_64 rng(7);
  for (int n : {20, 40, 80}) {
    const Matrix F = covop::testing::random_with_spectral_radius(n, 0.99, rng);
    const Matrix C = covop::testing::random_matrix(n, n, rng);
    const SteinSolution sol = solve_stein(F, C);
    ASSERT_TRUE(sol.summary.converged());
    EXPECT_LE(sol.summary.relative_residual, kSolverResidual) << "n = " << n;
  }
}

/// vec(X) = (I - s F (x) F)^{-1} vec(C) by dense LU: independent of the Schur solver.
Matrix kronecker_stein(const Matrix& F, const Matrix& C, double s) {
  const int n = static_cast<int>(F.rows());
  Matrix K(n * n, n * n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) K.block(i * n, j * n, n, n) = F(i, j) * F;
  const Vector x = (Matrix::Identity(n * n, n * n) - s * K).partialPivLu().solve(C.reshaped());
  return x.reshaped(n, n);
}

/// ||X - s F X F^T - C||_F / ||X||_F.
double stein_residual(const Matrix& F, const Matrix& X, const Matrix& C, double s) {
  return (X - s * F * X * F.transpose() - C).norm() / X.norm();
}

/// Q diag(blocks) Q^T with every diagonal block 2x2 (complex pair r e^{+-i theta}),
/// plus one real eigenvalue when n is odd: a real Schur form made only of 2x2 blocks.
Matrix all_complex_pairs(int n, double radius, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> angle(0.3, 2.8), modulus(0.2, 1.0);
  Matrix D = Matrix::Zero(n, n);
  int i = 0;
  for (; i + 1 < n; i += 2) {
    const double r = radius * modulus(rng), theta = angle(rng);
    // A non-normal 2x2 block with eigenvalues r e^{+-i theta}.
    D(i, i) = r * std::cos(theta);
    D(i + 1, i + 1) = r * std::cos(theta);
    D(i, i + 1) = 2.0 * r * std::sin(theta);
    D(i + 1, i) = -0.5 * r * std::sin(theta);
  }
  if (i < n) D(i, i) = 0.5 * radius;
  const Matrix Q = covop::testing::random_matrix(n, n, rng).householderQr().householderQ();
  return Q * D * Q.transpose();
}

TEST(SteinSolver, RecursiveSolverMatchesKroneckerAcrossTheBaseCaseThreshold) {
  // The blocked solver uses the column recurrence up to 24 and splits above; sizes on
  // both sides of one and two levels of splitting, symmetric and nonsymmetric C.
  std::mt19937_64 rng(424242);
  for (int n : {23, 24, 25, 26, 31, 49, 50}) {
    const Matrix F = covop::testing::random_with_spectral_radius(n, 0.97, rng);
    for (bool symmetric : {true, false}) {
      Matrix C = covop::testing::random_matrix(n, n, rng);
      if (symmetric) C = (0.5 * (C + C.transpose())).eval();  // exactly symmetric: that path
      const double s = 0.9;
      const SteinSolution sol = solve_stein(F, C, s);
      ASSERT_TRUE(sol.summary.converged()) << sol.summary.brief();
      EXPECT_LE(sol.summary.relative_residual, kSolverResidual) << "n = " << n;
      if (n <= 31) {  // the n^2 x n^2 reference gets slow beyond
        const Matrix X = kronecker_stein(F, C, s);
        EXPECT_LE((sol.X - X).norm() / X.norm(), kAgreement) << "n = " << n;
      }
      if (symmetric) {
        EXPECT_EQ((sol.X - sol.X.transpose()).norm(), 0.0) << "n = " << n;
      }
    }
  }
}

TEST(SteinSolver, OnlyTwoByTwoBlocks) {
  // Every split point must step around a 2x2 block; odd n adds one 1x1 block.
  std::mt19937_64 rng(99);
  for (int n : {24, 25, 50, 51, 96}) {
    const Matrix F = all_complex_pairs(n, 0.95, rng);
    const Matrix C = covop::testing::random_matrix(n, n, rng);
    const Matrix C_sym = C * C.transpose();
    for (const Matrix* rhs : {&C, &C_sym}) {
      const SteinSolution sol = solve_stein(F, *rhs, 1.0);
      ASSERT_TRUE(sol.summary.converged()) << sol.summary.brief();
      EXPECT_LE(sol.summary.relative_residual, kSolverResidual) << "n = " << n;
      if (n <= 25) {
        const Matrix X = kronecker_stein(F, *rhs, 1.0);
        EXPECT_LE((sol.X - X).norm() / X.norm(), kAgreement) << "n = " << n;
      }
    }
  }
}

TEST(SteinSolver, ZeroAndLargeWeights) {
  std::mt19937_64 rng(5);
  const int n = 40;
  const Matrix F = covop::testing::random_with_spectral_radius(n, 0.8, rng);
  const Matrix C = covop::testing::random_matrix(n, n, rng);
  // s = 0: X = C (the recursion's couplings all vanish).
  const SteinSolution zero = solve_stein(F, C, 0.0);
  ASSERT_TRUE(zero.summary.converged());
  EXPECT_LE((zero.X - C).norm() / C.norm(), kSolverResidual);
  // s = 1.4: sqrt(s) rho(F) < 1 still; s = 2.5: not Schur-stable, yet uniquely solvable.
  for (double s : {1.4, 2.5}) {
    const SteinSolution sol = solve_stein(F, C, s);
    ASSERT_TRUE(sol.summary.converged()) << sol.summary.brief();
    EXPECT_LE(stein_residual(F, sol.X, C, s), kSolverResidual) << "s = " << s;
  }
}

TEST(SteinSchurSolver, SymmetricGeneralAndCachedPathsAgree) {
  std::mt19937_64 rng(31337);
  for (int n : {7, 24, 25, 60, 81}) {
    const Matrix F = covop::testing::random_with_spectral_radius(n, 0.99, rng);
    SteinSchurSolver solver(F, 0.7);
    ASSERT_TRUE(solver.solvable());
    const Matrix C = covop::testing::random_spd(n, rng);
    Matrix C_hat = solver.U().transpose() * C * solver.U();
    C_hat = 0.5 * (C_hat + C_hat.transpose()).eval();
    Matrix general = C_hat, symmetric = C_hat;
    // Only the lower triangle is read by the symmetric path.
    symmetric.triangularView<Eigen::StrictlyUpper>().setConstant(1e300);
    solver.solve_in_schur_basis(general);
    solver.solve_symmetric_in_schur_basis(symmetric);
    EXPECT_EQ((symmetric - symmetric.transpose()).norm(), 0.0);
    EXPECT_LE((symmetric - general).norm() / general.norm(), kAgreement) << "n = " << n;
    const Matrix& T = solver.T();
    EXPECT_LE(stein_residual(T, symmetric, C_hat, 0.7), kSolverResidual) << "n = " << n;
    // The cached small block solves give the same answers (and repeated solves agree).
    solver.cache_block_solves();
    Matrix cached = C_hat;
    solver.solve_symmetric_in_schur_basis(cached);
    EXPECT_LE((cached - symmetric).norm() / symmetric.norm(), kAgreement) << "n = " << n;
    Matrix cached_general = C_hat + covop::testing::random_matrix(n, n, rng);
    const Matrix rhs = cached_general;
    solver.solve_in_schur_basis(cached_general);
    EXPECT_LE(stein_residual(T, cached_general, rhs, 0.7), kSolverResidual) << "n = " << n;
  }
}

TEST(SteinSolver, ReportsSingularEquation) {
  // lambda = 1 gives 1 - lambda^2 = 0: no unique solution.
  const Matrix F = Matrix::Identity(2, 2);
  const SteinSolution sol = solve_stein(F, Matrix::Identity(2, 2));
  EXPECT_EQ(sol.summary.termination, Termination::kNoSolution);
}

TEST(SteinSolver, RejectsMismatchedShapes) {
  EXPECT_THROW(solve_stein(Matrix::Identity(2, 3), Matrix::Identity(2, 2)), std::invalid_argument);
  EXPECT_THROW(solve_stein(Matrix::Identity(2, 2), Matrix::Identity(3, 3)), std::invalid_argument);
}

}  // namespace
}  // namespace covop::lyapunov
