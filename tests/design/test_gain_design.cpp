// Tests for design/gain_design.hpp and the NLopt driver. Every designed gain is
// re-verified here by lyapunov/'s exact analysis, computed independently of the design.
#include <gtest/gtest.h>

#include "support/matrices.hpp"
#include "support/random_loops.hpp"
#include "support/tolerances.hpp"

#include <cmath>
#include <limits>
#include <random>

#include "covop/core/errors.hpp"
#include "covop/core/linalg.hpp"
#include "covop/design/dare.hpp"
#include "covop/design/gain_design.hpp"
#include "covop/design/nlopt_driver.hpp"
#include "covop/lyapunov/generalized.hpp"
#include "covop/lyapunov/markov.hpp"
#include "covop/lyapunov/paper.hpp"
#include "covop/lyapunov/region.hpp"
#include "covop/lyapunov/stability.hpp"

using covop::testing::kAgreement;
using covop::testing::kFiniteDifferenceCritical;
using covop::testing::kQuoted12Digits;

namespace covop::design {
namespace {

using covop::testing::kActiveConstraint;
using covop::testing::kCartPoleEigenvalues;
using covop::testing::kConstraintSlack;
using covop::testing::kCostAcrossSolvers;
using covop::testing::kCostBoundSlack;
using covop::testing::kCrossingRoot;
using covop::testing::kDeadbeatGain;
using covop::testing::kEigenvectorAgreement;
using covop::testing::kFiniteDifferenceNorm;
using covop::testing::kMonotoneProgress;
using covop::testing::kOptimalityMargin;
using covop::testing::kOptimizerConvergence;
using covop::testing::kRecomputed;
using covop::testing::kSmallSolveClosedForm;
using covop::testing::make;
using covop::testing::scalar;
using covop::testing::kPendulumCriticalTolerance;

constexpr double kEps = std::numeric_limits<double>::epsilon();

const Matrix kPendulumA = make(2, 2, {1.2, 1.0, 0.0, 1.1});
const Matrix kPendulumB = make(2, 1, {0.0, 1.0});
Matrix I(int n) { return Matrix::Identity(n, n); }

DesignProblem pendulum(double p) {
  DesignProblem problem;
  problem.A = kPendulumA;
  problem.B = kPendulumB;
  problem.W = I(2);
  problem.Q = I(2);
  problem.R = I(1);
  problem.loss = LossSpec::bernoulli(p);
  problem.spec_gain = dlqr(kPendulumA, kPendulumB, I(2), I(1)).L;  // the spec's LQR gain
  return problem;
}

/// A plant whose min-norm gain is spectral-norm feasible: ||(I - BB^+)A||_2 = 0.4938.
DesignProblem feasible_plant(double p) {
  DesignProblem problem = pendulum(p);
  problem.A = make(2, 2, {1.2, 0.5, 0.3, 0.6});
  problem.B = make(2, 1, {1.0, 0.2});
  problem.spec_gain = dlqr(problem.A, problem.B, I(2), I(1)).L;
  return problem;
}

/// The exact analysis of lyapunov/, independent of design/: p* by the pencil, the cost by
/// the Kronecker generalized Lyapunov solve.
void expect_reverified(const DesignProblem& problem, const DesignResult& result) {
  ASSERT_TRUE(result.found);
  const Matrix G = problem.A - problem.B * result.L;
  const double p_star = lyapunov::critical_loss_probability(problem.A, G).critical_p;
  ASSERT_TRUE(result.critical_p_exact);
  EXPECT_NEAR(*result.critical_p_exact, p_star, kAgreement);
  EXPECT_NEAR(result.closed_loop_spectral_norm, spectral_norm(G), kAgreement);
  EXPECT_NEAR(result.closed_loop_spectral_radius, spectral_radius(G), kAgreement);
  const double p = problem.loss.p;
  lyapunov::GeneralizedOptions options;
  options.method = lyapunov::GeneralizedMethod::kKronecker;
  const auto P = lyapunov::solve_generalized_lyapunov(lyapunov::BernoulliOperator(problem.A, G, p), problem.W, options);
  if (P.summary.converged()) {
    ASSERT_TRUE(result.lq_cost);
    const double cost = ((problem.Q + (1 - p) * result.L.transpose() * problem.R * result.L) * P.P).trace();
    EXPECT_NEAR(*result.lq_cost, cost, kAgreement * cost);
  } else {
    EXPECT_FALSE(result.lq_cost);
  }
}

TEST(MinNormGain, PendulumClosedForm) {
  // L = B^+ A = [0, 1.1]; (I - BB^+)A = [[1.2, 1], [0, 0]], norm sqrt(1.44 + 1).
  const MinNormGain g = min_norm_gain(kPendulumA, kPendulumB);
  EXPECT_NEAR(g.L(0, 0), 0.0, 10 * kEps);
  EXPECT_NEAR(g.L(0, 1), 1.1, 10 * kEps);
  EXPECT_NEAR(g.spectral_norm, std::sqrt(2.44), 10 * kEps);
  EXPECT_NEAR(g.spectral_norm, 1.562049935181, kQuoted12Digits);
  EXPECT_FALSE(g.feasible);
}

TEST(MinNormGain, NoRandomGainDoesBetter) {
  // Property: ||A - B L||_2 >= ||(I - BB^+)A||_2 for every L (the range of B cannot
  // cancel the component of A outside it).
  std::mt19937_64 rng(5);
  std::normal_distribution<double> normal;
  for (int trial = 0; trial < 20; ++trial) {
    const int n = 2 + trial % 4, m = 1 + trial % 2;
    Matrix A(n, n), B(n, m);
    for (auto* M : {&A, &B})
      for (Eigen::Index i = 0; i < M->size(); ++i) M->data()[i] = normal(rng);
    const MinNormGain g = min_norm_gain(A, B);
    EXPECT_NEAR(spectral_norm(A - B * g.L), g.spectral_norm, 1e3 * kEps * spectral_norm(A));
    for (int k = 0; k < 50; ++k) {
      Matrix L = g.L;
      for (Eigen::Index i = 0; i < L.size(); ++i) L.data()[i] += 0.3 * normal(rng);
      EXPECT_GE(spectral_norm(A - B * L), g.spectral_norm * (1 - 1e3 * kEps));
    }
  }
}

TEST(MinNormGain, ObjectiveSaysNoFeasibleGainPlainly) {
  DesignOptions options;
  options.objective = DesignObjective::kMinNorm;
  const DesignResult r = design_gain(pendulum(0.1), options);
  EXPECT_FALSE(r.limits.min_norm.feasible);
  EXPECT_NE(r.summary.message.find("no gain has ||A - BL||_2 < 1"), std::string::npos) << r.summary.message;
  expect_reverified(pendulum(0.1), r);
}

TEST(CriticalPGradient, MatchesFiniteDifferences) {
  const Matrix L0 = dlqr(kPendulumA, kPendulumB, I(2), I(1)).L;
  const auto cg = critical_p_with_gradient(kPendulumA, kPendulumB, L0);
  ASSERT_EQ(cg.gradient.size(), 2);
  EXPECT_NEAR(cg.critical_p, 0.413218139362, kQuoted12Digits);  // the public reference: the LQR gain's p*
  const ScalarFunction p_star = [](const Vector& x, Vector*) {
    return lyapunov::critical_loss_probability(kPendulumA, kPendulumA - kPendulumB * Matrix(x.transpose())).critical_p;
  };
  const Vector numeric = finite_difference_gradient(p_star, L0.transpose());
  const Vector analytic = cg.gradient.transpose();
  EXPECT_LT((analytic - numeric).norm(), kFiniteDifferenceCritical * analytic.norm())
      << analytic.transpose() << " vs " << numeric.transpose();
}

TEST(CriticalPGradient, MatrixFreeAboveSmallNMatchesFiniteDifferences) {
  // n = 14 is above the dense limit (12): the Perron pair comes from Arnoldi on the
  // operator and its adjoint in the Schur basis. Checked against finite differences of
  // p* itself and the pair against the dense eigensolve forced at n = 14.
  // A from the benchmarks' generator, two random inputs, the LQR gain for them.
  const covop::testing::RandomLoop loop = covop::testing::random_loop(14, 1, 5);
  std::mt19937_64 rng(7);
  const Matrix Bn = covop::testing::random_matrix(14, 2, rng);
  const Matrix L0 = dlqr(loop.A, Bn, I(14), I(2)).L;
  const auto cg = critical_p_with_gradient(loop.A, Bn, L0);
  ASSERT_GT(cg.critical_p, 0.0);
  ASSERT_LT(cg.critical_p, 1.0);
  ASSERT_EQ(cg.gradient.rows(), 2);
  ASSERT_EQ(cg.gradient.cols(), 14);
  const ScalarFunction p_star = [&](const Vector& x, Vector*) {
    return lyapunov::critical_loss_probability(loop.A, loop.A - Bn * Eigen::Map<const Matrix>(x.data(), 2, 14))
        .critical_p;
  };
  const Vector numeric = finite_difference_gradient(p_star, Eigen::Map<const Vector>(L0.data(), 28));
  const Vector analytic = Eigen::Map<const Vector>(cg.gradient.data(), 28);
  EXPECT_LT((analytic - numeric).norm(), kFiniteDifferenceCritical * analytic.norm())
      << analytic.transpose() << " vs " << numeric.transpose();

  const lyapunov::BernoulliOperator op(loop.A, loop.A - Bn * L0, cg.critical_p);
  const lyapunov::PerronPair krylov = lyapunov::bernoulli_perron_pair(op);
  lyapunov::SpectralRadiusOptions dense;
  dense.dense_max_n = 14;
  const lyapunov::PerronPair reference = lyapunov::bernoulli_perron_pair(op, dense);
  ASSERT_TRUE(krylov.converged);
  ASSERT_TRUE(reference.converged);
  EXPECT_NEAR(krylov.rho, 1.0, kCrossingRoot);  // T at p* has rho = 1 (p* is polished to 1e-10 or better)
  EXPECT_NEAR(krylov.rho, reference.rho, kAgreement);
  // Unit-norm, positive-trace eigenvectors of a simple root: unique, so they agree to the
  // eigenvector's conditioning (1e-6 leaves room for gap ~1e-3 at tolerance 1e-12).
  EXPECT_LT((krylov.right - reference.right).norm(), kEigenvectorAgreement);
  EXPECT_LT((krylov.left - reference.left).norm(), kEigenvectorAgreement);
}

TEST(SpectralNormGradient, MatchesFiniteDifferences) {
  const Matrix A = make(3, 3, {1.1, 0.3, 0.0, 0.0, 0.8, 0.4, 0.2, 0.0, 1.05});
  const Matrix B = make(3, 2, {1.0, 0.0, 0.0, 0.0, 0.0, 1.0});
  const Matrix L0 = make(2, 3, {0.5, 0.1, 0.0, 0.1, 0.0, 0.6});
  Matrix gradient;
  spectral_norm_with_gradient(A, B, L0, &gradient);
  const ScalarFunction norm = [&](const Vector& x, Vector*) {
    return spectral_norm_with_gradient(A, B, Eigen::Map<const Matrix>(x.data(), 2, 3), nullptr);
  };
  const Vector numeric = finite_difference_gradient(norm, Eigen::Map<const Vector>(L0.data(), 6));
  const Vector analytic = Eigen::Map<const Vector>(gradient.data(), 6);
  EXPECT_LT((analytic - numeric).norm(), kFiniteDifferenceNorm * analytic.norm());
}

TEST(MaxLossTolerance, PendulumReachesEliaLimit) {
  // P* within 1e-6 of 1/(1.2 * 1.1)^2 = 0.573921028466, at a finite gain, against
  // the LQR gain's 0.413218139362. The gain that gets there is nearly marginal (rho(A - BL)
  // ~ 0.99), so the usable-gain constraints are relaxed here (margin 0, no cost bound to
  // speak of); the defaults are tested below.
  DesignOptions options;
  options.objective = DesignObjective::kMaxLossTolerance;
  options.margin = 0;
  options.cost_factor = 1e300;
  const DesignProblem problem = pendulum(0.1);
  const DesignResult r = design_gain(problem, options);
  ASSERT_TRUE(r.found) << r.summary.message;
  ASSERT_TRUE(r.limits.critical_p_single_input);
  EXPECT_NEAR(*r.limits.critical_p_single_input, 0.573921028466, kQuoted12Digits);
  EXPECT_NEAR(*r.critical_p_exact, 0.573921028466, kPendulumCriticalTolerance);
  EXPECT_LE(*r.critical_p_exact, *r.limits.critical_p_single_input + kAgreement);  // it is a supremum
  EXPECT_TRUE(r.L.allFinite());
  EXPECT_LT(r.L.norm(), 10.0);
  EXPECT_NEAR(r.limits.critical_p_upper_bound, 1 / 1.44, 10 * kEps);
  bool lqr_start = false;
  for (const auto& s : r.summary.starts)
    if (s.name == "spec gain") {
      lqr_start = true;
      EXPECT_NEAR(s.initial_value, 0.413218139362, kQuoted12Digits);
    }
  EXPECT_TRUE(lqr_start);
  EXPECT_GE(r.summary.starts.size(), 3u);
  EXPECT_FALSE(r.summary.winner.empty());
  expect_reverified(problem, r);
}

TEST(MaxLossTolerance, PendulumDefaultsKeepTheMargin) {
  // With the default constraints the gain recovers at most twice as slowly as the optimal
  // intermittent LQ gain and costs at most 10 times as much: p* lies between the LQ gain's
  // and Elia's supremum, and the constraint that binds is reported.
  DesignOptions options;
  options.objective = DesignObjective::kMaxLossTolerance;
  const DesignProblem problem = pendulum(0.1);
  const DesignResult r = design_gain(problem, options);
  ASSERT_TRUE(r.found) << r.summary.message;
  ASSERT_TRUE(r.constraints);
  EXPECT_LE(r.closed_loop_spectral_radius, 1 - r.constraints->margin + kConstraintSlack);
  ASSERT_TRUE(r.lq_cost);
  EXPECT_LE(*r.lq_cost, 10 * r.constraints->reference_cost * (1 + kCostBoundSlack));
  const IntermittentLqResult lq = intermittent_lqr(problem.A, problem.B, problem.Q, problem.R, problem.W, problem.loss);
  const double p_lq = lyapunov::critical_loss_probability(problem.A, Matrix(problem.A - problem.B * lq.L)).critical_p;
  EXPECT_GE(*r.critical_p_exact, p_lq);
  EXPECT_LT(*r.critical_p_exact, 0.573921028466);
  EXPECT_TRUE(r.constraints->margin_active || r.constraints->cost_active) << "the optimum sits on a constraint";
  expect_reverified(problem, r);
}

TEST(MaxLossTolerance, ScalarDeadbeatIsBest) {
  // Paper scalar plant alpha = 3.3, b = 1: p*(l) = (1 - c^2)/(alpha^2 - c^2), c = alpha - l,
  // is largest at c = 0 (deadbeat): 1/alpha^2 = 0.0918273645546; l = 2.9 gives 0.0782851817335.
  DesignProblem problem;
  problem.A = scalar(3.3);
  problem.B = scalar(1);
  problem.W = problem.Q = problem.R = scalar(1);
  problem.loss = LossSpec::bernoulli(0.05);
  problem.spec_gain = scalar(2.9);
  DesignOptions options;
  options.objective = DesignObjective::kMaxLossTolerance;
  const DesignResult r = design_gain(problem, options);
  ASSERT_TRUE(r.found);
  EXPECT_NEAR(*r.critical_p_exact, 0.0918273645546, kQuoted12Digits);
  EXPECT_NEAR(r.L(0, 0), 3.3, kDeadbeatGain);
  EXPECT_NEAR(lyapunov::scalar_exact::critical_p(3.3, 0.4), 0.0782851817335, kQuoted12Digits);
  bool spec_start = false;
  for (const auto& s : r.summary.starts)
    if (s.name == "spec gain") {
      spec_start = true;
      EXPECT_NEAR(s.initial_value, 0.0782851817335, kQuoted12Digits);
    }
  EXPECT_TRUE(spec_start);
  expect_reverified(problem, r);
}

TEST(MaxLossTolerance, MarkovAreaBeatsTheLqrGain) {
  // examples/two-input-3x3-markov.json. The designed gain's exact region is at least as
  // large as the LQR gain's, measured independently on lyapunov's grid (fractions of a
  // 60 x 60 grid; grid error ~ 2/60 of the boundary length).
  const Matrix A = make(3, 3, {1.1, 0.3, 0.0, 0.0, 0.8, 0.4, 0.2, 0.0, 1.05});
  const Matrix B = make(3, 2, {1.0, 0.0, 0.0, 0.0, 0.0, 1.0});
  DesignProblem problem;
  problem.A = A;
  problem.B = B;
  problem.W = problem.Q = I(3);
  problem.R = I(2);
  problem.loss = LossSpec::markov(0.1, 0.6);
  problem.spec_gain = dlqr(A, B, I(3), I(2)).L;
  DesignOptions options;
  options.objective = DesignObjective::kMaxLossTolerance;
  options.riccati_bracket = false;
  options.max_evaluations = 60;  // per start and stage: the area costs ~100 boundary solves
  const DesignResult r = design_gain(problem, options);
  ASSERT_TRUE(r.found);
  ASSERT_TRUE(r.markov_region_area);
  const double lqr_area = markov_region_area(A, A - B * *problem.spec_gain);
  EXPECT_GE(*r.markov_region_area, lqr_area);
  lyapunov::MarkovRegionOptions grid;
  grid.grid = 60;
  const auto exact = lyapunov::markov_region(A, A - B * r.L, grid);
  const double grid_area = exact.areas.exact_stable;  // rho < 1 on the grid, whatever the paper says
  EXPECT_NEAR(*r.markov_region_area, grid_area, 2.0 / 60);
  EXPECT_FALSE(r.limits.critical_p_single_input);
}

TEST(MarkovCriticalP, MatchesScalarClosedForm) {
  // Scalar exact test (lyapunov/markov.hpp): stable iff (1-p)c^2 < 1, (1-q)a^2 < 1 and
  // (1 - (1-p)c^2)(1 - (1-q)a^2) > p q c^2 a^2. Solve for the boundary in p at fixed q.
  const double a = 3.3, c = 0.4;
  for (const double q : {0.92, 0.95, 0.99}) {
    const double p_bar = markov_critical_p(scalar(a), scalar(c), q);
    const double beta = 1 - (1 - q) * a * a;  // > 0 for these q
    // (1 - c^2 + p c^2) beta = p q c^2 a^2  =>  p = (1 - c^2) beta / (q c^2 a^2 - c^2 beta).
    const double expected = std::min(1.0, (1 - c * c) * beta / (q * c * c * a * a - c * c * beta));
    EXPECT_NEAR(p_bar, expected, kAgreement) << "q = " << q;
    EXPECT_TRUE(lyapunov::markov_scalar_mean_square_stable(a, c, 0.999 * p_bar, q));
    if (p_bar < 1) {
      EXPECT_FALSE(lyapunov::markov_scalar_mean_square_stable(a, c, 1.001 * p_bar, q));
    }
  }
}

TEST(NormConstrainedLqr, ActiveConstraintAndNoCheaperFeasibleGain) {
  // ||A - BL||_2 <= 0.51 (delta = 0.49) cuts off the unconstrained optimum, whose norm
  // is 0.5100050 (measured), while the min-norm gain (0.4938) stays inside.
  const DesignProblem problem = feasible_plant(0.1);
  DesignOptions options;
  options.objective = DesignObjective::kNormConstrainedLqr;
  options.delta = 0.49;
  const DesignResult r = design_gain(problem, options);
  ASSERT_TRUE(r.found) << r.summary.message;
  EXPECT_LE(r.closed_loop_spectral_norm, 0.51 + kConstraintSlack);
  const auto unconstrained = intermittent_lqr(problem.A, problem.B, problem.Q, problem.R, problem.W, problem.loss);
  EXPECT_GE(*r.lq_cost, *unconstrained.cost);
  // Random feasible gains around the result never cost less (to round-off).
  std::mt19937_64 rng(11);
  std::normal_distribution<double> normal;
  int feasible = 0;
  for (int k = 0; k < 400; ++k) {
    Matrix L = r.L;
    for (Eigen::Index i = 0; i < L.size(); ++i) L.data()[i] += 0.05 * normal(rng);
    if (spectral_norm(problem.A - problem.B * L) > 0.51) continue;
    ++feasible;
    const auto ev = evaluate_lq(problem.A, problem.B, problem.Q, problem.R, problem.W, problem.loss, L);
    if (ev.cost) {
      EXPECT_GE(*ev.cost, *r.lq_cost * (1 - kOptimalityMargin));
    }
  }
  EXPECT_GT(feasible, 20);
  expect_reverified(problem, r);
}

TEST(NormConstrainedLqr, PendulumIsInfeasible) {
  DesignOptions options;
  options.objective = DesignObjective::kNormConstrainedLqr;
  const DesignResult r = design_gain(pendulum(0.1), options);
  EXPECT_FALSE(r.found);
  EXPECT_EQ(r.summary.termination, Termination::kNoSolution);
  EXPECT_NE(r.summary.message.find("infeasible"), std::string::npos);
}

TEST(MinCostAtLoss, MeetsTheRequirementAtTheLowestCost) {
  const DesignProblem problem = pendulum(0.1);
  DesignOptions options;
  options.objective = DesignObjective::kMinCostAtLoss;
  options.p_required = 0.5;
  const DesignResult r = design_gain(problem, options);
  ASSERT_TRUE(r.found) << r.summary.message;
  EXPECT_GE(*r.critical_p_exact, 0.5 - kConstraintSlack);
  const auto unconstrained = intermittent_lqr(problem.A, problem.B, problem.Q, problem.R, problem.W, problem.loss);
  EXPECT_GT(*r.lq_cost, *unconstrained.cost);  // the unconstrained optimum has p* = 0.428 < 0.5
  // The constraint is active at the optimum, and random gains with p* >= 0.5 cost more.
  EXPECT_NEAR(*r.critical_p_exact, 0.5, kActiveConstraint);
  std::mt19937_64 rng(3);
  std::normal_distribution<double> normal;
  int feasible = 0;
  for (int k = 0; k < 300; ++k) {
    Matrix L = r.L;
    for (Eigen::Index i = 0; i < L.size(); ++i) L.data()[i] += 0.05 * normal(rng);
    const Matrix G = problem.A - problem.B * L;
    if (lyapunov::critical_loss_probability(problem.A, G).critical_p < 0.5) continue;
    ++feasible;
    const auto ev = evaluate_lq(problem.A, problem.B, problem.Q, problem.R, problem.W, problem.loss, L);
    ASSERT_TRUE(ev.cost);
    EXPECT_GE(*ev.cost, *r.lq_cost * (1 - kOptimalityMargin));
  }
  EXPECT_GT(feasible, 10);
  expect_reverified(problem, r);
}

TEST(MinCostAtLoss, UnconstrainedOptimumWhenItAlreadyTolerates) {
  const DesignProblem problem = pendulum(0.1);
  DesignOptions options;
  options.objective = DesignObjective::kMinCostAtLoss;
  options.p_required = 0.3;  // the intermittent LQ gain has p* = 0.428
  const DesignResult r = design_gain(problem, options);
  ASSERT_TRUE(r.found);
  EXPECT_EQ(r.summary.winner, "intermittent-lqr");
  const auto unconstrained = intermittent_lqr(problem.A, problem.B, problem.Q, problem.R, problem.W, problem.loss);
  EXPECT_LT((r.L - unconstrained.L).norm(), kAgreement);
}

TEST(MinCostAtLoss, AboveTheLimitIsInfeasible) {
  DesignOptions options;
  options.objective = DesignObjective::kMinCostAtLoss;
  options.p_required = 0.6;  // > 1/(1.2 * 1.1)^2 = 0.5739
  const DesignResult r = design_gain(pendulum(0.1), options);
  EXPECT_FALSE(r.found);
  EXPECT_EQ(r.summary.termination, Termination::kNoSolution);
  EXPECT_NE(r.summary.message.find("infeasible"), std::string::npos);
}

TEST(LqrObjective, IsTheIntermittentOptimum) {
  const DesignProblem problem = pendulum(0.2);
  DesignOptions options;
  const DesignResult r = design_gain(problem, options);
  const auto lq = modified_riccati(problem.A, problem.B, problem.Q, problem.R, problem.W, 0.2);
  ASSERT_TRUE(r.found);
  EXPECT_LT((r.L - lq.L).norm(), kAgreement);
  expect_reverified(problem, r);
}

TEST(DesignOptions, BadValuesNameTheFlag) {
  const auto expect_field = [](DesignOptions o, const std::string& field) {
    try {
      o.validate();
      ADD_FAILURE() << "no throw for " << field;
    } catch (const InputError& e) {
      EXPECT_EQ(e.field(), field);
    }
  };
  DesignOptions o;
  o.delta = 1;
  expect_field(o, "DesignOptions.delta");
  o = {};
  o.objective = DesignObjective::kMinCostAtLoss;
  expect_field(o, "DesignOptions.p_required");
  o.p_required = 1.5;
  expect_field(o, "DesignOptions.p_required");
  EXPECT_THROW(design_objective_from_string("fastest", "--objective"), InputError);
  EXPECT_EQ(design_objective_from_string("max-loss-tolerance", "--objective"), DesignObjective::kMaxLossTolerance);
}

TEST(NloptDriver, ReportsInfeasibleStopsAndMapsResults) {
  // min x^2 + y^2 s.t. 1 - x - y <= 0: optimum (0.5, 0.5), value 0.5 (Lagrange).
  OptimizationProblem problem;
  problem.dimension = 2;
  problem.objective = [](const Vector& x, Vector* g) {
    if (g) *g = 2 * x;
    return x.squaredNorm();
  };
  problem.inequality_constraints.push_back([](const Vector& x, Vector* g) {
    if (g) *g = -Vector::Ones(2);
    return 1 - x.sum();
  });
  problem.constraint_names = {"x + y >= 1"};
  const OptimizationResult r = minimize(problem, Vector::Zero(2));
  EXPECT_TRUE(r.feasible);
  EXPECT_TRUE(r.summary.converged()) << r.summary.message;
  EXPECT_NEAR(r.value, 0.5, kOptimizerConvergence);
  // One evaluation is not enough: MAXEVAL, and the start (0, 0) violates the constraint.
  OptimizationOptions tight;
  tight.max_evaluations = 1;
  const OptimizationResult stopped = minimize(problem, Vector::Zero(2), tight);
  EXPECT_FALSE(stopped.feasible);
  EXPECT_EQ(stopped.summary.termination, Termination::kNoSolution);
  EXPECT_NE(stopped.summary.message.find("x + y >= 1"), std::string::npos) << stopped.summary.message;
  // A callback that throws is a status, not a crash.
  OptimizationProblem throwing = problem;
  throwing.objective = [](const Vector&, Vector*) -> double { throw std::runtime_error("boom"); };
  OptimizationResult failed;
  EXPECT_NO_THROW(failed = minimize(throwing, Vector::Ones(2)));
  EXPECT_FALSE(failed.summary.converged());
  EXPECT_NE(failed.nlopt_result.find("FORCED_STOP"), std::string::npos) << failed.nlopt_result;
  OptimizationOptions unknown;
  unknown.algorithm = "LD_NOPE";
  EXPECT_THROW(minimize(problem, Vector::Zero(2), unknown), std::invalid_argument);
}

// ---- usable gains (the 100 Hz cart-pole) ------------------------------------------------------

/// The cart-pole (M = 1 kg, m = 0.1 kg, l = 0.5 m, g = 9.81) linearised upright, state
/// [x, x', theta, theta'], input the force: x'' = (u - m g theta)/M, theta'' =
/// ((M + m) g theta - u)/(M l). Discretised by zero-order hold at dt = 0.01 s: the
/// matrix exponential of [[Ac, Bc], [0, 0]] dt, by its Taylor series (the norm of the
/// argument is < 0.25, so 30 terms reach round-off), as tools/cartpole_zoh.py does.
DesignProblem cartpole_100hz(double p) {
  const Matrix E = covop::testing::cartpole_100hz_zoh();
  DesignProblem problem;
  problem.A = E.topLeftCorner(4, 4);
  problem.B = E.topRightCorner(4, 1);
  problem.W = I(4);
  problem.Q = Vector((Vector(4) << 1, 0.1, 10, 0.1).finished()).asDiagonal();
  problem.R = I(1);
  problem.loss = LossSpec::bernoulli(p);
  problem.spec_gain = dlqr(problem.A, problem.B, problem.Q, problem.R).L;
  return problem;
}

TEST(MaxLossTolerance, CartPoleGainKeepsItsMarginAndCost) {
  // Unconstrained, the supremum 1/1.0476^2 is approached by rho(A - BL) -> 1 with LQ cost
  // -> infinity (the unconstrained optimum's gain: 1 - 2e-9, 9e20). With the defaults (margin
  // 1 - sqrt(rho_ref), cost factor 10) the gain is usable, recomputed here independently.
  const DesignProblem problem = cartpole_100hz(0.1);
  // Premise: the eigenvalues of A are 1, 1, exp(+-sqrt(21.582) 0.01) (closed form).
  const double unstable = std::exp(std::sqrt(1.1 * 9.81 / 0.5) * 0.01);
  EXPECT_NEAR(spectral_radius(problem.A), unstable, kCartPoleEigenvalues);
  DesignOptions options;
  options.objective = DesignObjective::kMaxLossTolerance;
  options.max_evaluations = 1000;  // per start and stage: enough to beat the reference, fast
  const DesignResult r = design_gain(problem, options);
  ASSERT_TRUE(r.found) << r.summary.message;
  ASSERT_TRUE(r.constraints);
  const IntermittentLqResult ref = intermittent_lqr(problem.A, problem.B, problem.Q, problem.R, problem.W, problem.loss);
  ASSERT_TRUE(ref.summary.converged() && ref.cost);
  const double rho_ref = spectral_radius(Matrix(problem.A - problem.B * ref.L));
  EXPECT_NEAR(r.constraints->margin, 1 - std::sqrt(rho_ref), kRecomputed);
  EXPECT_NEAR(r.constraints->reference_cost, *ref.cost, kCostAcrossSolvers * *ref.cost);
  const double rho = spectral_radius(Matrix(problem.A - problem.B * r.L));
  EXPECT_LE(rho, 1 - r.constraints->margin + kConstraintSlack);
  const LqEvaluation ev = evaluate_lq(problem.A, problem.B, problem.Q, problem.R, problem.W, problem.loss, r.L);
  ASSERT_TRUE(ev.cost);
  EXPECT_LE(*ev.cost, 10 * *ref.cost * (1 + kCostBoundSlack));
  // Better than the reference, below the supremum (exact compare), reported as a fraction.
  const double p_ref = lyapunov::critical_loss_probability(problem.A, Matrix(problem.A - problem.B * ref.L)).critical_p;
  EXPECT_GE(*r.critical_p_exact, p_ref);
  ASSERT_TRUE(r.supremum && r.supremum_fraction);
  EXPECT_NEAR(*r.supremum, 1 / (unstable * unstable), kCartPoleEigenvalues);
  EXPECT_LE(*r.critical_p_exact, *r.supremum);
  EXPECT_DOUBLE_EQ(*r.supremum_fraction, *r.critical_p_exact / *r.supremum);
  // The steady state at the spec's losses is well conditioned enough to be converged.
  const auto steady = lyapunov::solve_generalized_lyapunov(
      lyapunov::BernoulliOperator(problem.A, problem.A - problem.B * r.L, 0.1), problem.W);
  EXPECT_TRUE(steady.summary.converged()) << steady.summary.brief();
  expect_reverified(problem, r);
}

TEST(MaxLossTolerance, NoPStarAboveItsPrintedLimitEvenUnconstrained) {
  // margin 0 and a huge cost factor bring back the nearly marginal optimum; whatever the
  // root's round-off, p* is never above the limits reported beside it (clamped, with a note).
  const DesignProblem problem = cartpole_100hz(0.1);
  DesignOptions options;
  options.objective = DesignObjective::kMaxLossTolerance;
  options.margin = 0;
  options.cost_factor = 1e300;
  options.max_evaluations = 500;
  const DesignResult r = design_gain(problem, options);
  ASSERT_TRUE(r.found);
  ASSERT_TRUE(r.limits.critical_p_single_input);
  EXPECT_LE(*r.critical_p_exact, *r.limits.critical_p_single_input);
  EXPECT_LE(*r.critical_p_exact, r.limits.critical_p_upper_bound);
  if (r.clamp_note) {
    EXPECT_EQ(*r.critical_p_exact, *r.limits.critical_p_single_input);
  }
}

TEST(DesignSummary, AnEvaluationLimitIsNotConvergence) {
  // examples/two-input-3x3-markov.json with 5 evaluations per stage: the winner cannot have
  // converged, and the summary says it stopped on the evaluation limit.
  const Matrix A = make(3, 3, {1.1, 0.3, 0.0, 0.0, 0.8, 0.4, 0.2, 0.0, 1.05});
  const Matrix B = make(3, 2, {1.0, 0.0, 0.0, 0.0, 0.0, 1.0});
  DesignProblem problem;
  problem.A = A;
  problem.B = B;
  problem.W = problem.Q = I(3);
  problem.R = I(2);
  problem.loss = LossSpec::markov(0.1, 0.6);
  DesignOptions options;
  options.objective = DesignObjective::kMaxLossTolerance;
  options.riccati_bracket = false;
  options.max_evaluations = 5;
  double last = -1;
  int calls = 0;
  options.progress = [&](double f) {
    EXPECT_GE(f, last - kMonotoneProgress) << "progress never goes back";
    EXPECT_LE(f, 1.0);
    last = f;
    ++calls;
  };
  const DesignResult r = design_gain(problem, options);
  ASSERT_TRUE(r.found) << r.summary.message;
  EXPECT_EQ(r.summary.termination, Termination::kMaxIterations) << r.summary.message;
  EXPECT_NE(r.summary.message.find("evaluation limit"), std::string::npos) << r.summary.message;
  EXPECT_GT(calls, 1);
  EXPECT_EQ(last, 1.0);
}

TEST(DesignOptions, MarginAndCostFactorAreValidated) {
  DesignOptions options;
  options.margin = 1;
  EXPECT_THROW(options.validate(), InputError);
  options.margin = -1e-3;
  EXPECT_THROW(options.validate(), InputError);
  options.margin = 0.01;
  options.cost_factor = 0.99;
  try {
    options.validate();
    ADD_FAILURE() << "cost factor below 1 accepted";
  } catch (const InputError& e) {
    EXPECT_EQ(e.field(), "DesignOptions.cost_factor");
  }
}

TEST(SpectralRadiusGradient, MatchesFiniteDifferences) {
  // d rho(A - BL)/dL from the top eigenpair vs central differences, on the pendulum with a
  // gain whose closed-loop eigenvalues are real and distinct (a simple top eigenvalue).
  const Matrix L0 = make(1, 2, {0.3, 1.0});
  Matrix gradient;
  const double rho = spectral_radius_with_gradient(kPendulumA, kPendulumB, L0, &gradient);
  EXPECT_NEAR(rho, spectral_radius(Matrix(kPendulumA - kPendulumB * L0)), kSmallSolveClosedForm);
  const ScalarFunction f = [](const Vector& x, Vector*) {
    return spectral_radius(Matrix(kPendulumA - kPendulumB * Eigen::Map<const Matrix>(x.data(), 1, 2)));
  };
  const Vector numeric = finite_difference_gradient(f, Eigen::Map<const Vector>(L0.data(), 2));
  const Vector analytic = Eigen::Map<const Vector>(gradient.data(), 2);
  EXPECT_LT((analytic - numeric).norm(), kFiniteDifferenceCritical * analytic.norm());
}

}  // namespace
}  // namespace covop::design
