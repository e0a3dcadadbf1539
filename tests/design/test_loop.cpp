// Tests for design/loop.hpp: a spec resolved once into the loop every command works on —
// the shorthand `loss` as the sensor link with zero input, the cost weights' precedence,
// the parameter paths reported by default, and the families along one path.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "covop/core/errors.hpp"
#include "covop/design/loop.hpp"
#include "covop/lyapunov/jump.hpp"
#include "covop/lyapunov/operator.hpp"
#include "covop/lyapunov/stability.hpp"
#include "support/tolerances.hpp"

namespace covop::design {
namespace {

using nlohmann::json;
using covop::testing::kEquivalentModels;
using covop::testing::kFewRoundings;
using covop::testing::kQuoted12DigitsSlack;
using covop::testing::kRebuiltMatrix;

/// The pendulum of examples/pendulum-2x2.json with the given extra sections.
Spec pendulum(const json& extra) {
  json doc = {{"plant", {{"A", {{1.2, 1.0}, {0.0, 1.1}}}, {"B", {{0.0}, {1.0}}}}}};
  for (const auto& [key, value] : extra.items()) doc[key] = value;
  return parse_spec(doc);
}

TEST(Loop, ShorthandIsTheSensorLinkWithZeroInput) {
  const Loop loop = resolve_loop(pendulum({{"loss", {{"model", "markov"}, {"p", 0.1}, {"q", 0.6}}}}));
  EXPECT_EQ(loop.loss_source, Loop::LossSource::kShorthand);
  ASSERT_TRUE(loop.shorthand.has_value());
  EXPECT_EQ(loop.network.sensor.loss.model, LossModel::kMarkov);
  EXPECT_EQ(loop.network.sensor.loss.p, 0.1);
  EXPECT_EQ(loop.network.sensor.loss.q, 0.6);
  EXPECT_EQ(loop.network.sensor.on_loss, OnLoss::kZero);
  EXPECT_EQ(loop.network.actuator.loss.process().loss(0), 0.0);  // a lossless actuator link
  EXPECT_TRUE(loop.is_paper_loop());
  EXPECT_EQ(loop.parameter_paths(), (std::vector<std::string>{"network.sensor.loss.p", "network.sensor.loss.q"}));
  // Its jump system: ON delivered with A - BL, OFF lost with A, the chain's own transitions.
  const JumpSystem system = loop.jump_system();
  ASSERT_EQ(system.modes(), 2);
  EXPECT_TRUE(system.F[0].isApprox(loop.closed_loop(), kRebuiltMatrix));
  EXPECT_TRUE(system.F[1].isApprox(loop.plant.A, kRebuiltMatrix));
  EXPECT_NEAR(system.transition(0, 1), 0.1, kFewRoundings);
  EXPECT_NEAR(system.transition(1, 0), 0.6, kFewRoundings);
}

TEST(Loop, NoLossesIsALosslessNetworkReportedAlongTheSensorsP) {
  const Loop loop = resolve_loop(pendulum(json::object()));
  EXPECT_EQ(loop.loss_source, Loop::LossSource::kNone);
  EXPECT_FALSE(loop.shorthand.has_value());
  EXPECT_EQ(loop.parameter_paths(), std::vector<std::string>{"network.sensor.loss.p"});
  // Along the sensor's p its family is the Bernoulli loop's: rho(J(t)) = rho(T_t), and the
  // critical value is the paper loop's exact p* (0.413218139362 for the pendulum).
  const lyapunov::JumpCritical c = lyapunov::jump_critical_parameter(loop.family("network.sensor.loss.p"));
  EXPECT_NEAR(c.critical, 0.413218139362, kQuoted12DigitsSlack);
  EXPECT_NEAR(c.critical, lyapunov::critical_loss_probability(loop.plant.A, loop.closed_loop()).critical_p, kEquivalentModels);
}

TEST(Loop, NetworkSectionReportsEveryPath) {
  const Loop loop = resolve_loop(pendulum(
      {{"network", {{"actuator", {{"loss", {{"model", "bernoulli"}, {"p", 0.1}}}, {"on_loss", "hold"}}}}}}));
  EXPECT_EQ(loop.loss_source, Loop::LossSource::kNetwork);
  EXPECT_EQ(loop.parameter_paths(), (std::vector<std::string>{"network.sensor.loss.p", "network.actuator.loss.p"}));
  EXPECT_EQ(loop.jump_system().N(), 3);  // [x; u_{k-1}]
  // An unknown path names the field and the allowed ones.
  try {
    loop.family("network.actuator.loss.q", "--x");
    ADD_FAILURE() << "no InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(e.field(), "--x");
    EXPECT_NE(std::string(e.what()).find("allowed: network.sensor.loss.p, network.actuator.loss.p"), std::string::npos)
        << e.what();
  }
}

TEST(Loop, CostWeightsPrecedence) {
  // The spec's cost, else gain.lqr's weights, else identities.
  const Loop with_cost = resolve_loop(pendulum({{"cost", {{"Q", {{2, 0}, {0, 3}}}, {"R", {{5}}}}},
                                                {"gain", {{"lqr", {{"Q", {{7, 0}, {0, 7}}}, {"R", {{9}}}}}}}}));
  EXPECT_EQ(with_cost.cost_source, "cost");
  EXPECT_EQ(with_cost.cost.Q(1, 1), 3.0);
  EXPECT_EQ(with_cost.cost.R(0, 0), 5.0);
  const Loop lqr = resolve_loop(pendulum({{"gain", {{"lqr", {{"Q", {{7, 0}, {0, 7}}}, {"R", {{9}}}}}}}}));
  EXPECT_EQ(lqr.cost_source, "gain.lqr");
  EXPECT_EQ(lqr.cost.Q(0, 0), 7.0);
  EXPECT_EQ(lqr.cost.R(0, 0), 9.0);
  const Loop given = resolve_loop(pendulum({{"gain", {{"L", {{0.5, 1.5}}}}}}));
  EXPECT_EQ(given.cost_source, "identity");
  EXPECT_EQ(given.cost.Q, Matrix::Identity(2, 2));
  EXPECT_EQ(given.cost.R, Matrix::Identity(1, 1));
  EXPECT_EQ(given.gain.L(0, 1), 1.5);
}

}  // namespace
}  // namespace covop::design
