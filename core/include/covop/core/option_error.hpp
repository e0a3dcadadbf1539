#pragma once
/** \file
 * \brief covop's one format for an option struct's validation failure.
 *
 * Every `validate()` of an options struct throws `option_error(...)`: an InputError whose
 * what() reads "Struct.member: rule, got value" ("DesignOptions.delta: must be in [0, 1),
 * got 1.5"). The field names the struct and member, never a front end's spelling; the CLI
 * words it as its flag ("--delta"), the Python package passes it on.
 */
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>

#include "covop/core/errors.hpp"

namespace covop {

/// An option struct's validation failure in covop's one format,
/// "Struct.member: rule, got value" (the InputError's what()): `field` names the struct and
/// member ("DesignOptions.delta"), `rule` what the value must be ("must be in [0, 1)"), and
/// `got` the value found, in its shortest round-trip form. Front ends word the field as
/// their own (the CLI as its flag, e.g. "--delta"). Use: `throw option_error(...)`.
InputError option_error(std::string field, std::string_view rule, double got);
/// The same for a count (an integer option).
InputError option_error(std::string field, std::string_view rule, long long got);
/// The same for a rule with no single offending value ("needs p_required").
InputError option_error(std::string field, std::string_view rule);
/// Integer types other than long long go to the count form, not the double one.
template <class T>
  requires(std::is_integral_v<T> && !std::is_same_v<T, long long> && !std::is_same_v<T, bool>)
InputError option_error(std::string field, std::string_view rule, T got) {
  return option_error(std::move(field), rule, static_cast<long long>(got));
}

}  // namespace covop
