// Hard inputs through the `covop` executable: LQR weights at any scale (refused only when
// genuinely indefinite, singular or undetectable), dense systems that are ill-conditioned
// but not singular, and rank-deficient steady states. Exit codes and the reported answers
// are the point; every expected number is a closed form stated next to it.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "apps/cli_runner.hpp"
#include "support/tolerances.hpp"

using covop::testing::kClosedForm;
using covop::testing::kQuoted12Digits;

namespace covop {
namespace {

using nlohmann::json;
using cli_test::CliFixture;
using cli_test::Near;
using cli_test::NearMatrix;
using cli_test::RunResult;
using covop::testing::kAgreement;
using covop::testing::kExpensiveControlLimit;
using covop::testing::kSplittingIteration;

constexpr double kEps = std::numeric_limits<double>::epsilon();

/// The pendulum example's plant (A = [[1.2, 1], [0, 1.1]], B = [0; 1], W = I) with the
/// given LQR weights and Bernoulli p = 0.1.
std::string PendulumWithWeights(const std::string& Q, const std::string& R, const std::string& B = "[[0], [1]]") {
  return R"({"plant": {"A": [[1.2, 1.0], [0.0, 1.1]], "B": )" + B +
         R"(, "W": [[1, 0], [0, 1]]}, "gain": {"lqr": {"Q": )" + Q + R"(, "R": )" + R +
         R"(}}, "loss": {"model": "bernoulli", "p": 0.1}})";
}

// ---- LQR weights at any scale ------------------------------------------------------------

class CliHardScale : public CliFixture {};

TEST_F(CliHardScale, WeightsScaledTogetherGiveThePendulumGain) {
  // Q = 1e-12 I, R = 1e-12 is the pendulum's Q = I, R = 1 in other units: the same gain,
  // L = [0.669990468761, 1.497029855453] (the pendulum reference), and the same analysis.
  // It was refused ("(Q, A) not detectable: mode 1.2 unobservable").
  const std::string spec = WriteSpec("tiny.json", PendulumWithWeights("[[1e-12, 0], [0, 1e-12]]", "[[1e-12]]"));
  const json j = RunJson({"analyze", spec, "--json"});
  ASSERT_TRUE(j.is_object());
  EXPECT_TRUE(NearMatrix(j["gain"]["L"], {{0.669990468761, 1.497029855453}}, kQuoted12Digits));
  EXPECT_EQ(j["bernoulli"]["mean_square_stable"], true);
}

TEST_F(CliHardScale, TinyInputWeightIsAccepted) {
  // R = 1e-13 (was refused as "not positive definite (smallest eigenvalue 1e-13)").
  // Nearly free input: the gain approaches the deadbeat one, which places both closed-loop
  // eigenvalues at 0 (A - B L nilpotent), so rho(A - B L) is small; the exact value is
  // not the point here, the exit code and a stabilizing gain are.
  const std::string spec = WriteSpec("cheap.json", PendulumWithWeights("[[1, 0], [0, 1]]", "[[1e-13]]"));
  const json j = RunJson({"analyze", spec, "--json"});
  ASSERT_TRUE(j.is_object());
  ASSERT_TRUE(j["norms"]["closed_loop_spectral_radius"].is_number());
  EXPECT_LT(j["norms"]["closed_loop_spectral_radius"].get<double>(), 1.0);
}

TEST_F(CliHardScale, TinyStateWeightIsDetectable) {
  // Q = 1e-12 I, R = 1: detectable as Q = I is (was refused: "mode 1.2 unobservable").
  // As Q / R -> 0 the closed-loop poles tend to the unstable eigenvalues reflected into
  // the disc (symmetric root locus): rho(A - B L) -> 1 / 1.1. The distance is of order
  // Q / R times the poles' sensitivity (measured 1.5e-10); 1e-9 holds it.
  const std::string spec = WriteSpec("expensive.json", PendulumWithWeights("[[1e-12, 0], [0, 1e-12]]", "[[1]]"));
  const json j = RunJson({"analyze", spec, "--json"});
  ASSERT_TRUE(j.is_object());
  EXPECT_TRUE(Near(j["norms"]["closed_loop_spectral_radius"], 1 / 1.1, kExpensiveControlLimit));
}

TEST_F(CliHardScale, IllConditionedInputWeightIsAccepted) {
  // Two inputs (B = I), R = diag(1e6, 1e-7): positive definite with condition 1e13 (was
  // refused above 4.5e12).
  const std::string spec = WriteSpec(
      "two.json", PendulumWithWeights("[[1, 0], [0, 1]]", "[[1e6, 0], [0, 1e-7]]", "[[1, 0], [0, 1]]"));
  const json j = RunJson({"analyze", spec, "--json"});
  ASSERT_TRUE(j.is_object());
  EXPECT_EQ(j["gain"]["lqr"]["summary"]["termination"], "converged") << j["gain"].dump();
}

TEST_F(CliHardScale, SingularOrUndetectableWeightsAreStillRefused) {
  struct Case {
    std::string name, spec, field;
  };
  const std::vector<Case> cases = {
      // [[1, 1], [1, 1]] has eigenvalues {0, 2}: singular at any scale.
      {"singular R", PendulumWithWeights("[[1, 0], [0, 1]]", "[[1e-13, 1e-13], [1e-13, 1e-13]]", "[[1, 0], [0, 1]]"),
       "gain.lqr.R"},
      // Not symmetric at any scale.
      {"unsymmetric R", PendulumWithWeights("[[1, 0], [0, 1]]", "[[1e-13, 1e-13], [0, 1e-13]]", "[[1, 0], [0, 1]]"),
       "gain.lqr.R"},
      // Indefinite: eigenvalues {-1e-12, 3e-12}.
      {"indefinite Q", PendulumWithWeights("[[1e-12, 2e-12], [2e-12, 1e-12]]", "[[1]]"), "gain.lqr.Q"},
  };
  for (const Case& c : cases) {
    const RunResult r = Run({"analyze", WriteSpec("spec.json", c.spec)});
    EXPECT_EQ(r.exit_code, 2) << c.name << "\n" << r.err;
    EXPECT_NE(r.err.find("covop: " + c.field + ": "), std::string::npos) << c.name << "\n" << r.err;
  }
  // Q = 1e-12 diag(0, 1) does not see the unstable mode 2 of A = diag(2, 0.5), whatever
  // the scale.
  const RunResult undetectable = Run(
      {"analyze",
       WriteSpec("undetectable.json",
                 R"({"plant": {"A": [[2, 0], [0, 0.5]], "B": [[1], [0]]}, "gain": {"lqr": {"Q": [[0, 0], [0, 1e-12]], "R": 1e-12}}})")});
  EXPECT_EQ(undetectable.exit_code, 2) << undetectable.err;
  EXPECT_NE(undetectable.err.find("covop: gain.lqr.Q: "), std::string::npos) << undetectable.err;
  EXPECT_NE(undetectable.err.find("detectable"), std::string::npos) << undetectable.err;
}

// ---- ill-conditioned, not singular ---------------------------------------------------------

class CliHardDense : public CliFixture {};

TEST_F(CliHardDense, NilpotentPlantAnalyzes) {
  // A = [[0, 1e4], [0, 0]], B = [0; 1], Q = I, R = 1. The LQR gain is L = 0: with S =
  // diag(1, 1e8 + 1) (x1 costs 1, x2 costs 1 + 1e8 through x1' = 1e4 x2), B^T S A =
  // [0, 1e8 + 1] A = 0. So A - B L = A, A^2 = 0, and for every p the steady state is
  // P = W + A W A^T = diag(1e8 + 1, 1). The dense n(n+1)/2 system is ill-conditioned
  // (reciprocal condition ~1e-16); analyze must still exit 0 with this steady state.
  const std::string spec = WriteSpec(
      "nilpotent.json",
      R"({"plant": {"A": [[0, 1e4], [0, 0]], "B": [[0], [1]], "W": [[1, 0], [0, 1]]}, "gain": {"lqr": {"Q": [[1, 0], [0, 1]], "R": [[1]]}}, "loss": {"model": "bernoulli", "p": 0.1}})");
  for (const std::string p : {"0.1", "0.5"}) {
    const json j = RunJson({"analyze", spec, "--p", p, "--json"});
    ASSERT_TRUE(j.is_object()) << "p = " << p;
    EXPECT_TRUE(NearMatrix(j["gain"]["L"], {{0, 0}}, kClosedForm));
    const json& b = j["bernoulli"];
    EXPECT_EQ(b["mean_square_stable"], true);
    EXPECT_TRUE(NearMatrix(b["steady_state_covariance"], {{1e8 + 1, 0}, {0, 1}}, kClosedForm)) << b.dump();
    EXPECT_EQ(b["steady_state_summary"]["termination"], "converged") << b["steady_state_summary"].dump();
  }
  const RunResult text = Run({"analyze", spec});
  EXPECT_EQ(text.exit_code, 0) << text.err;
}

TEST_F(CliHardDense, NonNormalSteinEquationHasASteadyState) {
  // A = G = [[0.9, 1e4], [0, 0.9]] (L = 0): T_p(P) = G P G^T for every p, rho = 0.81 (was
  // reported "I - T_p is singular", no P). Closed form (G = 0.9 I + N): P22 = 1 / 0.19,
  // P12 = 1e4 * 0.9 / 0.19^2, P11 = 1 / 0.19 + 1e8 * 1.81 / 0.19^3; 1e-10 relative
  // (the closed form is a few roundings, the solve's error measured below 1e-13).
  const std::string spec = WriteSpec(
      "jordan.json",
      R"({"plant": {"A": [[0.9, 1e4], [0, 0.9]], "B": [[0], [1]], "W": [[1, 0], [0, 1]]}, "gain": {"L": [[0, 0]]}, "loss": {"model": "bernoulli", "p": 0.3}})");
  const double p11 = 1 / 0.19 + 1e8 * 1.81 / std::pow(0.19, 3), p12 = 1e4 * 0.9 / (0.19 * 0.19);
  for (const std::string method : {"auto", "kronecker", "splitting"}) {
    const json j = RunJson({"lyapunov", spec, "--method", method, "--json"});
    ASSERT_TRUE(j.is_object()) << method;
    EXPECT_EQ(j["mean_square_stable"], true);
    EXPECT_TRUE(NearMatrix(j["P"], {{p11, p12}, {p12, 1 / 0.19}}, kAgreement)) << method << ": " << j.dump();
    EXPECT_EQ(j["summary"]["termination"], "converged") << method;
  }
  // GMRES cannot resolve this one (its operator's products are 1e8 times the answer's
  // small entries): it must fail honestly, never claim instability next to rho = 0.81.
  const json krylov = RunJson({"lyapunov", spec, "--method", "krylov", "--json"});
  ASSERT_TRUE(krylov.is_object());
  EXPECT_EQ(krylov["mean_square_stable"], true);
  EXPECT_EQ(krylov["summary"]["message"].get<std::string>().find(">= 1"), std::string::npos)
      << krylov["summary"].dump();
}

// ---- rank-deficient steady states ----------------------------------------------------------

class CliHardSingular : public CliFixture {};

TEST_F(CliHardSingular, RankOneSteadyStateIsReturned) {
  // A = G = diag(0.5, 0.3) (L = 0), W = e1 e1^T: P = e1 e1^T / (1 - 0.25) = diag(4/3, 0),
  // rank 1, for every p and every method (was P: null with "not PSD: rho(T_p) >= 1" next
  // to mean_square_stable: true).
  const std::string spec = WriteSpec(
      "rank1.json",
      R"({"plant": {"A": [[0.5, 0], [0, 0.3]], "B": [[0], [1]], "W": [[1, 0], [0, 0]]}, "gain": {"L": [[0, 0]]}, "loss": {"model": "bernoulli", "p": 0.5}})");
  for (const std::string method : {"auto", "kronecker", "splitting", "krylov"}) {
    const json j = RunJson({"lyapunov", spec, "--method", method, "--json"});
    ASSERT_TRUE(j.is_object()) << method;
    EXPECT_EQ(j["mean_square_stable"], true);
    // The splitting stops at a 1e-14 residual: 1e-12 covers its iteration error.
    EXPECT_TRUE(NearMatrix(j["P"], {{4.0 / 3.0, 0}, {0, 0}}, kSplittingIteration)) << method << ": " << j.dump();
    EXPECT_EQ(j["summary"]["termination"], "converged") << method;
    EXPECT_EQ(j["summary"]["message"].get<std::string>().find(">= 1"), std::string::npos) << method;
  }
  // analyze reports the same steady state.
  const json a = RunJson({"analyze", spec, "--json"});
  ASSERT_TRUE(a.is_object());
  EXPECT_TRUE(NearMatrix(a["bernoulli"]["steady_state_covariance"], {{4.0 / 3.0, 0}, {0, 0}}, kClosedForm));
}

}  // namespace
}  // namespace covop
