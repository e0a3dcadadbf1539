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
