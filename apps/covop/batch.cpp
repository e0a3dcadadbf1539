// Batch files of `covop verify`: parsing and validation only (no analysis), so that the
// parser can be fuzzed on its own (tests/fuzz).
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <string>
#include <string_view>
#include <vector>

#include "covop/core/errors.hpp"
#include "covop/core/json_io.hpp"
#include "covop/core/text.hpp"
#include "cli_common.hpp"
#include "verify.hpp"

namespace covop::app {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;
constexpr double kInfinity = std::numeric_limits<double>::infinity();


double checked_probability(const json& value, const std::string& field) {
  if (!value.is_number()) throw InputError(field, "expected a number in [0, 1]");
  const double v = value.get<double>();
  if (!(v >= 0 && v <= 1)) throw InputError(field, "must be in [0, 1], got " + internal::shortest_number(v));
  return v;
}

std::vector<double> read_sweep(const json& sweeps, const std::string& key, bool capacity) {
  const json& values = sweeps.at(key);
  const std::string field = "sweeps." + key;
  if (!values.is_array() || values.empty()) throw InputError(field, "expected a non-empty array");
  std::vector<double> out;
  for (std::size_t i = 0; i < values.size(); ++i) {
    const std::string at = field + "[" + std::to_string(i) + "]";
    if (capacity) {
      if (values[i].is_string() && values[i] == "inf") {
        out.push_back(kInfinity);
        continue;
      }
      if (!values[i].is_number()) throw InputError(at, "expected a number of bits >= 0 or \"inf\"");
      const double c = values[i].get<double>();
      if (!(c >= 0) || !std::isfinite(c)) throw InputError(at, "must be >= 0 and finite (or \"inf\")");
      out.push_back(c);
    } else {
      out.push_back(checked_probability(values[i], at));
    }
  }
  return out;
}

std::int64_t read_count(const json& doc, const std::string& key, std::int64_t low, std::int64_t high,
                        std::int64_t fallback) {
  if (!doc.contains(key)) return fallback;
  // The same rule as spec files: integers, also written as integral doubles (1e4).
  return static_cast<std::int64_t>(integer_from_json(doc.at(key), key, static_cast<std::uint64_t>(low),
                                                     static_cast<std::uint64_t>(high)));
}

/// "unknown key" with the allowed keys, and the closest one when it looks like a typo.
[[noreturn]] void unknown_key(const std::string& field, const std::string& key,
                              const std::vector<std::string_view>& allowed) {
  std::string list;
  for (const auto a : allowed) list += (list.empty() ? "" : ", ") + std::string(a);
  const std::string guess = closest_match(key, allowed.data(), allowed.size());
  throw InputError(field, "unknown key (allowed: " + list + ")" +
                              (guess.empty() ? "" : "; did you mean '" + guess + "'?"));
}

}  // namespace

Batch load_batch(const std::string& path) {
  Batch batch;
  batch.path = path;
  const std::string text = read_document_file(path, "batch");
  batch.hash = content_hash(text);
  return parse_batch(text, batch);
}

Batch parse_batch(const std::string& text, Batch batch) {
  const std::string& path = batch.path;
  const json doc = parse_json_document(text, "batch");
  if (!doc.is_object()) throw InputError("batch", "expected a JSON object");
  for (const auto& [key, value] : doc.items()) {
    static const std::vector<std::string_view> allowed = {"systems", "sweeps", "estimator", "trajectories",
                                                          "steps", "seed", "name", "description"};
    if (std::find(allowed.begin(), allowed.end(), key) == allowed.end()) unknown_key(key, key, allowed);
  }
  if (!doc.contains("systems")) throw InputError("systems", "required: a list of spec paths or inline specs");
  const json& systems = doc.at("systems");
  if (!systems.is_array() || systems.empty()) throw InputError("systems", "expected a non-empty array");
  const fs::path folder = fs::path(path).parent_path();
  for (std::size_t i = 0; i < systems.size(); ++i) {
    const std::string field = "systems[" + std::to_string(i) + "]";
    BatchSystem system;
    try {
      if (systems[i].is_string()) {
        fs::path spec_path = systems[i].get<std::string>();
        if (spec_path.is_relative()) spec_path = folder / spec_path;
        system.label = systems[i].get<std::string>();
        system.file = load_spec_file(spec_path.string());
      } else if (systems[i].is_object()) {
        system.file.spec = parse_spec(systems[i]);
        system.file.path = path + "#" + field;
        system.file.hash = content_hash(systems[i].dump());
        system.label = field + " (inline)";
      } else {
        throw InputError(field, "expected a spec path (string) or an inline spec (object)");
      }
    } catch (const InputError& e) {
      if (e.field().rfind(field, 0) == 0) throw;
      throw InputError(field + (e.field().empty() ? "" : "." + e.field()), e.rule());
    }
    batch.systems.push_back(std::move(system));
  }
  if (doc.contains("sweeps")) {
    const json& sweeps = doc.at("sweeps");
    if (!sweeps.is_object()) throw InputError("sweeps", "expected an object with p, q, capacity_bits");
    for (const auto& [key, value] : sweeps.items()) {
      if (key.rfind("network.", 0) == 0) {
        batch.path_sweeps.emplace_back(key, read_sweep(sweeps, key, false));
      } else if (key != "p" && key != "q" && key != "capacity_bits") {
        unknown_key("sweeps." + key, key, {"p", "q", "capacity_bits", "network.<link>.loss.<parameter>"});
      }
    }
    if (sweeps.contains("p")) batch.p = read_sweep(sweeps, "p", false);
    if (sweeps.contains("q")) batch.q = read_sweep(sweeps, "q", false);
    if (sweeps.contains("capacity_bits")) batch.capacity_bits = read_sweep(sweeps, "capacity_bits", true);
  }
  if (doc.contains("estimator")) {
    if (!doc.at("estimator").is_string()) throw InputError("estimator", "expected a string");
    batch.estimator = monte_carlo_estimator_from_string(doc.at("estimator").get<std::string>(), "estimator");
    batch.estimator_given = true;
  }
  const bool enumerate = batch.estimator == MonteCarloEstimator::kEnumerate;
  batch.trajectories = read_count(doc, "trajectories", 1, 100000000, batch.trajectories);
  batch.steps = read_count(doc, "steps", 8, 1000000, enumerate ? 20 : batch.steps);
  if (enumerate && batch.steps > 20)
    throw InputError("steps", "enumerate visits all 2^k switch sequences: steps must be <= 20");
  if (doc.contains("seed"))
    batch.seed = integer_from_json(doc.at("seed"), "seed", 0, std::numeric_limits<std::uint64_t>::max());
  return batch;
}

}  // namespace covop::app
