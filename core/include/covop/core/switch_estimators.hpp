#pragma once
/** \file
 * \brief Second-moment estimators that sample only the switch sequence (conditional,
 * importance-sampled, enumerated), for the paper's loop and for jump systems.
 *
 * Second-moment estimators that sample only the switch sequence (docs/theory.md §2.5).
 *
 * Given the switches \f$\gamma_0, \dots, \gamma_{k-1}\f$, the loop's conditional second moment
 * follows a per-mode linear recursion — exact at infinite capacity (Lemmas 5/14), the
 * paper's quantization-noise model at finite capacity (Lemmas 2-3, Theorem 9):
 * \f[ \mbox{scalar: } s_{k+1} = a_{\gamma_k} s_k + b_{\gamma_k}, \qquad
 *     \mbox{vector: } P_{k+1} = F_i P_k F_i^{\mathsf T} + W \quad
 *     (i = \gamma_k;\ F_{\mathrm{ON}} = A - BL,\ F_{\mathrm{OFF}} = A). \f]
 * Its mean over the switch law is \f$\mathrm{E}\, x_k x_k^{\mathsf T}\f$ (of the model).
 * Estimators:
 * - conditional: plain Monte Carlo over switch sequences from the loss chain. Unbiased,
 *   but \f$s_k\f$ is a Kesten recursion with multiplier \f$a\f$: heavy-tailed (index
 *   \f$\kappa/2\f$ at the paper's example), so its mean has no finite variance.
 * - importance: the per-term estimator. Writing
 *   \f[ \mathrm{E}\, s_k = s_0\, \mathrm{E}\Big[\prod_{j<k} a_{\gamma_j}\Big]
 *       + \sum_{L=1}^{k} \mathrm{E}\Big[b_{\gamma_{k-L}} \prod_{k-L<j<k} a_{\gamma_j}\Big], \f]
 *   each term is estimated from the first \f$L\f$ steps of a path drawn from the tilted chain
 *   (segment start \f$\gamma_{k-L} \sim\f$ the marginal \f$\pi_{k-L}\f$ of the loss chain,
 *   reweighted), and weighted by the likelihood ratio of those \f$L\f$ steps only. With the
 *   exponential tilt \f$\tilde T_{ij} = a_i T_{ij} v_j / (\rho\, v_i)\f$ the weighted product
 *   telescopes to \f$\rho^{L-1} (v_{\mathrm{start}} / v_{\mathrm{end}})\,
 *   a_{\mathrm{end}} / a_{\mathrm{start}}\f$: nearly deterministic. One ratio over the
 *   whole path would degenerate (ESS \f$\approx 1\f$ at \f$k = 500\f$). The tilt is computed
 *   above core (lyapunov/tilt.hpp) and handed in as the chain to sample from.
 * - enumerate: all \f$2^k\f$ switch sequences (\f$k \le 20\f$), exact for the model.
 *
 * Randomness: path \f$i\f$ uses `PhiloxStream(seed, i)`; the uniform of step \f$j\f$ is counter
 * \f$j\f$. Paths are dealt to threads in fixed blocks, and each path's result is stored by
 * index, so the output is bit-identical for any thread count.
 */
#include <array>
#include <atomic>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "covop/core/errors.hpp"
#include "covop/core/switching.hpp"
#include "covop/core/types.hpp"

namespace covop {

/// The Monte Carlo estimators of E ||x_k||^2: plain sample paths through the loop, and the
/// switch-sequence estimators of this header (conditional, importance, enumerate).
enum class MonteCarloEstimator { kPlain, kConditional, kImportance, kEnumerate };
/// Every estimator, in the order the allowed names are listed.
inline constexpr MonteCarloEstimator kMonteCarloEstimators[] = {
    MonteCarloEstimator::kPlain, MonteCarloEstimator::kConditional, MonteCarloEstimator::kImportance,
    MonteCarloEstimator::kEnumerate};
/// "plain" | "conditional" | "importance" | "enumerate". (Inline, with the parser below: the
/// parser fuzzers build verify's batch parser with core's parsing sources only.)
inline std::string_view to_string(MonteCarloEstimator estimator) {
  switch (estimator) {
    case MonteCarloEstimator::kPlain: return "plain";
    case MonteCarloEstimator::kConditional: return "conditional";
    case MonteCarloEstimator::kImportance: return "importance";
    case MonteCarloEstimator::kEnumerate: return "enumerate";
  }
  return "plain";
}
/// The estimator named `name`; InputError naming `field` (the flag or the JSON field) with
/// the allowed names otherwise.
inline MonteCarloEstimator monte_carlo_estimator_from_string(std::string_view name, const std::string& field) {
  for (const MonteCarloEstimator estimator : kMonteCarloEstimators)
    if (name == to_string(estimator)) return estimator;
  throw InputError(field, "unknown estimator '" + std::string(name) +
                              "' (allowed: plain, conditional, importance, enumerate)");
}

/// Scalar per-mode recursion \f$s^+ = a_i s + b_i\f$, index 0 = ON, 1 = OFF.
struct ScalarModeModel {
  std::array<double, 2> a{};
  std::array<double, 2> b{};
  double s0 = 1;  ///< \f$\sigma_0^2\f$
};

/// Vector per-mode recursion (docs/theory.md §2.4): with the per-dimension step
/// \f$d = \Delta^2\f$,
/// \f[ P^+ = F_i P F_i^{\mathsf T} + W + [i = \mathrm{ON}]\, N d, \qquad d^+ = m_i d + c, \f]
/// \f$N = B L L^{\mathsf T} B^{\mathsf T} / 12\f$ (the quantization noise entering through
/// \f$BL\f$; zero at infinite capacity), \f$m = (|A - BL|^{2/n}, |A|^{2/n})\f$,
/// \f$c = 2\pi e\, 2^{-2C/n} |W|^{1/n} + \epsilon\f$ and
/// \f$d_0 = \eta\, |P_0|^{1/n} + \epsilon\f$ (Theorem 9 / Algorithm 2). At infinite capacity
/// \f$N = 0\f$ and the recursion is the exact Lemma 5/14 one.
struct VectorModeModel {
  std::array<Matrix, 2> F;
  Matrix W;
  Matrix P0;
  Matrix noise_direction;              ///< N (n x n); empty or zero at infinite capacity
  std::array<double, 2> step_factor{};  ///< m
  double step_forcing = 0;             ///< c
  double d0 = 0;                       ///< \f$\Delta_0^2\f$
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
  void validate() const;                   ///< InputError "Struct.member: rule, got value" (covop::option_error)
};

/// Per-path unbiased estimates of \f$\mathrm{E}\|x_k\|^2\f$ (trace for vectors) at each recorded
/// step: samples[r][i] for record_steps[r] and path i. Statistics are computed by the caller.
struct SwitchEstimate {
  MonteCarloEstimator estimator = MonteCarloEstimator::kConditional;  ///< kConditional | kImportance
  std::vector<std::int64_t> steps;
  std::vector<std::vector<double>> samples;
  /// \f$(\sum x)^2 / \sum x^2\f$ of the per-path estimates at each recorded step.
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

/// A state-dependent proposal for the vector importance estimator. From mode \f$i\f$, with the
/// current segment state \f$y = (P, \Delta^2)\f$, the next mode \f$j\f$ is drawn with probability
/// \f[ \tilde T_{ij}(y) = \frac{T_{ij}\, g_j(y)}{\sum_l T_{il}\, g_l(y)}, \qquad
///     g_j(y) = \langle Z_j,\ \mbox{P part of mode } j \mbox{ applied to } y \rangle, \f]
/// and the likelihood ratio \f$T_{ij} / \tilde T_{ij}(y)\f$ is carried exactly, so the estimator
/// is unbiased for any positive semidefinite \f$Z\f$ (a transition with \f$g_j = 0\f$ leads only
/// to a zero segment; where every \f$g_l = 0\f$ the loss chain's own row is used). When \f$Z\f$ is
/// the Perron eigenvector of the adjoint second-moment operator,
/// \f$\sum_j T_{ij} F_j^{\mathsf T} Z_j F_j = \rho Z_i\f$
/// (lyapunov/tilt.hpp), the weighted value telescopes at infinite capacity:
/// \f[ w_L \langle Z_{\mathrm{end}}, P_L \rangle = \rho^{L-1}
///     \langle Z_{\mathrm{start}}, W \rangle, \f]
/// so each per-path term is \f$\rho^{L-1} \langle Z_{\mathrm{start}}, W \rangle\,
/// \mathrm{tr}(P_L) / \langle Z_{\mathrm{end}}, P_L \rangle\f$, bounded by the condition of
/// \f$Z\f$: the mode-coupled analogue of the scalar exponential tilt. The first mode
/// is drawn from `initial` (both entries > 0).
struct ValueTilt {
  std::array<Matrix, 2> value;     ///< \f$Z_{\mathrm{ON}}, Z_{\mathrm{OFF}}\f$ (n x n, symmetric PSD)
  std::array<double, 2> initial{0.5, 0.5};
  double rho = 0;                  ///< the eigenvalue (reported only)
};
SwitchEstimate importance_estimate(const VectorModeModel& model, const SwitchChain& chain,
                                   const ValueTilt& tilt, const SwitchSampling& sampling,
                                   std::string tilt_description);

/// The same estimators for the networked loop's jump system (network.hpp), any number of
/// modes: given the modes \f$\theta_0, \dots\f$, the second moment of \f$z\f$ is exact,
/// \f[ Z_{k+1} = F_{\theta_k} Z_k F_{\theta_k}^{\mathsf T} + E W E^{\mathsf T}, \qquad
///     Z_0 = \mathrm{diag}(P_0, 0), \f]
/// and the per-path value is the trace of its plant block (E of it: \f$\mathrm{E}\|x_k\|^2\f$).
/// conditional: the modes drawn from the jump system's chain (\f$\theta_0 \sim\f$ initial).
/// importance: the per-term estimator above, segments started in the marginal law of their
/// start time, the next mode drawn in proportion to
/// \f$P_{ij} \langle Z_j, F_j Y F_j^{\mathsf T} \rangle\f$ (\f$Y\f$ the segment's state) and the
/// likelihood ratio carried exactly, so it is unbiased for any PSD \f$Z\f$; with
/// \f$Z_i = \sum_j P_{ij} U_j\f$, \f$U\f$ the left Perron vector of the jump operator
/// (lyapunov::jump_value_tilt), the weighted value telescopes as in ValueTilt. Randomness and
/// threads as above.
struct JumpSystem;
struct JumpValueTilt {
  std::vector<Matrix> value;  ///< \f$Z_i\f$ per mode (N x N, symmetric PSD)
  Vector initial;             ///< the first mode's proposal law (every entry > 0, sum 1)
  double rho = 0;             ///< the eigenvalue (reported only)
};
SwitchEstimate conditional_estimate(const JumpSystem& system, const Matrix& P0, const SwitchSampling& sampling);
SwitchEstimate importance_estimate(const JumpSystem& system, const Matrix& P0, const JumpValueTilt& tilt,
                                   const SwitchSampling& sampling, std::string tilt_description);

/// Degeneracy of nonnegative per-path estimates \f$x_1, \dots, x_N\f$ (importance weights times
/// values):
/// - effective_sample_size \f$= (\sum x)^2 / \sum x^2\f$,
/// - largest_share \f$= \max x / \sum x\f$,
/// - tail_index: Hill (1975) index of the \f$x\f$ with the top \f$\lfloor \sqrt{N} \rfloor\f$
///   values; below 2 the \f$x\f$ have (by the estimate) an infinite variance, and a
///   mean \f$\pm\, z\,\mathrm{se}\f$ interval has no coverage guarantee,
/// - degenerate: tail_index < 2, or largest_share > 0.05, or effective_sample_size
///   \f$< 0.001\,N\f$ (a single path or a handful decide the mean: its standard error is itself
///   unreliable); judged only from \f$N \ge 100\f$ paths (below that a heavy tail cannot be told
///   from chance).
///
/// \f$O(N)\f$ (the Hill estimate partially sorts a copy).
struct WeightDiagnostics {
  double effective_sample_size = 0;
  double largest_share = 0;
  std::optional<double> tail_index;
  bool degenerate = false;
  std::string reason;  ///< which rule fired, with the numbers; empty when not degenerate
};
WeightDiagnostics weight_diagnostics(const std::vector<double>& values);

/// Exact \f$\mathrm{E}\, s_k\f$ (\f$\mathrm{E}\,\mathrm{tr}\, P_k\f$) for
/// \f$k = 0, \dots, \mathrm{steps}\f$ by enumerating all \f$2^{\mathrm{steps}}\f$ sequences
/// (steps <= 20; std::invalid_argument otherwise).
std::vector<double> enumerate_second_moment(const ScalarModeModel& model, const SwitchChain& chain,
                                            int steps);
std::vector<double> enumerate_second_moment(const VectorModeModel& model, const SwitchChain& chain,
                                            int steps);

/// The marginals \f$P(\gamma_k = \mathrm{OFF})\f$, \f$k = 0, \dots, \mathrm{steps}\f$.
std::vector<double> off_marginals(const SwitchChain& chain, std::int64_t steps);

}  // namespace covop
