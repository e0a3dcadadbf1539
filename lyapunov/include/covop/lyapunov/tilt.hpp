#pragma once
// Importance-sampling tilts and the exact mean of the per-mode models (issue 4). These
// need the analysis, so they live above core and are handed to core's estimators.
#include <array>
#include <optional>
#include <string>
#include <vector>

#include "covop/core/switch_estimators.hpp"
#include "covop/core/switching.hpp"

namespace covop::lyapunov {

/// Exponential tilt for the product prod_j a_{gamma_j} (DESIGN.md 2.5, issue 4):
/// T~_ij = a_i T_ij v_j / (rho v_i) with v the right Perron vector of diag(a) T and rho
/// its eigenvalue; the tilted chain starts in each state with probability 1/2. a_i >= 0;
/// with a mode factor a_i = 0 (deadbeat at infinite capacity) v_i = 0 and the tilted chain
/// never enters that mode (every product through it is 0, so the estimator stays unbiased).
struct TiltedChain {
  SwitchChain chain;
  double rho = 0;
  std::array<double, 2> v{};
};
TiltedChain exponential_tilt(const SwitchChain& chain, const std::array<double, 2>& a);

/// rho(diag(a^2) T): the growth rate of E[prod a_{gamma_j}^2] — the stationary second
/// moment of the Kesten recursion s+ = a s + b (i.e. E sigma^4, and E x^4 = 3 E sigma^4
/// for the Gaussian loop) is finite iff it is < 1. When it is >= 1 a plain mean of x^2
/// or of sigma^2_{k|gamma} has no finite variance and its confidence interval is void.
double fourth_moment_growth(const SwitchChain& chain, const std::array<double, 2>& a);

/// Kesten tail index kappa of the scalar loop under a switch chain: the positive root of
/// rho(diag(a_i^(kappa/2)) T) = 1, a_i = xi_i^2 the modes' one-step second-moment factors
/// (for i.i.d. switches this is p |alpha|^kappa + (1-p) |c|^kappa = 1). nullopt when the
/// loop is not almost surely stable (no root) or no mode expands (no heavy tail).
std::optional<double> markov_tail_index(const SwitchChain& chain, const std::array<double, 2>& a);

/// The scalar loop's per-mode model: ON a = (alpha - b l)^2 + eta G, b = sigma_w^2 + G eps;
/// OFF a = alpha^2, b = sigma_w^2 (eta = 2 pi e / 2^(2C), G = b^2 l^2 / 12; at infinite
/// capacity eta = G = 0, exact). The paper's Lemmas 2-3 / 11-12 model otherwise.
ScalarModeModel scalar_mode_model(double alpha, double b, double l, double noise_variance,
                                  double initial_variance, double capacity_bits, double epsilon);
/// F_ON = A - BL, F_OFF = A, W, P0; at finite capacity also the paper's Algorithm 2 step
/// recursion and the quantization noise B L (Delta^2 / 12) L^T B^T (the paper's model);
/// at infinite capacity exact.
VectorModeModel vector_mode_model(const Matrix& A, const Matrix& B, const Matrix& L,
                                  const Matrix& W, const Matrix& P0, double capacity_bits,
                                  double epsilon);

/// E s_k of the scalar model for k = 0..steps (mode-coupled recursion; exact for the model).
std::vector<double> scalar_model_second_moment(const ScalarModeModel& model,
                                               const SwitchChain& chain, std::int64_t steps);
/// E trace P_k of the vector model for k = 0..steps: the mode-coupled recursion of
/// (E[P 1{gamma = j}], E[Delta^2 1{gamma = j}]) — exact for the model.
std::vector<double> vector_model_second_moment(const VectorModeModel& model,
                                               const SwitchChain& chain, std::int64_t steps);

}  // namespace covop::lyapunov
