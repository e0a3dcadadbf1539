// End-to-end tests of `covop design`: every objective run as a user would run
// it (apps/cli_runner.hpp), with the designed gain re-checked here, independently of
// covop's libraries, by dense Kronecker computations on the 2x2 plants.
// Reference numbers carry their provenance next to them: a closed form
// (B^+ A, Elia's single-input limit 1/prod|lambda_u|^2, the scalar loop's
// (1 - c^2)/(alpha^2 - c^2)), or the and the public reference values.
// Every run's stdout is checked for NaN by the runner.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <Eigen/Eigenvalues>

#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "apps/cli_runner.hpp"
#include "covop/core/version.hpp"
#include "support/tolerances.hpp"

using covop::testing::kBelowRequired;
using covop::testing::kClosedForm;
using covop::testing::kConstraintSlackNorm;
using covop::testing::kConstraintSlackP;
using covop::testing::kDeadbeatGain;
using covop::testing::kEliaLimitReached;
using covop::testing::kKroneckerCost;
using covop::testing::kQuoted12Digits;
using covop::testing::kRhoAtCritical;
using covop::testing::kSameComputation;
using covop::testing::kScalarOptimum;
using covop::testing::kSvd;

namespace covop {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using cli_test::CliFixture;
using cli_test::ErrorObject;
using cli_test::Example;
using cli_test::Near;
using cli_test::NearMatrix;
using cli_test::ReadFile;
using cli_test::RunResult;
using covop::testing::kCartPoleEigenvalues;
using covop::testing::kConstraintSlack;
using covop::testing::kCostBoundSlack;
using covop::testing::kCriticalRootResidual;
using covop::testing::kDenseCostCheck;
using covop::testing::kIllConditionedResidual;
using covop::testing::kNearlyMarginalTimeConstant;
using covop::testing::kNotNearlyMarginal;
using covop::testing::kTimeConstantSeconds;
using covop::testing::kTimeConstantSteps;
using covop::testing::kTinyCriticalRelative;

constexpr double kEps = std::numeric_limits<double>::epsilon();

// Pendulum (examples/pendulum-2x2.json): A = [[1.2, 1], [0, 1.1]], B = [[0], [1]].
/// Elia (2005), one input: sup_L p*(L) = 1/prod|lambda_u(A)|^2 = 1/(1.2 * 1.1)^2.
constexpr double kPendulumElia = 1 / ((1.2 * 1.1) * (1.2 * 1.1));  // = 0.573921028466483
/// 1/rho(A)^2 = 1/1.2^2: the bound for any number of inputs.
constexpr double kPendulumUpperBound = 1 / (1.2 * 1.2);
/// p* of the spec's LQR gain (Q = I, R = 1), the public reference value (test_cli.cpp).
constexpr double kPendulumLqrCriticalP = 0.413218139362;
/// The plain DARE gain (Q = I, R = 1), the public reference value (test_dare.cpp, test_cli.cpp).
const std::vector<std::vector<double>> kPendulumDareGain = {{0.669990468761, 1.497029855453}};

// The paper's scalar loop (examples/paper-bernoulli-scalar.json): alpha = 3.3, b = 1, l = 2.9.
constexpr double kAlpha = 3.3;
constexpr double kSpecClosedLoop = 3.3 - 2.9;  // c = alpha - b l = 0.4

// ---- independent dense computations ------------------------------------------------------

Eigen::MatrixXd ToMatrix(const json& rows) {
  if (rows.is_number()) return Eigen::MatrixXd::Constant(1, 1, rows.get<double>());
  Eigen::MatrixXd M(rows.size(), rows[0].size());
  for (std::size_t i = 0; i < rows.size(); ++i)
    for (std::size_t j = 0; j < rows[i].size(); ++j) M(i, j) = rows[i][j].get<double>();
  return M;
}

Eigen::MatrixXd Kron(const Eigen::MatrixXd& X, const Eigen::MatrixXd& Y) {
  Eigen::MatrixXd K(X.rows() * Y.rows(), X.cols() * Y.cols());
  for (int i = 0; i < X.rows(); ++i)
    for (int j = 0; j < X.cols(); ++j) K.block(i * Y.rows(), j * Y.cols(), Y.rows(), Y.cols()) = X(i, j) * Y;
  return K;
}

/// rho(p A (x) A + (1 - p) G (x) G): the Bernoulli covariance operator as a dense matrix.
double DenseRho(const Eigen::MatrixXd& A, const Eigen::MatrixXd& G, double p) {
  const Eigen::MatrixXd K = p * Kron(A, A) + (1 - p) * Kron(G, G);
  return K.eigenvalues().cwiseAbs().maxCoeff();
}

/// The average LQ cost per step under Bernoulli losses (riccati.hpp's J): with
/// P = p A P A^T + (1 - p) G P G^T + W (one dense Kronecker solve) and the switch
/// independent of x_k, J = tr((Q + (1 - p) L^T R L) P).
double DenseCost(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, const Eigen::MatrixXd& Q,
                 const Eigen::MatrixXd& R, const Eigen::MatrixXd& W, const Eigen::MatrixXd& L, double p) {
  const int n = static_cast<int>(A.rows());
  const Eigen::MatrixXd G = A - B * L;
  const Eigen::MatrixXd K = Eigen::MatrixXd::Identity(n * n, n * n) - p * Kron(A, A) - (1 - p) * Kron(G, G);
  const Eigen::VectorXd w = Eigen::Map<const Eigen::VectorXd>(W.data(), n * n);
  const Eigen::VectorXd x = K.partialPivLu().solve(w);
  const Eigen::MatrixXd P = Eigen::Map<const Eigen::MatrixXd>(x.data(), n, n);
  return ((Q + (1 - p) * L.transpose() * R * L) * P).trace();
}

double SpectralNorm(const Eigen::MatrixXd& M) { return Eigen::JacobiSVD<Eigen::MatrixXd>(M).singularValues()(0); }

const Eigen::MatrixXd kPendulumA = (Eigen::MatrixXd(2, 2) << 1.2, 1.0, 0.0, 1.1).finished();
const Eigen::MatrixXd kPendulumB = (Eigen::MatrixXd(2, 1) << 0.0, 1.0).finished();
const Eigen::MatrixXd kI2 = Eigen::MatrixXd::Identity(2, 2);
const Eigen::MatrixXd kR1 = Eigen::MatrixXd::Identity(1, 1);

/// "fnv1a64:<16 hex digits>" of the bytes (FNV-1a 64, docs/cli.md's spec_hash).
std::string Fnv1a64(const std::string& bytes) {
  std::uint64_t h = 0xcbf29ce484222325ULL;
  for (const unsigned char c : bytes) {
    h ^= c;
    h *= 0x100000001b3ULL;
  }
  char hex[17];
  std::snprintf(hex, sizeof hex, "%016llx", static_cast<unsigned long long>(h));
  return std::string("fnv1a64:") + hex;
}

/// The provenance every JSON output carries (docs/cli.md).
void ExpectProvenance(const json& j, const std::string& spec_path) {
  ASSERT_TRUE(j.is_object());
  EXPECT_EQ(j["covop_version"], kVersion);
  EXPECT_EQ(j["command"], "design");
  EXPECT_EQ(j["spec_hash"], Fnv1a64(ReadFile(spec_path)));
  EXPECT_EQ(j["spec_path"], spec_path);
  EXPECT_TRUE(j["name"].is_string() || j["name"].is_null()) << j["name"];
}

/// A gain in JSON: an m x n array of finite numbers.
::testing::AssertionResult FiniteGain(const json& L, std::size_t m, std::size_t n) {
  if (!L.is_array() || L.size() != m) return ::testing::AssertionFailure() << "not " << m << " rows: " << L.dump();
  for (const auto& row : L) {
    if (!row.is_array() || row.size() != n) return ::testing::AssertionFailure() << "bad row: " << L.dump();
    for (const auto& v : row)
      if (!v.is_number() || !std::isfinite(v.get<double>())) return ::testing::AssertionFailure() << L.dump();
  }
  return ::testing::AssertionSuccess();
}

/// The start called `name` in summary.starts, or null.
json StartNamed(const json& j, const std::string& name) {
  for (const auto& s : j["summary"]["starts"])
    if (s["name"] == name) return s;
  return nullptr;
}

/// Checks the summary's shape: a termination string, starts listed, a winner among them.
void ExpectConvergedSummary(const json& j) {
  const json& s = j["summary"];
  ASSERT_TRUE(s.is_object()) << j.dump(2);
  EXPECT_EQ(s["termination"], "converged") << s.dump(2);
  ASSERT_TRUE(s["winner"].is_string()) << s.dump(2);
  EXPECT_FALSE(StartNamed(j, s["winner"]).is_null()) << "the winner is not among the starts: " << s.dump(2);
  ASSERT_TRUE(s["starts"].is_array());
  EXPECT_EQ(s["starts_tried"], s["starts"].size());
  EXPECT_TRUE(s["evaluations"].is_number_integer());
  EXPECT_TRUE(s["seconds"].is_number());
}

const std::string kPendulum = COVOP_EXAMPLES_DIR "/pendulum-2x2.json";
const std::string kScalar = COVOP_EXAMPLES_DIR "/paper-bernoulli-scalar.json";
const std::string kMarkov = COVOP_EXAMPLES_DIR "/two-input-3x3-markov.json";

/// A plant with a spectral-norm-feasible gain: B = [1; 0.2], v = [-0.2; 1]/sqrt(1.04) spans
/// range(B)^perp, so min_L ||A - BL||_2 = ||A^T v|| = ||[0.06, 0.5]||/sqrt(1.04) = 0.4938 < 0.55.
constexpr const char* kNormFeasibleSpec = R"({
  "name": "norm-feasible-2x2",
  "plant": {"A": [[1.2, 0.5], [0.3, 0.6]], "B": [[1], [0.2]], "W": [[1, 0], [0, 1]], "P0": [[1, 0], [0, 1]]},
  "gain": {"lqr": {"Q": [[1, 0], [0, 1]], "R": [[1]]}},
  "loss": {"model": "bernoulli", "p": 0.1}
})";

class DesignCli : public CliFixture {};

// ---- min-norm -----------------------------------------------------------------------------

TEST_F(DesignCli, MinNormPendulumClosedForm) {
  const json j = RunJson({"design", kPendulum, "--objective", "min-norm", "--json"});
  ExpectProvenance(j, kPendulum);
  EXPECT_EQ(j["objective"], "min-norm");
  EXPECT_EQ(j["found"], true);
  // B^+ = [0 1] (B = e_2): L = B^+ A = the second row of A = [0, 1.1].
  EXPECT_TRUE(NearMatrix(j["gain"]["L"], {{0.0, 1.1}}, kClosedForm));
  // (I - BB^+) A = [[1.2, 1], [0, 0]]: its norm sqrt(1.2^2 + 1^2) = sqrt(2.44) = 1.562049935181.
  EXPECT_TRUE(Near(j["closed_loop_spectral_norm"], std::sqrt(2.44), kClosedForm));
  EXPECT_TRUE(Near(j["closed_loop_spectral_norm"], 1.562049935181, kQuoted12Digits));
  EXPECT_TRUE(Near(j["min_spectral_norm"], std::sqrt(2.44), kClosedForm));
  EXPECT_EQ(j["spectral_norm_feasible"], false);  // 1.562 >= 1
  ExpectConvergedSummary(j);
  EXPECT_EQ(j["summary"]["winner"], "pseudo-inverse");
  // Independent: ||A - B L||_2 of the printed gain by a 2x2 SVD.
  EXPECT_TRUE(Near(j["closed_loop_spectral_norm"], SpectralNorm(kPendulumA - kPendulumB * ToMatrix(j["gain"]["L"])), kSvd));

  // The human report says plainly that no gain has ||A - BL||_2 < 1.
  const RunResult text = Run({"design", kPendulum, "--objective", "min-norm"});
  EXPECT_EQ(text.exit_code, 0) << text.err;
  EXPECT_NE(text.out.find("no gain has ||A - BL||_2 < 1"), std::string::npos) << text.out;
}

TEST_F(DesignCli, MinNormFeasiblePlantSaysFeasible) {
  const std::string spec = WriteSpec("feasible.json", kNormFeasibleSpec);
  const json j = RunJson({"design", spec, "--objective", "min-norm", "--json"});
  ExpectProvenance(j, spec);
  // ||[0.06, 0.5]|| / sqrt(1.04) (kNormFeasibleSpec's comment).
  const double expected = std::hypot(0.06, 0.5) / std::sqrt(1.04);
  EXPECT_TRUE(Near(j["closed_loop_spectral_norm"], expected, kClosedForm));
  EXPECT_EQ(j["spectral_norm_feasible"], true);
  // L = B^+ A = B^T A / (B^T B) = [1.2 + 0.06, 0.5 + 0.12] / 1.04.
  EXPECT_TRUE(NearMatrix(j["gain"]["L"], {{1.26 / 1.04, 0.62 / 1.04}}, kClosedForm));
  const RunResult text = Run({"design", spec, "--objective", "min-norm"});
  EXPECT_EQ(text.exit_code, 0) << text.err;
  EXPECT_NE(text.out.find("spectral-norm-feasible gains exist"), std::string::npos) << text.out;
}

// ---- max-loss-tolerance ---------------------------------------------------------------------

// The gain at Elia's limit is nearly marginal (rho(A - BL) ~ 0.99): the usable-gain
// constraints are relaxed here (--margin 0, --cost-factor 1e300) to test that the optimiser
// still gets there; MaxLossToleranceCartPoleReturnsAUsableGain tests the defaults.
TEST_F(DesignCli, MaxLossTolerancePendulumReachesEliasLimit) {
  const std::string written = (work_ / "designed.json").string();
  const json j = RunJson({"design", kPendulum, "--objective", "max-loss-tolerance", "--json", "--write-spec", written,
                          "--margin", "0", "--cost-factor", "1e300"});
  ExpectProvenance(j, kPendulum);
  EXPECT_EQ(j["objective"], "max-loss-tolerance");
  EXPECT_EQ(j["found"], true);
  ASSERT_TRUE(FiniteGain(j["gain"]["L"], 1, 2));
  // Elia (2005), one input: sup p* = 1/(1.2 * 1.1)^2 = 0.573921028466; the design must reach it to 1e-6.
  EXPECT_TRUE(Near(j["critical_p_exact"], kPendulumElia, kEliaLimitReached));
  ASSERT_TRUE(j["critical_p_exact"].is_number());
  EXPECT_LE(j["critical_p_exact"].get<double>(), kPendulumElia + kClosedForm) << "above the supremum";
  EXPECT_TRUE(Near(j["limits"]["critical_p_single_input"], kPendulumElia, kClosedForm));
  EXPECT_TRUE(Near(j["limits"]["critical_p_single_input"], 0.573921028466483, kQuoted12Digits));
  EXPECT_TRUE(Near(j["limits"]["critical_p_upper_bound"], kPendulumUpperBound, kClosedForm));
  EXPECT_TRUE(j["limits"]["critical_p_riccati"].is_null()) << "bracketed only for several inputs";
  EXPECT_TRUE(j["markov_region_area"].is_null()) << "Bernoulli spec";

  ExpectConvergedSummary(j);
  EXPECT_GE(j["summary"]["starts_tried"].get<int>(), 3);
  // The "spec gain" start is the spec's LQR gain: p* = 0.413218139362 (the public reference,
  // also in test_cli.cpp's Pendulum2x2ReferenceValues).
  const json spec_start = StartNamed(j, "spec gain");
  ASSERT_TRUE(spec_start.is_object()) << j["summary"].dump(2);
  EXPECT_TRUE(NearMatrix(spec_start["initial_gain"], kPendulumDareGain, kQuoted12Digits));
  EXPECT_TRUE(Near(spec_start["initial_value"], kPendulumLqrCriticalP, kQuoted12Digits));
  // No start ends worse than it began (the optimiser keeps the better of start and result).
  for (const auto& s : j["summary"]["starts"]) {
    ASSERT_TRUE(s["initial_value"].is_number() && s["final_value"].is_number()) << s.dump();
    EXPECT_GE(s["final_value"].get<double>(), s["initial_value"].get<double>()) << s.dump();
  }

  // Independent check of p*: the 4x4 Kronecker matrix of the printed gain has rho = 1 at
  // p*, and rho < 1 below it.
  const Eigen::MatrixXd G = kPendulumA - kPendulumB * ToMatrix(j["gain"]["L"]);
  const double p_star = j["critical_p_exact"].get<double>();
  EXPECT_NEAR(DenseRho(kPendulumA, G, p_star), 1.0, kRhoAtCritical);
  for (const double s : {0.0, 0.25 * p_star, 0.5 * p_star, 0.75 * p_star, 0.999 * p_star})
    EXPECT_LT(DenseRho(kPendulumA, G, s), 1.0) << "at p = " << s;
  EXPECT_TRUE(Near(j["closed_loop_spectral_norm"], SpectralNorm(G), kSvd));

  // --write-spec: the spec with gain.L, and `covop analyze` on it gives the same exact p*.
  EXPECT_EQ(j["spec_written"], written);
  EXPECT_EQ(WorkFiles(), (std::set<std::string>{"designed.json"})) << "no temporary left";
  const json document = json::parse(ReadFile(written));
  EXPECT_EQ(document["gain"], (json{{"L", j["gain"]["L"]}}));
  EXPECT_EQ(document["plant"], json::parse(ReadFile(kPendulum))["plant"]);
  EXPECT_NE(document["description"].get<std::string>().find("covop design --objective max-loss-tolerance"),
            std::string::npos);
  const json analyzed = RunJson({"analyze", written, "--json"});
  EXPECT_EQ(analyzed["gain"]["source"], "given");
  EXPECT_EQ(analyzed["gain"]["L"], j["gain"]["L"]);  // the gain round-trips exactly
  EXPECT_TRUE(Near(analyzed["bernoulli"]["critical_p_exact"], p_star, kSameComputation));

  // The text report runs too (NaN-checked by Run) and names the limit.
  const RunResult text = Run({"design", kPendulum, "--objective", "max-loss-tolerance"});
  EXPECT_EQ(text.exit_code, 0) << text.err;
  EXPECT_NE(text.out.find("one input: sup p*"), std::string::npos) << text.out;
}

TEST_F(DesignCli, MaxLossToleranceScalarIsDeadbeat) {
  const json j = RunJson({"design", kScalar, "--objective", "max-loss-tolerance", "--json"});
  ExpectProvenance(j, kScalar);
  EXPECT_EQ(j["found"], true);
  // Scalar: p*(l) = (1 - c^2)/(alpha^2 - c^2), c = alpha - l, largest at c = 0: 1/alpha^2.
  EXPECT_TRUE(Near(j["critical_p_exact"], 1 / (kAlpha * kAlpha), kScalarOptimum));
  EXPECT_TRUE(Near(j["critical_p_exact"], 0.0918273645546, kScalarOptimum));
  EXPECT_TRUE(Near(j["limits"]["critical_p_single_input"], 1 / (kAlpha * kAlpha), kClosedForm));
  // The deadbeat gain l = alpha / b = 3.3.
  EXPECT_TRUE(NearMatrix(j["gain"]["L"], {{kAlpha}}, kDeadbeatGain));
  ExpectConvergedSummary(j);
  // The spec's l = 2.9 (c = 0.4): (1 - 0.16)/(10.89 - 0.16) = 0.0782851817335.
  const json spec_start = StartNamed(j, "spec gain");
  ASSERT_TRUE(spec_start.is_object()) << j["summary"].dump(2);
  const double c2 = kSpecClosedLoop * kSpecClosedLoop;
  EXPECT_TRUE(Near(spec_start["initial_value"], (1 - c2) / (kAlpha * kAlpha - c2), kClosedForm));
  EXPECT_TRUE(Near(spec_start["initial_value"], 0.0782851817335, kQuoted12Digits));
}

TEST_F(DesignCli, MaxLossToleranceMarkovReportsTheRegionArea) {
  const json j = RunJson({"design", kMarkov, "--objective", "max-loss-tolerance", "--json"});
  ExpectProvenance(j, kMarkov);
  EXPECT_EQ(j["found"], true);
  ASSERT_TRUE(FiniteGain(j["gain"]["L"], 2, 3));  // two inputs, three states
  ASSERT_TRUE(j["markov_region_area"].is_number()) << j.dump(2);
  EXPECT_GT(j["markov_region_area"].get<double>(), 0.0);
  EXPECT_LE(j["markov_region_area"].get<double>(), 1.0);  // a subset of the unit square
  ASSERT_TRUE(j["critical_p_exact"].is_number()) << j.dump(2);
  EXPECT_GE(j["critical_p_exact"].get<double>(), 0.0);
  EXPECT_LE(j["critical_p_exact"].get<double>(), 1.0);
  EXPECT_TRUE(j["limits"]["critical_p_single_input"].is_null()) << "two inputs: Elia's formula is for one";
  EXPECT_TRUE(j["limits"]["critical_p_upper_bound"].is_number());
  EXPECT_EQ(j["loss"], (json{{"model", "markov"}, {"p", 0.1}, {"q", 0.6}}));  // the spec's chain
  ExpectConvergedSummary(j);
  // The designed gain's area is at least that of every start (it is the best of them).
  for (const auto& s : j["summary"]["starts"]) {
    if (s["final_value"].is_number()) {
      EXPECT_LE(s["final_value"].get<double>(), j["markov_region_area"].get<double>() + kClosedForm) << s.dump();
    }
  }
}

// ---- lqr ----------------------------------------------------------------------------------

TEST_F(DesignCli, LqrPendulumCostMatchesDenseEvaluation) {
  const json j = RunJson({"design", kPendulum, "--objective", "lqr", "--json"});
  ExpectProvenance(j, kPendulum);
  EXPECT_EQ(j["objective"], "lqr");
  EXPECT_EQ(j["found"], true);
  EXPECT_EQ(j["weights_source"], "the spec's gain.lqr Q and R");
  ASSERT_TRUE(j["lq_cost"].is_number()) << j.dump(2);
  EXPECT_GT(j["lq_cost"].get<double>(), 0.0);
  ASSERT_TRUE(j["critical_p_exact"].is_number());
  EXPECT_GT(j["critical_p_exact"].get<double>(), 0.0);
  EXPECT_LT(j["critical_p_exact"].get<double>(), 1.0);
  ExpectConvergedSummary(j);
  // Independent: J(L) at the spec's p = 0.1 by one dense Kronecker solve (Q = W = I, R = 1).
  ASSERT_TRUE(FiniteGain(j["gain"]["L"], 1, 2));
  const Eigen::MatrixXd L = ToMatrix(j["gain"]["L"]);
  EXPECT_TRUE(Near(j["lq_cost"], DenseCost(kPendulumA, kPendulumB, kI2, kR1, kI2, L, 0.1), kKroneckerCost));
  // It is the optimum under losses: no worse than the plain DARE gain evaluated at p = 0.1.
  const Eigen::MatrixXd dare = (Eigen::MatrixXd(1, 2) << kPendulumDareGain[0][0], kPendulumDareGain[0][1]).finished();
  EXPECT_LE(j["lq_cost"].get<double>(), DenseCost(kPendulumA, kPendulumB, kI2, kR1, kI2, dare, 0.1) * (1 + kKroneckerCost));
  // And rho at the spec's p is < 1 (the cost is finite).
  ASSERT_TRUE(j["rho"].is_number());
  EXPECT_LT(j["rho"].get<double>(), 1.0);
  EXPECT_NEAR(j["rho"].get<double>(), DenseRho(kPendulumA, kPendulumA - kPendulumB * L, 0.1), kKroneckerCost);
}

TEST_F(DesignCli, LqrWithoutLossesIsThePlainDareGain) {
  const json j = RunJson({"design", kPendulum, "--objective", "lqr", "--p", "0", "--json"});
  ExpectProvenance(j, kPendulum);
  EXPECT_EQ(j["loss"]["p"], 0.0);
  // The DARE gain with Q = I, R = 1: the public reference (test_dare.cpp, test_cli.cpp).
  EXPECT_TRUE(NearMatrix(j["gain"]["L"], kPendulumDareGain, kQuoted12Digits));
  // ... whose p* is the public 0.413218139362.
  EXPECT_TRUE(Near(j["critical_p_exact"], kPendulumLqrCriticalP, kQuoted12Digits));
  // At p = 0 the cost is tr(S W) for the DARE's S: the dense evaluation at p = 0.
  EXPECT_TRUE(Near(j["lq_cost"], DenseCost(kPendulumA, kPendulumB, kI2, kR1, kI2, ToMatrix(kPendulumDareGain), 0.0),
                   kKroneckerCost));
  // The same gain as `covop analyze`'s spec gain.
  const json analyzed = RunJson({"analyze", kPendulum, "--json"});
  EXPECT_TRUE(NearMatrix(j["gain"]["L"],
                         {{analyzed["gain"]["L"][0][0].get<double>(), analyzed["gain"]["L"][0][1].get<double>()}},
                         kQuoted12Digits));
}

// ---- min-cost-at-loss ---------------------------------------------------------------------

TEST_F(DesignCli, WrittenSpecCarriesTheOverriddenLosses) {
  // Designed at --p 0.3, the written spec must say p = 0.3: analyze on it then finds the
  // same covariance-operator spectral radius as design reported (same gain, same p).
  const std::string written = (work_ / "designed.json").string();
  const json d = RunJson({"design", kPendulum, "--objective", "lqr", "--p", "0.3", "--json", "--write-spec", written});
  const json spec = json::parse(ReadFile(written));
  EXPECT_EQ(spec["loss"]["model"], "bernoulli");
  EXPECT_EQ(spec["loss"]["p"], 0.3);
  const json a = RunJson({"analyze", written, "--json"});
  // design evaluates rho on the mode-coupled (Markov, q = 1 - p) operator, analyze on the
  // Bernoulli one: the same spectrum from two dense eigensolves, ~1e2 eps apart each.
  constexpr double kTwoOperators = 1e-12;
  EXPECT_TRUE(Near(a["bernoulli"]["operator_spectral_radius"], d["rho"].get<double>(), kTwoOperators));
}

TEST_F(DesignCli, MinCostAtLossMeetsTheRequiredTolerance) {
  const double lqr_cost = [&] {
    const json lqr = RunJson({"design", kPendulum, "--objective", "lqr", "--json"});
    return lqr["lq_cost"].is_number() ? lqr["lq_cost"].get<double>() : 0.0;
  }();
  ASSERT_GT(lqr_cost, 0.0);
  const json j = RunJson({"design", kPendulum, "--objective", "min-cost-at-loss", "--p-required", "0.5", "--json"});
  ExpectProvenance(j, kPendulum);
  EXPECT_EQ(j["objective"], "min-cost-at-loss");
  EXPECT_EQ(j["found"], true);
  ASSERT_TRUE(FiniteGain(j["gain"]["L"], 1, 2));
  ASSERT_TRUE(j["critical_p_exact"].is_number());
  // The constraint p*(L) >= p_required = 0.5 (met to 1e-9).
  EXPECT_GE(j["critical_p_exact"].get<double>(), 0.5 - kConstraintSlackP);
  // A constrained minimum costs at least the unconstrained one (the lqr objective's).
  ASSERT_TRUE(j["lq_cost"].is_number());
  EXPECT_GE(j["lq_cost"].get<double>(), lqr_cost * (1 - kKroneckerCost));
  ExpectConvergedSummary(j);
  // Independent: rho < 1 on [0, p_required) for the printed gain, and its cost.
  const Eigen::MatrixXd L = ToMatrix(j["gain"]["L"]);
  const Eigen::MatrixXd G = kPendulumA - kPendulumB * L;
  for (const double s : {0.0, 0.1, 0.25, 0.4, 0.49, 0.5 - kBelowRequired}) EXPECT_LT(DenseRho(kPendulumA, G, s), 1.0) << "at p = " << s;
  EXPECT_TRUE(Near(j["lq_cost"], DenseCost(kPendulumA, kPendulumB, kI2, kR1, kI2, L, 0.1), kKroneckerCost));
}

TEST_F(DesignCli, MinCostAtLossAboveEliasLimitFindsNothingAndWritesNothing) {
  // 0.6 > sup p* = 0.5739 (Elia): no gain can tolerate it. An answer, not an error: exit 0.
  const std::string written = (work_ / "designed.json").string();
  const RunResult r = Run({"design", kPendulum, "--objective", "min-cost-at-loss", "--p-required", "0.6", "--json",
                           "--write-spec", written});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  const json j = json::parse(r.out, nullptr, false);
  ASSERT_TRUE(j.is_object()) << r.out;
  ExpectProvenance(j, kPendulum);
  EXPECT_EQ(j["found"], false);
  EXPECT_TRUE(j["gain"]["L"].is_null()) << j["gain"].dump();
  EXPECT_TRUE(j["critical_p_exact"].is_null());
  EXPECT_TRUE(j["lq_cost"].is_null());
  EXPECT_EQ(j["summary"]["termination"], "no_solution") << j["summary"].dump(2);
  EXPECT_TRUE(j["summary"]["winner"].is_null());
  EXPECT_NE(j["summary"]["message"].get<std::string>().find("infeasible"), std::string::npos) << j["summary"]["message"];
  EXPECT_TRUE(j["spec_written"].is_null());
  EXPECT_EQ(WorkFiles(), std::set<std::string>{}) << "nothing written when no gain is found";
  EXPECT_NE(r.err.find("not written"), std::string::npos) << r.err;

  const RunResult text = Run({"design", kPendulum, "--objective", "min-cost-at-loss", "--p-required", "0.6"});
  EXPECT_EQ(text.exit_code, 0) << text.err;
  EXPECT_NE(text.out.find("gain             none: infeasible"), std::string::npos) << text.out;
}

// ---- norm-constrained-lqr -----------------------------------------------------------------

TEST_F(DesignCli, NormConstrainedLqrPendulumIsInfeasible) {
  const std::string written = (work_ / "designed.json").string();
  const RunResult r = Run({"design", kPendulum, "--objective", "norm-constrained-lqr", "--json", "--write-spec", written});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  const json j = json::parse(r.out, nullptr, false);
  ASSERT_TRUE(j.is_object()) << r.out;
  ExpectProvenance(j, kPendulum);
  EXPECT_EQ(j["found"], false);
  EXPECT_TRUE(j["gain"]["L"].is_null());
  EXPECT_EQ(j["spectral_norm_feasible"], false);
  EXPECT_TRUE(Near(j["min_spectral_norm"], std::sqrt(2.44), kClosedForm));  // MinNormPendulumClosedForm
  EXPECT_EQ(j["summary"]["termination"], "no_solution");
  EXPECT_NE(j["summary"]["message"].get<std::string>().find("infeasible"), std::string::npos) << j["summary"]["message"];
  EXPECT_EQ(WorkFiles(), std::set<std::string>{});

  const RunResult text = Run({"design", kPendulum, "--objective", "norm-constrained-lqr"});
  EXPECT_EQ(text.exit_code, 0) << text.err;
  EXPECT_NE(text.out.find("infeasible"), std::string::npos) << text.out;
}

TEST_F(DesignCli, NormConstrainedLqrFeasiblePlantRespectsTheBound) {
  const std::string spec = WriteSpec("feasible.json", kNormFeasibleSpec);
  const json j = RunJson({"design", spec, "--objective", "norm-constrained-lqr", "--delta", "0.45", "--json"});
  ExpectProvenance(j, spec);
  EXPECT_EQ(j["found"], true);
  ASSERT_TRUE(FiniteGain(j["gain"]["L"], 1, 2));
  ASSERT_TRUE(j["closed_loop_spectral_norm"].is_number());
  // ||A - BL||_2 <= 1 - delta = 0.55 (met to 1e-8).
  EXPECT_LE(j["closed_loop_spectral_norm"].get<double>(), 0.55 + kConstraintSlackNorm);
  ExpectConvergedSummary(j);
  // Independent: the SVD of the printed gain's closed loop, and its cost at p = 0.1.
  const Eigen::MatrixXd A = (Eigen::MatrixXd(2, 2) << 1.2, 0.5, 0.3, 0.6).finished();
  const Eigen::MatrixXd B = (Eigen::MatrixXd(2, 1) << 1.0, 0.2).finished();
  const Eigen::MatrixXd L = ToMatrix(j["gain"]["L"]);
  EXPECT_TRUE(Near(j["closed_loop_spectral_norm"], SpectralNorm(A - B * L), kSvd));
  EXPECT_LE(SpectralNorm(A - B * L), 0.55 + kConstraintSlackNorm);
  ASSERT_TRUE(j["lq_cost"].is_number());
  EXPECT_TRUE(Near(j["lq_cost"], DenseCost(A, B, kI2, kR1, kI2, L, 0.1), kKroneckerCost));
  // A constrained optimum costs at least the unconstrained (lqr objective) one.
  const json lqr = RunJson({"design", spec, "--objective", "lqr", "--json"});
  ASSERT_TRUE(lqr["lq_cost"].is_number());
  EXPECT_GE(j["lq_cost"].get<double>(), lqr["lq_cost"].get<double>() * (1 - kKroneckerCost));
  // ... and no more than the min-norm gain B^+ A, which is feasible (0.4938 <= 0.55).
  const Eigen::MatrixXd min_norm = (Eigen::MatrixXd(1, 2) << 1.26 / 1.04, 0.62 / 1.04).finished();
  EXPECT_LE(j["lq_cost"].get<double>(), DenseCost(A, B, kI2, kR1, kI2, min_norm, 0.1) * (1 + kKroneckerCost));
}

// ---- every objective, text and JSON ------------------------------------------------------

TEST_F(DesignCli, EveryObjectiveRunsOnEveryExampleSpecWithoutNan) {
  // Run() checks stdout for NaN; the text and JSON forms of each objective.
  for (const std::string& spec : {kPendulum, kScalar}) {
    for (const std::vector<std::string>& extra :
         {std::vector<std::string>{"--objective", "lqr"}, std::vector<std::string>{"--objective", "min-norm"},
          std::vector<std::string>{"--objective", "norm-constrained-lqr"},
          std::vector<std::string>{"--objective", "max-loss-tolerance"},
          std::vector<std::string>{"--objective", "min-cost-at-loss", "--p-required", "0.05"}}) {
      std::vector<std::string> args = {"design", spec};
      args.insert(args.end(), extra.begin(), extra.end());
      const RunResult text = Run(args);
      EXPECT_EQ(text.exit_code, 0) << text.command << "\n" << text.err;
      EXPECT_FALSE(text.out.empty()) << text.command;
      args.push_back("--json");
      const json j = RunJson(args);
      ExpectProvenance(j, spec);
    }
  }
}

TEST_F(DesignCli, DefaultObjectiveIsLqr) {
  const json j = RunJson({"design", kPendulum, "--json"});
  EXPECT_EQ(j["objective"], "lqr");
}

TEST_F(DesignCli, HelpListsTheFlags) {
  const RunResult r = Run({"design", "--help"});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  for (const char* flag : {"--objective", "--delta", "--p-required", "--p", "--q", "--max-evaluations", "--json",
                           "--write-spec"})
    EXPECT_NE(r.out.find(flag), std::string::npos) << flag << " missing from:\n" << r.out;
}

// ---- bad input: exit 2, the flag named, nothing written ----------------------------------

struct DesignBadInput {
  std::string name;               ///< test name suffix
  std::vector<std::string> args;  ///< after "design"; "OUT" is replaced by work/out.json
  std::string field;              ///< the flag or field the message must name
};

std::ostream& operator<<(std::ostream& out, const DesignBadInput& c) { return out << c.name; }

std::vector<DesignBadInput> DesignBadInputs() {
  return {
      {"UnknownObjective", {kPendulum, "--objective", "fastest", "--write-spec", "OUT"}, "--objective"},
      {"MinCostAtLossWithoutPRequired", {kPendulum, "--objective", "min-cost-at-loss", "--write-spec", "OUT"},
       "--p-required"},
      {"PRequiredAboveOne",
       {kPendulum, "--objective", "min-cost-at-loss", "--p-required", "1.5", "--write-spec", "OUT"},
       "--p-required"},
      {"PRequiredZero", {kPendulum, "--objective", "min-cost-at-loss", "--p-required", "0", "--write-spec", "OUT"},
       "--p-required"},
      {"DeltaOne", {kPendulum, "--objective", "norm-constrained-lqr", "--delta", "1", "--write-spec", "OUT"},
       "--delta"},
      {"DeltaNegative", {kPendulum, "--objective", "norm-constrained-lqr", "--delta", "-0.1", "--write-spec", "OUT"},
       "--delta"},
      {"WriteSpecIntoMissingFolder", {kPendulum, "--objective", "min-norm", "--write-spec", "MISSING"},
       "--write-spec"},
      {"MissingSpecFile", {"/nonexistent/covop-test/spec.json", "--objective", "min-norm", "--write-spec", "OUT"},
       "spec"},
      {"MaxEvaluationsZero", {kPendulum, "--objective", "max-loss-tolerance", "--max-evaluations", "0", "--write-spec", "OUT"},
       "--max-evaluations"},
      {"POverrideAboveOne", {kPendulum, "--p", "1.5", "--write-spec", "OUT"}, "--p"},
      {"QOverrideOnBernoulliSpec", {kPendulum, "--q", "0.5", "--write-spec", "OUT"}, "--q"},
  };
}

class DesignCliBadInput : public CliFixture, public ::testing::WithParamInterface<DesignBadInput> {
 protected:
  std::vector<std::string> Arguments(bool with_json) {
    std::vector<std::string> args = {"design"};
    for (const auto& a : GetParam().args) {
      if (a == "OUT")
        args.push_back((work_ / "out.json").string());
      else if (a == "MISSING")
        args.push_back((work_ / "no-such-folder" / "out.json").string());
      else
        args.push_back(a);
    }
    if (with_json) args.push_back("--json");
    return args;
  }
};

TEST_P(DesignCliBadInput, ExitsTwoNamingTheFlagAndWritesNothing) {
  const DesignBadInput& c = GetParam();
  for (const bool with_json : {false, true}) {
    const RunResult r = Run(Arguments(with_json));
    EXPECT_EQ(r.exit_code, 2) << r.command << "\nstderr: " << r.err;
    EXPECT_NE(r.err.find("covop: " + c.field + ": "), std::string::npos)
        << r.command << "\nstderr must name '" << c.field << "':\n" << r.err;
    EXPECT_TRUE(r.out.empty()) << r.command << "\nno answer on bad input:\n" << r.out;
    EXPECT_EQ(WorkFiles(), std::set<std::string>{}) << r.command << ": a file was written";
    const json error = ErrorObject(r.err);
    if (with_json) {
      ASSERT_TRUE(error.is_object()) << "no {\"error\": ...} line on stderr:\n" << r.err;
      EXPECT_EQ(error["error"]["field"], c.field) << error.dump();
      ASSERT_TRUE(error["error"]["message"].is_string()) << error.dump();
      EXPECT_FALSE(error["error"]["message"].get<std::string>().empty());
    } else {
      EXPECT_TRUE(error.is_null()) << "JSON error only with --json:\n" << r.err;
    }
  }
}

INSTANTIATE_TEST_SUITE_P(DesignCliCases, DesignCliBadInput, ::testing::ValuesIn(DesignBadInputs()),
                         [](const ::testing::TestParamInfo<DesignBadInput>& info) { return info.param.name; });

// ---- Regressions: four defects found while these tests were written ----------
//
// Each test below documents a defect the first version of covop design had (now fixed):
// what was wrong and what covop must do.

/// The Markov jump operator's spectral radius by brute force (as test_cli_region.cpp's
/// DenseMarkov): K = [T_ij (F_i (x) F_i)] with T = [[1-p, p], [q, 1-q]] over (ON, OFF),
/// F_ON = A - BL, F_OFF = A; one dense 2n^2 x 2n^2 eigenproblem.
double DenseMarkovRho(const Eigen::MatrixXd& A, const Eigen::MatrixXd& G, double p, double q) {
  const int d = static_cast<int>(A.rows() * A.rows());
  const Eigen::MatrixXd F[2] = {G, A};
  const double T[2][2] = {{1 - p, p}, {q, 1 - q}};
  Eigen::MatrixXd K = Eigen::MatrixXd::Zero(2 * d, 2 * d);
  for (int j = 0; j < 2; ++j)
    for (int i = 0; i < 2; ++i) K.block(j * d, i * d, d, d) = T[i][j] * Kron(F[i], F[i]);
  return K.eigenvalues().cwiseAbs().maxCoeff();
}

/// p_bar(q) = sup{p : rho < 1 for all s <= p}: a scan in p for the first unstable point,
/// then bisection of that bracket to 2^-30.
double DenseMarkovCriticalP(const Eigen::MatrixXd& A, const Eigen::MatrixXd& G, double q) {
  constexpr int kScan = 20;
  if (DenseMarkovRho(A, G, 0, q) >= 1) return 0;
  for (int k = 1; k <= kScan; ++k) {
    const double p = double(k) / kScan;
    if (DenseMarkovRho(A, G, p, q) < 1) continue;
    double lo = double(k - 1) / kScan, hi = p;
    for (int it = 0; it < 30; ++it) {
      const double mid = 0.5 * (lo + hi);
      (DenseMarkovRho(A, G, mid, q) < 1 ? lo : hi) = mid;
    }
    return lo;
  }
  return 1;
}

/// int_0^1 p_bar(q) dq by the midpoint rule on `nodes` points.
double DenseMarkovArea(const Eigen::MatrixXd& A, const Eigen::MatrixXd& G, int nodes) {
  double area = 0;
  for (int i = 0; i < nodes; ++i) area += DenseMarkovCriticalP(A, G, (i + 0.5) / nodes) / nodes;
  return area;
}

/// Midpoint rule on 200 nodes for this p_bar (0 below q0 = 1 - 1/rho(A)^2 = 0.4049, 1
/// above q ~ 0.46, slope <= ~25 between): two kinks, each costing <= slope h^2 / 8 ~ 1e-4,
/// so the reference area is good to ~2e-4. 2e-3 also allows any honest 24-node quadrature.
constexpr int kAreaNodes = 200;
constexpr double kAreaAgreement = 2e-3;

class DesignCliRegression : public CliFixture {
 protected:
  /// Like Run, but kills covop after `seconds`.
  RunResult RunWithTimeout(const std::vector<std::string>& args, double seconds, bool* timed_out) {
    return RunProgram(COVOP_BINARY, args, seconds, timed_out);
  }
};

/// Normal design runs here take < 0.3 s (most ~20 ms); 3 s is a hang.
constexpr double kHangSeconds = 3;

// REGRESSION 1: norm-constrained-lqr and min-cost-at-loss never return when no gain has a
// finite LQ cost at the spec's losses (Bernoulli p >= sup p*, or Markov (1 - q) rho(A)^2
// >= 1). The cost is +inf at every gain; nlopt_driver.cpp passes +inf to the derivative-
// free LN_COBYLA (the fallback stage), whose cobyla() then loops forever inside NLopt,
// ignoring maxeval and maxtime (gdb: the process sits in cobyla() <- nlopt_optimize <-
// covop::design::minimize; NLopt's own issue stevengj/nlopt#370). A fixed covop returns
// at once: exit 0, found false, summary.termination "no_solution" (as `--objective lqr`
// already does for the same specs: "no stabilizing solution: p rho(A)^2 ...").
TEST_F(DesignCliRegression, NoFiniteCostAtTheSpecsLossesMustNotHang) {
  const std::string feasible = WriteSpec("feasible.json", kNormFeasibleSpec);
  const std::vector<std::vector<std::string>> cases = {
      // Pendulum at p = 0.6 > sup p* = 0.5739: the required 0.3 is tolerable, the cost is not finite.
      {"design", kPendulum, "--p", "0.6", "--objective", "min-cost-at-loss", "--p-required", "0.3", "--json"},
      // kNormFeasibleSpec at p = 0.6 > its sup p* = 0.5176.
      {"design", feasible, "--p", "0.6", "--objective", "norm-constrained-lqr", "--json"},
      // Markov q = 0.3: (1 - q) rho(A)^2 = 1.176 >= 1, runs of losses alone diverge.
      {"design", kMarkov, "--q", "0.3", "--objective", "norm-constrained-lqr", "--json"},
  };
  for (const auto& args : cases) {
    bool timed_out = false;
    const RunResult r = RunWithTimeout(args, kHangSeconds, &timed_out);
    EXPECT_FALSE(timed_out) << r.command << ": REGRESSION: still running after " << kHangSeconds << " s (killed)";
    if (timed_out) continue;
    EXPECT_EQ(r.exit_code, 0) << r.command << "\n" << r.err;
    const json j = json::parse(r.out, nullptr, false);
    ASSERT_TRUE(j.is_object()) << r.out;
    EXPECT_EQ(j["found"], false) << r.command;
    EXPECT_EQ(j["summary"]["termination"], "no_solution") << r.command;
  }
}

// REGRESSION 2: a plant that no gain stabilizes. A = diag(2, 0.5), B = [0; 1] (mode 1 is
// unstable and unreachable) with a given L (the spec parser accepts it; only LQR requires
// stabilizability). max-loss-tolerance reports found: true, termination "converged", a
// gain whose p* is 0 (rho(A - BL) = 2), and --write-spec writes it: every start is marked
// feasible, so gain_design.cpp's "no start produced a stabilizing gain" branch can never
// be taken. Also limits.critical_p_single_input = 0.25 (1/prod|lambda_u|^2, Elia's
// formula, which assumes (A, B) stabilizable) while sup_L p*(L) = 0, and the text report
// says "one input: sup p* = ... = 0.25". A fixed covop either refuses the plant (exit 2
// naming "plant", as analyze does for LQR) or answers found false / "no_solution", writes
// nothing, and reports no single-input supremum above 0.
TEST_F(DesignCliRegression, UnstabilizablePlantHasNoLossTolerantGain) {
  const std::string spec = WriteSpec("unstabilizable.json", R"({"name": "unstabilizable",
    "plant": {"A": [[2, 0], [0, 0.5]], "B": [[0], [1]]}, "gain": {"L": [[0, 0]]},
    "loss": {"model": "bernoulli", "p": 0.1}})");
  const std::string written = (work_ / "designed.json").string();
  bool timed_out = false;
  const RunResult r = RunWithTimeout({"design", spec, "--objective", "max-loss-tolerance", "--json", "--write-spec", written},
                                     kHangSeconds, &timed_out);
  ASSERT_FALSE(timed_out) << r.command;
  EXPECT_FALSE(fs::exists(written)) << "REGRESSION: a non-stabilizing gain was written to " << written;
  if (r.exit_code == 2) {
    EXPECT_NE(r.err.find("covop: plant"), std::string::npos) << r.err;
    return;
  }
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json j = json::parse(r.out, nullptr, false);
  ASSERT_TRUE(j.is_object()) << r.out;
  EXPECT_EQ(j["found"], false) << "REGRESSION: found a gain with p* = " << j["critical_p_exact"];
  EXPECT_EQ(j["summary"]["termination"], "no_solution") << j["summary"]["message"];
  const json& elia = j["limits"]["critical_p_single_input"];
  EXPECT_TRUE(elia.is_null() || elia == 0.0) << "REGRESSION: sup p* reported as " << elia << "; no gain stabilizes";
}

// REGRESSION 3: a stable plant (rho(A) = 0.8 < 1) tolerates every loss probability: its LQR
// gain has p* = 1 (covop design --objective lqr prints it). --p-required 1 is accepted by
// the validation ((0, 1]) but min-cost-at-loss answers "infeasible: p_required = 1 >=
// sup_L p*(L) = 1": the test `required >= limit` in gain_design.cpp treats a supremum that
// is attained (p* = 1 here) as unattainable. A fixed covop returns the LQR gain (found true,
// critical_p_exact = 1).
TEST_F(DesignCliRegression, StablePlantToleratesEveryLossProbability) {
  const std::string spec = WriteSpec("stable.json", R"({"name": "stable", "plant": {"A": [[0.5, 0.1], [0, 0.8]], "B": [[0], [1]]}})");
  const json lqr = RunJson({"design", spec, "--objective", "lqr", "--json"});
  EXPECT_TRUE(Near(lqr["critical_p_exact"], 1.0, kClosedForm)) << "the premise: the LQR gain already has p* = 1";
  const json j = RunJson({"design", spec, "--objective", "min-cost-at-loss", "--p-required", "1", "--json"});
  EXPECT_EQ(j["found"], true) << "REGRESSION: " << j["summary"]["message"];
  if (j["found"] == true) {
    EXPECT_GE(j["critical_p_exact"].get<double>(), 1 - kConstraintSlackP);
  }
}

// REGRESSION 4: the Markov region area is a quadrature artifact. For two-input-3x3-markov
// p_bar(q; L) is 0 below q0 = 1 - 1/rho(A)^2 = 0.4049 and 1 above q ~ 0.44-0.46 for every
// reasonable gain, and the whole gain-dependent rise lies between two of the 24 Gauss-
// Legendre nodes (0.40444 and 0.46797). So markov_region_area is 0.563969097673 for the
// intermittent LQ gain, the min-norm gain, the max-loss-tolerance winner alike (the GL24 sum
// of the nodes above 0.4049), while the areas are 0.5707 (intermittent LQ) and 0.5784
// (min-norm, B^+ A) by a 200-node midpoint rule; the max-loss-tolerance objective is flat
// in L, and the "designed" gain has a smaller area than the min-norm start. A fixed covop
// reports the area to quadrature accuracy (here ~1e-3) and designs a gain at least as
// good as its starts.
TEST_F(DesignCliRegression, MarkovRegionAreaFollowsTheGain) {
  const json j = RunJson({"design", kMarkov, "--objective", "max-loss-tolerance", "--json"});
  ASSERT_TRUE(j["markov_region_area"].is_number() && FiniteGain(j["gain"]["L"], 2, 3)) << j.dump(2);
  const Eigen::MatrixXd A = (Eigen::MatrixXd(3, 3) << 1.1, 0.3, 0.0, 0.0, 0.8, 0.4, 0.2, 0.0, 1.05).finished();
  const Eigen::MatrixXd B = (Eigen::MatrixXd(3, 2) << 1, 0, 0, 0, 0, 1).finished();
  // Premise: the dense operator agrees with covop's rho at the spec's (p, q) = (0.1, 0.6).
  const Eigen::MatrixXd G = A - B * ToMatrix(j["gain"]["L"]);
  EXPECT_NEAR(j["rho"].get<double>(), DenseMarkovRho(A, G, 0.1, 0.6), kKroneckerCost);
  const double designed = DenseMarkovArea(A, G, kAreaNodes);
  EXPECT_TRUE(Near(j["markov_region_area"], designed, kAreaAgreement))
      << "REGRESSION: the reported area is not the designed gain's area (midpoint rule, " << kAreaNodes << " nodes)";
  // The min-norm start: B = [e1, e3], so B^+ A is rows 1 and 3 of A (closed form).
  const json start = StartNamed(j, "min-norm");
  ASSERT_TRUE(start.is_object()) << j["summary"].dump(2);
  EXPECT_TRUE(NearMatrix(start["initial_gain"], {{1.1, 0.3, 0.0}, {0.2, 0.0, 1.05}}, kClosedForm));
  const double min_norm = DenseMarkovArea(A, A - B * ToMatrix(start["initial_gain"]), kAreaNodes);
  EXPECT_GE(designed, min_norm - kAreaAgreement)
      << "REGRESSION: the designed gain's area " << designed << " is below the min-norm start's " << min_norm;
}

// ---- usable gains, honest limits, clean specs (the 100 Hz cart-pole) ------------------------

/// examples/cartpole-100hz.json: the cart-pole (M = 1 kg, m = 0.1 kg, l = 0.5 m) linearised
/// upright and discretised by zero-order hold at dt = 0.01 s (the matrix exponential of
/// [[Ac, Bc], [0, 0]] dt by its Taylor series, tools/cartpole_zoh.py), LQR weights
/// Q = diag(1, 0.1, 10, 0.1), R = 1, Bernoulli p = 0.1. Eigenvalues of A: 1, 1,
/// exp(+-sqrt((M + m) g / (M l)) dt) = 1.0476, 0.9546.
const std::string kCartPole = Example("cartpole-100hz.json");
/// The open-loop unstable eigenvalue exp(sqrt(21.582) * 0.01) (closed form above).
const double kCartPoleUnstable = std::exp(std::sqrt(1.1 * 9.81 / 0.5) * 0.01);

json ReadJsonFile(const std::string& path) { return json::parse(ReadFile(path)); }

/// Every printed p* is at most every printed limit on p* (exact compare).
::testing::AssertionResult NoPStarAboveItsBound(const json& j) {
  if (!j["critical_p_exact"].is_number() || j["loss"]["model"] != "bernoulli") return ::testing::AssertionSuccess();
  const double p = j["critical_p_exact"].get<double>();
  std::vector<std::pair<std::string, json>> limits = {
      {"limits.critical_p_upper_bound", j["limits"]["critical_p_upper_bound"]},
      {"limits.critical_p_single_input", j["limits"]["critical_p_single_input"]}};
  if (j["limits"]["critical_p_riccati"].is_object())
    limits.push_back({"riccati upper", j["limits"]["critical_p_riccati"]["upper"]});
  if (j["supremum"].is_object()) limits.push_back({"supremum", j["supremum"]["value"]});
  for (const auto& [name, value] : limits)
    if (value.is_number() && p > value.get<double>())
      return ::testing::AssertionFailure() << "p* = " << p << " is above " << name << " = " << value;
  return ::testing::AssertionSuccess();
}

/// A printed sentinel: -1 as a residual, 1e150.
bool PrintsSentinel(const std::string& text) {
  return text.find("-1.000e+00") != std::string::npos || text.find("residual -1") != std::string::npos ||
         text.find("1e+150") != std::string::npos;
}

// A regression case: max-loss-tolerance on the cart-pole once returned rho(A - BL) = 1 - 2e-9 with
// an LQ cost of 9e20. With the usable-gain constraints (defaults: margin 1 - sqrt(rho_ref),
// cost factor 10) the gain keeps a stability margin and a bounded cost, p* never exceeds the
// limits printed beside it, the supremum is a limit (attained: false), and the written spec
// analyses cleanly.
TEST_F(DesignCli, MaxLossToleranceCartPoleReturnsAUsableGain) {
  const std::string written = (work_ / "designed.json").string();
  const json j = RunJson({"design", kCartPole, "--objective", "max-loss-tolerance", "--json", "--write-spec", written,
                          "--max-evaluations", "1000"});
  ASSERT_EQ(j["found"], true) << j.dump(2);
  ASSERT_TRUE(j["constraints"].is_object()) << j.dump(2);
  const json& c = j["constraints"];
  EXPECT_EQ(c["margin_defaulted"], true);
  // The default margin: 1 - sqrt(rho of the reference gain).
  EXPECT_NEAR(c["margin"].get<double>(), 1 - std::sqrt(c["reference_spectral_radius"].get<double>()), 4 * kEps);
  // Independent re-check of both constraints on the returned gain (dense Kronecker here).
  const json spec = ReadJsonFile(kCartPole);
  const Eigen::MatrixXd A = ToMatrix(spec["plant"]["A"]);
  const Eigen::MatrixXd B = ToMatrix(spec["plant"]["B"]);
  const Eigen::MatrixXd L = ToMatrix(j["gain"]["L"]);
  const Eigen::MatrixXd G = A - B * L;
  const double rho_G = G.eigenvalues().cwiseAbs().maxCoeff();
  EXPECT_LE(rho_G, c["spectral_radius_bound"].get<double>() + kConstraintSlack) << "the stability margin is kept";
  EXPECT_LT(rho_G, 1 - kNotNearlyMarginal) << "not nearly marginal (the unconstrained optimum's gain had 1 - 2e-9)";
  const Eigen::MatrixXd Q = Eigen::Vector4d(1, 0.1, 10, 0.1).asDiagonal();
  const double cost = DenseCost(A, B, Q, kR1, Eigen::MatrixXd::Identity(4, 4), L, 0.1);
  EXPECT_LE(cost, c["cost_bound"].get<double>() * (1 + kCostBoundSlack)) << "the LQ cost bound is kept";
  EXPECT_TRUE(Near(j["lq_cost"], cost, kDenseCostCheck));
  // The limits and their honesty.
  EXPECT_TRUE(NoPStarAboveItsBound(j));
  ASSERT_TRUE(j["supremum"].is_object());
  EXPECT_EQ(j["supremum"]["attained"], false);
  EXPECT_NEAR(j["supremum"]["value"].get<double>(), 1 / (kCartPoleUnstable * kCartPoleUnstable), kCartPoleEigenvalues)
      << "Elia's single-input supremum 1/prod|lambda_u|^2 (the eigenvalues 1 add factors of 1)";
  ASSERT_TRUE(j["supremum_fraction"].is_number());
  EXPECT_NEAR(j["supremum_fraction"].get<double>(),
              j["critical_p_exact"].get<double>() / j["supremum"]["value"].get<double>(), 4 * kEps);
  // p* improves on the reference gain's (the intermittent LQ gain is one of the starts).
  const json ref = StartNamed(j, "intermittent-lqr");
  ASSERT_TRUE(ref.is_object()) << j["summary"].dump(2);
  EXPECT_GE(j["critical_p_exact"].get<double>(), ref["initial_value"].get<double>());
  // p*(L) is a root of rho(T_p) = 1 (dense check here).
  EXPECT_NEAR(DenseRho(A, G, j["critical_p_exact"].get<double>()), 1.0, kRhoAtCritical);
  EXPECT_EQ(j["recovery"]["nearly_marginal"], false) << j["recovery"].dump();
  // The written spec analyses cleanly, and lyapunov prints no sentinel.
  const RunResult analyzed = Run({"analyze", written});
  EXPECT_EQ(analyzed.exit_code, 0) << analyzed.err;
  EXPECT_FALSE(PrintsSentinel(analyzed.out)) << analyzed.out;
  const RunResult lyap = Run({"lyapunov", written});
  EXPECT_EQ(lyap.exit_code, 0) << lyap.err;
  EXPECT_FALSE(PrintsSentinel(lyap.out)) << lyap.out;
  // The text report states the supremum as a limit and p* as a fraction of it.
  const RunResult text = Run({"design", kCartPole, "--objective", "max-loss-tolerance", "--max-evaluations", "300"});
  EXPECT_EQ(text.exit_code, 0) << text.err;
  EXPECT_NE(text.out.find("% of the limit sup p*"), std::string::npos) << text.out;
  EXPECT_NE(text.out.find("usable gain"), std::string::npos) << text.out;
}

// Looser constraints trade usability for tolerance: a 100x cost factor reaches at least the
// p* of cost factor 1; --margin and --cost-factor are validated (exit 2 naming the flag).
TEST_F(DesignCli, MarginAndCostFactorFlags) {
  const json tight = RunJson({"design", kCartPole, "--objective", "max-loss-tolerance", "--json", "--cost-factor", "1",
                              "--max-evaluations", "300"});
  const json loose = RunJson({"design", kCartPole, "--objective", "max-loss-tolerance", "--json", "--cost-factor", "100",
                              "--margin", "1e-4", "--max-evaluations", "300"});
  ASSERT_EQ(tight["found"], true) << tight.dump(2);
  ASSERT_EQ(loose["found"], true) << loose.dump(2);
  EXPECT_EQ(loose["constraints"]["margin_defaulted"], false);
  const double given_margin = 1e-4;  // the --margin above
  EXPECT_EQ(loose["constraints"]["margin"], given_margin);
  EXPECT_EQ(loose["constraints"]["cost_factor"], 100.0);
  // Cost factor 1: only the optimal LQ cost is allowed.
  EXPECT_LE(tight["lq_cost"].get<double>(), tight["constraints"]["reference_cost"].get<double>() * (1 + kCostBoundSlack));
  EXPECT_GE(loose["critical_p_exact"].get<double>(), tight["critical_p_exact"].get<double>());
  EXPECT_TRUE(NoPStarAboveItsBound(tight));
  EXPECT_TRUE(NoPStarAboveItsBound(loose));
  for (const auto& [flag, value] :
       {std::pair{"--margin", "1"}, std::pair{"--margin", "-0.1"}, std::pair{"--cost-factor", "0.5"}}) {
    const RunResult r = Run({"design", kCartPole, "--objective", "max-loss-tolerance", flag, value});
    EXPECT_EQ(r.exit_code, 2) << flag << " " << value << ": " << r.err;
    EXPECT_NE(r.err.find(flag), std::string::npos) << r.err;
  }
}

// "Nearly marginal" is relative: the cart-pole's intermittent LQ loop at 100 Hz (rho =
// 0.99417, tau = -1/ln rho ~ 171 steps = 1.71 s, against the open loop's unstable
// 1/ln 1.0476 = 21.5 steps) is not flagged; a loop with rho = 1 - 2e-9 (tau = 5e8 steps) is.
TEST_F(DesignCli, NearlyMarginalIsATimeConstantWarning) {
  const json j = RunJson({"design", kCartPole, "--objective", "lqr", "--json"});
  ASSERT_EQ(j["found"], true);
  const double rho = j["closed_loop_spectral_radius"].get<double>();
  const json& r = j["recovery"];
  EXPECT_NEAR(r["time_constant_steps"].get<double>(), -1 / std::log(rho), kTimeConstantSteps);
  EXPECT_NEAR(r["time_constant_seconds"].get<double>(), -0.01 / std::log(rho), kTimeConstantSeconds) << "dt = 0.01 s from plant.dt";
  EXPECT_NEAR(r["open_loop_time_constant_steps"].get<double>(), 1 / std::log(kCartPoleUnstable), kTimeConstantSteps);
  EXPECT_EQ(r["nearly_marginal"], false) << r.dump();
  EXPECT_GT(rho, 0.95) << "premise: the old absolute rule (rho > 0.95) fired here";
  const RunResult text = Run({"design", kCartPole, "--objective", "lqr"});
  EXPECT_EQ(text.exit_code, 0);
  EXPECT_EQ(text.out.find("nearly marginal"), std::string::npos) << text.out;
  EXPECT_NE(text.out.find(" s (open loop unstable time constant"), std::string::npos) << text.out;

  // min-norm on A = diag(2, 1 - 2e-9), B = e1: L = B^+ A = [2, 0] and A - BL = diag(0, 1 - 2e-9)
  // (closed form), tau = -1/ln(1 - 2e-9) = 5e8 steps > 1e6.
  const std::string slow = WriteSpec("slow.json", R"({"name": "slow", "plant": {"A": [[2, 0], [0, 0.999999998]],
      "B": [[1], [0]], "dt": 0.001}, "loss": {"model": "bernoulli", "p": 0.1}})");
  const json s = RunJson({"design", slow, "--objective", "min-norm", "--json"});
  EXPECT_EQ(s["recovery"]["nearly_marginal"], true) << s["recovery"].dump();
  EXPECT_NEAR(s["recovery"]["time_constant_steps"].get<double>(), 5e8, 5e8 * kNearlyMarginalTimeConstant);
  const RunResult slow_text = Run({"design", slow, "--objective", "min-norm"});
  EXPECT_NE(slow_text.out.find("nearly marginal"), std::string::npos) << slow_text.out;
}

// Every spec --write-spec writes analyses cleanly (exit 0, no sentinel, no NaN): every
// objective on every example, the 100 Hz cart-pole included. The optimisers get a small
// budget (--max-evaluations 30) to keep the test fast; a budget stop must then say so
// (termination max_iterations), never "converged".
TEST_F(DesignCli, EveryWrittenSpecAnalysesCleanly) {
  std::vector<std::string> examples;
  for (const auto& entry : fs::directory_iterator(Example("")))
    if (entry.path().extension() == ".json") examples.push_back(entry.path().string());
  std::sort(examples.begin(), examples.end());
  ASSERT_GE(examples.size(), 7u);
  int written_count = 0, runs = 0;
  for (const std::string& example : examples)
    for (const std::string objective :
         {"lqr", "min-norm", "norm-constrained-lqr", "max-loss-tolerance", "min-cost-at-loss"}) {
      const std::string out = (work_ / ("w-" + std::to_string(runs++) + ".json")).string();
      std::vector<std::string> args = {"design", example, "--objective", objective, "--json", "--write-spec", out,
                                       "--max-evaluations", "30"};
      if (objective == "min-cost-at-loss") args.insert(args.end(), {"--p-required", "0.01"});
      const RunResult r = Run(args);
      ASSERT_EQ(r.exit_code, 0) << r.command << "\n" << r.err;
      const json j = json::parse(r.out);
      EXPECT_TRUE(NoPStarAboveItsBound(j)) << r.command;
      if (j["summary"]["termination"] == "converged") {
        EXPECT_EQ(j["summary"]["message"].get<std::string>().find("evaluation limit"), std::string::npos) << r.command;
      }
      if (!j["found"].get<bool>()) continue;
      ASSERT_TRUE(fs::exists(out)) << r.command;
      ++written_count;
      const RunResult analyzed = Run({"analyze", out});
      EXPECT_EQ(analyzed.exit_code, 0) << r.command << " -> analyze:\n" << analyzed.err;
      EXPECT_FALSE(PrintsSentinel(analyzed.out)) << r.command << " -> analyze:\n" << analyzed.out;
      const RunResult analyzed_json = Run({"analyze", out, "--json"});
      EXPECT_EQ(analyzed_json.exit_code, 0) << analyzed_json.err;
    }
  EXPECT_GE(written_count, 20) << "most objectives find a gain on the examples (25 of 35 when this was written)";
}

// A valid but ill-conditioned spec is a status, never exit 1: G = [[1 - 1e-10, 1e3], [0, 0.5]]
// (A = [[1.5, 1e3], [0, 0.5]], B = e1, L = [0.5 + 1e-10, 0]) has rho(G) = 1 - 1e-10 < 1 with
// entries of G (x) G up to 1e6, so I - T_0 has pivots ~1e-10 against ~1e6: the dense LU's rank
// test called it singular ("internal error: steady-state solve failed although rho < 1").
TEST_F(DesignCli, IllConditionedSteadyStateIsAStatusNotAnInternalError) {
  const std::string spec = WriteSpec("ill.json", R"({"name": "ill", "plant": {"A": [[1.5, 1000], [0, 0.5]], "B": [[1], [0]]},
      "gain": {"L": [[0.5000000001, 0]]}, "loss": {"model": "bernoulli", "p": 0}})");
  const RunResult text = Run({"analyze", spec});
  EXPECT_EQ(text.exit_code, 0) << text.err;
  EXPECT_FALSE(PrintsSentinel(text.out)) << text.out;
  const json j = RunJson({"analyze", spec, "--json"});
  ASSERT_TRUE(j["bernoulli"]["steady_state_summary"].is_object()) << j.dump(2);
  const json& s = j["bernoulli"]["steady_state_summary"];
  EXPECT_TRUE(s["relative_residual"].is_number()) << s.dump();
  // Either converged with a residual at most 1e-8, or an estimate that says so.
  if (s["termination"] == "converged") {
    EXPECT_LE(s["relative_residual"].get<double>(), kIllConditionedResidual) << s.dump();
  } else {
    EXPECT_NE(s["message"].get<std::string>().find("ill-conditioned"), std::string::npos) << s.dump();
  }
  EXPECT_NE(s["message"].get<std::string>().find("condition"), std::string::npos) << "a condition warning: " << s.dump();
  const RunResult lyap = Run({"lyapunov", spec, "--p", "0"});
  EXPECT_EQ(lyap.exit_code, 0) << lyap.err;
  EXPECT_FALSE(PrintsSentinel(lyap.out)) << lyap.out;
  const RunResult lyap_json = Run({"lyapunov", spec, "--p", "0", "--json"});
  EXPECT_EQ(lyap_json.exit_code, 0) << lyap_json.err;
}

// An exact answer that was not: A = diag(1e8, 1e-8), B = [1; 1], p = 1.3e-16. The pencil's
// root was 1.57e-16 (rho at p = 1.3e-16 is 1.3), reported as converged with residual 0.57.
// rho(T_p) ~ p rho(A)^2 = p 1e16 dominates, so p* = 1e-16 to ~1e-6 relative. A p* must be
// a root (|rho(T_p*) - 1| <= 1e-10) whenever the summary says converged.
TEST_F(DesignCli, AnExactCriticalProbabilityIsARoot) {
  const std::string spec = WriteSpec("wide.json", R"({"name": "wide", "plant": {"A": [[1e8, 0], [0, 1e-8]], "B": [[1], [1]]},
      "loss": {"model": "bernoulli", "p": 1.3e-16}})");
  const json j = RunJson({"analyze", spec, "--json"});
  const double p_star = j["bernoulli"]["critical_p_exact"].get<double>();
  const double p_exact = 1e-16;  // 1 / rho(A)^2
  EXPECT_NEAR(p_star, p_exact, p_exact * kTinyCriticalRelative) << j["bernoulli"].dump(2);
  const json& s = j["bernoulli"]["critical_p_summary"];
  if (s["termination"] == "converged") {
    EXPECT_LE(s["relative_residual"].get<double>(), kCriticalRootResidual) << s.dump();
  }
  EXPECT_EQ(j["bernoulli"]["mean_square_stable"], false) << "p = 1.3e-16 > p* = 1e-16";
}

}  // namespace
}  // namespace covop

namespace covop {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;
using cli_test::CliFixture;
using cli_test::Example;
using cli_test::RunResult;
using covop::testing::kCostAcrossSolvers;
using covop::testing::kRecomputed;

// --objective output-feedback on a UDP-like loop: the designed pair beats the separated one
// on the exact jump-system cost, the written spec is a fixed-gain loop whose analyze
// reproduces the designed cost (the same exact computation, from the file), and the
// state-feedback objectives refuse the estimator section naming it.
class OutputFeedbackDesignCli : public CliFixture {};

TEST_F(OutputFeedbackDesignCli, DesignsAFixedGainPair) {
  const std::string spec = WriteSpec("udp.json", R"({
    // comments are allowed in specs, and survive --write-spec's re-read
    "plant": {"A": [[1.2, 1.0], [0.0, 1.1]], "B": [[0.0], [1.0]], "C": [[1, 0]], "V": [[0.1]]},
    "gain": {"L": [[1, 2]]},
    "network": {"sensor": {"loss": {"model": "bernoulli", "p": 0.15}},
                "actuator": {"loss": {"model": "bernoulli", "p": 0.1}}, "acknowledged": false},
    "estimator": {"type": "kalman"}})");
  const fs::path written = work_ / "designed.json";
  const json d = RunJson({"design", spec, "--objective", "output-feedback", "--write-spec", written.string(), "--json"});
  EXPECT_EQ(d["objective"], "output-feedback");
  ASSERT_EQ(d["found"], true) << d.dump(2);
  EXPECT_EQ(d["along"], "network.sensor.loss.p");
  EXPECT_EQ(d["acknowledged"], false);
  const double separated = d["separated"]["lq_cost"].get<double>(), designed = d["designed"]["lq_cost"].get<double>();
  EXPECT_LT(designed, separated);
  EXPECT_NEAR(d["improvement"].get<double>(), 1 - designed / separated, kRecomputed);
  EXPECT_EQ(d["separated"]["L_source"], "modified Riccati of the actuator link");
  EXPECT_EQ(d["separated_lqg"]["applies"], false);  // UDP-like: no separation
  const json a = RunJson({"analyze", written.string(), "--json"});
  EXPECT_EQ(a["estimation"]["fixed_gain"]["K_source"], "given");
  EXPECT_NEAR(a["network"]["lq_cost"].get<double>(), designed, kCostAcrossSolvers * designed);
  EXPECT_NEAR(a["network"]["operator_spectral_radius"].get<double>(), d["designed"]["operator_spectral_radius"].get<double>(),
              kRecomputed);
  // A state-feedback objective on the same spec: exit 2, naming the estimator section.
  const RunResult lqr = Run({"design", spec, "--objective", "lqr"});
  EXPECT_EQ(lqr.exit_code, 2);
  EXPECT_NE(lqr.err.find("output-feedback"), std::string::npos) << lqr.err;
  // output-feedback needs an estimator.
  const RunResult none = Run({"design", Example("pendulum-2x2.json"), "--objective", "output-feedback"});
  EXPECT_EQ(none.exit_code, 2);
  EXPECT_NE(none.err.find("estimator"), std::string::npos) << none.err;
}

}  // namespace
}  // namespace covop
