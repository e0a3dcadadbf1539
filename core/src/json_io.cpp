#include "covop/core/json_io.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <memory>
#include <set>
#include <stdexcept>
#include <vector>

#include "covop/core/errors.hpp"
#include "covop/core/linalg.hpp"
#include "covop/core/text.hpp"

namespace covop {

using nlohmann::json;

namespace internal {

std::string shortest_number(double value) {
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
    case json::value_t::number_float: return "number " + shortest_number(value.get<double>());
    case json::value_t::string: {
      const auto& text = value.get_ref<const std::string&>();
      // Invalid UTF-8 is replaced rather than thrown on; a long string is cut at a
      // character boundary (printable_text), its "..." outside the quotes.
      const auto quoted = [](const std::string& t) {
        return json(t).dump(-1, ' ', false, json::error_handler_t::replace);
      };
      if (text.size() <= kMaxShown) return "string " + quoted(text);
      std::string cut = printable_text(text, kMaxShown);
      if (cut.ends_with("...")) cut.resize(cut.size() - 3);
      return "string " + quoted(cut) + "...";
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
    throw InputError(field, "must be finite, got " + internal::shortest_number(number));
  }
  return number;
}

std::uint64_t integer_from_json(const json& value, const std::string& field,
                                std::uint64_t minimum, std::uint64_t maximum) {
  const std::string rule = "must be an integer >= " + std::to_string(minimum);
  const auto shown = [&value] {
    if (value.is_number_float()) return internal::shortest_number(value.get<double>());
    if (value.is_number()) return value.dump();  // unsigned values print as themselves
    return internal::describe_json(value);
  };
  if (!value.is_number()) throw InputError(field, rule + ", got " + internal::describe_json(value));
  std::optional<std::uint64_t> integer;
  if (value.is_number_unsigned()) {
    integer = value.get<std::uint64_t>();
  } else if (value.is_number_integer()) {
    const auto signed_value = value.get<std::int64_t>();
    if (signed_value >= 0) integer = static_cast<std::uint64_t>(signed_value);
  } else {
    constexpr double kTwoTo64 = 18446744073709551616.0;  // first double above uint64 range
    const double x = value.get<double>();
    if (std::isfinite(x) && x >= 0 && x < kTwoTo64 && std::floor(x) == x) {
      integer = static_cast<std::uint64_t>(x);
    }
  }
  if (!integer || *integer < minimum) throw InputError(field, rule + ", got " + shown());
  if (*integer > maximum) {
    throw InputError(field, "must be at most " + std::to_string(maximum) + ", got " + shown());
  }
  return *integer;
}

namespace {

/// nlohmann's parser accepts duplicate keys (the last wins) and any string length; this
/// callback refuses both, and deep nesting, while the DOM is built.
class StrictParse {
 public:
  explicit StrictParse(std::string what) : what_(std::move(what)) {}

  bool operator()(int depth, json::parse_event_t event, json& parsed) {
    using Event = json::parse_event_t;
    if (static_cast<std::size_t>(depth) > kMaxNesting) {
      throw InputError(what_, "nested deeper than " + std::to_string(kMaxNesting) +
                                  " levels at " + path());
    }
    switch (event) {
      case Event::object_start:
        
        frames_.push_back({true, {}, "", 0});
        break;
      case Event::array_start:
        
        frames_.push_back({false, {}, "", 0});
        break;
      case Event::key: {
        Frame& frame = frames_.back();
        const auto& key = parsed.get_ref<const std::string&>();
        if (key.size() > kMaxStringBytes) {
          throw InputError(what_, "a key longer than " + std::to_string(kMaxStringBytes) +
                                      " bytes in " + path());
        }
        frame.key = key;
        if (!frame.keys.insert(key).second) {
          throw InputError(path(), "duplicate key (each key may appear once in an object)");
        }
        break;
      }
      case Event::object_end:
      case Event::array_end:
        frames_.pop_back();
        advance();
        break;
      case Event::value:
        if (parsed.is_string() && parsed.get_ref<const std::string&>().size() > kMaxStringBytes) {
          throw InputError(path(), "string of " +
                                       std::to_string(parsed.get_ref<const std::string&>().size()) +
                                       " bytes is longer than the limit of " +
                                       std::to_string(kMaxStringBytes));
        }
        advance();
        break;
    }
    return true;
  }

 private:
  struct Frame {
    bool object;
    std::set<std::string> keys;
    std::string key;
    std::size_t index;
  };

  /// An element of the innermost container is complete: arrays count their elements.
  void advance() {
    if (!frames_.empty() && !frames_.back().object) ++frames_.back().index;
  }

  std::string path() const {
    std::string text;
    for (const Frame& frame : frames_) {
      if (frame.object) {
        if (!frame.key.empty() || !frame.keys.empty()) text += (text.empty() ? "" : ".") + frame.key;
      } else {
        text += "[" + std::to_string(frame.index) + "]";
      }
    }
    return text.empty() ? what_ : text;
  }

  std::string what_;
  std::vector<Frame> frames_;
};

class ErrorLocator : public json::json_sax_t {
 public:
  std::size_t position() const { return position_; }

  bool null() override { return true; }
  bool boolean(bool) override { return true; }
  bool number_integer(number_integer_t) override { return true; }
  bool number_unsigned(number_unsigned_t) override { return true; }
  bool number_float(number_float_t, const string_t&) override { return true; }
  bool string(string_t&) override { return true; }
  bool binary(binary_t&) override { return true; }
  bool start_object(std::size_t) override { return true; }
  bool key(string_t&) override { return true; }
  bool end_object() override { return true; }
  bool start_array(std::size_t) override { return true; }
  bool end_array() override { return true; }
  bool parse_error(std::size_t position, const std::string&, const json::exception&) override {
    position_ = position;
    return false;
  }

 private:
  std::size_t position_ = 0;
};

/// "line L, column C" (1-based) of the character the parser failed on; `position` counts
/// the characters it read, so that character is text[position - 1], or the end of input.
/// Unlike nlohmann-json's own messages, a failing newline belongs to the line it ends
/// ("line 2, column 15", not "line 3, column 0").
std::string line_and_column(const std::string& text, std::size_t position) {
  const std::size_t index = std::min(position == 0 ? 0 : position - 1, text.size());
  std::size_t line = 1;
  std::size_t line_start = 0;
  for (std::size_t i = 0; i < index; ++i) {
    if (text[i] == '\n') {
      ++line;
      line_start = i + 1;
    }
  }
  return "line " + std::to_string(line) + ", column " + std::to_string(index - line_start + 1);
}

/// nlohmann's message without its "[json.exception.parse_error.101] parse error at line 1,
/// column 2: " prefix, which repeats what line_and_column says.
std::string parser_detail(const std::string& what) {
  std::string detail = what;
  if (detail.starts_with("[json.exception.")) {
    if (const auto end = detail.find("] "); end != std::string::npos) detail.erase(0, end + 2);
  }
  if (detail.starts_with("parse error")) {
    if (const auto colon = detail.find(": "); colon != std::string::npos) {
      detail.erase(0, colon + 2);
    }
  }
  return detail;
}

}  // namespace

json parse_json_document(const std::string& text, const std::string& what) {
  if (text.size() > kMaxDocumentBytes) {
    throw InputError(what, "larger than the limit of " + std::to_string(kMaxDocumentBytes >> 20) +
                               " MiB");
  }
  try {
    StrictParse strict(what);
    // JSON with // and /* */ comments (what the README's own examples use) is accepted.
    return json::parse(text, std::ref(strict), /*allow_exceptions=*/true, /*ignore_comments=*/true);
  } catch (const json::exception& error) {
    ErrorLocator locator;
    json::sax_parse(text, &locator, json::input_format_t::json, /*strict=*/true, /*ignore_comments=*/true);
    throw InputError(what, "malformed JSON at " + line_and_column(text, locator.position()) +
                               ": " + parser_detail(error.what()));
  }
}

std::string read_document_file(const std::string& path, const std::string& what) {
  const auto fail = [&](int error) {
    throw InputError(what, "cannot read '" + path + "': " + std::strerror(error));
  };
  std::unique_ptr<std::FILE, int (*)(std::FILE*)> file(std::fopen(path.c_str(), "rb"),
                                                       &std::fclose);
  if (!file) fail(errno);
  std::string bytes;
  char buffer[1 << 16];
  // Reads at most one byte past the limit: /dev/zero or a huge file stops here.
  while (bytes.size() <= kMaxDocumentBytes) {
    const std::size_t count = std::fread(buffer, 1, sizeof buffer, file.get());
    if (count == 0) break;
    bytes.append(buffer, count);
  }
  if (std::ferror(file.get())) fail(errno);  // e.g. EISDIR: fopen succeeds on a directory
  if (bytes.size() > kMaxDocumentBytes) {
    throw InputError(what, "'" + path + "' is larger than the limit of " +
                               std::to_string(kMaxDocumentBytes >> 20) + " MiB");
  }
  return bytes;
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
                           internal::shortest_number(value));
  }
  return value;
}

json number_or_null(const std::optional<double>& value, const std::string& what) {
  if (!value) return nullptr;
  return finite_number(*value, what);
}

}  // namespace covop
