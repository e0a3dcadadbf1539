// End-to-end tests of `covop identify`: logs written by `covop simulate --log`
// from the example specs are identified back, within the standard errors the command
// reports, and the spec it writes is accepted by `covop analyze`. Bad input exits 2 and
// writes nothing.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <sstream>
#include <set>

#include "apps/cli_runner.hpp"
#include "covop/core/random.hpp"
#include "covop/core/spec.hpp"
#include "support/tolerances.hpp"

using covop::testing::kExactGainRefit;

namespace covop {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using cli_test::CliFixture;
using cli_test::ErrorObject;
using cli_test::Example;
using cli_test::ReadFile;
using cli_test::RunResult;
using covop::testing::kFewRoundings;

/// "Within three standard errors": a 3-sigma band, 99.7% for each Gaussian estimate.
constexpr double kSigmas = 3;

json ReadJson(const fs::path& path) { return json::parse(ReadFile(path)); }

/// Every entry of `estimate` within `sigmas` of its `se` from `truth` (arrays of rows).
::testing::AssertionResult WithinStandardErrors(const json& estimate, const json& se, const json& truth,
                                                double sigmas) {
  if (!truth.is_array() || estimate.size() != truth.size() || se.size() != truth.size())
    return ::testing::AssertionFailure() << "shapes differ: " << estimate.dump() << " vs " << truth.dump();
  for (std::size_t i = 0; i < truth.size(); ++i)
    for (std::size_t j = 0; j < truth[i].size(); ++j) {
      const double z = (estimate[i][j].get<double>() - truth[i][j].get<double>()) / se[i][j].get<double>();
      if (!(std::abs(z) <= sigmas))
        return ::testing::AssertionFailure() << "entry (" << i << ", " << j << "): " << estimate[i][j] << " is " << z
                                             << " SE (SE " << se[i][j] << ") from " << truth[i][j];
    }
  return ::testing::AssertionSuccess();
}

class CliIdentify : public CliFixture {
 protected:
  /// `covop simulate SPEC --steps 10000 --trajectories 1 --seed 7 --log LOG --quiet`;
  /// returns LOG's path. The simulate outputs go to capture/, so work/ holds the log only.
  std::string SimulateLog(const std::string& spec, const std::string& name) {
    const std::string log = (work_ / name).string();
    const RunResult r = Run({"simulate", spec, "--steps", "10000", "--trajectories", "1", "--seed", "7", "--log", log,
                             "--quiet", "--out", (capture_ / ("simulate-" + name)).string()});
    EXPECT_EQ(r.exit_code, 0) << r.command << "\n" << r.err;
    return log;
  }
};

TEST_F(CliIdentify, PendulumLogRecoversTheSpecWithinThreeStandardErrors) {
  const json truth = ReadJson(Example("pendulum-2x2.json"));  // A = [[1.2, 1], [0, 1.1]], B = [[0], [1]], p = 0.1
  const std::string log = SimulateLog(Example("pendulum-2x2.json"), "pendulum.csv");
  const std::string spec = (work_ / "identified.json").string();
  const json doc = RunJson({"identify", log, "--write-spec", spec, "--json"});

  EXPECT_EQ(doc["command"], "identify");
  EXPECT_EQ(doc["kind"], "state");  // a k,x1..xn,u1..um,received log
  EXPECT_TRUE(doc["covop_version"].is_string());
  EXPECT_EQ(doc["log_path"], log);
  EXPECT_EQ(doc["log_hash"], content_hash(ReadFile(log)));
  EXPECT_EQ(doc["spec_path"], spec);
  EXPECT_EQ(doc["transitions"], 10000);  // rows k = 0..10000, the last one has no transition
  EXPECT_EQ(doc["name"], "pendulum-identified");

  EXPECT_TRUE(WithinStandardErrors(doc["A"], doc["A_se"], truth["plant"]["A"], kSigmas));
  EXPECT_TRUE(WithinStandardErrors(doc["B"], doc["B_se"], truth["plant"]["B"], kSigmas));
  // W: for Gaussian noise SE(W_ij) = sqrt((W_ij^2 + W_ii W_jj) / K) (Wishart), around the
  // spec's W = I: sqrt(2 / K) on the diagonal, sqrt(1 / K) off it.
  const double K = 10000;
  const json W_se = {{std::sqrt(2 / K), std::sqrt(1 / K)}, {std::sqrt(1 / K), std::sqrt(2 / K)}};
  EXPECT_TRUE(WithinStandardErrors(doc["W"], W_se, truth["plant"]["W"], kSigmas));
  EXPECT_EQ(doc["P0"], doc["W"]);  // the documented P0 = W_hat

  const json& loss = doc["loss"];
  EXPECT_EQ(loss["model"], "bernoulli");
  EXPECT_NEAR(loss["p"].get<double>(), truth["loss"]["p"].get<double>(), kSigmas * loss["p_se"].get<double>());
  // Bernoulli's binomial SE, sqrt(p (1 - p) / K), from the reported p.
  const double p = loss["p"];
  EXPECT_DOUBLE_EQ(loss["p_se"].get<double>(), std::sqrt(p * (1 - p) / K));
  EXPECT_TRUE(loss["q"].is_null());
  EXPECT_TRUE(loss["q_se"].is_null());

  // The gain: fitted over the received steps; with the spec's 8-bit quantizer u = -L x_hat,
  // so the fit is not exact and says so.
  ASSERT_TRUE(doc["gain"].is_object());
  EXPECT_EQ(doc["gain"]["rows"].get<int>() + doc["loss"]["off_steps"].get<int>(), 10000);
  EXPECT_GT(doc["gain"]["relative_residual"].get<double>(), 0.0);

  const json& summary = doc["summary"];
  EXPECT_EQ(summary["method"], "ceres DENSE_QR");
  EXPECT_EQ(summary["termination"], "converged");
  EXPECT_GE(summary["iterations"].get<int>(), 1);
  EXPECT_GE(summary["seconds"].get<double>(), 0.0);

  // The written spec: what the JSON reported, infinite capacity, and `covop analyze` takes it.
  const json written = ReadJson(spec);
  EXPECT_EQ(written["plant"]["A"], doc["A"]);
  EXPECT_EQ(written["gain"]["L"], doc["gain"]["L"]);
  EXPECT_EQ(written["channel"]["capacity_bits"], "inf");
  const json analysis = RunJson({"analyze", spec, "--json"});
  EXPECT_EQ(analysis["name"], "pendulum-identified");
  EXPECT_EQ(analysis["bernoulli"]["p"], doc["loss"]["p"]);
  EXPECT_TRUE(analysis["capacity"]["bits"].is_null());
}

TEST_F(CliIdentify, MarkovLogsRecoverPAndQWithinThreeStandardErrors) {
  // two-input-3x3-markov.json: p = 0.1, q = 0.6, LQR gain, infinite capacity;
  // paper-markov-scalar.json: p = 0.05, q = 0.95, L = 2.9, 6-bit quantizer.
  for (const std::string example : {"two-input-3x3-markov.json", "paper-markov-scalar.json"}) {
    SCOPED_TRACE(example);
    const json truth = ReadJson(Example(example));
    const std::string log = SimulateLog(Example(example), "markov.csv");
    const std::string spec = (work_ / "identified.json").string();
    const json doc = RunJson({"identify", log, "--model", "markov", "--write-spec", spec, "--json"});
    const json& loss = doc["loss"];
    EXPECT_EQ(loss["model"], "markov");
    EXPECT_NEAR(loss["p"].get<double>(), truth["loss"]["p"].get<double>(), kSigmas * loss["p_se"].get<double>());
    EXPECT_NEAR(loss["q"].get<double>(), truth["loss"]["q"].get<double>(), kSigmas * loss["q_se"].get<double>());
    // The chain's binomial SEs from its pair counts.
    const double p = loss["p"], q = loss["q"];
    EXPECT_DOUBLE_EQ(loss["p_se"].get<double>(), std::sqrt(p * (1 - p) / loss["on_pairs"].get<double>()));
    EXPECT_DOUBLE_EQ(loss["q_se"].get<double>(), std::sqrt(q * (1 - q) / loss["off_pairs"].get<double>()));
    // A 1x1 matrix in a spec may be a plain number; identify always writes arrays of rows.
    const auto rows = [](const json& M) { return M.is_number() ? json{{M}} : M; };
    EXPECT_TRUE(WithinStandardErrors(doc["A"], doc["A_se"], rows(truth["plant"]["A"]), kSigmas));
    EXPECT_TRUE(WithinStandardErrors(doc["B"], doc["B_se"], rows(truth["plant"]["B"]), kSigmas));

    const json written = ReadJson(spec);
    EXPECT_EQ(written["loss"]["model"], "markov");
    EXPECT_FALSE(written["loss"].contains("pi0"));  // stationary start, as documented
    const json analysis = RunJson({"analyze", spec, "--json"});
    EXPECT_EQ(analysis["markov"]["p"], loss["p"]);
    EXPECT_EQ(analysis["markov"]["q"], loss["q"]);
  }
}

TEST_F(CliIdentify, ExactStateFeedbackGivesTheSpecsGainBack) {
  // two-input-3x3-markov.json has infinite capacity, so u_k = -L x_k exactly on received
  // steps: the refit equals the LQR gain `covop analyze` designs for the spec.
  const std::string log = SimulateLog(Example("two-input-3x3-markov.json"), "exact.csv");
  const json doc = RunJson({"identify", log, "--write-spec", (work_ / "s.json").string(), "--json"});
  const json designed = RunJson({"analyze", Example("two-input-3x3-markov.json"), "--json"});
  ASSERT_TRUE(doc["gain"].is_object());
  std::vector<std::vector<double>> L = designed["gain"]["L"];
  EXPECT_TRUE(cli_test::NearMatrix(doc["gain"]["L"], L, kExactGainRefit));
  EXPECT_LE(doc["gain"]["relative_residual"].get<double>(), kExactGainRefit);
}

TEST_F(CliIdentify, HumanReportNameAndRobustLoss) {
  const std::string log = SimulateLog(Example("pendulum-2x2.json"), "p.csv");
  const std::string spec = (work_ / "robust.json").string();
  const RunResult r = Run({"identify", log, "--write-spec", spec, "--robust", "huber", "--robust-scale", "2",
                           "--name", "my-plant"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  for (const std::string& needle : std::vector<std::string>{"A (+- standard error)", "B (+- standard error)", "W (residual covariance)",
                                   "loss (bernoulli): p = ", "gain: L = ", "ceres: ceres DENSE_QR: converged",
                                   "capacity is not identifiable", "spec written to " + spec})
    EXPECT_NE(r.out.find(needle), std::string::npos) << needle << "\n" << r.out;
  const json written = ReadJson(spec);
  EXPECT_EQ(written["name"], "my-plant");
  EXPECT_NE(written["description"].get<std::string>().find("huber(2)"), std::string::npos);
  const json doc = RunJson({"identify", log, "--write-spec", spec, "--robust", "cauchy", "--json"});
  EXPECT_EQ(doc["summary"]["method_requested"], "cauchy(1)");
  EXPECT_EQ(doc["robust"]["loss"], "cauchy");
}

TEST_F(CliIdentify, BadInputExitsTwoAndWritesNothing) {
  const std::string good = SimulateLog(Example("pendulum-2x2.json"), "good.csv");
  const auto write = [this](const std::string& name, const std::string& text) { return WriteSpec(name, text); };
  const std::string header = "k,x1,u1,received\n";
  const std::string columns = write("columns.csv", header + "0,1,2,1\n1,1,0\n");
  const std::string wrong_header = write("header.csv", "k,x1,y1,received\n0,1,2,1\n1,1,0,0\n");
  const std::string not_finite = write("nan.csv", header + "0,1,2,1\n1,nan,0,0\n");
  const std::string received = write("received.csv", header + "0,1,2,2\n1,1,0,0\n");
  const std::string too_few = write("few.csv", header + "0,1,-0.5,1\n1,0.4,0,0\n2,0.3,0,0\n");  // K = 2 <= n + m
  const std::string never_off = write("never_off.csv", header + "0,1,-0.5,1\n1,0.4,0.1,1\n2,0.3,-0.2,1\n3,-0.2,0.3,1\n4,0.5,0,0\n");
  fs::create_directories(work_ / "folder.json");
  const std::string missing = (work_ / "missing.csv").string();

  const std::string spec = (work_ / "out.json").string();
  const std::vector<std::pair<std::vector<std::string>, std::string>> cases = {
      {{"identify", missing, "--write-spec", spec}, missing},
      {{"identify", columns, "--write-spec", spec}, columns},
      {{"identify", wrong_header, "--write-spec", spec}, wrong_header},
      {{"identify", not_finite, "--write-spec", spec}, not_finite},
      {{"identify", received, "--write-spec", spec}, received},
      {{"identify", too_few, "--write-spec", spec}, "log"},
      {{"identify", never_off, "--model", "markov", "--write-spec", spec}, "loss"},
      {{"identify", good, "--write-spec", (work_ / "folder.json").string()}, "--write-spec"},
      {{"identify", good, "--write-spec", (work_ / "no" / "such" / "s.json").string()}, "--write-spec"},
      {{"identify", good, "--write-spec", spec, "--model", "gilbert"}, "--model"},
      {{"identify", good, "--write-spec", spec, "--robust", "tukey"}, "--robust"},
      {{"identify", good, "--write-spec", spec, "--robust-scale", "0"}, "--robust-scale"},
      {{"identify", good, "--write-spec", spec, "--robust-scale", "-2"}, "--robust-scale"},
      // Huber weights a / ||r_k|| ~ 1e-12 sum below n + m: W cannot be estimated.
      {{"identify", good, "--write-spec", spec, "--robust", "huber", "--robust-scale", "1e-12"}, "--robust-scale"},
  };
  const std::set<std::string> before = WorkFiles();
  for (auto [args, field] : cases) {
    args.push_back("--json");
    const RunResult r = Run(args);
    EXPECT_EQ(r.exit_code, 2) << r.command << "\n" << r.err;
    const json error = ErrorObject(r.err);
    ASSERT_TRUE(error.is_object()) << r.command << "\n" << r.err;
    EXPECT_EQ(error["error"]["field"], field) << r.command << "\n" << r.err;
    EXPECT_TRUE(r.out.empty()) << r.command << "\n" << r.out;
    EXPECT_EQ(WorkFiles(), before) << r.command;  // no spec, no temporary file
  }
}

/// Rewrites a `covop simulate --log` CSV (k,x1..x4,u1,received) keeping only the state
/// columns `keep` (1-based) and renaming them x1, x2, ...
std::string KeepStateColumns(const std::string& text, const std::vector<int>& keep, int n) {
  std::istringstream in(text);
  std::ostringstream out;
  bool header = true;
  for (std::string line; std::getline(in, line);) {
    if (line.empty()) continue;
    std::vector<std::string> cells;
    std::stringstream row(line);
    for (std::string cell; std::getline(row, cell, ',');) cells.push_back(cell);
    std::vector<std::string> kept = {cells[0]};
    for (std::size_t i = 0; i < keep.size(); ++i) kept.push_back(header ? "x" + std::to_string(i + 1) : cells[keep[i]]);
    for (std::size_t c = 1 + n; c < cells.size(); ++c) kept.push_back(cells[c]);
    for (std::size_t c = 0; c < kept.size(); ++c) out << (c ? "," : "") << kept[c];
    out << "\n";
    header = false;
  }
  return out.str();
}

// The partial-state case: a log of the 4-state cart-pole holding only the position and the angle
// was identified as a stable 2-state model with p* = 1. Now it is refused (exit 2, field
// "log", a message that says why), or identified with a loud warning on request.
TEST_F(CliIdentify, APartialStateLogIsRefusedOrWarnedLoudly) {
  const std::string full = SimulateLog(Example("cartpole-100hz.json"), "cartpole.csv");
  const std::string partial = WriteSpec("partial.csv", KeepStateColumns(ReadFile(full), {1, 3}, 4));
  const RunResult refused = Run({"identify", partial, "--json"});
  EXPECT_EQ(refused.exit_code, 2) << refused.err;
  const json error = ErrorObject(refused.err);
  ASSERT_TRUE(error.is_object()) << refused.err;
  EXPECT_EQ(error["error"]["field"], "log");
  EXPECT_NE(refused.err.find("full state"), std::string::npos) << refused.err;
  EXPECT_TRUE(refused.out.empty());

  const json allowed = RunJson({"identify", partial, "--allow-partial-state", "--json"});
  EXPECT_EQ(allowed["full_state"]["passed"], false);
  EXPECT_EQ(allowed["full_state"]["allowed_partial"], true);
  ASSERT_FALSE(allowed["warnings"].empty());
  EXPECT_EQ(allowed["warnings"][0].get<std::string>().rfind("PARTIAL STATE", 0), 0u) << allowed["warnings"].dump();
  const RunResult text = Run({"identify", partial, "--allow-partial-state"});
  EXPECT_EQ(text.exit_code, 0) << text.err;
  EXPECT_NE(text.out.find("warning: PARTIAL STATE"), std::string::npos) << text.out;
  EXPECT_NE(text.out.find("full state: NOT consistent"), std::string::npos) << text.out;

  // The full log passes, and its p* comes with an interval that holds the point estimate.
  const json ok = RunJson({"identify", full, "--json"});
  EXPECT_EQ(ok["full_state"]["passed"], true) << ok["full_state"].dump();
  ASSERT_TRUE(ok["critical_p"].is_object());
  EXPECT_LE(ok["critical_p"]["lower"].get<double>(), ok["critical_p"]["estimate"].get<double>());
  EXPECT_GE(ok["critical_p"]["upper"].get<double>(), ok["critical_p"]["estimate"].get<double>());
}

// Without --write-spec the estimate is printed and nothing is written; a log with its own
// header is read through --columns (here the pendulum log with the header
// t,pos,vel,force,received and times in seconds) and gives the same estimates.
TEST_F(CliIdentify, NamedColumnsAndNoSpecWritten) {
  const std::string log = SimulateLog(Example("pendulum-2x2.json"), "pendulum.csv");
  const std::set<std::string> before = WorkFiles();
  const json plain = RunJson({"identify", log, "--json"});
  EXPECT_TRUE(plain["spec_path"].is_null());
  EXPECT_EQ(WorkFiles(), before) << "nothing written without --write-spec";
  ASSERT_TRUE(plain["critical_p"].is_object());
  const RunResult text = Run({"identify", log});
  EXPECT_EQ(text.exit_code, 0) << text.err;
  EXPECT_NE(text.out.find("no spec written"), std::string::npos) << text.out;
  EXPECT_NE(text.out.find("95 % interval"), std::string::npos) << text.out;

  // The same log with named columns: t in seconds (dt = 0.01), an extra column ignored.
  std::istringstream in(ReadFile(log));
  std::ostringstream named;
  named << "t,pos,vel,force,received,note\n";
  std::string line;
  std::getline(in, line);  // k,x1,x2,u1,received
  for (int k = 0; std::getline(in, line); ++k) {
    if (line.empty()) continue;
    char t[32];
    std::snprintf(t, sizeof t, "%.2f", 0.01 * k);
    named << t << line.substr(line.find(',')) << ",x\n";
  }
  const std::string renamed = WriteSpec("named.csv", named.str());
  const json mapped =
      RunJson({"identify", renamed, "--columns", "k=t,x1=pos,x2=vel,u1=force,received=received", "--json"});
  EXPECT_EQ(mapped["A"], plain["A"]);
  EXPECT_EQ(mapped["B"], plain["B"]);
  EXPECT_EQ(mapped["loss"]["p"], plain["loss"]["p"]);
  const RunResult bad = Run({"identify", renamed, "--columns", "x1=pos,received=received", "--json"});
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_EQ(ErrorObject(bad.err)["error"]["field"], "--columns") << bad.err;
  const RunResult unmapped = Run({"identify", renamed, "--json"});
  EXPECT_EQ(unmapped.exit_code, 2);
  EXPECT_NE(unmapped.err.find("--columns"), std::string::npos) << "the header error points at --columns: " << unmapped.err;
}

// ---- output logs (k,y1..yp,u1..um[,received]) ----------------------------------------------

/// The plant of the output-log tests: A = T diag(0.9, [[0.7, 0.3], [-0.3, 0.7]]) T^{-1}
/// (eigenvalues 0.9, 0.7 +- 0.3i), B = [1; 0.5; -0.3], C = [1, 0, 0.5], W = 0.1 I,
/// V = 0.05; the input u ~ N(0, 1) white (open loop).
struct OutputPlant {
  Eigen::MatrixXd A, B, C;
  OutputPlant() {
    Eigen::MatrixXd A0(3, 3), T(3, 3);
    A0 << 0.9, 0, 0, 0, 0.7, 0.3, 0, -0.3, 0.7;
    T << 1, 0.5, 0, 0.2, 1, 0.3, 0, -0.4, 1;
    A = T * A0 * T.inverse();
    B.resize(3, 1);
    B << 1, 0.5, -0.3;
    C.resize(1, 3);
    C << 1, 0, 0.5;
  }
  double markov(int k) const {  ///< C A^{k-1} B
    Eigen::MatrixXd power = Eigen::MatrixXd::Identity(3, 3);
    for (int i = 1; i < k; ++i) power = power * A;
    return (C * power * B)(0, 0);
  }
};

/// `samples` rows k,y1,u1[,received] of the plant from x_0 = 0 (Philox streams 0, 1, 2
/// of seed 5 for w, v, u), received_k = 0 on every tenth step; 17 significant digits.
std::string OutputLogText(int samples, bool with_received) {
  const OutputPlant plant;
  const Eigen::MatrixXd w = std::sqrt(0.1) * standard_normal_matrix(3, samples, 5, 0);
  const Eigen::MatrixXd v = std::sqrt(0.05) * standard_normal_matrix(1, samples, 5, 1);
  const Eigen::MatrixXd u = standard_normal_matrix(1, samples, 5, 2);
  std::ostringstream text;
  text.precision(17);
  text << (with_received ? "k,y1,u1,received\n" : "k,y1,u1\n");
  Eigen::VectorXd x = Eigen::VectorXd::Zero(3);
  for (int k = 0; k < samples; ++k) {
    const double y = (plant.C * x)(0) + v(0, k);
    text << k << "," << y << "," << u(0, k);
    if (with_received) text << "," << (k % 10 == 0 ? 0 : 1);
    text << "\n";
    x = plant.A * x + plant.B * u(0, k) + w.col(k);
  }
  return text.str();
}

TEST_F(CliIdentify, OutputLogRecoversTheMarkovParametersAndWritesAnAnalysableSpec) {
  const std::string log = WriteSpec("output.csv", OutputLogText(10000, true));
  const std::string spec = (work_ / "identified.json").string();
  const json doc = RunJson({"identify", log, "--order", "3", "--write-spec", spec, "--json"});
  EXPECT_EQ(doc["command"], "identify");
  EXPECT_EQ(doc["kind"], "output");
  EXPECT_EQ(doc["samples"], 10000);
  EXPECT_EQ(doc["order"], 3);
  EXPECT_EQ(doc["p"], 1);
  EXPECT_EQ(doc["m"], 1);
  EXPECT_EQ(doc["spec_path"], spec);
  EXPECT_EQ(doc["name"], "output-identified");
  for (const char* key : {"A", "B", "C", "K", "innovation_covariance", "W", "V", "hankel_singular_values",
                          "past_window", "noise_identifiable", "warnings", "summary"})
    EXPECT_TRUE(doc.contains(key)) << key;
  EXPECT_EQ(doc["C"].size(), 1u);
  EXPECT_EQ(doc["C"][0].size(), 3u);
  // The Markov parameters h_k = C A^{k-1} B, k = 1..10, within 3 SE of the plant's
  // (computed from OutputPlant; e.g. h_1 = C B = 1 - 0.15 = 0.85).
  const OutputPlant plant;
  ASSERT_EQ(doc["markov_parameters"].size(), 10u);
  EXPECT_NEAR(plant.markov(1), 0.85, kFewRoundings);
  for (int k = 1; k <= 8; ++k) {
    const json& h = doc["markov_parameters"][static_cast<std::size_t>(k - 1)];
    EXPECT_EQ(h["k"], k);
    const double value = h["value"][0][0], se = h["standard_error"][0][0];
    EXPECT_GT(se, 0.0);
    EXPECT_LE(std::abs(value - plant.markov(k)), kSigmas * se) << "h_" << k << " = " << value << " +- " << se
                                                                << ", true " << plant.markov(k);
  }
  EXPECT_EQ(doc["summary"]["method"],
            "subspace (VARX + Ho–Kalman) for A, B, C, K; autocovariance least squares by Ceres for W, V");
  EXPECT_EQ(doc["summary"]["termination"], "converged");
  // received_k = 0 on every tenth of the 10000 rows: p = 1000 / 10000 = 0.1 exactly.
  EXPECT_EQ(doc["loss"]["model"], "bernoulli");
  EXPECT_DOUBLE_EQ(doc["loss"]["p"].get<double>(), 0.1);
  EXPECT_FALSE(doc["noise_identifiable"].get<bool>());  // 7 unknowns in (W, V), 4 numbers in (K, Sigma)

  const json written = ReadJson(spec);
  EXPECT_EQ(written["plant"]["A"], doc["A"]);
  EXPECT_EQ(written["plant"]["C"], doc["C"]);
  EXPECT_EQ(written["plant"]["V"], doc["V"]);
  EXPECT_EQ(written["estimator"]["type"], "kalman");
  EXPECT_TRUE(written["gain"].contains("lqr"));
  EXPECT_EQ(written["channel"]["capacity_bits"], "inf");
  const RunResult analysis = Run({"analyze", spec, "--json"});
  EXPECT_EQ(analysis.exit_code, 0) << analysis.err;
  EXPECT_EQ(json::parse(analysis.out)["name"], "output-identified");

  // The text report runs and names the method.
  const RunResult text = Run({"identify", log, "--order", "3"});
  EXPECT_EQ(text.exit_code, 0) << text.err;
  EXPECT_NE(text.out.find("Markov parameters"), std::string::npos) << text.out;
  EXPECT_NE(text.out.find("no spec written"), std::string::npos) << text.out;
}

TEST_F(CliIdentify, OutputLogWithoutReceivedIsLossless) {
  const std::string log = WriteSpec("plain.csv", OutputLogText(4000, false));
  const std::string spec = (work_ / "lossless.json").string();
  const json doc = RunJson({"identify", log, "--order", "3", "--past", "12", "--write-spec", spec, "--json"});
  EXPECT_EQ(doc["kind"], "output");
  EXPECT_EQ(doc["past_window"], 12);
  EXPECT_TRUE(doc["loss"].is_null());
  EXPECT_EQ(ReadJson(spec)["loss"]["p"], 0.0);  // the documented lossless link
  const RunResult analysis = Run({"analyze", spec, "--json"});
  EXPECT_EQ(analysis.exit_code, 0) << analysis.err;
}

TEST_F(CliIdentify, OutputLogBadInputExitsTwoAndWritesNothing) {
  const std::string good = WriteSpec("good.csv", OutputLogText(2000, false));
  const std::string state = SimulateLog(Example("pendulum-2x2.json"), "state.csv");
  const std::string zero_u = WriteSpec("zero.csv", [] {
    std::string text = "k,y1,u1\n";
    for (int k = 0; k < 500; ++k) text += std::to_string(k) + "," + std::to_string(std::sin(0.1 * k)) + ",0\n";
    return text;
  }());
  const std::string spec = (work_ / "out.json").string();
  const std::vector<std::pair<std::vector<std::string>, std::string>> cases = {
      {{"identify", good, "--order", "0", "--write-spec", spec}, "--order"},
      {{"identify", good, "--past", "2", "--write-spec", spec}, "--past"},
      {{"identify", good, "--order", "3", "--past", "4", "--write-spec", spec}, "--past"},
      {{"identify", good, "--markov-horizon", "0", "--write-spec", spec}, "--markov-horizon"},
      {{"identify", good, "--robust", "huber", "--write-spec", spec}, "--robust"},
      {{"identify", good, "--allow-partial-state", "--write-spec", spec}, "--allow-partial-state"},
      {{"identify", state, "--order", "2", "--write-spec", spec}, "--order"},
      {{"identify", zero_u, "--write-spec", spec}, "log"},  // no excitation: not identifiable
  };
  const std::set<std::string> before = WorkFiles();
  for (auto [args, field] : cases) {
    args.push_back("--json");
    const RunResult r = Run(args);
    EXPECT_EQ(r.exit_code, 2) << r.command << "\n" << r.err;
    const json error = ErrorObject(r.err);
    ASSERT_TRUE(error.is_object()) << r.command << "\n" << r.err;
    EXPECT_EQ(error["error"]["field"], field) << r.command << "\n" << r.err;
    EXPECT_TRUE(r.out.empty()) << r.command << "\n" << r.out;
    EXPECT_EQ(WorkFiles(), before) << r.command;
  }
}

}  // namespace
}  // namespace covop
