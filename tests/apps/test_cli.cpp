// End-to-end tests of the `covop` executable (docs/cli.md): the binary is run as
// a user would run it (apps/cli_runner.hpp), with stdout, stderr and the exit code
// captured. Reference numbers carry their provenance next to them: a closed form, or the
// public reference values. Every
// run's stdout is checked for NaN (the CLI must never print one as an answer).
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "apps/cli_runner.hpp"
#include "covop/core/version.hpp"
#include "support/tolerances.hpp"

using covop::testing::kBenchResidual;
using covop::testing::kClosedForm;
using covop::testing::kCovarianceAgreement;
using covop::testing::kQuoted12Digits;
using covop::testing::kSolveResidual;

namespace covop {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using cli_test::CliFixture;
using cli_test::ErrorObject;
using cli_test::Example;
using cli_test::kExamples;
using cli_test::Near;
using cli_test::NearMatrix;
using cli_test::ReadFile;
using cli_test::RunResult;
using covop::testing::kAgreement;
using covop::testing::kBisectionBracket;
using covop::testing::kCostAcrossSolvers;
using covop::testing::kCriticalClosedForm;
using covop::testing::kEquivalentModels;
using covop::testing::kFewRoundings;
using covop::testing::kLqgCostBoundsClosedForm;
using covop::testing::kQuoted12DigitsSlack;
using covop::testing::kRecomputed;
using covop::testing::kScalarRiccatiClosedForm;
using covop::testing::kSmallSolveClosedForm;
using covop::testing::kTransientConverged;
using covop::testing::kUndecidedProbes;

constexpr double kEps = std::numeric_limits<double>::epsilon();

// ---- --version and --help ----------------------------------------------------------------

class CliBasics : public CliFixture {};

TEST_F(CliBasics, VersionPrintsTheVersion) {
  const RunResult r = Run({"--version"});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find(kVersion), std::string::npos) << r.out;
}

TEST_F(CliBasics, HelpExitsZeroAndListsTheCommands) {
  const RunResult r = Run({"--help"});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  for (const char* command : {"analyze", "lyapunov", "bench"})
    EXPECT_NE(r.out.find(command), std::string::npos) << command << " missing from:\n" << r.out;
}

TEST_F(CliBasics, EveryCommandHasHelp) {
  const std::vector<std::vector<std::string>> commands = {
      {"analyze", "--help"}, {"lyapunov", "--help"}, {"bench", "--help"}, {"bench", "lyapunov", "--help"}};
  for (const auto& args : commands) {
    const RunResult r = Run(args);
    EXPECT_EQ(r.exit_code, 0) << r.command << "\n" << r.err;
    EXPECT_NE(r.out.find("Usage"), std::string::npos) << r.command << "\n" << r.out;
  }
  const RunResult analyze = Run({"analyze", "--help"});
  for (const char* flag : {"--p", "--q", "--json", "--output"})
    EXPECT_NE(analyze.out.find(flag), std::string::npos) << flag;
}

TEST_F(CliBasics, NoCommandIsBadInput) {
  const RunResult r = Run({});
  EXPECT_EQ(r.exit_code, 2) << r.err;
}

// ---- analyze: reference values -----------------------------------------------------------

class CliAnalyze : public CliFixture {};

TEST_F(CliAnalyze, PaperBernoulliScalarReferenceValues) {
  const std::string spec = Example("paper-bernoulli-scalar.json");
  const json j = RunJson({"analyze", spec, "--json"});
  ASSERT_TRUE(j.is_object());
  // Provenance header.
  EXPECT_EQ(j["covop_version"], kVersion);
  EXPECT_EQ(j["name"], "paper-bernoulli-scalar");
  ASSERT_TRUE(j["spec_hash"].is_string());
  EXPECT_EQ(j["spec_hash"].get<std::string>().rfind("fnv1a64:", 0), 0u) << j["spec_hash"];

  // The spec: a = 3.3, b = 1, l = 2.9, so a - b l = 0.4; p = 0.05, C = 6, W = 1.
  EXPECT_EQ(j["gain"]["source"], "given");
  EXPECT_TRUE(NearMatrix(j["gain"]["L"], {{2.9}}, kClosedForm));  // the spec's L, as [[...]]

  const json& b = j["bernoulli"];
  // Scalar closed form: rho(T_p) = p a^2 + (1 - p)(a - bl)^2 < 1  <=>  p < (1 - c^2)/(a^2 - c^2).
  const double critical = (1 - 0.16) / (10.89 - 0.16);  // = 0.078285181733458
  EXPECT_TRUE(Near(b["critical_p_exact"], critical, kClosedForm));
  EXPECT_TRUE(Near(b["critical_p_exact"], 0.078285181733458, kQuoted12Digits));
  // Theorem 7 (||A - BL||_2 = 0.4 < 1) gives the same value for a scalar plant.
  EXPECT_TRUE(Near(b["critical_p_paper"], critical, kClosedForm));
  // rho at p = 0.05: 0.05 * 10.89 + 0.95 * 0.16 = 0.6965.
  const double rho = 0.05 * 10.89 + 0.95 * 0.16;
  EXPECT_TRUE(Near(b["operator_spectral_radius"], rho, kClosedForm));
  EXPECT_TRUE(Near(b["operator_spectral_radius"], 0.6965, kQuoted12Digits));
  EXPECT_EQ(b["mean_square_stable"], true);
  // Scalar steady state: P = rho P + W, so P = W / (1 - rho) = 3.294892915980.
  EXPECT_TRUE(NearMatrix(b["steady_state_covariance"], {{1.0 / (1.0 - rho)}}, kClosedForm));
  EXPECT_TRUE(NearMatrix(b["steady_state_covariance"], {{3.294892915980}}, kQuoted12Digits));
  // Almost-sure condition p log|a| + (1-p) log|a - bl| < 0: the public reference value.
  EXPECT_TRUE(Near(b["almost_sure_critical_p"], 0.434217135844, kQuoted12Digits));

  const json& c = j["capacity"];
  EXPECT_TRUE(Near(c["bits"], 6, kClosedForm));
  // Paper's Theorem 4 at C = 6 (the public reference values).
  EXPECT_TRUE(Near(c["paper_critical_p"], 0.0780340831305, kQuoted12Digits));
  EXPECT_TRUE(Near(c["paper_variance"], 3.32531282347, kQuoted12Digits));
  EXPECT_TRUE(Near(c["paper_floor_bits"], 1.97708035929, kQuoted12Digits));
  // Data-rate theorem: (p + (1-p) 2^(-2C)) a^2 < 1  <=>  p < (1/a^2 - 2^-12)/(1 - 2^-12).
  const double tail = std::ldexp(1.0, -12);
  EXPECT_TRUE(Near(c["erasure_critical_p"], (1 / 10.89 - tail) / (1 - tail), kClosedForm));
  EXPECT_TRUE(Near(c["erasure_critical_p"], 0.0916055885753, kQuoted12Digits));
  // Data-rate floor sum log2|lambda_u| = log2 3.3 (every plant).
  EXPECT_TRUE(Near(c["data_rate_floor_bits"], std::log2(3.3), kClosedForm));
}

TEST_F(CliAnalyze, Pendulum2x2ReferenceValues) {
  const json j = RunJson({"analyze", Example("pendulum-2x2.json"), "--json"});
  ASSERT_TRUE(j.is_object());
  EXPECT_EQ(j["name"], "pendulum-2x2");
  EXPECT_EQ(j["gain"]["source"], "lqr");
  // All values below: the list of public reference values (independent computation).
  EXPECT_TRUE(NearMatrix(j["gain"]["L"], {{0.669990468761, 1.497029855453}}, kQuoted12Digits));
  EXPECT_TRUE(Near(j["norms"]["A_spectral_norm"], 1.756487401454, kQuoted12Digits));
  EXPECT_TRUE(Near(j["norms"]["closed_loop_spectral_norm"], 1.741887705921, kQuoted12Digits));
  // rho(A) of the upper-triangular A = [[1.2, 1], [0, 1.1]] is its largest diagonal entry.
  EXPECT_TRUE(Near(j["norms"]["A_spectral_radius"], 1.2, kClosedForm));
  ASSERT_TRUE(j["norms"]["closed_loop_spectral_radius"].is_number());
  EXPECT_LT(j["norms"]["closed_loop_spectral_radius"].get<double>(), 1.0);  // LQR stabilizes

  const json& b = j["bernoulli"];
  EXPECT_TRUE(b["critical_p_paper"].is_null()) << "||A - BL||_2 > 1: Theorem 7 does not apply";
  EXPECT_TRUE(Near(b["critical_p_exact"], 0.413218139362, kQuoted12Digits));
  EXPECT_TRUE(Near(b["p"], 0.1, kClosedForm));
  EXPECT_TRUE(Near(b["operator_spectral_radius"], 0.457334334497, kQuoted12Digits));
  EXPECT_EQ(b["mean_square_stable"], true);
  EXPECT_TRUE(NearMatrix(b["steady_state_covariance"],
                         {{6.560706454383, -2.898464256984}, {-2.898464256984, 3.069603376833}},
                         kQuoted12Digits));

  const json& c = j["capacity"];
  EXPECT_TRUE(Near(c["bits"], 8, kClosedForm));
  EXPECT_TRUE(c["paper_critical_p"].is_null()) << "vector plant";
  EXPECT_TRUE(c["erasure_critical_p"].is_null()) << "vector plant";
  EXPECT_TRUE(c["paper_floor_bits"].is_null()) << "vector plant";
  // Data-rate floor: both eigenvalues 1.2 and 1.1 are unstable: log2(1.2 * 1.1).
  EXPECT_TRUE(Near(c["data_rate_floor_bits"], std::log2(1.2 * 1.1), kClosedForm));
}

TEST_F(CliAnalyze, POverrideOutsideTheStableRegion) {
  const json j = RunJson({"analyze", Example("paper-bernoulli-scalar.json"), "--p", "0.2", "--json"});
  const json& b = j["bernoulli"];
  EXPECT_TRUE(Near(b["p"], 0.2, kClosedForm));
  EXPECT_EQ(b["mean_square_stable"], false);
  EXPECT_TRUE(b["steady_state_covariance"].is_null());
  // p a^2 + (1 - p)(a - bl)^2 = 0.2 * 10.89 + 0.8 * 0.16 = 2.306.
  EXPECT_TRUE(Near(b["operator_spectral_radius"], 0.2 * 10.89 + 0.8 * 0.16, kClosedForm));
  // p* does not depend on p.
  EXPECT_TRUE(Near(b["critical_p_exact"], 0.078285181733458, kQuoted12Digits));
  // Outside Theorem 4's condition the paper gives no variance (null, not NaN).
  EXPECT_TRUE(j["capacity"]["paper_variance"].is_null());
}

TEST_F(CliAnalyze, SpecWithoutLossLeavesPerPFieldsNull) {
  // a = 2, b = 1, l = 1.5: a - bl = 0.5, p* = (1 - 0.25)/(4 - 0.25) = 0.2 (scalar closed form).
  const std::string spec = WriteSpec("no-loss.json", R"({"name": "no-loss", "plant": {"A": 2, "B": 1}, "gain": {"L": 1.5}})");
  const json j = RunJson({"analyze", spec, "--json"});
  const json& b = j["bernoulli"];
  EXPECT_TRUE(b["p"].is_null());
  EXPECT_TRUE(b["steady_state_covariance"].is_null());
  EXPECT_TRUE(b["operator_spectral_radius"].is_null());
  EXPECT_TRUE(Near(b["critical_p_exact"], 0.75 / 3.75, kClosedForm));
  // Infinite capacity (no channel) is null, and so are the finite-capacity numbers.
  EXPECT_TRUE(j["capacity"]["bits"].is_null());
  EXPECT_TRUE(j["capacity"]["paper_critical_p"].is_null());
  EXPECT_TRUE(Near(j["capacity"]["data_rate_floor_bits"], 1.0, kClosedForm));  // log2 2
}

TEST_F(CliAnalyze, MarkovSpecHasNoBernoulliP) {
  const json j = RunJson({"analyze", Example("two-input-3x3-markov.json"), "--json"});
  const json& b = j["bernoulli"];
  EXPECT_TRUE(b["p"].is_null());
  EXPECT_TRUE(b["steady_state_covariance"].is_null());
  ASSERT_TRUE(b["critical_p_exact"].is_number());
  EXPECT_EQ(j["gain"]["source"], "lqr");  // no gain block: LQR with Q = I, R = I
  // A 2x3 gain for the two-input plant, as an array of rows.
  ASSERT_TRUE(j["gain"]["L"].is_array());
  EXPECT_EQ(j["gain"]["L"].size(), 2u);
}

TEST_F(CliAnalyze, EveryExampleRunsWithoutNan) {
  // Run() checks every stdout for NaN; this covers text and JSON on every example.
  for (const auto& entry : fs::directory_iterator(kExamples)) {
    if (entry.path().extension() != ".json") continue;
    const RunResult text = Run({"analyze", entry.path().string()});
    EXPECT_EQ(text.exit_code, 0) << text.command << "\n" << text.err;
    EXPECT_FALSE(text.out.empty()) << text.command;
    RunJson({"analyze", entry.path().string(), "--json"});
  }
}

// ---- analyze --output ------------------------------------------------------------------

/// Removes wall-clock fields, the only parts of a report that differ between two runs.
json WithoutTimings(json value) {
  if (value.is_object()) {
    for (const char* key : {"seconds", "median_seconds"}) value.erase(key);
    for (auto& [key, child] : value.items()) child = WithoutTimings(child);
  } else if (value.is_array()) {
    for (auto& child : value) child = WithoutTimings(child);
  }
  return value;
}

class CliOutput : public CliFixture {};

TEST_F(CliOutput, JsonFileMatchesStdout) {
  const std::string spec = Example("pendulum-2x2.json");
  const RunResult to_stdout = Run({"analyze", spec, "--json"});
  ASSERT_EQ(to_stdout.exit_code, 0) << to_stdout.err;
  const std::string file = (work_ / "report.json").string();
  const RunResult to_file = Run({"analyze", spec, "--json", "--output", file});
  ASSERT_EQ(to_file.exit_code, 0) << to_file.err;
  EXPECT_TRUE(to_file.out.empty()) << "with --output nothing goes to stdout:\n" << to_file.out;
  EXPECT_EQ(WorkFiles(), (std::set<std::string>{"report.json"}));  // no temporary left
  EXPECT_EQ(WithoutTimings(json::parse(ReadFile(file))), WithoutTimings(json::parse(to_stdout.out)));
}

TEST_F(CliOutput, TextFileMatchesStdoutByteForByte) {
  // At p = 0.2 the scalar example is unstable: no steady-state solve, so the text report
  // carries no timing and two runs agree byte for byte.
  const std::string spec = Example("paper-bernoulli-scalar.json");
  const RunResult to_stdout = Run({"analyze", spec, "--p", "0.2"});
  ASSERT_EQ(to_stdout.exit_code, 0) << to_stdout.err;
  const std::string file = (work_ / "report.txt").string();
  const RunResult to_file = Run({"analyze", spec, "--p", "0.2", "--output", file});
  ASSERT_EQ(to_file.exit_code, 0) << to_file.err;
  EXPECT_TRUE(to_file.out.empty());
  EXPECT_EQ(ReadFile(file), to_stdout.out);
}

TEST_F(CliOutput, ExistingFileIsReplaced) {
  const std::string file = (work_ / "report.json").string();
  std::ofstream(file) << "old contents";
  const RunResult r = Run({"analyze", Example("pendulum-2x2.json"), "--json", "--output", file});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(json::parse(ReadFile(file))["name"], "pendulum-2x2");
  EXPECT_EQ(WorkFiles(), (std::set<std::string>{"report.json"}));
}

TEST_F(CliOutput, FailingRunLeavesNoFile) {
  const std::string spec = WriteSpec("bad.json", R"({"plant": {"A": 2, "B": 1}, "gain": {"L": 1.5}, "loss": {"model": "bernoulli", "p": 1.5}})");
  const std::string file = (work_ / "report.json").string();
  for (const std::string command : {"analyze", "lyapunov"}) {
    const RunResult r = Run({command, spec, "--json", "--output", file});
    EXPECT_EQ(r.exit_code, 2) << r.command << "\n" << r.err;
    EXPECT_EQ(WorkFiles(), (std::set<std::string>{"bad.json"})) << r.command;  // no file, no temporary
  }
}

TEST_F(CliOutput, MissingFolderIsBadInput) {
  const std::string file = (work_ / "no-such-folder" / "report.json").string();
  const RunResult r = Run({"analyze", Example("pendulum-2x2.json"), "--json", "--output", file});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("covop: --output: "), std::string::npos) << r.err;
  const json error = ErrorObject(r.err);
  ASSERT_TRUE(error.is_object()) << r.err;
  EXPECT_EQ(error["error"]["field"], "--output");
  EXPECT_EQ(WorkFiles(), std::set<std::string>{});
}

TEST_F(CliOutput, TargetThatIsAFolderLeavesNoTemporary) {
  // The final rename fails (the target is a directory): the run must fail and must not
  // leave its temporary file behind (all or nothing).
  fs::create_directory(work_ / "report.json");
  const RunResult r = Run({"analyze", Example("pendulum-2x2.json"), "--json", "--output",
                           (work_ / "report.json").string()});
  EXPECT_NE(r.exit_code, 0) << r.err;
  EXPECT_EQ(WorkFiles(), (std::set<std::string>{"report.json"}));
  EXPECT_TRUE(fs::is_directory(work_ / "report.json"));
}

// ---- bad input: exit 2, the field named, no output file -------------------------------

struct BadInput {
  std::string name;                  ///< test name suffix
  std::string spec;                  ///< spec file contents; empty: `args` names the spec
  std::vector<std::string> args;     ///< "SPEC" is replaced by the spec's path
  std::string field;                 ///< the field the message must name
};

std::ostream& operator<<(std::ostream& out, const BadInput& c) { return out << c.name; }

constexpr const char* kScalar = R"("plant": {"A": 2, "B": 1})";

std::string ScalarSpec(const std::string& extra) {
  return std::string("{") + kScalar + ", " + extra + "}";
}

const std::string kPendulum = COVOP_EXAMPLES_DIR "/pendulum-2x2.json";

std::vector<BadInput> BadInputs() {
  const std::vector<std::string> analyze = {"analyze", "SPEC"};
  return {
      {"BWithThreeRowsForTwoByTwoA",
       R"({"plant": {"A": [[1, 0], [0, 1]], "B": [[1], [2], [3]]}, "gain": {"L": [[0, 0]]}})", analyze,
       "plant.B"},
      {"NonSquareA", R"({"plant": {"A": [[1, 0]], "B": [[1]]}, "gain": {"L": [[0, 0]]}})", analyze,
       "plant.A"},
      {"HugeNumberOverflows", R"({"plant": {"A": 1e400, "B": 1}, "gain": {"L": 0.5}})", analyze, "spec"},
      {"NanLiteralIsMalformed", R"({"plant": {"A": NaN, "B": 1}, "gain": {"L": 0.5}})", analyze, "spec"},
      {"BernoulliPAboveOne", ScalarSpec(R"("gain": {"L": 1.5}, "loss": {"model": "bernoulli", "p": 1.5})"),
       analyze, "loss.p"},
      {"MarkovQNegative",
       ScalarSpec(R"("gain": {"L": 1.5}, "loss": {"model": "markov", "p": 0.1, "q": -0.1})"), analyze,
       "loss.q"},
      {"MarkovPQZeroWithoutPi0",
       ScalarSpec(R"("gain": {"L": 1.5}, "loss": {"model": "markov", "p": 0, "q": 0})"), analyze, "loss"},
      {"LqrRNotPositiveDefinite", ScalarSpec(R"("gain": {"lqr": {"Q": 1, "R": 0}})"), analyze,
       "gain.lqr.R"},
      {"LqrQNotPsd", ScalarSpec(R"("gain": {"lqr": {"Q": -1, "R": 1}})"), analyze, "gain.lqr.Q"},
      // Q = diag(0, 1) does not see the unstable mode 2 of A = diag(2, 0.5).
      {"LqrQANotDetectable",
       R"({"plant": {"A": [[2, 0], [0, 0.5]], "B": [[1], [0]]}, "gain": {"lqr": {"Q": [[0, 0], [0, 1]], "R": 1}}})",
       analyze, "gain.lqr.Q"},
      {"WNotPsd", R"({"plant": {"A": 2, "B": 1, "W": -1}, "gain": {"L": 1.5}})", analyze, "plant.W"},
      {"P0NotPsd", R"({"plant": {"A": 2, "B": 1, "P0": -1}, "gain": {"L": 1.5}})", analyze, "plant.P0"},
      // B = [0; 1] cannot reach the unstable mode 2 of A = diag(2, 0.5).
      {"NotStabilizableWithLqr",
       R"({"plant": {"A": [[2, 0], [0, 0.5]], "B": [[0], [1]]}, "gain": {"lqr": {"Q": [[1, 0], [0, 1]], "R": 1}}})",
       analyze, "plant"},
      {"NotStabilizableWithDefaultLqr", R"({"plant": {"A": [[2, 0], [0, 0.5]], "B": [[0], [1]]}})", analyze,
       "plant"},
      {"NegativeCapacity", ScalarSpec(R"("gain": {"L": 1.5}, "channel": {"capacity_bits": -1})"), analyze,
       "channel.capacity_bits"},
      {"UnknownKey", R"({"plant": {"A": 2, "B": 1, "foo": 1}, "gain": {"L": 1.5}})", analyze, "plant.foo"},
      {"TruncatedJson", R"({"plant": {"A": 2, "B": 1)", analyze, "spec"},
      {"MalformedJson", R"({"plant": {"A": 2,, "B": 1}})", analyze, "spec"},
      {"MissingFile", "", {"analyze", "/nonexistent/covop-test/spec.json"}, "spec"},
      {"POverrideAboveOne", "", {"analyze", kPendulum, "--p", "1.5"}, "--p"},
      {"QOverrideOnBernoulliSpec", "", {"analyze", kPendulum, "--q", "0.5"}, "--q"},
      {"LyapunovUnknownMethod", "", {"lyapunov", kPendulum, "--method", "gmres"}, "--method"},
      {"LyapunovRepeatZero", "", {"lyapunov", kPendulum, "--repeat", "0"}, "--repeat"},
      {"LyapunovWithoutLossOrP", ScalarSpec(R"("gain": {"L": 1.5})"), {"lyapunov", "SPEC"}, "--p"},
      {"LyapunovBadSpec", R"({"plant": {"A": 2, "B": 1, "foo": 1}})", {"lyapunov", "SPEC"}, "plant.foo"},
      {"BenchNTooSmall", "", {"bench", "lyapunov", "--n", "1"}, "--n"},
  };
}

class CliBadInput : public CliFixture, public ::testing::WithParamInterface<BadInput> {
 protected:
  /// The case's arguments with SPEC replaced, plus `extra`.
  std::vector<std::string> Arguments(const std::vector<std::string>& extra) {
    const BadInput& c = GetParam();
    std::string spec_path;
    if (!c.spec.empty()) spec_path = WriteSpec("spec.json", c.spec);
    std::vector<std::string> args;
    for (const auto& a : c.args) args.push_back(a == "SPEC" ? spec_path : a);
    args.insert(args.end(), extra.begin(), extra.end());
    return args;
  }
  std::set<std::string> SpecOnly() const {
    return GetParam().spec.empty() ? std::set<std::string>{} : std::set<std::string>{"spec.json"};
  }
};

TEST_P(CliBadInput, ExitsTwoNamingTheField) {
  const BadInput& c = GetParam();
  const RunResult r = Run(Arguments({}));
  EXPECT_EQ(r.exit_code, 2) << r.command << "\nstderr: " << r.err;
  EXPECT_NE(r.err.find("covop: " + c.field + ": "), std::string::npos)
      << "stderr must name '" << c.field << "':\n" << r.err;
  EXPECT_TRUE(ErrorObject(r.err).is_null()) << "JSON error only with --json:\n" << r.err;
  EXPECT_TRUE(r.out.empty()) << "no answer on bad input:\n" << r.out;
}

TEST_P(CliBadInput, JsonErrorObjectNamesTheFieldAndNoFileIsWritten) {
  const BadInput& c = GetParam();
  const bool has_output = c.args[0] != "bench";  // bench writes to stdout only
  std::vector<std::string> extra = {"--json"};
  if (has_output) extra.insert(extra.end(), {"--output", (work_ / "out.json").string()});
  const RunResult r = Run(Arguments(extra));
  EXPECT_EQ(r.exit_code, 2) << r.command << "\nstderr: " << r.err;
  EXPECT_NE(r.err.find("covop: " + c.field + ": "), std::string::npos) << r.err;
  const json error = ErrorObject(r.err);
  ASSERT_TRUE(error.is_object()) << "no {\"error\": ...} line on stderr:\n" << r.err;
  ASSERT_TRUE(error["error"].is_object()) << error.dump();
  EXPECT_EQ(error["error"]["field"], c.field);
  ASSERT_TRUE(error["error"]["message"].is_string()) << error.dump();
  EXPECT_FALSE(error["error"]["message"].get<std::string>().empty());
  EXPECT_TRUE(r.out.empty()) << r.out;
  EXPECT_EQ(WorkFiles(), SpecOnly()) << "an output or temporary file was left";
}

INSTANTIATE_TEST_SUITE_P(CliSpecs, CliBadInput, ::testing::ValuesIn(BadInputs()),
                         [](const ::testing::TestParamInfo<BadInput>& info) { return info.param.name; });

class CliCommandLine : public CliFixture {};

TEST_F(CliCommandLine, UnknownFlagExitsTwo) {
  for (const bool with_json : {false, true}) {
    std::vector<std::string> args = {"analyze", kPendulum, "--bogus"};
    if (with_json) args.push_back("--json");
    const RunResult r = Run(args);
    EXPECT_EQ(r.exit_code, 2) << r.command << "\n" << r.err;
    EXPECT_NE(r.err.find("--bogus"), std::string::npos) << r.err;
    EXPECT_TRUE(r.out.empty()) << r.out;
    const json error = ErrorObject(r.err);
    EXPECT_EQ(error.is_object(), with_json) << r.err;
    if (with_json) {
      EXPECT_TRUE(error["error"]["field"].is_string()) << error.dump();
    }
  }
}

TEST_F(CliCommandLine, MalformedNumberAndMissingValueExitTwo) {
  // CLI11's own parse errors (conversion 106, argument mismatch 109, ...) all map to 2.
  for (const std::vector<std::string>& args :
       {std::vector<std::string>{"analyze", kPendulum, "--p", "abc"},
        std::vector<std::string>{"analyze", kPendulum, "--p"},
        std::vector<std::string>{"analyze"},
        std::vector<std::string>{"bench", "lyapunov"},
        std::vector<std::string>{"frobnicate"}}) {
    const RunResult r = Run(args);
    EXPECT_EQ(r.exit_code, 2) << r.command << "\n" << r.err;
    EXPECT_TRUE(r.out.empty()) << r.command << "\n" << r.out;
  }
}

// ---- lyapunov -----------------------------------------------------------------------------

/// The public reference P for pendulum-2x2.json at its p = 0.1.
const std::vector<std::vector<double>> kPendulumCovariance = {{6.560706454383, -2.898464256984},
                                                              {-2.898464256984, 3.069603376833}};

class CliLyapunov : public CliFixture, public ::testing::WithParamInterface<std::string> {};

TEST_P(CliLyapunov, PendulumCovarianceMatchesReference) {
  const std::string method = GetParam();
  for (const std::string repeat : {"1", "3"}) {
    SCOPED_TRACE("--method " + method + " --repeat " + repeat);
    const json j = RunJson({"lyapunov", kPendulum, "--json", "--method", method, "--repeat", repeat});
    ASSERT_TRUE(j.is_object());
    EXPECT_EQ(j["covop_version"], kVersion);
    EXPECT_EQ(j["name"], "pendulum-2x2");
    EXPECT_EQ(j["mean_square_stable"], true);
    EXPECT_TRUE(NearMatrix(j["P"], kPendulumCovariance, kCovarianceAgreement));
    const json& s = j["summary"];
    ASSERT_TRUE(s.is_object());
    ASSERT_TRUE(s["method"].is_string());
    if (method == "auto") {
      const std::string used = s["method"];
      EXPECT_TRUE(used == "kronecker" || used == "splitting" || used == "krylov") << used;
    } else {
      EXPECT_EQ(s["method"], method);
    }
    ASSERT_TRUE(s["iterations"].is_number_integer()) << s.dump();
    EXPECT_GE(s["iterations"].get<int>(), 1);
    ASSERT_TRUE(s["relative_residual"].is_number()) << s.dump();
    EXPECT_LE(s["relative_residual"].get<double>(), kSolveResidual);
    ASSERT_TRUE(s["median_seconds"].is_number()) << s.dump();
    EXPECT_GE(s["median_seconds"].get<double>(), 0.0);
  }
}

INSTANTIATE_TEST_SUITE_P(CliMethods, CliLyapunov,
                         ::testing::Values("auto", "kronecker", "splitting", "krylov"),
                         [](const ::testing::TestParamInfo<std::string>& info) { return info.param; });

class CliLyapunovUnstable : public CliFixture {};

TEST_F(CliLyapunovUnstable, AboveCriticalPHasNoCovariance) {
  // p = 0.5 > p* = 0.413218139362: not mean-square stable, which is an answer
  // (exit 0), not an error.
  const json j = RunJson({"lyapunov", kPendulum, "--json", "--p", "0.5"});
  EXPECT_TRUE(j["P"].is_null());
  EXPECT_EQ(j["mean_square_stable"], false);
  ASSERT_TRUE(j["operator_spectral_radius"].is_number());
  EXPECT_GE(j["operator_spectral_radius"].get<double>(), 1.0);
  // The text form says so too, without NaN (checked by Run).
  const RunResult text = Run({"lyapunov", kPendulum, "--p", "0.5"});
  EXPECT_EQ(text.exit_code, 0) << text.err;
}

// ---- bench lyapunov -------------------------------------------------------------------

class CliBench : public CliFixture {};

TEST_F(CliBench, SmallRunReportsEveryMethod) {
  // Only the shape of the report and the residuals: speed is a benchmark's job, not a test's.
  const json j = RunJson({"bench", "lyapunov", "--n", "6", "--repeat", "1", "--json"});
  ASSERT_TRUE(j.is_object());
  EXPECT_EQ(j["n"], 6);
  EXPECT_EQ(j["covop_version"], kVersion);
  ASSERT_TRUE(j["methods"].is_object()) << j.dump();
  for (const char* name : {"stein", "krylov", "splitting", "kronecker"}) {
    SCOPED_TRACE(name);
    const json& m = j["methods"][name];
    ASSERT_TRUE(m.is_object()) << j["methods"].dump();
    ASSERT_TRUE(m["median_seconds"].is_number());
    EXPECT_GE(m["median_seconds"].get<double>(), 0.0);
    ASSERT_TRUE(m["relative_residual"].is_number());
    EXPECT_LE(m["relative_residual"].get<double>(), kBenchResidual);
  }
  ASSERT_TRUE(j["ratios"].is_object()) << j.dump();
  EXPECT_FALSE(j["ratios"].empty());
}

TEST_F(CliBench, SameSeedSameProblem) {
  // Seeded: the problem, hence p = p*/2, replays exactly from the seed.
  const json a = RunJson({"bench", "lyapunov", "--n", "5", "--repeat", "1", "--seed", "3", "--json"});
  const json b = RunJson({"bench", "lyapunov", "--n", "5", "--repeat", "1", "--seed", "3", "--json"});
  ASSERT_TRUE(a.contains("p") && b.contains("p"));
  EXPECT_EQ(a["p"], b["p"]);
  EXPECT_EQ(a["seed"], 3);
}

// ---- the network section ----------------------------------------------------------------

class CliNetwork : public CliFixture {};

// The pendulum (pendulum-2x2.json's plant and LQR gain) with Bernoulli losses p = 0.1 on
// the actuator link, holding the last input. Public values from independent dense
// computations on the augmented state [x; u_{k-1}]: rho = 0.772736302865, p* along the
// actuator's p = 0.151276420593 (zero input: 0.413218139362, the paper loop's p*).
TEST_F(CliNetwork, PendulumActuatorHold) {
  const std::string spec = WriteSpec("pendulum-hold.json", R"({
    "plant": {"A": [[1.2, 1.0], [0.0, 1.1]], "B": [[0.0], [1.0]]},
    "gain": {"lqr": {"Q": [[1, 0], [0, 1]], "R": [[1]]}},
    "network": {"actuator": {"loss": {"model": "bernoulli", "p": 0.1}, "on_loss": "hold"}}})");
  const json j = RunJson({"analyze", spec, "--json"});
  const json& net = j["network"];
  ASSERT_TRUE(net.is_object()) << j.dump(2);
  EXPECT_EQ(net["modes"]["count"], 2);
  EXPECT_EQ(net["augmented_states"], 3);
  EXPECT_NEAR(net["operator_spectral_radius"].get<double>(), 0.772736302865, kQuoted12DigitsSlack);
  EXPECT_EQ(net["mean_square_stable"], true);
  EXPECT_TRUE(net["lq_cost"].is_number());
  EXPECT_EQ(net["lq_cost_weights"], "gain.lqr");
  const json& along = net["critical"]["network.actuator.loss.p"];
  EXPECT_NEAR(along["value"].get<double>(), 0.151276420593, kQuoted12DigitsSlack);
  EXPECT_EQ(along["certified"], true);
  // The admissible set along the actuator's p: one interval [0, p*) (the pencil's other
  // root, 0.9457, lies inside the unstable stretch).
  ASSERT_EQ(along["admissible"].size(), 1u) << along.dump();
  EXPECT_EQ(along["admissible"][0]["lower"], 0.0);
  EXPECT_EQ(along["admissible"][0]["lower_closed"], true);
  EXPECT_NEAR(along["admissible"][0]["upper"].get<double>(), 0.151276420593, kQuoted12DigitsSlack);
  // The paper's loop (sensor link, zero input) is still reported beside it.
  EXPECT_NEAR(j["bernoulli"]["critical_p_exact"].get<double>(), 0.413218139362, kQuoted12DigitsSlack);
  EXPECT_EQ(net["paper"]["applies"], false);
  // Losses on the sensor link only, zero input: the paper's loop, whose exact p* along the
  // sensor's p is the Bernoulli section's (the same number by two computations).
  const std::string paper = WriteSpec("pendulum-sensor.json", R"({
    "plant": {"A": [[1.2, 1.0], [0.0, 1.1]], "B": [[0.0], [1.0]]},
    "network": {"sensor": {"loss": {"model": "bernoulli", "p": 0.1}}}})");
  const json pj = RunJson({"analyze", paper, "--json"});
  EXPECT_EQ(pj["network"]["paper"]["applies"], true);
  EXPECT_TRUE(pj["network"]["paper"]["theorem7_bound"].is_null());  // ||A - BL||_2 >= 1 here: no verdict
  EXPECT_NEAR(pj["network"]["critical"]["network.sensor.loss.p"]["value"].get<double>(),
              pj["bernoulli"]["critical_p_exact"].get<double>(), kEquivalentModels);
  const RunResult text = Run({"analyze", spec});
  EXPECT_EQ(text.exit_code, 0) << text.err;
  EXPECT_NE(text.out.find("n/a: the paper covers only the sensor link"), std::string::npos) << text.out;
  // --along PATH: that path only, the same value; an unknown path names the allowed ones.
  const json one = RunJson({"analyze", spec, "--along", "network.actuator.loss.p", "--json"});
  ASSERT_EQ(one["network"]["critical"].size(), 1u);
  EXPECT_EQ(one["network"]["critical"]["network.actuator.loss.p"]["value"], along["value"]);
  const RunResult bad = Run({"analyze", spec, "--along", "network.actuator.loss.q"});
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.err.find("allowed: network.sensor.loss.p, network.actuator.loss.p"), std::string::npos) << bad.err;
}

// The shorthand `loss` is the sensor link with zero input: its network.* results are the
// network form's, computed once from the paper loop's own solves (Bernoulli: the Bernoulli
// operator, Q_j = pi_j P; Markov: the mode-coupled operator and its per-mode steady state).
// Compared with the same loop written as a network section, which takes the generic jump
// system path (jump_steady_state, jump_critical_parameter).
TEST_F(CliNetwork, ShorthandMatchesTheNetworkForm) {
  const auto close = [](const json& a, const json& b, double tol) {
    const double x = a.get<double>(), y = b.get<double>();
    return std::abs(x - y) <= tol * std::max(1.0, std::abs(y));
  };
  struct Case {
    std::string shorthand, network;
  };
  const std::vector<Case> cases = {
      {R"({"plant": {"A": [[1.2, 1.0], [0.0, 1.1]], "B": [[0.0], [1.0]]},
           "loss": {"model": "bernoulli", "p": 0.1}})",
       R"({"plant": {"A": [[1.2, 1.0], [0.0, 1.1]], "B": [[0.0], [1.0]]},
           "network": {"sensor": {"loss": {"model": "bernoulli", "p": 0.1}}}})"},
      {R"({"plant": {"A": [[1.1, 0.3, 0.0], [0.0, 0.8, 0.4], [0.2, 0.0, 1.05]], "B": [[1, 0], [0, 0], [0, 1]]},
           "loss": {"model": "markov", "p": 0.1, "q": 0.6}})",
       R"({"plant": {"A": [[1.1, 0.3, 0.0], [0.0, 0.8, 0.4], [0.2, 0.0, 1.05]], "B": [[1, 0], [0, 0], [0, 1]]},
           "network": {"sensor": {"loss": {"model": "markov", "p": 0.1, "q": 0.6}}}})"}};
  for (std::size_t c = 0; c < cases.size(); ++c) {
    const json s = RunJson({"analyze", WriteSpec("short" + std::to_string(c) + ".json", cases[c].shorthand), "--json"});
    const json n = RunJson({"analyze", WriteSpec("net" + std::to_string(c) + ".json", cases[c].network), "--json"});
    const json &a = s["network"], &b = n["network"];
    ASSERT_TRUE(a.is_object()) << s.dump(2);
    EXPECT_EQ(a["modes"], b["modes"]);
    EXPECT_TRUE(close(a["operator_spectral_radius"], b["operator_spectral_radius"], kEquivalentModels)) << a.dump(2);
    EXPECT_TRUE(close(a["lq_cost"], b["lq_cost"], kAgreement)) << a["lq_cost"] << " vs " << b["lq_cost"];
    for (std::size_t i = 0; i < a["steady_state_covariance"].size(); ++i)
      for (std::size_t j = 0; j < a["steady_state_covariance"][i].size(); ++j)
        EXPECT_TRUE(close(a["steady_state_covariance"][i][j], b["steady_state_covariance"][i][j], kAgreement));
    // The shorthand reports along its own parameters only (the network form also along
    // the lossless actuator's p).
    const std::vector<std::string> own = c == 0 ? std::vector<std::string>{"network.sensor.loss.p"}
                                                : std::vector<std::string>{"network.sensor.loss.p", "network.sensor.loss.q"};
    ASSERT_EQ(a["critical"].size(), own.size()) << a["critical"].dump(2);
    for (const std::string& path : own) {
      EXPECT_TRUE(close(a["critical"][path]["value"], b["critical"][path]["value"], kAgreement)) << path;
      EXPECT_EQ(a["critical"][path]["admissible"].size(), b["critical"][path]["admissible"].size()) << path;
    }
    EXPECT_EQ(a["paper"]["applies"], true);
    // The network form is the paper's loop too: its paper sections are the shorthand's.
    EXPECT_EQ(n["bernoulli"]["p"], s["bernoulli"]["p"]);
    EXPECT_EQ(n["markov"].is_null(), s["markov"].is_null());
    if (!s["markov"].is_null()) {
      EXPECT_EQ(n["markov"]["operator_spectral_radius"], s["markov"]["operator_spectral_radius"]);
    }
  }
  // A lossless actuator link that holds its input adds u_{k-1} to the state (the generic
  // jump-system path), with the same rho: the held input never reaches the plant.
  json held = json::parse(cases[1].network);
  held["network"]["actuator"] = {{"on_loss", "hold"}};
  const json h = RunJson({"analyze", WriteSpec("held.json", held.dump()), "--json"});
  const json m = RunJson({"analyze", WriteSpec("net1.json", cases[1].network), "--json"});
  EXPECT_EQ(h["network"]["augmented_states"], 5);
  EXPECT_TRUE(close(h["network"]["operator_spectral_radius"], m["network"]["operator_spectral_radius"], kAgreement));
  EXPECT_TRUE(close(h["network"]["lq_cost"], m["network"]["lq_cost"], kCostAcrossSolvers));
  // Along the actuator's p on request: the network form's value.
  const json s = RunJson({"analyze", WriteSpec("short-along.json", cases[0].shorthand), "--along",
                          "network.actuator.loss.p", "--json"});
  const json n = RunJson({"analyze", WriteSpec("net0.json", cases[0].network), "--json"});
  EXPECT_TRUE(close(s["network"]["critical"]["network.actuator.loss.p"]["value"],
                    n["network"]["critical"]["network.actuator.loss.p"]["value"], kEquivalentModels));
}

// The sample time in reports: x+ = 0.5 x + u with u = 0 and Ts = 0.1 s decays as 0.5^k,
// so its time constant is -Ts / ln 0.5 = 0.1 / ln 2 s; E x_k^2 decays as 0.25^k, whose RMS
// e-folding time -2 Ts / ln 0.25 is the same. Without Ts both are null.
TEST_F(CliNetwork, SampleTimeGivesTimeConstantsInSeconds) {
  const std::string spec = WriteSpec("ts.json", R"({"plant": {"A": [[0.5]], "B": [[1]], "Ts": 0.1}, "gain": {"L": [[0]]}})");
  const json j = RunJson({"analyze", spec, "--json"});
  EXPECT_NEAR(j["norms"]["closed_loop_time_constant_seconds"].get<double>(), 0.1 / std::log(2.0), kFewRoundings);
  EXPECT_NEAR(j["network"]["operator_spectral_radius"].get<double>(), 0.25, kFewRoundings);
  EXPECT_NEAR(j["network"]["rms_time_constant_seconds"].get<double>(), 0.1 / std::log(2.0), kSmallSolveClosedForm);
  const RunResult text = Run({"analyze", spec});
  EXPECT_NE(text.out.find("Ts = 0.1 s"), std::string::npos) << text.out;
  EXPECT_NE(text.out.find("(time constant 0.1443 s)"), std::string::npos) << text.out;
  const std::string plain = WriteSpec("no-ts.json", R"({"plant": {"A": [[0.5]], "B": [[1]]}, "gain": {"L": [[0]]}})");
  const json k = RunJson({"analyze", plain, "--json"});
  EXPECT_TRUE(k["norms"]["closed_loop_time_constant_seconds"].is_null());
  EXPECT_TRUE(k["network"]["rms_time_constant_seconds"].is_null());
  // simulate's figures get a second x axis in seconds, t = k Ts.
  const fs::path out = work_ / "sim-ts";
  ASSERT_EQ(Run({"simulate", WriteSpec("ts-loss.json", R"({"plant": {"A": [[0.5]], "B": [[1]], "Ts": 0.1},
      "gain": {"L": [[0]]}, "loss": {"model": "bernoulli", "p": 0.1}})"), "--trajectories", "100", "--steps", "20",
                 "--out", out.string(), "--quiet"}).exit_code, 0);
  EXPECT_NE(ReadFile(out / "variance.gp").find("set link x2 via x*0.1 inverse x/0.1"), std::string::npos);
}

// The estimator section: the intermittent Kalman filter's bounds. Scalar a = 1.5, c = 1,
// W = V = 1 at lambda = 1 - p = 0.8: lambda_c = 1 - 1/a^2 exactly (both bounds equal it, the
// MARE's to its bisection bracket); the MARE fixed point 4.495365996039 is the positive root
// of 0.55 X^2 - 2.25 X - 1 = 0 and the lower bound 1 / (1 - 0.2 a^2) = 1.818181818182.
TEST_F(CliNetwork, KalmanEstimatorBounds) {
  const std::string spec = WriteSpec("kalman.json", R"({"plant": {"A": [[1.5]], "B": [[1]], "C": [[1]], "V": [[1]]},
    "gain": {"L": [[1]]}, "loss": {"model": "bernoulli", "p": 0.2}, "estimator": {"type": "kalman"}})");
  const json j = RunJson({"analyze", spec, "--json"});
  const json& e = j["estimation"];
  ASSERT_TRUE(e.is_object()) << j.dump(2);
  EXPECT_NEAR(e["arrival_probability"].get<double>(), 0.8, kFewRoundings);
  EXPECT_NEAR(e["critical_arrival_lower"].get<double>(), 1 - 1 / 2.25, kFewRoundings);
  EXPECT_NEAR(e["critical_arrival_exact"].get<double>(), 1 - 1 / 2.25, kFewRoundings);
  EXPECT_NE(e["critical_arrival_theorem"].get<std::string>().find("scalar"), std::string::npos);
  EXPECT_NEAR(e["critical_arrival_upper"].get<double>(), 1 - 1 / 2.25, kUndecidedProbes);
  EXPECT_LE(e["critical_arrival_upper_bracket"][0].get<double>(), e["critical_arrival_upper"].get<double>());
  EXPECT_NEAR(e["expected_covariance_lower"][0][0].get<double>(), 1.818181818182, kQuoted12DigitsSlack);
  EXPECT_NEAR(e["expected_covariance_upper"][0][0].get<double>(), 4.495365996039, kQuoted12DigitsSlack);
  EXPECT_EQ(j["provenance"]["estimation.critical_arrival_upper"].get<std::string>().rfind("exact bound", 0), 0u);
  // A degenerate pair (A = diag(2, -2), C = [1, 1]): bounds only, and the reason.
  const std::string degenerate = WriteSpec("kalman-degenerate.json", R"({"plant": {"A": [[2, 0], [0, -2]],
    "B": [[1, 0], [0, 1]], "C": [[1, 1]]}, "loss": {"model": "bernoulli", "p": 0.05}, "estimator": {"type": "kalman"}})");
  const json d = RunJson({"analyze", degenerate, "--json"});
  EXPECT_TRUE(d["estimation"]["critical_arrival_exact"].is_null());
  EXPECT_NE(d["estimation"]["critical_arrival_reason"].get<std::string>().find("degenerate"), std::string::npos);
  EXPECT_NEAR(d["estimation"]["critical_arrival_lower"].get<double>(), 0.75, kFewRoundings);
  // Its MARE bound is 15/16 (A^2 = 4 I: only every other step observes both modes), to the
  // bracket the bisection reached.
  EXPECT_LE(d["estimation"]["critical_arrival_upper_bracket"][0].get<double>(), 0.9375 + kBisectionBracket);
  EXPECT_GE(d["estimation"]["critical_arrival_upper_bracket"][1].get<double>(), 0.9375 - kBisectionBracket);
  // simulate: the Monte Carlo of the random Riccati recursion, its mean between the bounds
  // at a large step, the heavy-tail warning ((1 - lambda) a^4 = 1.0125 >= 1), the tail
  // P(tr P_k > M) at M = the upper bound's trace, and the same bits for any thread count.
  const json sim = RunJson({"simulate", spec, "--trajectories", "20000", "--steps", "200", "--threads", "2", "--out",
                            (work_ / "kalman-sim").string(), "--json"});
  EXPECT_NEAR(sim["kalman"]["expected_covariance_lower_trace"].get<double>(), 1.818181818182, kQuoted12DigitsSlack);
  EXPECT_NEAR(sim["kalman"]["expected_covariance_upper_trace"].get<double>(), 4.495365996039, kQuoted12DigitsSlack);
  const double final_mean = sim["final"]["mean"].get<double>();
  EXPECT_GT(final_mean, 1.818181818182);
  EXPECT_LT(final_mean, 4.495365996039);
  EXPECT_EQ(sim["fourth_moment"]["verdict"], "infinite");
  ASSERT_FALSE(sim["warnings"].empty());
  EXPECT_NE(sim["warnings"][0].get<std::string>().find("heavy tails"), std::string::npos);
  EXPECT_GT(sim["moments"].back()["exceedance"].get<double>(), 0.0);
  const json sim1 = RunJson({"simulate", spec, "--trajectories", "20000", "--steps", "200", "--threads", "1", "--out",
                             (work_ / "kalman-sim1").string(), "--json"});
  EXPECT_EQ(sim1["moments"], sim["moments"]);
  const std::string csv = ReadFile(work_ / "kalman-sim" / "moments.csv");
  EXPECT_EQ(csv.substr(0, csv.find('\n')), "k,estimate,ci_low,ci_high,median,theory,lower_bound,upper_bound,exceedance");
  // Specs without an estimator say null; a fixed-gain estimator needs its K, naming the field.
  EXPECT_TRUE(RunJson({"analyze", Example("pendulum-2x2.json"), "--json"})["estimation"].is_null());
  const RunResult fixed = Run({"analyze", WriteSpec("fixed.json", R"({"plant": {"A": [[1.5]], "B": [[1]], "C": [[1]]},
    "estimator": {"type": "fixed-gain"}})")});
  EXPECT_EQ(fixed.exit_code, 2);
  EXPECT_NE(fixed.err.find("estimator.K"), std::string::npos) << fixed.err;
}

// LQG with acknowledgements: the separated design's stability region, controller and cost
// bounds, against closed forms of the scalar loop (a = b = c = 1.5, 1, 1; W = V = Q = R = 1)
// and, with no sensor losses, against the exact jump-system cost of the same controller
// with the steady-state Kalman gain as a fixed-gain estimator (an independent computation:
// at lambda = 1 the time-varying filter converges to that fixed gain).
TEST_F(CliNetwork, SeparatedLqgWithAcknowledgements) {
  const auto spec_text = [](double sensor_p, const std::string& estimator, const std::string& gain, bool ack) {
    return R"({"plant": {"A": [[1.5]], "B": [[1]], "C": [[1]], "V": [[1]]}, "gain": )" + gain +
           R"(, "cost": {"Q": [[1]], "R": [[1]]}, "network": {"sensor": {"loss": {"model": "bernoulli", "p": )" +
           json(sensor_p).dump() + R"(}}, "actuator": {"loss": {"model": "bernoulli", "p": 0.1}}, "acknowledged": )" +
           (ack ? "true" : "false") + R"(}, "estimator": )" + estimator + "}";
  };
  const json j = RunJson({"analyze", WriteSpec("lqg.json", spec_text(0.1, R"({"type": "kalman"})", R"({"L": [[1]]})", true)), "--json"});
  const json& l = j["lqg"];
  ASSERT_TRUE(l.is_object()) << j.dump(2);
  ASSERT_EQ(l["applies"], true) << l.dump(2);
  EXPECT_EQ(l["verdict"], "bounded");
  const double a = 1.5, critical = 1 - 1 / (a * a);
  const json& region = l["stability_region"];
  EXPECT_NEAR(region["sensor_arrival_critical_exact"].get<double>(), critical, kFewRoundings);
  EXPECT_LE(region["actuator_arrival_critical_lower"].get<double>(), critical + kBisectionBracket);
  EXPECT_GE(region["actuator_arrival_critical_upper"].get<double>(), critical - kBisectionBracket);
  // S: the positive root of (1 - a^2 + nu a^2) S^2 - a^2 S - 1 = 0 at nu = 0.9; the MARE
  // root X the same quadratic at lambda = 0.9; the lower bound 1 / (1 - 0.1 a^2).
  const auto root = [a](double nu) {
    const double c2 = 1 - a * a + nu * a * a;
    return (a * a + std::sqrt(a * a * a * a + 4 * c2)) / (2 * c2);
  };
  const double S = root(0.9), X = root(0.9), low = 1 / (1 - 0.1 * a * a), M = a * a * S + 1 - S;
  EXPECT_NEAR(l["L"][0][0].get<double>(), S * a / (1 + S), kScalarRiccatiClosedForm);
  EXPECT_NEAR(l["cost_state_feedback"].get<double>(), S, kScalarRiccatiClosedForm);
  EXPECT_NEAR(l["cost_lower"].get<double>(), S + M * 0.1 * low, kLqgCostBoundsClosedForm);
  EXPECT_NEAR(l["cost_upper"].get<double>(), S + M * (X - 0.9 * X * X / (X + 1)), kLqgCostBoundsClosedForm);
  EXPECT_EQ(j["provenance"]["lqg.cost_upper"].get<std::string>().rfind("exact bound", 0), 0u);
  // No sensor losses: J_max is the exact cost of (L, steady-state Kalman gain) on the jump system.
  const json full = RunJson({"analyze", WriteSpec("lqg0.json", spec_text(0, R"({"type": "kalman"})", R"({"L": [[1]]})", true)), "--json"});
  const std::string L = "{\"L\": [[" + full["lqg"]["L"][0][0].dump() + "]]}";
  const json fixed = RunJson({"analyze", WriteSpec("lqg-fixed.json", spec_text(0, R"({"type": "fixed-gain", "K": "kalman"})", L, true)), "--json"});
  EXPECT_NEAR(full["lqg"]["cost_upper"].get<double>(), fixed["network"]["lq_cost"].get<double>(),
              kCostAcrossSolvers * fixed["network"]["lq_cost"].get<double>());
  // Without acknowledgements separation does not hold: the section says so and where to go.
  const json udp = RunJson({"analyze", WriteSpec("lqg-udp.json", spec_text(0.1, R"({"type": "kalman"})", R"({"L": [[1]]})", false)), "--json"});
  EXPECT_EQ(udp["lqg"]["applies"], false);
  EXPECT_NE(udp["lqg"]["reason"].get<std::string>().find("output-feedback"), std::string::npos);
  // The text report shows the section.
  const RunResult text = Run({"analyze", WriteSpec("lqg-text.json", spec_text(0.1, R"({"type": "kalman"})", R"({"L": [[1]]})", true))});
  EXPECT_NE(text.out.find("LQG with acknowledgements"), std::string::npos) << text.out;
}

// A fixed-gain estimator: the shorthand loss becomes the sensor link of an output-feedback
// jump system on [x; xb]; analyze reports it under network (exact) with the gain and the
// prediction error covariance, simulate's Monte Carlo follows its exact transient, and
// the state-feedback objectives of design refuse it (--objective output-feedback designs it).
TEST_F(CliNetwork, FixedGainEstimatorIsAnExactJumpSystem) {
  const std::string spec = WriteSpec("fixed-gain.json", R"({"plant": {"A": [[1.2, 1.0], [0.0, 1.1]], "B": [[0.0], [1.0]],
    "C": [[1, 0]], "V": [[0.1]]}, "loss": {"model": "bernoulli", "p": 0.1},
    "estimator": {"type": "fixed-gain", "K": [[0.8], [0.4]]}})");
  const json j = RunJson({"analyze", spec, "--json"});
  EXPECT_EQ(j["network"]["augmented_states"], 4);
  EXPECT_EQ(j["network"]["mean_square_stable"], true);
  EXPECT_EQ(j["network"]["paper"]["applies"], false);
  EXPECT_TRUE(j["bernoulli"]["p"].is_null());  // the paper's sections are of state feedback
  const json& fixed = j["estimation"]["fixed_gain"];
  ASSERT_TRUE(fixed.is_object()) << j["estimation"].dump(2);
  EXPECT_EQ(fixed["K_source"], "given");
  EXPECT_EQ(fixed["K"][1][0], 0.4);
  // The error covariance is PSD and no larger than the state's (the filter helps).
  const double e00 = fixed["error_covariance"][0][0].get<double>(), x00 = j["network"]["steady_state_covariance"][0][0].get<double>();
  EXPECT_GT(e00, 0.0);
  EXPECT_LT(e00, x00);
  const json sim = RunJson({"simulate", spec, "--trajectories", "20000", "--steps", "150", "--threads", "2", "--out",
                            (work_ / "fixed-gain").string(), "--json"});
  EXPECT_EQ(sim["theory"], "exact");
  for (const json& row : sim["moments"]) {
    const double se = (row["ci_high"].get<double>() - row["ci_low"].get<double>()) / (2 * 1.959963984540054);
    EXPECT_LE(std::abs(row["estimate"].get<double>() - row["theory"].get<double>()), 4 * se) << row.dump();
  }
  const RunResult design = Run({"design", spec, "--objective", "lqr"});
  EXPECT_EQ(design.exit_code, 2);
  EXPECT_NE(design.err.find("estimator"), std::string::npos) << design.err;
}

// A large Markov shorthand: the mode-coupled pencil along p and q is a dense QZ of
// 2 x 32 x 33 / 2 = 1056 unknowns, so analyze leaves it out by default and says how to ask.
TEST_F(CliNetwork, LargeMarkovShorthandSkipsItsPencilByDefault) {
  const int n = 32;
  json A = json::array(), B = json::array(), L = json::array();
  for (int i = 0; i < n; ++i) {
    json a = json::array(), b = json::array(), l = json::array();
    for (int j = 0; j < n; ++j) {
      a.push_back(i == j ? 1.1 : 0.0);
      b.push_back(i == j ? 1.0 : 0.0);
      l.push_back(i == j ? 0.5 : 0.0);
    }
    A.push_back(a);
    B.push_back(b);
    L.push_back(l);
  }
  const json doc = {{"plant", {{"A", A}, {"B", B}}}, {"gain", {{"L", L}}},
                    {"loss", {{"model", "markov"}, {"p", 0.1}, {"q", 0.5}}}};
  const json j = RunJson({"analyze", WriteSpec("markov32.json", doc.dump()), "--json"});
  const json& c = j["network"]["critical"]["network.sensor.loss.p"];
  EXPECT_TRUE(c["value"].is_null()) << c.dump(2);
  EXPECT_EQ(c["summary"]["termination"], "not_run");
  EXPECT_NE(c["summary"]["message"].get<std::string>().find("--along network.sensor.loss.p"), std::string::npos);
  // The rest of the network section is there: A = 1.1 I, A - BL = 0.6 I make every block
  // the scalar loop's, whose mode-coupled operator has the same spectral radius.
  EXPECT_NEAR(j["network"]["operator_spectral_radius"].get<double>(), j["markov"]["operator_spectral_radius"].get<double>(), kSmallSolveClosedForm);
}

// The pendulum with the sensor link predicting (xh_k = A xh_{k-1} + B u_{k-1} on loss) and
// a lossless actuator: the prediction error evolves alone (TCP-like separation), so p* along
// the sensor's p is 1 / rho(A)^2 = 1 / 1.2^2 (the zero-input loop's is 0.413218139362).
TEST_F(CliNetwork, SensorPredict) {
  const std::string spec = WriteSpec("pendulum-predict.json", R"({
    "plant": {"A": [[1.2, 1.0], [0.0, 1.1]], "B": [[0.0], [1.0]]},
    "network": {"sensor": {"loss": {"model": "bernoulli", "p": 0.2}, "on_loss": "predict"}}})");
  const json j = RunJson({"analyze", spec, "--json"});
  const json& net = j["network"];
  ASSERT_TRUE(net.is_object()) << j.dump(2);
  EXPECT_EQ(net["augmented_states"], 4);
  EXPECT_EQ(net["mean_square_stable"], true);
  EXPECT_NEAR(net["critical"]["network.sensor.loss.p"]["value"].get<double>(), 1 / 1.44, kCriticalClosedForm);
  const std::string bad = WriteSpec("actuator-predict.json", R"({"plant": {"A": 2, "B": 1},
    "network": {"actuator": {"loss": {"model": "bernoulli", "p": 0.1}, "on_loss": "predict"}}})");
  const RunResult r = Run({"analyze", bad});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("network.actuator.on_loss"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("sensor policy"), std::string::npos) << r.err;
}

// region over two parameter paths. Two zero-input Bernoulli links deliver the command iff both
// packets arrive, so the loop is the paper's with p = 1 - (1 - x)(1 - y): stable iff that p is
// below the pendulum's p* = 0.413218139362 (the paper loop's exact critical value). With the
// actuator holding its input, the row of a lossless sensor ends at p* = 0.151276420593.
TEST_F(CliNetwork, RegionOverTwoParameterPaths) {
  const double p_star = 0.413218139362;
  const std::string zero = WriteSpec("two-zero.json", R"({
    "plant": {"A": [[1.2, 1.0], [0.0, 1.1]], "B": [[0.0], [1.0]]},
    "network": {"sensor": {"loss": {"model": "bernoulli", "p": 0.1}}, "actuator": {"loss": {"model": "bernoulli", "p": 0.1}}}})");
  const json j = RunJson({"region", zero, "--grid", "20", "--threads", "2", "--out", (work_ / "zero").string(), "--quiet", "--json"});
  EXPECT_EQ(j["model"], "network");
  EXPECT_EQ(j["x"], "network.sensor.loss.p");
  EXPECT_EQ(j["y"], "network.actuator.loss.p");
  ASSERT_EQ(j["rho"].size(), 21u);
  int checked = 0;
  for (int i = 0; i <= 20; ++i)
    for (int k = 0; k <= 20; ++k) {
      const double x = j["grid"]["x"][i].get<double>(), y = j["grid"]["y"][k].get<double>();
      const double p = 1 - (1 - x) * (1 - y);
      if (std::abs(p - p_star) < 1e-9) continue;
      EXPECT_EQ(j["rho"][i][k].get<double>() < 1, p < p_star) << x << ", " << y;
      ++checked;
    }
  EXPECT_EQ(checked, 441);
  // The same file for one thread.
  Run({"region", zero, "--grid", "20", "--threads", "1", "--out", (work_ / "zero1").string(), "--quiet"});
  EXPECT_EQ(ReadFile(work_ / "zero1" / "region.csv"), ReadFile(work_ / "zero" / "region.csv"));

  const std::string hold = WriteSpec("hold.json", R"({
    "plant": {"A": [[1.2, 1.0], [0.0, 1.1]], "B": [[0.0], [1.0]]},
    "network": {"sensor": {"loss": {"model": "bernoulli", "p": 0.0}},
                "actuator": {"loss": {"model": "bernoulli", "p": 0.1}, "on_loss": "hold"}}})");
  const json h = RunJson({"region", hold, "--x", "network.actuator.loss.p", "--grid", "40", "--out",
                          (work_ / "hold").string(), "--quiet", "--json"});
  EXPECT_EQ(h["x"], "network.actuator.loss.p");
  EXPECT_EQ(h["y"], "network.sensor.loss.p");
  EXPECT_EQ(h["operating_point"]["x"], 0.1);
  for (int i = 0; i <= 40; ++i)
    EXPECT_EQ(h["rho"][i][0].get<double>() < 1, i / 40.0 < 0.151276420593) << i;
  // Paths the spec does not have, and --x on a spec without a network section.
  const RunResult bad = Run({"region", hold, "--y", "network.sensor.loss.q", "--out", (work_ / "bad").string()});
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.err.find("--y"), std::string::npos) << bad.err;
  EXPECT_FALSE(fs::exists(work_ / "bad"));
  const RunResult paper = Run({"region", Example("pendulum-2x2.json"), "--x", "network.sensor.loss.p", "--out",
                               (work_ / "paper").string()});
  EXPECT_EQ(paper.exit_code, 2);
  EXPECT_NE(paper.err.find("--x"), std::string::npos) << paper.err;
}

// lyapunov on a network spec: the jump system's steady state. Two zero-input Bernoulli links
// are the paper's loop at p = 1 - (1 - p_s)(1 - p_a) (the command reaches the plant iff both
// packets arrive), so P equals the Bernoulli equation's solution at that p (a different
// solver: generalized.hpp).
TEST_F(CliNetwork, LyapunovOfTwoZeroLinksIsTheBernoulliEquation) {
  const std::string two = WriteSpec("two.json", R"({"plant": {"A": [[1.2, 1.0], [0.0, 1.1]], "B": [[0.0], [1.0]]},
    "network": {"sensor": {"loss": {"model": "bernoulli", "p": 0.1}}, "actuator": {"loss": {"model": "bernoulli", "p": 0.15}}}})");
  const std::string one = WriteSpec("one.json", R"({"plant": {"A": [[1.2, 1.0], [0.0, 1.1]], "B": [[0.0], [1.0]]},
    "loss": {"model": "bernoulli", "p": 0.235}})");
  const json j = RunJson({"lyapunov", two, "--json"});
  const json ref = RunJson({"lyapunov", one, "--json"});
  EXPECT_EQ(j["model"], "network");
  EXPECT_TRUE(j["p"].is_null());
  EXPECT_TRUE(j["augmented_P"].is_null());  // zero input: no held values, z = x
  ASSERT_TRUE(j["P"].is_array()) << j.dump(2);
  for (int r = 0; r < 2; ++r)
    for (int c = 0; c < 2; ++c)
      EXPECT_NEAR(j["P"][r][c].get<double>(), ref["P"][r][c].get<double>(), kEquivalentModels * std::abs(ref["P"][r][c].get<double>()));
  EXPECT_NEAR(j["operator_spectral_radius"].get<double>(), ref["operator_spectral_radius"].get<double>(), kEquivalentModels);
  // The hold loop reports the augmented covariance too; --method is the Bernoulli solvers'.
  const std::string hold = WriteSpec("hold.json", R"({"plant": {"A": [[1.2, 1.0], [0.0, 1.1]], "B": [[0.0], [1.0]]},
    "network": {"actuator": {"loss": {"model": "bernoulli", "p": 0.1}, "on_loss": "hold"}}})");
  const json h = RunJson({"lyapunov", hold, "--json"});
  ASSERT_TRUE(h["augmented_P"].is_array());
  EXPECT_EQ(h["augmented_P"].size(), 3u);
  EXPECT_NEAR(h["operator_spectral_radius"].get<double>(), 0.772736302865, kQuoted12DigitsSlack);
  const RunResult bad = Run({"lyapunov", hold, "--method", "krylov"});
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.err.find("--method"), std::string::npos) << bad.err;
}

// simulate on a network spec: the plain Monte Carlo of the jump system beside its exact
// transient. The sensor predicts (UDP-like) and the actuator holds, on an open-loop-stable
// plant whose E||z||^4 is finite (honest error bars): every recorded estimate lies within
// 4 standard errors of the exact curve (about the 99.9% simultaneous limit for 10 steps),
// the exact curve reaches the steady state of `covop lyapunov` (trace P), and the files are
// the same for 1 and 2 threads.
TEST_F(CliNetwork, SimulateAgreesWithTheExactTransient) {
  const std::string spec = WriteSpec("udp.json", R"({"plant": {"A": [[0.9, 0.5], [0.0, 0.8]], "B": [[0.0], [1.0]]},
    "network": {"sensor": {"loss": {"model": "bernoulli", "p": 0.3}, "on_loss": "predict"},
                "actuator": {"loss": {"model": "bernoulli", "p": 0.2}, "on_loss": "hold"}, "acknowledged": false}})");
  const json j = RunJson({"simulate", spec, "--trajectories", "20000", "--steps", "200", "--threads", "2", "--out",
                          (work_ / "two").string(), "--json"});
  EXPECT_EQ(j["estimator"], "plain");
  EXPECT_EQ(j["theory"], "exact");
  EXPECT_EQ(j["fourth_moment"]["verdict"], "finite");
  EXPECT_EQ(j["network"]["augmented_states"], 5);  // z = [x; prediction; u_{k-1}]
  ASSERT_EQ(j["moments"].size(), 10u);
  for (const json& row : j["moments"]) {
    const double se = (row["ci_high"].get<double>() - row["ci_low"].get<double>()) / (2 * 1.959963984540054);
    EXPECT_LE(std::abs(row["estimate"].get<double>() - row["theory"].get<double>()), 4 * se) << row.dump();
  }
  const json steady = RunJson({"lyapunov", spec, "--json"});
  const double trace = steady["P"][0][0].get<double>() + steady["P"][1][1].get<double>();
  EXPECT_NEAR(j["theory_final"].get<double>(), trace, kTransientConverged * trace);
  Run({"simulate", spec, "--trajectories", "20000", "--steps", "200", "--threads", "1", "--out", (work_ / "one").string(),
       "--quiet"});
  EXPECT_EQ(ReadFile(work_ / "one" / "moments.csv"), ReadFile(work_ / "two" / "moments.csv"));
  // Five sample paths of the jump system: trajectory, k, x1, x2, u1, mode.
  const std::string paths = ReadFile(work_ / "two" / "trajectories.csv");
  EXPECT_EQ(paths.substr(0, paths.find('\n')), "trajectory,k,x1,x2,u1,mode");
  EXPECT_EQ(std::count(paths.begin(), paths.end(), '\n'), 1 + 5 * 200);
  EXPECT_TRUE(fs::exists(work_ / "two" / "trajectory.gp"));
  // The switch estimators over the joint chain agree with the same exact curve, and the
  // importance estimator's tilt comes from the jump operator's Perron pair (one first-mode
  // probability per mode: 4 modes of two Bernoulli links).
  for (const std::string estimator : {"conditional", "importance"}) {
    const json e = RunJson({"simulate", spec, "--estimator", estimator, "--trajectories", "20000", "--steps", "200",
                            "--threads", "2", "--out", (work_ / estimator).string(), "--json", "--quiet"});
    EXPECT_EQ(e["estimator"], estimator);
    ASSERT_EQ(e["moments"].size(), 10u);
    for (const json& row : e["moments"]) {
      const double se = (row["ci_high"].get<double>() - row["ci_low"].get<double>()) / (2 * 1.959963984540054);
      EXPECT_LE(std::abs(row["estimate"].get<double>() - row["theory"].get<double>()), 4 * se) << estimator << row.dump();
    }
    if (estimator == "importance") {
      EXPECT_EQ(e["tilt"]["kind"], "value");
      EXPECT_EQ(e["tilt"]["initial"].size(), 4u);
    }
  }
  // The paper loop's options are refused, naming the flag, and nothing is written.
  for (const std::vector<std::string>& extra :
       {std::vector<std::string>{"--estimator", "enumerate"}, {"--on-loss", "hold"}, {"--quantizer", "zoom"},
        {"--log", (work_ / "log.csv").string()}}) {
    std::vector<std::string> args = {"simulate", spec, "--out", (work_ / "bad").string()};
    args.insert(args.end(), extra.begin(), extra.end());
    const RunResult r = Run(args);
    EXPECT_EQ(r.exit_code, 2) << extra[0] << ": " << r.err;
    EXPECT_NE(r.err.find(extra[0]), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(work_ / "bad")) << extra[0];
  }
}

// design on the network: the most loss-tolerant usable gain along the actuator's p for the
// pendulum with actuator hold tolerates more than the LQR gain's public 0.151276420593 and
// at most 1/rho(A)^2 = 1/1.44 (the modes that lose the actuator's packet grow like
// rho(A)^2 whatever the gain); analyze on the written spec finds the same t* and cost (the
// same library computations on the gain after its JSON round trip). A bad --along is
// refused naming it, and nothing is written.
TEST_F(CliNetwork, DesignAlongTheActuatorsLossProbability) {
  const std::string spec = WriteSpec("pendulum-hold.json", R"({
    "plant": {"A": [[1.2, 1.0], [0.0, 1.1]], "B": [[0.0], [1.0]]},
    "gain": {"lqr": {"Q": [[1, 0], [0, 1]], "R": [[1]]}},
    "network": {"actuator": {"loss": {"model": "bernoulli", "p": 0.05}, "on_loss": "hold"}}})");
  const std::string written = (work_ / "designed.json").string();
  const json d = RunJson({"design", spec, "--objective", "max-loss-tolerance", "--along", "network.actuator.loss.p",
                          "--json", "--write-spec", written, "--quiet"});
  ASSERT_EQ(d["found"], true) << d.dump(2);
  EXPECT_EQ(d["network"]["along"], "network.actuator.loss.p");
  EXPECT_TRUE(d["loss"].is_null());
  const double t = d["critical_p_exact"].get<double>();
  EXPECT_EQ(d["network"]["critical"].get<double>(), t);
  EXPECT_GT(t, 1.05 * 0.151276420593);
  EXPECT_LE(t, 1 / 1.44);
  EXPECT_DOUBLE_EQ(d["supremum"]["value"].get<double>(), 1 / 1.44);
  const json a = RunJson({"analyze", written, "--json"});
  EXPECT_NEAR(a["network"]["critical"]["network.actuator.loss.p"]["value"].get<double>(), t, kRecomputed * t);
  EXPECT_NEAR(a["network"]["lq_cost"].get<double>(), d["lq_cost"].get<double>(), kRecomputed * d["lq_cost"].get<double>());
  // Without --along: the first path whose value is not 0 (the lossless sensor's p is 0).
  const json lqr = RunJson({"design", spec, "--json", "--quiet"});
  EXPECT_EQ(lqr["network"]["along"], "network.actuator.loss.p");
  EXPECT_LE(lqr["lq_cost"].get<double>(), d["lq_cost"].get<double>());  // the cheapest gain is cheaper
  const std::string never = (work_ / "never.json").string();
  const RunResult bad = Run({"design", spec, "--objective", "max-loss-tolerance", "--along", "network.actuator.loss.q",
                             "--write-spec", never});
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.err.find("--along"), std::string::npos) << bad.err;
  EXPECT_FALSE(fs::exists(never));
  const RunResult paper = Run({"design", COVOP_EXAMPLES_DIR "/pendulum-2x2.json", "--along", "network.sensor.loss.p"});
  EXPECT_EQ(paper.exit_code, 2);
  EXPECT_NE(paper.err.find("--along"), std::string::npos) << paper.err;
}

// The commands that do not take the network section refuse it (exit 2, field "network")
// instead of analysing the paper's loop in its place (curves: the paper's scalar
// finite-capacity curves); loss and network together are refused by the parser.
TEST_F(CliNetwork, OtherCommandsRefuseTheNetworkSection) {
  const std::string spec = WriteSpec("net.json", R"({"plant": {"A": 2, "B": 1},
    "network": {"sensor": {"loss": {"model": "bernoulli", "p": 0.1}}}})");
  for (const std::vector<std::string>& args :
       {std::vector<std::string>{"curves", spec}}) {
    const RunResult r = Run(args);
    EXPECT_EQ(r.exit_code, 2) << args[0] << ": " << r.err;
    EXPECT_NE(r.err.find("network"), std::string::npos) << args[0] << ": " << r.err;
  }
  const std::string both = WriteSpec("both.json", R"({"plant": {"A": 2, "B": 1},
    "loss": {"model": "bernoulli", "p": 0.1}, "network": {}})");
  const RunResult r = Run({"analyze", both});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("either loss"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace covop
