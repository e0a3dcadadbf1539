#pragma once
/** \file
 * \brief JSON \f$\leftrightarrow\f$ Eigen conversions and the strict document reader.
 *
 * JSON <-> Eigen. Matrices are arrays of rows; on input a 1x1 matrix may be a number.
 * Output never contains NaN or Inf: nlohmann-json would silently write them as null,
 * so the writers throw `std::logic_error` (an internal failure, exit 1) instead.
 */
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "covop/core/types.hpp"

namespace covop {

/// Reads a matrix; throws InputError(field, ...) on a ragged, empty or non-numeric
/// array, or on a non-finite entry. A plain number is read as 1x1.
Matrix matrix_from_json(const nlohmann::json& value, const std::string& field);
/// Reads one finite number; throws InputError(field, ...) on another JSON type or a
/// non-finite value (possible in a document built in code, e.g. json(INFINITY)).
double number_from_json(const nlohmann::json& value, const std::string& field);

/// Reads a whole number in [minimum, maximum]; integral doubles (1e4) are accepted when
/// they convert exactly, so specs and batches follow one rule. Throws InputError(field, ...).
std::uint64_t integer_from_json(const nlohmann::json& value, const std::string& field,
                                std::uint64_t minimum, std::uint64_t maximum);

/// Limits on any JSON document covop reads (specs, batches): larger inputs are refused
/// with an InputError before they are parsed, so a hostile file cannot exhaust memory.
inline constexpr std::size_t kMaxDocumentBytes = std::size_t{8} << 20;  ///< 8 MiB
inline constexpr std::size_t kMaxStringBytes = 4096;  ///< any string value or key
inline constexpr std::size_t kMaxNesting = 64;        ///< objects/arrays inside each other

/// Parses `text` strictly: malformed JSON (with line and column), a key given twice in one
/// object (naming its dotted path), strings over kMaxStringBytes and nesting deeper than
/// kMaxNesting throw InputError with field `what` ("spec", "batch").
nlohmann::json parse_json_document(const std::string& text, const std::string& what);

/// Reads a whole file of at most kMaxDocumentBytes; throws InputError(what, ...) naming
/// the path and the OS reason, or the limit.
std::string read_document_file(const std::string& path, const std::string& what);

/// Writes a matrix as an array of rows (also 1x1: [[x]]); throws on non-finite entries.
nlohmann::json matrix_to_json(const Matrix& M);
/// A finite number; throws std::logic_error naming `what` otherwise.
nlohmann::json finite_number(double value, const std::string& what);
/// null when absent, else finite_number.
nlohmann::json number_or_null(const std::optional<double>& value, const std::string& what);

namespace internal {
/// A short description of a JSON value for error messages: `string "abc"`, `number 2.5`,
/// `array of 3`, `object`, `null`. Numbers print in shortest round-trip form ("inf" too).
std::string describe_json(const nlohmann::json& value);
/// Shortest round-trip decimal form of a double ("0.1", "1e-06", "inf", "-nan"); for a
/// fixed number of significant digits, covop::significant (core/text.hpp).
std::string shortest_number(double value);
}  // namespace internal

}  // namespace covop
