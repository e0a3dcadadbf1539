#pragma once
// Spec files: the JSON input of every covop command (format in README.md, "Spec files").
// Parsing validates everything that needs no analysis: shapes, finiteness, ranges,
// PSD-ness of W and P0, unknown keys. Checks that only matter for LQR (R PD, Q PSD,
// stabilizability, detectability) are done when design/ resolves the gain.
// Every failure throws covop::InputError naming the field, e.g.
//   "plant.B: expected 2 rows to match A (2x2), got 3".
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "covop/core/model.hpp"

namespace covop {

struct Spec {
  std::string name;
  std::string description;
  Plant plant;
  GainSpec gain;
  std::optional<LossModel> loss;  ///< absent: per-p results are null
  Channel channel;                ///< absent: infinite capacity
  SimulationOptions simulation;
};

/// Validates and converts a parsed JSON document. Throws InputError.
Spec parse_spec(const nlohmann::json& document);

/// A spec read from disk, with its text and a content hash for provenance.
struct SpecFile {
  Spec spec;
  std::string path;
  std::string hash;  ///< "fnv1a64:<16 hex digits>" of the file's bytes
};

/// Reads and parses a spec file. Unreadable files, malformed or truncated JSON and
/// invalid content throw InputError (field "spec" for file/JSON problems).
SpecFile load_spec_file(const std::string& path);

/// "fnv1a64:<16 hex digits>" of the bytes.
std::string content_hash(const std::string& bytes);

}  // namespace covop
