// Generalized Lyapunov solvers: reference values, closed forms, agreement of all
// backends (STYLE.md 9), residual/symmetry/PSD invariants, and failure statuses.
#include <gtest/gtest.h>

#include <random>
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
using covop::testing::kQuoted12Digits;
using covop::testing::kSolverResidual;

constexpr GeneralizedMethod kAllMethods[] = {GeneralizedMethod::kKronecker,
                                             GeneralizedMethod::kSplitting,
                                             GeneralizedMethod::kKrylov};

/// verify_* helper (STYLE.md 7): residual scaled by ||P||, symmetry, PSD.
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
  // Issue 2's reference value for pendulum-2x2.json at p = 0.1, W = I.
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
  // DESIGN.md 2.1 / issue 2: at p*/2 GMRES needs far fewer iterations than the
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
  // Property (issue 2): rho < 1 <=> the fixed-point (splitting) iteration converges.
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
  EXPECT_TRUE(sol.summary.relative_residual >= 0 && sol.summary.relative_residual <= 1e-8 || !sol.summary.converged())
      << sol.summary.brief();
  EXPECT_NE(sol.summary.message.find("condition"), std::string::npos) << sol.summary.brief();
  EXPECT_TRUE(is_positive_semidefinite(Matrix(sol.P - W)));
  // The (2, 2) entry solves the scalar equation P22 = 0.25 P22 + 1 exactly: 4/3.
  EXPECT_NEAR(sol.P(1, 1), 4.0 / 3.0, 1e-9);
}

}  // namespace
}  // namespace covop::lyapunov
