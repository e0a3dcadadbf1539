#pragma once
// Pieces every covop command shares: loading a spec with command-line overrides,
// provenance headers, number/matrix formatting, and all-or-nothing output files.
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "covop/core/errors.hpp"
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
/// Loads a spec and applies --p / --q. `command` (when given) names a command that does
/// not take the `network` section yet: such a spec is refused (InputError "network").
SpecFile load_spec_with_overrides(const std::string& path, const LossOverrides& overrides,
                                  const char* command = nullptr);
/// InputError when the spec has a `network` section, which `command` does not take yet
/// (inline: the parser fuzzers link batch.cpp without this file's other code).
inline void refuse_network(const SpecFile& file, const std::string& command) {
  if (file.spec.network)
    throw InputError("network", "is taken by `covop analyze`, `verify`, `region`, `lyapunov`, `simulate` and `design` only in this version; `covop " + command +
                                    "` would treat the loop as the paper's (sensor link, zero input): use loss instead");
}

/// {"covop_version", "command", "name", "spec_hash", "spec_path"}: every JSON output starts so.
nlohmann::json provenance(const SpecFile& spec, const std::string& command);

/// Shortest round-trip-ish rendering with `digits` significant digits ("0.0782851817335").
std::string format_number(double value, int digits = 12);
/// [[a, b], [c, d]] on one line.
std::string format_matrix(const Matrix& M, int digits = 12);

/// Checks that `path` can be an output folder (its parent exists; it is not a file; a file
/// can be created in it, or in its parent when it does not exist yet); InputError naming
/// `flag`, the path and the OS reason otherwise. Creates nothing that stays: call before
/// any work is done. Also removes temporaries left there by killed covop runs.
void check_output_folder(const std::string& path, const std::string& flag);

/// The same for an output file (--output, --write-spec, --log): its folder exists and is
/// writable, the path is not a folder.
void check_output_file(const std::string& path, const std::string& flag);

/// The libraries name the option a message is about by its struct and member
/// ("DesignOptions.margin", "OutputIdentificationOptions.past"; see covop::option_error);
/// on the command line each such option is a flag. Returns `text` with every option the CLI
/// sets from a flag written as that flag ("--margin", "--past"). Applied to every error
/// (main) and to everything write_output writes, so library notes read as CLI advice.
std::string cli_wording(std::string text);

/// Writes `text` (cli_wording) to `path` all-or-nothing (a temporary file in the same folder, then
/// rename), or to stdout when no path is given. Throws InputError naming the path and the
/// OS reason when the file (or stdout) cannot be written. Inside an active OutputFolder
/// the file goes to its staging folder.
void write_output(const std::optional<std::string>& path, const std::string& text);

/// An --out folder written all-or-nothing. Files are written into a staging folder (a
/// hidden sibling `.<name>.covop-tmp<PID>` when the folder is new, a hidden
/// `.covop-staging-<PID>` inside it when it exists); commit() renames the staging folder
/// into place (new folder: one atomic rename) or moves each file in (existing folder:
/// one rename per file, with SIGINT/SIGTERM held off). Without commit() — an exception, a
/// SIGINT/SIGTERM/SIGHUP — the staging folder is removed and the folder stays as it was.
/// While one is alive, write_output and staged_path redirect paths inside the folder.
class OutputFolder {
 public:
  explicit OutputFolder(const std::string& path);
  OutputFolder(const OutputFolder&) = delete;
  OutputFolder& operator=(const OutputFolder&) = delete;
  ~OutputFolder();
  void commit();

 private:
  std::string path_;
  bool committed_ = false;
};

/// Where a file or folder named by its final path is written now: inside the staging
/// folder of an active OutputFolder, else `path` itself.
std::string staged_path(const std::string& path);

/// Holds SIGINT, SIGTERM and SIGHUP for a thread that removes covop's temporaries and
/// staging folders, then ends the process by the same signal. Call once, first in main.
void install_interrupt_cleanup();

}  // namespace covop::app
