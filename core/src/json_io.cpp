#include "covop/core/json_io.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <stdexcept>

#include "covop/core/errors.hpp"
#include "covop/core/linalg.hpp"

namespace covop {

using nlohmann::json;

namespace internal {

std::string format_number(double value) {
  char buffer[32];  // the shortest round-trip form of a double takes at most 24 chars
  const auto [end, error] = std::to_chars(buffer, buffer + sizeof buffer, value);
  COVOP_DEMAND(error == std::errc());
  return {buffer, end};
}

std::string describe_json(const json& value) {
  constexpr std::size_t kMaxShown = 40;  // keep messages on one line
  switch (value.type()) {
    case json::value_t::null: return "null";
    case json::value_t::boolean: return value.get<bool>() ? "boolean true" : "boolean false";
    case json::value_t::number_integer:
    case json::value_t::number_unsigned: return "number " + value.dump();
    case json::value_t::number_float: return "number " + format_number(value.get<double>());
    case json::value_t::string: {
      const auto& text = value.get_ref<const std::string&>();
      if (text.size() <= kMaxShown) return "string " + json(text).dump();
      return "string " + json(text.substr(0, kMaxShown)).dump() + "...";
    }
    case json::value_t::array:
      return value.empty() ? "an empty array" : "array of " + std::to_string(value.size());
    case json::value_t::object: return value.empty() ? "an empty object" : "object";
    case json::value_t::binary:
    case json::value_t::discarded: break;
  }
  return value.type_name();
}

}  // namespace internal

double number_from_json(const json& value, const std::string& field) {
  if (!value.is_number()) {
    throw InputError(field, "expected a number, got " + internal::describe_json(value));
  }
  const double number = value.get<double>();
  if (!std::isfinite(number)) {
    throw InputError(field, "must be finite, got " + internal::format_number(number));
  }
  return number;
}

Matrix matrix_from_json(const json& value, const std::string& field) {
  if (value.is_number()) return Matrix::Constant(1, 1, number_from_json(value, field));
  if (!value.is_array()) {
    throw InputError(
        field, "expected a number or an array of rows, got " + internal::describe_json(value));
  }
  if (value.empty()) throw InputError(field, "expected a non-empty array of rows, got []");
  // [1, 2] could mean a row or a column: refuse to guess.
  const bool flat = std::all_of(value.begin(), value.end(),
                                [](const json& element) { return element.is_number(); });
  if (flat) {
    throw InputError(field, "expected an array of rows (e.g. [[1, 2]]), got a flat array of " +
                                std::to_string(value.size()) + " numbers");
  }

  const std::size_t rows = value.size();
  std::size_t cols = 0;
  for (std::size_t i = 0; i < rows; ++i) {
    const json& row = value[i];
    const std::string row_field = field + "[" + std::to_string(i) + "]";
    if (!row.is_array()) {
      throw InputError(row_field,
                       "expected a row (an array of numbers), got " + internal::describe_json(row));
    }
    if (row.empty()) throw InputError(row_field, "expected a non-empty row, got []");
    if (i == 0) {
      cols = row.size();
    } else if (row.size() != cols) {
      throw InputError(row_field, "expected " + std::to_string(cols) + " entries like row 0, got " +
                                      std::to_string(row.size()));
    }
  }

  Matrix M(static_cast<Eigen::Index>(rows), static_cast<Eigen::Index>(cols));
  for (std::size_t i = 0; i < rows; ++i) {
    for (std::size_t j = 0; j < cols; ++j) {
      const json& entry = value[i][j];
      const std::string entry_field =
          field + "[" + std::to_string(i) + "][" + std::to_string(j) + "]";
      if (entry.is_array()) {
        throw InputError(entry_field, "expected a number, got " + internal::describe_json(entry) +
                                          " (nested too deeply: a matrix is an array of rows)");
      }
      M(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)) =
          number_from_json(entry, entry_field);
    }
  }
  return M;
}

json matrix_to_json(const Matrix& M) {
  if (!all_finite(M)) throw std::logic_error("non-finite value in output matrix");
  json rows = json::array();
  for (Eigen::Index i = 0; i < M.rows(); ++i) {
    json row = json::array();
    for (Eigen::Index j = 0; j < M.cols(); ++j) row.push_back(M(i, j));
    rows.push_back(std::move(row));
  }
  return rows;
}

json finite_number(double value, const std::string& what) {
  if (!std::isfinite(value)) {
    throw std::logic_error("non-finite value in output: " + what + " = " +
                           internal::format_number(value));
  }
  return value;
}

json number_or_null(const std::optional<double>& value, const std::string& what) {
  if (!value) return nullptr;
  return finite_number(*value, what);
}

}  // namespace covop
