#pragma once
// Command-line words of enum-valued options: parsed once, by CLI11.
#include <map>
#include <string>

#include <CLI/CLI.hpp>

namespace covop::app {

/// The transform of an option whose words are the names of `values` (to_string of each):
/// CLI::CheckedTransformer over the map name -> value, so CLI11 assigns the enum. Any other
/// word (the enum's integers too, which CheckedTransformer alone would take) is refused
/// with "unknown <what> 'word' (allowed: a, b, ...)", the names in the order of `values`;
/// CLI11 throws it as a CLI::ValidationError "--flag: ..." (main reports it as the flag's
/// error, exit code 2).
template <typename Enum, std::size_t N>
CLI::Validator enum_words(const Enum (&values)[N], const std::string& what) {
  std::map<std::string, Enum> names;
  std::string allowed;
  for (const Enum value : values) {
    const std::string name(to_string(value));
    names.emplace(name, value);
    allowed += (allowed.empty() ? "" : ", ") + name;
  }
  CLI::Validator transform = CLI::CheckedTransformer(names);
  const CLI::Validator checked = transform;
  transform.operation([checked, names, what, allowed](std::string& word) -> std::string {
    if (names.count(word) == 0) return "unknown " + what + " '" + word + "' (allowed: " + allowed + ")";
    return checked(word);  // the name -> the value's text, which CLI11 converts to the enum
  });
  transform.description("");
  return transform;
}

}  // namespace covop::app
