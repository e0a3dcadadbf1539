// One-term Stein solver: closed forms, residuals, agreement with the Kronecker form.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "covop/lyapunov/stein.hpp"
#include "support/random_systems.hpp"
#include "support/tolerances.hpp"

namespace covop::lyapunov {
namespace {

using covop::testing::kAgreement;
using covop::testing::kNearResonance;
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

// ---- near resonance: s lambda_i lambda_j = 1 - 2e-10 ------------------------------------

/// r R(theta), R the rotation by theta: eigenvalues r e^{+-i theta}.
Matrix scaled_rotation(double theta, double r) {
  Matrix F(2, 2);
  F << r * std::cos(theta), -r * std::sin(theta), r * std::sin(theta), r * std::cos(theta);
  return F;
}

Matrix random_orthogonal(int n, std::mt19937_64& rng) {
  return covop::testing::random_matrix(n, n, rng).householderQr().householderQ();
}

struct HardStein {
  std::string name;
  Matrix F;
};

/// Matrices with lambda_i lambda_j = 1 - 2e-10 for some pair (|lambda| = 1 - 1e-10, or a
/// complex pair of modulus sqrt(1 - 2e-10)), normal and not, 2x2 to 80x80.
std::vector<HardStein> near_resonant_cases() {
  std::mt19937_64 rng(20260101);  // fixed seed: the cases are reproducible
  const double l = 1 - 1e-10, r = std::sqrt(1 - 2e-10);
  std::vector<HardStein> cases;
  for (const double theta : {0.7, 2.0, 0.01})
    cases.push_back({"rotation " + std::to_string(theta), scaled_rotation(theta, r)});
  {
    const Matrix Q = random_orthogonal(2, rng);
    cases.push_back({"rotated rotation", Q * scaled_rotation(0.7, r) * Q.transpose()});
  }
  {
    const Matrix Q = random_orthogonal(2, rng);
    cases.push_back({"diag(l, -l) rotated", Q * Matrix(Eigen::Vector2d(l, -l).asDiagonal()) * Q.transpose()});
  }
  {
    Matrix T(2, 2);
    T << l, 3, 0, -l;
    const Matrix Q = random_orthogonal(2, rng);
    cases.push_back({"[[l, 3], [0, -l]] rotated", Q * T * Q.transpose()});
  }
  {
    Matrix D = Matrix::Zero(4, 4);
    D.topLeftCorner(2, 2) = scaled_rotation(0.7, r);
    D.bottomRightCorner(2, 2) = scaled_rotation(1.9, r);
    D.topRightCorner(2, 2) = covop::testing::random_matrix(2, 2, rng);
    const Matrix Q = random_orthogonal(4, rng);
    cases.push_back({"4x4, two near pairs", Q * D * Q.transpose()});
  }
  {
    Matrix D = Matrix::Zero(4, 4);
    D.diagonal() << l, -l, l, -l;
    D.triangularView<Eigen::StrictlyUpper>() = covop::testing::random_matrix(4, 4, rng);
    const Matrix Q = random_orthogonal(4, rng);
    cases.push_back({"4x4, +-l twice", Q * D * Q.transpose()});
  }
  {
    Matrix D = Matrix::Zero(4, 4);
    D.triangularView<Eigen::StrictlyUpper>() = covop::testing::random_matrix(4, 4, rng);
    D(0, 0) = l;
    D(1, 1) = -l;
    D.bottomRightCorner(2, 2) = scaled_rotation(0.7, r);
    const Matrix Q = random_orthogonal(4, rng);
    cases.push_back({"4x4, +-l and a near pair", Q * D * Q.transpose()});
  }
  for (const int n : {30, 80}) {
    // Upper triangular with 2x2 rotation blocks of radius 0.9, two of them near resonance.
    Matrix D = 0.3 * covop::testing::random_matrix(n, n, rng);
    D.triangularView<Eigen::StrictlyLower>().setZero();
    for (int i = 0; i + 1 < n; i += 2)
      D.block(i, i, 2, 2) = scaled_rotation(0.3 + 2.5 * i / n, i == 0 || i == n / 2 ? r : 0.9);
    const Matrix Q = random_orthogonal(n, rng);
    cases.push_back({"n = " + std::to_string(n) + ", two near pairs", Q * D * Q.transpose()});
  }
  return cases;
}

TEST(SteinNearResonance, ConvergedMeansResidualWithinTolerance) {
  // Before the pair solves used full-pivot LU and the symmetric path averaged its base
  // blocks, these gave relative residuals up to 4e-7 (rotation 0.7: 1.8e-7; 4x4 with two
  // near pairs: 4e-7; n = 80: 3.7e-10), all reported as converged. Measured now: at most
  // 9e-15. The rule checked: a solve that says converged has relative residual
  // <= kSteinTolerance, recomputed here.
  std::mt19937_64 rng(77);
  for (const HardStein& c : near_resonant_cases()) {
    const int n = static_cast<int>(c.F.rows());
    const Matrix C_identity = Matrix::Identity(n, n);
    const Matrix C_spd = covop::testing::random_spd(n, rng);
    const Matrix C_general = covop::testing::random_matrix(n, n, rng);
    for (const Matrix* C : {&C_identity, &C_spd, &C_general}) {
      SCOPED_TRACE(c.name);
      const SteinSolution sol = solve_stein(c.F, *C);
      ASSERT_EQ(sol.X.rows(), n) << sol.summary.brief();
      const double residual = stein_residual(c.F, sol.X, *C, 1.0);
      if (sol.summary.converged()) {
        EXPECT_LE(sol.summary.relative_residual, kSteinTolerance) << sol.summary.brief();
        EXPECT_LE(residual, kSteinTolerance) << sol.summary.brief();
      }
      // And here they do converge, without needing refinement: 1 - s |lambda|^2 = 2e-10 is
      // far from the solvability margin 1e3 eps.
      EXPECT_TRUE(sol.summary.converged()) << sol.summary.brief();
      EXPECT_LE(residual, kSolverResidual) << sol.summary.brief();
    }
  }
}

TEST(SteinNearResonance, RotationMatchesClosedForm) {
  // F = [[a, -b], [b, a]] (as stored) has F F^T = (a^2 + b^2) I, so X = F X F^T + I is
  // X = I / (1 - a^2 - b^2), 1 - a^2 - b^2 ~ 2e-10, evaluated in long double (64-bit
  // significand: a^2 + b^2 to ~1e-19, so the reference is good to ~5e-10 relative). The
  // solve's forward error is bounded by cond * eps ~ 5e9 * 2.2e-16 ~ 1.1e-6; 1e-5 is that
  // bound with headroom, and a wrong solve (or a residual of 1e-7) is far outside it.
  for (const double theta : {0.7, 2.0, 0.01}) {
    const Matrix F = scaled_rotation(theta, std::sqrt(1 - 2e-10));
    const long double a = F(0, 0), b = F(1, 0);
    const double x = static_cast<double>(1.0L / (1.0L - a * a - b * b));
    const SteinSolution sol = solve_stein(F, Matrix::Identity(2, 2));
    ASSERT_TRUE(sol.summary.converged()) << sol.summary.brief();
    EXPECT_LE((sol.X - x * Matrix::Identity(2, 2)).norm() / (x * std::sqrt(2.0)), kNearResonance)
        << "theta = " << theta;
  }
}

TEST(SteinNearResonance, CachedPairSolvesKeepTheResidual) {
  // The cached small solves were precomputed inverses; near resonance their products left
  // Schur-basis residuals of 1.3e-7 (4x4, two near pairs) where elimination leaves ~eps.
  std::mt19937_64 rng(78);
  for (const HardStein& c : near_resonant_cases()) {
    SCOPED_TRACE(c.name);
    const int n = static_cast<int>(c.F.rows());
    SteinSchurSolver solver(c.F);
    ASSERT_TRUE(solver.solvable());
    solver.cache_block_solves();
    const Matrix C = covop::testing::random_spd(n, rng);
    Matrix C_hat = solver.U().transpose() * C * solver.U();
    C_hat = (0.5 * (C_hat + C_hat.transpose())).eval();
    Matrix symmetric = C_hat, general = C_hat;
    solver.solve_symmetric_in_schur_basis(symmetric);
    solver.solve_in_schur_basis(general);
    EXPECT_LE(stein_residual(solver.T(), symmetric, C_hat, 1.0), kSolverResidual);
    EXPECT_LE(stein_residual(solver.T(), general, C_hat, 1.0), kSolverResidual);
  }
}

TEST(SteinSolver, FarFromNormalIsAnEstimateNotConverged) {
  // F = Q T Q^T, T upper bidiagonal with diagonal 0.95 cos(0.3 i) and superdiagonal 1e4:
  // F X F^T is formed from products ~1e8 ||X||, so the residual cannot be evaluated below
  // ~1e-8 relative. The solver must not call that converged: an estimate (kInaccurate)
  // with X, its residual above the tolerance, and the round-off level in the message.
  std::mt19937_64 rng(79);
  const int n = 6;
  Matrix T = Matrix::Zero(n, n);
  for (int i = 0; i < n; ++i) T(i, i) = 0.95 * std::cos(0.3 * i);
  for (int i = 0; i + 1 < n; ++i) T(i, i + 1) = 1e4;
  const Matrix Q = random_orthogonal(n, rng);
  const Matrix F = Q * T * Q.transpose();
  const SteinSolution sol = solve_stein(F, covop::testing::random_spd(n, rng));
  EXPECT_EQ(sol.summary.termination, Termination::kInaccurate) << sol.summary.brief();
  EXPECT_GT(sol.summary.relative_residual, kSteinTolerance);
  ASSERT_EQ(sol.X.rows(), n);
  EXPECT_TRUE(sol.X.allFinite());
  EXPECT_GE(sol.summary.iterations, 2) << "refinement is tried before giving up";
  EXPECT_LE(sol.summary.iterations, 1 + kSteinRefinementSteps);
  EXPECT_NE(sol.summary.message.find("round-off level"), std::string::npos) << sol.summary.message;
}

TEST(SteinSolver, WellConditionedSolvesNeedNoRefinement) {
  // The common path is unchanged: one solve, no refinement, residual at round-off.
  std::mt19937_64 rng(80);
  for (const int n : {5, 30, 80}) {
    const Matrix F = covop::testing::random_with_spectral_radius(n, 0.95, rng);
    for (const Matrix& C : {covop::testing::random_spd(n, rng), covop::testing::random_matrix(n, n, rng)}) {
      const SteinSolution sol = solve_stein(F, C);
      ASSERT_TRUE(sol.summary.converged()) << sol.summary.brief();
      EXPECT_EQ(sol.summary.iterations, 1) << "n = " << n;
      EXPECT_LE(sol.summary.relative_residual, kSolverResidual) << "n = " << n;
    }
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
