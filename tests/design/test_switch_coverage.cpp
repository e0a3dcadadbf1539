// Coverage of the importance estimator's 95% intervals for vector loops: over many seeds the
// interval mean +- 1.96 se of E trace P_K must contain the exact value (the mode-coupled
// recursion of lyapunov/tilt.hpp) about 95% of the time. With the old scalar surrogate tilt
// (a_i = ||F_i||_2^2) the estimates of a bursty 4-state loop sat many standard errors below
// the truth; the value tilt (Perron pair of the exact operator) and the weight-degeneracy
// diagnostics must keep the intervals honest.
//
// The reduced run here takes seconds. The full measurement (the table in docs/cli.md) is the
// same code with COVOP_COVERAGE_SEEDS, COVOP_COVERAGE_PATHS and COVOP_COVERAGE_STEPS set, e.g.
//   COVOP_COVERAGE_SEEDS=50 COVOP_COVERAGE_PATHS=20000 COVOP_COVERAGE_STEPS=400
//   build/tests/test_design --gtest_filter='SwitchCoverage.*'
// (one command line).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <iostream>
#include <string>

#include "covop/core/spec.hpp"
#include "covop/core/statistics.hpp"
#include "covop/core/switch_estimators.hpp"
#include "covop/design/gain.hpp"
#include "covop/lyapunov/tilt.hpp"
#include "support/tolerances.hpp"

namespace covop::design {
namespace {

using covop::testing::kTwoRecursions;

std::int64_t env_or(const char* name, std::int64_t fallback) {
  const char* v = std::getenv(name);
  return v ? std::atoll(v) : fallback;
}

struct Case {
  std::string name;
  VectorModeModel model;
  SwitchChain chain;
};

/// The spec's loop (its LQR or given gain) at infinite capacity under `chain`.
Case load_case(const std::string& name, const std::string& example, const SwitchChain& chain) {
  const Spec spec = load_spec_file(std::string(COVOP_EXAMPLES_DIR) + "/" + example).spec;
  const ResolvedGain gain = resolve_gain(spec.plant, spec.gain);
  return {name,
          lyapunov::vector_mode_model(spec.plant.A, spec.plant.B, gain.L, spec.plant.W, spec.plant.P0, INFINITY, 0.0),
          chain};
}

struct Coverage {
  int covered = 0, withheld = 0, seeds = 0;
  double worst_z = 0;
};

Coverage measure(const Case& c, bool surrogate, std::int64_t seeds, std::int64_t paths, std::int64_t steps) {
  const double exact = lyapunov::vector_model_second_moment(c.model, c.chain, steps).back();
  const double z = inverse_normal_cdf(0.975);
  Coverage out;
  for (std::int64_t seed = 1; seed <= seeds; ++seed) {
    SwitchSampling sampling;
    sampling.paths = paths;
    sampling.seed = static_cast<std::uint64_t>(seed);
    sampling.record_steps = {steps};
    SwitchEstimate e;
    if (surrogate) {
      const std::array<double, 2> a = {std::pow(c.model.F[0].operatorNorm(), 2), std::pow(c.model.F[1].operatorNorm(), 2)};
      e = importance_estimate(c.model, c.chain, lyapunov::exponential_tilt(c.chain, a).chain, sampling, "surrogate");
    } else {
      e = importance_estimate(c.model, c.chain, lyapunov::value_tilt(c.chain, c.model), sampling, "value");
    }
    const double m = sample_mean(e.samples[0]), se = standard_error(e.samples[0]);
    ++out.seeds;
    out.worst_z = std::max(out.worst_z, std::abs(m - exact) / se);
    if (weight_diagnostics(e.samples[0]).degenerate) {
      ++out.withheld;  // the CLI withholds this interval: it claims no coverage
      continue;
    }
    if (std::abs(m - exact) <= z * se) ++out.covered;
  }
  return out;
}

TEST(SwitchCoverage, ValueTiltIntervalsCoverTheExactSecondMoment) {
  const std::int64_t seeds = env_or("COVOP_COVERAGE_SEEDS", 20), paths = env_or("COVOP_COVERAGE_PATHS", 1000),
                     steps = env_or("COVOP_COVERAGE_STEPS", 100);
  const bool full = std::getenv("COVOP_COVERAGE_SEEDS") != nullptr;
  // The three kinds of vector case: a bursty Markov n = 4 loop (the 100 Hz cart-pole of
  // examples/, mean OFF burst 1/q = 5 steps), a Bernoulli n = 4 loop, the two-input 3x3 example.
  const std::vector<Case> cases = {
      load_case("cartpole markov (0.1, 0.2)", "cartpole-100hz.json", SwitchChain::markov(0.1, 0.2, 0.1 / 0.3)),
      load_case("cartpole markov (0.3, 0.2)", "cartpole-100hz.json", SwitchChain::markov(0.3, 0.2, 0.3 / 0.5)),
      load_case("cartpole bernoulli 0.3", "cartpole-100hz.json", SwitchChain::bernoulli(0.3)),
      load_case("two-input-3x3-markov (0.1, 0.6)", "two-input-3x3-markov.json", SwitchChain::markov(0.1, 0.6, 0.1 / 0.7)),
  };
  for (const Case& c : cases) {
    const Coverage value = measure(c, false, seeds, paths, steps);
    const int given = value.seeds - value.withheld;
    std::cout << "coverage | " << c.name << " | seeds " << seeds << " | paths " << paths << " | steps " << steps
              << " | value tilt: " << value.covered << "/" << given << " covered ("
              << (given > 0 ? 100.0 * value.covered / given : 0.0) << "%), " << value.withheld
              << " withheld, worst |z| " << value.worst_z;
    if (full) {
      const Coverage old = measure(c, true, seeds, paths, steps);
      std::cout << " | surrogate tilt: " << old.covered << "/" << old.seeds - old.withheld << " covered, " << old.withheld
                << " withheld, worst |z| " << old.worst_z;
    }
    std::cout << "\n";
    // Nominal 95%; at least 88% of the intervals given must cover (the acceptance level), and
    // at most a fifth may be withheld (a withheld interval is honest but useless).
    ASSERT_GT(given, 0) << c.name;
    EXPECT_GE(static_cast<double>(value.covered), 0.88 * given) << c.name;
    EXPECT_LE(value.withheld, value.seeds / 5) << c.name;
  }
}

TEST(SwitchCoverage, ValueTiltIsUnbiasedAgainstEnumeration) {
  // k = 12: all 2^12 switch sequences give the exact mean; the estimator with the value tilt
  // must agree within 4 standard errors (and the enumeration with the recursion to 1e-12).
  const Case c = load_case("two-input-3x3-markov", "two-input-3x3-markov.json", SwitchChain::markov(0.1, 0.6, 0.1 / 0.7));
  const double exact = enumerate_second_moment(c.model, c.chain, 12).back();
  EXPECT_NEAR(exact, lyapunov::vector_model_second_moment(c.model, c.chain, 12).back(), kTwoRecursions * exact);
  SwitchSampling sampling;
  sampling.paths = 20000;
  sampling.record_steps = {12};
  const SwitchEstimate e = importance_estimate(c.model, c.chain, lyapunov::value_tilt(c.chain, c.model), sampling, "value");
  EXPECT_NEAR(sample_mean(e.samples[0]), exact, 4 * standard_error(e.samples[0]));
}

}  // namespace
}  // namespace covop::design
