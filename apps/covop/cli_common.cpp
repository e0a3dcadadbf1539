#include "cli_common.hpp"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>
#include <stdexcept>
#include <string_view>
#include <utility>
#include <unistd.h>

#include "covop/core/errors.hpp"
#include "covop/core/text.hpp"
#include "covop/core/version.hpp"

namespace covop::app {
namespace {

void check_probability(const std::optional<double>& value, const std::string& flag) {
  if (value && !(std::isfinite(*value) && *value >= 0.0 && *value <= 1.0))
    throw InputError(flag, "must be a probability in [0, 1], got " + format_number(*value));
}

}  // namespace

std::string cli_wording(std::string text) {
  // Each library option that a flag sets, longest names first where one is a prefix of
  // another (none today). The flags are documented in docs/cli.md.
  static constexpr std::pair<std::string_view, std::string_view> kFlags[] = {
      {"DesignOptions.delta", "--delta"},
      {"DesignOptions.p_required", "--p-required"},
      {"DesignOptions.max_evaluations", "--max-evaluations"},
      {"DesignOptions.margin", "--margin"},
      {"DesignOptions.cost_factor", "--cost-factor"},
      {"NetworkDesignProblem.along", "--along"},
      {"read_log_csv.columns", "--columns"},
      {"IdentificationOptions.loss_model", "--model"},
      {"IdentificationOptions.allow_partial_state", "--allow-partial-state"},
      {"IdentificationOptions.robust_scale", "--robust-scale"},
      {"OutputIdentificationOptions.order", "--order"},
      {"OutputIdentificationOptions.past", "--past"},
      {"OutputIdentificationOptions.markov_horizon", "--markov-horizon"},
  };
  for (const auto& [option, flag] : kFlags)
    for (std::size_t at = text.find(option); at != std::string::npos; at = text.find(option, at + flag.size()))
      text.replace(at, option.size(), flag);
  return text;
}

SpecFile load_spec_with_overrides(const std::string& path, const LossOverrides& overrides, const char* command) {
  check_probability(overrides.p, "--p");
  check_probability(overrides.q, "--q");
  SpecFile file = load_spec_file(path);
  if (command) refuse_network(file, command);
  Spec& spec = file.spec;
  if (spec.network && (overrides.p || overrides.q))
    throw InputError(overrides.p ? "--p" : "--q", "applies to the loss shorthand; the spec gives network");
  const bool markov = spec.loss && spec.loss->model == LossModel::kMarkov;
  if (markov) {
    LossSpec& chain = *spec.loss;
    if (overrides.p) chain.p = *overrides.p;
    if (overrides.q) chain.q = *overrides.q;
    if (chain.p + chain.q == 0.0 && !chain.pi0)
      throw InputError(overrides.p ? "--p" : "--q",
                       "with p = q = 0 the chain has no stationary distribution: give loss.pi0");
  } else {
    if (overrides.q)
      throw InputError("--q", std::string("applies to Markov losses only; the spec's loss is ") +
                                  (spec.loss ? "bernoulli" : "absent"));
    if (overrides.p) spec.loss = LossSpec::bernoulli(*overrides.p);
  }
  return file;
}

nlohmann::json provenance(const SpecFile& spec, const std::string& command) {
  return {{"covop_version", kVersion},
          {"command", command},
          {"name", valid_utf8(spec.spec.name)},
          {"spec_hash", spec.hash},
          {"spec_path", valid_utf8(spec.path)}};  // a path is any bytes; JSON needs UTF-8
}

std::string format_number(double value, int digits) {
  if (std::isnan(value)) return "nan";  // not "-nan": the sign of a NaN means nothing to a reader
  return significant(value, digits);
}

std::string format_matrix(const Matrix& M, int digits) {
  std::ostringstream out;
  out << "[";
  for (Eigen::Index i = 0; i < M.rows(); ++i) {
    out << (i ? ", [" : "[");
    for (Eigen::Index j = 0; j < M.cols(); ++j) out << (j ? ", " : "") << format_number(M(i, j), digits);
    out << "]";
  }
  out << "]";
  return out.str();
}

}  // namespace covop::app
