// Tests for design/network_design.hpp: the exact network LQ cost and critical value with
// their analytic gradients (against central finite differences of the exact values), and
// the designs against independent results: the DARE and modified Riccati gains where the
// network is the paper's loop, public critical values of the pendulum, and the TCP-like
// separation limit 1/rho(A)^2.
#include <gtest/gtest.h>

#include <cmath>

#include "covop/core/linalg.hpp"
#include "covop/design/dare.hpp"
#include "covop/design/network_design.hpp"
#include "covop/design/nlopt_driver.hpp"
#include "covop/design/riccati.hpp"
#include "covop/lyapunov/jump.hpp"
#include "support/tolerances.hpp"

namespace covop::design {
namespace {

using covop::testing::kAgreement;
using covop::testing::kConstraintSlack;
using covop::testing::kFiniteDifferenceCost;
using covop::testing::kFiniteDifferenceCritical;
using covop::testing::kNetworkCostBoundSlack;
using covop::testing::kOptimalGain;
using covop::testing::kOptimalityMargin;
using covop::testing::kOptimizerConvergence;
using covop::testing::kQuotedIterative;
using covop::testing::kQuotedLqCostRelative;
using covop::testing::kRecomputed;

double relative(double a, double b) { return std::abs(a - b) / std::max(std::abs(b), 1e-300); }

/// The pendulum of examples/pendulum-2x2.json: A = [[1.2, 1], [0, 1.1]], B = [0; 1], W = I.
NetworkDesignProblem pendulum(const LinkSpec& sensor, const LinkSpec& actuator, bool acknowledged = true) {
  NetworkDesignProblem p;
  p.A = (Matrix(2, 2) << 1.2, 1.0, 0.0, 1.1).finished();
  p.B = (Matrix(2, 1) << 0.0, 1.0).finished();
  p.W = Matrix::Identity(2, 2);
  p.Q = Matrix::Identity(2, 2);
  p.R = Matrix::Identity(1, 1);
  p.network.sensor = sensor;
  p.network.actuator = actuator;
  p.network.acknowledged = acknowledged;
  return p;
}

LinkSpec link(const std::string& model, double p, OnLoss policy, double q = 0) {
  LinkSpec l;
  l.loss.model = loss_model_from_string(model, "model");
  l.loss.p = p;
  l.loss.q = q;
  l.on_loss = policy;
  return l;
}

Matrix lqr_gain(const NetworkDesignProblem& p) { return dare(p.A, p.B, p.Q, p.R).L; }

// dJ/dL by the adjoint against central differences of the exact cost, for every policy and
// for i.i.d. (Bernoulli) and Markov losses (the dense mode-coupled adjoint).
TEST(NetworkDesign, CostGradientMatchesFiniteDifferences) {
  struct Case {
    LinkSpec sensor, actuator;
    bool acknowledged;
  };
  const std::vector<Case> cases = {
      {link("bernoulli", 0.1, OnLoss::kZero), link("bernoulli", 0.05, OnLoss::kHold), true},
      {link("bernoulli", 0.1, OnLoss::kHold), link("bernoulli", 0.05, OnLoss::kZero), true},
      {link("bernoulli", 0.1, OnLoss::kPredict), link("bernoulli", 0.05, OnLoss::kHold), true},
      {link("bernoulli", 0.1, OnLoss::kPredict), link("bernoulli", 0.05, OnLoss::kZero), false},
      {link("markov", 0.05, OnLoss::kZero, 0.6), link("bernoulli", 0.05, OnLoss::kHold), true},
      {link("markov", 0.02, OnLoss::kHold, 0.8), link("markov", 0.02, OnLoss::kZero, 0.8), true},
  };
  for (std::size_t c = 0; c < cases.size(); ++c) {
    const NetworkDesignProblem p = pendulum(cases[c].sensor, cases[c].actuator, cases[c].acknowledged);
    const Matrix L = lqr_gain(p) * 0.9;  // not a stationary point
    const NetworkCost exact = network_lq_cost(p, L, true);
    ASSERT_TRUE(exact.cost.has_value()) << c << ": rho " << exact.rho;
    ASSERT_EQ(exact.gradient.size(), L.size()) << c;
    const ScalarFunction J = [&](const Vector& x, Vector*) {
      return network_lq_cost(p, Eigen::Map<const Matrix>(x.data(), 1, 2)).cost.value();
    };
    const Vector numeric = finite_difference_gradient(J, Eigen::Map<const Vector>(L.data(), 2), 1e-6);
    const Vector analytic = Eigen::Map<const Vector>(exact.gradient.data(), 2);
    EXPECT_LE((analytic - numeric).norm() / numeric.norm(), kFiniteDifferenceCost) << c << ": " << analytic.transpose() << " vs "
                                                                   << numeric.transpose();
  }
}

// dt*/dL by the implicit function theorem on the Perron pair, against central differences
// of the exact critical value: along the actuator's p (i.i.d. modes) and along the sensor's
// Markov p (mode-coupled).
TEST(NetworkDesign, CriticalGradientMatchesFiniteDifferences) {
  NetworkDesignProblem iid = pendulum(link("bernoulli", 0.0, OnLoss::kZero), link("bernoulli", 0.05, OnLoss::kHold));
  iid.along = "network.actuator.loss.p";
  NetworkDesignProblem markov = pendulum(link("markov", 0.05, OnLoss::kZero, 0.6), link("bernoulli", 0.02, OnLoss::kHold));
  markov.along = "network.sensor.loss.p";
  for (const NetworkDesignProblem* p : {&iid, &markov}) {
    const Matrix L = lqr_gain(*p);
    const NetworkCritical exact = network_critical_with_gradient(*p, L, true);
    ASSERT_TRUE(exact.certified) << p->along;
    ASSERT_GT(exact.critical, 0);
    ASSERT_LT(exact.critical, 1);
    ASSERT_EQ(exact.gradient.size(), L.size()) << p->along;
    const ScalarFunction t = [&](const Vector& x, Vector*) {
      return network_critical_with_gradient(*p, Eigen::Map<const Matrix>(x.data(), 1, 2)).critical;
    };
    const Vector numeric = finite_difference_gradient(t, Eigen::Map<const Vector>(L.data(), 2), 1e-6);
    const Vector analytic = Eigen::Map<const Vector>(exact.gradient.data(), 2);
    EXPECT_LE((analytic - numeric).norm() / numeric.norm(), kFiniteDifferenceCritical) << p->along << ": " << analytic.transpose()
                                                                   << " vs " << numeric.transpose();
  }
}

// Without losses the network's cheapest gain is the DARE gain, with cost trace(S W)
// (10.504579508143 for the pendulum); with Bernoulli sensor losses and zero input it is the
// modified Riccati gain (the paper's loop: intermittent_lqr). Both optimisations start away
// from the optimum (the spec gain 1.3 L_lqr) and must reach it.
TEST(NetworkDesign, LqrIsTheRiccatiGainWhereTheNetworkIsThePapersLoop) {
  DesignOptions options;
  options.objective = DesignObjective::kLqr;
  {
    NetworkDesignProblem p = pendulum(link("bernoulli", 0.0, OnLoss::kZero), link("bernoulli", 0.0, OnLoss::kHold));
    const DareResult d = dare(p.A, p.B, p.Q, p.R);
    p.spec_gain = 1.3 * d.L;
    const DesignResult r = design_network_gain(p, options);
    ASSERT_TRUE(r.found) << r.summary.message;
    EXPECT_LE((r.L - d.L).norm() / d.L.norm(), kOptimalGain) << r.L;
    ASSERT_TRUE(r.lq_cost.has_value());
    EXPECT_LE(relative(*r.lq_cost, (d.S * p.W).trace()), kAgreement);
    EXPECT_LE(relative(*r.lq_cost, 10.504579508143), kQuotedLqCostRelative);
    for (const DesignStart& s : r.summary.starts) EXPECT_LE(relative(s.final_value, *r.lq_cost), kOptimizerConvergence) << s.name;
  }
  {
    NetworkDesignProblem p = pendulum(link("bernoulli", 0.2, OnLoss::kZero), link("bernoulli", 0.0, OnLoss::kZero));
    const IntermittentLqResult riccati = intermittent_lqr(p.A, p.B, p.Q, p.R, p.W, LossSpec::bernoulli(0.2));
    ASSERT_TRUE(riccati.summary.converged());
    p.spec_gain = 1.3 * riccati.L;
    const DesignResult r = design_network_gain(p, options);
    ASSERT_TRUE(r.found) << r.summary.message;
    EXPECT_LE((r.L - riccati.L).norm() / riccati.L.norm(), kOptimalGain) << r.L << " vs " << riccati.L;
    ASSERT_TRUE(r.lq_cost.has_value() && riccati.cost.has_value());
    EXPECT_LE(relative(*r.lq_cost, *riccati.cost), kOptimizerConvergence);
  }
}

// The pendulum with Bernoulli losses on the actuator link and hold: the LQR gain tolerates
// p* = 0.151276420593 (public value). The most tolerant usable gain tolerates more, stays
// below the limit 1/rho(A)^2 = 1/1.44, meets its constraints, and its reported t* is the
// exact critical value of the returned gain.
TEST(NetworkDesign, MaxLossToleranceRaisesTheActuatorCriticalValue) {
  NetworkDesignProblem p = pendulum(link("bernoulli", 0.0, OnLoss::kZero), link("bernoulli", 0.05, OnLoss::kHold));
  p.along = "network.actuator.loss.p";
  const double lqr = network_critical_with_gradient(p, lqr_gain(p)).critical;
  ASSERT_LE(relative(lqr, 0.151276420593), kQuotedIterative);
  DesignOptions options;
  options.objective = DesignObjective::kMaxLossTolerance;
  const DesignResult r = design_network_gain(p, options);
  ASSERT_TRUE(r.found) << r.summary.message;
  ASSERT_TRUE(r.critical_p_exact.has_value());
  EXPECT_GT(*r.critical_p_exact, lqr * 1.05);
  ASSERT_TRUE(r.supremum.has_value());
  EXPECT_DOUBLE_EQ(*r.supremum, 1 / 1.44);
  EXPECT_LE(*r.critical_p_exact, *r.supremum);
  EXPECT_LE(relative(*r.critical_p_exact, network_critical_with_gradient(p, r.L).critical), kRecomputed);
  ASSERT_TRUE(r.constraints.has_value());
  EXPECT_LE(r.closed_loop_spectral_radius, 1 - r.constraints->margin + kConstraintSlack);
  ASSERT_TRUE(r.lq_cost.has_value());
  EXPECT_LE(*r.lq_cost, r.constraints->cost_factor * r.constraints->reference_cost * (1 + kNetworkCostBoundSlack));
}

// TCP-like prediction with a lossless actuator: the estimation error evolves as
// e+ = A e when the sensor's packet is lost and is reset when it arrives, independently of
// L (separation), so t* = 1/rho(A)^2 along the sensor's p for every stabilising gain and
// the design reaches the limit exactly.
TEST(NetworkDesign, PredictWithAcknowledgementsReachesTheLimit) {
  NetworkDesignProblem p = pendulum(link("bernoulli", 0.1, OnLoss::kPredict), link("bernoulli", 0.0, OnLoss::kZero));
  p.along = "network.sensor.loss.p";
  DesignOptions options;
  options.objective = DesignObjective::kMaxLossTolerance;
  const DesignResult r = design_network_gain(p, options);
  ASSERT_TRUE(r.found) << r.summary.message;
  ASSERT_TRUE(r.critical_p_exact.has_value() && r.supremum.has_value());
  EXPECT_LE(relative(*r.critical_p_exact, 1 / 1.44), kOptimizerConvergence);
  ASSERT_TRUE(r.supremum_fraction.has_value());
  EXPECT_GE(*r.supremum_fraction, 1 - kOptimizerConvergence);
}

// The cheapest gain that tolerates t* >= 0.2 along the actuator's p (the LQR gain: 0.1513):
// the constraint holds at the result, and the cost is at least the unconstrained optimum's.
TEST(NetworkDesign, MinCostAtLossMeetsTheRequirement) {
  NetworkDesignProblem p = pendulum(link("bernoulli", 0.0, OnLoss::kZero), link("bernoulli", 0.05, OnLoss::kHold));
  p.along = "network.actuator.loss.p";
  DesignOptions lqr;
  lqr.objective = DesignObjective::kLqr;
  const DesignResult cheapest = design_network_gain(p, lqr);
  ASSERT_TRUE(cheapest.found && cheapest.lq_cost);
  DesignOptions options;
  options.objective = DesignObjective::kMinCostAtLoss;
  options.p_required = 0.2;
  const DesignResult r = design_network_gain(p, options);
  ASSERT_TRUE(r.found) << r.summary.message;
  ASSERT_TRUE(r.critical_p_exact && r.lq_cost);
  EXPECT_GE(*r.critical_p_exact, 0.2 - kConstraintSlack);
  EXPECT_GE(*r.lq_cost, *cheapest.lq_cost * (1 - kOptimalityMargin));
  // A requirement above the limit 1/rho(A)^2 is refused as infeasible.
  options.p_required = 0.7;
  const DesignResult none = design_network_gain(p, options);
  EXPECT_FALSE(none.found);
  EXPECT_EQ(none.summary.termination, Termination::kNoSolution);
}

}  // namespace
}  // namespace covop::design
