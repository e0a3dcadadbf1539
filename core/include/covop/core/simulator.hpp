#pragma once
// The paper's loop, simulated (docs/theory.md §2.3-2.5; the paper's Algorithms 1, 2).
//
//   plant       x_{k+1} = A x_k + B u_k + w_k,   w_k ~ N(0, W),   x_0 ~ N(0, P0);
//   switch      gamma_k from a SwitchChain (first(), then next()); gamma_k = 1: OFF;
//   quantizer   when gamma_k = 0, x_hat_k = Q(x_k, Delta_k) is sent; u_k = -L x_hat_k;
//   on loss     u_k = 0 (the paper), or OnLoss::kHold: the last received input
//               (offered for comparison, outside the paper's theory).
//
// Step sizes (Delta_k is known to both ends; it depends only on the realised switches):
//   scalar plants (n = m = 1), Algorithm 1 with eta = 2 pi e / 2^(2C), G = b^2 l^2 / 12:
//     Delta_0^2 = eta sigma0^2 + eps,
//     Delta_{k+1}^2 = Delta_k^2 [alpha^2 gamma_k + ((alpha - bl)^2 + eta G)(1 - gamma_k)]
//                     + eta sigma_w^2 + eps [1 - alpha^2 gamma_k - (alpha - bl)^2 (1 - gamma_k)];
//   vector plants, Algorithm 2 (one step per dimension, |.| = |det|):
//     Delta_0^2 = eta |P0|^(1/n) + eps,
//     Delta_{k+1}^2 = Delta_k^2 [gamma_k |A|^(2/n) + (1 - gamma_k)|A - BL|^(2/n)]
//                     + 2 pi e 2^(-2C/n) |W|^(1/n) + eps.
//   The scalar recursion can go below 0 when eps is large (its eps term is negative on OFF
//   steps); Delta^2 is then clamped at kDeltaSquaredFloor and the clamp is counted.
//
// Quantizers (per dimension, `cells` = max(2, floor(2^(C/n))) for ideal and finite):
//   kIdeal   uniform with midpoint reconstruction x_hat = Delta (floor(x / Delta) + 1/2),
//            unbounded cells: the paper's assumption. The overflow it hides is counted:
//            a transmitted step overflows when some |x_i| lies beyond the cells/2 Delta
//            that `cells` cells would cover (2^(C-1) Delta for a scalar plant).
//   kFinite  `cells` cells over [-cells/2 Delta, cells/2 Delta], saturating at the outer
//            cells. Diverges on the paper's example (docs/theory.md §2.3): reported, not hidden.
//   kZoom    cells = max(2, floor((floor(2^C) - 1)^(1/n))) per dimension plus one overflow
//            symbol (floor(2^C) - 1 cells for a scalar plant). On overflow the controller
//            applies the loss input (u = 0) for that step, and both ends advance the step
//            size with the recursion's OFF branch (the loop was open) and multiply Delta by
//            zoom_factor (Brockett & Liberzon 2000), so that Delta outgrows the state until
//            it is captured.
//   For an odd cell count the cells are centred on 0 (one cell holds 0); for an even one
//   the cell edges include 0. Infinite capacity: no quantizer, x_hat = x.
//
// Randomness (docs/theory.md §4): scalar plants draw step k of trajectory t from
// draw_pair_block(seed, t, ., k / 2, ...), half k % 2 of the pair (one normal for w_k, one
// uniform for gamma_k); vector plants use draw_step_block(seed, t, ., k, n, ...): n normals
// for w_k = W^(1/2) z and the uniform for gamma_k. x_0 = P0^(1/2) z
// with the n normals of the reserved step index kInitialStateStep. W^(1/2), P0^(1/2): the
// symmetric square roots V diag(sqrt(max(lambda, 0))) V^T (PSD with zero eigenvalues
// allowed). Everything a trajectory does is a function of (seed, t) alone: ensembles are
// bit-identical for any thread count.
//
// Counting: overflow_fraction = overflowed / transmitted steps of live paths; a frozen path
// stops counting (on the paper's example with kFinite this gives ~78% rather than the
// issue's 82-84%, which counts every step of every path).
//
// Divergence: a path is diverged when ||x_K||_inf > divergence_threshold at the last step,
// or when it was frozen: once ||x||_inf > kFreezeState, or sigma^2 / Delta^2 exceed
// kFreezeScale, or anything becomes non-finite, the path stops (its values stay at the
// last finite ones). This keeps diverging runs free of NaN.
#include <atomic>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "covop/core/model.hpp"
#include "covop/core/switching.hpp"
#include "covop/core/types.hpp"

namespace covop {

/// The step index whose draws give x_0: 2^40, above every simulated step (steps are
/// limited to kMaxSimulationSteps = 2^40 - 1) and inside the draws' 48-bit step field.
inline constexpr std::uint64_t kInitialStateStep = std::uint64_t{1} << 40;
inline constexpr std::int64_t kMaxSimulationSteps = (std::int64_t{1} << 40) - 1;
/// Lower clamp of Delta^2 (see the header comment); far below any meaningful step.
inline constexpr double kDeltaSquaredFloor = 1e-200;
/// A path is frozen (and diverged) once ||x||_inf passes this (the 1e150).
inline constexpr double kFreezeState = 1e150;
/// ... or once sigma^2_{k|gamma} or Delta^2 pass this.
inline constexpr double kFreezeScale = 1e290;
/// Trajectories advanced in lockstep by the scalar kernel; a lane block is a fixed group
/// of consecutive trajectories, independent of the thread split.
inline constexpr int kSimulatorLanes = 16;

struct SimulationConfig {
  enum class OnLoss { kZero, kHold };

  Plant plant;
  Matrix L;  ///< m x n, u = -L x_hat
  SwitchChain chain;
  Channel channel;
  QuantizerKind quantizer = QuantizerKind::kIdeal;
  double zoom_factor = 2;  ///< kZoom: Delta is multiplied by this after an overflow (> 1)
  OnLoss on_loss = OnLoss::kZero;
  std::int64_t trajectories = 10000;
  std::int64_t steps = 1000;
  std::uint64_t seed = 1;
  int threads = 1;
  /// Steps k in [0, steps] where ||x_k||^2 is collected, strictly increasing; empty:
  /// default_record_steps(steps).
  std::vector<std::int64_t> record_steps;
  /// 0: 1e3 * max(sqrt(lambda_max(P0)), sqrt(lambda_max(W))) (1e3 if both are 0).
  double divergence_threshold = 0;
  /// Family level of the simultaneous model-check intervals.
  double confidence = 0.95;
  /// Top order statistics for the Hill estimator of |x_K|; 0: default_hill_top(N).
  std::int64_t hill_top = 0;

  /// Optional progress report, fraction of the work done in [0, 1]; called from one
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

/// 10 log-spaced steps round(K^(i/10)), i = 1..10, deduplicated, which end at K = steps.
std::vector<std::int64_t> default_record_steps(std::int64_t steps);

/// The quantizer actually built for a configuration (see the header comment).
struct QuantizerLayout {
  bool active = false;         ///< false at infinite capacity (x_hat = x)
  double cells_per_dimension = 0;
  bool overflow_symbol = false;  ///< kZoom
  double bits_used = 0;        ///< n log2(cells), or log2(cells^n + 1) with the symbol
};
QuantizerLayout quantizer_layout(const SimulationConfig& config);

/// One trajectory, step by step (k = 0 .. steps - 1; x has steps + 1 columns).
struct TrajectoryRecord {
  std::uint64_t trajectory = 0;
  Matrix x;                          ///< n x (steps + 1): x_0 .. x_K
  Matrix u;                          ///< m x steps: the applied input
  std::vector<int> gamma;            ///< 1: OFF (nothing received)
  std::vector<double> delta;         ///< the step size Delta_k used at step k (0: infinite capacity)
  std::vector<std::int64_t> cell;    ///< n x steps, column-major: the cell index sent per
                                     ///< dimension at step k, 0 .. cells-1 counted from the
                                     ///< covered range's lower edge (kIdeal: unbounded, may lie
                                     ///< outside; kZoom overflow: `cells`, the symbol);
                                     ///< 0 on OFF steps and at infinite capacity
  std::vector<int> overflow;         ///< 1: transmitted and outside the covered range
  std::vector<int> received;         ///< 1: the controller used a quantized state (gamma = 0 and,
                                     ///< for kZoom, no overflow); the `received` of --log
  std::vector<double> sigma2;        ///< sigma^2_{k|gamma} (scalar) or trace P_{k|gamma}, steps + 1
  bool diverged = false;
  std::int64_t zoom_events = 0;      ///< kZoom: overflow steps
};
TrajectoryRecord simulate_trajectory(const SimulationConfig& config, std::uint64_t trajectory);

struct MomentEstimate {
  std::int64_t k = 0;
  double mean = 0;            ///< of ||x_k||^2 over the trajectories
  double standard_error = 0;  ///< s / sqrt(N); meaningless when E||x||^4 is infinite
  double median = 0;
  double q05 = 0, q25 = 0, q75 = 0, q95 = 0, q98 = 0, q99 = 0;  ///< type-7 quantiles (statistics.hpp)
};

/// The model check: mean over paths of x_k^2 / sigma^2_{k|gamma}
/// (x^T P_{k|gamma}^+ x / rank for vectors), 1 when the paper's quantization-noise model
/// holds. sigma^2_{k|gamma} follows the realised switches:
///   scalar  sigma^2_{k+1} = (alpha - bl)^2 sigma^2_k + G Delta_k^2 + sigma_w^2   (controlled)
///           sigma^2_{k+1} = alpha^2 sigma^2_k + sigma_w^2                         (open)
///   which with Delta_k^2 = eta sigma^2_k + eps (Algorithm 1 keeps it exactly) is the
///   paper's a_gamma sigma^2 + b_gamma: ON a = (alpha-bl)^2 + eta G, b = sigma_w^2 + G eps;
///   vector  P_{k+1} = F P F^T + W (+ B L (Delta_k^2 / 12) L^T B^T when controlled at
///           finite capacity), F = A - BL controlled, A open.
/// "Controlled" is gamma_k = 0 (and no zoom overflow); the G Delta^2 term vanishes at
/// infinite capacity. Not computed under OnLoss::kHold (outside the theory).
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
  std::int64_t transmitted_steps = 0;    ///< steps with gamma_k = 0, all paths
  std::int64_t overflow_steps = 0;
  std::int64_t clamped_steps = 0;        ///< Delta^2 clamped at kDeltaSquaredFloor
  std::int64_t frozen_paths = 0;         ///< stopped at kFreezeState / kFreezeScale
  double diverged_fraction = 0;
  bool diverged = false;                 ///< diverged_fraction > 1/2 or any frozen path
  double divergence_threshold = 0;       ///< the threshold used
  std::optional<double> tail_index;      ///< Hill estimate of the tail index of ||x_K||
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
/// on (seed, t) only and are reduced afterwards in trajectory order, so results are
/// bit-identical for any thread count. The step loop
/// allocates nothing: the scalar kernel works on fixed arrays (tested with a counting
/// operator new), the vector path on Eigen buffers sized before the loop (noalias
/// products, one preallocated eigensolver used at recorded steps only).
PlainEnsembleResult run_plain_ensemble(const SimulationConfig& config);

}  // namespace covop
