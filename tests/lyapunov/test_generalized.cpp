// Generalized Lyapunov solvers: reference values, closed forms, agreement of all
// backends, residual/symmetry/PSD invariants, and failure statuses.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>
#include <tuple>

#include "covop/core/linalg.hpp"
#include "covop/lyapunov/generalized.hpp"
#include "covop/lyapunov/stability.hpp"
#include "lyapunov/fixtures.hpp"
#include "support/random_systems.hpp"
#include "support/tolerances.hpp"

namespace covop::lyapunov {
namespace {

using covop::testing::kAgreement;
using covop::testing::kIllConditionedEntry;
using covop::testing::kIllConditionedResidual;
using covop::testing::kIllConditionedSchur;
using covop::testing::kNonNormalRankDeficient;
using covop::testing::kQuoted12Digits;
using covop::testing::kSolverResidual;
using covop::testing::kSplittingIteration;

constexpr GeneralizedMethod kAllMethods[] = {GeneralizedMethod::kKronecker,
                                             GeneralizedMethod::kSplitting,
                                             GeneralizedMethod::kKrylov};

/// verify_* helper: residual scaled by ||P||, symmetry, PSD.
void verify_generalized_solution(const BernoulliOperator& op, const Matrix& W,
                                 const GeneralizedSolution& sol, double tolerance) {
  ASSERT_TRUE(sol.summary.converged()) << sol.summary.brief();
  EXPECT_LE(generalized_residual(op, sol.P, W), tolerance);
  EXPECT_NEAR(sol.summary.relative_residual, generalized_residual(op, sol.P, W), tolerance);
  EXPECT_TRUE(is_symmetric(sol.P));
  EXPECT_TRUE(is_positive_semidefinite(sol.P));
}

GeneralizedOptions with_method(GeneralizedMethod m) {
  GeneralizedOptions o;
  o.method = m;
  return o;
}

class AllMethods : public ::testing::TestWithParam<GeneralizedMethod> {};

TEST_P(AllMethods, PaperScalarSteadyState) {
  // Theorem 4 part 1 (exact in the scalar case): P_inf = 1 / (1 - omega^2),
  // omega^2 = 0.05 * 3.3^2 + 0.95 * 0.4^2 = 0.6965  =>  3.294892915980...
  const covop::testing::PaperScalar loop;
  const BernoulliOperator op(loop.A, loop.G, 0.05);
  const Matrix W = Matrix::Identity(1, 1);
  const GeneralizedSolution sol = solve_generalized_lyapunov(op, W, with_method(GetParam()));
  verify_generalized_solution(op, W, sol, kSolverResidual);
  EXPECT_NEAR(sol.P(0, 0), 1.0 / (1.0 - 0.6965), kQuoted12Digits);
  EXPECT_NEAR(sol.P(0, 0), 3.294892915980, kQuoted12Digits);
}

TEST_P(AllMethods, PendulumReferenceCovariance) {
  // The public reference value for pendulum-2x2.json at p = 0.1, W = I.
  const covop::testing::Pendulum loop;
  const BernoulliOperator op(loop.A, loop.G, 0.1);
  const Matrix W = Matrix::Identity(2, 2);
  const GeneralizedSolution sol = solve_generalized_lyapunov(op, W, with_method(GetParam()));
  verify_generalized_solution(op, W, sol, kSolverResidual);
  // The gain is quoted to 12 digits; P_inf is then accurate to ~1e-10 relative.
  constexpr double kFromRoundedGain = 1e-9;
  EXPECT_NEAR(sol.P(0, 0), 6.560706454383, kFromRoundedGain);
  EXPECT_NEAR(sol.P(0, 1), -2.898464256984, kFromRoundedGain);
  EXPECT_NEAR(sol.P(1, 0), -2.898464256984, kFromRoundedGain);
  EXPECT_NEAR(sol.P(1, 1), 3.069603376833, kFromRoundedGain);
}

TEST_P(AllMethods, AgreeOnRandomSeededSystems) {
  // All backends against the dense Kronecker solve, at p = p*/2 (well inside the
  // stable range) for random A (rho = 1.2) and a stabilizing G.
  std::mt19937_64 rng(424242);
  for (int n : {2, 3, 5, 8}) {
    const Matrix A = covop::testing::random_with_spectral_radius(n, 1.2, rng);
    const Matrix G = covop::testing::random_with_spectral_radius(n, 0.6, rng);
    const CriticalProbability crit = critical_loss_probability(A, G);
    ASSERT_GT(crit.critical_p, 0.0);
    const BernoulliOperator op(A, G, 0.5 * crit.critical_p);
    const Matrix W = covop::testing::random_spd(n, rng);
    const GeneralizedSolution ref =
        solve_generalized_lyapunov(op, W, with_method(GeneralizedMethod::kKronecker));
    const GeneralizedSolution sol = solve_generalized_lyapunov(op, W, with_method(GetParam()));
    verify_generalized_solution(op, W, sol, kSolverResidual);
    EXPECT_LE((sol.P - ref.P).norm() / ref.P.norm(), kAgreement) << "n = " << n;
  }
}

TEST_P(AllMethods, UnstableOperatorHasNoSteadyState) {
  // p = 0.2 > p* = 0.0783 for the paper's loop: no PSD solution may be returned.
  const covop::testing::PaperScalar loop;
  const BernoulliOperator op(loop.A, loop.G, 0.2);
  const GeneralizedSolution sol =
      solve_generalized_lyapunov(op, Matrix::Identity(1, 1), with_method(GetParam()));
  EXPECT_FALSE(sol.summary.converged()) << sol.summary.brief();
  EXPECT_EQ(sol.P.size(), 0);
  EXPECT_FALSE(sol.summary.message.empty());
}

INSTANTIATE_TEST_SUITE_P(Generalized, AllMethods, ::testing::ValuesIn(kAllMethods),
                         [](const auto& info) { return std::string(to_string(info.param)); });

TEST(GeneralizedSolver, KrylovNeedsFewIterationsWhereSplittingNeedsMany) {
  // docs/theory.md §2.1: at p*/2 GMRES needs far fewer iterations than the
  // splitting's sweeps. Seeded n = 20 system as in `covop bench lyapunov`.
  std::mt19937_64 rng(1);
  const int n = 20;
  const Matrix A = covop::testing::random_with_spectral_radius(n, 1.2, rng);
  const Matrix G = covop::testing::random_with_spectral_radius(n, 0.7, rng);
  const CriticalProbability crit = critical_loss_probability(A, G);
  const BernoulliOperator op(A, G, 0.5 * crit.critical_p);
  const Matrix W = Matrix::Identity(n, n);
  const auto krylov = solve_generalized_lyapunov(op, W, with_method(GeneralizedMethod::kKrylov));
  const auto split = solve_generalized_lyapunov(op, W, with_method(GeneralizedMethod::kSplitting));
  ASSERT_TRUE(krylov.summary.converged());
  ASSERT_TRUE(split.summary.converged());
  EXPECT_LT(krylov.summary.iterations, split.summary.iterations);
  EXPECT_LE((krylov.P - split.P).norm() / split.P.norm(), kAgreement);
}

TEST(GeneralizedSolver, FixedPointConvergesIffStable) {
  // Property: rho < 1 <=> the fixed-point (splitting) iteration converges.
  std::mt19937_64 rng(99);
  for (int trial = 0; trial < 12; ++trial) {
    const int n = 2 + trial % 4;
    const Matrix A = covop::testing::random_with_spectral_radius(n, 1.3, rng);
    const Matrix G = covop::testing::random_with_spectral_radius(n, 0.5, rng);
    const CriticalProbability crit = critical_loss_probability(A, G);
    for (double factor : {0.9, 1.1}) {
      const double p = std::min(1.0, factor * crit.critical_p);
      const BernoulliOperator op(A, G, p);
      const double rho = spectral_radius(op).value;
      if (std::abs(rho - 1.0) < 1e-3) continue;  // too close to call within the budget
      GeneralizedOptions options = with_method(GeneralizedMethod::kSplitting);
      options.max_sweeps = 20000;
      const auto sol = solve_generalized_lyapunov(op, Matrix::Identity(n, n), options);
      EXPECT_EQ(sol.summary.converged(), rho < 1.0) << "rho = " << rho << ", " << sol.summary.brief();
    }
  }
}

TEST(GeneralizedSolver, RejectsBadInput) {
  const covop::testing::PaperScalar loop;
  const BernoulliOperator op(loop.A, loop.G, 0.05);
  EXPECT_THROW(solve_generalized_lyapunov(op, Matrix::Identity(2, 2)), std::invalid_argument);
  EXPECT_THROW(solve_generalized_lyapunov(op, -Matrix::Identity(1, 1)), std::invalid_argument);
  GeneralizedOptions bad;
  bad.tolerance = -1;
  EXPECT_THROW(solve_generalized_lyapunov(op, Matrix::Identity(1, 1), bad), std::invalid_argument);
  EXPECT_THROW(BernoulliOperator(loop.A, loop.G, 1.5), std::invalid_argument);
  EXPECT_THROW(generalized_method_from_string("gmres", "--method"), std::invalid_argument);
}


TEST(GeneralizedLyapunov, NearlySingularButValidIsSolvedOrAStatus) {
  // G = [[1 - 1e-10, 1e3], [0, 0.5]] at p = 0: rho(T_0) = rho(G)^2 = (1 - 1e-10)^2 < 1, so a
  // unique PSD solution exists, but I - G(x)G has pivots ~2e-10 against ~1e6 (the dense LU's
  // default rank test called it singular). Auto returns P with its residual; P >= W.
  const Matrix G = (Matrix(2, 2) << 1 - 1e-10, 1e3, 0, 0.5).finished();
  const Matrix A = (Matrix(2, 2) << 1.5, 1e3, 0, 0.5).finished();
  const BernoulliOperator op(A, G, 0.0);
  const Matrix W = Matrix::Identity(2, 2);
  const GeneralizedSolution sol = solve_generalized_lyapunov(op, W);
  ASSERT_GT(sol.P.size(), 0) << sol.summary.brief();
  EXPECT_TRUE((sol.summary.relative_residual >= 0 && sol.summary.relative_residual <= kIllConditionedResidual) || !sol.summary.converged())
      << sol.summary.brief();
  EXPECT_NE(sol.summary.message.find("condition"), std::string::npos) << sol.summary.brief();
  EXPECT_TRUE(is_positive_semidefinite(Matrix(sol.P - W)));
  // The (2, 2) entry solves the scalar equation P22 = 0.25 P22 + 1 exactly: 4/3.
  EXPECT_NEAR(sol.P(1, 1), 4.0 / 3.0, kIllConditionedEntry);
}


// ---- hard cases: entries spanning many orders of magnitude, rank-deficient solutions ----

/// A message next to rho(T_p) < 1 must not claim instability.
void expect_no_instability_claim(const GeneralizedSolution& sol) {
  EXPECT_EQ(sol.summary.message.find(">= 1"), std::string::npos) << sol.summary.brief();
}

Matrix rotation(double theta) {
  return (Matrix(2, 2) << std::cos(theta), -std::sin(theta), std::sin(theta), std::cos(theta)).finished();
}

TEST(GeneralizedHard, NonNormalSteinEquationIsSolved) {
  // G = [[0.9, 1e4], [0, 0.9]] = 0.9 I + N, N = 1e4 e1 e2^T, A = G: T_p(P) = G P G^T for
  // every p, rho(T_p) = 0.81. The dense system has reciprocal condition ~4e-19 (it was
  // once reported "singular"); the equation is not. Closed form: G^k = 0.9^k I +
  // k 0.9^{k-1} N, so P = sum_k G^k G^kT has P22 = sum 0.81^k = 1 / 0.19,
  // P12 = 1e4 sum k 0.9^{2k-1} = 1e4 * 0.9 / 0.19^2, and
  // P11 = 1 / 0.19 + 1e8 sum k^2 0.81^{k-1} = 1 / 0.19 + 1e8 * 1.81 / 0.19^3.
  const Matrix G = (Matrix(2, 2) << 0.9, 1e4, 0, 0.9).finished();
  Matrix expected(2, 2);
  expected << 1 / 0.19 + 1e8 * 1.81 / std::pow(0.19, 3), 1e4 * 0.9 / (0.19 * 0.19),
      1e4 * 0.9 / (0.19 * 0.19), 1 / 0.19;
  const Matrix W = Matrix::Identity(2, 2);
  for (const double p : {0.0, 0.3, 0.9}) {
    SCOPED_TRACE("p = " + std::to_string(p));
    const BernoulliOperator op(G, G, p);
    // auto, the dense system and the splitting all solve it: entrywise to 1e-10 relative
    // (measured: within 5e-14 of each other; the closed form is a few roundings).
    for (const GeneralizedMethod method :
         {GeneralizedMethod::kAuto, GeneralizedMethod::kKronecker, GeneralizedMethod::kSplitting}) {
      const GeneralizedSolution sol = solve_generalized_lyapunov(op, W, with_method(method));
      ASSERT_TRUE(sol.summary.converged()) << to_string(method) << ": " << sol.summary.brief();
      const Matrix relative_error = (sol.P - expected).cwiseQuotient(expected).cwiseAbs();
      EXPECT_LE(relative_error.maxCoeff(), kAgreement) << to_string(method) << "\n" << sol.P;
      expect_no_instability_claim(sol);
    }
    // GMRES on the Stein-preconditioned form cannot resolve P22 = 5.26 beside P11 = 2.6e10
    // for p > 0 (its operator is applied with absolute errors ~1e8 eps ||P||): it must say
    // so, and never that rho(T_p) >= 1.
    const GeneralizedSolution krylov = solve_generalized_lyapunov(op, W, with_method(GeneralizedMethod::kKrylov));
    if (krylov.summary.converged()) {
      EXPECT_LE(((krylov.P - expected).cwiseQuotient(expected).cwiseAbs()).maxCoeff(), kAgreement);
    } else {
      EXPECT_NE(krylov.summary.termination, Termination::kNoSolution) << krylov.summary.brief();
    }
    expect_no_instability_claim(krylov);
  }
}

TEST(GeneralizedHard, AutoReportsTheDenseConditionWhenItReplacesTheDenseSolve) {
  // G = Q [[0.5, 1e4], [0, 0.3]] Q^T, Q the rotation by 1, W = b b^T with b = Q e1, A = G:
  // G b = 0.5 b, so P = sum 0.25^k b b^T = (4/3) b b^T exactly (rank 1). The dense system
  // (reciprocal condition ~1e-19) leaves a small residual but an error of 50% in P, so auto
  // solves it by the Schur-based path and says why, with the condition estimate. Measured
  // error of auto's P: 1.3e-8 relative; its residual cannot be evaluated below ~1e-8 here
  // (G P G^T is formed from products 1e8 ||P||), so 1e-6 is the bar.
  const Matrix Q = rotation(1.0);
  const Matrix G = Q * (Matrix(2, 2) << 0.5, 1e4, 0, 0.3).finished() * Q.transpose();
  const Vector b = Q.col(0);
  const Matrix W = b * b.transpose();
  const Matrix expected = (4.0 / 3.0) * W;
  for (const double p : {0.0, 0.5}) {
    SCOPED_TRACE("p = " + std::to_string(p));
    const BernoulliOperator op(G, G, p);
    const GeneralizedSolution sol = solve_generalized_lyapunov(op, W);
    ASSERT_TRUE(sol.summary.converged()) << sol.summary.brief();
    EXPECT_NE(sol.summary.method_used, "kronecker");
    EXPECT_NE(sol.summary.message.find("reciprocal condition estimate"), std::string::npos)
        << sol.summary.message;
    EXPECT_LE((sol.P - expected).norm() / expected.norm(), kIllConditionedSchur);
    expect_no_instability_claim(sol);
    // The dense system asked for by name is kept, with the same warning.
    const GeneralizedSolution dense = solve_generalized_lyapunov(op, W, with_method(GeneralizedMethod::kKronecker));
    EXPECT_NE(dense.summary.message.find("reciprocal condition estimate"), std::string::npos)
        << dense.summary.brief();
    expect_no_instability_claim(dense);
  }
}

TEST(GeneralizedHard, NilpotentPlantSteadyState) {
  // A = G = [[0, 1e4], [0, 0]] (the LQR gain of this plant with B = [0; 1], Q = I, R = 1 is
  // 0): A^2 = 0, so P = W + A W A^T = diag(1e8 + 1, 1) for every p.
  const Matrix A = (Matrix(2, 2) << 0, 1e4, 0, 0).finished();
  const Matrix expected = Eigen::Vector2d(1e8 + 1, 1).asDiagonal();
  for (const double p : {0.0, 0.1, 0.9}) {
    const BernoulliOperator op(A, A, p);
    const GeneralizedSolution sol = solve_generalized_lyapunov(op, Matrix::Identity(2, 2));
    ASSERT_TRUE(sol.summary.converged()) << sol.summary.brief();
    EXPECT_LE((sol.P - expected).norm() / expected.norm(), kSolverResidual) << "p = " << p;
  }
}

TEST(GeneralizedHard, RankDeficientSteadyStateIsKept) {
  // W = b b^T, b = e1, with diagonal A = diag(1.2, 0.3), G = diag(0.5, 0.3): e1 e1^T is
  // invariant, T_p(e1 e1^T) = (1.44 p + 0.25 (1 - p)) e1 e1^T, so
  // P = e1 e1^T / (1 - 1.44 p - 0.25 (1 - p)), rank 1 (rho(T_p) = 1.44 p + 0.25 (1 - p) < 1
  // for p < 0.63). Every method must return it, converged, never "not PSD: rho >= 1".
  const Matrix A = Eigen::Vector2d(1.2, 0.3).asDiagonal();
  const Matrix G = Eigen::Vector2d(0.5, 0.3).asDiagonal();
  Matrix W = Matrix::Zero(2, 2);
  W(0, 0) = 1;
  for (const double p : {0.0, 0.3, 0.6}) {
    const BernoulliOperator op(A, G, p);
    const Matrix expected = W / (1 - 1.44 * p - 0.25 * (1 - p));
    for (const GeneralizedMethod method : {GeneralizedMethod::kAuto, GeneralizedMethod::kKronecker,
                                           GeneralizedMethod::kSplitting, GeneralizedMethod::kKrylov}) {
      SCOPED_TRACE(std::string(to_string(method)) + ", p = " + std::to_string(p));
      const GeneralizedSolution sol = solve_generalized_lyapunov(op, W, with_method(method));
      ASSERT_TRUE(sol.summary.converged()) << sol.summary.brief();
      // The splitting stops at its 1e-14 residual: 1e-12 covers that iteration's error.
      EXPECT_LE((sol.P - expected).norm() / expected.norm(), kSplittingIteration);
      expect_no_instability_claim(sol);
    }
  }
}

TEST(GeneralizedHard, RankDeficientNonNormalSteadyStateIsKept) {
  // As above but rotated and far from normal: G = A = Q [[0.5, 100], [0, 0.3]] Q^T, Q the
  // rotation by 1, b = Q e1: G b = 0.5 b, P = (4/3) b b^T, rank 1. Round-off makes the
  // computed P slightly indefinite (smallest eigenvalue ~-1e-9 against ||P|| = 4/3, once
  // rejected as "not PSD: rho(T_p) >= 1"); it is PSD within its own error level, kept.
  // Measured errors: dense 9e-9, Schur-based below 1e-12; 1e-7 is the bar.
  const Matrix Q = rotation(1.0);
  const Matrix G = Q * (Matrix(2, 2) << 0.5, 100, 0, 0.3).finished() * Q.transpose();
  const Vector b = Q.col(0);
  const Matrix W = b * b.transpose();
  const Matrix expected = (4.0 / 3.0) * W;
  for (const double p : {0.0, 0.5}) {
    const BernoulliOperator op(G, G, p);
    for (const GeneralizedMethod method : {GeneralizedMethod::kAuto, GeneralizedMethod::kKronecker,
                                           GeneralizedMethod::kSplitting, GeneralizedMethod::kKrylov}) {
      SCOPED_TRACE(std::string(to_string(method)) + ", p = " + std::to_string(p));
      const GeneralizedSolution sol = solve_generalized_lyapunov(op, W, with_method(method));
      ASSERT_TRUE(sol.summary.converged()) << sol.summary.brief();
      EXPECT_LE((sol.P - expected).norm() / expected.norm(), kNonNormalRankDeficient);
      expect_no_instability_claim(sol);
    }
  }
}

TEST(GeneralizedHard, SingularOperatorIsDecidedByTheSpectralRadius) {
  // G = A = diag(1, 0.5) at p = 0: rho(T_0) = 1 exactly and I - T_0 has an exact zero
  // pivot; G = A = diag(1.2, 0.5): rho = 1.44, the dense solve gives a P with
  // P11 = 1 / (1 - 1.44) < 0. Both: no solution, and the message gives rho(T_p).
  for (const double top : {1.0, 1.2}) {
    const Matrix G = Eigen::Vector2d(top, 0.5).asDiagonal();
    const BernoulliOperator op(G, G, 0.0);
    for (const GeneralizedMethod method : {GeneralizedMethod::kAuto, GeneralizedMethod::kKronecker}) {
      const GeneralizedSolution sol =
          solve_generalized_lyapunov(op, Matrix::Identity(2, 2), with_method(method));
      EXPECT_EQ(sol.summary.termination, Termination::kNoSolution) << sol.summary.brief();
      EXPECT_EQ(sol.P.size(), 0);
      EXPECT_NE(sol.summary.message.find("rho(T_p) = "), std::string::npos) << sol.summary.message;
    }
  }
}

}  // namespace
}  // namespace covop::lyapunov
