// Tests for design::resolve_gain: given gains are shape-checked, LQR gains come from dare()
// and bad LQR inputs throw InputError naming the spec field.
#include <gtest/gtest.h>

#include "support/matrices.hpp"

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "covop/core/errors.hpp"
#include "covop/design/gain.hpp"
#include "support/tolerances.hpp"

using covop::testing::kScalarTolerance;

namespace covop::design {
namespace {

constexpr double kEps = std::numeric_limits<double>::epsilon();

using covop::testing::make;
using covop::testing::scalar;

Plant make_plant(Matrix A, Matrix B) {
  Plant plant;
  const Eigen::Index n = A.rows();
  plant.A = std::move(A);
  plant.B = std::move(B);
  plant.W = Matrix::Identity(n, n);
  plant.P0 = Matrix::Identity(n, n);
  return plant;
}

GainSpec lqr(Matrix Q, Matrix R) {
  GainSpec gain;
  gain.source = GainSpec::Source::kLqr;
  gain.Q = std::move(Q);
  gain.R = std::move(R);
  return gain;
}

/// Runs resolve_gain, expects an InputError on `field` whose rule contains `needle`;
/// returns the rule for further checks.
std::string expect_input_error(const Plant& plant, const GainSpec& gain, const std::string& field,
                               const std::string& needle) {
  try {
    resolve_gain(plant, gain);
    ADD_FAILURE() << "expected InputError on " << field;
  } catch (const InputError& error) {
    EXPECT_EQ(error.field(), field) << error.what();
    EXPECT_NE(error.rule().find(needle), std::string::npos) << error.what();
    return error.rule();
  }
  return {};
}

// The pendulum example's plant (examples/pendulum-2x2.json): A = [[1.2, 1], [0, 1.1]], B = [0; 1].
class GainTest : public ::testing::Test {
 protected:
  Plant plant = make_plant(make(2, 2, {1.2, 1.0, 0.0, 1.1}), make(2, 1, {0.0, 1.0}));
};

TEST_F(GainTest, GivenGainIsReturnedUnchanged) {
  GainSpec gain;
  gain.source = GainSpec::Source::kGiven;
  gain.L = make(1, 2, {0.5, 1.5});
  const ResolvedGain resolved = resolve_gain(plant, gain);
  EXPECT_EQ(resolved.source, GainSpec::Source::kGiven);
  EXPECT_EQ(resolved.L, gain.L);
  EXPECT_FALSE(resolved.lqr.has_value());
}

TEST_F(GainTest, GivenGainWrongShape) {
  GainSpec gain;
  gain.source = GainSpec::Source::kGiven;
  gain.L = make(2, 1, {0.5, 1.5});  // n x m instead of m x n
  expect_input_error(plant, gain, "gain.L", "must be 1 x 2");
}

TEST_F(GainTest, GivenGainNonFinite) {
  GainSpec gain;
  gain.source = GainSpec::Source::kGiven;
  gain.L = make(1, 2, {0.5, std::numeric_limits<double>::quiet_NaN()});
  expect_input_error(plant, gain, "gain.L", "must be finite");
}

TEST_F(GainTest, LqrGainIsTheDareGain) {
  const GainSpec gain = lqr(Matrix::Identity(2, 2), scalar(1));
  const ResolvedGain resolved = resolve_gain(plant, gain);
  EXPECT_EQ(resolved.source, GainSpec::Source::kLqr);
  ASSERT_TRUE(resolved.lqr.has_value());
  EXPECT_TRUE(resolved.lqr->summary.converged());
  // Same inputs, same deterministic solver: bit-identical.
  EXPECT_EQ(resolved.L, dare(plant.A, plant.B, gain.Q, gain.R).L);
  EXPECT_EQ(resolved.L, resolved.lqr->L);
}

TEST(GainScalar, LqrMatchesClosedForm) {
  // The paper's alpha = 3.3, b = 1, q = r = 1: s^2 - 10.89 s - 1 = 0 (see test_dare.cpp),
  // s = (10.89 + sqrt(10.89^2 + 4)) / 2, l = a b s / (r + b^2 s).
  const double a = 3.3;
  const double s = (a * a + std::sqrt(a * a * a * a + 4)) / 2;
  const double l = a * s / (1 + s);
  const ResolvedGain resolved =
      resolve_gain(make_plant(scalar(a), scalar(1)), lqr(scalar(1), scalar(1)));
  EXPECT_NEAR(resolved.L(0, 0), l, kScalarTolerance * l);
}

TEST_F(GainTest, DefaultedGainWithoutWeightsUsesIdentity) {
  GainSpec gain;
  gain.source = GainSpec::Source::kLqr;
  gain.defaulted = true;
  const ResolvedGain resolved = resolve_gain(plant, gain);
  EXPECT_EQ(resolved.L, dare(plant.A, plant.B, Matrix::Identity(2, 2), scalar(1)).L);
}

TEST_F(GainTest, LqrRNotPositiveDefinite) {
  const std::string rule = expect_input_error(plant, lqr(Matrix::Identity(2, 2), scalar(-2)),
                                              "gain.lqr.R", "must be symmetric positive definite");
  EXPECT_NE(rule.find("smallest eigenvalue -2"), std::string::npos) << rule;
}

TEST_F(GainTest, LqrRNotSymmetric) {
  Plant two_inputs = make_plant(plant.A, Matrix::Identity(2, 2));
  expect_input_error(two_inputs, lqr(Matrix::Identity(2, 2), make(2, 2, {1, 0.3, 0, 1})),
                     "gain.lqr.R", "not symmetric");
}

TEST_F(GainTest, LqrRWrongShape) {
  expect_input_error(plant, lqr(Matrix::Identity(2, 2), Matrix::Identity(2, 2)), "gain.lqr.R",
                     "must be 1 x 1");
}

TEST_F(GainTest, LqrQWrongShape) {
  expect_input_error(plant, lqr(Matrix::Identity(3, 3), scalar(1)), "gain.lqr.Q", "must be 2 x 2");
}

TEST_F(GainTest, LqrQNonFinite) {
  expect_input_error(plant,
                     lqr(make(2, 2, {1, 0, 0, std::numeric_limits<double>::infinity()}), scalar(1)),
                     "gain.lqr.Q", "must be finite");
}

TEST_F(GainTest, LqrQNotPositiveSemidefinite) {
  expect_input_error(plant, lqr(make(2, 2, {1, 0, 0, -1}), scalar(1)), "gain.lqr.Q",
                     "must be symmetric positive semidefinite");
}

TEST(GainDetectability, LqrQNotDetectable) {
  // Mode 2 of diag(0.5, 2) is controllable by B = [0; 1] but invisible to Q = diag(1, 0).
  const Plant plant = make_plant(make(2, 2, {0.5, 0, 0, 2}), make(2, 1, {0, 1}));
  const std::string rule = expect_input_error(plant, lqr(make(2, 2, {1, 0, 0, 0}), scalar(1)),
                                              "gain.lqr.Q", "(Q, A) must be detectable");
  EXPECT_NE(rule.find("lambda = 2"), std::string::npos) << rule;
}

TEST(GainStabilizability, PlantNotStabilizable) {
  // Mode 2 of diag(2, 0.5) is not reached by B = [0; 1].
  const Plant plant = make_plant(make(2, 2, {2, 0, 0, 0.5}), make(2, 1, {0, 1}));
  const std::string rule =
      expect_input_error(plant, lqr(Matrix::Identity(2, 2), scalar(1)), "plant",
                         "(A, B) must be stabilizable for an LQR gain");
  EXPECT_NE(rule.find("mode lambda = 2 is uncontrollable"), std::string::npos) << rule;
}

TEST(GainStabilizability, DefaultedGainSaysSo) {
  const Plant plant = make_plant(make(2, 2, {2, 0, 0, 0.5}), make(2, 1, {0, 1}));
  GainSpec gain = lqr(Matrix::Identity(2, 2), scalar(1));
  gain.defaulted = true;
  const std::string rule = expect_input_error(plant, gain, "plant", "(A, B) must be stabilizable");
  EXPECT_EQ(rule.rfind("default LQR gain (Q = I, R = I): ", 0), 0u) << rule;
}

TEST(GainStabilizability, ComplexModeIsNamed) {
  // A rotation by 0.5 rad scaled by 1.5 (eigenvalues 1.5 exp(+-0.5 i)) with no input reach.
  const double c = 1.5 * std::cos(0.5), s = 1.5 * std::sin(0.5);
  const Plant plant = make_plant(make(3, 3, {c, -s, 0, s, c, 0, 0, 0, 0.2}), make(3, 1, {0, 0, 1}));
  const std::string rule = expect_input_error(plant, lqr(Matrix::Identity(3, 3), scalar(1)),
                                              "plant", "is uncontrollable");
  EXPECT_NE(rule.find("i is uncontrollable"), std::string::npos) << rule;
}

}  // namespace
}  // namespace covop::design
