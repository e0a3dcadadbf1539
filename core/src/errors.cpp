#include "covop/core/option_error.hpp"

#include <cstdio>
#include <cstdlib>

#include "covop/core/json_io.hpp"
#include "covop/core/text.hpp"

namespace covop {

// Messages quote user input, which may be any bytes: keep them valid UTF-8 so that every
// error can be written as JSON.
InputError::InputError(std::string field, const std::string& rule)
    : std::invalid_argument(valid_utf8(field) + ": " + valid_utf8(rule)),
      field_(valid_utf8(field)),
      rule_(valid_utf8(rule)) {}

InputError option_error(std::string field, std::string_view rule, double got) {
  return InputError(std::move(field), std::string(rule) + ", got " + internal::shortest_number(got));
}

InputError option_error(std::string field, std::string_view rule, long long got) {
  return InputError(std::move(field), std::string(rule) + ", got " + std::to_string(got));
}

InputError option_error(std::string field, std::string_view rule) {
  return InputError(std::move(field), std::string(rule));
}

namespace internal {
void demand_failed(const char* condition, const char* file, int line, const char* function) {
  std::fprintf(stderr, "covop: internal invariant failed: %s\n  in %s at %s:%d\n", condition,
               function, file, line);
  std::abort();
}
}  // namespace internal

}  // namespace covop
