#include "covop/core/errors.hpp"

#include <cstdio>
#include <cstdlib>

namespace covop {

InputError::InputError(std::string field, const std::string& rule)
    : std::invalid_argument(field + ": " + rule), field_(std::move(field)), rule_(rule) {}

namespace internal {
void demand_failed(const char* condition, const char* file, int line, const char* function) {
  std::fprintf(stderr, "covop: internal invariant failed: %s\n  in %s at %s:%d\n", condition,
               function, file, line);
  std::abort();
}
}  // namespace internal

}  // namespace covop
