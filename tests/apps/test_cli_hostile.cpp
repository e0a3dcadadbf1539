// Hostile and extreme input through the covop command line: typos, invalid UTF-8, names
// built to inject commands into gnuplot scripts or the HTML report, overflowing numbers,
// unbounded inputs, unwritable outputs and interrupted runs. Each test reproduces a case
// the mutation fuzzer (tests/fuzz/cli_fuzz.py) found; the rule it checks is in its name.
#include <gtest/gtest.h>

#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "apps/cli_runner.hpp"

extern char** environ;

namespace covop {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using cli_test::CliFixture;
using cli_test::ErrorObject;
using cli_test::Example;
using cli_test::ReadFile;
using cli_test::RunResult;

class CliHostile : public CliFixture {
 protected:
  /// Every file below `folder` (recursively), as paths relative to it.
  static std::set<std::string> Tree(const fs::path& folder) {
    std::set<std::string> names;
    if (!fs::exists(folder)) return names;
    for (const auto& entry : fs::recursive_directory_iterator(folder))
      names.insert(fs::relative(entry.path(), folder).string());
    return names;
  }
  /// A file named INJECTED anywhere below the test's folder: a command ran.
  bool Injected() const {
    for (const auto& entry : fs::recursive_directory_iterator(root_))
      if (entry.path().filename() == "INJECTED") return true;
    return fs::exists("INJECTED");
  }
  /// A scalar Bernoulli spec (the paper's example: alpha = 2, alpha - b l = 0.4) with `name`.
  static json Scalar(const json& name) {
    json spec = {{"plant", {{"A", 2.0}, {"B", 1.0}}},
                 {"gain", {{"L", 1.6}}},
                 {"loss", {{"model", "bernoulli"}, {"p", 0.1}}}};
    if (!name.is_null()) spec["name"] = name;
    return spec;
  }
  /// A batch of one inline system, short enough to run in a second.
  static json SmallBatch(const json& system) {
    return {{"systems", json::array({system})}, {"estimator", "plain"}, {"trajectories", 200}, {"steps", 16}};
  }
};

// ---- did you mean -----------------------------------------------------------------------

TEST_F(CliHostile, UnknownSubcommandNamesTheClosestCommand) {
  const RunResult r = Run({"analyse", "x"});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("unknown subcommand 'analyse' (did you mean 'analyze'?)"), std::string::npos) << r.err;
  const RunResult far = Run({"frobnicate", "--json"});
  EXPECT_EQ(far.exit_code, 2);
  EXPECT_NE(far.err.find("unknown subcommand 'frobnicate' (commands: analyze, "), std::string::npos) << far.err;
  EXPECT_FALSE(ErrorObject(far.err).is_null()) << far.err;
}

TEST_F(CliHostile, UnknownSpecKeyNamesTheClosestKey) {
  json spec = Scalar("typo");
  spec["lsos"] = spec["loss"];
  spec.erase("loss");
  const RunResult r = Run({"analyze", WriteSpec("typo.json", spec.dump())});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("lsos: unknown key"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("did you mean 'loss'?"), std::string::npos) << r.err;
  // The same in a batch.
  json batch = SmallBatch(Scalar("b"));
  batch["trajectoris"] = 10;
  const RunResult b = Run({"verify", WriteSpec("batch.json", batch.dump()), "--out", (work_ / "v").string()});
  EXPECT_EQ(b.exit_code, 2);
  EXPECT_NE(b.err.find("did you mean 'trajectories'?"), std::string::npos) << b.err;
}

// ---- invalid UTF-8: the JSON error object is always written ----------------------------

TEST_F(CliHostile, InvalidUtf8GivesAJsonErrorInEveryCommand) {
  // A raw 0xFF byte in the name: nlohmann's parse error quotes it; serialising that message
  // as JSON used to throw inside the error handler (SIGABRT).
  const std::string spec = WriteSpec("bad.json", std::string(R"({"name": "x)") + '\xff' +
                                                     R"(", "plant": {"A": 2, "B": 1}, "gain": {"L": 1.6}})");
  const std::string out = (work_ / "o").string();
  const std::vector<std::vector<std::string>> commands = {
      {"analyze", spec, "--json"},
      {"lyapunov", spec, "--json"},
      {"region", spec, "--json", "--out", out},
      {"simulate", spec, "--json", "--out", out},
      {"design", spec, "--json"},
      {"curves", spec, "--json", "--out", out}};
  for (const auto& args : commands) {
    const RunResult r = Run(args);
    EXPECT_EQ(r.exit_code, 2) << r.command << "\n" << r.err;
    const json error = ErrorObject(r.err);
    ASSERT_FALSE(error.is_null()) << r.command << "\n" << r.err;
    EXPECT_NE(error["error"]["message"].get<std::string>().find("\\xFF"), std::string::npos) << r.err;
  }
  // verify: the bad spec inside systems[0].
  const std::string batch = WriteSpec("batch.json", R"({"systems": ["bad.json"], "trajectories": 100, "steps": 8})");
  const RunResult v = Run({"verify", batch, "--json", "--out", out});
  EXPECT_EQ(v.exit_code, 2) << v.err;
  const json error = ErrorObject(v.err);
  ASSERT_FALSE(error.is_null()) << v.err;
  EXPECT_EQ(error["error"]["field"], "systems[0].spec");
  // UTF-16 text (a BOM and NUL bytes) is malformed JSON with a JSON error too.
  std::string utf16 = "\xff\xfe";
  for (const char c : Scalar("u").dump()) utf16 += std::string{c, '\0'};
  const RunResult u = Run({"analyze", WriteSpec("utf16.json", utf16), "--json"});
  EXPECT_EQ(u.exit_code, 2);
  EXPECT_FALSE(ErrorObject(u.err).is_null()) << u.err;
  EXPECT_FALSE(fs::exists(out));
}

TEST_F(CliHostile, AFileNameThatIsNotUtf8StillGivesJson) {
  // Without "name" the file's stem names the spec; a stem of invalid UTF-8 is escaped.
  const std::string spec = WriteSpec(std::string("caf\xe9.json"), Scalar(nullptr).dump());
  const json doc = RunJson({"analyze", spec, "--json"});
  ASSERT_TRUE(doc.is_object());
  EXPECT_EQ(doc["name"], "caf\\xE9");
}

// ---- command injection through the name -------------------------------------------------

TEST_F(CliHostile, ANameWithANewlineIsRefused) {
  // The reproducer: "x\n!touch INJECTED\n#" put "!touch INJECTED" on a gnuplot line of its own.
  const RunResult r = Run({"region", WriteSpec("inject.json", Scalar("x\n!touch INJECTED\n#").dump()), "--out",
                           (work_ / "r").string()});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("name: must be one line of printable text"), std::string::npos) << r.err;
  EXPECT_FALSE(Injected());
}

TEST_F(CliHostile, HostileNamesNeverReachAShellOrTheHtml) {
  // Without a "name" the file name is used: a file name may hold a newline too.
  std::vector<std::string> stems = {"x\n!touch INJECTED\n#"};
  const std::vector<std::string> names = {"!touch INJECTED", "`touch INJECTED`", "$(touch INJECTED)",
                                          "a'b' . system('touch INJECTED') . '",
                                          "</script><script>alert(1)</script>", "x\" onload=\"alert(1)"};
  int index = 0;
  const auto check_folder = [&](const fs::path& folder, const std::string& what) {
    for (const auto& entry : fs::recursive_directory_iterator(folder)) {
      if (entry.path().extension() != ".gp") continue;
      std::istringstream lines(ReadFile(entry.path()));
      for (std::string line; std::getline(lines, line);)
        EXPECT_FALSE(!line.empty() && line[0] == '!') << what << ": " << entry.path() << " has a shell line";
    }
  };
  std::vector<std::pair<std::string, std::string>> specs;  // (path, label)
  for (const auto& stem : stems) specs.push_back({WriteSpec(stem + ".json", Scalar(nullptr).dump()), stem});
  for (const auto& name : names)
    specs.push_back({WriteSpec("hostile" + std::to_string(index++) + ".json", Scalar(name).dump()), name});
  for (const auto& [path, label] : specs) {
    const fs::path r = work_ / ("r" + std::to_string(index));
    const fs::path s = work_ / ("s" + std::to_string(index));
    const fs::path v = work_ / ("v" + std::to_string(index++));
    const RunResult region = Run({"region", path, "--grid", "10", "--out", r.string()});
    EXPECT_EQ(region.exit_code, 0) << label << "\n" << region.err;
    const RunResult simulate =
        Run({"simulate", path, "--trajectories", "50", "--steps", "10", "--quiet", "--out", s.string()});
    EXPECT_EQ(simulate.exit_code, 0) << label << "\n" << simulate.err;
    json batch = SmallBatch(ReadFile(path).empty() ? json() : json::parse(ReadFile(path)));
    batch["systems"] = json::array({fs::path(path).filename().string()});
    const RunResult verify = Run({"verify", WriteSpec("batch.json", batch.dump()), "--out", v.string()});
    EXPECT_EQ(verify.exit_code, 0) << label << "\n" << verify.err;
    EXPECT_FALSE(Injected()) << label;
    if (region.exit_code == 0) check_folder(r, label);
    if (simulate.exit_code == 0) check_folder(s, label);
    if (verify.exit_code == 0) {
      check_folder(v, label);
      const std::string html = ReadFile(v / "report.html");
      // Well-formed: the only markup is covop's own (no script element, no raw quote in an
      // attribute), the hostile text appears escaped.
      EXPECT_EQ(html.find("<script"), std::string::npos) << label;
      EXPECT_EQ(html.find("</script"), std::string::npos) << label;
      EXPECT_EQ(html.find("onload=\""), std::string::npos) << label;
      EXPECT_EQ(html.rfind("</body></html>\n"), html.size() - 15) << label;
    }
  }
  EXPECT_FALSE(Injected());
}

// ---- overflowing numbers ------------------------------------------------------------------

TEST_F(CliHostile, OverflowingProductsAreBadInputInEveryCommand) {
  // A = 2 with L = 1e200: (A - BL)^2 = 1e400 overflows. lyapunov used to print
  // operator_spectral_radius -1.0, region rho = 3.9e252, design abort on an invariant.
  json spec = Scalar("overflow");
  spec["gain"]["L"] = 1e200;
  const std::string path = WriteSpec("overflow.json", spec.dump());
  const std::string out = (work_ / "o").string();
  for (const auto& args : std::vector<std::vector<std::string>>{{"analyze", path},
                                                                {"lyapunov", path, "--json"},
                                                                {"region", path, "--out", out},
                                                                {"simulate", path, "--out", out},
                                                                {"design", path},
                                                                {"curves", path, "--out", out}}) {
    const RunResult r = Run(args);
    EXPECT_EQ(r.exit_code, 2) << r.command << "\n" << r.out << r.err;
    EXPECT_NE(r.err.find("gain.L: ||B L||_F = 1e+200 exceeds the limit 1e+38"), std::string::npos)
        << r.command << "\n" << r.err;
  }
  // The defective 5-state plant scaled by 1e154 ("dense eigensolve failed", exit 1).
  json jordan = json::array(), B = json::array();
  for (int i = 0; i < 5; ++i) {
    json row = json::array();
    for (int j = 0; j < 5; ++j) row.push_back(i == j ? 1.1e154 : (j == i + 1 ? 1e154 : 0.0));
    jordan.push_back(row);
    B.push_back({1.0});
  }
  const json big = {{"plant", {{"A", jordan}, {"B", B}}},
                    {"loss", {{"model", "markov"}, {"p", 0.1}, {"q", 0.5}}}};
  const RunResult r = Run({"analyze", WriteSpec("big.json", big.dump())});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("plant.A: ||A||_F"), std::string::npos) << r.err;
}

// ---- valid but extreme input gets an answer, or bad input, never an internal error ---------

TEST_F(CliHostile, DegeneratePlantsAndChainsGetAnswers) {
  // A zero 20 x 20 plant: its covariance operator is 0 and the Krylov space breaks down
  // ("UpperHessenbergSchur: Schur decomposition failed", exit 1); rho = 0 exactly.
  json zero = {{"plant", {{"A", json::array()}, {"B", json::array()}}},
               {"loss", {{"model", "bernoulli"}, {"p", 0.1}}}};
  for (int i = 0; i < 20; ++i) {
    zero["plant"]["A"].push_back(std::vector<double>(20, 0.0));
    zero["plant"]["B"].push_back({1.0});
  }
  const RunResult region = Run({"region", WriteSpec("zero.json", zero.dump()), "--grid", "4", "--json", "--out",
                                (work_ / "r").string()});
  EXPECT_EQ(region.exit_code, 0) << region.err;
  // Bernoulli p = 0 and p = 1e-300, an alternating chain (p = q = 1), a chain that almost
  // never leaves ON: the heavy-tail index a^(kappa/2) overflowed in the tilt (exit 1).
  const std::vector<json> losses = {{{"model", "bernoulli"}, {"p", 0.0}},
                                    {{"model", "bernoulli"}, {"p", 1e-300}},
                                    {{"model", "markov"}, {"p", 1.0}, {"q", 1.0}},
                                    {{"model", "markov"}, {"p", 1e-300}, {"q", 1.0}}};
  int index = 0;
  for (const json& loss : losses) {
    json spec = Scalar("extreme");
    spec["loss"] = loss;
    const std::string path = WriteSpec("loss" + std::to_string(index++) + ".json", spec.dump());
    for (const std::string estimator : {"plain", "conditional", "importance", "enumerate"}) {
      const RunResult r = Run({"simulate", path, "--estimator", estimator, "--trajectories", "100", "--steps",
                               estimator == "enumerate" ? "6" : "10", "--quiet", "--out", (work_ / "s").string()});
      EXPECT_EQ(r.exit_code, 0) << loss.dump() << " " << estimator << "\n" << r.err;
    }
  }
  // Scalar plain run at infinite capacity: there is no quantizer step to clamp.
  const RunResult plain = Run({"simulate", WriteSpec("plain.json", Scalar("plain").dump()), "--trajectories", "200",
                               "--steps", "20", "--quiet", "--json", "--out", (work_ / "p").string()});
  EXPECT_EQ(plain.exit_code, 0) << plain.err;
  EXPECT_EQ((plain.out + plain.err).find("fell below 0"), std::string::npos) << plain.out << plain.err;
  // A = B = 0 with a finite channel: the paper's floor (1/2) log2(pi e a^2 / 6) is -inf, so
  // there is none (null), not an internal "non-finite value in output".
  const json stuck = {{"plant", {{"A", 0.0}, {"B", 0.0}}}, {"loss", {{"model", "bernoulli"}, {"p", 0.1}}},
                      {"channel", {{"capacity_bits", 6}}}};
  const json doc = RunJson({"analyze", WriteSpec("stuck.json", stuck.dump()), "--json"});
  ASSERT_TRUE(doc.is_object());
  EXPECT_TRUE(doc["capacity"]["paper_floor_bits"].is_null()) << doc["capacity"].dump();
}

TEST_F(CliHostile, AnIllConditionedLqrIsAStatusNotAnInternalError) {
  // A random 80-state plant with entries uniform in [-1.7, 1.7] (spectral radius about 9)
  // and one input: the DARE solver fails to converge ("did not converge", exit 1 before).
  std::uint64_t state = 12345;
  const auto uniform = [&state] {  // 64-bit LCG (Knuth's MMIX constants), top 53 bits
    state = state * 6364136223846793005ULL + 1442695040888963407ULL;
    return static_cast<double>(state >> 11) / 9007199254740992.0;
  };
  json A = json::array(), B = json::array();
  for (int i = 0; i < 80; ++i) {
    json row = json::array();
    for (int j = 0; j < 80; ++j) row.push_back(3.4 * uniform() - 1.7);
    A.push_back(row);
    B.push_back({3.4 * uniform() - 1.7});
  }
  const json spec = {{"plant", {{"A", A}, {"B", B}}}, {"loss", {{"model", "bernoulli"}, {"p", 0.01}}},
                     {"channel", {{"capacity_bits", 1e300}}}};
  const RunResult r = Run({"design", WriteSpec("r80.json", spec.dump()), "--objective", "lqr"});
  EXPECT_TRUE(r.exit_code == 0 || r.exit_code == 2) << r.exit_code << "\n" << r.err;
  if (r.exit_code == 2) {
    EXPECT_NE(r.err.find("covop: gain"), std::string::npos) << r.err;
  }
  EXPECT_EQ(r.err.find("internal error"), std::string::npos) << r.err;
}

// ---- bounded inputs -----------------------------------------------------------------------

TEST_F(CliHostile, UnboundedInputsAreRefusedQuickly) {
  // /dev/zero would be read until memory runs out.
  bool timed_out = false;
  const RunResult zero = RunProgram(COVOP_BINARY, {"analyze", "/dev/zero"}, 30, &timed_out);
  EXPECT_FALSE(timed_out);
  EXPECT_EQ(zero.exit_code, 2);
  EXPECT_NE(zero.err.find("larger than the limit of 8 MiB"), std::string::npos) << zero.err;
  // A 5 MB name (gnuplot took 72 s and 500 MB on it).
  const RunResult name = Run({"region", WriteSpec("long.json", Scalar(std::string(5'000'000, 'n')).dump()),
                              "--out", (work_ / "r").string()});
  EXPECT_EQ(name.exit_code, 2);
  EXPECT_NE(name.err.find("name: string of 5000000 bytes is longer than the limit of 4096"), std::string::npos)
      << name.err.substr(0, 300);
  EXPECT_FALSE(fs::exists(work_ / "r"));
}

TEST_F(CliHostile, DuplicateKeysAreRefusedInSpecsAndBatches) {
  const RunResult spec =
      Run({"analyze", WriteSpec("dup.json", R"({"plant": {"A": 2, "B": 1, "A": 3}, "gain": {"L": 1.6}})")});
  EXPECT_EQ(spec.exit_code, 2);
  EXPECT_NE(spec.err.find("plant.A: duplicate key"), std::string::npos) << spec.err;
  const RunResult batch = Run({"verify", WriteSpec("dupbatch.json", R"({"systems": [], "steps": 8, "steps": 9})"),
                               "--out", (work_ / "v").string()});
  EXPECT_EQ(batch.exit_code, 2);
  EXPECT_NE(batch.err.find("steps: duplicate key"), std::string::npos) << batch.err;
}

TEST_F(CliHostile, CountsFollowOneRuleInSpecsAndBatches) {
  // "seed": 1e3 is the integer 1000 in a batch as in a spec.
  json batch = SmallBatch(Scalar("seeded"));
  batch["seed"] = 1e3;
  const RunResult ok = Run({"verify", WriteSpec("seed.json", batch.dump()), "--json", "--out", (work_ / "v").string()});
  EXPECT_EQ(ok.exit_code, 0) << ok.err;
  if (ok.exit_code == 0) {
    EXPECT_EQ(json::parse(ok.out)["seed"], 1000);
  }
  // 2^64 - 1 trajectories: reported as the number given, not as -1.
  const std::string huge =
      R"({"systems": [{"plant": {"A": 2, "B": 1}, "gain": {"L": 1.6}, "loss": {"model": "bernoulli", "p": 0.1}}],
          "trajectories": 18446744073709551615})";
  const RunResult r = Run({"verify", WriteSpec("huge.json", huge), "--out", (work_ / "w").string()});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("trajectories: must be at most 100000000, got 18446744073709551615"), std::string::npos)
      << r.err;
  EXPECT_EQ(r.err.find("-1"), std::string::npos) << r.err;
}

// ---- output -------------------------------------------------------------------------------

TEST_F(CliHostile, AFullStandardOutputIsAnError) {
  // /dev/full accepts the open and fails every write with ENOSPC.
  const RunResult r = RunProgram("/bin/sh", {"-c", std::string("exec '") + COVOP_BINARY + "' analyze '" +
                                                       Example("paper-bernoulli-scalar.json") + "' > /dev/full"});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("standard output: cannot write: No space left on device"), std::string::npos) << r.err;
}

TEST_F(CliHostile, UnwritableOutputsAreBadInputCheckedFirst) {
  // /proc refuses new files even for root (a permission-bit test would not).
  const RunResult file = Run({"analyze", Example("paper-bernoulli-scalar.json"), "--output", "/proc/covop-report.txt"});
  EXPECT_EQ(file.exit_code, 2);
  EXPECT_NE(file.err.find("--output: cannot write into '/proc'"), std::string::npos) << file.err;
  // verify computed everything before it found the folder unwritable: a batch of 1e8 paths
  // would take minutes, so a quick exit shows that the check comes first.
  json batch = SmallBatch(Scalar("slow"));
  batch["trajectories"] = 100000000;
  batch["steps"] = 1000;
  bool timed_out = false;
  const RunResult folder = RunProgram(
      COVOP_BINARY, {"verify", WriteSpec("slow.json", batch.dump()), "--out", "/proc/covop-verify"}, 30, &timed_out);
  EXPECT_FALSE(timed_out);
  EXPECT_EQ(folder.exit_code, 2);
  EXPECT_NE(folder.err.find("--out: cannot write into '/proc'"), std::string::npos) << folder.err;
  for (const std::string command : {"region", "simulate", "curves"}) {
    const RunResult r = Run({command, Example("paper-bernoulli-scalar.json"), "--out", "/proc/covop-out"});
    EXPECT_EQ(r.exit_code, 2) << command << ": " << r.err;
    EXPECT_NE(r.err.find("cannot write into '/proc'"), std::string::npos) << r.err;
  }
  if (::geteuid() != 0) {  // permission bits bind only non-root users
    fs::create_directories(work_ / "ro");
    fs::permissions(work_ / "ro", fs::perms::owner_read | fs::perms::owner_exec);
    const RunResult ro = Run({"analyze", Example("paper-bernoulli-scalar.json"), "--output",
                              (work_ / "ro" / "x.txt").string()});
    EXPECT_EQ(ro.exit_code, 2);
    EXPECT_NE(ro.err.find("Permission denied"), std::string::npos) << ro.err;
    fs::permissions(work_ / "ro", fs::perms::owner_all);
  }
}

TEST_F(CliHostile, OutFoldersAreAllOrNothing) {
  const fs::path out = work_ / "region";
  const RunResult r = Run({"region", Example("paper-bernoulli-scalar.json"), "--out", out.string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  // Nothing hidden is left beside the folder or in it.
  for (const auto& name : WorkFiles()) EXPECT_NE(name[0], '.') << name;
  for (const auto& name : Tree(out)) EXPECT_NE(name[0], '.') << name;
  EXPECT_TRUE(fs::exists(out / "region.json"));
  // Temporaries of a killed run (a PID that is gone) are removed by the next run.
  pid_t dead = 0;
  char* argv[] = {const_cast<char*>("/bin/true"), nullptr};
  ASSERT_EQ(posix_spawn(&dead, "/bin/true", nullptr, nullptr, argv, environ), 0);
  ::waitpid(dead, nullptr, 0);
  const std::string suffix = std::to_string(dead);
  std::ofstream(out / (".region.csv.tmp" + suffix)) << "partial";
  fs::create_directories(work_ / (".region.covop-tmp" + suffix));
  fs::create_directories(out / (".covop-staging-" + suffix));
  const RunResult again = Run({"region", Example("paper-bernoulli-scalar.json"), "--out", out.string()});
  ASSERT_EQ(again.exit_code, 0) << again.err;
  for (const auto& name : WorkFiles()) EXPECT_NE(name[0], '.') << name;
  for (const auto& name : Tree(out)) EXPECT_NE(name[0], '.') << name;
  // A failing run (bad input found after the folder was staged) leaves no folder at all.
  json spec = Scalar("no-loss");
  spec.erase("loss");
  const RunResult bad = Run({"simulate", WriteSpec("noloss.json", spec.dump()), "--estimator", "importance",
                             "--out", (work_ / "never").string()});
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_FALSE(fs::exists(work_ / "never"));
}

TEST_F(CliHostile, AnInterruptedRunLeavesNoTraces) {
  // An old set in the folder, then a long simulate into it, ended by SIGTERM and by SIGINT:
  // the old files stay as they were, no temporary is left, no new file appears.
  const fs::path out = work_ / "sim";
  fs::create_directories(out);
  std::ofstream(out / "simulate.json") << "old";
  for (const int signal : {SIGTERM, SIGINT}) {
    std::vector<std::string> storage = {COVOP_BINARY, "simulate", Example("paper-bernoulli-scalar.json"),
                                        "--trajectories", "100000000", "--steps", "1000", "--quiet",
                                        "--out", out.string()};
    std::vector<char*> argv;
    for (auto& s : storage) argv.push_back(s.data());
    argv.push_back(nullptr);
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_addopen(&actions, 1, "/dev/null", O_WRONLY, 0);
    posix_spawn_file_actions_addopen(&actions, 2, "/dev/null", O_WRONLY, 0);
    pid_t pid = 0;
    ASSERT_EQ(posix_spawn(&pid, argv[0], &actions, nullptr, argv.data(), environ), 0);
    posix_spawn_file_actions_destroy(&actions);
    // Wait until the run has staged its folder (it exists from the start of the writes).
    std::this_thread::sleep_for(std::chrono::milliseconds(1500));
    ::kill(pid, signal);  // our own child, by its id
    int status = 0;
    ::waitpid(pid, &status, 0);
    EXPECT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == signal) << "status " << status;
    EXPECT_EQ(Tree(out), std::set<std::string>{"simulate.json"});
    EXPECT_EQ(ReadFile(out / "simulate.json"), "old");
    for (const auto& name : WorkFiles()) EXPECT_NE(name[0], '.') << name;
  }
}

}  // namespace
}  // namespace covop
