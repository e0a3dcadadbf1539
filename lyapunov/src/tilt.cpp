#include "covop/lyapunov/tilt.hpp"

#include <cmath>
#include <stdexcept>

#include "covop/lyapunov/markov.hpp"
#include "covop/lyapunov/paper.hpp"

namespace covop::lyapunov {

TiltedChain exponential_tilt(const SwitchChain& chain, const std::array<double, 2>& a) {
  if (!(a[0] > 0) || !(a[1] > 0)) throw std::invalid_argument("exponential_tilt: mode factors must be positive");
  // M = diag(a) T, a nonnegative 2x2 matrix; its Perron root and right vector in closed form.
  const double m00 = a[0] * chain.transition(0, 0), m01 = a[0] * chain.transition(0, 1);
  const double m10 = a[1] * chain.transition(1, 0), m11 = a[1] * chain.transition(1, 1);
  const double half_trace = 0.5 * (m00 + m11);
  const double rho = half_trace + std::sqrt(0.25 * (m00 - m11) * (m00 - m11) + m01 * m10);
  // (M - rho I) v = 0: v = (m01, rho - m00), or (rho - m11, m10) when the first row vanishes.
  std::array<double, 2> v = {m01, rho - m00};
  if (std::abs(v[0]) + std::abs(v[1]) <= 1e-300 || v[0] <= 0 || v[1] <= 0) v = {rho - m11, m10};
  if (!(v[0] > 0) || !(v[1] > 0)) v = {1.0, 1.0};  // reducible chain: no positive Perron vector
  TiltedChain t;
  t.rho = rho;
  t.v = v;
  auto tilted = [&](int i, int j) { return a[i] * chain.transition(i, j) * v[j] / (rho * v[i]); };
  t.chain.off_after_on = tilted(0, 1) / (tilted(0, 0) + tilted(0, 1));
  t.chain.off_after_off = tilted(1, 1) / (tilted(1, 0) + tilted(1, 1));
  t.chain.initial_off = 0.5;
  return t;
}

double fourth_moment_growth(const SwitchChain& chain, const std::array<double, 2>& a) {
  return exponential_tilt(chain, {a[0] * a[0], a[1] * a[1]}).rho;
}

ScalarModeModel scalar_mode_model(double alpha, double b, double l, double noise_variance,
                                  double initial_variance, double capacity_bits, double epsilon) {
  const double c = alpha - b * l;
  const bool finite = !std::isinf(capacity_bits);
  const double G = finite ? paper::quant_weight(b, l) : 0.0;
  const double eta_g = finite ? paper::eta(capacity_bits) * G : 0.0;
  ScalarModeModel m;
  m.a = {c * c + eta_g, alpha * alpha};
  m.b = {noise_variance + G * epsilon, noise_variance};
  m.s0 = initial_variance;
  return m;
}

VectorModeModel vector_mode_model(const Matrix& A, const Matrix& closed_loop, const Matrix& W,
                                  const Matrix& P0) {
  return VectorModeModel{{closed_loop, A}, W, P0};
}

std::vector<double> scalar_model_second_moment(const ScalarModeModel& model,
                                               const SwitchChain& chain, std::int64_t steps) {
  // q_j(k) = E[s_k 1{gamma_k = j}], pi_j(k) = P(gamma_k = j):
  // E s_{k+1} 1{gamma_{k+1} = j} = sum_i T_ij (a_i q_i(k) + b_i pi_i(k)); s_0 is independent of gamma_0.
  std::vector<double> out;
  out.reserve(steps + 1);
  std::array<double, 2> pi = {chain.initial(0), chain.initial(1)};
  std::array<double, 2> q = {pi[0] * model.s0, pi[1] * model.s0};
  out.push_back(model.s0);
  for (std::int64_t k = 0; k < steps; ++k) {
    std::array<double, 2> q_next{}, pi_next{};
    for (int j = 0; j < 2; ++j)
      for (int i = 0; i < 2; ++i) {
        q_next[j] += chain.transition(i, j) * (model.a[i] * q[i] + model.b[i] * pi[i]);
        pi_next[j] += chain.transition(i, j) * pi[i];
      }
    q = q_next;
    pi = pi_next;
    out.push_back(q[0] + q[1]);
  }
  return out;
}

std::vector<double> vector_model_second_moment(const VectorModeModel& model,
                                               const SwitchChain& chain, std::int64_t steps) {
  const MarkovOperator op(model.F[1], model.F[0], chain.off_after_on, 1.0 - chain.off_after_off);
  const std::vector<Matrix> P = markov_transient(op, model.W, model.P0, chain.initial_off, static_cast<int>(steps));
  std::vector<double> out;
  out.reserve(P.size());
  for (const Matrix& M : P) out.push_back(M.trace());
  return out;
}

}  // namespace covop::lyapunov
