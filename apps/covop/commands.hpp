#pragma once
// The covop subcommands. Each registers its flags on the CLI11 app and runs when
// selected; bad input throws covop::InputError (exit 2), internal failures any other
// exception (exit 1).
#include <CLI/CLI.hpp>

namespace covop::app {

/// Options shared by every command.
struct GlobalOptions {
  bool json = false;
};

void register_analyze(CLI::App& app, GlobalOptions& global);
void register_lyapunov(CLI::App& app, GlobalOptions& global);
void register_bench(CLI::App& app, GlobalOptions& global);
void register_region(CLI::App& app, GlobalOptions& global);
void register_curves(CLI::App& app, GlobalOptions& global);
void register_simulate(CLI::App& app, GlobalOptions& global);
void register_design(CLI::App& app, GlobalOptions& global);
void register_identify(CLI::App& app, GlobalOptions& global);
void register_verify(CLI::App& app, GlobalOptions& global);

}  // namespace covop::app
