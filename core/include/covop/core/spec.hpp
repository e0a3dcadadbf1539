#pragma once
/** \file
 * \brief Spec files, the JSON input of every covop command: parsing, validation, magnitude
 * limits and provenance hashes.
 *
 * Spec files: the JSON input of every covop command (format in docs/spec.md).
 * Parsing validates everything that needs no analysis: shapes, finiteness, ranges,
 * PSD-ness of \f$W\f$ and \f$P_0\f$, unknown keys. Checks that only matter for LQR (\f$R\f$ PD,
 * \f$Q\f$ PSD, stabilizability, detectability) are done when design/ resolves the gain.
 * Every failure throws covop::InputError naming the field, e.g.
 * `"plant.B: expected 2 rows to match A (2x2), got 3"`.
 */
#include <cstddef>
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "covop/core/model.hpp"
#include "covop/core/network.hpp"

namespace covop {

struct Spec {
  std::string name;
  std::string description;
  Plant plant;
  GainSpec gain;
  std::optional<LossSpec> loss;  ///< bernoulli or markov; absent: per-p results are null
  /// The `network` section (both links, policies, finite-state channels); exclusive with
  /// `loss`, the sensor link's shorthand with on_loss zero.
  std::optional<NetworkSpec> network;
  /// The `estimator` section (output feedback over the sensor link); needs plant.C.
  std::optional<EstimatorSpec> estimator;
  /// The LQ weights of the given gain's cost (spec `cost`; each defaults to I).
  std::optional<CostWeights> cost;
  Channel channel;                ///< absent: infinite capacity
  SimulationOptions simulation;
};

/// Longest spec `name`, in bytes (names title reports and figures).
inline constexpr std::size_t kMaxNameBytes = 256;

/// Largest Frobenius norm of \f$A\f$, \f$A - BL\f$ (and of \f$B L\f$) that covop analyses: the
/// exact operators hold products of two such entries (\f$10^{76}\f$), fourth-moment factors
/// square those (\f$10^{152}\f$) and the closed-form 2 x 2 tilts square them once more
/// (\f$10^{304}\f$), which stays inside the double range (\f$1.8 \cdot 10^{308}\f$).
inline constexpr double kMaxMatrixNorm = 1e38;
/// Largest Frobenius norm of \f$W\f$ and \f$P_0\f$ (the covariances are multiplied by
/// \f$\|A\|^2\f$ and summed over the horizon).
inline constexpr double kMaxCovarianceNorm = 1e100;

/// Refuses magnitudes whose products overflow: InputError naming the field (plant.A,
/// gain.L, plant.W, plant.P0) and the limit. Called by parse_spec (given gains) and by
/// design::resolve_gain (LQR gains).
void check_magnitudes(const Plant& plant, const Matrix& L);

/// Validates and converts a parsed JSON document. Throws InputError.
Spec parse_spec(const nlohmann::json& document);

/// Parses spec text (strictly: duplicate keys, over-long strings and documents refused,
/// see json_io.hpp) and validates it. Throws InputError.
Spec parse_spec_text(const std::string& bytes);

/// A spec read from disk, with its text and a content hash for provenance.
struct SpecFile {
  Spec spec;
  std::string path;
  std::string hash;  ///< "fnv1a64:<16 hex digits>" of the file's bytes
};

/// Reads and parses a spec file. Unreadable files, malformed or truncated JSON and
/// invalid content throw InputError (field "spec" for file/JSON problems).
SpecFile load_spec_file(const std::string& path);

/// A loss model in the spec's own form ({"model": "markov", "p": .., "q": ..}; pi0 only
/// when given), so that it can be written back into a spec and read again.
nlohmann::json loss_to_json(const LossSpec& loss);

/// "fnv1a64:<16 hex digits>" of the bytes.
std::string content_hash(const std::string& bytes);

}  // namespace covop
