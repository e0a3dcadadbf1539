// The fixed-gain output-feedback loop as a jump system (core/network.hpp, OutputFeedback):
// against an independent dense computation in the coordinates (x, e), e = x - xb, written
// here from the filter's definitions, and the reduction C = I, V -> 0, K = I to the
// state-feedback loop whose sensor link predicts.
#include <gtest/gtest.h>

#include <cmath>
#include <unsupported/Eigen/KroneckerProduct>

#include "covop/core/linalg.hpp"
#include "covop/core/network.hpp"
#include "covop/design/dare.hpp"
#include "covop/lyapunov/jump.hpp"
#include "support/tolerances.hpp"

namespace covop::lyapunov {
namespace {

using covop::testing::kAgreement;
using covop::testing::kAugmentedStateAgreement;
using covop::testing::kBisectionReference;
using covop::testing::kEquivalentModels;
using covop::testing::kJumpTransientConverged;

/// The pendulum of examples/pendulum-2x2.json, measured through its position.
struct Rig {
  Matrix A = (Matrix(2, 2) << 1.2, 1.0, 0.0, 1.1).finished();
  Matrix B = (Matrix(2, 1) << 0.0, 1.0).finished();
  Matrix C = (Matrix(1, 2) << 1.0, 0.0).finished();
  Matrix W = Matrix::Identity(2, 2);
  Matrix V = Matrix::Constant(1, 1, 0.1);
  Matrix L = design::dare(A, B, Matrix::Identity(2, 2), Matrix::Identity(1, 1)).L;
  Matrix K = (Matrix(2, 1) << 0.8, 0.4).finished();  // a fixed corrector gain, A(I - KC) Schur
};

Network sensor_losses(double p) {
  Network net;
  net.sensor = {SwitchProcess::bernoulli(p), OnLoss::kZero};
  net.actuator = {SwitchProcess::bernoulli(0), OnLoss::kZero};
  return net;
}

/// The loop in (x, e) with i.i.d. sensor arrivals gamma (probability 1 - p), a lossless
/// actuator: x^ = x - e + gamma K (C e + v), u = -L x^,
///   x+ = (A - BL) x + BL (I - gamma KC) e - gamma BLK v + w,
///   e+ = A (I - gamma KC) e - gamma A K v + w.
struct Dense {
  double rho = 0;
  Matrix state;  ///< lim E[x x^T]
  double cost = 0;  ///< lim E[x^T x + u^T u]
};
Dense dense(const Rig& r, double p) {
  const int n = 2, N = 4;
  const Matrix I = Matrix::Identity(n, n);
  Matrix T = Matrix::Zero(N * N, N * N), forcing = Matrix::Zero(N, N);
  std::vector<std::pair<double, Matrix>> M;  // (probability, u's row on (x, e))
  double input_noise = 0;
  for (const int gamma : {1, 0}) {
    const double pr = gamma ? 1 - p : p;
    const Matrix KC = gamma * r.K * r.C;
    Matrix F = Matrix::Zero(N, N), G = Matrix::Zero(N, n + 1);
    F.topLeftCorner(n, n) = r.A - r.B * r.L;
    F.topRightCorner(n, n) = r.B * r.L * (I - KC);
    F.bottomRightCorner(n, n) = r.A * (I - KC);
    G.topLeftCorner(n, n) = I;
    G.bottomLeftCorner(n, n) = I;
    G.topRightCorner(n, 1) = -gamma * r.B * r.L * r.K;
    G.bottomRightCorner(n, 1) = -gamma * r.A * r.K;
    Matrix S = Matrix::Zero(n + 1, n + 1);
    S.topLeftCorner(n, n) = r.W;
    S(n, n) = r.V(0, 0);
    T += pr * Matrix(Eigen::kroneckerProduct(F, F));
    forcing += pr * G * S * G.transpose();
    Matrix row(1, N);
    row << -r.L, r.L * (I - KC);
    M.emplace_back(pr, row);
    input_noise += pr * gamma * (r.L * r.K * r.V * r.K.transpose() * r.L.transpose())(0, 0);
  }
  Dense out;
  out.rho = covop::spectral_radius(T);
  const Eigen::Map<const Vector> f(forcing.data(), N * N);
  const Vector x = (Matrix::Identity(N * N, N * N) - T).partialPivLu().solve(Vector(f));
  const Matrix X = Eigen::Map<const Matrix>(x.data(), N, N);
  out.state = X.topLeftCorner(n, n);
  out.cost = out.state.trace() + input_noise;
  for (const auto& [pr, row] : M) out.cost += pr * (row * X * row.transpose())(0, 0);
  return out;
}

TEST(OutputFeedback, MatchesTheDenseLoopInStateAndErrorCoordinates) {
  const Rig r;
  const OutputFeedback f{r.C, r.K, r.V};
  for (const double p : {0.0, 0.1, 0.3}) {
    const JumpSystem system = build_jump_system(r.A, r.B, r.L, r.W, sensor_losses(p), f);
    ASSERT_EQ(system.N(), 4);  // z = [x; xb]
    const Dense d = dense(r, p);
    const JumpSteadyState steady = jump_steady_state(system);
    ASSERT_TRUE(steady.summary.converged()) << steady.summary.message;
    // (At p = 0 the radius is a double eigenvalue, resolved by Arnoldi to ~1e-11.)
    EXPECT_NEAR(steady.spectral_radius.value, d.rho, kAgreement * d.rho) << p;
    EXPECT_LE((steady.state - d.state).norm(), kAgreement * d.state.norm()) << p;
    const std::optional<double> cost = jump_lq_cost(system, steady, Matrix::Identity(2, 2), Matrix::Identity(1, 1));
    ASSERT_TRUE(cost.has_value());
    EXPECT_NEAR(*cost, d.cost, kAgreement * d.cost) << p;
    // The exact transient converges to the same steady state.
    const std::vector<double> traces = jump_transient_trace(system, Matrix::Identity(2, 2), 400);
    EXPECT_NEAR(traces.back(), d.state.trace(), kJumpTransientConverged * d.state.trace()) << p;
  }
  // The critical loss probability along the sensor's p against a bisection on the dense rho.
  double lo = 0, hi = 1;
  for (int i = 0; i < 60; ++i) (dense(r, 0.5 * (lo + hi)).rho < 1 ? lo : hi) = 0.5 * (lo + hi);
  const JumpCritical c = jump_critical_parameter(
      [&](double t) { return build_jump_system(r.A, r.B, r.L, r.W, sensor_losses(t), f, true); });
  EXPECT_NEAR(c.critical, 0.5 * (lo + hi), kBisectionReference);
}

// C = I, V -> 0 and K = I: the estimate is x itself when y arrives and the prediction
// otherwise, which is the state-feedback loop whose sensor link predicts (TCP-like and
// UDP-like, with actuator losses and hold).
TEST(OutputFeedback, ReducesToTheSensorPredictPolicy) {
  const Rig r;
  const Matrix I = Matrix::Identity(2, 2);
  for (const bool acknowledged : {true, false}) {
    Network net;
    net.sensor = {SwitchProcess::markov(0.05, 0.8), OnLoss::kPredict};
    net.actuator = {SwitchProcess::bernoulli(0.05), OnLoss::kHold};
    net.acknowledged = acknowledged;
    const JumpSystem state = build_jump_system(r.A, r.B, r.L, r.W, net);
    const JumpSystem output = build_jump_system(r.A, r.B, r.L, r.W, net, OutputFeedback{I, I, 1e-12 * I});
    const JumpSteadyState a = jump_steady_state(state), b = jump_steady_state(output);
    ASSERT_TRUE(a.summary.converged()) << a.summary.brief();
    ASSERT_TRUE(b.summary.converged()) << b.summary.brief();
    // The same modes on the same augmented state: rho and E[x x^T] agree to V's size.
    EXPECT_NEAR(a.spectral_radius.value, b.spectral_radius.value, kEquivalentModels) << acknowledged;
    EXPECT_LE((a.state - b.state).norm(), kAugmentedStateAgreement * a.state.norm()) << acknowledged;
  }
}

}  // namespace
}  // namespace covop::lyapunov
