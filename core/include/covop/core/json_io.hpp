#pragma once
// JSON <-> Eigen. Matrices are arrays of rows; on input a 1x1 matrix may be a number.
// Output never contains NaN or Inf: nlohmann-json would silently write them as null,
// so the writers throw std::logic_error (an internal failure, exit 1) instead.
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
/// Shortest round-trip decimal form of a double ("0.1", "1e-06", "inf", "-nan").
std::string format_number(double value);
}  // namespace internal

}  // namespace covop
