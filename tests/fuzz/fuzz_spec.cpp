// libFuzzer target: spec text -> parse_spec_text. Any outcome but a value or an
// InputError (a crash, a sanitizer report, another exception) is a bug.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstdio>
#include <string>

#include <nlohmann/json.hpp>

#include "covop/core/errors.hpp"
#include "covop/core/spec.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    const covop::Spec spec = covop::parse_spec_text(text);
    // What every command does next with a parsed spec: its name goes into JSON output.
    (void)nlohmann::json(spec.name).dump();
  } catch (const covop::InputError& error) {
    // Error messages are written as JSON with --json: they must serialise.
    (void)nlohmann::json{{"field", error.field()}, {"message", error.rule()}}.dump();
  }
  return 0;
}
