#pragma once
// Pieces every covop command shares: loading a spec with command-line overrides,
// provenance headers, number/matrix formatting, and all-or-nothing output files.
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "covop/core/spec.hpp"

namespace covop::app {

/// --p / --q given on the command line.
struct LossOverrides {
  std::optional<double> p;
  std::optional<double> q;
};

/// Loads SPEC and applies the overrides: --p replaces the Bernoulli p (or, for a
/// bernoulli-less spec, creates a Bernoulli loss) or the Markov chain's p; --q applies
/// to Markov specs only. Ranges are checked with InputError naming the flag.
SpecFile load_spec_with_overrides(const std::string& path, const LossOverrides& overrides);

/// {"covop_version", "command", "name", "spec_hash", "spec_path"}: every JSON output starts so.
nlohmann::json provenance(const SpecFile& spec, const std::string& command);

/// Shortest round-trip-ish rendering with `digits` significant digits ("0.0782851817335").
std::string format_number(double value, int digits = 12);
/// [[a, b], [c, d]] on one line.
std::string format_matrix(const Matrix& M, int digits = 12);

/// Checks that `path` can be an output folder (its parent exists; it is not a file);
/// InputError naming `flag` otherwise. Creates nothing: call before any work is done.
void check_output_folder(const std::string& path, const std::string& flag);

/// Writes `text` to `path` all-or-nothing (a temporary file in the same folder, then
/// rename), or to stdout when no path is given. Throws std::runtime_error on I/O failure.
void write_output(const std::optional<std::string>& path, const std::string& text);

}  // namespace covop::app
