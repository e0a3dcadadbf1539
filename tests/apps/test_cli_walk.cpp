// A walk over every example spec (examples/*.json, the 100 Hz cart-pole included) and the
// commands a user runs on it, checking what no output may ever contain:
//   - NaN (every run, through cli_runner's check), "inf" printed as a number, or a
//     sentinel (-1 for a quantity that is never negative, |x| >= 1e150);
//   - a critical loss probability above a bound printed beside it. The bounds hold for
//     every gain: the covariance operator dominates p A (.) A^T in the PSD cone order, so
//     rho(T_p) >= p rho(A)^2 and p* <= min(1, 1/rho(A)^2); and the paper's Theorem 7 is a
//     sufficient condition, so its bound never exceeds the exact p*. The comparison is on
//     the printed numbers themselves, without tolerance: a report that contradicts itself
//     is wrong whatever the round-off.
//   - a spec written by `design --write-spec` that does not analyse cleanly.
#include <algorithm>
#include <filesystem>
#include <regex>
#include <string>
#include <vector>

#include "apps/cli_runner.hpp"

namespace covop::cli_test {
namespace {

/// The example specs, by file name (sorted, so test names are stable).
std::vector<std::string> ExampleNames() {
  std::vector<std::string> names;
  for (const auto& entry : fs::directory_iterator(kExamples)) {
    if (entry.is_regular_file() && entry.path().extension() == ".json") {
      names.push_back(entry.path().filename().string());
    }
  }
  std::sort(names.begin(), names.end());
  return names;
}

/// Keys whose values are never negative: a -1 there is a "not computed" sentinel leaking
/// into the output.
bool NonNegativeQuantity(const std::string& key) {
  static const std::regex kNames(
      "(residual|radius|rho|seconds|iterations|evaluations|critical_p|probability|variance|"
      "cost|tail_index|floor|bound|area|fraction|ess|effective_sample)",
      std::regex::icase);
  return std::regex_search(key, kNames);
}

/// Walks a JSON document; `path` names the place for failure messages.
void CheckNumbers(const json& value, const std::string& path, const std::string& key,
                  std::vector<std::string>& problems) {
  if (value.is_object()) {
    for (const auto& [child_key, child] : value.items()) {
      CheckNumbers(child, path + "." + child_key, child_key, problems);
    }
  } else if (value.is_array()) {
    // Arrays of numbers are matrices or data columns: entries may be negative.
    for (std::size_t i = 0; i < value.size(); ++i) {
      CheckNumbers(value[i], path + "[" + std::to_string(i) + "]", "", problems);
    }
  } else if (value.is_number()) {
    const double x = value.get<double>();
    if (!std::isfinite(x) || std::abs(x) >= 1e150) {
      problems.push_back(path + " = " + value.dump() + " (not a usable number)");
    } else if (!key.empty() && NonNegativeQuantity(key) && x < 0) {
      problems.push_back(path + " = " + value.dump() + " (a sentinel: this quantity is never negative)");
    }
  } else if (value.is_string()) {
    const std::string text = value.get<std::string>();
    static const std::regex kNumberWord("^[-+]?(nan|inf|infinity)$", std::regex::icase);
    if (std::regex_match(text, kNumberWord) && key.find("capacity") == std::string::npos &&
        key.find("bound") == std::string::npos) {
      problems.push_back(path + " = \"" + text + "\" (a number written as a word)");
    }
  }
}

const json* Find(const json& document, std::initializer_list<const char*> path) {
  const json* node = &document;
  for (const char* key : path) {
    if (!node->is_object() || !node->contains(key)) return nullptr;
    node = &(*node)[key];
  }
  return node;
}

/// p* <= min(1, 1/rho(A)^2) and Theorem 7's bound <= p*, on the printed numbers.
void CheckCriticalP(const json& document, const std::string& context, std::vector<std::string>& problems) {
  const json* radius = Find(document, {"norms", "A_spectral_radius"});
  const json* exact = Find(document, {"bernoulli", "critical_p_exact"});
  const json* paper = Find(document, {"bernoulli", "critical_p_paper"});
  if (radius && radius->is_number() && exact && exact->is_number()) {
    const double r = radius->get<double>();
    const double bound = r <= 1 ? 1.0 : 1.0 / (r * r);
    if (exact->get<double>() > bound) {
      problems.push_back(context + ": critical_p_exact " + exact->dump() +
                         " above 1/rho(A)^2 = " + json(bound).dump());
    }
    if (paper && paper->is_number() && paper->get<double>() > exact->get<double>()) {
      problems.push_back(context + ": Theorem 7's bound " + paper->dump() +
                         " above the exact p* " + exact->dump());
    }
  }
}

/// The design output's own limits against its p* (Bernoulli) or region area (Markov: the
/// Bernoulli limits bound the Bernoulli p*, not p_bar(q), which may reach 1).
void CheckDesignLimits(const json& document, const std::string& context, std::vector<std::string>& problems) {
  const json* model = Find(document, {"loss", "model"});
  if (model && *model == "markov") {
    const json* area = Find(document, {"markov_region_area"});
    const json* bound = Find(document, {"limits", "markov_region_area_upper_bound"});
    if (!bound || !bound->is_number()) {
      problems.push_back(context + ": a Markov design prints no limits.markov_region_area_upper_bound");
    } else if (area && area->is_number() && area->get<double>() > bound->get<double>()) {
      problems.push_back(context + ": markov_region_area " + area->dump() +
                         " above limits.markov_region_area_upper_bound " + bound->dump());
    }
    return;
  }
  const json* exact = Find(document, {"critical_p_exact"});
  if (!exact || !exact->is_number()) return;
  for (const char* limit : {"critical_p_upper_bound", "critical_p_single_input"}) {
    const json* bound = Find(document, {"limits", limit});
    if (bound && bound->is_number() && exact->get<double>() > bound->get<double>()) {
      problems.push_back(context + ": critical_p_exact " + exact->dump() + " above limits." + limit +
                         " " + bound->dump());
    }
  }
  const json* riccati = Find(document, {"limits", "critical_p_riccati", "upper"});
  if (riccati && riccati->is_number() && exact->get<double>() > riccati->get<double>()) {
    problems.push_back(context + ": critical_p_exact " + exact->dump() +
                       " above limits.critical_p_riccati.upper " + riccati->dump());
  }
}

/// Text reports: no NaN (cli_runner checks), no infinity or sentinel printed as a value.
void CheckText(const std::string& text, const std::string& context, std::vector<std::string>& problems) {
  static const std::regex kInfinity("(^|[\\s=:(,])[-+]?inf($|[\\s,;)])", std::regex::icase);
  static const std::regex kHuge("[0-9]e\\+?(1[5-9][0-9]|[2-9][0-9][0-9])\\b", std::regex::icase);
  std::istringstream lines(text);
  for (std::string line; std::getline(lines, line);) {
    if (std::regex_search(line, kInfinity)) problems.push_back(context + ": prints an infinity: " + line);
    if (std::regex_search(line, kHuge)) problems.push_back(context + ": prints a number >= 1e150: " + line);
    if (line.find("residual -1") != std::string::npos || line.find("= -1.0") != std::string::npos) {
      problems.push_back(context + ": prints a sentinel: " + line);
    }
  }
}

std::string Join(const std::vector<std::string>& problems) {
  std::string joined;
  for (const auto& p : problems) joined += "  " + p + "\n";
  return joined;
}

class WalkExamples : public CliFixture, public ::testing::WithParamInterface<std::string> {
 protected:
  std::string Spec() const { return Example(GetParam()); }

  /// Runs a JSON command, expects exit 0, walks its output.
  json CheckedJson(const std::vector<std::string>& args, std::vector<std::string>& problems) {
    const RunResult r = Run(args);
    EXPECT_EQ(r.exit_code, 0) << r.command << "\nstderr: " << r.err;
    json document = json::parse(r.out, nullptr, /*allow_exceptions=*/false);
    if (document.is_discarded()) {
      ADD_FAILURE() << r.command << ": stdout is not JSON:\n" << r.out;
      return json();
    }
    CheckNumbers(document, r.command, "", problems);
    return document;
  }

  void CheckedText(const std::vector<std::string>& args, std::vector<std::string>& problems) {
    const RunResult r = Run(args);
    EXPECT_EQ(r.exit_code, 0) << r.command << "\nstderr: " << r.err;
    CheckText(r.out, r.command, problems);
    CheckText(r.err, r.command + " (stderr)", problems);
  }
};

TEST_P(WalkExamples, AnalyzeAndLyapunovPrintOnlyUsableNumbers) {
  std::vector<std::string> problems;
  const json analysis = CheckedJson({"analyze", Spec(), "--json"}, problems);
  CheckCriticalP(analysis, "analyze " + GetParam(), problems);
  CheckedText({"analyze", Spec()}, problems);
  // lyapunov solves the Bernoulli equation only (docs/cli.md): Markov specs are refused there.
  const json* markov = Find(analysis, {"markov"});
  if (!(markov && markov->is_object())) {
    CheckedJson({"lyapunov", Spec(), "--json"}, problems);
    CheckedText({"lyapunov", Spec()}, problems);
  }
  EXPECT_TRUE(problems.empty()) << GetParam() << ":\n" << Join(problems);
}

TEST_P(WalkExamples, EveryDesignObjectiveWritesASpecThatAnalysesCleanly) {
  std::vector<std::string> problems;
  const std::vector<std::vector<std::string>> objectives = {
      {"--objective", "lqr"},
      {"--objective", "min-norm"},
      {"--objective", "norm-constrained-lqr"},
      {"--objective", "max-loss-tolerance", "--max-evaluations", "300"},
      // A tolerance every example's LQR gain already reaches or nearly reaches.
      {"--objective", "min-cost-at-loss", "--p-required", "0.05", "--max-evaluations", "300"}};
  for (const auto& objective : objectives) {
    const std::string written = (work_ / ("designed-" + objective[1] + ".json")).string();
    std::vector<std::string> args{"design", Spec(), "--json", "--quiet", "--write-spec", written};
    args.insert(args.end(), objective.begin(), objective.end());
    const json design = CheckedJson(args, problems);
    CheckDesignLimits(design, "design " + GetParam() + " " + objective[1], problems);
    if (design.value("found", false)) {
      ASSERT_TRUE(fs::exists(written)) << "design " << objective[1] << " found a gain but wrote no spec";
      const json analysis = CheckedJson({"analyze", written, "--json"}, problems);
      CheckCriticalP(analysis, "analyze of the spec written by design " + objective[1], problems);
      CheckedText({"analyze", written}, problems);
    }
  }
  EXPECT_TRUE(problems.empty()) << GetParam() << ":\n" << Join(problems);
}

TEST_P(WalkExamples, SimulateAndRegionPrintOnlyUsableNumbers) {
  std::vector<std::string> problems;
  for (const std::string estimator : {"plain", "conditional", "importance"}) {
    CheckedJson({"simulate", Spec(), "--estimator", estimator, "--trajectories", "400", "--steps", "60",
                 "--quiet", "--out", (work_ / ("sim-" + estimator)).string(), "--json"},
                problems);
  }
  CheckedText({"simulate", Spec(), "--trajectories", "400", "--steps", "60", "--quiet", "--out",
               (work_ / "sim-text").string()},
              problems);
  CheckedJson({"region", Spec(), "--grid", "6", "--out", (work_ / "region").string(), "--json"}, problems);
  EXPECT_TRUE(problems.empty()) << GetParam() << ":\n" << Join(problems);
}

INSTANTIATE_TEST_SUITE_P(Examples, WalkExamples, ::testing::ValuesIn(ExampleNames()),
                         [](const ::testing::TestParamInfo<std::string>& info) {
                           std::string name = fs::path(info.param).stem().string();
                           std::replace_if(name.begin(), name.end(),
                                           [](char c) { return !std::isalnum(static_cast<unsigned char>(c)); }, '_');
                           return name;
                         });

}  // namespace
}  // namespace covop::cli_test
