#pragma once
// `covop simulate`: options, the resolved setup, and the table every estimator fills.
#include <atomic>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "covop/core/network.hpp"
#include "covop/core/spec.hpp"
#include "covop/core/switch_estimators.hpp"
#include "covop/core/switching.hpp"
#include "covop/design/loop.hpp"
#include "covop/lyapunov/tilt.hpp"

namespace covop::app {

struct SimulateOptions {
  std::string spec;
  std::optional<std::int64_t> trajectories, steps;
  std::optional<std::uint64_t> seed;
  int threads = 1;
  MonteCarloEstimator estimator = MonteCarloEstimator::kPlain;
  std::optional<std::string> quantizer;
  std::optional<std::string> record;
  std::string on_loss = "zero";
  std::string out = "out";
  std::optional<std::string> log;
  bool quiet = false;
  /// false: no files will be written (simulate_document), so --out is not checked.
  bool files = true;
};

/// Everything resolved from the spec and the flags, validated (InputError otherwise).
struct SimulateSetup {
  SpecFile file;
  MonteCarloEstimator estimator = MonteCarloEstimator::kPlain;
  std::int64_t trajectories = 0, steps = 0;
  std::uint64_t seed = 1;
  int threads = 1;
  QuantizerKind quantizer = QuantizerKind::kIdeal;
  bool hold = false;
  std::vector<std::int64_t> record;
  design::Loop loop;  ///< the spec resolved (gain, network, cost)
  SwitchChain chain;
  std::optional<ScalarModeModel> scalar_model;
  std::optional<VectorModeModel> vector_model;
  std::vector<double> theory;   ///< E ||x_k||^2, k = 0..steps; empty when there is none
  std::string theory_label;     ///< "exact" | "paper model"
  double fourth_moment_growth = 0;  ///< >= 1: a plain mean of x^2 has no finite variance
  /// Decided exactly (scalar closed form, vector fourth-moment operator); only kInfinite is
  /// stated as a fact.
  lyapunov::FourthMomentVerdict fourth_moment_verdict = lyapunov::FourthMomentVerdict::kUndetermined;
  std::string fourth_moment_note;
  /// A spec with a network section: its jump system (simulated by the plain estimator of
  /// the jump system; theory = its exact transient).
  std::optional<JumpSystem> network;
  /// A spec with an estimator section: the Monte Carlo of the filter's random Riccati
  /// recursion (E[tr P_k]) instead of the loop's E||x_k||^2.
  bool kalman = false;
  /// A caller's progress report (fraction done) and stop request, passed to the paper
  /// loop's simulator and the switch estimators (the network's plain paths report none):
  /// a set flag ends the run with covop::Cancelled.
  std::function<void(double)> progress;
  const std::atomic<bool>* cancel = nullptr;
};

/// One row of moments.csv.
struct MomentRow {
  std::int64_t k = 0;
  double estimate = 0, ci_low = 0, ci_high = 0;
  std::optional<double> median;
  std::optional<double> theory;
};

/// Validates the flags against the spec (InputError naming the flag or field).
SimulateSetup prepare_simulation(const SimulateOptions& options);
/// The same for a spec already read (the Python binding's entry).
SimulateSetup prepare_simulation(const SimulateOptions& options, SpecFile file);
/// Runs the simulation without writing files and returns the document simulate.json holds
/// (the same estimates, bit for bit, as `covop simulate` with the same seed). The Kalman
/// filter's recursion is not covered here (InputError "estimator").
nlohmann::json simulate_document(const SimulateSetup& setup);

}  // namespace covop::app
