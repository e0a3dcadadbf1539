// Switch-sequence estimators: enumeration against the exact recursion, the
// per-term importance estimator on the paper's examples, thread independence, the tilt.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <algorithm>
#include <numeric>

#include "covop/core/switch_estimators.hpp"
#include "covop/lyapunov/markov.hpp"
#include "covop/lyapunov/paper.hpp"
#include "covop/lyapunov/stability.hpp"
#include "covop/lyapunov/tilt.hpp"
#include "lyapunov/fixtures.hpp"
#include "support/tolerances.hpp"

namespace covop::lyapunov {
namespace {

using covop::testing::kAgreement;
using covop::testing::kDistributionSum;
using covop::testing::kExactEstimatorFloor;
using covop::testing::kFewRoundings;
using covop::testing::kFourthMomentDense;
using covop::testing::kFourthMomentIterative;
using covop::testing::kGrowthRateClosedForm;
using covop::testing::kQuoted11Decimals;
using covop::testing::kScalarClosedForm;
using covop::testing::kSmallSolveClosedForm;
using covop::testing::kTiltEigenResidual;
using covop::testing::kTiltFloorPerturbation;
using covop::testing::kTwoRecursions;
using covop::testing::kValueTilt;

double mean(const std::vector<double>& x) { return std::accumulate(x.begin(), x.end(), 0.0) / x.size(); }
double standard_error(const std::vector<double>& x) {
  const double m = mean(x);
  double s = 0;
  for (double v : x) s += (v - m) * (v - m);
  return std::sqrt(s / (x.size() - 1) / x.size());
}

/// paper-bernoulli-scalar.json: alpha 3.3, b 1, l 2.9, sigma_w^2 1, sigma_0^2 4, C 6, eps 1e-6.
ScalarModeModel paper_model(double capacity = 6.0) {
  return scalar_mode_model(3.3, 1.0, 2.9, 1.0, 4.0, capacity, 1e-6);
}

TEST(SwitchEnumerate, MatchesTheExactRecursion) {
  // Enumerate at k = 16 equals the exact recursion to 1e-12 relative.
  constexpr double kRelative = 1e-12;
  for (const SwitchChain& chain : {SwitchChain::bernoulli(0.05), SwitchChain::markov(0.05, 0.9, 0.0)}) {
    const std::vector<double> all = enumerate_second_moment(paper_model(), chain, 16);
    const std::vector<double> exact = scalar_model_second_moment(paper_model(), chain, 16);
    for (int k = 0; k <= 16; ++k) EXPECT_NEAR(all[k], exact[k], kRelative * exact[k]) << "k = " << k;
  }
  // Vector: the pendulum at infinite capacity against the Markov-jump recursion.
  const covop::testing::Pendulum loop;
  const SwitchChain chain = SwitchChain::markov(0.1, 0.6, 0.1 / 0.7);
  for (double capacity : {std::numeric_limits<double>::infinity(), 8.0}) {  // exact, and the paper's Algorithm 2 model
    const VectorModeModel model = vector_mode_model(loop.A, loop.B, loop.L, Matrix::Identity(2, 2),
                                                    Matrix::Identity(2, 2), capacity, 1e-6);
    const std::vector<double> all = enumerate_second_moment(model, chain, 12);
    const std::vector<double> exact = vector_model_second_moment(model, chain, 12);
    for (int k = 0; k <= 12; ++k) EXPECT_NEAR(all[k], exact[k], kRelative * exact[k]) << "k = " << k;
  }
  // Infinite capacity: the Markov-jump transient of lyapunov/ is an independent check.
  const VectorModeModel exact_model = vector_mode_model(loop.A, loop.B, loop.L, Matrix::Identity(2, 2),
                                                        Matrix::Identity(2, 2), INFINITY, 1e-6);
  const std::vector<Matrix> jump = markov_transient(MarkovOperator(loop.A, loop.G, 0.1, 0.6), Matrix::Identity(2, 2),
                                                    Matrix::Identity(2, 2), 0.1 / 0.7, 12);
  const std::vector<double> exact = vector_model_second_moment(exact_model, chain, 12);
  for (int k = 0; k <= 12; ++k) EXPECT_NEAR(jump[k].trace(), exact[k], kRelative * exact[k]);
  const VectorModeModel& model = exact_model;
  EXPECT_THROW(enumerate_second_moment(model, chain, 21), std::invalid_argument);
}

TEST(SwitchModel, BernoulliSteadyStateIsTheoremFour) {
  // The scalar model's mean recursion converges to Theorem 4 part 2's variance 3.32531282347.
  const std::vector<double> exact = scalar_model_second_moment(paper_model(), SwitchChain::bernoulli(0.05), 500);
  EXPECT_NEAR(exact.back(), 3.32531282347, kQuoted11Decimals);
}

TEST(SwitchImportance, PaperExampleWithinOnePercent) {
  // From 1e5 switch sequences E x^2 at k = 500 within 1% of 3.32531282347, with
  // a standard error near 0.25%.
  const SwitchChain chain = SwitchChain::bernoulli(0.05);
  const ScalarModeModel model = paper_model();
  const TiltedChain tilt = exponential_tilt(chain, model.a);
  SwitchSampling sampling;
  sampling.paths = 100000;
  sampling.seed = 1;
  sampling.record_steps = {50, 500};
  const SwitchEstimate e = importance_estimate(model, chain, tilt.chain, sampling, "exponential");
  const double m = mean(e.samples[1]), se = standard_error(e.samples[1]);
  EXPECT_NEAR(m, 3.32531282347, 0.01 * 3.32531282347);
  EXPECT_LT(se / m, 0.005);
  EXPECT_GT(e.effective_sample_size[1], 0.5 * sampling.paths);
  // And it is within 5 standard errors of the truth (an honest error bar).
  EXPECT_NEAR(m, 3.32531282347, 5 * se);
}

TEST(SwitchImportance, DeadbeatGainHasAZeroModeFactor) {
  // alpha = 3.3, l = 3.3 (the gain `covop design --objective max-loss-tolerance` returns):
  // a_ON = c^2 = 0 at infinite capacity, so only all-OFF segments carry weight: the tilted
  // chain always goes OFF, the per-term weights are deterministic and the estimate is the
  // exact model recursion to round-off. rho(diag(a) T) = p alpha^2 (closed form).
  const SwitchChain chain = SwitchChain::bernoulli(0.05);
  const ScalarModeModel model = scalar_mode_model(3.3, 1.0, 3.3, 1.0, 4.0, INFINITY, 1e-6);
  ASSERT_EQ(model.a[0], 0.0);
  const TiltedChain tilt = exponential_tilt(chain, model.a);
  EXPECT_NEAR(tilt.rho, 0.05 * 3.3 * 3.3, kFewRoundings);
  EXPECT_EQ(tilt.chain.off_after_on, 1.0);
  EXPECT_EQ(tilt.chain.off_after_off, 1.0);
  SwitchSampling sampling;
  sampling.paths = 20000;
  sampling.record_steps = {30};
  const SwitchEstimate e = importance_estimate(model, chain, tilt.chain, sampling, "exponential");
  const double exact = scalar_model_second_moment(model, chain, 30).back();
  EXPECT_NEAR(mean(e.samples[0]), exact, 5 * standard_error(e.samples[0]) + kExactEstimatorFloor * exact);
  // The fourth-moment growth rho(diag(a^2) T) = p alpha^4 is defined too.
  EXPECT_NEAR(fourth_moment_growth(chain, model.a), 0.05 * std::pow(3.3, 4), kScalarClosedForm);
}

TEST(SwitchImportance, BurstyMarkovWithinFivePercent) {
  // Paper-markov-scalar-bursty.json (p 0.05, q 0.9, pi0 0, sigma_0^2 1, C inf):
  // importance reproduces the exact E x^2 at k = 100 within 5%.
  const SwitchChain chain = SwitchChain::markov(0.05, 0.9, 0.0);
  const ScalarModeModel model = scalar_mode_model(3.3, 1.0, 2.9, 1.0, 1.0, INFINITY, 1e-6);
  const double exact = scalar_model_second_moment(model, chain, 100).back();
  // Cross-check the model's recursion with the Markov-jump transient of lyapunov/.
  const covop::testing::PaperScalar loop;
  const double jump = markov_transient(MarkovOperator(loop.A, loop.G, 0.05, 0.9), Matrix::Identity(1, 1),
                                       Matrix::Identity(1, 1), 0.0, 100).back()(0, 0);
  EXPECT_NEAR(exact, jump, kTwoRecursions * jump);
  const TiltedChain tilt = exponential_tilt(chain, model.a);
  SwitchSampling sampling;
  sampling.paths = 20000;
  sampling.record_steps = {100};
  const SwitchEstimate e = importance_estimate(model, chain, tilt.chain, sampling, "exponential");
  EXPECT_NEAR(mean(e.samples[0]), exact, 0.05 * exact);
}

TEST(SwitchImportance, VectorModelAtFiniteCapacity) {
  // pendulum-2x2.json (Bernoulli p = 0.1, C = 8): the per-term estimator with the
  // surrogate tilt a_i = ||F_i||_2^2 against the model's exact mean at k = 50.
  const covop::testing::Pendulum loop;
  const VectorModeModel model = vector_mode_model(loop.A, loop.B, loop.L, Matrix::Identity(2, 2),
                                                  Matrix::Identity(2, 2), 8.0, 1e-6);
  const SwitchChain chain = SwitchChain::bernoulli(0.1);
  const double exact = vector_model_second_moment(model, chain, 50).back();
  const std::array<double, 2> a = {std::pow(loop.G.norm(), 2), std::pow(loop.A.norm(), 2)};
  SwitchSampling sampling;
  sampling.paths = 20000;
  sampling.record_steps = {50};
  const SwitchEstimate e = importance_estimate(model, chain, exponential_tilt(chain, a).chain, sampling, "surrogate");
  EXPECT_NEAR(mean(e.samples[0]), exact, 5 * standard_error(e.samples[0]) + kExactEstimatorFloor * exact);
  EXPECT_NEAR(mean(e.samples[0]), exact, 0.05 * exact);
}

TEST(SwitchConditional, UnbiasedAtShortHorizons) {
  // At k = 5 the conditional variance has a finite second moment (a_OFF^2 finite powers):
  // its mean is within 5 standard errors of the exact recursion.
  const SwitchChain chain = SwitchChain::bernoulli(0.05);
  SwitchSampling sampling;
  sampling.paths = 50000;
  sampling.record_steps = {5};
  const SwitchEstimate e = conditional_estimate(paper_model(), chain, sampling);
  const double exact = scalar_model_second_moment(paper_model(), chain, 5).back();
  EXPECT_NEAR(mean(e.samples[0]), exact, 5 * standard_error(e.samples[0]) + kExactEstimatorFloor * exact);
}

TEST(SwitchEstimators, IdenticalForAnyThreadCount) {
  const SwitchChain chain = SwitchChain::markov(0.2, 0.7, 0.2 / 0.9);
  SwitchSampling sampling;
  sampling.paths = 3001;
  sampling.record_steps = {1, 7, 40};
  const TiltedChain tilt = exponential_tilt(chain, paper_model().a);
  SwitchEstimate base_c = conditional_estimate(paper_model(), chain, sampling);
  SwitchEstimate base_i = importance_estimate(paper_model(), chain, tilt.chain, sampling, "exponential");
  for (int threads : {2, 3}) {
    sampling.threads = threads;
    EXPECT_EQ(conditional_estimate(paper_model(), chain, sampling).samples, base_c.samples);
    EXPECT_EQ(importance_estimate(paper_model(), chain, tilt.chain, sampling, "exponential").samples, base_i.samples);
  }
}

TEST(Tilt, MarkovTailIndexReducesToKestenForIidSwitches) {
  // i.i.d. switches: the root of p|alpha|^k + (1-p)|c|^k = 1 (scalar_exact::tail_index), ~2.4.
  const auto iid = markov_tail_index(SwitchChain::bernoulli(0.05), {0.16, 10.89});
  ASSERT_TRUE(iid.has_value());
  EXPECT_NEAR(*iid, *scalar_exact::tail_index(3.3, 0.4, 0.05), kAgreement);
  // Bursty chain (0.05, 0.9): bursts fatten the tail, kappa < 2 (E x^2 infinite: rho > 1).
  const auto bursty = markov_tail_index(SwitchChain::markov(0.05, 0.9, 0.0), {0.16, 10.89});
  ASSERT_TRUE(bursty.has_value());
  EXPECT_LT(*bursty, 2.0);
  EXPECT_FALSE(markov_tail_index(SwitchChain::bernoulli(0.6), {0.16, 10.89}).has_value());  // not a.s. stable
}

TEST(Tilt, RowsSumToOneAndRhoIsThePerronRoot) {
  const SwitchChain chain = SwitchChain::markov(0.05, 0.9, 0.0);
  const std::array<double, 2> a = {0.16, 10.89};
  const TiltedChain t = exponential_tilt(chain, a);
  // diag(a) T = [[0.16*0.95, 0.16*0.05], [10.89*0.9, 10.89*0.1]]: its Perron root.
  const double m00 = 0.152, m01 = 0.008, m10 = 9.801, m11 = 1.089;
  const double rho = 0.5 * (m00 + m11) + std::sqrt(0.25 * (m00 - m11) * (m00 - m11) + m01 * m10);
  EXPECT_NEAR(t.rho, rho, kSmallSolveClosedForm);
  EXPECT_GT(t.chain.off_after_on, chain.off_after_on);  // the tilt makes OFF bursts likelier
  EXPECT_NEAR(t.chain.transition(0, 0) + t.chain.transition(0, 1), 1.0, kDistributionSum);
  EXPECT_NEAR(t.v[0] * m00 + t.v[1] * m01, rho * t.v[0], kTiltEigenResidual);
  // Mode factors are second-moment multipliers: negative or non-finite ones are bad input
  // (a zero factor, a deadbeat loop, is valid: DeadbeatGainHasAZeroModeFactor).
  EXPECT_THROW(exponential_tilt(chain, {-0.1, 1.0}), std::invalid_argument);
  EXPECT_THROW(exponential_tilt(chain, {0.5, INFINITY}), std::invalid_argument);
}


/// Dense fourth-moment operator restricted to symmetric 4-tensors, built here independently:
/// M = (T^T (x) I) blockdiag(F_i^(x4)) on R^(2 n^4), times the symmetriser S (the average of
/// the 24 index permutations, which commutes with every F^(x4)); the nonzero spectrum of M S
/// is the spectrum of M on Sym^4. Dense eigenvalues, so only for small n.
double dense_symmetric_fourth_rho(const SwitchChain& chain, const std::array<Matrix, 2>& F) {
  const int n = static_cast<int>(F[0].rows());
  const int N = n * n * n * n;
  const auto kron = [](const Matrix& X, const Matrix& Y) {
    Matrix K(X.rows() * Y.rows(), X.cols() * Y.cols());
    for (int i = 0; i < X.rows(); ++i)
      for (int j = 0; j < X.cols(); ++j) K.block(i * Y.rows(), j * Y.cols(), Y.rows(), Y.cols()) = X(i, j) * Y;
    return K;
  };
  Matrix S = Matrix::Zero(N, N);
  std::array<int, 4> perm = {0, 1, 2, 3};
  do {
    for (int e = 0; e < N; ++e) {
      std::array<int, 4> idx = {e / (n * n * n), (e / (n * n)) % n, (e / n) % n, e % n};
      std::array<int, 4> moved;
      for (int t = 0; t < 4; ++t) moved[t] = idx[perm[t]];
      S(((moved[0] * n + moved[1]) * n + moved[2]) * n + moved[3], e) += 1.0 / 24;
    }
  } while (std::next_permutation(perm.begin(), perm.end()));
  Matrix M = Matrix::Zero(2 * N, 2 * N);
  for (int i = 0; i < 2; ++i) {
    const Matrix F4 = kron(kron(F[i], F[i]), kron(F[i], F[i])) * S;
    for (int j = 0; j < 2; ++j) M.block(j * N, i * N, N, N) = chain.transition(i, j) * F4;
  }
  return M.eigenvalues().cwiseAbs().maxCoeff();
}

TEST(FourthMoment, MatrixFreeOperatorMatchesTheDenseSymmetricOperator) {
  // n = 1 reduces to the closed form rho(diag(a^2) T) of the scalar loop (a = xi^2).
  const SwitchChain bursty = SwitchChain::markov(0.05, 0.9, 0.0);
  const FourthMomentGrowth scalar = fourth_moment_growth_exact(bursty, {Matrix::Constant(1, 1, 0.4), Matrix::Constant(1, 1, 3.3)});
  EXPECT_TRUE(scalar.converged);
  EXPECT_NEAR(scalar.rho, fourth_moment_growth(bursty, {0.16, 10.89}), kFourthMomentIterative * scalar.rho);
  // The pendulum (n = 2) and a 3x3 two-input loop under Markov and Bernoulli switches
  // against the dense operator on Sym^4 (an independent construction).
  const covop::testing::Pendulum pendulum;
  const Matrix A3{{1.1, 0.3, 0.0}, {0.0, 0.8, 0.4}, {0.2, 0.0, 1.05}};
  const Matrix G3{{0.4, 0.1, -0.2}, {0.0, 0.7, 0.3}, {0.1, 0.05, 0.35}};
  for (const SwitchChain& chain : {SwitchChain::bernoulli(0.1), SwitchChain::markov(0.1, 0.6, 0.1 / 0.7)}) {
    for (const std::array<Matrix, 2>& F : {std::array<Matrix, 2>{pendulum.G, pendulum.A}, std::array<Matrix, 2>{G3, A3}}) {
      const FourthMomentGrowth g = fourth_moment_growth_exact(chain, F);
      ASSERT_TRUE(g.converged);
      EXPECT_NEAR(g.rho, dense_symmetric_fourth_rho(chain, F), kFourthMomentDense * g.rho);
      EXPECT_EQ(g.verdict, g.rho < 1 ? FourthMomentVerdict::kFinite : FourthMomentVerdict::kInfinite);
    }
  }
}

TEST(FourthMoment, SurrogateFailureIsNotInfinity) {
  // A sheared closed loop: ||F||_2 > 1 makes the surrogate rho(diag(||F_i||^4) T) >= 1,
  // while the exact operator's rho is below 1. F_ON = [[0.45, 1.8], [0, 0.4]] has spectral
  // radius 0.45 but ||F_ON||_2 ~ 1.9: the surrogate cannot see that the shear is transient.
  // With A = 1.05 I (commuting with everything) the exact rho is 0.95 0.45^4 + 0.05 1.05^4 = 0.0997.
  const Matrix G{{0.45, 1.8}, {0.0, 0.4}};
  const Matrix A = 1.05 * Matrix::Identity(2, 2);
  const SwitchChain chain = SwitchChain::bernoulli(0.05);
  const double surrogate = fourth_moment_growth(chain, {std::pow(G.operatorNorm(), 2), std::pow(A.operatorNorm(), 2)});
  EXPECT_GE(surrogate, 1.0);
  const FourthMomentGrowth g = fourth_moment_growth_exact(chain, {G, A});
  ASSERT_TRUE(g.converged);
  EXPECT_LT(g.rho, 1.0);
  EXPECT_EQ(g.verdict, FourthMomentVerdict::kFinite);
  EXPECT_NEAR(g.rho, dense_symmetric_fourth_rho(chain, {G, A}), kFourthMomentDense);
  EXPECT_NEAR(g.rho, 0.95 * std::pow(0.45, 4) + 0.05 * std::pow(1.05, 4), kFourthMomentIterative);
  // Too large a state: undetermined, never a verdict.
  const Matrix big = 0.5 * Matrix::Identity(kMaxFourthMomentDimension + 1, kMaxFourthMomentDimension + 1);
  EXPECT_EQ(fourth_moment_growth_exact(chain, {big, big}).verdict, FourthMomentVerdict::kUndetermined);
  // The names that simulate.json's fourth_moment.verdict carries.
  EXPECT_EQ(to_string(FourthMomentVerdict::kFinite), "finite");
  EXPECT_EQ(to_string(FourthMomentVerdict::kInfinite), "infinite");
  EXPECT_EQ(to_string(FourthMomentVerdict::kUndetermined), "undetermined");
}

// The estimators' names (simulate's --estimator, a batch's "estimator", simulate.json) both
// ways; another word is refused naming the field and the allowed names.
TEST(MonteCarloEstimatorNames, RoundTripAndRefusal) {
  const std::vector<std::string> names = {"plain", "conditional", "importance", "enumerate"};
  ASSERT_EQ(std::size(kMonteCarloEstimators), names.size());
  for (std::size_t i = 0; i < names.size(); ++i) {
    EXPECT_EQ(to_string(kMonteCarloEstimators[i]), names[i]);
    EXPECT_EQ(monte_carlo_estimator_from_string(names[i], "--estimator"), kMonteCarloEstimators[i]);
  }
  for (const std::string bad : {"magic", "Plain", "0", ""}) {
    try {
      monte_carlo_estimator_from_string(bad, "estimator");
      ADD_FAILURE() << bad;
    } catch (const InputError& e) {
      EXPECT_EQ(e.field(), "estimator");
      EXPECT_EQ(e.rule(), "unknown estimator '" + bad + "' (allowed: plain, conditional, importance, enumerate)");
    }
  }
}

TEST(Tilt, ValueTiltIsThePerronPairOfTheExactOperator) {
  // Z solves sum_j T_ij F_j^T Z_j F_j = rho Z_i up to its floor, and rho is the exact
  // operator's spectral radius (lyapunov/markov.hpp, an independent dense computation).
  const covop::testing::Pendulum loop;
  const SwitchChain chain = SwitchChain::markov(0.1, 0.6, 0.1 / 0.7);
  const VectorModeModel model = vector_mode_model(loop.A, loop.B, loop.L, Matrix::Identity(2, 2),
                                                  Matrix::Identity(2, 2), INFINITY, 0.0);
  const ValueTilt tilt = value_tilt(chain, model);
  EXPECT_NEAR(tilt.rho, spectral_radius(MarkovOperator(loop.A, loop.G, 0.1, 0.6)).value, kValueTilt * tilt.rho);
  for (int i = 0; i < 2; ++i) {
    Matrix image = Matrix::Zero(2, 2);
    for (int j = 0; j < 2; ++j) image += chain.transition(i, j) * model.F[j].transpose() * tilt.value[j] * model.F[j];
    // The floor 1e-6 (trace / n) I perturbs the eigen-equation by about that much.
    EXPECT_LE((image - tilt.rho * tilt.value[i]).norm(), kTiltFloorPerturbation * tilt.rho * tilt.value[i].norm()) << "mode " << i;
    EXPECT_GT(tilt.value[i].ldlt().vectorD().minCoeff(), 0.0);  // positive definite: every direction keeps mass
  }
  EXPECT_NEAR(tilt.initial[0] + tilt.initial[1], 1.0, kDistributionSum);
}

// rho(diag(a) T), the growth of E[prod a]: for i.i.d. switches (both rows of T the same
// law) it is sum_i pi_i a_i; for a Markov chain, the Perron root of the 2 x 2 matrix
// computed here by Eigen's eigensolver.
TEST(ProductGrowth, ClosedFormAndDenseEigenvalue) {
  SwitchChain iid;
  iid.off_after_on = iid.off_after_off = iid.initial_off = 0.3;
  EXPECT_NEAR(product_growth(iid, {0.16, 10.89}), 0.7 * 0.16 + 0.3 * 10.89, kGrowthRateClosedForm);
  SwitchChain bursty;
  bursty.off_after_on = 0.05;
  bursty.off_after_off = 0.6;
  bursty.initial_off = 0.1;
  const std::array<double, 2> a = {0.16, 10.89};
  Matrix M(2, 2);
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 2; ++j) M(i, j) = a[i] * bursty.transition(i, j);
  EXPECT_NEAR(product_growth(bursty, a), M.eigenvalues().cwiseAbs().maxCoeff(), kGrowthRateClosedForm);
  EXPECT_DOUBLE_EQ(fourth_moment_growth(bursty, a), product_growth(bursty, {a[0] * a[0], a[1] * a[1]}));
}

}  // namespace
}  // namespace covop::lyapunov
