// libFuzzer target: batch text -> covop::app::parse_batch (inline specs included; spec
// paths resolve against a folder that does not exist, so they fail as unreadable).
#include <cstddef>
#include <cstdint>
#include <string>

#include <nlohmann/json.hpp>

#include "covop/core/errors.hpp"
#include "verify.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  covop::app::Batch batch;
  batch.path = "/nonexistent-covop-fuzz/batch.json";
  try {
    const covop::app::Batch parsed = covop::app::parse_batch(text, batch);
    for (const auto& system : parsed.systems) (void)nlohmann::json(system.file.spec.name).dump();
  } catch (const covop::InputError& error) {
    (void)nlohmann::json{{"field", error.field()}, {"message", error.rule()}}.dump();
  }
  return 0;
}
