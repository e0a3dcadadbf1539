// covop: mean-square stability, gain design and verification for state-feedback loops
// with intermittent observations and finite-capacity channels.
//
// Exit codes: 0 success (and --help, --version); 2 bad input (the message names the
// field and the rule; no output file is written); 1 internal failure.
#include <cstring>
#include <iostream>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "covop/core/errors.hpp"
#include "covop/core/version.hpp"

namespace {

void report_error(bool json, const std::string& field, const std::string& message,
                  const std::string& prefix) {
  std::cerr << "covop: " << prefix << (field.empty() ? "" : field + ": ") << message << "\n";
  if (json)
    std::cerr << nlohmann::json{{"error", {{"field", field}, {"message", message}}}}.dump() << "\n";
}

}  // namespace

int main(int argc, char** argv) {
  // --json anywhere on the line also asks for JSON errors, even when parsing fails.
  bool json_errors = false;
  for (int i = 1; i < argc; ++i) json_errors |= std::strcmp(argv[i], "--json") == 0;

  covop::app::GlobalOptions global;
  CLI::App app{"covop: how much packet loss, sensor dropout and channel-rate limitation a "
               "state-feedback loop can take (exact answers, with the paper's beside them)",
               "covop"};
  app.set_version_flag("--version", std::string("covop ") + covop::kVersion);
  app.require_subcommand(1);
  covop::app::register_analyze(app, global);
  covop::app::register_lyapunov(app, global);
  covop::app::register_region(app, global);
  covop::app::register_curves(app, global);
  covop::app::register_simulate(app, global);
  covop::app::register_design(app, global);
  covop::app::register_identify(app, global);
  covop::app::register_verify(app, global);
  covop::app::register_bench(app, global);

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    // CLI11's own codes (105-109 and others) all mean bad input here.
    report_error(json_errors, "command line", e.what(), "");
    if (e.get_exit_code() != 0) std::cerr << "Run 'covop --help' for usage.\n";
    return 2;
  } catch (const covop::InputError& e) {
    report_error(json_errors, e.field(), e.rule(), "");
    return 2;
  } catch (const std::exception& e) {
    report_error(json_errors, "", e.what(), "internal error: ");
    return 1;
  }
  return 0;
}
