#include "covop/core/simulator.hpp"

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <iostream>
#include <new>
#include <numbers>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "covop/core/draws.hpp"
#include "covop/core/errors.hpp"
#include "covop/core/spec.hpp"
#include "covop/core/statistics.hpp"
#include "support/tolerances.hpp"

using covop::testing::kOneStep;

// g++ 12 sees the replaced operator new forward to malloc and then flags every inlined
// delete as mismatched (a false positive: both sides are this file's malloc/free pair).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
#endif

// Counting global operator new (for the no-allocation-in-the-step-loop test). Counting is
// off except inside that test; the replacement only forwards to malloc/free.
namespace {
std::atomic<bool> g_count_allocations{false};
std::atomic<long> g_allocations{0};
}  // namespace

void* operator new(std::size_t size) {
  if (g_count_allocations.load(std::memory_order_relaxed)) g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(size == 0 ? 1 : size)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t size) { return ::operator new(size); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }

namespace covop {
namespace {

using testing::kEps;

/// Standard errors allowed between a Monte Carlo mean and its exact value:
/// a 5-sigma normal deviation has probability 6e-7 per comparison.
constexpr double kStandardErrors = 5;
/// The allowed error of the ideal quantizer's hidden-overflow fraction (absolute).
constexpr double kOverflowFractionTolerance = 0.0015;

/// The paper's Bernoulli example (section "Examples"; examples/paper-bernoulli-scalar.json):
/// alpha = 3.3, b = 1, l = 2.9 (alpha - bl = 0.4), sigma_w^2 = 1, sigma0^2 = 4, C = 6,
/// eps = 1e-6, p = 0.05.
SimulationConfig paper_config(QuantizerKind quantizer, std::int64_t trajectories, std::int64_t steps) {
  SimulationConfig config;
  config.plant.A = Matrix::Constant(1, 1, 3.3);
  config.plant.B = Matrix::Constant(1, 1, 1.0);
  config.plant.W = Matrix::Constant(1, 1, 1.0);
  config.plant.P0 = Matrix::Constant(1, 1, 4.0);
  config.L = Matrix::Constant(1, 1, 2.9);
  config.chain = SwitchChain::bernoulli(0.05);
  config.channel.capacity_bits = 6;
  config.channel.epsilon = 1e-6;
  config.quantizer = quantizer;
  config.trajectories = trajectories;
  config.steps = steps;
  config.seed = 20240611;
  return config;
}

/// examples/pendulum-2x2.json with its LQR gain (Q = I, R = 1), L = [0.669990468761,
/// 1.497029855453] (design/ dlqr, the example's published reference gain).
SimulationConfig pendulum_config(std::int64_t trajectories, std::int64_t steps) {
  const SpecFile file = load_spec_file(std::string(COVOP_EXAMPLES_DIR) + "/pendulum-2x2.json");
  SimulationConfig config;
  config.plant = file.spec.plant;
  config.L.resize(1, 2);
  config.L << 0.669990468761, 1.497029855453;
  config.chain = SwitchChain::bernoulli(0.1);
  config.channel.capacity_bits = std::numeric_limits<double>::infinity();
  config.trajectories = trajectories;
  config.steps = steps;
  config.seed = 7;
  return config;
}

bool any_nan(const PlainEnsembleResult& r) {
  for (const auto& m : r.moments)
    for (double v : {m.mean, m.standard_error, m.median, m.q05, m.q25, m.q75, m.q95})
      if (std::isnan(v)) return true;
  for (const auto& c : r.model_check)
    for (double v : {c.mean, c.standard_error, c.ci_low, c.ci_high})
      if (std::isnan(v)) return true;
  return std::isnan(r.overflow_fraction) || std::isnan(r.diverged_fraction) ||
         (r.tail_index && std::isnan(*r.tail_index));
}

TEST(Simulator, IdealQuantizerHidesTheGaussianOverflowAndPassesTheModelCheck) {
  SimulationConfig config = paper_config(QuantizerKind::kIdeal, 2000, 500);
  config.record_steps = {50, 100, 200, 500};
  const PlainEnsembleResult result = run_plain_ensemble(config);
  // 64 cells of Delta = sqrt(eta) sigma cover +-32 Delta = +-sqrt(2 pi e)/2 sigma; the mass
  // of N(0, 1) beyond is 2 (1 - Phi(2.0664)) = 0.0388.
  const double expected = 2 * (1 - normal_cdf(std::sqrt(2 * std::numbers::pi * std::numbers::e) / 2));
  EXPECT_NEAR(expected, 0.0388, 0.0001);
  EXPECT_NEAR(result.overflow_fraction, expected, kOverflowFractionTolerance);
  EXPECT_FALSE(result.diverged);
  EXPECT_EQ(result.bits_used, 6.0);
  // The acceptance check, at the reported 95% family level (this seed: 0.99, 0.96, 1.03, 0.98).
  ASSERT_EQ(result.model_check.size(), 4u);
  for (const auto& check : result.model_check) {
    EXPECT_LE(check.ci_low, 1.0) << "k = " << check.k << ", mean " << check.mean;
    EXPECT_GE(check.ci_high, 1.0) << "k = " << check.k << ", mean " << check.mean;
  }
  // kappa ~ 2.4 at this example (docs/theory.md §2.5): the heavy-tail warning is expected.
  ASSERT_TRUE(result.tail_index.has_value());
  EXPECT_FALSE(any_nan(result));
}

TEST(Simulator, FiniteSaturatingQuantizerDivergesOnThePaperExampleWithoutNaN) {
  const SimulationConfig config = paper_config(QuantizerKind::kFinite, 500, 500);
  const PlainEnsembleResult result = run_plain_ensemble(config);
  // docs/theory.md §2.3: 84% of transmitted steps overflow, 99.7% of paths end above 1e3.
  EXPECT_TRUE(result.diverged);
  EXPECT_GT(result.diverged_fraction, 0.9);
  EXPECT_GT(result.overflow_fraction, 0.5);
  EXPECT_FALSE(any_nan(result));
  bool warned = false;
  for (const auto& w : result.warnings) warned = warned || w.find("diverged") != std::string::npos;
  EXPECT_TRUE(warned);
  const TrajectoryRecord record = simulate_trajectory(config, 3);
  EXPECT_TRUE(record.x.allFinite());
}

TEST(Simulator, ZoomQuantizerZoomsAndStaysFinite) {
  const SimulationConfig config = paper_config(QuantizerKind::kZoom, 1000, 500);
  const PlainEnsembleResult result = run_plain_ensemble(config);
  EXPECT_FALSE(any_nan(result));
  EXPECT_EQ(result.quantizer.cells_per_dimension, 63.0);  // floor(2^6) - 1 cells + the symbol
  EXPECT_EQ(result.bits_used, 6.0);
  EXPECT_GT(result.overflow_steps, 0);
  std::int64_t zoom_events = 0;
  for (std::uint64_t t = 0; t < 4; ++t) {
    const TrajectoryRecord record = simulate_trajectory(config, t);
    EXPECT_TRUE(record.x.allFinite());
    zoom_events += record.zoom_events;
    for (std::size_t k = 0; k < record.overflow.size(); ++k)
      if (record.overflow[k]) {
        EXPECT_EQ(record.received[k], 0);
        EXPECT_EQ(record.u(0, k), 0.0);
        EXPECT_EQ(record.cell[k], 63);
      }
  }
  EXPECT_GT(zoom_events, 0);
  std::cout << "[ zoom     ] paper example, zoom 2: diverged fraction " << result.diverged_fraction
            << ", overflow fraction " << result.overflow_fraction << ", final mean x^2 "
            << result.moments.back().mean << ", median " << result.moments.back().median << "\n";
  ::testing::Test::RecordProperty("zoom_diverged_fraction", std::to_string(result.diverged_fraction));
}

TEST(Simulator, ResultsAreBitIdenticalForAnyThreadCount) {
  for (const bool vector : {false, true}) {
    SimulationConfig config = vector ? pendulum_config(203, 60) : paper_config(QuantizerKind::kIdeal, 1003, 200);
    config.record_steps = {0, 10, 60};
    config.threads = 1;
    const PlainEnsembleResult one = run_plain_ensemble(config);
    for (const int threads : {2, 3}) {
      config.threads = threads;
      const PlainEnsembleResult many = run_plain_ensemble(config);
      ASSERT_EQ(one.moments.size(), many.moments.size());
      for (std::size_t r = 0; r < one.moments.size(); ++r) {
        EXPECT_EQ(one.moments[r].mean, many.moments[r].mean);
        EXPECT_EQ(one.moments[r].standard_error, many.moments[r].standard_error);
        EXPECT_EQ(one.moments[r].median, many.moments[r].median);
        EXPECT_EQ(one.moments[r].q95, many.moments[r].q95);
        EXPECT_EQ(one.model_check[r].mean, many.model_check[r].mean);
        EXPECT_EQ(one.model_check[r].ci_high, many.model_check[r].ci_high);
      }
      EXPECT_EQ(one.overflow_steps, many.overflow_steps);
      EXPECT_EQ(one.transmitted_steps, many.transmitted_steps);
      EXPECT_EQ(one.tail_index, many.tail_index);
    }
  }
}

TEST(Simulator, SingleTrajectoryMatchesItsLaneInTheEnsemble) {
  // 17 trajectories: one full work unit of 16 and a partial one (one partial 64-lane group).
  for (const bool vector : {false, true}) {
    SimulationConfig config = vector ? pendulum_config(17, 60) : paper_config(QuantizerKind::kIdeal, 17, 60);
    if (vector) config.channel.capacity_bits = 8;
    config.record_steps = {60};
    const PlainEnsembleResult result = run_plain_ensemble(config);
    double sum = 0;
    for (std::uint64_t t = 0; t < 17; ++t) sum += simulate_trajectory(config, t).x.col(60).squaredNorm();
    EXPECT_EQ(result.moments[0].mean, sum / 17) << (vector ? "vector" : "scalar");
  }
}

TEST(Simulator, WideKernelPathsMatchTheBaselineTrajectoryInEveryMode) {
  // The ensemble runs the scalar kernel on the widest instruction set the CPU offers, in
  // groups of 64 lanes; simulate_trajectory runs it on the baseline path, one lane. 83
  // trajectories (a full group and a partial one; other groupings on 2 threads) and an odd
  // step count (the last pair of draws is half used): every mode must agree bit for bit.
  constexpr std::int64_t kPaths = 83, kSteps = 61;
  struct Case {
    const char* name;
    QuantizerKind quantizer;
    double capacity;
    bool hold;
  };
  const Case cases[] = {{"ideal", QuantizerKind::kIdeal, 6, false},
                        {"finite", QuantizerKind::kFinite, 6, false},
                        {"zoom", QuantizerKind::kZoom, 6, false},
                        {"infinite", QuantizerKind::kIdeal, std::numeric_limits<double>::infinity(), false},
                        {"hold", QuantizerKind::kIdeal, 6, true}};
  for (const Case& c : cases) {
    SimulationConfig config = paper_config(c.quantizer, kPaths, kSteps);
    config.channel.capacity_bits = c.capacity;
    if (c.hold) config.on_loss = SimulationConfig::OnLoss::kHold;
    config.record_steps = {30, kSteps};
    double sum30 = 0, sum_end = 0;
    std::int64_t overflow = 0;
    for (std::uint64_t t = 0; t < kPaths; ++t) {
      const TrajectoryRecord record = simulate_trajectory(config, t);
      sum30 += record.x(0, 30) * record.x(0, 30);
      sum_end += record.x(0, kSteps) * record.x(0, kSteps);
      // Live steps only (a frozen path stops counting), as the ensemble counts.
      for (std::int64_t k = 0; k < kSteps; ++k) overflow += record.overflow[k];
    }
    for (const int threads : {1, 2}) {
      config.threads = threads;
      const PlainEnsembleResult result = run_plain_ensemble(config);
      EXPECT_EQ(result.moments[0].mean, sum30 / kPaths) << c.name << " threads " << threads;
      EXPECT_EQ(result.moments[1].mean, sum_end / kPaths) << c.name << " threads " << threads;
      if (c.quantizer != QuantizerKind::kFinite) {
        EXPECT_EQ(result.overflow_steps, c.capacity < 100 ? overflow : 0) << c.name;
      }
    }
  }
}

TEST(Simulator, TrajectoryFollowsAlgorithmOneStepByStep) {
  const SimulationConfig config = paper_config(QuantizerKind::kIdeal, 1, 300);
  const std::uint64_t t = 5;
  const TrajectoryRecord record = simulate_trajectory(config, t);
  const double eta = 2 * std::numbers::pi * std::numbers::e / std::exp2(12);  // C = 6
  const double alpha = 3.3, b = 1, l = 2.9, c = alpha - b * l, eps = 1e-6, G = b * b * l * l / 12;
  double z0 = 0, u0 = 0;
  reference_step_draws(config.seed, t, kInitialStateStep, 1, &z0, &u0);
  EXPECT_EQ(record.x(0, 0), 2.0 * z0);  // sigma0 = 2
  double delta2 = eta * 4 + eps;
  int previous = 0;
  for (std::int64_t k = 0; k < config.steps; ++k) {
    // Scalar plants draw step k from the pair layout (draws.hpp): pair k / 2, half k % 2.
    double zs[2], us[2];
    reference_pair_draws(config.seed, t, static_cast<std::uint64_t>(k / 2), zs, us);
    const double z = zs[k % 2], u = us[k % 2];
    const int gamma = k == 0 ? config.chain.first(u) : config.chain.next(previous, u);
    ASSERT_EQ(record.gamma[k], gamma) << k;
    previous = gamma;
    EXPECT_NEAR(record.delta[k], std::sqrt(delta2), kOneStep * std::sqrt(delta2)) << k;
    const double x = record.x(0, k);
    const double delta = record.delta[k];
    const double x_hat = delta * (std::floor(x / delta) + 0.5);
    const double input = gamma == 0 ? -l * x_hat : 0.0;
    EXPECT_EQ(record.u(0, k), input) << k;
    EXPECT_EQ(record.received[k], gamma == 0 ? 1 : 0);
    EXPECT_EQ(record.overflow[k], gamma == 0 && std::fabs(x) > 32 * delta ? 1 : 0) << k;
    EXPECT_NEAR(record.x(0, k + 1), alpha * x + b * input + z, kOneStep * (std::fabs(alpha * x) + 1)) << k;
    // Algorithm 1's step recursion, verbatim.
    delta2 = delta2 * (alpha * alpha * gamma + (c * c + eta * G) * (1 - gamma)) + eta * 1.0 +
             eps * (1 - alpha * alpha * gamma - c * c * (1 - gamma));
  }
}

TEST(Simulator, InfiniteCapacityAlwaysOnMatchesTheClosedForm) {
  SimulationConfig config = paper_config(QuantizerKind::kIdeal, 20000, 50);
  config.channel.capacity_bits = std::numeric_limits<double>::infinity();
  config.chain = SwitchChain::bernoulli(0);
  config.record_steps = {0, 1, 2, 5, 10, 50};
  // A 99.9% family level: a change of the draws' contract should not flip this test.
  config.confidence = 0.999;
  const PlainEnsembleResult result = run_plain_ensemble(config);
  // x_{k+1} = c x_k + w_k, c = 0.4: E x_k^2 = c^(2k) sigma0^2 + (1 - c^(2k)) / (1 - c^2) sigma_w^2.
  const double c = 0.4;
  for (const auto& m : result.moments) {
    const double c2k = std::pow(c, 2.0 * static_cast<double>(m.k));
    const double exact = c2k * 4 + (1 - c2k) / (1 - c * c) * 1;
    EXPECT_NEAR(m.mean, exact, kStandardErrors * m.standard_error) << "k = " << m.k;
  }
  for (const auto& check : result.model_check) {
    EXPECT_LE(check.ci_low, 1.0) << check.k;
    EXPECT_GE(check.ci_high, 1.0) << check.k;
  }
  EXPECT_EQ(result.overflow_fraction, 0.0);
  EXPECT_EQ(result.bits_used, 0.0);
  EXPECT_FALSE(result.diverged);
}

TEST(Simulator, VectorPlantMatchesTheExactSecondMoment) {
  SimulationConfig config = pendulum_config(20000, 50);
  config.record_steps = {10, 50};
  config.confidence = 0.999;  // as above
  const PlainEnsembleResult result = run_plain_ensemble(config);
  // Exact for i.i.d. losses at infinite capacity (docs/theory.md §2.1):
  // P_{k+1} = p A P A^T + (1 - p) G P G^T + W, G = A - BL.
  const double p = 0.1;
  const Matrix G = config.plant.A - config.plant.B * config.L;
  Matrix P = config.plant.P0;
  std::vector<double> trace(51);
  trace[0] = P.trace();
  for (int k = 0; k < 50; ++k) {
    P = p * config.plant.A * P * config.plant.A.transpose() + (1 - p) * G * P * G.transpose() + config.plant.W;
    trace[k + 1] = P.trace();
  }
  for (const auto& m : result.moments)
    EXPECT_NEAR(m.mean, trace[m.k], kStandardErrors * m.standard_error) << "k = " << m.k;
  for (const auto& check : result.model_check) {
    EXPECT_LE(check.ci_low, 1.0) << check.k;
    EXPECT_GE(check.ci_high, 1.0) << check.k;
  }
}

TEST(Simulator, VectorPlantAtFiniteCapacityReportsItsQuantizer) {
  SimulationConfig config = pendulum_config(500, 100);
  config.channel.capacity_bits = 8;  // 2^(8/2) = 16 cells per dimension
  const PlainEnsembleResult result = run_plain_ensemble(config);
  EXPECT_EQ(result.quantizer.cells_per_dimension, 16.0);
  EXPECT_EQ(result.bits_used, 8.0);
  EXPECT_FALSE(any_nan(result));
  config.channel.capacity_bits = 5;  // floor(2^2.5) = 5 cells, 2 log2 5 = 4.64 bits
  EXPECT_EQ(quantizer_layout(config).cells_per_dimension, 5.0);
  EXPECT_NEAR(quantizer_layout(config).bits_used, 2 * std::log2(5.0), 8 * kEps);
  config.quantizer = QuantizerKind::kZoom;  // floor(sqrt(31)) = 5 cells, log2(26) bits
  EXPECT_EQ(quantizer_layout(config).cells_per_dimension, 5.0);
  for (const auto kind : {QuantizerKind::kFinite, QuantizerKind::kZoom}) {
    config.quantizer = kind;
    EXPECT_FALSE(any_nan(run_plain_ensemble(config)));
  }
}

TEST(Simulator, TooLittleCapacityStillUsesTwoCellsAndSaysSo) {
  SimulationConfig config = paper_config(QuantizerKind::kIdeal, 64, 20);
  config.channel.capacity_bits = 0.5;
  const PlainEnsembleResult result = run_plain_ensemble(config);
  EXPECT_EQ(result.quantizer.cells_per_dimension, 2.0);
  EXPECT_EQ(result.bits_used, 1.0);
  bool warned = false;
  for (const auto& w : result.warnings) warned = warned || w.find("more than the capacity") != std::string::npos;
  EXPECT_TRUE(warned);
}

TEST(Simulator, HoldOnLossRunsAndIsLabelledOutsideTheTheory) {
  SimulationConfig config = paper_config(QuantizerKind::kIdeal, 500, 200);
  config.on_loss = SimulationConfig::OnLoss::kHold;
  const PlainEnsembleResult result = run_plain_ensemble(config);
  EXPECT_FALSE(any_nan(result));
  EXPECT_TRUE(result.model_check.empty());
  bool labelled = false;
  for (const auto& w : result.warnings) labelled = labelled || w.find("outside the paper's theory") != std::string::npos;
  EXPECT_TRUE(labelled);
  const TrajectoryRecord record = simulate_trajectory(config, 0);
  for (std::size_t k = 1; k < record.gamma.size(); ++k)
    if (record.gamma[k] == 1) {
      EXPECT_EQ(record.u(0, k), record.u(0, k - 1)) << k;
    }
  EXPECT_EQ(to_string(SimulationConfig::OnLoss::kHold), "hold");
  EXPECT_EQ(on_loss_from_string("zero", "--on-loss"), SimulationConfig::OnLoss::kZero);
  EXPECT_THROW(on_loss_from_string("keep", "--on-loss"), InputError);
}

TEST(Simulator, StepLoopDoesNotAllocate) {
  // Allocations scale with trajectories and recorded steps, never with the step count:
  // 10^4 more steps per path would show up as thousands of allocations.
  auto allocations = [](std::int64_t steps) {
    SimulationConfig config = paper_config(QuantizerKind::kZoom, 64, steps);
    config.record_steps = {10};
    g_allocations = 0;
    g_count_allocations = true;
    const PlainEnsembleResult result = run_plain_ensemble(config);
    g_count_allocations = false;
    return g_allocations.load();
  };
  const long few = allocations(100);
  const long many = allocations(10100);
  EXPECT_LE(many - few, 8) << few << " vs " << many;
}

TEST(Simulator, DefaultRecordStepsAreLogSpacedAndEndAtTheLastStep) {
  const std::vector<std::int64_t> expected = {2, 4, 8, 16, 32, 63, 126, 251, 501, 1000};
  EXPECT_EQ(default_record_steps(1000), expected);
  EXPECT_EQ(default_record_steps(1), std::vector<std::int64_t>{1});
}

TEST(Simulator, ValidateNamesTheFieldAndTheRule) {
  const SimulationConfig good = paper_config(QuantizerKind::kIdeal, 10, 10);
  EXPECT_NO_THROW(good.validate());
  auto expect_field = [](SimulationConfig config, const std::string& field) {
    try {
      config.validate();
      ADD_FAILURE() << "no throw for " << field;
    } catch (const InputError& e) {
      EXPECT_EQ(e.field(), field) << e.what();
    }
  };
  SimulationConfig c = good;
  c.L = Matrix::Constant(1, 2, 1.0);
  expect_field(c, "simulation.L");
  c = good;
  c.plant.W = Matrix::Constant(1, 1, -1.0);
  expect_field(c, "simulation.plant.W");
  c = good;
  c.chain.off_after_off = 1.5;
  expect_field(c, "simulation.chain.off_after_off");
  c = good;
  c.channel.capacity_bits = -1;
  expect_field(c, "simulation.channel.capacity_bits");
  c = good;
  c.zoom_factor = 1;
  expect_field(c, "simulation.zoom_factor");
  c = good;
  c.trajectories = 0;
  expect_field(c, "simulation.trajectories");
  c = good;
  c.steps = 0;
  expect_field(c, "simulation.steps");
  c = good;
  c.threads = 0;
  expect_field(c, "simulation.threads");
  c = good;
  c.record_steps = {5, 3};
  expect_field(c, "simulation.record_steps");
  c = good;
  c.record_steps = {11};
  expect_field(c, "simulation.record_steps");
  c = good;
  c.divergence_threshold = -1;
  expect_field(c, "simulation.divergence_threshold");
  c = good;
  c.confidence = 1;
  expect_field(c, "simulation.confidence");
  EXPECT_THROW(run_plain_ensemble(c), InputError);
}

}  // namespace
}  // namespace covop
