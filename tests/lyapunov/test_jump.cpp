// The networked loop as a Markov jump system (core/network.hpp, lyapunov/jump.hpp):
// identities with the paper's loop, the pendulum's public values on the actuator link with
// hold, and the svec operator against the full-vec Kronecker form of Costa, Fragoso &
// Marques (2005, Thm 3.9).
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <unsupported/Eigen/KroneckerProduct>

#include "covop/core/errors.hpp"
#include "covop/core/linalg.hpp"
#include "covop/core/network.hpp"
#include "covop/core/statistics.hpp"
#include "covop/core/switch_estimators.hpp"
#include "covop/design/dare.hpp"
#include "covop/lyapunov/generalized.hpp"
#include "covop/lyapunov/jump.hpp"
#include "covop/lyapunov/markov.hpp"
#include "covop/lyapunov/stability.hpp"
#include "support/random_systems.hpp"
#include "support/tolerances.hpp"

namespace covop::lyapunov {
namespace {

using covop::testing::kAdjointSolveResidual;
using covop::testing::kAgreement;
using covop::testing::kCollapsedOperator;
using covop::testing::kConstructedCritical;
using covop::testing::kCriticalClosedForm;
using covop::testing::kCrossingRoot;
using covop::testing::kDistributionSum;
using covop::testing::kEquivalentModels;
using covop::testing::kLowRankRebuild;
using covop::testing::kPencilRoots;
using covop::testing::kPerronPsd;
using covop::testing::kPerronResidual;
using covop::testing::kQuoted12DigitsSlack;
using covop::testing::kQuotedLqCostAbsolute;
using covop::testing::kRecomputedControl;
using covop::testing::kScalarClosedForm;
using covop::testing::kWoodburyResidual;

double relative(double a, double b) { return std::abs(a - b) / std::max(std::abs(b), 1e-300); }

struct Pendulum {
  Matrix A = (Matrix(2, 2) << 1.2, 1.0, 0.0, 1.1).finished();
  Matrix B = (Matrix(2, 1) << 0.0, 1.0).finished();
  Matrix W = Matrix::Identity(2, 2);
  design::DareResult lqr = design::dare(A, B, Matrix::Identity(2, 2), Matrix::Identity(1, 1));
};

Network links(SwitchProcess sensor, OnLoss sensor_policy, SwitchProcess actuator, OnLoss actuator_policy) {
  Network net;
  net.sensor = {std::move(sensor), sensor_policy};
  net.actuator = {std::move(actuator), actuator_policy};
  return net;
}

double rho(const JumpSystem& system) { return spectral_radius(JumpOperator(system)).value; }

/// A seeded single-input loop: A = randn(n, n) scaled to rho(A) = radius, B = randn(n, 1),
/// the LQR gain for Q = I, R = 1.
struct RandomLoop {
  Matrix A, B, L;
};
RandomLoop random_lqr_loop(int n, double radius, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  RandomLoop loop;
  loop.A = testing::random_with_spectral_radius(n, radius, rng);
  loop.B = testing::random_matrix(n, 1, rng);
  loop.L = design::dare(loop.A, loop.B, Matrix::Identity(n, n), Matrix::Identity(1, 1)).L;
  return loop;
}

// Sensor zero + actuator zero, Bernoulli p_s and p_a: the command reaches the plant iff both
// packets arrive, so the loop is the paper's with p = 1 - (1 - p_s)(1 - p_a).
TEST(JumpSystem, TwoZeroLinksAreOneBernoulliLink) {
  const Pendulum pendulum;
  const Matrix& L = pendulum.lqr.L;
  const Matrix G = pendulum.A - pendulum.B * L;
  const double ps = 0.1, pa = 0.15, p = 1 - (1 - ps) * (1 - pa);
  const JumpSystem system = build_jump_system(
      pendulum.A, pendulum.B, L, pendulum.W,
      links(SwitchProcess::bernoulli(ps), OnLoss::kZero, SwitchProcess::bernoulli(pa), OnLoss::kZero));
  EXPECT_EQ(system.modes(), 4);
  EXPECT_EQ(system.N(), 2);
  const BernoulliOperator paper(pendulum.A, G, p);
  EXPECT_LE(relative(rho(system), spectral_radius(paper).value), kEquivalentModels);
  const JumpSteadyState steady = jump_steady_state(system);
  ASSERT_TRUE(steady.summary.converged()) << steady.summary.brief();
  const GeneralizedSolution reference = solve_generalized_lyapunov(paper, pendulum.W);
  ASSERT_TRUE(reference.summary.converged());
  EXPECT_LE((steady.state - reference.P).norm() / reference.P.norm(), kEquivalentModels);
  // p* along the actuator's p: 1 - (1 - p*)/(1 - p_s) for the paper's p*.
  const double paper_p = critical_loss_probability(pendulum.A, G).critical_p;
  const JumpCritical along_actuator = jump_critical_parameter([&](double t) {
    return build_jump_system(
        pendulum.A, pendulum.B, L, pendulum.W,
        links(SwitchProcess::bernoulli(ps), OnLoss::kZero, SwitchProcess::bernoulli(t), OnLoss::kZero), true);
  });
  EXPECT_TRUE(along_actuator.certified) << along_actuator.summary.brief();
  EXPECT_LE(relative(along_actuator.critical, 1 - (1 - paper_p) / (1 - ps)), kEquivalentModels);
  // The admissible set maps the same way: the paper loop's is [0, p*) (one interval).
  const std::vector<LossInterval> paper_set = critical_loss_probability(pendulum.A, G).admissible;
  ASSERT_EQ(paper_set.size(), 1u);
  ASSERT_EQ(along_actuator.admissible.size(), 1u);
  EXPECT_EQ(along_actuator.admissible[0].lower, 0.0);
  EXPECT_TRUE(along_actuator.admissible[0].lower_closed);
  EXPECT_LE(relative(along_actuator.admissible[0].upper, 1 - (1 - paper_set[0].upper) / (1 - ps)), kEquivalentModels);
  EXPECT_FALSE(along_actuator.admissible[0].upper_closed);
}

// Gilbert-Elliott with loss_good = 0, loss_bad = 1 and a two-state chain are the paper's
// two-state Markov losses (ON = good, OFF = bad).
TEST(JumpSystem, GilbertElliottAndTwoStateChainAreMarkov) {
  const int n = 4;
  const RandomLoop loop = random_lqr_loop(n, 1.15, 9);
  const Matrix& A = loop.A;
  const Matrix G = A - loop.B * loop.L;
  const double p = 0.2, q = 0.6;
  const SwitchProcess ge = SwitchProcess::gilbert_elliott(p, q, 0.0, 1.0);
  SwitchProcess chain;
  chain.transition = (Matrix(2, 2) << 1 - p, p, q, 1 - q).finished();
  chain.loss = (Vector(2) << 0.0, 1.0).finished();
  chain.initial = (Vector(2) << q / (p + q), p / (p + q)).finished();
  const double markov = spectral_radius(MarkovOperator(A, G, p, q)).value;
  const MarkovSteadyState markov_steady = markov_steady_state(MarkovOperator(A, G, p, q), Matrix::Identity(n, n));
  ASSERT_TRUE(markov_steady.summary.converged());
  for (const SwitchProcess& process : {ge, chain}) {
    const JumpSystem system = build_jump_system(
        A, loop.B, loop.L, Matrix::Identity(n, n),
        links(process, OnLoss::kZero, SwitchProcess::bernoulli(0), OnLoss::kZero));
    EXPECT_EQ(system.modes(), 2);  // (good, delivered), (bad, lost): the other two have probability 0
    EXPECT_LE(relative(rho(system), markov), kEquivalentModels);
    const JumpSteadyState steady = jump_steady_state(system);
    ASSERT_TRUE(steady.summary.converged());
    EXPECT_LE((steady.state - markov_steady.total).norm() / markov_steady.total.norm(), kEquivalentModels);
  }
}

// The pendulum (pendulum-2x2.json: A = [[1.2, 1], [0, 1.1]], B = [0; 1], LQR gain Q = I,
// R = 1) with Bernoulli losses on the actuator link. Public values from independent dense
// computations on the augmented state [x; u_{k-1}]: holding the last input, p* =
// 0.151276420593 and rho(J) at p = 0.1 = 0.772736302865; with zero input p* is the paper
// loop's 0.413218139362. The LQ cost at p = 0 is trace(S W) with S the DARE solution:
// 10.504579508143.
TEST(JumpSystem, PendulumActuatorHoldPublicValues) {
  const Pendulum pendulum;
  const Matrix& L = pendulum.lqr.L;
  const auto family = [&](OnLoss policy) {
    return [&, policy](double p) {
      return build_jump_system(
          pendulum.A, pendulum.B, L, pendulum.W,
          links(SwitchProcess::bernoulli(0), OnLoss::kZero, SwitchProcess::bernoulli(p), policy), true);
    };
  };
  const JumpCritical hold = jump_critical_parameter(family(OnLoss::kHold));
  EXPECT_TRUE(hold.certified) << hold.summary.brief();
  EXPECT_NEAR(hold.critical, 0.151276420593, kQuoted12DigitsSlack);
  const JumpCritical zero = jump_critical_parameter(family(OnLoss::kZero));
  EXPECT_NEAR(zero.critical, 0.413218139362, kQuoted12DigitsSlack);
  const JumpSystem at_01 = family(OnLoss::kHold)(0.1);
  EXPECT_EQ(at_01.N(), 3);  // [x; u_{k-1}]
  EXPECT_NEAR(rho(at_01), 0.772736302865, kQuoted12DigitsSlack);
  const JumpSystem lossless = build_jump_system(
      pendulum.A, pendulum.B, L, pendulum.W,
      links(SwitchProcess::bernoulli(0), OnLoss::kZero, SwitchProcess::bernoulli(0), OnLoss::kHold));
  const JumpSteadyState steady = jump_steady_state(lossless);
  ASSERT_TRUE(steady.summary.converged()) << steady.summary.brief();
  const std::optional<double> cost =
      jump_lq_cost(lossless, steady, Matrix::Identity(2, 2), Matrix::Identity(1, 1));
  ASSERT_TRUE(cost.has_value());
  EXPECT_NEAR(*cost, 10.504579508143, kQuotedLqCostAbsolute);
  EXPECT_NEAR(*cost, (pendulum.lqr.S * pendulum.W).trace(), kAgreement * *cost);
}

// Sensor hold and actuator hold with Markov / Gilbert-Elliott losses: the svec operator's
// rho equals that of the full-vec form (P^T (x) I) blockdiag(F_i (x) F_i), built here from
// the jump system's matrices by Kronecker products (no svec code).
TEST(JumpSystem, SvecOperatorMatchesTheFullVecForm) {
  std::mt19937_64 rng(21);
  const int n = 3, m = 2;
  const Matrix A = testing::random_with_spectral_radius(n, 1.1, rng);
  const Matrix B = testing::random_matrix(n, m, rng);
  const design::DareResult lqr = design::dare(A, B, Matrix::Identity(n, n), Matrix::Identity(m, m));
  const JumpSystem system = build_jump_system(
      A, B, lqr.L, Matrix::Identity(n, n),
      links(SwitchProcess::gilbert_elliott(0.1, 0.4, 0.05, 0.7), OnLoss::kHold, SwitchProcess::markov(0.05, 0.5),
            OnLoss::kHold));
  EXPECT_EQ(system.N(), n + 2 * m);
  EXPECT_EQ(system.modes(), 4 * 2);  // GE: 2 states x 2 outcomes; Markov: (ON, delivered), (OFF, lost)
  const int N = system.N(), k = system.modes();
  Matrix full = Matrix::Zero(k * N * N, k * N * N);
  for (int i = 0; i < k; ++i)
    for (int j = 0; j < k; ++j)
      full.block(j * N * N, i * N * N, N * N, N * N) =
          system.transition(i, j) * Eigen::kroneckerProduct(system.F[i], system.F[i]).eval();
  const double reference = Eigen::EigenSolver<Matrix>(full, false).eigenvalues().cwiseAbs().maxCoeff();
  EXPECT_LE(relative(rho(system), reference), kAgreement);
  // Rows of the mode chain are distributions; the initial distribution sums to 1.
  for (int i = 0; i < k; ++i) EXPECT_NEAR(system.transition.row(i).sum(), 1.0, kDistributionSum);
  EXPECT_NEAR(system.initial.sum(), 1.0, kDistributionSum);
}

TEST(JumpSystem, RejectsBadProcesses) {
  const Pendulum pendulum;
  SwitchProcess bad = SwitchProcess::markov(0.2, 0.5);
  bad.transition(0, 1) = 0.3;  // row 0 sums to 1.1
  try {
    build_jump_system(pendulum.A, pendulum.B, pendulum.lqr.L, pendulum.W,
                      links(bad, OnLoss::kZero, SwitchProcess::bernoulli(0), OnLoss::kZero));
    FAIL() << "an invalid transition matrix was accepted";
  } catch (const InputError& error) {
    EXPECT_EQ(error.field(), "network.sensor.loss.transition");
  }
  EXPECT_THROW(build_jump_system(pendulum.A, pendulum.B, Matrix::Zero(2, 2), pendulum.W, Network{}),
               std::invalid_argument);
}


// Above kJumpDenseMaxDimension unknowns the steady state is matrix-free (GMRES): a 36-state
// loop over two zero links (4 modes x 666 = 2664 unknowns) against the paper loop's
// Bernoulli solve at p = 1 - (1 - p_s)(1 - p_a), the identity of TwoZeroLinksAreOneBernoulliLink.
TEST(JumpSystem, IidSteadyStateMatchesTheBernoulliSolve) {
  const int n = 36;
  const RandomLoop loop = random_lqr_loop(n, 1.05, 36);
  const double ps = 0.02, pa = 0.03, p = 1 - (1 - ps) * (1 - pa);
  const JumpSystem system = build_jump_system(
      loop.A, loop.B, loop.L, Matrix::Identity(n, n),
      links(SwitchProcess::bernoulli(ps), OnLoss::kZero, SwitchProcess::bernoulli(pa), OnLoss::kZero));
  ASSERT_GT(JumpOperator(system).svec_dimension(), kJumpDenseMaxDimension);
  const JumpSteadyState steady = jump_steady_state(system);
  ASSERT_TRUE(steady.summary.converged()) << steady.summary.brief();
  // Both links Bernoulli: i.i.d. modes, solved on the collapsed operator.
  EXPECT_EQ(steady.summary.method_used, "iid-woodbury");
  EXPECT_LE(steady.summary.relative_residual, kWoodburyResidual);
  const BernoulliOperator paper(loop.A, loop.A - loop.B * loop.L, p);
  ASSERT_LT(spectral_radius(paper).value, 1);
  const GeneralizedSolution reference = solve_generalized_lyapunov(paper, Matrix::Identity(n, n));
  ASSERT_TRUE(reference.summary.converged()) << reference.summary.brief();
  EXPECT_LE((steady.state - reference.P).norm() / reference.P.norm(), kCollapsedOperator);
}

// Markov sensor losses are not i.i.d.: above the dense limit the steady state is restarted
// GMRES on the mode-coupled operator, against the Markov loop's own solver (markov.hpp).
TEST(JumpSystem, MatrixFreeSteadyStateMatchesTheMarkovSolve) {
  const int n = 50;
  const RandomLoop loop = random_lqr_loop(n, 1.05, 50);
  const double p = 0.03, q = 0.6;
  const JumpSystem system = build_jump_system(
      loop.A, loop.B, loop.L, Matrix::Identity(n, n),
      links(SwitchProcess::markov(p, q), OnLoss::kZero, SwitchProcess::bernoulli(0), OnLoss::kZero));
  ASSERT_FALSE(iid_mode_distribution(system).has_value());
  ASSERT_GT(JumpOperator(system).svec_dimension(), kJumpDenseMaxDimension);
  const JumpSteadyState steady = jump_steady_state(system);
  ASSERT_TRUE(steady.summary.converged()) << steady.summary.brief();
  EXPECT_EQ(steady.summary.method_used, "gmres");
  const MarkovSteadyState reference =
      markov_steady_state(MarkovOperator(loop.A, loop.A - loop.B * loop.L, p, q), Matrix::Identity(n, n));
  ASSERT_TRUE(reference.summary.converged()) << reference.summary.brief();
  EXPECT_LE((steady.state - reference.total).norm() / reference.total.norm(), kAgreement);
}

// The collapsed operator of i.i.d. modes: its dense svec form is sum_i pi_i F_i (x) F_i on
// svec (the mean-plus-low-rank storage changes nothing), and rho is the mode-coupled
// operator's (the nonzero spectra agree: Q_j = pi_j X).
TEST(JumpSystem, CollapsedIidOperatorIsTheModeCoupledOne) {
  const int n = 5;
  const RandomLoop loop = random_lqr_loop(n, 1.1, 5);
  const JumpSystem system = build_jump_system(
      loop.A, loop.B, loop.L, Matrix::Identity(n, n),
      links(SwitchProcess::bernoulli(0.2), OnLoss::kHold, SwitchProcess::bernoulli(0.15), OnLoss::kHold));
  const std::optional<Vector> pi = iid_mode_distribution(system);
  ASSERT_TRUE(pi.has_value());
  const IidJumpOperator collapsed(system.F, *pi);
  Matrix reference = Matrix::Zero(svec_size(system.N()), svec_size(system.N()));
  for (int i = 0; i < system.modes(); ++i) reference += (*pi)(i) * congruence_svec(system.F[i]);
  EXPECT_LE((collapsed.to_dense_svec() - reference).norm() / reference.norm(), kLowRankRebuild);
  EXPECT_LE(collapsed.low_rank(), system.modes() * 3);  // each F_i - mean has rank <= 2 here
  SpectralRadiusOptions matrix_free;
  matrix_free.dense_max_n = 0;  // the Schur-basis Arnoldi product, not the dense eigensolve
  const double rho_collapsed = spectral_radius(collapsed, matrix_free).value;
  EXPECT_LE(relative(rho_collapsed, rho(system)), kCollapsedOperator);
  EXPECT_LE(relative(jump_spectral_radius(system).value, rho(system)), kCollapsedOperator);
  // A Markov chain is not i.i.d.
  EXPECT_FALSE(iid_mode_distribution(build_jump_system(
      loop.A, loop.B, loop.L, Matrix::Identity(n, n),
      links(SwitchProcess::markov(0.2, 0.5), OnLoss::kZero, SwitchProcess::bernoulli(0), OnLoss::kZero))));
}

// Above the dense limit the critical value of an i.i.d. family comes from the collapsed
// pencil by Arnoldi (pencil-krylov); the reference is the dense QZ of the same collapsed
// pencil (435 unknowns) with every real root, and rho at each piece's midpoint. This loop
// has 7 roots in (0, 1), 6 of them with indefinite eigenvectors (no crossings).
TEST(JumpSystem, KrylovPencilOfIidFamiliesMatchesTheDenseCollapsedPencil) {
  const int n = 28;  // N = n + 1: svec(29) = 435 unknowns > kIidDensePencilMaxDimension
  const RandomLoop loop = random_lqr_loop(n, 1.2, 3);
  const double ps = 0.02;
  const auto family = [&](double t) {
    return build_jump_system(
        loop.A, loop.B, loop.L, Matrix::Identity(n, n),
        links(SwitchProcess::bernoulli(ps), OnLoss::kZero, SwitchProcess::bernoulli(t), OnLoss::kHold), true);
  };
  ASSERT_GT(svec_size(family(0).N()), kIidDensePencilMaxDimension);
  const JumpCritical krylov = jump_critical_parameter(family);
  ASSERT_EQ(krylov.summary.method_used, "pencil-krylov") << krylov.summary.brief();
  ASSERT_TRUE(krylov.certified) << krylov.summary.brief();
  const JumpSystem zero = family(0), one = family(1);
  const Matrix M0 = IidJumpOperator(zero.F, *iid_mode_distribution(zero)).to_dense_svec();
  const Matrix M1 = IidJumpOperator(one.F, *iid_mode_distribution(one)).to_dense_svec() - M0;
  const Eigen::GeneralizedEigenSolver<Matrix> qz(Matrix::Identity(M0.rows(), M0.cols()) - M0, M1, false);
  ASSERT_EQ(qz.info(), Eigen::Success);
  std::vector<double> roots;  // every real root in (0, 1), sorted
  for (Eigen::Index i = 0; i < qz.alphas().size(); ++i) {
    const double beta = qz.betas()(i);
    if (std::abs(beta) < 1e-300 || std::abs(qz.alphas()(i).imag()) > 1e-7 * std::abs(qz.alphas()(i))) continue;
    const double t = qz.alphas()(i).real() / beta;
    if (t > 0 && t < 1) roots.push_back(t);
  }
  std::sort(roots.begin(), roots.end());
  ASSERT_FALSE(roots.empty());
  EXPECT_LE(relative(krylov.critical, roots.front()), kAgreement);
  // Krylov keeps only the roots whose eigenvector is PSD (the others cannot be crossings):
  // each is a dense root, and this loop has indefinite ones that were dropped.
  for (const double c : krylov.candidates) {
    double nearest = 1;
    for (const double t : roots) nearest = std::min(nearest, std::abs(t - c));
    EXPECT_LE(nearest, kPencilRoots * c) << c;
  }
  EXPECT_LT(krylov.candidates.size(), roots.size());
  // The admissible set from every dense root: pieces between consecutive roots, judged by
  // rho at their midpoints, stable neighbours merged where rho < 1 at the root between.
  std::vector<double> points = {0.0};
  points.insert(points.end(), roots.begin(), roots.end());
  points.push_back(1.0);
  std::vector<LossInterval> reference;
  for (std::size_t i = 0; i + 1 < points.size(); ++i) {
    if (!(rho(family(0.5 * (points[i] + points[i + 1]))) < 1)) continue;
    if (!reference.empty() && reference.back().upper == points[i] && rho(family(points[i])) < 1)
      reference.back().upper = points[i + 1];
    else
      reference.push_back(LossInterval{points[i], points[i + 1], false, false});
  }
  ASSERT_EQ(krylov.admissible.size(), reference.size());
  for (std::size_t i = 0; i < reference.size(); ++i) {
    EXPECT_NEAR(krylov.admissible[i].lower, reference[i].lower, kPencilRoots) << i;
    EXPECT_NEAR(krylov.admissible[i].upper, reference[i].upper, kPencilRoots) << i;
  }
  EXPECT_EQ(krylov.admissible[0].upper, krylov.critical);
}

// Stable at both ends, unstable in the middle (pencil-krylov, so the stable piece after
// the unstable one is found from the Krylov roots): two modes with i.i.d. probabilities
// (1 - t, t) whose 2 x 2 blocks are c e1 e2^T and c e2 e1^T on top of a common stable part
// R. On the block, X11 and X22 feed each other: rho = c^2 sqrt(t (1 - t)), which is 1 at
// t = (1 -+ sqrt(1 - 4 / c^4)) / 2: with c^2 = 2.5, t = 0.2 and 0.8 exactly. R (rho 0.5)
// and the cross blocks (|eigenvalues| <= c * 0.5 * 0.5 < 1) add no roots.
TEST(JumpSystem, KrylovPencilFindsAStablePieceAfterAnUnstableOne) {
  const int N = 30;  // svec(30) = 465 > kIidDensePencilMaxDimension: the Krylov path
  const RandomLoop loop = random_lqr_loop(N - 2, 0.5, 7);
  Matrix R = loop.A;
  R *= 0.5 / covop::spectral_radius(R);
  const double c = std::sqrt(2.5);
  Matrix F0 = Matrix::Zero(N, N), F1 = Matrix::Zero(N, N);
  F0(0, 1) = c;
  F1(1, 0) = c;
  F0.bottomRightCorner(N - 2, N - 2) = R;
  F1.bottomRightCorner(N - 2, N - 2) = R;
  const auto family = [&](double t) {
    JumpSystem s;
    s.n = N;
    s.m = 0;
    s.F = {F0, F1};
    s.noise = Matrix::Identity(N, N);
    s.transition = (Matrix(2, 2) << 1 - t, t, 1 - t, t).finished();
    s.initial = (Vector(2) << 1 - t, t).finished();
    return s;
  };
  const JumpCritical krylov = jump_critical_parameter(family);
  ASSERT_EQ(krylov.summary.method_used, "pencil-krylov") << krylov.summary.brief();
  EXPECT_TRUE(krylov.certified) << krylov.summary.brief();
  ASSERT_EQ(krylov.admissible.size(), 2u) << krylov.summary.brief();
  EXPECT_NEAR(krylov.critical, 0.2, kConstructedCritical);
  EXPECT_EQ(krylov.admissible[0].lower, 0.0);
  EXPECT_TRUE(krylov.admissible[0].lower_closed);
  EXPECT_NEAR(krylov.admissible[0].upper, 0.2, kConstructedCritical);
  EXPECT_NEAR(krylov.admissible[1].lower, 0.8, kConstructedCritical);
  EXPECT_EQ(krylov.admissible[1].upper, 1.0);
  EXPECT_TRUE(krylov.admissible[1].upper_closed);
}

// Above the dense pencil's limit a family whose modes are not i.i.d. (Markov chains on both
// links, both holding: 16 modes on 18 augmented states, 2736 svec unknowns) gets its
// critical value from a grid scan of rho and the root search: the value is a root of
// rho = 1 (checked here on rho itself, with the modes' operator), rho is below 1 just
// before it and above just after, and the method says it is not certified.
TEST(JumpSystem, LargeMarkovFamiliesGetAScannedCriticalValue) {
  const int n = 16;
  const RandomLoop loop = random_lqr_loop(n, 1.05, 16);
  const auto family = [&](double t) {
    return build_jump_system(
        loop.A, loop.B, loop.L, Matrix::Identity(n, n),
        links(SwitchProcess::markov(0.05, 0.6), OnLoss::kHold, SwitchProcess::markov(t, 0.5), OnLoss::kHold), true);
  };
  ASSERT_GT(JumpOperator(family(0)).svec_dimension(), kJumpDenseMaxDimension);
  ASSERT_FALSE(iid_mode_distribution(family(0.1)).has_value());
  const JumpCritical scanned = jump_critical_parameter(family);
  EXPECT_EQ(scanned.summary.method_used, "bisection") << scanned.summary.brief();
  EXPECT_FALSE(scanned.certified);
  ASSERT_GT(scanned.critical, 0) << scanned.summary.brief();
  ASSERT_LT(scanned.critical, 1) << scanned.summary.brief();
  EXPECT_LE(std::abs(rho(family(scanned.critical)) - 1), kCrossingRoot);
  EXPECT_LT(rho(family(0.99 * scanned.critical)), 1);
  EXPECT_GT(rho(family(std::min(1.0, 1.01 * scanned.critical))), 1);
  ASSERT_FALSE(scanned.admissible.empty());
  EXPECT_EQ(scanned.admissible[0].lower, 0.0);
  EXPECT_EQ(scanned.admissible[0].upper, scanned.critical);
}

// The Perron pair of the jump operator satisfies its eigen-equations, J(V) = rho V and
// J*(U)_i = F_i^T (sum_j P_ij U_j) F_i = rho U_i (the adjoint written out here), with PSD
// blocks, on the i.i.d. path (both links Bernoulli: the collapsed operator) and the
// mode-coupled one (a Markov sensor); and the adjoint solve Y = J*(Y) + C satisfies its
// equation. rho is the operator's own (spectral_radius of JumpOperator).
TEST(JumpSystem, PerronPairAndAdjointSolveSatisfyTheirEquations) {
  const Pendulum pendulum;
  const Matrix I = Matrix::Identity(2, 2);
  for (const Network& net :
       {links(SwitchProcess::bernoulli(0.1), OnLoss::kZero, SwitchProcess::bernoulli(0.05), OnLoss::kHold),
        links(SwitchProcess::markov(0.05, 0.6), OnLoss::kHold, SwitchProcess::bernoulli(0.05), OnLoss::kZero)}) {
    const JumpSystem s = build_jump_system(pendulum.A, pendulum.B, pendulum.lqr.L, I, net);
    const JumpPerronPair pair = jump_perron_pair(s);
    ASSERT_TRUE(pair.converged) << pair.message;
    EXPECT_LE(relative(pair.rho, rho(s)), kAgreement) << pair.method;
    const auto adjoint = [&](const std::vector<Matrix>& U) {
      std::vector<Matrix> out;
      for (int i = 0; i < s.modes(); ++i) {
        Matrix mixed = Matrix::Zero(s.N(), s.N());
        for (int j = 0; j < s.modes(); ++j) mixed += s.transition(i, j) * U[j];
        out.push_back(s.F[i].transpose() * mixed * s.F[i]);
      }
      return out;
    };
    std::vector<Matrix> JV;
    JumpOperator(s).apply(pair.right, JV);
    const std::vector<Matrix> JU = adjoint(pair.left);
    for (int j = 0; j < s.modes(); ++j) {
      EXPECT_LE((JV[j] - pair.rho * pair.right[j]).norm(), kPerronResidual) << pair.method << " mode " << j;
      EXPECT_LE((JU[j] - pair.rho * pair.left[j]).norm(), kPerronResidual) << pair.method << " mode " << j;
      EXPECT_GE(Eigen::SelfAdjointEigenSolver<Matrix>(pair.right[j]).eigenvalues().minCoeff(), -kPerronPsd);
      EXPECT_GE(Eigen::SelfAdjointEigenSolver<Matrix>(pair.left[j]).eigenvalues().minCoeff(), -kPerronPsd);
    }
    EXPECT_GT(pair.inner, 0);
    std::vector<Matrix> C(static_cast<std::size_t>(s.modes()), Matrix::Identity(s.N(), s.N()));
    const std::optional<std::vector<Matrix>> Y = jump_adjoint_solve(s, C);
    ASSERT_TRUE(Y.has_value());
    const std::vector<Matrix> JY = adjoint(*Y);
    for (int j = 0; j < s.modes(); ++j) EXPECT_LE(((*Y)[j] - JY[j] - C[j]).norm(), kAdjointSolveResidual * (*Y)[j].norm()) << j;
  }
}

/// max over k = 1..steps of |MC mean - exact E||x_k||^2| / its standard error.
double worst_z(const JumpMonteCarlo& mc, const std::vector<Matrix>& exact) {
  double worst = 0;
  for (std::size_t k = 1; k < exact.size(); ++k)
    worst = std::max(worst, std::abs(mc.mean[k] - exact[k].trace()) / mc.standard_error[k]);
  return worst;
}

// Monte Carlo against the exact transient for one loop of each policy and each loss model
// (P0 = W = I, 15 steps, 100 000 seeded paths): every step within 4.5 standard errors
// (per-step two-sided level 7e-6; 15 correlated steps). The plant is open-loop stable
// (A = [[0.9, 0.5], [0, 0.8]], B = [0; 1], LQR gain) and the horizon short: bursty losses
// with hold make ||x_k||^2 heavy-tailed as k grows, and plain Monte Carlo's standard
// errors then understate the error (Markov (0.1, 0.4) on the actuator with hold: 40 000
// paths sat 3-6 standard errors low at some step of 40 for three seeds, while 400 000
// paths agree within 2 up to step 12; the pendulum with sensor Markov (0.02, 0.8) and
// hold: 400 000 paths of one seed 14% high at step 40). Those are for the heavy-tail
// estimators, not for this check. And the check can fail: paths simulated with twice the
// noise are far outside the exact curve.
TEST(JumpSystem, MonteCarloAgreesWithTheExactTransient) {
  const Matrix A = (Matrix(2, 2) << 0.9, 0.5, 0.0, 0.8).finished();
  const Matrix B = (Matrix(2, 1) << 0.0, 1.0).finished();
  const Matrix I = Matrix::Identity(2, 2);
  const design::DareResult lqr = design::dare(A, B, I, Matrix::Identity(1, 1));
  SwitchProcess chain;
  chain.transition = (Matrix(3, 3) << 0.8, 0.15, 0.05, 0.3, 0.6, 0.1, 0.2, 0.3, 0.5).finished();
  chain.loss = (Vector(3) << 0.0, 0.3, 0.9).finished();
  chain.initial = (Vector(3) << 1.0, 0.0, 0.0).finished();
  const SwitchProcess none = SwitchProcess::bernoulli(0);
  const std::vector<std::pair<std::string, Network>> loops = {
      {"sensor bernoulli, zero", links(SwitchProcess::bernoulli(0.3), OnLoss::kZero, none, OnLoss::kZero)},
      {"sensor markov, hold", links(SwitchProcess::markov(0.1, 0.4), OnLoss::kHold, none, OnLoss::kZero)},
      {"actuator gilbert-elliott, hold",
       links(none, OnLoss::kZero, SwitchProcess::gilbert_elliott(0.1, 0.4, 0.05, 0.8), OnLoss::kHold)},
      {"sensor chain zero, actuator bernoulli hold",
       links(chain, OnLoss::kZero, SwitchProcess::bernoulli(0.2), OnLoss::kHold)},
      {"sensor markov predict, actuator bernoulli zero (acknowledged)",
       links(SwitchProcess::markov(0.2, 0.5), OnLoss::kPredict, SwitchProcess::bernoulli(0.2), OnLoss::kZero)},
  };
  for (std::size_t i = 0; i < loops.size(); ++i) {
    const JumpSystem system = build_jump_system(A, B, lqr.L, I, loops[i].second);
    ASSERT_LT(rho(system), 1) << loops[i].first;
    const std::vector<Matrix> exact = jump_transient(system, I, 15);
    const JumpMonteCarlo mc = simulate_jump(system, I, I, 15, 100000, 17 + i);
    EXPECT_LE(worst_z(mc, exact), 4.5) << loops[i].first;
    EXPECT_NEAR(mc.mean[0], 2.0, 0.05) << loops[i].first;  // E||x_0||^2 = tr P0
  }
  // A seeded bug: paths driven by 2 W against the exact curve for W.
  const JumpSystem system = build_jump_system(A, B, lqr.L, I, loops[1].second);
  const JumpMonteCarlo wrong = simulate_jump(system, 2 * I, I, 15, 4000, 99);
  EXPECT_GT(worst_z(wrong, jump_transient(system, I, 15)), 10.0);
}

// The switch-sequence estimators of the jump system (conditional: modes from the chain;
// importance: the value tilt of the left Perron vector) against the exact transient, for
// the pendulum with bursty losses over 40 steps (where plain Monte Carlo of ||x_k||^2 is
// heavy-tailed): every recorded step within 4.5 standard errors (per-step two-sided level
// 7e-6) for both, and near the critical loss the importance estimator's standard error at
// k = 40 below the conditional one's for the same number of paths. The same seed gives the same bits with 1 and 2 threads. And the check
// can fail: the importance values against the exact curve of the loop with half the noise.
TEST(JumpSystem, SwitchEstimatorsAgreeWithTheExactTransient) {
  const Pendulum pendulum;
  const Matrix& L = pendulum.lqr.L;
  const Matrix I = Matrix::Identity(2, 2);
  const SwitchProcess none = SwitchProcess::bernoulli(0);
  const std::vector<std::pair<std::string, Network>> loops = {
      {"actuator bernoulli, hold", links(none, OnLoss::kZero, SwitchProcess::bernoulli(0.1), OnLoss::kHold)},
      {"sensor markov, hold", links(SwitchProcess::markov(0.02, 0.8), OnLoss::kHold, none, OnLoss::kZero)},
      {"actuator gilbert-elliott, hold",
       links(none, OnLoss::kZero, SwitchProcess::gilbert_elliott(0.02, 0.8, 0.01, 0.4), OnLoss::kHold)},
  };
  SwitchSampling sampling;
  sampling.paths = 20000;
  sampling.record_steps = {1, 2, 5, 10, 20, 30, 40};
  for (std::size_t i = 0; i < loops.size(); ++i) {
    const JumpSystem system = build_jump_system(pendulum.A, pendulum.B, L, I, loops[i].second);
    ASSERT_LT(rho(system), 1) << loops[i].first;
    const std::vector<double> exact = jump_transient_trace(system, I, 40);
    sampling.seed = 31 + i;
    sampling.threads = 1;
    const SwitchEstimate conditional = conditional_estimate(system, I, sampling);
    const JumpTilt tilt = jump_value_tilt(system);
    const SwitchEstimate importance = importance_estimate(system, I, tilt.tilt, sampling, tilt.description);
    for (std::size_t r = 0; r < sampling.record_steps.size(); ++r) {
      const double k_exact = exact[sampling.record_steps[r]];
      for (const SwitchEstimate* e : {&conditional, &importance}) {
        const double z = std::abs(sample_mean(e->samples[r]) - k_exact) / standard_error(e->samples[r]);
        EXPECT_LE(z, 4.5) << loops[i].first << " " << to_string(e->estimator) << " k = " << sampling.record_steps[r];
      }
    }
    // Near the critical loss the tilt pays (hold on the actuator at p = 0.1, p* = 0.151: 3x
    // smaller; the sensor's bursty Markov chain: 2.3x); on the mild Gilbert-Elliott loop the
    // plain switch sequences are not heavy-tailed and the conditional estimator is 2x better.
    if (i < 2) {
      EXPECT_LT(1.5 * standard_error(importance.samples.back()), standard_error(conditional.samples.back()))
          << loops[i].first;
    }
    sampling.threads = 2;
    const SwitchEstimate again = importance_estimate(system, I, tilt.tilt, sampling, tilt.description);
    EXPECT_EQ(again.samples, importance.samples) << loops[i].first;
    if (i == 0) {
      const std::vector<double> half = jump_transient_trace(
          build_jump_system(pendulum.A, pendulum.B, L, 0.5 * I, loops[i].second), I, 40);
      const std::size_t last = sampling.record_steps.size() - 1;
      EXPECT_GT(std::abs(sample_mean(importance.samples[last]) - half[40]) / standard_error(importance.samples[last]), 10.0);
    }
  }
}

// The predict policy in error coordinates. With eps_k = x_k - xb_k (xb_k the controller's
// prediction of x_k) and Bernoulli links (gamma^s, gamma^a the delivery flags, zero input on
// actuator loss), c_k = -L x_k + (1 - gamma^s) L eps_k, u_k = gamma^a c_k and
//   x_{k+1}   = A x_k + B u_k + w_k,
//   eps_{k+1} = (1 - gamma^s) A eps_k + B (u_k - v_k) + w_k,
// v = u when acknowledged (so eps evolves alone), v = c otherwise. This hand-built system
// on [x; eps] (noise [W, W; W, W]) is a similarity transform of the builder's [x; xb], so
// rho and the stationary covariance of x agree.
JumpSystem predict_in_error_coordinates(const Matrix& A, const Matrix& B, const Matrix& L, const Matrix& W,
                                        double ps, double pa, bool acknowledged) {
  const Eigen::Index n = A.rows();
  JumpSystem out;
  out.n = static_cast<int>(n);
  out.m = static_cast<int>(B.cols());
  out.noise.resize(2 * n, 2 * n);
  out.noise << W, W, W, W;
  std::vector<double> probability;
  for (const int gs : {1, 0})
    for (const int ga : {1, 0}) {
      Matrix c(B.cols(), 2 * n), u, v;
      c << -L, (1 - gs) * L;
      u = ga * c;
      v = acknowledged ? u : c;
      Matrix F = Matrix::Zero(2 * n, 2 * n);
      F.topLeftCorner(n, n) = A;
      F.topRows(n) += B * u;
      F.bottomRightCorner(n, n) = (1 - gs) * A;
      F.bottomRows(n) += B * (u - v);
      out.F.push_back(F);
      out.K.push_back(u);
      probability.push_back((gs ? 1 - ps : ps) * (ga ? 1 - pa : pa));
    }
  out.transition = Matrix::Zero(4, 4);
  out.initial = Vector::Map(probability.data(), 4);
  out.transition.rowwise() = out.initial.transpose();
  out.labels.assign(4, "");
  return out;
}

TEST(JumpSystem, PredictIsTheErrorSystem) {
  const Pendulum pendulum;
  const Matrix& L = pendulum.lqr.L;
  for (const bool acknowledged : {true, false}) {
    Network net = links(SwitchProcess::bernoulli(0.2), OnLoss::kPredict, SwitchProcess::bernoulli(0.1), OnLoss::kZero);
    net.acknowledged = acknowledged;
    const JumpSystem built = build_jump_system(pendulum.A, pendulum.B, L, pendulum.W, net);
    EXPECT_EQ(built.N(), 4);
    const JumpSystem hand = predict_in_error_coordinates(pendulum.A, pendulum.B, L, pendulum.W, 0.2, 0.1, acknowledged);
    EXPECT_LE(relative(rho(built), rho(hand)), kEquivalentModels) << acknowledged;
    const JumpSteadyState ours = jump_steady_state(built), reference = jump_steady_state(hand);
    ASSERT_TRUE(ours.summary.converged() && reference.summary.converged());
    EXPECT_LE((ours.state - reference.state).norm() / reference.state.norm(), kEquivalentModels) << acknowledged;
  }
  // TCP-like separation: eps evolves alone, so rho = max(rho of the x loop over the actuator
  // link, p_s rho(A)^2), and along the sensor's p (actuator lossless) p* = 1 / rho(A)^2
  // (the pendulum's rho(A) = 1.2) when A - BL is Schur.
  const Matrix G = pendulum.A - pendulum.B * L;
  for (const double ps : {0.3, 0.6}) {
    const JumpSystem built = build_jump_system(
        pendulum.A, pendulum.B, L, pendulum.W,
        links(SwitchProcess::bernoulli(ps), OnLoss::kPredict, SwitchProcess::bernoulli(0.2), OnLoss::kZero));
    const double x_loop = spectral_radius(BernoulliOperator(pendulum.A, G, 0.2)).value;
    EXPECT_LE(relative(rho(built), std::max(x_loop, ps * 1.44)), kEquivalentModels) << ps;
  }
  const JumpCritical along_sensor = jump_critical_parameter([&](double t) {
    return build_jump_system(
        pendulum.A, pendulum.B, L, pendulum.W,
        links(SwitchProcess::bernoulli(t), OnLoss::kPredict, SwitchProcess::bernoulli(0), OnLoss::kZero), true);
  });
  EXPECT_TRUE(along_sensor.certified) << along_sensor.summary.brief();
  EXPECT_LE(relative(along_sensor.critical, 1 / 1.44), kCriticalClosedForm);
  // Predicting beats zero input on this loop: the paper's p* is 0.413218139362.
  EXPECT_GT(along_sensor.critical, 0.5);
}

TEST(JumpSystem, PredictIsASensorPolicy) {
  const Pendulum pendulum;
  try {
    build_jump_system(pendulum.A, pendulum.B, pendulum.lqr.L, pendulum.W,
                      links(SwitchProcess::bernoulli(0), OnLoss::kZero, SwitchProcess::bernoulli(0.1), OnLoss::kPredict));
    FAIL() << "predict on the actuator link was accepted";
  } catch (const InputError& e) {
    EXPECT_EQ(e.field(), "network.actuator.on_loss");
  }
}

// The traces-only transient is the trace of the full one; the Monte Carlo is the same bits
// for any thread count (fixed blocks of paths summed in order).
TEST(JumpSystem, TraceTransientAndThreadInvariantMonteCarlo) {
  const Pendulum pendulum;
  const Matrix I = Matrix::Identity(2, 2);
  const JumpSystem system = build_jump_system(
      pendulum.A, pendulum.B, pendulum.lqr.L, I,
      links(SwitchProcess::markov(0.1, 0.5), OnLoss::kPredict, SwitchProcess::bernoulli(0.1), OnLoss::kHold));
  const std::vector<Matrix> full = jump_transient(system, I, 25);
  const std::vector<double> traces = jump_transient_trace(system, I, 25);
  ASSERT_EQ(traces.size(), full.size());
  for (std::size_t k = 0; k < full.size(); ++k) EXPECT_EQ(traces[k], full[k].trace()) << k;
  const int paths = 3 * kJumpMonteCarloBlock + 17;
  const JumpMonteCarlo one = simulate_jump(system, I, I, 25, paths, 5, 1);
  const JumpMonteCarlo three = simulate_jump(system, I, I, 25, paths, 5, 3);
  EXPECT_EQ(one.mean, three.mean);
  EXPECT_EQ(one.standard_error, three.standard_error);
  EXPECT_FALSE(one.diverged);
}

// A sample path is the Monte Carlo's path with the same index (one path: the ensemble's
// mean is its ||x_k||^2, bit for bit), its inputs are u_k = K_theta z_k, and with the actuator
// holding, a lost command leaves the input where it was.
TEST(JumpSystem, SamplePathIsTheMonteCarlosPath) {
  const Pendulum pendulum;
  const Matrix I = Matrix::Identity(2, 2);
  const JumpSystem system = build_jump_system(
      pendulum.A, pendulum.B, pendulum.lqr.L, I,
      links(SwitchProcess::bernoulli(0.2), OnLoss::kZero, SwitchProcess::bernoulli(0.3), OnLoss::kHold));
  const int steps = 40;
  const JumpMonteCarlo one = simulate_jump(system, I, I, steps, 1, 11);
  const JumpPath path = jump_sample_path(system, I, I, steps, 11, 0);
  ASSERT_EQ(path.x.cols(), steps + 1);
  ASSERT_EQ(path.u.cols(), steps);
  for (int k = 0; k <= steps; ++k) EXPECT_EQ(one.mean[static_cast<std::size_t>(k)], path.x.col(k).squaredNorm()) << k;
  int held = 0, lost_sensor = 0;
  for (int k = 0; k < steps; ++k) {
    const std::string& label = system.labels[static_cast<std::size_t>(path.modes[static_cast<std::size_t>(k)])];
    const bool actuator_lost = label.find("actuator s0 lost") != std::string::npos;
    const bool sensor_lost = label.find("sensor s0 lost") != std::string::npos;
    if (actuator_lost && k > 0) {
      EXPECT_EQ(path.u(0, k), path.u(0, k - 1)) << k;  // hold: u_k = u_{k-1}
      ++held;
    } else if (!actuator_lost && sensor_lost) {
      EXPECT_EQ(path.u(0, k), 0.0) << k;  // zero: c_k = 0 delivered
      ++lost_sensor;
    } else if (!actuator_lost) {
      EXPECT_NEAR(path.u(0, k), -(pendulum.lqr.L * path.x.col(k))(0), kRecomputedControl) << k;  // u_k = -L x_k
    }
  }
  EXPECT_GT(held, 0);
  EXPECT_GT(lost_sensor, 0);
}

// The scalar loop with i.i.d. sensor losses and zero input: x+ = alpha x (lost) or c x, so
// E[x^4]+ = (p alpha^4 + (1 - p) c^4) E[x^4] + lower moments, and the fourth-moment
// operator's rho is p alpha^4 + (1 - p) c^4 (closed form).
TEST(JumpSystem, FourthMomentGrowthOfTheScalarLoop) {
  const double alpha = 1.3, b = 1.0, l = 0.8, c = alpha - b * l;
  for (const double p : {0.2, 0.5}) {
    const JumpSystem system = build_jump_system(
        Matrix::Constant(1, 1, alpha), Matrix::Constant(1, 1, b), Matrix::Constant(1, 1, l), Matrix::Identity(1, 1),
        links(SwitchProcess::bernoulli(p), OnLoss::kZero, SwitchProcess::bernoulli(0), OnLoss::kZero));
    const FourthMomentGrowth g = jump_fourth_moment_growth(system);
    const double expected = p * std::pow(alpha, 4) + (1 - p) * std::pow(c, 4);
    ASSERT_TRUE(g.converged) << g.method;
    EXPECT_LE(relative(g.rho, expected), kScalarClosedForm) << p;
    EXPECT_EQ(g.verdict, expected < 1 ? FourthMomentVerdict::kFinite : FourthMomentVerdict::kInfinite) << p;
  }
}

// The exact transient of the paper's Markov loop (markov_transient) is the jump system's.
TEST(JumpSystem, TransientMatchesMarkovTransient) {
  const Pendulum pendulum;
  const Matrix I = Matrix::Identity(2, 2);
  const JumpSystem system = build_jump_system(
      pendulum.A, pendulum.B, pendulum.lqr.L, I,
      links(SwitchProcess::markov(0.1, 0.6, 0.25), OnLoss::kZero, SwitchProcess::bernoulli(0), OnLoss::kZero));
  const std::vector<Matrix> ours = jump_transient(system, I, 30);
  const std::vector<Matrix> reference =
      markov_transient(MarkovOperator(pendulum.A, pendulum.A - pendulum.B * pendulum.lqr.L, 0.1, 0.6), I, I, 0.25, 30);
  for (int k = 0; k <= 30; ++k) EXPECT_LE((ours[k] - reference[k]).norm() / reference[k].norm(), kEquivalentModels) << k;
}

}  // namespace
}  // namespace covop::lyapunov
