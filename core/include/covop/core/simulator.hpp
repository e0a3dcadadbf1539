#pragma once
/** \file
 * \brief The paper's loop simulated by Monte Carlo: configuration, quantizers, step-size
 * recursions, trajectory records and ensemble statistics.
 *
 * The paper's loop, simulated (docs/theory.md §2.3-2.5; the paper's Algorithms 1, 2):
 * - plant: \f$x_{k+1} = A x_k + B u_k + w_k\f$, \f$w_k \sim \mathcal{N}(0, W)\f$,
 *   \f$x_0 \sim \mathcal{N}(0, P_0)\f$;
 * - switch: \f$\gamma_k\f$ from a SwitchChain (`first()`, then `next()`); \f$\gamma_k = 1\f$: OFF;
 * - quantizer: when \f$\gamma_k = 0\f$, \f$\hat x_k = Q(x_k, \Delta_k)\f$ is sent;
 *   \f$u_k = -L \hat x_k\f$;
 * - on loss: \f$u_k = 0\f$ (the paper), or OnLoss::kHold: the last received input
 *   (offered for comparison, outside the paper's theory).
 *
 * **Step sizes** (\f$\Delta_k\f$ is known to both ends; it depends only on the realised
 * switches):
 * - scalar plants (\f$n = m = 1\f$), Algorithm 1 with \f$\eta = 2\pi e / 2^{2C}\f$,
 *   \f$G = b^2 l^2 / 12\f$:
 *   \f[ \Delta_0^2 = \eta\,\sigma_0^2 + \epsilon, \f]
 *   \f[ \Delta_{k+1}^2 = \Delta_k^2 \left[\alpha^2 \gamma_k + \left((\alpha - bl)^2 + \eta G\right)
 *       (1 - \gamma_k)\right] + \eta\,\sigma_w^2
 *       + \epsilon \left[1 - \alpha^2 \gamma_k - (\alpha - bl)^2 (1 - \gamma_k)\right]; \f]
 * - vector plants, Algorithm 2 (one step per dimension, \f$|\cdot| = |\det(\cdot)|\f$):
 *   \f[ \Delta_0^2 = \eta\,|P_0|^{1/n} + \epsilon, \f]
 *   \f[ \Delta_{k+1}^2 = \Delta_k^2 \left[\gamma_k |A|^{2/n} + (1 - \gamma_k) |A - BL|^{2/n}\right]
 *       + 2\pi e\, 2^{-2C/n} |W|^{1/n} + \epsilon. \f]
 *
 * The scalar recursion can go below 0 when \f$\epsilon\f$ is large (its \f$\epsilon\f$ term is
 * negative on OFF steps); \f$\Delta^2\f$ is then clamped at kDeltaSquaredFloor and the clamp is
 * counted.
 *
 * **Quantizers** (per dimension, \f$\mathrm{cells} = \max(2, \lfloor 2^{C/n} \rfloor)\f$ for ideal
 * and finite):
 * - kIdeal: uniform with midpoint reconstruction
 *   \f$\hat x = \Delta\,(\lfloor x / \Delta \rfloor + 1/2)\f$, unbounded cells: the paper's
 *   assumption. The overflow it hides is counted: a transmitted step overflows when some
 *   \f$|x_i|\f$ lies beyond the \f$(\mathrm{cells}/2)\,\Delta\f$ that `cells` cells would cover
 *   (\f$2^{C-1} \Delta\f$ for a scalar plant).
 * - kFinite: `cells` cells over \f$[-(\mathrm{cells}/2)\,\Delta,\ (\mathrm{cells}/2)\,\Delta]\f$,
 *   saturating at the outer cells. Diverges on the paper's example (docs/theory.md §2.3):
 *   reported, not hidden.
 * - kZoom: \f$\mathrm{cells} = \max(2, \lfloor (\lfloor 2^C \rfloor - 1)^{1/n} \rfloor)\f$ per
 *   dimension plus one overflow symbol (\f$\lfloor 2^C \rfloor - 1\f$ cells for a scalar plant).
 *   On overflow the controller applies the loss input (\f$u = 0\f$) for that step, and both
 *   ends advance the step size with the recursion's OFF branch (the loop was open) and
 *   multiply \f$\Delta\f$ by zoom_factor (Brockett & Liberzon 2000), so that \f$\Delta\f$ outgrows
 *   the state until it is captured.
 *
 * For an odd cell count the cells are centred on 0 (one cell holds 0); for an even one
 * the cell edges include 0. Infinite capacity: no quantizer, \f$\hat x = x\f$.
 *
 * **Randomness** (docs/theory.md §4): scalar plants draw step \f$k\f$ of trajectory \f$t\f$ from
 * `draw_pair_block(seed, t, ., k / 2, ...)`, half \f$k \bmod 2\f$ of the pair (one normal for
 * \f$w_k\f$, one uniform for \f$\gamma_k\f$); vector plants use
 * `draw_step_block(seed, t, ., k, n, ...)`: \f$n\f$ normals for \f$w_k = W^{1/2} z\f$ and the
 * uniform for \f$\gamma_k\f$. \f$x_0 = P_0^{1/2} z\f$ with the \f$n\f$ normals of the reserved step
 * index kInitialStateStep. \f$W^{1/2}\f$, \f$P_0^{1/2}\f$: the symmetric square roots
 * \f$V\, \mathrm{diag}(\sqrt{\max(\lambda, 0)})\, V^{\mathsf T}\f$ (PSD with zero eigenvalues
 * allowed). Everything a trajectory does is a function of \f$(\mathrm{seed}, t)\f$ alone:
 * ensembles are bit-identical for any thread count.
 *
 * **Counting**: overflow_fraction = overflowed / transmitted steps of live paths; a frozen
 * path stops counting (on the paper's example with kFinite this gives ~78% rather than the
 * 82-84% that a count over every step of every path gives).
 *
 * **Divergence**: a path is diverged when \f$\|x_K\|_\infty\f$ > divergence_threshold at the
 * last step, or when it was frozen: once \f$\|x\|_\infty\f$ > kFreezeState, or \f$\sigma^2\f$ /
 * \f$\Delta^2\f$ exceed kFreezeScale, or anything becomes non-finite, the path stops (its
 * values stay at the last finite ones). This keeps diverging runs free of NaN.
 */
#include <atomic>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "covop/core/model.hpp"
#include "covop/core/switching.hpp"
#include "covop/core/tolerances.hpp"
#include "covop/core/types.hpp"

namespace covop {

/// The step index whose draws give \f$x_0\f$: \f$2^{40}\f$, above every simulated step (steps
/// are limited to kMaxSimulationSteps \f$= 2^{40} - 1\f$) and inside the draws' 48-bit step
/// field.
inline constexpr std::uint64_t kInitialStateStep = std::uint64_t{1} << 40;
inline constexpr std::int64_t kMaxSimulationSteps = (std::int64_t{1} << 40) - 1;
/// A path is frozen (and diverged) once \f$\|x\|_\infty\f$ passes this (\f$10^{150}\f$).
inline constexpr double kFreezeState = 1e150;
/// ... or once \f$\sigma^2_{k|\gamma}\f$ or \f$\Delta^2\f$ pass this.
inline constexpr double kFreezeScale = 1e290;
/// Trajectories advanced in lockstep by the scalar kernel; a lane block is a fixed group
/// of consecutive trajectories, independent of the thread split.
inline constexpr int kSimulatorLanes = 16;

struct SimulationConfig {
  enum class OnLoss { kZero, kHold };

  Plant plant;
  Matrix L;  ///< m x n, \f$u = -L \hat x\f$
  SwitchChain chain;
  Channel channel;
  QuantizerKind quantizer = QuantizerKind::kIdeal;
  double zoom_factor = 2;  ///< kZoom: \f$\Delta\f$ is multiplied by this after an overflow (> 1)
  OnLoss on_loss = OnLoss::kZero;
  std::int64_t trajectories = 10000;
  std::int64_t steps = 1000;
  std::uint64_t seed = 1;
  int threads = 1;
  /// Steps \f$k \in [0, \mathrm{steps}]\f$ where \f$\|x_k\|^2\f$ is collected, strictly
  /// increasing; empty: default_record_steps(steps).
  std::vector<std::int64_t> record_steps;
  /// 0: \f$10^3 \max\left(\sqrt{\lambda_{\max}(P_0)}, \sqrt{\lambda_{\max}(W)}\right)\f$ (\f$10^3\f$
  /// if both are 0).
  double divergence_threshold = 0;
  /// Family level of the simultaneous model-check intervals.
  double confidence = 0.95;
  /// Top order statistics for the Hill estimator of \f$|x_K|\f$; 0: default_hill_top(N).
  std::int64_t hill_top = 0;

  /// Optional progress report, fraction of the work done in \f$[0, 1]\f$; called from one
  /// worker thread at block granularity. It never changes the results.
  std::function<void(double)> progress;
  /// Optional stop request: once it reads true the workers stop at their next block and the
  /// run throws covop::Cancelled (after every thread has finished).
  const std::atomic<bool>* cancel = nullptr;
  /// Throws InputError naming the field ("simulation.L", "simulation.record_steps", ...).
  void validate() const;
  /// record_steps, or the default when empty.
  std::vector<std::int64_t> resolved_record_steps() const;
  double resolved_divergence_threshold() const;
};

std::string_view to_string(SimulationConfig::OnLoss on_loss);  ///< "zero" | "hold"
/// Throws InputError(field, ...) for an unknown name.
SimulationConfig::OnLoss on_loss_from_string(std::string_view name, const std::string& field);

/// 10 log-spaced steps \f$\mathrm{round}(K^{i/10})\f$, \f$i = 1, \dots, 10\f$, deduplicated,
/// which end at \f$K\f$ = steps.
std::vector<std::int64_t> default_record_steps(std::int64_t steps);

/// The quantizer actually built for a configuration (see the header comment).
struct QuantizerLayout {
  bool active = false;         ///< false at infinite capacity (\f$\hat x = x\f$)
  double cells_per_dimension = 0;
  bool overflow_symbol = false;  ///< kZoom
  double bits_used = 0;        ///< \f$n \log_2 \mathrm{cells}\f$, or
                               ///< \f$\log_2(\mathrm{cells}^n + 1)\f$ with the symbol
};
QuantizerLayout quantizer_layout(const SimulationConfig& config);

/// One trajectory, step by step (\f$k = 0, \dots, \mathrm{steps} - 1\f$; x has steps + 1 columns).
struct TrajectoryRecord {
  std::uint64_t trajectory = 0;
  Matrix x;                          ///< n x (steps + 1): \f$x_0, \dots, x_K\f$
  Matrix u;                          ///< m x steps: the applied input
  std::vector<int> gamma;            ///< 1: OFF (nothing received)
  std::vector<double> delta;         ///< the step size \f$\Delta_k\f$ used at step k (0: infinite
                                     ///< capacity)
  std::vector<std::int64_t> cell;    ///< n x steps, column-major: the cell index sent per
                                     ///< dimension at step k, 0 .. cells-1 counted from the
                                     ///< covered range's lower edge (kIdeal: unbounded, may lie
                                     ///< outside; kZoom overflow: `cells`, the symbol);
                                     ///< 0 on OFF steps and at infinite capacity
  std::vector<int> overflow;         ///< 1: transmitted and outside the covered range
  std::vector<int> received;         ///< 1: the controller used a quantized state
                                     ///< (\f$\gamma = 0\f$ and, for kZoom, no overflow); the
                                     ///< `received` of --log
  std::vector<double> sigma2;        ///< \f$\sigma^2_{k|\gamma}\f$ (scalar) or
                                     ///< \f$\mathrm{tr}\,P_{k|\gamma}\f$, steps + 1
  bool diverged = false;
  std::int64_t zoom_events = 0;      ///< kZoom: overflow steps
};
TrajectoryRecord simulate_trajectory(const SimulationConfig& config, std::uint64_t trajectory);

struct MomentEstimate {
  std::int64_t k = 0;
  double mean = 0;            ///< of \f$\|x_k\|^2\f$ over the trajectories
  double standard_error = 0;  ///< \f$s / \sqrt{N}\f$; meaningless when
                              ///< \f$\mathrm{E}\|x\|^4\f$ is infinite
  double median = 0;
  double q05 = 0, q25 = 0, q75 = 0, q95 = 0, q98 = 0, q99 = 0;  ///< type-7 quantiles (statistics.hpp)
};

/// The model check: mean over paths of \f$x_k^2 / \sigma^2_{k|\gamma}\f$
/// (\f$x^{\mathsf T} P_{k|\gamma}^+ x / \mathrm{rank}\f$ for vectors), 1 when the paper's
/// quantization-noise model holds. \f$\sigma^2_{k|\gamma}\f$ follows the realised switches:
/// - scalar:
///   \f[ \sigma^2_{k+1} = (\alpha - bl)^2 \sigma^2_k + G \Delta_k^2 + \sigma_w^2
///       \quad \mbox{(controlled)}, \qquad
///       \sigma^2_{k+1} = \alpha^2 \sigma^2_k + \sigma_w^2 \quad \mbox{(open)}, \f]
///   which with \f$\Delta_k^2 = \eta \sigma^2_k + \epsilon\f$ (Algorithm 1 keeps it exactly) is
///   the paper's \f$a_\gamma \sigma^2 + b_\gamma\f$: ON \f$a = (\alpha - bl)^2 + \eta G\f$,
///   \f$b = \sigma_w^2 + G \epsilon\f$;
/// - vector: \f$P_{k+1} = F P F^{\mathsf T} + W\f$ (\f$+\, B L (\Delta_k^2 / 12) L^{\mathsf T}
///   B^{\mathsf T}\f$ when controlled at finite capacity), \f$F = A - BL\f$ controlled, \f$A\f$
///   open.
///
/// "Controlled" is \f$\gamma_k = 0\f$ (and no zoom overflow); the \f$G \Delta^2\f$ term vanishes
/// at infinite capacity. Not computed under OnLoss::kHold (outside the theory).
struct ModelCheck {
  std::int64_t k = 0;
  double mean = 0;
  double standard_error = 0;
  double ci_low = 0, ci_high = 0;  ///< Bonferroni-simultaneous over the recorded steps
};

struct PlainEnsembleResult {
  std::vector<MomentEstimate> moments;   ///< one per recorded step
  std::vector<ModelCheck> model_check;   ///< one per recorded step (empty under kHold)
  double overflow_fraction = 0;          ///< overflowed / transmitted steps (0 when none)
  std::int64_t transmitted_steps = 0;    ///< steps with \f$\gamma_k = 0\f$, all paths
  std::int64_t overflow_steps = 0;
  std::int64_t clamped_steps = 0;        ///< \f$\Delta^2\f$ clamped at kDeltaSquaredFloor
  std::int64_t frozen_paths = 0;         ///< stopped at kFreezeState / kFreezeScale
  double diverged_fraction = 0;
  bool diverged = false;                 ///< diverged_fraction > 1/2 or any frozen path
  double divergence_threshold = 0;       ///< the threshold used
  std::optional<double> tail_index;      ///< Hill estimate of the tail index of \f$\|x_K\|\f$
  std::int64_t hill_top = 0;             ///< order statistics it used
  QuantizerLayout quantizer;
  double bits_used = 0;                  ///< quantizer.bits_used (0 at infinite capacity)
  double seconds = 0;                    ///< wall time of the simulation loop only
  std::int64_t trajectory_steps = 0;     ///< trajectories x steps
  std::vector<std::string> warnings;
};

/// N trajectories of K steps. Lane blocks of kSimulatorLanes consecutive trajectories
/// (scalar plants; vector plants run one trajectory at a time) are claimed by `threads`
/// workers in chunks of 64 units from a shared counter; every trajectory's values depend
/// on \f$(\mathrm{seed}, t)\f$ only and are reduced afterwards in trajectory order, so results are
/// bit-identical for any thread count. The step loop
/// allocates nothing: the scalar kernel works on fixed arrays (tested with a counting
/// operator new), the vector path on Eigen buffers sized before the loop (noalias
/// products, one preallocated eigensolver used at recorded steps only).
PlainEnsembleResult run_plain_ensemble(const SimulationConfig& config);

}  // namespace covop
