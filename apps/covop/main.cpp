// covop: mean-square stability, gain design and verification for state-feedback loops
// with intermittent observations and finite-capacity channels.
//
// Exit codes: 0 success (and --help, --version); 2 bad input (the message names the
// field and the rule; no output file is written); 1 internal failure.
#include <algorithm>
#include <cerrno>
#include <functional>
#include <cstdio>
#include <cstring>
#include <iostream>
#include <string_view>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "cli_common.hpp"
#include "covop/core/errors.hpp"
#include "covop/core/text.hpp"
#include "covop/core/version.hpp"

namespace {

void report_error(bool json, const std::string& raw_field, const std::string& raw_message,
                  const std::string& prefix) {
  // Messages may quote user bytes (file names, command-line words): keep them valid UTF-8
  // so the JSON error object can always be written.
  // The libraries name options by struct and member; here they are flags (cli_wording).
  const std::string field = covop::valid_utf8(covop::app::cli_wording(raw_field));
  const std::string message = covop::valid_utf8(covop::app::cli_wording(raw_message));
  std::cerr << "covop: " << prefix << (field.empty() ? "" : field + ": ") << message << "\n";
  if (json)
    std::cerr << nlohmann::json{{"error", {{"field", field}, {"message", message}}}}.dump(
                     -1, ' ', false, nlohmann::json::error_handler_t::replace)
              << "\n";
}

/// `covop analyse x`: CLI11 would say "A subcommand is required"; name the near miss.
std::vector<std::string> subcommand_names(const CLI::App& app) {
  std::vector<std::string> names;
  for (const CLI::App* sub : app.get_subcommands(std::function<bool(const CLI::App*)>{}))
    names.push_back(sub->get_name());
  return names;
}

std::string unknown_subcommand(const CLI::App& app, const std::string& word) {
  const std::vector<std::string> names = subcommand_names(app);
  std::vector<std::string_view> views(names.begin(), names.end());
  const std::string guess = covop::closest_match(word, views.data(), views.size());
  std::string list;
  for (const auto& name : names) list += (list.empty() ? "" : ", ") + name;
  return "unknown subcommand '" + word + "'" +
         (guess.empty() ? " (commands: " + list + ")" : " (did you mean '" + guess + "'?)");
}

/// A full disk or a closed pipe behind stdout must not look like success.
int check_stdout(bool json_errors) {
  std::cout.flush();
  const bool failed = !std::cout || std::fflush(stdout) != 0 || std::ferror(stdout);
  if (!failed) return 0;
  const int error = errno ? errno : EIO;
  report_error(json_errors, "standard output", std::string("cannot write: ") + std::strerror(error), "");
  return 2;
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

  covop::app::install_interrupt_cleanup();
  const auto known = subcommand_names(app);
  if (argc > 1 && argv[1][0] != '-' &&
      std::find(known.begin(), known.end(), argv[1]) == known.end()) {
    report_error(json_errors, "command line", unknown_subcommand(app, argv[1]), "");
    std::cerr << "Run 'covop --help' for usage.\n";
    return 2;
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ValidationError& e) {
    // A flag's word refused by its transform (cli_enum.hpp): CLI11 says "--flag: rule", and
    // the flag is the error's field, as for the flags checked after parsing.
    const std::string what = e.what();
    const std::size_t colon = what.find(": ");
    if (what.rfind("--", 0) == 0 && colon != std::string::npos) {
      report_error(json_errors, what.substr(0, colon), what.substr(colon + 2), "");
    } else {
      report_error(json_errors, "command line", what, "");
      std::cerr << "Run 'covop --help' for usage.\n";
    }
    return 2;
  } catch (const CLI::ParseError& e) {
    // CLI11's own codes (105-109 and others) all mean bad input here.
    report_error(json_errors, "command line", e.what(), "");
    if (e.get_exit_code() != 0) std::cerr << "Run 'covop --help' for usage.\n";
    return 2;
  } catch (const covop::InputError& e) {
    report_error(json_errors, e.field(), e.rule(), "");
    return 2;
  } catch (const std::bad_alloc&) {
    report_error(json_errors, "", "out of memory (the problem is too large for this machine)", "");
    return 1;
  } catch (const std::exception& e) {
    report_error(json_errors, "", e.what(), "internal error: ");
    return 1;
  }
  return check_stdout(json_errors);
}
