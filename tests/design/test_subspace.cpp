// Tests for design::identify_output, read_output_log_csv and identified_output_spec: a
// simulated 3-state, one-input, one-output plant identified from 20000 samples of y and
// u, in open loop (white input) and in closed loop (LQR on the Kalman predictor's
// estimate plus a white dither). The realization is only defined up to a change of
// basis, so it is compared through basis-free quantities: the Markov parameters
// C A^{k-1} B and the eigenvalues of A (within three of the standard errors the
// identification reports), the innovation covariance (against the true steady-state
// Kalman predictor's C P C^T + V), and the Kalman gain and innovation covariance that the
// identified (A, C, W, V) imply (against the identified K and Sigma). Then one test per
// documented throw, the CSV reader and the written spec.
#include <gtest/gtest.h>

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <complex>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include "covop/core/errors.hpp"
#include "covop/core/linalg.hpp"
#include "covop/core/random.hpp"
#include "covop/core/spec.hpp"
#include "covop/design/dare.hpp"
#include "covop/design/subspace.hpp"
#include "support/matrices.hpp"

namespace covop::design {
namespace {

namespace fs = std::filesystem;
using covop::testing::make;

/// "Within three standard errors": a 3-sigma band, 99.7% for each Gaussian estimate.
constexpr double kSigmas = 3;
/// Samples per simulated log.
constexpr int kSamples = 20000;

/// The true plant: A = T diag(0.9, [[0.7, 0.3], [-0.3, 0.7]]) T^{-1} (eigenvalues 0.9 and
/// 0.7 +- 0.3i, in a non-diagonal basis), B, C generic (controllable, observable),
/// W = 0.1 I, V = 0.05.
struct TruePlant {
  Matrix A, B, C, W, V;
  Matrix P, K, Sigma;  ///< the steady-state Kalman predictor: P, K = A P C^T Sigma^{-1}, Sigma = C P C^T + V
  TruePlant() {
    const Matrix A0 = make(3, 3, {0.9, 0, 0, 0, 0.7, 0.3, 0, -0.3, 0.7});
    const Matrix T = make(3, 3, {1, 0.5, 0, 0.2, 1, 0.3, 0, -0.4, 1});
    A = T * A0 * T.inverse();
    B = make(3, 1, {1, 0.5, -0.3});
    C = make(1, 3, {1, 0, 0.5});
    W = 0.1 * Matrix::Identity(3, 3);
    V = make(1, 1, {0.05});
    // The predictor Riccati equation, iterated from P = W (a contraction here: rho(A) = 0.9,
    // so 2000 steps reach round-off).
    P = W;
    for (int i = 0; i < 2000; ++i) {
      const Matrix S = C * P * C.transpose() + V;
      P = A * P * A.transpose() + W - A * P * C.transpose() * S.inverse() * C * P * A.transpose();
      P = 0.5 * (P + P.transpose()).eval();
    }
    Sigma = C * P * C.transpose() + V;
    K = A * P * C.transpose() * Sigma.inverse();
  }
  Matrix markov(int k) const {  ///< C A^{k-1} B
    Matrix power = Matrix::Identity(3, 3);
    for (int i = 1; i < k; ++i) power = power * A;
    return C * power * B;
  }
};

const TruePlant& truth() {
  static const TruePlant plant;
  return plant;
}

/// kSamples of the plant from x_0 = 0: w = sqrt(W) z (Philox stream 0 of `seed`),
/// v = sqrt(V) z (stream 1), and the white N(0, 1) signal r (stream 2) as u in open loop;
/// in closed loop u_k = -L xhat_k + r_k, L the LQR gain (Q = I, R = 1) and xhat the true
/// steady-state Kalman predictor, so u depends on past outputs.
OutputLogData simulate(bool closed_loop, std::uint64_t seed, int samples = kSamples) {
  const TruePlant& plant = truth();
  const Matrix w = std::sqrt(0.1) * standard_normal_matrix(3, samples, seed, 0);
  const Matrix v = std::sqrt(0.05) * standard_normal_matrix(1, samples, seed, 1);
  const Matrix r = standard_normal_matrix(1, samples, seed, 2);
  const Matrix L = dlqr(plant.A, plant.B, Matrix::Identity(3, 3), Matrix::Identity(1, 1)).L;
  OutputLogData log;
  log.y.resize(1, samples);
  log.u.resize(1, samples);
  Vector x = Vector::Zero(3), xhat = Vector::Zero(3);
  for (int k = 0; k < samples; ++k) {
    log.y.col(k) = plant.C * x + v.col(k);
    log.u.col(k) = closed_loop ? Vector(-L * xhat + r.col(k)) : Vector(r.col(k));
    xhat = plant.A * xhat + plant.B * log.u.col(k) + plant.K * (log.y.col(k) - plant.C * xhat);
    x = plant.A * x + plant.B * log.u.col(k) + w.col(k);
  }
  return log;
}

struct Case {
  OutputIdentification id;
  double seconds = 0;
};

Case identify_case(bool closed_loop) {
  OutputIdentificationOptions options;
  options.order = 3;
  const OutputLogData log = simulate(closed_loop, closed_loop ? 22 : 21);
  const auto start = std::chrono::steady_clock::now();
  Case c{identify_output(log, options), 0};
  c.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return c;
}

const Case& open_loop() {
  static const Case c = identify_case(false);
  return c;
}
const Case& closed_loop() {
  static const Case c = identify_case(true);
  return c;
}

/// max over k = 1..8 of |h_k - h_k^true| / SE(h_k); fails when any is above kSigmas.
::testing::AssertionResult MarkovWithinStandardErrors(const OutputIdentification& id, double& worst) {
  worst = 0;
  if (id.markov_parameters.size() < 8) return ::testing::AssertionFailure() << "fewer than 8 Markov parameters";
  for (int k = 1; k <= 8; ++k) {
    const MarkovParameter& h = id.markov_parameters[static_cast<std::size_t>(k - 1)];
    if (h.k != k) return ::testing::AssertionFailure() << "parameter " << k - 1 << " has k = " << h.k;
    const double se = h.standard_error(0, 0), error = h.value(0, 0) - truth().markov(k)(0, 0);
    if (!(se > 0)) return ::testing::AssertionFailure() << "h_" << k << ": SE " << se;
    worst = std::max(worst, std::abs(error) / se);
    if (!(std::abs(error) <= kSigmas * se))
      return ::testing::AssertionFailure() << "h_" << k << " = " << h.value(0, 0) << " is " << error / se
                                           << " SE (SE " << se << ") from the true " << truth().markov(k)(0, 0);
  }
  return ::testing::AssertionSuccess();
}

/// Each true eigenvalue against the nearest identified one, real and imaginary parts
/// within kSigmas of their delta-method SEs.
::testing::AssertionResult EigenvaluesWithinStandardErrors(const OutputIdentification& id, double& worst) {
  const std::vector<std::complex<double>> truth_values = {{0.9, 0}, {0.7, 0.3}, {0.7, -0.3}};
  worst = 0;
  if (id.eigenvalues.size() != 3 || id.eigenvalue_standard_errors.size() != 3)
    return ::testing::AssertionFailure() << "expected 3 eigenvalues";
  for (const auto lambda : truth_values) {
    std::size_t best = 0;
    for (std::size_t i = 1; i < 3; ++i)
      if (std::abs(id.eigenvalues[i] - lambda) < std::abs(id.eigenvalues[best] - lambda)) best = i;
    const auto error = id.eigenvalues[best] - lambda;
    const auto se = id.eigenvalue_standard_errors[best];
    if (!(se.real() > 0)) return ::testing::AssertionFailure() << "SE(Re) " << se.real();
    worst = std::max(worst, std::abs(error.real()) / se.real());
    if (lambda.imag() != 0) worst = std::max(worst, std::abs(error.imag()) / se.imag());
    if (!(std::abs(error.real()) <= kSigmas * se.real()) ||
        (lambda.imag() != 0 && !(std::abs(error.imag()) <= kSigmas * se.imag())))
      return ::testing::AssertionFailure() << "eigenvalue " << id.eigenvalues[best] << " vs the true " << lambda
                                           << ": error " << error << ", SE " << se;
  }
  return ::testing::AssertionSuccess();
}

TEST(Subspace, OpenLoopMarkovParametersWithinThreeStandardErrors) {
  const OutputIdentification& id = open_loop().id;
  EXPECT_EQ(id.order, 3);
  EXPECT_EQ(id.samples, kSamples);
  ASSERT_EQ(id.markov_parameters.size(), 10u);  // the default horizon H = 10
  double worst = 0;
  EXPECT_TRUE(MarkovWithinStandardErrors(id, worst));
  std::printf("open loop: f = %d, max |h_k - h_k^true| / SE over k = 1..8: %.3g, SE(h_1) = %.3g, %.3f s\n",
              id.past_window, worst, id.markov_parameters[0].standard_error(0, 0), open_loop().seconds);
  // The SEs are not vacuous: SE(h_1) against |h_1| = |C B| = 0.85 (the truth, computed).
  EXPECT_LT(id.markov_parameters[0].standard_error(0, 0), 0.05 * std::abs(truth().markov(1)(0, 0)));
}

TEST(Subspace, OpenLoopEigenvaluesWithinThreeStandardErrors) {
  double worst = 0;
  EXPECT_TRUE(EigenvaluesWithinStandardErrors(open_loop().id, worst));
  std::printf("open loop: max eigenvalue error / SE: %.3g\n", worst);
}

TEST(Subspace, ClosedLoopMarkovParametersAndEigenvaluesWithinThreeStandardErrors) {
  const OutputIdentification& id = closed_loop().id;
  double worst = 0;
  EXPECT_TRUE(MarkovWithinStandardErrors(id, worst));
  std::printf("closed loop: f = %d, max |h_k - h_k^true| / SE over k = 1..8: %.3g, %.3f s\n", id.past_window, worst,
              closed_loop().seconds);
  EXPECT_TRUE(EigenvaluesWithinStandardErrors(id, worst));
  std::printf("closed loop: max eigenvalue error / SE: %.3g\n", worst);
}

/// The innovation covariance against the true steady-state C P C^T + V: a sample variance
/// of N Gaussian innovations has relative SE sqrt(2 / N) = 1.0 % at N = 20000; 4 % is
/// 4 SE (the VARX's finite window adds a bias of order rho(A - K C)^f, far below that).
TEST(Subspace, InnovationCovarianceMatchesTheTrueKalmanPredictor) {
  const double relative_se = std::sqrt(2.0 / kSamples);
  for (const Case* c : {&open_loop(), &closed_loop()}) {
    const double sigma = c->id.innovation_covariance(0, 0), expected = truth().Sigma(0, 0);
    std::printf("innovation covariance %.6g vs the true %.6g (%.2f %%)\n", sigma, expected,
                100 * (sigma - expected) / expected);
    EXPECT_NEAR(sigma, expected, 4 * relative_se * expected);
  }
}

/// W, V are one consistent choice: the model (A, C, W, V) must reproduce the identified
/// innovation form. Two checks, both on numbers computed here from the reported matrices:
///  * the residuals of the identified predictor (gain K) are white under (W, V): their
///    model autocorrelations rho_j = C_j / C_0, j = 1..J, with P = Abar P Abar^T + W + K V K^T
///    (summed here as a series), C_0 = C P C^T + V, C_j = C Abar^j P C^T - C Abar^{j-1} K V,
///    are within 3 Bartlett standard errors 1 / sqrt(N'') of zero (N'' >= 3N/4: the fit
///    drops at most N/4 rows of burn-in), i.e. indistinguishable from the white
///    innovations of the identified model;
///  * the steady-state Kalman predictor of (A, C, W, V) (the dual DARE) has innovation
///    covariance within 4 % (4 SE of a sample variance, sqrt(2 / N) = 1 %) of the
///    identified Sigma, and gain K within 20 % of the identified K: the ALS target's
///    sampling noise (lags 1..J, each ~ Sigma / sqrt(N'')) moves the gain it implies; measured
///    8.5 % (open loop) and 6.7 % (closed loop) on these seeds.
TEST(Subspace, NoiseCovariancesReproduceTheInnovationForm) {
  const double bartlett = 1 / std::sqrt(0.75 * kSamples);
  for (const Case* c : {&open_loop(), &closed_loop()}) {
    const OutputIdentification& id = c->id;
    EXPECT_FALSE(id.noise_identifiable);  // 7 unknowns (6 in W, 1 in V), 4 identifiable numbers (K, Sigma)
    EXPECT_EQ(id.als_unknowns, 7);
    EXPECT_LT(id.als_rank, 7);
    EXPECT_TRUE(std::any_of(id.warnings.begin(), id.warnings.end(), [](const std::string& w) {
      return w.find("one consistent choice") != std::string::npos;
    }));
    ASSERT_TRUE(is_positive_semidefinite(id.W));
    ASSERT_GT(id.V(0, 0), 0);

    const Matrix Abar = id.A - id.K * id.C;
    const Matrix Q = id.W + id.K * id.V * id.K.transpose();
    Matrix P = Matrix::Zero(3, 3), term = Q;
    for (int i = 0; i < 3000; ++i) P += term, term = Abar * term * Abar.transpose();  // rho(Abar) < 1
    const double C0 = (id.C * P * id.C.transpose() + id.V)(0, 0);
    double worst = 0;
    Matrix power = Matrix::Identity(3, 3);  // Abar^{j-1}
    for (int j = 1; j <= id.als_lags; ++j) {
      const double Cj = (id.C * power * (Abar * P * id.C.transpose() - id.K * id.V))(0, 0);
      worst = std::max(worst, std::abs(Cj / C0));
      power = Abar * power;
    }
    EXPECT_LE(worst, kSigmas * bartlett);

    const DareResult dual = dare(id.A.transpose(), id.C.transpose(), id.W, id.V);
    const Matrix K = dual.L.transpose();
    const Matrix Sigma = id.C * dual.S * id.C.transpose() + id.V;
    const double k_error = (K - id.K).norm() / id.K.norm();
    const double s_error = std::abs(Sigma(0, 0) - id.innovation_covariance(0, 0)) / id.innovation_covariance(0, 0);
    std::printf("ALS: max |rho_j| = %.3g (3 SE = %.3g), ||K(W, V) - K|| / ||K|| = %.3g, |Sigma(W, V) - Sigma| / "
                "Sigma = %.3g, misfit %.3g, rank %d\n",
                worst, kSigmas * bartlett, k_error, s_error, id.als_relative_misfit, id.als_rank);
    EXPECT_LT(s_error, 4 * std::sqrt(2.0 / kSamples));
    EXPECT_LT(k_error, 0.2);
    EXPECT_TRUE(id.summary.converged()) << id.summary.brief();
    EXPECT_EQ(id.summary.method_used,
              "subspace (VARX + Ho–Kalman) for A, B, C, K; autocovariance least squares by Ceres for W, V");
  }
}

TEST(Subspace, DefaultOrderAndWindow) {
  // No order given: the Hankel singular-value rule; no window given: AIC over [3, 30]
  // (f_max = min(30, 20000 / (10 * 2)) = 30).
  const OutputIdentification id = identify_output(simulate(false, 21));
  EXPECT_FALSE(id.order_given);
  EXPECT_FALSE(id.past_given);
  EXPECT_EQ(id.past_scan.size(), 28u);  // f = 3..30
  EXPECT_GE(id.past_window, 3);
  EXPECT_LE(id.past_window, 30);
  std::printf("default: f = %d, n = %d, threshold %.3g, singular values %.3g %.3g %.3g %.3g\n", id.past_window,
              id.order, id.order_threshold, id.hankel_singular_values(0), id.hankel_singular_values(1),
              id.hankel_singular_values(2), id.hankel_singular_values(3));
  EXPECT_EQ(id.order, 3);
}

TEST(Subspace, NoExcitationIsNotIdentifiable) {
  OutputLogData log = simulate(false, 21, 4000);
  log.u.setZero();
  try {
    identify_output(log);
    FAIL() << "expected InputError";
  } catch (const InputError& error) {
    EXPECT_EQ(error.field(), "log");
    EXPECT_NE(std::string(error.what()).find("not identifiable"), std::string::npos) << error.what();
  }
}

/// The InputError's field, or "" when nothing (or something else) was thrown.
std::string thrown_field(const OutputLogData& log, const OutputIdentificationOptions& options = {}) {
  try {
    identify_output(log, options);
  } catch (const InputError& error) {
    return error.field();
  } catch (...) {
    return "other";
  }
  return "";
}

TEST(Subspace, BadInputsNameTheField) {
  const OutputLogData good = simulate(false, 21, 4000);
  OutputLogData log = good;
  log.y(0, 5) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(thrown_field(log), "log.y");
  log = good;
  log.u(0, 7) = std::numeric_limits<double>::infinity();
  EXPECT_EQ(thrown_field(log), "log.u");
  log = good;
  log.u = Matrix::Zero(1, 100);
  EXPECT_EQ(thrown_field(log), "log.u");
  log = good;
  log.received = std::vector<int>(10, 1);
  EXPECT_EQ(thrown_field(log), "log.received");
  log.received = std::vector<int>(4000, 2);
  EXPECT_EQ(thrown_field(log), "log.received");
  // Too few rows: the default window needs N >= 10 (m + p) f_min = 60 (f_min = 3).
  log = good;
  log.y = good.y.leftCols(50);
  log.u = good.u.leftCols(50);
  EXPECT_EQ(thrown_field(log), "log");
  OutputIdentificationOptions options;
  options.order = 0;
  EXPECT_EQ(thrown_field(good, options), "OutputIdentificationOptions.order");
  options.order = 3;
  options.past = 4;  // order 3 with p = 1 needs f >= 2 ceil(3 / 1) + 1 = 7
  EXPECT_EQ(thrown_field(good, options), "OutputIdentificationOptions.past");
  options = {};
  options.past = 2;
  EXPECT_EQ(thrown_field(good, options), "OutputIdentificationOptions.past");
  options.past = 3;  // r = 2 block rows: at most (r - 1) p = 1 state, order 2 needs f >= 5
  options.order = 2;
  EXPECT_EQ(thrown_field(good, options), "OutputIdentificationOptions.past");
  options = {};
  options.markov_horizon = 0;
  EXPECT_EQ(thrown_field(good, options), "OutputIdentificationOptions.markov_horizon");
  options = {};
  options.max_iterations = 0;
  EXPECT_EQ(thrown_field(good, options), "OutputIdentificationOptions.max_iterations");
}

class SubspaceCsv : public ::testing::Test {
 protected:
  void SetUp() override {
    folder_ = fs::path(::testing::TempDir()) / ("covop_subspace_" + std::to_string(::getpid()));
    fs::create_directories(folder_);
  }
  void TearDown() override { fs::remove_all(folder_); }
  std::string write(const std::string& name, const std::string& text) {
    const fs::path path = folder_ / name;
    std::ofstream(path) << text;
    return path.string();
  }
  fs::path folder_;
};

TEST_F(SubspaceCsv, ReadsOutputLogsWithAndWithoutReceived) {
  const std::string with = write("with.csv", "k,y1,y2,u1,received\n3,1.5,2,0.25,1\n4,-1,0.5,1e-3,0\n5,0,0,0,1\n");
  EXPECT_TRUE(is_output_log_csv(with));
  const OutputLogData log = read_output_log_csv(with);
  EXPECT_EQ(log.p(), 2);
  EXPECT_EQ(log.m(), 1);
  EXPECT_EQ(log.samples(), 3);  // every row is a sample
  EXPECT_EQ(log.first_step, 3);
  EXPECT_EQ(log.y(1, 1), 0.5);
  const double written_u = 1e-3;  // the second row's u1, as the file writes it
  EXPECT_EQ(log.u(0, 1), written_u);
  ASSERT_TRUE(log.received);
  EXPECT_EQ(*log.received, (std::vector<int>{1, 0, 1}));
  EXPECT_FALSE(log.hash.empty());

  const std::string without = write("without.csv", "k,y1,u1,u2\n0,1,2,3\n1,4,5,6\n");
  const OutputLogData plain = read_output_log_csv(without);
  EXPECT_FALSE(plain.received);
  EXPECT_EQ(plain.m(), 2);
  EXPECT_EQ(plain.u(1, 1), 6);

  const std::string state = write("state.csv", "k,x1,u1,received\n0,1,2,1\n1,2,3,0\n");
  EXPECT_FALSE(is_output_log_csv(state));
  EXPECT_FALSE(is_output_log_csv((folder_ / "missing.csv").string()));

  // --columns with y roles, received optional.
  const std::string own = write("own.csv", "t,angle,force\n0,1,2\n1,3,4\n");
  const std::string mapping = "k=t,y1=angle,u1=force";
  EXPECT_TRUE(is_output_log_csv(own, mapping));
  const OutputLogData mapped = read_output_log_csv(own, mapping);
  EXPECT_EQ(mapped.y(0, 1), 3);
  EXPECT_EQ(mapped.u(0, 1), 4);
  EXPECT_FALSE(mapped.received);
}

TEST_F(SubspaceCsv, BadOutputLogsNameThePath) {
  const auto field = [](const std::string& path, const std::optional<std::string>& columns = std::nullopt) {
    try {
      read_output_log_csv(path, columns);
    } catch (const InputError& error) {
      return error.field();
    }
    return std::string();
  };
  const std::string no_u = write("no_u.csv", "k,y1\n0,1\n1,2\n");
  EXPECT_EQ(field(no_u), no_u);
  const std::string one_row = write("one.csv", "k,y1,u1\n0,1,2\n");
  EXPECT_EQ(field(one_row), one_row);
  const std::string bad_received = write("bad.csv", "k,y1,u1,received\n0,1,2,1\n1,2,3,7\n");
  EXPECT_EQ(field(bad_received), bad_received);
  const std::string gap = write("gap.csv", "k,y1,u1\n0,1,2\n2,2,3\n");
  EXPECT_EQ(field(gap), gap);
  const std::string own = write("own.csv", "t,angle,force\n0,1,2\n1,3,4\n");
  EXPECT_EQ(field(own, "k=t,y2=angle,u1=force"), "read_log_csv.columns");  // y1 missing
}

TEST(Subspace, LossFromTheReceivedColumnAndTheSpec) {
  OutputLogData log = simulate(false, 21, 4000);
  // received_k = 0 on every fifth step: p = P(OFF) = 800 / 4000 = 0.2 exactly.
  std::vector<int> received(4000, 1);
  for (std::size_t k = 0; k < received.size(); k += 5) received[k] = 0;
  log.received = received;
  OutputIdentificationOptions options;
  options.order = 3;
  const OutputIdentification id = identify_output(log, options);
  EXPECT_TRUE(id.loss_estimated);
  EXPECT_EQ(id.loss.model, LossModel::kBernoulli);
  EXPECT_DOUBLE_EQ(id.loss.p, 0.2);
  EXPECT_EQ(id.loss.off_steps, 800);

  const nlohmann::json spec = identified_output_spec(id, "subspace-test");
  const Spec parsed = parse_spec(spec);
  EXPECT_EQ(parsed.plant.C.rows(), 1);
  EXPECT_EQ(parsed.plant.C.cols(), 3);
  ASSERT_TRUE(parsed.estimator);
  EXPECT_EQ(parsed.estimator->type, EstimatorSpec::Type::kKalman);
  EXPECT_EQ(parsed.gain.source, GainSpec::Source::kLqr);
  ASSERT_TRUE(parsed.loss);
  EXPECT_EQ(spec["loss"]["p"], 0.2);
  EXPECT_EQ(spec["channel"]["capacity_bits"], "inf");

  // Without a received column: no loss estimated, a lossless link in the spec, and a warning.
  log.received.reset();
  const OutputIdentification lossless = identify_output(log, options);
  EXPECT_FALSE(lossless.loss_estimated);
  EXPECT_EQ(identified_output_spec(lossless, "lossless")["loss"]["p"], 0.0);
  EXPECT_TRUE(std::any_of(lossless.warnings.begin(), lossless.warnings.end(), [](const std::string& w) {
    return w.find("no received column") != std::string::npos;
  }));
}

}  // namespace
}  // namespace covop::design
