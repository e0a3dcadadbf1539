// End-to-end tests of `covop simulate` (its published reference values, through the CLI).
#include <gtest/gtest.h>

#include <sstream>

#include "apps/cli_runner.hpp"
#include "support/tolerances.hpp"

namespace covop {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using cli_test::CliFixture;
using cli_test::Example;
using cli_test::ReadFile;
using cli_test::RunResult;
using covop::testing::kQuoted3Decimals;
using covop::testing::kTransientConverged;
using covop::testing::kTwoRecursions;

/// Theorem 4 part 2's variance for paper-bernoulli-scalar.json (the public reference value).
constexpr double kPaperModelVariance = 3.32531282347;

bool HasWarning(const json& doc, const std::string& needle) {
  for (const auto& w : doc["warnings"])
    if (w.get<std::string>().find(needle) != std::string::npos) return true;
  return false;
}

class CliSimulate : public CliFixture {};

TEST_F(CliSimulate, ImportanceWithinOnePercentOfThePaperModel) {
  // Importance, 1e5 switch sequences, k = 500: within 1% of 3.32531282347.
  const json doc = RunJson({"simulate", Example("paper-bernoulli-scalar.json"), "--estimator", "importance",
                            "--trajectories", "100000", "--steps", "500", "--threads", "2", "--json", "--out",
                            (work_ / "out").string()});
  EXPECT_EQ(doc["estimator"], "importance");
  EXPECT_EQ(doc["theory"], "paper model");
  EXPECT_NEAR(doc["final"]["mean"].get<double>(), kPaperModelVariance, 0.01 * kPaperModelVariance);
  EXPECT_NEAR(doc["theory_final"].get<double>(), kPaperModelVariance, kTransientConverged);
  // The interval is honest and narrow (a standard error near 0.25%).
  const double half_width = 0.5 * (doc["final"]["ci_high"].get<double>() - doc["final"]["ci_low"].get<double>());
  EXPECT_LT(half_width / kPaperModelVariance, 1.96 * 0.005);
  EXPECT_LE(doc["final"]["ci_low"].get<double>(), kPaperModelVariance);
  EXPECT_GE(doc["final"]["ci_high"].get<double>(), kPaperModelVariance);
  EXPECT_EQ(doc["trajectory_steps"].get<std::int64_t>(), std::int64_t{100000} * 500);
  EXPECT_TRUE(doc.contains("effective_sample_size"));
  EXPECT_TRUE(fs::exists(work_ / "out" / "moments.csv"));
}

TEST_F(CliSimulate, PlainAndConditionalCarryTheHeavyTailWarning) {
  for (const std::string estimator : {"plain", "conditional"}) {
    const json doc = RunJson({"simulate", Example("paper-bernoulli-scalar.json"), "--estimator", estimator,
                              "--trajectories", "5000", "--steps", "200", "--json", "--out", (work_ / estimator).string()});
    EXPECT_TRUE(HasWarning(doc, "heavy tails")) << estimator << ": " << doc["warnings"];
  }
}

TEST_F(CliSimulate, BurstyMarkovImportanceFindsTheExactMoment) {
  // Paper-markov-scalar-bursty.json: importance reproduces the exact E x^2 at
  // k = 100 within 5%; plain with the same budget is flagged.
  const json imp = RunJson({"simulate", Example("paper-markov-scalar-bursty.json"), "--estimator", "importance",
                            "--trajectories", "20000", "--steps", "100", "--json", "--out", (work_ / "i").string()});
  EXPECT_EQ(imp["theory"], "exact");
  const double exact = imp["theory_final"].get<double>();
  EXPECT_NEAR(imp["final"]["mean"].get<double>(), exact, 0.05 * exact);
  const json plain = RunJson({"simulate", Example("paper-markov-scalar-bursty.json"), "--estimator", "plain",
                              "--trajectories", "20000", "--steps", "100", "--json", "--out", (work_ / "p").string()});
  EXPECT_TRUE(HasWarning(plain, "heavy tails"));
}

TEST_F(CliSimulate, EnumerateEqualsTheExactRecursion) {
  // Enumerate at k = 16 equals the exact recursion to 1e-12 relative.
  const json doc = RunJson({"simulate", Example("paper-bernoulli-scalar.json"), "--estimator", "enumerate",
                            "--steps", "16", "--json", "--out", (work_ / "e").string()});
  for (const auto& row : doc["moments"])
    EXPECT_NEAR(row["estimate"].get<double>(), row["theory"].get<double>(), kTwoRecursions * row["theory"].get<double>());
  EXPECT_EQ(doc["trajectories"].get<std::int64_t>(), 1 << 16);
}

TEST_F(CliSimulate, SameSeedSameFilesForAnyThreadCount) {
  for (const std::string estimator : {"plain", "importance"}) {
    for (const std::string threads : {"1", "2"})
      ASSERT_EQ(Run({"simulate", Example("paper-bernoulli-scalar.json"), "--estimator", estimator, "--trajectories",
                     "3000", "--steps", "120", "--threads", threads, "--seed", "9", "--out",
                     (work_ / (estimator + threads)).string(), "--quiet"})
                    .exit_code,
                0);
    for (const std::string file : {"moments.csv", "trajectories.csv"}) {
      if (!fs::exists(work_ / (estimator + "1") / file)) continue;
      EXPECT_EQ(ReadFile(work_ / (estimator + "1") / file), ReadFile(work_ / (estimator + "2") / file))
          << estimator << " " << file;
    }
  }
}

TEST_F(CliSimulate, FiniteQuantizerDivergesAndIdealCountsHiddenOverflow) {
  const json finite = RunJson({"simulate", Example("paper-bernoulli-scalar.json"), "--quantizer", "finite",
                               "--trajectories", "500", "--steps", "300", "--json", "--out", (work_ / "f").string()});
  EXPECT_TRUE(finite["diverged"].get<bool>());
  // Ideal: the Gaussian mass beyond +-sqrt(2 pi e)/2 sigma, 2 (1 - Phi(2.0664)) = 3.88%.
  const json ideal = RunJson({"simulate", Example("paper-bernoulli-scalar.json"), "--trajectories", "2000",
                              "--steps", "500", "--json", "--out", (work_ / "d").string()});
  EXPECT_FALSE(ideal["diverged"].get<bool>());
  EXPECT_NEAR(ideal["overflow_fraction"].get<double>(), 0.0388, 0.0015);
  EXPECT_TRUE(ideal["model_check"].is_array());
}

TEST_F(CliSimulate, AlmostSureButNotMeanSquareStable) {
  // paper-bernoulli-scalar-trajectory.json (p = 0.1 > p* = 0.0783): sample paths stay
  // bounded while the theory's E x^2 grows without bound; the report says both.
  const json doc = RunJson({"simulate", Example("paper-bernoulli-scalar-trajectory.json"), "--trajectories",
                            "2000", "--steps", "1000", "--threads", "2", "--json", "--out", (work_ / "t").string()});
  EXPECT_FALSE(doc["diverged"].get<bool>());
  EXPECT_TRUE(HasWarning(doc, "almost-sure stability"));
  // At least 98% of the 2000 paths end with |x_1000| < 10, i.e. the 98% quantile
  // of x_1000^2 is below 100 (while the theory's E x^2 at k = 1000 is astronomically large).
  EXPECT_LT(doc["final_quantiles"]["q98"].get<double>(), 100.0);
  EXPECT_GT(doc["theory_final"].get<double>(), 1e6);
}

TEST_F(CliSimulate, TheoryBeyondTheDoubleRangeIsNullNotAnError) {
  // p = 0.3 (the paper's diverging trajectory figure): rho = 0.3 * 10.89 + 0.7 * 0.16 > 3, so
  // E x^2 at k = 1000 is ~1e529, beyond a double: reported as null, never inf or NaN.
  std::string spec = ReadFile(Example("paper-bernoulli-scalar-trajectory.json"));
  spec.replace(spec.find("\"p\": 0.1"), 8, "\"p\": 0.3");
  const std::string path = WriteSpec("p03.json", spec);
  for (const std::string estimator : {"conditional", "plain", "importance"}) {
    const json doc = RunJson({"simulate", path, "--trajectories", "200", "--steps", "1000", "--estimator", estimator,
                              "--json", "--out", (work_ / estimator).string()});
    EXPECT_TRUE(doc["theory_final"].is_null()) << estimator;
  }
}

TEST_F(CliSimulate, LogAndFigures) {
  const fs::path log = work_ / "run.csv";
  const RunResult r = Run({"simulate", Example("pendulum-2x2.json"), "--trajectories", "200", "--steps", "50",
                           "--out", (work_ / "o").string(), "--log", log.string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string text = ReadFile(log);
  EXPECT_EQ(text.substr(0, text.find('\n')), "k,x1,x2,u1,received");
  EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), 1 + 51);
  const std::string moments = ReadFile(work_ / "o" / "moments.csv");
  EXPECT_EQ(moments.substr(0, moments.find('\n')), "k,estimate,ci_low,ci_high,median,theory");
  for (const std::string png : {"variance.png", "trajectory.png"}) {
    const std::string bytes = ReadFile(work_ / "o" / png);
    ASSERT_GT(bytes.size(), 1000u) << png;
    EXPECT_EQ(bytes.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8)) << png;
  }
  EXPECT_NE(ReadFile(work_ / "o" / "variance.svg").find("</svg>"), std::string::npos);
}

TEST_F(CliSimulate, ZoomKeepsThePaperExampleStableAndHoldIsLabelled) {
  // The zooming quantizer (overflow symbol, Delta x 2) keeps the loop from diverging where
  // the saturating one does not; `--on-loss hold` runs and says it is outside the theory.
  const json zoom = RunJson({"simulate", Example("paper-bernoulli-scalar.json"), "--quantizer", "zoom",
                             "--trajectories", "1000", "--steps", "300", "--json", "--out", (work_ / "z").string()});
  EXPECT_FALSE(zoom["diverged"].get<bool>());
  const json hold = RunJson({"simulate", Example("paper-bernoulli-scalar.json"), "--on-loss", "hold",
                             "--trajectories", "500", "--steps", "100", "--json", "--out", (work_ / "h").string()});
  EXPECT_TRUE(HasWarning(hold, "outside the paper's theory"));
}

TEST_F(CliSimulate, VectorImportanceSaysWhichTilt) {
  // pendulum-2x2.json at infinite capacity: the exact Markov-jump (here Bernoulli) moment
  // is the theory; the tilt uses the surrogate ||F_i||_2^2 and says so.
  const json doc = RunJson({"simulate", Example("pendulum-2x2.json"), "--estimator", "importance",
                            "--trajectories", "20000", "--steps", "60", "--json", "--out", (work_ / "v").string()});
  // The tilt comes from the exact mode-coupled operator (no longer the ||F_i||_2^2 surrogate):
  // its eigenvalue is reported, and each recorded step carries the weight diagnostics.
  EXPECT_EQ(doc["tilt"]["kind"], "value");
  EXPECT_NE(doc["tilt"]["description"].get<std::string>().find("Perron"), std::string::npos);
  EXPECT_EQ(doc["theory"], "paper model");  // the pendulum spec has a finite channel (8 bits)
  for (const auto& row : doc["effective_sample_size"]) {
    EXPECT_TRUE(row["largest_share"].is_number());
    EXPECT_TRUE(row.contains("tail_index"));
    EXPECT_TRUE(row["degenerate"].is_boolean());
  }
}

TEST_F(CliSimulate, OneTrajectoryForALogDoesNotClaimAnExplosion) {
  // One path (what --log needs) has an estimate but no standard error: the interval is
  // empty and the run says why, not that the second moment explodes.
  const fs::path log = work_ / "one.csv";
  const json doc = RunJson({"simulate", Example("cartpole-100hz.json"), "--trajectories", "1", "--steps", "100",
                            "--json", "--out", (work_ / "o").string(), "--log", log.string()});
  for (const auto& w : doc["warnings"]) EXPECT_EQ(w.get<std::string>().find("explodes"), std::string::npos) << w;
  EXPECT_TRUE(HasWarning(doc, "one trajectory"));
  EXPECT_TRUE(doc["final"]["mean"].is_number());
  EXPECT_TRUE(doc["final"]["ci_low"].is_null());
  EXPECT_TRUE(fs::exists(log));
}

TEST_F(CliSimulate, HoldHasNoZeroInputTheoryColumn) {
  // With the last input held the zero-input recursion is not this loop's theory: no column
  // or key may carry it as "exact".
  const fs::path out = work_ / "h";
  const RunResult r = Run({"simulate", Example("cartpole-100hz.json"), "--on-loss", "hold", "--trajectories", "200",
                           "--steps", "50", "--out", out.string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.out.find("theory (exact)"), std::string::npos) << r.out;
  const json doc = json::parse(ReadFile(out / "simulate.json"));
  EXPECT_TRUE(doc["theory"].is_null());
  EXPECT_TRUE(doc["theory_final"].is_null());
  for (const auto& row : doc["moments"]) EXPECT_TRUE(row["theory"].is_null());
  const std::string csv = ReadFile(out / "moments.csv");
  std::istringstream lines(csv);
  std::string line;
  std::getline(lines, line);
  while (std::getline(lines, line)) EXPECT_EQ(line.back(), ',') << line;  // the theory cell is empty
  // The switch estimators sample the zero-input recursion: hold is refused for them.
  const RunResult refused = Run({"simulate", Example("cartpole-100hz.json"), "--on-loss", "hold", "--estimator",
                                 "importance", "--trajectories", "10", "--steps", "10", "--out", (work_ / "x").string()});
  EXPECT_EQ(refused.exit_code, 2);
  EXPECT_NE(refused.err.find("--on-loss"), std::string::npos) << refused.err;
}

TEST_F(CliSimulate, VectorHeavyTailWarningIsDecidedExactly) {
  // The 100 Hz cart-pole at p = 0.1: ||A||_2 > 1 and ||A - BL||_2 > 1, so the old surrogate
  // rho(diag(||F_i||_2^4) T) >= 1 claimed "E||x||^4 is infinite". The exact fourth-moment
  // operator decides it (finite here), and the warning only states what it computed.
  const json doc = RunJson({"simulate", Example("cartpole-100hz.json"), "--trajectories", "500", "--steps", "50",
                            "--json", "--out", (work_ / "p").string()});
  EXPECT_EQ(doc["fourth_moment"]["verdict"], "finite") << doc["fourth_moment"];
  // The exact operator's rho quoted as 0.969 (3 digits) for this loop in the bug report.
  EXPECT_NEAR(doc["fourth_moment"]["rho"].get<double>(), 0.969, kQuoted3Decimals);
  EXPECT_FALSE(HasWarning(doc, "is infinite")) << doc["warnings"];
  // Bursty losses on the same plant (mean OFF burst 1/q = 50 steps, E x^2 finite or not):
  // rho of the fourth-moment operator is 1.19 > 1, and the warning says so as a fact.
  json spec = json::parse(ReadFile(Example("cartpole-100hz.json")));
  spec["loss"] = {{"model", "markov"}, {"p", 0.5}, {"q", 0.02}};
  const std::string bursty = WriteSpec("bursty.json", spec.dump());
  const json heavy = RunJson({"simulate", bursty, "--trajectories", "200", "--steps", "50", "--json", "--out",
                              (work_ / "b").string()});
  EXPECT_EQ(heavy["fourth_moment"]["verdict"], "infinite") << heavy["fourth_moment"];
  EXPECT_GE(heavy["fourth_moment"]["rho"].get<double>(), 1.0);
  EXPECT_TRUE(HasWarning(heavy, "E||x||^4 is infinite"));
}

TEST_F(CliSimulate, BadInputExitsTwoNamingTheFlag) {
  const std::vector<std::pair<std::vector<std::string>, std::string>> cases = {
      {{"--estimator", "magic"}, "--estimator"},
      {{"--steps", "0"}, "--steps"},
      {{"--estimator", "enumerate", "--steps", "21"}, "--steps"},
      {{"--record", "0"}, "--record"},
      {{"--on-loss", "drop"}, "--on-loss"},
      {{"--quantizer", "perfect"}, "--quantizer"},
  };
  for (const auto& [extra, field] : cases) {
    std::vector<std::string> args = {"simulate", Example("paper-bernoulli-scalar.json"), "--out",
                                     (work_ / "bad").string(), "--steps", "10", "--trajectories", "10"};
    args.insert(args.end(), extra.begin(), extra.end());
    const RunResult r = Run(args);
    EXPECT_EQ(r.exit_code, 2) << r.command << "\n" << r.err;
    EXPECT_NE(r.err.find(field), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(work_ / "bad")) << r.command;
  }
}

}  // namespace
}  // namespace covop
