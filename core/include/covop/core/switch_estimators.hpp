#pragma once
// Second-moment estimators that sample only the switch sequence (docs/theory.md §2.5).
//
// Given the switches gamma_0..gamma_{k-1}, the loop's conditional second moment follows
// a per-mode linear recursion — exact at infinite capacity (Lemmas 5/14), the paper's
// quantization-noise model at finite capacity (Lemmas 2-3, Theorem 9):
//   scalar: s_{k+1} = a_{gamma_k} s_k + b_{gamma_k},
//   vector: P_{k+1} = F_i P_k F_i^T + W   (i = gamma_k; F_ON = A - BL, F_OFF = A).
// Its mean over the switch law is E x_k x_k^T (of the model). Estimators:
//  * conditional: plain Monte Carlo over switch sequences from the loss chain. Unbiased,
//    but s_k is a Kesten recursion with multiplier a: heavy-tailed (index kappa/2 at the
//    paper's example), so its mean has no finite variance.
//  * importance: the per-term estimator. Writing
//      E s_k = s_0 E[prod_{j<k} a_{gamma_j}] + sum_{L=1..k} E[b_{gamma_{k-L}} prod_{k-L<j<k} a_{gamma_j}],
//    each term is estimated from the first L steps of a path drawn from the tilted chain
//    (segment start gamma_{k-L} ~ the marginal pi_{k-L} of the loss chain, reweighted), and
//    weighted by the likelihood ratio of those L steps only. With the exponential tilt
//    T~_ij = a_i T_ij v_j / (rho v_i) the weighted product telescopes to
//    rho^(L-1) (v_start / v_end) a_end / a_start: nearly deterministic. One ratio over the
//    whole path would degenerate (ESS ~ 1 at k = 500). The tilt is computed above core
//    (lyapunov/tilt.hpp) and handed in as the chain to sample from.
//  * enumerate: all 2^k switch sequences (k <= 20), exact for the model.
// Randomness: path i uses PhiloxStream(seed, i); the uniform of step j is counter j. Paths
// are dealt to threads in fixed blocks, and each path's result is stored by index, so the
// output is bit-identical for any thread count.
#include <array>
#include <atomic>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "covop/core/switching.hpp"
#include "covop/core/types.hpp"

namespace covop {

/// Scalar per-mode recursion s+ = a[i] s + b[i], index 0 = ON, 1 = OFF.
struct ScalarModeModel {
  std::array<double, 2> a{};
  std::array<double, 2> b{};
  double s0 = 1;  ///< sigma_0^2
};

/// Vector per-mode recursion (docs/theory.md §2.4): with the per-dimension step d = Delta^2,
///   P+ = F[i] P F[i]^T + W + [i = ON] N d,     d+ = m[i] d + c,
/// N = B L L^T B^T / 12 (the quantization noise entering through BL; zero at infinite
/// capacity), m = (|A - BL|^(2/n), |A|^(2/n)), c = 2 pi e 2^(-2C/n) |W|^(1/n) + eps and
/// d_0 = eta |P0|^(1/n) + eps (Theorem 9 / Algorithm 2). At infinite capacity N = 0 and
/// the recursion is the exact Lemma 5/14 one.
struct VectorModeModel {
  std::array<Matrix, 2> F;
  Matrix W;
  Matrix P0;
  Matrix noise_direction;              ///< N (n x n); empty or zero at infinite capacity
  std::array<double, 2> step_factor{};  ///< m
  double step_forcing = 0;             ///< c
  double d0 = 0;                       ///< Delta_0^2
  bool quantized() const { return noise_direction.size() > 0; }
};

struct SwitchSampling {
  std::int64_t paths = 100000;
  std::uint64_t seed = 1;
  int threads = 1;
  std::vector<std::int64_t> record_steps;  ///< sorted, >= 1
  /// Optional progress report (fraction done), from one thread; never changes results.
  std::function<void(double)> progress;
  /// Optional stop request, as SimulationConfig::cancel (covop::Cancelled once it reads true).
  const std::atomic<bool>* cancel = nullptr;
  void validate() const;                   ///< throws std::invalid_argument naming the field
};

/// Per-path unbiased estimates of E ||x_k||^2 (trace for vectors) at each recorded step:
/// samples[r][i] for record_steps[r] and path i. Statistics are computed by the caller.
struct SwitchEstimate {
  std::string estimator;                       ///< "conditional" | "importance"
  std::vector<std::int64_t> steps;
  std::vector<std::vector<double>> samples;
  /// (sum x)^2 / sum x^2 of the per-path estimates at each recorded step.
  std::vector<double> effective_sample_size;
  /// Weight-degeneracy diagnostics of the per-path estimates at each recorded step
  /// (weight_diagnostics below): the largest path's share of the sum, and the Hill tail
  /// index of the per-path values (nullopt where it is not defined).
  std::vector<double> largest_share;
  std::vector<std::optional<double>> tail_index;
  std::string tilt;  ///< how the proposal chain was chosen (importance only)
  double seconds = 0;
};

SwitchEstimate conditional_estimate(const ScalarModeModel& model, const SwitchChain& chain,
                                    const SwitchSampling& sampling);
SwitchEstimate conditional_estimate(const VectorModeModel& model, const SwitchChain& chain,
                                    const SwitchSampling& sampling);

/// `proposal` must give positive probability to every transition the loss chain can make.
SwitchEstimate importance_estimate(const ScalarModeModel& model, const SwitchChain& chain,
                                   const SwitchChain& proposal, const SwitchSampling& sampling,
                                   std::string tilt_description);
SwitchEstimate importance_estimate(const VectorModeModel& model, const SwitchChain& chain,
                                   const SwitchChain& proposal, const SwitchSampling& sampling,
                                   std::string tilt_description);

/// A state-dependent proposal for the vector importance estimator. From mode i, with the
/// current segment state y (P, Delta^2), the next mode j is drawn with probability
///   T~_ij(y) = T_ij g_j(y) / sum_l T_il g_l(y),   g_j(y) = <Z_j, P part of mode j applied to y>,
/// and the likelihood ratio T_ij / T~_ij(y) is carried exactly, so the estimator is unbiased
/// for any positive semidefinite Z (a transition with g_j = 0 leads only to a zero segment;
/// where every g_l = 0 the loss chain's own row is used). When Z is the Perron
/// eigenvector of the adjoint second-moment operator, sum_j T_ij F_j^T Z_j F_j = rho Z_i
/// (lyapunov/tilt.hpp), the weighted value telescopes at infinite capacity:
///   w_L <Z_end, P_L> = rho^(L-1) <Z_start, W>,
/// so each per-path term is rho^(L-1) <Z_start, W> trace(P_L) / <Z_end, P_L>, bounded by the
/// condition of Z: the mode-coupled analogue of the scalar exponential tilt. The first mode
/// is drawn from `initial` (both entries > 0).
struct ValueTilt {
  std::array<Matrix, 2> value;     ///< Z_ON, Z_OFF (n x n, symmetric PSD)
  std::array<double, 2> initial{0.5, 0.5};
  double rho = 0;                  ///< the eigenvalue (reported only)
};
SwitchEstimate importance_estimate(const VectorModeModel& model, const SwitchChain& chain,
                                   const ValueTilt& tilt, const SwitchSampling& sampling,
                                   std::string tilt_description);

/// The same estimators for the networked loop's jump system (network.hpp), any number of
/// modes: given the modes theta_0.., the second moment of z is exact,
///     Z_{k+1} = F_theta_k Z_k F_theta_k^T + E W E^T,   Z_0 = diag(P0, 0),
/// and the per-path value is the trace of its plant block (E of it: E||x_k||^2). conditional:
/// the modes drawn from the jump system's chain (theta_0 ~ initial). importance: the
/// per-term estimator above, segments started in the marginal law of their start time, the
/// next mode drawn in proportion to P_ij <Z_j, F_j Y F_j^T> (Y the segment's state) and the
/// likelihood ratio carried exactly, so it is unbiased for any PSD Z; with Z_i = sum_j P_ij
/// U_j, U the left Perron vector of the jump operator (lyapunov::jump_value_tilt), the
/// weighted value telescopes as in ValueTilt. Randomness and threads as above.
struct JumpSystem;
struct JumpValueTilt {
  std::vector<Matrix> value;  ///< Z_i per mode (N x N, symmetric PSD)
  Vector initial;             ///< the first mode's proposal law (every entry > 0, sum 1)
  double rho = 0;             ///< the eigenvalue (reported only)
};
SwitchEstimate conditional_estimate(const JumpSystem& system, const Matrix& P0, const SwitchSampling& sampling);
SwitchEstimate importance_estimate(const JumpSystem& system, const Matrix& P0, const JumpValueTilt& tilt,
                                   const SwitchSampling& sampling, std::string tilt_description);

/// Degeneracy of nonnegative per-path estimates x_1..x_N (importance weights times values):
///  * effective_sample_size = (sum x)^2 / sum x^2,
///  * largest_share = max x / sum x,
///  * tail_index: Hill (1975) index of the x with the top floor(sqrt N) values; below 2
///    the x have (by the estimate) an infinite variance, and a mean +- z se interval has no
///    coverage guarantee,
///  * degenerate: tail_index < 2, or largest_share > 0.05, or effective_sample_size < 0.001 N
///    (a single path or a handful decide the mean: its standard error is itself unreliable);
///    judged only from N >= 100 paths (below that a heavy tail cannot be told from chance).
/// O(N) (the Hill estimate partially sorts a copy).
struct WeightDiagnostics {
  double effective_sample_size = 0;
  double largest_share = 0;
  std::optional<double> tail_index;
  bool degenerate = false;
  std::string reason;  ///< which rule fired, with the numbers; empty when not degenerate
};
WeightDiagnostics weight_diagnostics(const std::vector<double>& values);

/// Exact E s_k (E trace P_k) for k = 0..steps by enumerating all 2^steps sequences
/// (steps <= 20; std::invalid_argument otherwise).
std::vector<double> enumerate_second_moment(const ScalarModeModel& model, const SwitchChain& chain,
                                            int steps);
std::vector<double> enumerate_second_moment(const VectorModeModel& model, const SwitchChain& chain,
                                            int steps);

/// The marginals P(gamma_k = OFF), k = 0..steps.
std::vector<double> off_marginals(const SwitchChain& chain, std::int64_t steps);

}  // namespace covop
