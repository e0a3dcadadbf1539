// `covop analyze SPEC [--p P] [--q Q] [--along PATH] [--json] [--output FILE]`
#include <memory>

#include "analyze.hpp"
#include "commands.hpp"

namespace covop::app {
namespace {

struct AnalyzeOptions {
  std::string spec;
  LossOverrides overrides;
  std::optional<std::string> along;
  std::optional<std::string> output;
};

}  // namespace

void register_analyze(CLI::App& app, GlobalOptions& global) {
  auto options = std::make_shared<AnalyzeOptions>();
  CLI::App* cmd = app.add_subcommand(
      "analyze", "Exact mean-square stability, critical loss probabilities and capacity floors, "
                 "with the paper's results beside them");
  cmd->add_option("spec", options->spec, "spec file (JSON)")->required();
  cmd->add_option("--p", options->overrides.p, "loss probability p (overrides the spec)");
  cmd->add_option("--q", options->overrides.q, "Markov recovery probability q (overrides the spec)");
  cmd->add_option("--along", options->along,
                  "network specs: the one loss parameter path to compute the critical value along "
                  "(e.g. network.actuator.loss.p; default: every one)");
  cmd->add_option("--output", options->output, "write the report to FILE (all or nothing) instead of stdout");
  cmd->add_flag("--json", global.json, "JSON output");
  cmd->callback([options, &global] {
    if (options->output) check_output_file(*options->output, "--output");  // before any work
    const Analysis analysis = run_analysis(options->spec, options->overrides, options->along);
    const std::string text =
        global.json ? analysis_to_json(analysis).dump(2) + "\n" : analysis_report(analysis);
    write_output(options->output, text);
  });
}

}  // namespace covop::app
