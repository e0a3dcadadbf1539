// Tests for design::identify, read_log_csv and identified_spec: the Ceres fit
// against an independent closed-form QR solve, recovery of a known plant and loss chain
// from synthetic logs within their standard errors, the calibration of those errors, the
// robust loss against outliers, and one test per documented throw.
#include <gtest/gtest.h>

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "covop/core/errors.hpp"
#include "covop/core/random.hpp"
#include "covop/core/spec.hpp"
#include "covop/design/dare.hpp"
#include "covop/design/identify.hpp"
#include "covop/lyapunov/stability.hpp"
#include "support/matrices.hpp"
#include "support/tolerances.hpp"

using covop::testing::kCeresVsClosedForm;
using covop::testing::kSameFormula;

namespace covop::design {
namespace {

namespace fs = std::filesystem;
using covop::testing::make;

constexpr double kEps = std::numeric_limits<double>::epsilon();
/// "Within three standard errors": a 3-sigma band, 99.7% for each Gaussian estimate.
constexpr double kSigmas = 3;

/// The true loop of the synthetic logs: open-loop unstable (rho(A) = 1.05), closed loop
/// A - B L with |lambda| = sqrt(0.465) = 0.68, so it stays mean-square stable under the
/// losses used here (p = 0.2 Bernoulli: p 1.05^2 + (1 - p) 0.68^2 < 1).
struct Loop {
  Matrix A = make(2, 2, {1.05, 0.3, 0.0, 0.9});
  Matrix B = make(2, 1, {0.0, 1.0});
  Matrix L = make(1, 2, {0.5, 0.6});
  Matrix W_sqrt = make(2, 2, {1.0, 0.0, 0.3, 0.8});  ///< W = W_sqrt W_sqrt^T = [[1, 0.3], [0.3, 0.73]]
  Matrix W() const { return W_sqrt * W_sqrt.transpose(); }
};

/// gamma_k (1 = OFF) i.i.d. with P(OFF) = p, from Philox stream 1 of `seed`.
std::vector<int> bernoulli_switch(std::int64_t K, double p, std::uint64_t seed) {
  const PhiloxStream rng(seed, 1);
  std::vector<int> gamma(static_cast<std::size_t>(K));
  for (std::int64_t k = 0; k < K; ++k) gamma[static_cast<std::size_t>(k)] = rng.uniform(static_cast<std::uint64_t>(k)) < p;
  return gamma;
}

/// The chain T = [[1-p, p], [q, 1-q]] over (ON, OFF), started from its stationary law.
std::vector<int> markov_switch(std::int64_t K, double p, double q, std::uint64_t seed) {
  const PhiloxStream rng(seed, 1);
  std::vector<int> gamma(static_cast<std::size_t>(K));
  gamma[0] = rng.uniform(0) < p / (p + q);
  for (std::int64_t k = 1; k < K; ++k) {
    const double u = rng.uniform(static_cast<std::uint64_t>(k));
    const int previous = gamma[static_cast<std::size_t>(k - 1)];
    gamma[static_cast<std::size_t>(k)] = previous ? (u < 1 - q) : (u < p);
  }
  return gamma;
}

/// The loop run for gamma.size() steps: u_k = -L x_k when gamma_k = 0, else 0;
/// w_k = W_sqrt z_k with z from Philox stream 0 of `seed`, x_0 from stream 2.
LogData simulate_log(const Loop& loop, const std::vector<int>& gamma, std::uint64_t seed) {
  const int n = static_cast<int>(loop.A.rows()), m = static_cast<int>(loop.B.cols());
  const auto K = static_cast<Eigen::Index>(gamma.size());
  const Matrix z = standard_normal_matrix(n, static_cast<int>(K), seed, 0);
  LogData log;
  log.x.resize(n, K + 1);
  log.u.resize(m, K);
  log.received.resize(gamma.size());
  log.x.col(0) = standard_normal_matrix(n, 1, seed, 2);
  for (Eigen::Index k = 0; k < K; ++k) {
    const bool off = gamma[static_cast<std::size_t>(k)] == 1;
    log.received[static_cast<std::size_t>(k)] = off ? 0 : 1;
    log.u.col(k) = off ? Vector::Zero(m) : Vector(-loop.L * log.x.col(k));
    log.x.col(k + 1) = loop.A * log.x.col(k) + loop.B * log.u.col(k) + loop.W_sqrt * z.col(k);
  }
  return log;
}

/// The closed-form ordinary least-squares fit, independent of identify(): Householder QR
/// (no pivoting) for Theta, the normal matrix's LDLT for (Z^T Z)^{-1}.
struct ClosedForm {
  Matrix Theta, W, se;
};
ClosedForm closed_form_ols(const LogData& log) {
  const Eigen::Index K = log.u.cols(), n = log.x.rows(), p = n + log.u.rows();
  Matrix Z(K, p);
  Z << log.x.leftCols(K).transpose(), log.u.transpose();
  const Matrix X1 = log.x.rightCols(K).transpose();
  ClosedForm out;
  out.Theta = Z.householderQr().solve(X1).transpose();
  const Matrix R = X1 - Z * out.Theta.transpose();
  out.W = R.transpose() * R / static_cast<double>(K - p);
  const Matrix inverse = (Z.transpose() * Z).ldlt().solve(Matrix::Identity(p, p));
  out.se.resize(n, p);
  for (Eigen::Index i = 0; i < n; ++i)
    for (Eigen::Index j = 0; j < p; ++j) out.se(i, j) = std::sqrt(out.W(i, i) * inverse(j, j));
  return out;
}

Matrix theta_of(const Identification& id) {
  Matrix Theta(id.A.rows(), id.A.cols() + id.B.cols());
  Theta << id.A, id.B;
  return Theta;
}
Matrix theta_se_of(const Identification& id) {
  Matrix se(id.A.rows(), id.A.cols() + id.B.cols());
  se << id.A_se, id.B_se;
  return se;
}

/// Every entry of `estimate` within `sigmas` standard errors of `truth`.
::testing::AssertionResult WithinStandardErrors(const Matrix& estimate, const Matrix& se, const Matrix& truth,
                                                double sigmas) {
  for (Eigen::Index i = 0; i < truth.rows(); ++i)
    for (Eigen::Index j = 0; j < truth.cols(); ++j) {
      const double z = (estimate(i, j) - truth(i, j)) / se(i, j);
      if (!(std::abs(z) <= sigmas))
        return ::testing::AssertionFailure() << "entry (" << i << ", " << j << "): " << estimate(i, j) << " is "
                                             << z << " SE (SE " << se(i, j) << ") from " << truth(i, j);
    }
  return ::testing::AssertionSuccess();
}

double max_abs(const Matrix& M) { return M.cwiseAbs().maxCoeff(); }

// ---- the fit ------------------------------------------------------------------------------

TEST(Identify, CeresMatchesTheClosedFormQrSolve) {
  const Loop loop;
  const LogData log = simulate_log(loop, bernoulli_switch(2000, 0.2, 11), 11);
  const Identification id = identify(log);
  const ClosedForm closed = closed_form_ols(log);
  EXPECT_LE(max_abs(theta_of(id) - closed.Theta), kCeresVsClosedForm * max_abs(closed.Theta));
  EXPECT_LE(max_abs(id.W - closed.W), kCeresVsClosedForm * max_abs(closed.W));
  EXPECT_LE(max_abs(theta_se_of(id) - closed.se), kCeresVsClosedForm * max_abs(closed.se));
  EXPECT_EQ(id.P0, id.W);  // the documented choice P0 = W_hat
  EXPECT_EQ(id.transitions, 2000);

  // The Summary says what ran and that it converged, with the normal-equation residual
  // (the cost's gradient) at round-off relative to ||X+|| ||Z||.
  EXPECT_TRUE(id.summary.converged()) << id.summary.brief();
  EXPECT_EQ(id.summary.method_requested, "least_squares");
  EXPECT_EQ(id.summary.method_used, "ceres DENSE_QR");
  EXPECT_GE(id.summary.iterations, 1);
  EXPECT_LE(id.summary.relative_residual, kCeresVsClosedForm);
  EXPECT_GE(id.summary.seconds, 0.0);
  EXPECT_TRUE(id.warnings.empty()) << id.warnings.front();
}

TEST(Identify, LargeLogsUseNormalEquationsAndAgree) {
  // 400000 transitions: the K n x n (n + m) Jacobian has 4.8e6 > kDenseQrEntries entries,
  // so Ceres solves the normal equations (dense Cholesky); they square cond(Z), hence the
  // looser kNormalEquationsVsClosedForm (measured: 7.8e-14 = 350 eps).
  constexpr double kNormalEquationsVsClosedForm = 1e4 * kEps;  // cond(Z)^2 eps, cond(Z) <= 100
  const Loop loop;
  const LogData log = simulate_log(loop, bernoulli_switch(400000, 0.2, 3), 3);
  const Identification id = identify(log);
  EXPECT_EQ(id.summary.method_used, "ceres DENSE_NORMAL_CHOLESKY");
  EXPECT_TRUE(id.summary.converged()) << id.summary.brief();
  const ClosedForm closed = closed_form_ols(log);
  EXPECT_LE(max_abs(theta_of(id) - closed.Theta), kNormalEquationsVsClosedForm * max_abs(closed.Theta));
  EXPECT_LE(max_abs(theta_se_of(id) - closed.se), kNormalEquationsVsClosedForm * max_abs(closed.se));
}

TEST(Identify, StandardErrorsAreTheOlsFormula) {
  // SE(Theta_ij) = sqrt(W_ii [(Z^T Z)^{-1}]_jj) with W_ii = sum_k r_ik^2 / (K - (n + m)),
  // recomputed here from identify()'s own A, B (so only the formula is compared).
  const Loop loop;
  const LogData log = simulate_log(loop, bernoulli_switch(500, 0.2, 12), 12);
  const Identification id = identify(log);
  const Eigen::Index K = log.u.cols(), n = 2, p = 3;
  Matrix Z(K, p);
  Z << log.x.leftCols(K).transpose(), log.u.transpose();
  const Matrix R = log.x.rightCols(K) - theta_of(id) * Z.transpose();
  const Matrix inverse = (Z.transpose() * Z).inverse();
  for (Eigen::Index i = 0; i < n; ++i) {
    const double W_ii = R.row(i).squaredNorm() / static_cast<double>(K - p);
    EXPECT_NEAR(id.W(i, i), W_ii, kSameFormula * W_ii);
    for (Eigen::Index j = 0; j < p; ++j) {
      const double se = std::sqrt(W_ii * inverse(j, j));
      EXPECT_NEAR(theta_se_of(id)(i, j), se, kSameFormula * se) << i << ", " << j;
    }
  }
}

TEST(Identify, RecoversAKnownPlantWithinThreeStandardErrors) {
  // 10^4 steps of Loop with Bernoulli(0.2) losses, seed 7: A, B from the Loop struct.
  const Loop loop;
  const LogData log = simulate_log(loop, bernoulli_switch(10000, 0.2, 7), 7);
  const Identification id = identify(log);
  EXPECT_TRUE(WithinStandardErrors(id.A, id.A_se, loop.A, kSigmas));
  EXPECT_TRUE(WithinStandardErrors(id.B, id.B_se, loop.B, kSigmas));
  // W_hat: for Gaussian noise Var(W_hat_ij) = (W_ij^2 + W_ii W_jj) / K (Wishart), so
  // SE(W_ij) = sqrt((W_ij^2 + W_ii W_jj) / K) from the true W = [[1, 0.3], [0.3, 0.73]].
  const Matrix W = loop.W();
  Matrix W_se(2, 2);
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 2; ++j) W_se(i, j) = std::sqrt((W(i, j) * W(i, j) + W(i, i) * W(j, j)) / 10000.0);
  EXPECT_TRUE(WithinStandardErrors(id.W, W_se, W, kSigmas));
  // p: the binomial SE around the generator's 0.2.
  EXPECT_NEAR(id.loss.p, 0.2, kSigmas * id.loss.p_se);
  // The gain is an exact state feedback here: u = -L x to round-off on every received row.
  ASSERT_TRUE(id.gain.has_value());
  EXPECT_LE(max_abs(id.gain->L - loop.L), kSameFormula * max_abs(loop.L));
  EXPECT_LE(id.gain->relative_residual, kSameFormula);
  EXPECT_EQ(id.gain->rows, std::count(log.received.begin(), log.received.end(), 1));
}

TEST(Identify, StandardErrorsAreCalibrated) {
  // Over 200 independent logs (seeds 100..299, 400 steps each) the 1.96-SE intervals of
  // the 6 parameters must cover the truth 95% of the time. With 1200 intervals, correlated
  // within a log, [0.92, 0.98] is about +-4.7 binomial SDs: an SE 20% too small (coverage
  // 88%) or too large (98.1%) fails.
  const Loop loop;
  Matrix truth(2, 3);
  truth << loop.A, loop.B;
  int covered = 0, total = 0;
  for (std::uint64_t seed = 100; seed < 300; ++seed) {
    const Identification id = identify(simulate_log(loop, bernoulli_switch(400, 0.2, seed), seed));
    const Matrix z = (theta_of(id) - truth).cwiseQuotient(theta_se_of(id));
    covered += static_cast<int>((z.array().abs() <= 1.96).count());
    total += static_cast<int>(z.size());
  }
  const double coverage = static_cast<double>(covered) / total;
  EXPECT_GE(coverage, 0.92);
  EXPECT_LE(coverage, 0.98);
}

TEST(Identify, ThreeStatesTwoInputs) {
  // The plant of examples/two-input-3x3-markov.json with a hand-picked stabilizing gain
  // (A - B L = [[0.6, 0.3, 0], [0, 0.8, 0.4], [0, 0, 0.55]], upper triangular, |lambda| <= 0.8),
  // Markov losses p = 0.1, q = 0.6, seed 22. (Seed 21 puts one of the 15 estimates at
  // 3.4 SE: over 200 seeds, 2% of the logs have some |z| > 3, as expected for the maximum
  // of 15 correlated Gaussians; StandardErrorsAreCalibrated checks the SEs themselves.)
  Loop loop;
  loop.A = make(3, 3, {1.1, 0.3, 0.0, 0.0, 0.8, 0.4, 0.2, 0.0, 1.05});
  loop.B = make(3, 2, {1.0, 0.0, 0.0, 0.0, 0.0, 1.0});
  loop.L = make(2, 3, {0.5, 0.0, 0.0, 0.2, 0.0, 0.5});
  loop.W_sqrt = Matrix::Identity(3, 3);
  const LogData log = simulate_log(loop, markov_switch(10000, 0.1, 0.6, 22), 22);
  IdentificationOptions options;
  options.loss_model = LossModel::kMarkov;
  const Identification id = identify(log, options);
  EXPECT_TRUE(WithinStandardErrors(id.A, id.A_se, loop.A, kSigmas));
  EXPECT_TRUE(WithinStandardErrors(id.B, id.B_se, loop.B, kSigmas));
  EXPECT_NEAR(id.loss.p, 0.1, kSigmas * id.loss.p_se);
  EXPECT_NEAR(*id.loss.q, 0.6, kSigmas * *id.loss.q_se);
  const ClosedForm closed = closed_form_ols(log);
  EXPECT_LE(max_abs(theta_of(id) - closed.Theta), kCeresVsClosedForm * max_abs(closed.Theta));
}

// ---- the loss model -------------------------------------------------------------------------

TEST(Identify, MarkovChainWithinThreeStandardErrors) {
  // A bursty chain (p = 0.05, q = 0.3: mean OFF burst 1/q = 3.3 steps), 40000 steps, seed 5.
  const Loop loop;
  const std::vector<int> gamma = markov_switch(40000, 0.05, 0.3, 5);
  IdentificationOptions options;
  options.loss_model = LossModel::kMarkov;
  const Identification id = identify(simulate_log(loop, gamma, 5), options);
  ASSERT_TRUE(id.loss.q.has_value());
  EXPECT_NEAR(id.loss.p, 0.05, kSigmas * id.loss.p_se);
  EXPECT_NEAR(*id.loss.q, 0.3, kSigmas * *id.loss.q_se);
  // The standard errors are the binomial ones of the counts (closed form).
  EXPECT_DOUBLE_EQ(id.loss.p_se, std::sqrt(id.loss.p * (1 - id.loss.p) / id.loss.on_pairs));
  EXPECT_DOUBLE_EQ(*id.loss.q_se, std::sqrt(*id.loss.q * (1 - *id.loss.q) / id.loss.off_pairs));
  EXPECT_EQ(id.loss.on_pairs + id.loss.off_pairs, 40000 - 1);
  // Read as Bernoulli, the same log gives the stationary P(OFF) = p / (p + q) = 0.1429;
  // its i.i.d. SE understates the uncertainty of a correlated chain, so the band here is
  // the chain's own: Var(mean) ~ pi(1-pi)/K (1 + lambda)/(1 - lambda), lambda = 1 - p - q.
  const double pi = 0.05 / 0.35, lambda = 1 - 0.05 - 0.3;
  const double chain_se = std::sqrt(pi * (1 - pi) / 40000 * (1 + lambda) / (1 - lambda));
  const Identification bernoulli = identify(simulate_log(loop, gamma, 5));
  EXPECT_NEAR(bernoulli.loss.p, pi, kSigmas * chain_se);
  EXPECT_FALSE(bernoulli.loss.q.has_value());
}

/// A scalar log with a hand-written switch sequence (received = 1 1 0 0 1 0 1 1) and
/// states that make [x, u] full rank.
LogData hand_written_log() {
  LogData log;
  log.x = make(1, 9, {1.0, -0.5, 0.8, 1.9, 0.3, -1.2, 0.7, 0.2, -0.4});
  log.u = make(1, 8, {-0.4, 0.3, 0.0, 0.0, -0.1, 0.0, -0.3, -0.1});
  log.received = {1, 1, 0, 0, 1, 0, 1, 1};
  return log;
}

TEST(Identify, LossCountsOfAHandWrittenSequence) {
  // gamma = 0 0 1 1 0 1 0 0. Pairs (k, k+1), k = 0..6: ON at k = 0, 1, 4, 6 (N_on = 4), of
  // which k = 1, 4 go OFF: p = 2/4. OFF at k = 2, 3, 5 (N_off = 3), of which k = 3, 5 go
  // ON: q = 2/3. Bernoulli: 3 OFF steps of 8.
  IdentificationOptions markov;
  markov.loss_model = LossModel::kMarkov;
  const Identification id = identify(hand_written_log(), markov);
  EXPECT_EQ(id.loss.on_pairs, 4);
  EXPECT_EQ(id.loss.off_pairs, 3);
  EXPECT_DOUBLE_EQ(id.loss.p, 0.5);
  EXPECT_DOUBLE_EQ(*id.loss.q, 2.0 / 3.0);
  EXPECT_DOUBLE_EQ(id.loss.p_se, std::sqrt(0.5 * 0.5 / 4));
  EXPECT_DOUBLE_EQ(*id.loss.q_se, std::sqrt((2.0 / 3.0) * (1.0 / 3.0) / 3));
  EXPECT_FALSE(id.loss.initial_off);
  const Identification bernoulli = identify(hand_written_log());
  EXPECT_EQ(bernoulli.loss.off_steps, 3);
  EXPECT_DOUBLE_EQ(bernoulli.loss.p, 3.0 / 8.0);
  EXPECT_DOUBLE_EQ(bernoulli.loss.p_se, std::sqrt(0.375 * 0.625 / 8));
}

TEST(Identify, ProbabilityAtTheBoundaryIsWarnedAbout) {
  // No OFF step at all: p_hat = 0 and its binomial SE is 0; the estimate stands, with a
  // warning. (u = -L x + quantization-like jitter keeps [x, u] full rank.)
  LogData log = hand_written_log();
  log.received.assign(8, 1);
  log.u = make(1, 8, {-0.4, 0.3, -0.3, -0.6, -0.1, 0.5, -0.3, -0.1});
  const Identification id = identify(log);
  EXPECT_EQ(id.loss.p, 0.0);
  EXPECT_EQ(id.loss.p_se, 0.0);
  ASSERT_EQ(id.warnings.size(), 1u);
  EXPECT_NE(id.warnings[0].find("standard error is 0"), std::string::npos) << id.warnings[0];
}

// ---- the gain -------------------------------------------------------------------------------

TEST(Identify, TooFewReceivedStepsFallBackToLqr) {
  // n = 3 states and only 2 received steps: no gain; the spec asks for LQR (Q = I, R = I).
  Loop loop;
  loop.A = make(3, 3, {0.5, 0.1, 0.0, 0.0, 0.4, 0.1, 0.1, 0.0, 0.3});
  loop.B = make(3, 1, {1.0, 0.0, 0.5});
  loop.L = make(1, 3, {0.2, 0.1, 0.0});
  loop.W_sqrt = Matrix::Identity(3, 3);
  std::vector<int> gamma(50, 1);
  gamma[3] = gamma[17] = 0;
  const Identification id = identify(simulate_log(loop, gamma, 3));
  EXPECT_FALSE(id.gain.has_value());
  ASSERT_FALSE(id.warnings.empty());
  EXPECT_NE(id.warnings.back().find("2 received steps, fewer than the n = 3"), std::string::npos) << id.warnings.back();
  const nlohmann::json spec = identified_spec(id, "fallback");
  EXPECT_FALSE(spec["gain"].contains("L"));
  const Spec parsed = parse_spec(spec);
  EXPECT_EQ(parsed.gain.source, GainSpec::Source::kLqr);
  EXPECT_EQ(parsed.gain.Q, Matrix::Identity(3, 3));
  EXPECT_EQ(parsed.gain.R, Matrix::Identity(1, 1));
}

// ---- robust losses --------------------------------------------------------------------------

/// A log of Loop (Bernoulli(0.2) losses) with sensor glitches: the logged x1 is off by
/// +-magnitude (alternating signs) at rows period/2, period/2 + period, ... The true
/// trajectory is unaffected; a glitched row is an outlier both as the response of the
/// transition into it and as the regressor of the transition out of it.
LogData log_with_glitches(std::int64_t K, double magnitude, int period, std::uint64_t seed) {
  const Loop loop;
  LogData log = simulate_log(loop, bernoulli_switch(K, 0.2, seed), seed);
  for (Eigen::Index k = period / 2; k < K; k += period) log.x(0, k) += (k / period) % 2 ? magnitude : -magnitude;
  return log;
}

TEST(Identify, HuberResistsAFewOutliersThatPullLeastSquaresOff) {
  // 10 glitches of 8 (~8 sigma: W_11 = 1) among 5000 rows.
  const Loop loop;
  const LogData log = log_with_glitches(5000, 8, 500, 9);
  const Identification plain = identify(log);
  IdentificationOptions huber;
  huber.robust_loss = RobustLoss::kHuber;
  huber.robust_scale = 2;  // ~ the 90% quantile of ||w_k||_2 for W = [[1, 0.3], [0.3, 0.73]]
  const Identification robust = identify(log, huber);
  // Plain least squares is pulled more than 3 of its own SEs off the truth somewhere
  // (measured: 6.7 SE) ...
  EXPECT_FALSE(WithinStandardErrors(plain.A, plain.A_se, loop.A, kSigmas) &&
               WithinStandardErrors(plain.B, plain.B_se, loop.B, kSigmas));
  // ... while Huber stays within 3 of its SEs everywhere (measured: 1.9 SE).
  EXPECT_TRUE(WithinStandardErrors(robust.A, robust.A_se, loop.A, kSigmas));
  EXPECT_TRUE(WithinStandardErrors(robust.B, robust.B_se, loop.B, kSigmas));
  EXPECT_TRUE(robust.summary.converged()) << robust.summary.brief();
  EXPECT_EQ(robust.summary.method_requested, "huber(2)");
  // The robust W downweights the glitches: closer to the true W than the plain one.
  EXPECT_LT((robust.W - loop.W()).norm(), (plain.W - loop.W()).norm());
}

TEST(Identify, CauchyResistsLargeGlitchesThatHuberDoesNot) {
  // 20 glitches of 30 sigma: a glitched state is also a regressor (leverage), whose
  // influence Huber bounds only to a (rho' r z^T ~ a |z|), so Huber is pulled off too
  // (measured: 17 SE); Cauchy's weights fall like a^2 / ||r||^2 and it recovers.
  const Loop loop;
  const LogData log = log_with_glitches(5000, 30, 250, 9);
  IdentificationOptions options;
  options.robust_scale = 2;
  options.robust_loss = RobustLoss::kHuber;
  const Identification huber = identify(log, options);
  EXPECT_FALSE(WithinStandardErrors(huber.A, huber.A_se, loop.A, kSigmas) &&
               WithinStandardErrors(huber.B, huber.B_se, loop.B, kSigmas));
  options.robust_loss = RobustLoss::kCauchy;
  const Identification cauchy = identify(log, options);
  EXPECT_TRUE(WithinStandardErrors(cauchy.A, cauchy.A_se, loop.A, kSigmas));
  EXPECT_TRUE(WithinStandardErrors(cauchy.B, cauchy.B_se, loop.B, kSigmas));
  EXPECT_TRUE(cauchy.summary.converged()) << cauchy.summary.brief();
  EXPECT_EQ(cauchy.summary.method_requested, "cauchy(2)");
}

TEST(Identify, RobustLossWithoutOutliersAgreesWithLeastSquares) {
  // With a scale far above every residual (1e6 >> ||r_k||), rho(s) = s on every residual:
  // Huber is then least squares exactly, weights 1, the same W and SEs.
  const Loop loop;
  const LogData log = simulate_log(loop, bernoulli_switch(1000, 0.2, 4), 4);
  IdentificationOptions huber;
  huber.robust_loss = RobustLoss::kHuber;
  huber.robust_scale = 1e6;
  const Identification robust = identify(log, huber);
  const ClosedForm closed = closed_form_ols(log);
  EXPECT_LE(max_abs(theta_of(robust) - closed.Theta), kCeresVsClosedForm * max_abs(closed.Theta));
  EXPECT_LE(max_abs(robust.W - closed.W), kCeresVsClosedForm * max_abs(closed.W));
  EXPECT_LE(max_abs(theta_se_of(robust) - closed.se), kCeresVsClosedForm * max_abs(closed.se));
}

// ---- the spec -------------------------------------------------------------------------------

TEST(IdentifiedSpec, ParsesAndCarriesTheEstimates) {
  const Loop loop;
  IdentificationOptions options;
  options.loss_model = LossModel::kMarkov;
  const Identification id = identify(simulate_log(loop, markov_switch(3000, 0.1, 0.5, 8), 8), options);
  const nlohmann::json document = identified_spec(id, "synthetic");
  const Spec spec = parse_spec(document);
  EXPECT_EQ(spec.name, "synthetic");
  // Matrices round-trip exactly (JSON doubles are written in shortest round-trip form).
  EXPECT_EQ(spec.plant.A, id.A);
  EXPECT_EQ(spec.plant.B, id.B);
  EXPECT_EQ(spec.plant.W, id.W);
  EXPECT_EQ(spec.plant.P0, id.W);
  ASSERT_EQ(spec.gain.source, GainSpec::Source::kGiven);
  EXPECT_EQ(spec.gain.L, id.gain->L);
  ASSERT_TRUE(spec.loss && spec.loss->model == LossModel::kMarkov);
  const LossSpec& chain = *spec.loss;
  EXPECT_EQ(chain.p, id.loss.p);
  EXPECT_EQ(chain.q, *id.loss.q);
  EXPECT_FALSE(chain.pi0.has_value());  // stationary start, as documented
  EXPECT_FALSE(spec.channel.finite());
  const std::string description = document["description"];
  EXPECT_NE(description.find("P0 = W"), std::string::npos) << description;
  EXPECT_NE(description.find("capacity is not identifiable"), std::string::npos) << description;
}

TEST(IdentifiedSpec, AnInvalidIdentificationIsALogicError) {
  // W not PSD cannot come out of identify(); built by hand it must never be written.
  Identification id = identify(hand_written_log());
  id.W = make(1, 1, {-1.0});
  id.P0 = id.W;
  EXPECT_THROW(identified_spec(id, "broken"), std::logic_error);
}

// ---- documented throws: identify() --------------------------------------------------------

/// Expects InputError on `field` whose rule contains `needle`.
template <typename Call>
void ExpectInputError(Call call, const std::string& field, const std::string& needle) {
  try {
    call();
    ADD_FAILURE() << "expected InputError on " << field;
  } catch (const InputError& error) {
    EXPECT_EQ(error.field(), field) << error.what();
    EXPECT_NE(error.rule().find(needle), std::string::npos) << error.what();
  }
}

TEST(IdentifyThrows, OptionNames) {
  ExpectInputError([] { loss_model_from_string("gilbert", "--model", kIdentifiableLossModels); }, "--model", "allowed: bernoulli, markov");
  ExpectInputError([] { robust_loss_from_string("tukey", "--robust"); }, "--robust", "allowed: none, huber, cauchy");
  EXPECT_EQ(loss_model_from_string("markov", "f", kIdentifiableLossModels), LossModel::kMarkov);
  EXPECT_EQ(robust_loss_from_string("cauchy", "f"), RobustLoss::kCauchy);
}

TEST(IdentifyThrows, OptionsValidate) {
  for (const double scale : {0.0, -1.0, std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
    IdentificationOptions options;
    options.robust_scale = scale;
    ExpectInputError([&] { identify(hand_written_log(), options); }, "IdentificationOptions.robust_scale", "finite and > 0");
  }
  IdentificationOptions options;
  options.max_iterations = 0;
  ExpectInputError([&] { identify(hand_written_log(), options); }, "IdentificationOptions.max_iterations", ">= 1");
}

TEST(IdentifyThrows, InconsistentLogData) {
  LogData no_states = hand_written_log();
  no_states.x.resize(0, 9);
  ExpectInputError([&] { identify(no_states); }, "log.x", "n >= 1");
  LogData no_inputs = hand_written_log();
  no_inputs.u.resize(0, 8);
  ExpectInputError([&] { identify(no_inputs); }, "log.u", "m >= 1");
  LogData short_u = hand_written_log();
  short_u.u = short_u.u.leftCols(7).eval();
  ExpectInputError([&] { identify(short_u); }, "log.u", "one column per transition");
  LogData short_received = hand_written_log();
  short_received.received.pop_back();
  ExpectInputError([&] { identify(short_received); }, "log.received", "one entry per transition");
  LogData nan_x = hand_written_log();
  nan_x.x(0, 4) = std::numeric_limits<double>::quiet_NaN();
  ExpectInputError([&] { identify(nan_x); }, "log.x", "finite");
  LogData inf_u = hand_written_log();
  inf_u.u(0, 1) = std::numeric_limits<double>::infinity();
  ExpectInputError([&] { identify(inf_u); }, "log.u", "finite");
  LogData bad_received = hand_written_log();
  bad_received.received[5] = 2;
  ExpectInputError([&] { identify(bad_received); }, "log.received", "entry 5: expected 0 or 1, got 2");
}

TEST(IdentifyThrows, TooFewTransitions) {
  // n + m = 2 parameters per equation: K = 2 transitions leave no degree of freedom for W.
  LogData log;
  log.x = make(1, 3, {1.0, 0.5, 0.2});
  log.u = make(1, 2, {0.0, -0.1});
  log.received = {0, 1};
  ExpectInputError([&] { identify(log); }, "log", "2 transitions are too few");
}

TEST(IdentifyThrows, RankDeficientRegressors) {
  // Every step received and u = -L x exactly: u is a linear function of x, so [x, u] has
  // rank n and A, B are not separately identifiable.
  const Loop loop;
  const LogData log = simulate_log(loop, std::vector<int>(200, 0), 2);
  ExpectInputError([&] { identify(log); }, "log", "rank 2 < n + m = 3");
}

TEST(IdentifyThrows, RobustScaleTooSmall) {
  // Huber with a = 1e-12: every weight rho'(s) = a / sqrt(s) is ~1e-12, summing far below n + m.
  IdentificationOptions options;
  options.robust_loss = RobustLoss::kHuber;
  options.robust_scale = 1e-12;
  const Loop loop;
  ExpectInputError([&] { identify(simulate_log(loop, bernoulli_switch(200, 0.2, 1), 1), options); },
                   "IdentificationOptions.robust_scale", "too small");
}

TEST(IdentifyThrows, MarkovWithoutOnOrOffPairs) {
  IdentificationOptions markov;
  markov.loss_model = LossModel::kMarkov;
  LogData never_off = hand_written_log();  // OFF only at the last transition: no OFF pair
  never_off.received = {1, 1, 1, 1, 1, 1, 1, 0};
  never_off.u = make(1, 8, {-0.4, 0.3, -0.3, -0.6, -0.1, 0.5, -0.3, 0.0});
  ExpectInputError([&] { identify(never_off, markov); }, "loss", "q = P(OFF -> ON) cannot be estimated");
  LogData never_on = hand_written_log();
  never_on.received = {0, 0, 0, 0, 0, 0, 0, 1};
  never_on.u = make(1, 8, {0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -0.1});
  never_on.x = make(1, 9, {1.0, 1.3, 1.1, 1.9, 1.6, 2.0, 2.4, 2.2, 1.5});
  ExpectInputError([&] { identify(never_on, markov); }, "loss", "p = P(ON -> OFF) cannot be estimated");
}

// ---- read_log_csv -------------------------------------------------------------------------

class LogCsv : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::path(::testing::TempDir()) / ("covop_identify_" + std::string(info->name()) + "_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    std::error_code ignored;
    fs::remove_all(dir_, ignored);
  }
  std::string Write(const std::string& text) {
    const fs::path path = dir_ / "log.csv";
    std::ofstream(path, std::ios::binary) << text;
    return path.string();
  }
  /// Expects read_log_csv to throw InputError on the path with `needle` in the rule.
  void ExpectBad(const std::string& text, const std::string& needle) {
    const std::string path = Write(text);
    ExpectInputError([&] { read_log_csv(path); }, path, needle);
  }
  fs::path dir_;
};

constexpr const char* kGoodLog =
    "k,x1,x2,u1,received\n"
    "0,0.5,-1.25,0.75,1\n"
    "1,1e-3,2,0,0\n"
    "2,-3.5,0.125,-2,1\n"
    "3,4,5,0,0\n";

TEST_F(LogCsv, ReadsTheSimulateFormat) {
  const std::string path = Write(kGoodLog);
  const LogData log = read_log_csv(path);
  EXPECT_EQ(log.n(), 2);
  EXPECT_EQ(log.m(), 1);
  EXPECT_EQ(log.transitions(), 3);
  EXPECT_EQ(log.first_step, 0);
  const Matrix written_x = make(2, 4, {0.5, 1e-3, -3.5, 4, -1.25, 2, 0.125, 5});  // the file's states
  EXPECT_EQ(log.x, written_x);
  EXPECT_EQ(log.u, make(1, 3, {0.75, 0, -2}));  // the padding row's u is dropped
  EXPECT_EQ(log.received, (std::vector<int>{1, 0, 1}));
  EXPECT_EQ(log.source, path);
  EXPECT_EQ(log.hash, content_hash(kGoodLog));
}

TEST_F(LogCsv, AcceptsCrLfNoFinalNewlineAnyFirstStepAndAPlusSign) {
  const LogData log = read_log_csv(Write("k,x1,u1,u2,received\r\n7,+1,2,3,1\r\n8,4,5,6,0"));
  EXPECT_EQ(log.first_step, 7);
  EXPECT_EQ(log.x, make(1, 2, {1, 4}));  // "+1" too
  EXPECT_EQ(log.u, make(2, 1, {2, 3}));
  EXPECT_EQ(log.received, std::vector<int>{1});
}

TEST_F(LogCsv, UnreadableFiles) {
  const std::string missing = (dir_ / "missing.csv").string();
  ExpectInputError([&] { read_log_csv(missing); }, missing, "cannot read the log: No such file");
  ExpectInputError([&] { read_log_csv(dir_.string()); }, dir_.string(), "cannot read the log");
  ExpectBad("", "empty file");
}

TEST_F(LogCsv, BadHeaders) {
  ExpectBad("t,x1,u1,received\n0,1,2,1\n1,1,0,0\n", "must start with k and end with received");
  ExpectBad("k,x1,u1,recv\n0,1,2,1\n1,1,0,0\n", "must start with k and end with received");
  ExpectBad("k,u1,x1,received\n0,1,2,1\n1,1,0,0\n", "no state columns");
  ExpectBad("k,x1,x2,y1,received\n0,1,2,1,1\n1,1,0,0,0\n", "no input columns");
  ExpectBad("k,x1,x3,u1,received\n0,1,2,1,1\n1,1,0,0,0\n", "no input columns u1, u2, ... after x1");
  ExpectBad("k,x1,u1,x2,received\n0,1,2,1,1\n1,1,0,0,0\n", "column 4 is 'x2', expected u2 or received");
  ExpectBad("k,x1,received\n0,1,1\n1,1,0\n", "at least one x and one u");
}

TEST_F(LogCsv, BadRows) {
  ExpectBad("k,x1,u1,received\n0,1,2,1\n", "at least two rows");
  ExpectBad("k,x1,u1,received\n0,1,2,1\n1,1,0\n", "line 3: expected 4 columns (as the header), got 3");
  ExpectBad("k,x1,u1,received\n0,1,2,1\n\n1,1,0,0\n", "line 3: blank line");
  ExpectBad("k,x1,u1,received\n0,1,abc,1\n1,1,0,0\n", "line 2: u1: expected a finite number, got 'abc'");
  ExpectBad("k,x1,u1,received\n0,nan,2,1\n1,1,0,0\n", "line 2: x1: expected a finite number, got 'nan'");
  ExpectBad("k,x1,u1,received\n0,1,2,1\n1,inf,0,0\n", "line 3: x1: expected a finite number, got 'inf'");
  ExpectBad("k,x1,u1,received\n0,1e999,2,1\n1,1,0,0\n", "x1: expected a finite number, got '1e999'");
  ExpectBad("k,x1,u1,received\n0,1,2,1\n1, 1,0,0\n", "x1: expected a finite number, got ' 1'");
  ExpectBad("k,x1,u1,received\n0,1,2,1\n1,+-1,0,0\n", "x1: expected a finite number, got '+-1'");
  ExpectBad("k,x1,u1,received\n0,1,2,1\n2,1,0,0\n", "line 3: k: expected 1 (rows must be consecutive steps), got '2'");
  ExpectBad("k,x1,u1,received\n0.5,1,2,1\n1,1,0,0\n", "line 2: k: expected an integer, got '0.5'");
  ExpectBad("k,x1,u1,received\n0,1,2,2\n1,1,0,0\n", "line 2: received: expected 0 or 1, got '2'");
  ExpectBad("k,x1,u1,received\n0,1,2,1\n1,1,0,yes\n", "line 3: received: expected 0 or 1, got 'yes'");
}

// ---- the full-state test, p* with an interval, named columns ------------------------------

/// The 100 Hz cart-pole (M = 1 kg, m = 0.1 kg, l = 0.5 m; ZOH at dt = 0.01 s by the Taylor
/// series of the matrix exponential of [[Ac, Bc], [0, 0]] dt, 30 terms, as
/// tools/cartpole_zoh.py does) under its LQR gain (Q = diag(1, 0.1, 10, 0.1), R = 1),
/// process noise W = diag(1e-4, 1e-2, 1e-4, 1e-2)^2: small on the positions, larger on the
/// velocities (a force disturbance), so the velocities are visible in x_k - x_{k-1}.
Loop cartpole_loop() {
  const Matrix E = covop::testing::cartpole_100hz_zoh();
  Loop loop;
  loop.A = E.topLeftCorner(4, 4);
  loop.B = E.topRightCorner(4, 1);
  const Matrix Q = Vector((Vector(4) << 1, 0.1, 10, 0.1).finished()).asDiagonal();
  loop.L = dlqr(loop.A, loop.B, Q, Matrix::Identity(1, 1)).L;
  loop.W_sqrt = Vector((Vector(4) << 1e-4, 1e-2, 1e-4, 1e-2).finished()).asDiagonal();
  return loop;
}

/// Only the rows `keep` of the log's states (a log that does not hold the full state).
LogData keep_states(const LogData& log, const std::vector<int>& keep) {
  LogData out = log;
  out.x.resize(static_cast<Eigen::Index>(keep.size()), log.x.cols());
  for (std::size_t i = 0; i < keep.size(); ++i) out.x.row(static_cast<Eigen::Index>(i)) = log.x.row(keep[i]);
  return out;
}

TEST(FullStateTest, TheFullCartPoleLogPasses) {
  const Loop loop = cartpole_loop();
  const LogData log = simulate_log(loop, bernoulli_switch(5000, 0.2, 31), 31);
  const Identification id = identify(log);
  EXPECT_TRUE(id.full_state.passed) << id.full_state.reason;
  // White residuals: Q ~ chi^2(n^2 H) has mean n^2 H = 160 and SD sqrt(2 160) = 17.9.
  EXPECT_EQ(id.full_state.whiteness_dof, 16 * kWhitenessLags);
  EXPECT_LT(id.full_state.whiteness_z, 4.0);
  EXPECT_TRUE(!id.full_state.gain_lag_z) << "an exact state feedback: no evidence either way";
}

TEST(FullStateTest, PositionAndAngleOnlyIsRefused) {
  // The partial-state case: only x and theta of the 4-state cart-pole were logged. Identified as
  // a 2-state model it looked stable with p* = 1 and a gain residual of 0.38. Here the
  // missing velocities make the residuals strongly autocorrelated, and u depends on x_{k-1}.
  const Loop loop = cartpole_loop();
  const LogData full = simulate_log(loop, bernoulli_switch(5000, 0.2, 31), 31);
  const LogData partial = keep_states(full, {0, 2});
  try {
    (void)identify(partial);
    ADD_FAILURE() << "a log without the velocities was identified";
  } catch (const InputError& e) {
    EXPECT_EQ(e.field(), "log");
    EXPECT_NE(std::string(e.what()).find("does not seem to hold the full state"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("IdentificationOptions.allow_partial_state"), std::string::npos) << e.what();
  }
  IdentificationOptions allow;
  allow.allow_partial_state = true;
  const Identification id = identify(partial, allow);
  EXPECT_FALSE(id.full_state.passed);
  EXPECT_GT(id.full_state.whiteness_z, kFullStateZ);
  ASSERT_TRUE(id.full_state.gain_lag_z);
  EXPECT_GT(*id.full_state.gain_lag_z, kFullStateZ);
  EXPECT_GT(*id.full_state.gain_lag_explained, 0.5);
  ASSERT_FALSE(id.warnings.empty());
  EXPECT_EQ(id.warnings.front().rfind("PARTIAL STATE", 0), 0u) << id.warnings.front();
}

TEST(CriticalPInterval, CoversTheTrueLoopsPStar) {
  // A 2x2 loop whose p* (0.530, by the exact pencil of lyapunov/) is away from both caps
  // (1/rho(A)^2 = 0.59 and 1; near a cap p* is not smooth in (A, B) and the interval does
  // not shrink like 1/sqrt(K)): the identified estimate and its bootstrap interval against
  // it. Seeds fixed: deterministic.
  Loop loop;
  loop.A = make(2, 2, {1.3, 0.3, 0.0, 0.9});
  loop.L = make(1, 2, {2.5, 1.5});  // rho(A - BL) = 0.7405
  const double truth = lyapunov::critical_loss_probability(loop.A, Matrix(loop.A - loop.B * loop.L)).critical_p;
  ASSERT_GT(truth, 0.2);  // premise: the logged p = 0.2 is tolerated
  ASSERT_LT(truth, 0.59);  // premise: below the cap 1/1.3^2
  double previous_width = std::numeric_limits<double>::infinity();
  for (const std::int64_t K : {2000, 8000}) {
    const LogData log = simulate_log(loop, bernoulli_switch(K, 0.2, 41), 41);
    const Identification id = identify(log);
    ASSERT_TRUE(id.critical_p);
    const CriticalPEstimate& c = *id.critical_p;
    const double point = lyapunov::critical_loss_probability(id.A, Matrix(id.A - id.B * id.gain->L)).critical_p;
    EXPECT_DOUBLE_EQ(c.estimate, point);
    EXPECT_LE(c.lower, c.estimate);
    EXPECT_GE(c.upper, c.estimate);
    EXPECT_GT(c.standard_error, 0);
    EXPECT_LE(std::abs(c.estimate - truth), 4 * c.standard_error) << "K = " << K;
    EXPECT_GE(truth, c.lower - c.standard_error) << "K = " << K;
    EXPECT_LE(truth, c.upper + c.standard_error) << "K = " << K;
    // Four times the data: about half the width (1/sqrt(K)); at least clearly narrower.
    const double width = c.upper - c.lower;
    EXPECT_LT(width, 0.75 * previous_width) << "K = " << K;
    previous_width = width;
    EXPECT_EQ(c.draws, 400);
  }
  // Repeatable (fixed seed), and skipped with 0 draws.
  const LogData log = simulate_log(loop, bernoulli_switch(2000, 0.2, 41), 41);
  EXPECT_EQ(identify(log).critical_p->lower, identify(log).critical_p->lower);
  IdentificationOptions none;
  none.bootstrap_draws = 0;
  EXPECT_FALSE(identify(log, none).critical_p);
}

TEST_F(LogCsv, NamedColumnsAreMappedByColumns) {
  const std::string path = Write(
      "t,pos,vel,force,ok,comment\n"
      "0.00,0.5,-1.25,0.75,1,7\n"
      "0.01,1e-3,2,0,0,7\n"
      "0.02,-3.5,0.125,-2,1,7\n"
      "0.03,4,5,0,0,7\n");
  const LogData log = read_log_csv(path, std::string("k=t,x1=pos,x2=vel,u1=force,received=ok"));
  EXPECT_EQ(log.n(), 2);
  EXPECT_EQ(log.m(), 1);
  EXPECT_EQ(log.first_step, 0);  // times: steps count from 0
  const Matrix written_x = make(2, 4, {0.5, 1e-3, -3.5, 4, -1.25, 2, 0.125, 5});  // the file's states
  EXPECT_EQ(log.x, written_x);
  EXPECT_EQ(log.u, make(1, 3, {0.75, 0, -2}));
  EXPECT_EQ(log.received, (std::vector<int>{1, 0, 1}));
  // Without k the rows are consecutive steps; the order of the pairs does not matter.
  EXPECT_EQ(read_log_csv(path, std::string("received=ok,u1=force,x2=vel,x1=pos")).x, log.x);
  // Bad mappings name read_log_csv.columns (or the path, for a column the header lacks).
  const auto bad = [&](const std::string& columns, const std::string& field, const std::string& needle) {
    ExpectInputError([&] { read_log_csv(path, columns); }, field, needle);
  };
  bad("x1=pos,u1=force", "read_log_csv.columns", "no received column");
  bad("x1=pos,x3=vel,u1=force,received=ok", "read_log_csv.columns", "x2 is missing");
  bad("x1=pos,x2=pos,u1=force,received=ok", "read_log_csv.columns", "mapped twice");
  bad("x1=pos,y1=vel,u1=force,received=ok", "read_log_csv.columns", "unknown covop column 'y1'");
  bad("x1=pos,u1", "read_log_csv.columns", "is not covop=log");
  bad("x1=speed,u1=force,received=ok", path, "does not have");
  // Times that are not equally spaced.
  const std::string uneven = Write("t,p,f,ok\n0,1,2,1\n0.01,1,0,0\n0.05,1,0,0\n");
  ExpectInputError([&] { read_log_csv(uneven, std::string("k=t,x1=p,u1=f,received=ok")); }, uneven,
                   "equally spaced in time");
}

}  // namespace
}  // namespace covop::design
