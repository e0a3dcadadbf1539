// End-to-end tests of `covop verify`: the classification of the paper's
// examples, outputs, determinism over threads and MPI ranks, and bad batches.
#include "cli_runner.hpp"
#include "support/tolerances.hpp"

#include <cmath>
#include <cstdlib>
#include <iostream>

namespace covop::cli_test {
namespace {

using covop::testing::kQuoted12DigitsSlack;
using covop::testing::kQuoted4Decimals;
using covop::testing::kScalarClosedForm;
using covop::testing::kScalarRiccatiClosedForm;

/// The paper's four examples and the two vector examples (examples/batches/paper-examples.json).
const std::vector<std::string> kSixExamples = {
    "paper-bernoulli-scalar.json", "paper-bernoulli-scalar-trajectory.json", "paper-markov-scalar.json",
    "paper-markov-scalar-bursty.json", "pendulum-2x2.json", "two-input-3x3-markov.json"};

/// docs/cli.md's column contract for verify.csv, with covop's own `reason`, and after `steps`
/// the network points' `parameters`.
const std::string kCsvHeader =
    "system,p,q,capacity_bits,exact_verdict,paper_verdict,mc_verdict,rho_exact,rho_fitted,rho_fitted_se,"
    "classification,reason,mc_vs_exact,worst_z,reduced_chi_square,steps,parameters";

std::vector<std::string> SplitLines(const std::string& text) {
  std::vector<std::string> lines;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

std::vector<std::string> SplitCsv(const std::string& line) {
  std::vector<std::string> cells;
  std::stringstream in(line);
  for (std::string cell; std::getline(in, cell, ',');) cells.push_back(cell);
  if (!line.empty() && line.back() == ',') cells.push_back("");
  return cells;
}

/// A batch that must be refused: exit 2, an error naming `field` (a prefix of the error's
/// field), nothing written.
struct BadBatch {
  std::string name, text, field;
};

class VerifyCli : public CliFixture {
 protected:
  void ExpectRefused(const std::vector<BadBatch>& cases) {
    for (const auto& c : cases) {
      const std::string batch = WriteSpec(c.name + ".json", c.text);
      const fs::path out = work_ / ("out-" + c.name);
      const RunResult r = Run({"verify", batch, "--out", out.string(), "--json"});
      EXPECT_EQ(r.exit_code, 2) << c.name << ": " << r.err;
      const json error = ErrorObject(r.err);
      EXPECT_EQ(error["error"]["field"].get<std::string>().rfind(c.field, 0), 0u) << c.name << ": " << r.err;
      EXPECT_FALSE(fs::exists(out)) << c.name;
    }
  }

  /// A batch over the six examples (absolute paths), small budget.
  /// `extra` (", \"trajectories\": 4000, ...") replaces the default trajectories and steps:
  /// batches refuse a key given twice.
  std::string SixExampleBatch(const std::string& extra = "") {
    std::string systems;
    for (const auto& e : kSixExamples) systems += (systems.empty() ? "\"" : ", \"") + Example(e) + "\"";
    const json overrides = json::parse("{" + (extra.empty() ? std::string() : extra.substr(extra.find(',') + 1)) + "}");
    json batch = json::parse("{\"systems\": [" + systems + "], \"trajectories\": 20000, \"steps\": 200}");
    batch.update(overrides);
    return WriteSpec("batch.json", batch.dump());
  }
};

TEST_F(VerifyCli, PaperExamplesClassifyBurstyAsPaperWrongAndNothingAsContradiction) {
  const std::string batch = SixExampleBatch();
  const fs::path out = work_ / "out";
  const RunResult r = Run({"verify", batch, "--out", out.string(), "--threads", "2"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto lines = SplitLines(ReadFile(out / "verify.csv"));
  ASSERT_EQ(lines.size(), 7u);
  EXPECT_EQ(lines[0], kCsvHeader);
  std::map<std::string, std::vector<std::string>> rows;
  for (std::size_t i = 1; i < lines.size(); ++i) {
    const auto cells = SplitCsv(lines[i]);
    ASSERT_EQ(cells.size(), 17u) << lines[i];
    rows[cells[0]] = cells;
    EXPECT_NE(cells[10], "contradiction") << lines[i];
  }
  // paper-markov-scalar-bursty: exact rho = 1.1663 (unstable: long OFF bursts, docs/paper-notes.md),
  // the paper's ratio test says stable, Monte Carlo sees the growth.
  ASSERT_TRUE(rows.count("paper-markov-scalar-bursty"));
  const auto& bursty = rows["paper-markov-scalar-bursty"];
  EXPECT_EQ(bursty[4], "unstable");
  EXPECT_EQ(bursty[5], "stable");
  EXPECT_EQ(bursty[6], "unstable");
  EXPECT_EQ(bursty[10], "paper_wrong");
  EXPECT_NEAR(std::stod(bursty[7]), 1.1663, kQuoted4Decimals);  // analyze's exact rho (docs/paper-notes.md)
  // The fitted growth rate is within 3 standard errors of the exact one.
  EXPECT_LE(std::abs(std::stod(bursty[8]) - std::stod(bursty[7])), 3 * std::stod(bursty[9]));
  // The paper's Bernoulli scalar example at p = 0.05 is stable for everyone, and the
  // trajectory example at p = 0.1 unstable for everyone (p* = 0.0783, Theorem 4 agrees).
  EXPECT_EQ(rows["paper-bernoulli-scalar"][10], "agrees");
  EXPECT_EQ(rows["paper-bernoulli-scalar-trajectory"][4], "unstable");
  EXPECT_EQ(rows["paper-bernoulli-scalar-trajectory"][10], "agrees");
  // The pendulum: ||A - BL||_2 = 1.73 >= 1, so the paper has no verdict.
  EXPECT_EQ(rows["pendulum-2x2"][5], "none");

  // Outputs: no timings in the CSV; verify.json carries them; the reports are self-contained.
  const json result = json::parse(ReadFile(out / "verify.json"));
  EXPECT_EQ(result["command"], "verify");
  EXPECT_EQ(result["counts"]["contradiction"], 0);
  EXPECT_EQ(result["counts"]["paper_wrong"], 1);
  EXPECT_TRUE(result["timing"]["seconds"].is_number());
  EXPECT_EQ(result["timing"]["points"].size(), 6u);
  for (const auto& pt : result["points"]) EXPECT_FALSE(pt.contains("seconds"));
  EXPECT_EQ(lines[0].find("seconds"), std::string::npos);
  const std::string md = ReadFile(out / "report.md");
  EXPECT_NE(md.find("paper_wrong"), std::string::npos);
  const std::string html = ReadFile(out / "report.html");
  EXPECT_NE(html.find("<table>"), std::string::npos);
  if (fs::exists(out / "rho.png")) {
    EXPECT_NE(html.find("data:image/png;base64,"), std::string::npos);  // embedded, no external files
    EXPECT_NE(md.find("![rho](rho.png)"), std::string::npos);
  }
  EXPECT_FALSE(ContainsNan(ReadFile(out / "verify.json")));
}

TEST_F(VerifyCli, ThreadCountDoesNotChangeTheResults) {
  const std::string batch = SixExampleBatch(", \"trajectories\": 4000, \"steps\": 60");
  ASSERT_EQ(Run({"verify", batch, "--out", (work_ / "one").string(), "--threads", "1"}).exit_code, 0);
  ASSERT_EQ(Run({"verify", batch, "--out", (work_ / "two").string(), "--threads", "2"}).exit_code, 0);
  EXPECT_EQ(ReadFile(work_ / "one" / "verify.csv"), ReadFile(work_ / "two" / "verify.csv"));
}

TEST_F(VerifyCli, SweepsExpandEverySystemOverTheGrid) {
  // Bernoulli specs take the p sweep only; Markov specs take p x q.
  const std::string batch = WriteSpec(
      "sweep.json", "{\"systems\": [\"" + Example("paper-bernoulli-scalar.json") + "\", \"" +
                        Example("paper-markov-scalar.json") +
                        "\"], \"sweeps\": {\"p\": [0.02, 0.05], \"q\": [0.95, 1.0], \"capacity_bits\": [\"inf\"]},"
                        " \"estimator\": \"importance\", \"trajectories\": 2000, \"steps\": 60, \"seed\": 3}");
  const fs::path out = work_ / "out";
  const RunResult r = Run({"verify", batch, "--out", out.string(), "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json result = json::parse(r.out);
  ASSERT_EQ(result["points"].size(), 2u + 4u);
  for (const auto& pt : result["points"]) {
    EXPECT_EQ(pt["capacity_bits"], "inf");
    // Infinite capacity, scalar: exact rho = p alpha^2 + (1-p) c^2 for Bernoulli (closed form).
    if (pt["model"] == "bernoulli") {
      EXPECT_TRUE(pt["q"].is_null());
      const double p = pt["p"].get<double>();
      EXPECT_NEAR(pt["rho_exact"].get<double>(), p * 3.3 * 3.3 + (1 - p) * 0.4 * 0.4, kScalarClosedForm);
    }
    EXPECT_NE(pt["classification"], "contradiction") << pt.dump();
  }
}

TEST_F(VerifyCli, InlineSpecsAndRelativePaths) {
  fs::copy_file(Example("pendulum-2x2.json"), work_ / "pendulum.json");
  const std::string batch = WriteSpec(
      "inline.json", R"({"systems": ["pendulum.json", {"name": "inline-scalar", "plant": {"A": 1.5, "B": 1, "W": 1, "P0": 1},
        "gain": {"L": 1.0}, "loss": {"model": "bernoulli", "p": 0.2}}], "trajectories": 2000, "steps": 40})");
  const RunResult r = Run({"verify", batch, "--out", (work_ / "out").string(), "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json result = json::parse(r.out);
  ASSERT_EQ(result["points"].size(), 2u);
  EXPECT_EQ(result["points"][0]["system"], "pendulum-2x2");
  EXPECT_EQ(result["points"][1]["system"], "inline-scalar");
  // alpha = 1.5, c = 0.5, p = 0.2: rho = 0.2 * 2.25 + 0.8 * 0.25 = 0.65 (closed form).
  EXPECT_NEAR(result["points"][1]["rho_exact"].get<double>(), 0.65, kScalarClosedForm);
}

TEST_F(VerifyCli, DeadbeatGainFromDesignVerifies) {
  // l = alpha = 3.3 is what `covop design --objective max-loss-tolerance` returns for the
  // paper's plant; its ON mode factor is 0. rho = p alpha^2 = 0.5445 at p = 0.05 (closed form).
  const std::string batch = WriteSpec("deadbeat.json", R"({"systems": [{"name": "deadbeat",
    "plant": {"A": 3.3, "B": 1, "W": 1, "P0": 4}, "gain": {"L": 3.3}, "loss": {"model": "bernoulli", "p": 0.05}}],
    "trajectories": 4000, "steps": 60})");
  const RunResult r = Run({"verify", batch, "--out", (work_ / "out").string(), "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json pt = json::parse(r.out)["points"][0];
  EXPECT_NEAR(pt["rho_exact"].get<double>(), 0.05 * 3.3 * 3.3, kScalarClosedForm);
  EXPECT_EQ(pt["classification"], "agrees") << pt.dump();
}

/// The 100 Hz cart-pole of examples/ (exact ZOH at dt = 0.01 s of M = 1 kg, m = 0.1 kg,
/// l = 0.5 m, by tools/cartpole_zoh.py; LQR Q = diag(1, 0.1, 10, 0.1), R = 1): the Bernoulli
/// spec as shipped and a Markov copy, swept over p in {0.1, 0.3, 0.45, 0.55, 0.7} and
/// q in {0.5, 0.2}: 5 + 10 = 15 points, a slow loop (rho within 1-2% of 1).
class CartpoleVerify : public VerifyCli {
 protected:
  std::string CartpoleBatch(std::int64_t trajectories, std::int64_t steps, bool with_markov = true) {
    json markov = json::parse(ReadFile(Example("cartpole-100hz.json")));
    markov["name"] = "cartpole-100hz-markov";
    markov["loss"] = {{"model", "markov"}, {"p", 0.1}, {"q", 0.5}};
    const std::string markov_path = WriteSpec("cartpole-markov.json", markov.dump());
    const std::string systems = "\"" + Example("cartpole-100hz.json") + "\"" + (with_markov ? ", \"" + markov_path + "\"" : "");
    return WriteSpec("cartpole-batch.json", "{\"systems\": [" + systems +
                                                "], \"sweeps\": {\"p\": [0.1, 0.3, 0.45, 0.55, 0.7], \"q\": [0.5, 0.2]},"
                                                " \"estimator\": \"importance\", \"trajectories\": " +
                                                std::to_string(trajectories) + ", \"steps\": " + std::to_string(steps) +
                                                ", \"seed\": 1}");
  }
};

TEST_F(CartpoleVerify, SlowLoopBatchRaisesNoFalseContradiction) {
  // The growth fit alone (a single exponential over 400 steps of a loop whose modes decay
  // together) decides against the exact verdict at some points — the false alarm of the
  // old classification — while the Monte Carlo curve lies on the exact one. Now a fit that
  // does not describe the curve, or a horizon short of 3/|1 - rho|, is inconclusive, and
  // mc_vs_exact reports the direct comparison.
  const std::string batch = CartpoleBatch(1000, 400);
  const fs::path out = work_ / "out";
  const RunResult r = Run({"verify", batch, "--out", out.string(), "--threads", "2"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json result = json::parse(ReadFile(out / "verify.json"));
  ASSERT_EQ(result["points"].size(), 15u);
  EXPECT_EQ(result["counts"]["contradiction"], 0) << r.out;
  int fit_alone_against_exact = 0;
  for (const auto& pt : result["points"]) {
    EXPECT_NE(pt["classification"], "contradiction") << pt["reason"];
    // The curve comparison is made and the Monte Carlo curve is on the exact one.
    const json& cmp = pt["mc_vs_exact"];
    ASSERT_TRUE(cmp["worst_z"].is_number()) << cmp.dump();
    EXPECT_EQ(cmp["status"], "consistent") << cmp.dump();
    EXPECT_LE(std::abs(cmp["worst_z"].get<double>()), cmp["threshold_z"].get<double>());
    // Goodness of fit is reported.
    EXPECT_TRUE(pt["fit_summary"]["reduced_chi_square"].is_number());
    EXPECT_EQ(pt["fit_summary"]["degrees_of_freedom"], pt["fit_summary"]["points"].get<int>() - 3);
    const std::string fit = pt["fit_summary"]["fit_verdict"];
    if ((fit == "stable" || fit == "unstable") && fit != pt["exact_verdict"]) {
      ++fit_alone_against_exact;
      EXPECT_EQ(pt["classification"], "inconclusive");
      EXPECT_FALSE(pt["reason"].get<std::string>().empty());
    }
    // Where the horizon is short of 3/|1 - rho_exact| the point is inconclusive and says so.
    if (!pt["horizon"]["adequate"].get<bool>()) {
      EXPECT_EQ(pt["mc_verdict"], "inconclusive");
    }
  }
  std::cout << "fit alone against the exact verdict at " << fit_alone_against_exact << " of 15 points\n";
  // The old classification (the fit's verdict alone) would have raised a false contradiction.
  EXPECT_GE(fit_alone_against_exact, 1);
  EXPECT_FALSE(ContainsNan(ReadFile(out / "verify.json")));
}

TEST_F(CartpoleVerify, SeededGainSignBugIsStillAContradiction) {
  // The verifier's self-test: simulating with -L while the theory keeps L must be caught.
  ::setenv("COVOP_VERIFY_SEEDED_FAULT", "gain-sign", 1);
  const RunResult r = Run({"verify", CartpoleBatch(1000, 200, false), "--out", (work_ / "out").string(), "--json"});
  ::unsetenv("COVOP_VERIFY_SEEDED_FAULT");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json result = json::parse(r.out);
  ASSERT_EQ(result["points"].size(), 5u);
  for (const auto& pt : result["points"]) {
    EXPECT_EQ(pt["classification"], "contradiction") << pt.dump();
    EXPECT_NE(pt["reason"].get<std::string>().find("seeded fault"), std::string::npos);
  }
  EXPECT_EQ(result["counts"]["contradiction"], 5);
}

TEST_F(CartpoleVerify, ShortHorizonIsInconclusiveAndAutoStepsExtendsIt) {
  const std::string batch = WriteSpec("short.json", "{\"systems\": [\"" + Example("cartpole-100hz.json") +
                                                        "\"], \"trajectories\": 1000, \"steps\": 40, \"seed\": 2}");
  const json short_run = json::parse(Run({"verify", batch, "--out", (work_ / "short").string(), "--json"}).out);
  const json& pt = short_run["points"][0];
  const double rho = pt["rho_exact"].get<double>();
  // 3/|1 - rho| steps are needed (docs/cli.md's horizon rule); 40 is short of it here.
  const double needed = std::ceil(3 / std::abs(1 - rho));
  ASSERT_GT(needed, 40) << rho;
  EXPECT_EQ(pt["horizon"]["needed"].get<double>(), needed);
  EXPECT_FALSE(pt["horizon"]["adequate"].get<bool>());
  EXPECT_EQ(pt["mc_verdict"], "inconclusive");
  EXPECT_NE(pt["classification"], "contradiction");
  EXPECT_NE(pt["reason"].get<std::string>().find("horizon too short"), std::string::npos) << pt["reason"];

  const RunResult r = Run({"verify", batch, "--auto-steps", "--out", (work_ / "auto").string(), "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json extended_run = json::parse(r.out);
  const json& extended = extended_run["points"][0];
  EXPECT_EQ(extended["steps"].get<double>(), needed);  // below the 20000 cap
  EXPECT_EQ(extended["horizon"]["steps_requested"], 40);
  EXPECT_TRUE(extended["horizon"]["adequate"].get<bool>());
  EXPECT_EQ(extended["curve"]["k"].back().get<double>(), needed);
  EXPECT_NE(extended["classification"], "contradiction");
}

TEST_F(VerifyCli, BadBatchesExitTwoNamingTheFieldAndWriteNothing) {
  const std::string spec = Example("pendulum-2x2.json");
  const std::vector<BadBatch> cases = {
      {"no_systems", R"({"steps": 10})", "systems"},
      {"empty_systems", R"({"systems": []})", "systems"},
      {"unknown_key", "{\"systems\": [\"" + spec + "\"], \"speed\": 1}", "speed"},
      {"missing_spec", R"({"systems": ["nowhere.json"]})", "systems[0]"},
      {"bad_inline", R"({"systems": [{"plant": {"A": [[1, 2]]}}]})", "systems[0]"},
      {"p_out_of_range", "{\"systems\": [\"" + spec + "\"], \"sweeps\": {\"p\": [0.1, 1.5]}}", "sweeps.p[1]"},
      {"unknown_sweep", "{\"systems\": [\"" + spec + "\"], \"sweeps\": {\"r\": [1]}}", "sweeps.r"},
      {"bad_estimator", "{\"systems\": [\"" + spec + "\"], \"estimator\": \"magic\"}", "estimator"},
      {"bad_steps", "{\"systems\": [\"" + spec + "\"], \"steps\": 2}", "steps"},
      {"not_json", "{\"systems\": [", "batch"},
      {"path_sweep_without_network", "{\"systems\": [\"" + spec + "\"], \"sweeps\": {\"network.sensor.loss.p\": [0.1]}}",
       "sweeps.network.sensor.loss.p"},
  };
  ExpectRefused(cases);
}

#if defined(COVOP_MPIEXEC) && defined(COVOP_NOMPI_BINARY)
/// CI runs as root: Open MPI refuses root unless both variables are set.
void AllowMpirunAsRoot() {
  ::setenv("OMPI_ALLOW_RUN_AS_ROOT", "1", 1);
  ::setenv("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1", 1);
}

TEST_F(VerifyCli, TwoMpiRanksWriteTheSameCsvAsOneProcess) {
  AllowMpirunAsRoot();
  const std::string batch = SixExampleBatch(", \"trajectories\": 4000, \"steps\": 60");
  ASSERT_EQ(Run({"verify", batch, "--out", (work_ / "single").string()}).exit_code, 0);
  const RunResult r = RunProgram(COVOP_MPIEXEC, {"--oversubscribe", "-np", "2", COVOP_BINARY, "verify", batch, "--out",
                                                 (work_ / "mpi").string()});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  EXPECT_EQ(ReadFile(work_ / "single" / "verify.csv"), ReadFile(work_ / "mpi" / "verify.csv"));
  const json result = json::parse(ReadFile(work_ / "mpi" / "verify.json"));
  EXPECT_EQ(result["timing"]["ranks"], 2);
}

TEST_F(VerifyCli, BuildWithoutMpiRefusesUnderMpirun) {
  AllowMpirunAsRoot();
  const std::string batch = SixExampleBatch();
  const fs::path out = work_ / "refused";
  const RunResult r =
      RunProgram(COVOP_MPIEXEC, {"--oversubscribe", "-np", "2", COVOP_NOMPI_BINARY, "verify", batch, "--out", out.string()});
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.err.find("built without MPI"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out));
  // The same binary without mpirun works.
  const RunResult alone = RunProgram(COVOP_NOMPI_BINARY, {"verify", SixExampleBatch(", \"trajectories\": 500, \"steps\": 20"),
                                                          "--out", (work_ / "alone").string()});
  EXPECT_EQ(alone.exit_code, 0) << alone.err;
}
#endif


// ---- specs with a network section -----------------------------------------------------------

class NetworkVerify : public VerifyCli {
 protected:
  /// One loop of each policy (zero, hold, predict TCP-like and UDP-like) and each loss model
  /// (bernoulli, markov, gilbert-elliott, chain) on the open-loop-stable plant
  /// A = [[0.9, 0.5], [0, 0.8]], B = [0; 1] with its LQR gain. The losses are mild enough that
  /// E||z||^4 stays finite (the plain estimator's error bars are honest there).
  std::string PolicyBatch(int seed, const std::string& estimator = "") {
    const json plant = json::parse(R"({"A": [[0.9, 0.5], [0.0, 0.8]], "B": [[0.0], [1.0]]})");
    const auto system = [&](const std::string& name, const std::string& network) {
      return json{{"name", name}, {"plant", plant}, {"network", json::parse(network)}};
    };
    json systems = json::array();
    systems.push_back(system("sensor bernoulli zero", R"({"sensor": {"loss": {"model": "bernoulli", "p": 0.3}}})"));
    systems.push_back(system("sensor markov hold",
                             R"({"sensor": {"loss": {"model": "markov", "p": 0.1, "q": 0.7}, "on_loss": "hold"}})"));
    systems.push_back(system("actuator gilbert-elliott hold", R"({"actuator": {"loss": {"model": "gilbert-elliott",
        "p": 0.1, "q": 0.6, "loss_good": 0.05, "loss_bad": 0.5}, "on_loss": "hold"}})"));
    systems.push_back(system("sensor chain zero, actuator bernoulli hold", R"({"sensor": {"loss": {"model": "chain",
        "transition": [[0.8, 0.15, 0.05], [0.3, 0.6, 0.1], [0.2, 0.3, 0.5]], "loss": [0, 0.3, 0.9], "initial": [1, 0, 0]}},
        "actuator": {"loss": {"model": "bernoulli", "p": 0.2}, "on_loss": "hold"}})"));
    systems.push_back(system("sensor markov predict, TCP-like", R"({"sensor": {"loss": {"model": "markov", "p": 0.2,
        "q": 0.5}, "on_loss": "predict"}, "actuator": {"loss": {"model": "bernoulli", "p": 0.1}}})"));
    systems.push_back(system("sensor bernoulli predict, UDP-like, actuator hold", R"({"sensor": {"loss": {"model":
        "bernoulli", "p": 0.3}, "on_loss": "predict"}, "actuator": {"loss": {"model": "bernoulli", "p": 0.2},
        "on_loss": "hold"}, "acknowledged": false})"));
    json batch = {{"systems", systems}, {"trajectories", 20000}, {"steps", 200}, {"seed", seed}};
    if (!estimator.empty()) batch["estimator"] = estimator;
    return WriteSpec("network-" + std::to_string(seed) + estimator + ".json", batch.dump());
  }
};

// The Monte Carlo of every network loop agrees with its exact curve (simultaneous 99.9%
// intervals over the recorded steps, and the growth fit): the batch's default estimator
// (importance over the joint chain) for two seeds, plain paths and conditional switch
// sequences for one; the verifier's seeded fault (the paths simulated with -L) is caught as
// a contradiction at every point by plain paths, and never passes as agreement.
TEST_F(NetworkVerify, EveryPolicyAndLossModelAgrees) {
  for (const auto& [seed, estimator] : std::vector<std::pair<int, std::string>>{
           {3, ""}, {4, ""}, {3, "plain"}, {3, "conditional"}}) {
    const RunResult r = Run({"verify", PolicyBatch(seed, estimator), "--out",
                             (work_ / ("out" + std::to_string(seed) + estimator)).string(), "--threads", "2", "--json"});
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const json result = json::parse(r.out);
    ASSERT_EQ(result["points"].size(), 6u);
    for (const auto& pt : result["points"]) {
      EXPECT_EQ(pt["classification"], "agrees") << seed << ": " << pt["system"] << ": " << pt["reason"];
      EXPECT_EQ(pt["mc_vs_exact"]["status"], "consistent") << pt["system"];
      EXPECT_EQ(pt["model"], "network");
      EXPECT_EQ(pt["estimator"], estimator.empty() ? "importance" : estimator);
      EXPECT_TRUE(pt["p"].is_null());
      EXPECT_EQ(pt["paper_verdict"], "none");
      EXPECT_EQ(pt["exact_verdict"], "stable");
    }
  }
  // The seeded fault (paths simulated with -L). Plain paths have honest error bars, so the
  // fault is a contradiction at every point. The default importance estimator tilts by the
  // exact operator of the loop as specified, not of the faulty one, so its weights may
  // degenerate; verify then withholds judgement (inconclusive, naming the degenerate
  // weights) but never reports agreement.
  ::setenv("COVOP_VERIFY_SEEDED_FAULT", "gain-sign", 1);
  const RunResult bad_plain = Run({"verify", PolicyBatch(3, "plain"), "--out", (work_ / "fault-plain").string(), "--json"});
  const RunResult bad = Run({"verify", PolicyBatch(3), "--out", (work_ / "fault").string(), "--json"});
  ::unsetenv("COVOP_VERIFY_SEEDED_FAULT");
  ASSERT_EQ(bad_plain.exit_code, 0) << bad_plain.err;
  ASSERT_EQ(bad.exit_code, 0) << bad.err;
  // Each parsed document is kept alive for its loop: a range over a member of a temporary
  // dangles (found by AddressSanitizer).
  const json bad_plain_doc = json::parse(bad_plain.out);
  ASSERT_EQ(bad_plain_doc["points"].size(), 6u);
  for (const auto& pt : bad_plain_doc["points"])
    EXPECT_EQ(pt["classification"], "contradiction") << pt["system"] << ": " << pt["reason"];
  const json bad_doc = json::parse(bad.out);
  ASSERT_EQ(bad_doc["points"].size(), 6u);
  int caught = 0;
  for (const auto& pt : bad_doc["points"]) {
    if (pt["classification"] == "contradiction") {
      ++caught;
      continue;
    }
    EXPECT_EQ(pt["classification"], "inconclusive") << pt["system"] << ": " << pt["reason"];
    EXPECT_NE(pt["reason"].get<std::string>().find("importance weights degenerate"), std::string::npos)
        << pt["system"] << ": " << pt["reason"];
  }
  EXPECT_GE(caught, 1) << "the seeded fault was caught at no point";
}

// Output feedback with a fixed-gain estimator (y = x_1 + v): the loop is a jump system on
// [x; xb (; u_{k-1})], so verify checks its Monte Carlo against its exact curve like any
// network loop — TCP-like and UDP-like, sensor and actuator losses, a given K and the
// steady-state Kalman gain.
TEST_F(NetworkVerify, OutputFeedbackLoopsAgree) {
  const json plant = json::parse(R"({"A": [[0.9, 0.5], [0.0, 0.8]], "B": [[0.0], [1.0]], "C": [[1, 0]], "V": [[0.1]]})");
  const auto system = [&](const std::string& name, const std::string& network, const json& K) {
    return json{{"name", name}, {"plant", plant}, {"network", json::parse(network)},
                {"estimator", {{"type", "fixed-gain"}, {"K", K}}}};
  };
  json systems = json::array();
  systems.push_back(system("sensor bernoulli, Kalman gain, TCP-like",
                           R"({"sensor": {"loss": {"model": "bernoulli", "p": 0.3}}})", "kalman"));
  systems.push_back(system("sensor markov, actuator hold, UDP-like", R"({"sensor": {"loss": {"model": "markov",
      "p": 0.2, "q": 0.5}}, "actuator": {"loss": {"model": "bernoulli", "p": 0.2}, "on_loss": "hold"},
      "acknowledged": false})", json::parse("[[0.6], [0.2]]")));
  systems.push_back(system("actuator gilbert-elliott zero, TCP-like", R"({"actuator": {"loss": {"model":
      "gilbert-elliott", "p": 0.1, "q": 0.6, "loss_good": 0.05, "loss_bad": 0.5}}})", json::parse("[[0.6], [0.2]]")));
  for (const std::string estimator : {"plain", "importance"}) {
    const json batch = {{"systems", systems}, {"trajectories", 20000}, {"steps", 150}, {"seed", 5},
                        {"estimator", estimator}};
    const RunResult r = Run({"verify", WriteSpec("feedback-" + estimator + ".json", batch.dump()), "--out",
                             (work_ / ("feedback-" + estimator)).string(), "--threads", "2", "--json"});
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const json result = json::parse(r.out);
    ASSERT_EQ(result["points"].size(), 3u);
    for (const auto& pt : result["points"]) {
      EXPECT_EQ(pt["classification"], "agrees") << estimator << ": " << pt["system"] << ": " << pt["reason"];
      EXPECT_EQ(pt["exact_verdict"], "stable") << pt["system"];
    }
  }
}

// A Kalman estimator: no exact curve exists, so verify compares the Monte Carlo of the
// random Riccati recursion with the exact bounds S_k <= E[P_k] <= X_k after the same number
// of steps. a = 1.5, c = 1, W = V = 1: at p = 0.1 ((1 - lambda) a^4 = 0.51 < 1, finite second
// moment) the mean sits between the bounds (agrees); at p = 0.25 the second moment is infinite
// ((1 - lambda) a^4 = 1.27) and the point is inconclusive whatever the mean does; a Markov
// sensor link has no bounds (inconclusive, saying so).
TEST_F(NetworkVerify, KalmanEstimatorAgainstItsBounds) {
  const json plant = json::parse(R"({"A": [[1.5]], "B": [[1]], "C": [[1]], "V": [[1]]})");
  const auto system = [&](const std::string& name, const std::string& loss) {
    return json{{"name", name}, {"plant", plant}, {"gain", {{"L", {{1.0}}}}}, {"loss", json::parse(loss)},
                {"estimator", {{"type", "kalman"}}}};
  };
  json systems = json::array();
  systems.push_back(system("bernoulli 0.1", R"({"model": "bernoulli", "p": 0.1})"));
  systems.push_back(system("bernoulli 0.25", R"({"model": "bernoulli", "p": 0.25})"));
  systems.push_back(system("markov", R"({"model": "markov", "p": 0.1, "q": 0.6})"));
  const json batch = {{"systems", systems}, {"trajectories", 20000}, {"steps", 100}, {"seed", 3}, {"estimator", "plain"}};
  const RunResult r = Run({"verify", WriteSpec("kalman-batch.json", batch.dump()), "--out", (work_ / "kalman").string(),
                           "--threads", "2", "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json result = json::parse(r.out);
  ASSERT_EQ(result["points"].size(), 3u);
  const json& light = result["points"][0];
  EXPECT_EQ(light["model"], "kalman");
  EXPECT_EQ(light["classification"], "agrees") << light["reason"];
  EXPECT_EQ(light["exact_verdict"], "bounded");
  EXPECT_EQ(light["mc_vs_exact"]["status"], "within_bounds") << light["mc_vs_exact"].dump();
  // The band after 100 steps has converged to the limits: S = 1 / (1 - 0.1 a^2) = 1.290323
  // and the MARE root at lambda = 0.9.
  EXPECT_NEAR(light["mc_vs_exact"]["lower_bound"].get<double>(), 1 / (1 - 0.1 * 2.25), kScalarRiccatiClosedForm);
  const double c2 = 1 - 2.25 + 0.9 * 2.25, X = (2.25 + std::sqrt(2.25 * 2.25 + 4 * c2)) / (2 * c2);
  EXPECT_NEAR(light["mc_vs_exact"]["upper_bound"].get<double>(), X, kScalarRiccatiClosedForm);
  EXPECT_EQ(result["points"][1]["classification"], "inconclusive");
  EXPECT_TRUE(result["points"][1]["heavy_tails"].get<bool>());
  EXPECT_EQ(result["points"][2]["classification"], "inconclusive");
  EXPECT_NE(result["points"][2]["reason"].get<std::string>().find("Bernoulli"), std::string::npos);
}

// A sweep of a parameter path: the pendulum holding its input over a Bernoulli actuator link.
// rho at p = 0.1 is the public 0.772736302865 (an independent dense computation on [x; u_{k-1}]),
// and p* = 0.151276420593 separates the stable point from the unstable one.
TEST_F(NetworkVerify, SweepsAParameterPath) {
  const std::string spec = WriteSpec("pendulum-hold.json", R"({
    "plant": {"A": [[1.2, 1.0], [0.0, 1.1]], "B": [[0.0], [1.0]]},
    "network": {"actuator": {"loss": {"model": "bernoulli", "p": 0.1}, "on_loss": "hold"}}})");
  const std::string batch = WriteSpec("sweep.json", "{\"systems\": [\"" + spec +
      "\"], \"sweeps\": {\"network.actuator.loss.p\": [0.1, 0.3]}, \"trajectories\": 2000, \"steps\": 60}");
  const fs::path out = work_ / "out";
  const RunResult r = Run({"verify", batch, "--out", out.string(), "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json result = json::parse(r.out);
  ASSERT_EQ(result["points"].size(), 2u);
  const json& first = result["points"][0];
  EXPECT_EQ(first["parameters"]["network.actuator.loss.p"], 0.1);
  EXPECT_NEAR(first["rho_exact"].get<double>(), 0.772736302865, kQuoted12DigitsSlack);
  EXPECT_EQ(first["exact_verdict"], "stable");
  EXPECT_EQ(result["points"][1]["exact_verdict"], "unstable");
  // Nothing is claimed that the evidence cannot carry: these paths have E||z||^4 = infinity.
  for (const auto& pt : result["points"]) EXPECT_NE(pt["classification"], "contradiction") << pt["reason"];
  const auto lines = SplitLines(ReadFile(out / "verify.csv"));
  ASSERT_EQ(lines.size(), 3u);
  EXPECT_NE(lines[1].find("network.actuator.loss.p = 0.1"), std::string::npos) << lines[1];
  EXPECT_FALSE(ContainsNan(ReadFile(out / "verify.json")));
}

// Where a network is the paper's loop (sensor link only, zero input, Bernoulli or two-state
// losses) its points carry the paper's verdict, rule and bound, the same as the same loop
// written with the loss shorthand; elsewhere "n/a".
TEST_F(NetworkVerify, ThePapersVerdictWhereItsHypothesesHold) {
  const std::string network = WriteSpec("scalar-net.json", R"({"plant": {"A": 2, "B": 1},
    "network": {"sensor": {"loss": {"model": "markov", "p": 0.1, "q": 0.6}}}})");
  const std::string shorthand = WriteSpec("scalar-loss.json", R"({"plant": {"A": 2, "B": 1},
    "loss": {"model": "markov", "p": 0.1, "q": 0.6}})");
  const std::string held = WriteSpec("scalar-hold.json", R"({"plant": {"A": 2, "B": 1},
    "network": {"sensor": {"loss": {"model": "markov", "p": 0.1, "q": 0.6}, "on_loss": "hold"}}})");
  const std::string batch = WriteSpec("paper.json", "{\"systems\": [\"" + network + "\", \"" + shorthand + "\", \"" + held +
                                                        "\"], \"trajectories\": 2000, \"steps\": 40}");
  const RunResult r = Run({"verify", batch, "--out", (work_ / "out").string(), "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json points = json::parse(r.out)["points"];
  ASSERT_EQ(points.size(), 3u);
  EXPECT_EQ(points[0]["model"], "network");
  EXPECT_EQ(points[1]["model"], "markov");
  EXPECT_NE(points[0]["paper_verdict"], "none") << points[0].dump(2);
  EXPECT_EQ(points[0]["paper_verdict"], points[1]["paper_verdict"]);
  EXPECT_EQ(points[0]["paper_rule"], points[1]["paper_rule"]);
  EXPECT_EQ(points[0]["paper_bound"], points[1]["paper_bound"]);
  EXPECT_EQ(points[2]["paper_verdict"], "none");
  EXPECT_EQ(points[2]["paper_rule"].get<std::string>().rfind("n/a", 0), 0u) << points[2]["paper_rule"];
}

TEST_F(NetworkVerify, BadBatchesNameTheField) {
  const std::string spec = WriteSpec("net.json", R"({"plant": {"A": 2, "B": 1},
    "network": {"sensor": {"loss": {"model": "bernoulli", "p": 0.1}}}})");
  const std::string quantized = WriteSpec("net-c.json", R"({"plant": {"A": 2, "B": 1}, "channel": {"capacity_bits": 4},
    "network": {"sensor": {"loss": {"model": "bernoulli", "p": 0.1}}}})");
  const std::string systems = "{\"systems\": [\"" + spec + "\"]";
  const std::vector<BadBatch> cases = {
      {"p_sweep", systems + ", \"sweeps\": {\"p\": [0.1]}}", "sweeps.p"},
      {"unknown_path", systems + ", \"sweeps\": {\"network.sensor.loss.q\": [0.1]}}", "sweeps.network.sensor.loss.q"},
      {"path_out_of_range", systems + ", \"sweeps\": {\"network.sensor.loss.p\": [1.5]}}", "sweeps.network.sensor.loss.p[0]"},
      {"enumerate", systems + ", \"estimator\": \"enumerate\"}", "estimator"},
      {"finite_capacity", "{\"systems\": [\"" + quantized + "\"]}", "systems[0].channel.capacity_bits"},
      {"capacity_sweep", systems + ", \"sweeps\": {\"capacity_bits\": [3]}}", "sweeps.capacity_bits"},
  };
  ExpectRefused(cases);
}

}  // namespace
}  // namespace covop::cli_test
