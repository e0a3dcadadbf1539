#pragma once
// Importance-sampling tilts and the exact mean of the per-mode models. These
// need the analysis, so they live above core and are handed to core's estimators.
#include <array>
#include <optional>
#include <string>
#include <vector>

#include "covop/core/network.hpp"
#include "covop/core/switch_estimators.hpp"
#include "covop/core/switching.hpp"

namespace covop::lyapunov {

/// Exponential tilt for the product prod_j a_{gamma_j} (docs/theory.md §2.5):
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

/// rho(diag(a) T): the growth rate of E[prod_j a_{gamma_j}], i.e. the spectral radius of the
/// two-mode scalar recursion s+ = a_i s + b_i (E[s_{k+1} 1{j}] = sum_i T_ij a_i E[s_k 1{i}]).
double product_growth(const SwitchChain& chain, const std::array<double, 2>& a);

/// rho(diag(a^2) T): the growth rate of E[prod a_{gamma_j}^2] — the stationary second
/// moment of the Kesten recursion s+ = a s + b (i.e. E sigma^4, and E x^4 = 3 E sigma^4
/// for the Gaussian loop) is finite iff it is < 1. When it is >= 1 a plain mean of x^2
/// or of sigma^2_{k|gamma} has no finite variance and its confidence interval is void.
double fourth_moment_growth(const SwitchChain& chain, const std::array<double, 2>& a);

/// The value tilt of the vector importance estimator (core ValueTilt): Z = (Z_ON, Z_OFF), the
/// Perron eigenvector of the adjoint of the exact mode-coupled second-moment operator in
/// the estimator's time order,
///     A*(Z)_i = sum_j T_ij F_j^T Z_j F_j = rho Z_i,
/// (the same spectrum as the operator Q_j <- sum_i T_ij F_i Q_i F_i^T of the exact recursion),
/// found by power iteration shifted by the current eigenvalue estimate (the shift makes the
/// Perron root the unique eigenvalue of largest modulus, so complex peripheral pairs of the
/// closed loop cannot make it oscillate), from Z = (I, I), stopped at a relative change below
/// 1e-12 or after 20000 sweeps. Z is then normalised to trace(Z_ON + Z_OFF) = 2n and given a
/// floor of 1e-6 (trace / n) I, so that every direction of P keeps a positive proposal mass
/// (the estimator stays unbiased whatever Z is; the floor only bounds the weights). The
/// first mode is drawn in proportion to pi(s) <Z_s, W> (pi the loss chain's stationary law),
/// mixed half and half with the uniform law. Only the covariance part (F_i) enters; at
/// finite capacity the quantization noise is left to the exact likelihood ratio.
ValueTilt value_tilt(const SwitchChain& chain, const VectorModeModel& model);

/// Exact growth rate of the fourth moment of the vector loop, decided from the mode-coupled
/// fourth-moment operator on symmetric 4-tensors (dimension C(n+3, 4) per mode),
///     X_j <- sum_i T_ij (F_i (x) F_i (x) F_i (x) F_i) X_i.
/// The operator maps symmetric tensors to symmetric tensors; in the coordinates of the
/// entries at sorted indices a <= b <= c <= d its 2 C(n+3, 4) square matrix is built column
/// by column, each column F applied matrix-free along the four indices (O(n^5)), and its
/// spectral radius is found by a dense eigensolve (O((2 C(n+3,4))^3): n = 4: 70, n = 8: 660).
/// E ||x||^4 (and the second moment of the conditional covariance) stays bounded iff rho < 1.
struct FourthMomentGrowth {
  double rho = 0;            ///< the spectral radius (0 when not computed)
  bool converged = false;    ///< the eigensolve succeeded
  /// "finite" (rho < 1), "infinite" (rho > 1), or "undetermined" (|rho - 1| <= 1e-9, the
  /// eigensolve failed, or the state is too large: n > kMaxFourthMomentDimension).
  std::string verdict = "undetermined";
  std::string method;        ///< what was computed, for the report
};
constexpr int kMaxFourthMomentDimension = 8;  ///< 2 C(11, 4) = 660 unknowns
FourthMomentGrowth fourth_moment_growth_exact(const SwitchChain& chain, const std::array<Matrix, 2>& F);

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

/// The loop a switch estimator samples: the paper's scalar or vector mode model over its
/// two-state loss chain, or a network's jump system (core/network.hpp) from x_0 ~ (0, P0).
/// Exactly one of scalar, vector, jump is set.
struct SwitchModel {
  const SwitchChain* chain = nullptr;  ///< the paper's loop
  const ScalarModeModel* scalar = nullptr;
  const VectorModeModel* vector = nullptr;
  const JumpSystem* jump = nullptr;     ///< a network
  const Matrix* P0 = nullptr;           ///< with jump
};

/// A switch estimator's run and the proposal it used.
struct SwitchRun {
  SwitchEstimate estimate;
  std::string tilt_kind;  ///< "exponential" (scalar), "value" (vector, jump); empty for conditional
  std::string tilt_description;
  double tilt_rho = 0;
  std::optional<SwitchChain> tilted_chain;  ///< the exponential tilt's chain
  std::optional<double> initial_off;        ///< the vector value tilt's first-mode OFF probability
  std::vector<double> initial;              ///< the jump value tilt's first-mode law, one entry per mode
};

/// `estimator`: "conditional" or "importance" (std::invalid_argument otherwise). The
/// importance proposal: the exponential tilt with the modes' factors a (scalar), the value
/// tilt of the mode-coupled operator (vector), the jump value tilt (jump_value_tilt).
SwitchRun run_switch_estimator(const std::string& estimator, const SwitchModel& model, const SwitchSampling& sampling);

}  // namespace covop::lyapunov
