#pragma once
// `covop design`: the options, and the design as a document (the Python binding's entry).
#include <functional>
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "cli_common.hpp"
#include "covop/core/spec.hpp"

namespace covop::app {

struct DesignCommandOptions {
  std::string spec;
  std::string objective = "lqr";
  double delta = 0.01;
  std::optional<double> p_required;
  LossOverrides overrides;
  int max_evaluations = 4000;
  std::optional<std::string> write_spec;
  std::optional<double> margin;
  double cost_factor = 10;
  bool quiet = false;
  std::optional<std::string> along;  ///< network specs: the loss parameter path of t*
  /// A caller's progress report (fraction done, between the optimiser's starts and stages);
  /// it may throw (covop::Cancelled, say) to stop the design: nothing is written then.
  std::function<void(double)> progress;
};

/// The design `covop design --json` prints, for a spec already read (no --write-spec, no
/// progress bar). InputError as on the command line.
nlohmann::json design_document(const DesignCommandOptions& options, SpecFile file);

}  // namespace covop::app
