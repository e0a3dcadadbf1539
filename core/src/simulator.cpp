// The paper's Algorithms 1 and 2 (section "Algorithms"), run for real, and the plain
// Monte Carlo ensemble over them. See simulator.hpp for the conventions.
#include "covop/core/simulator.hpp"

#include <algorithm>
#include <atomic>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>
#include <thread>

#include "covop/core/draws.hpp"
#include "covop/core/errors.hpp"
#include "covop/core/linalg.hpp"
#include "covop/core/statistics.hpp"
#include "covop/core/tolerances.hpp"

namespace covop {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr int kLanes = kSimulatorLanes;  ///< work unit of the thread partition
/// Trajectories the scalar kernel advances in lockstep: up to kWide / kLanes consecutive
/// work units at once (a multiple of the draw kernel's 32-lane AVX-512 chunk).
constexpr int kWide = 64;
static_assert(kWide % kLanes == 0);

#if defined(__GNUC__)
#define COVOP_SIM_INLINE inline __attribute__((always_inline))
#else
#define COVOP_SIM_INLINE inline
#endif
constexpr double kTwoPiE = 2 * std::numbers::pi * std::numbers::e;
/// Cells per dimension are capped here: beyond 2^50 cells the quantizer is exact to the
/// last bits of any state it can see, and cell arithmetic must stay exact in doubles.
constexpr double kMaxCells = 1125899906842624.0;  // 2^50
/// Above this the Hill estimate says E||x||^4 = infinity (x^2 has an infinite variance).
constexpr double kFourthMomentTailIndex = 4;

std::string format(const char* pattern, double value) {
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, pattern, value);
  return buffer;
}

// The lane kernel (fast_floor, ScalarBlock) is compiled without -ftrapping-math: nothing in
// covop unmasks floating-point traps, and without it GCC may compute both arms of a select,
// which is what lets it vectorize the lane loop. No result changes (no value-changing
// flag: NaN/Inf semantics, rounding and contraction are as everywhere else).
#pragma GCC push_options
#pragma GCC optimize("no-trapping-math")

/// floor(q) for doubles without a libm call, so the lane loop vectorizes on plain SSE2:
/// for |q| < 2^52, (q + 2^52) - 2^52 (sign-matched) is q rounded to nearest, exactly,
/// under the default rounding mode; one compare turns it into floor. Larger |q| are
/// integers already. Equal to std::floor for every finite q.
inline double fast_floor(double q) {
  constexpr double kTwo52 = 4503599627370496.0;
  const double magic = q < 0 ? -kTwo52 : kTwo52;
  const double rounded = (q + magic) - magic;
  const double floored = rounded > q ? rounded - 1 : rounded;
  return std::fabs(q) < kTwo52 ? floored : q;
}

/// The symmetric PSD square root V diag(sqrt(max(lambda, 0))) V^T.
Matrix psd_sqrt(const Matrix& M) {
  Eigen::SelfAdjointEigenSolver<Matrix> solver(symmetrize(M));
  COVOP_DEMAND(solver.info() == Eigen::Success);
  const Vector roots = solver.eigenvalues().cwiseMax(0.0).cwiseSqrt();
  return solver.eigenvectors() * roots.asDiagonal() * solver.eigenvectors().transpose();
}

double max_eigenvalue(const Matrix& M) {
  Eigen::SelfAdjointEigenSolver<Matrix> solver(symmetrize(M), Eigen::EigenvaluesOnly);
  COVOP_DEMAND(solver.info() == Eigen::Success);
  return std::max(0.0, solver.eigenvalues().maxCoeff());
}

/// Largest integer c with c^n <= limit (limit >= 1), c <= kMaxCells.
double integer_root_floor(double limit, int n) {
  double c = std::floor(std::pow(limit, 1.0 / n));
  c = std::min(c, kMaxCells);
  auto power = [n](double base) { return std::pow(base, n); };
  while (c > 1 && power(c) > limit) c -= 1;
  while (c < kMaxCells && power(c + 1) <= limit) c += 1;
  return std::max(c, 1.0);
}

/// Everything the step loops need, computed once per configuration.
struct Loop {
  int n = 1, m = 1;
  bool scalar = true;
  bool finite = false;  ///< finite capacity: a quantizer is in the loop
  QuantizerKind kind = QuantizerKind::kIdeal;
  bool hold = false;
  QuantizerLayout layout;
  double cells = 0;   ///< per dimension
  double shift = 0;   ///< floor(cells / 2): index of the cell holding the origin's right side
  double offset = 0;  ///< 1/2 for an odd cell count (cells centred on 0), else 0
  double zoom2 = 4;
  double off_after_on = 0, off_after_off = 0, initial_off = 0;
  std::uint64_t seed = 0;
  std::int64_t steps = 0;
  // Step-size recursion: Delta^2_{k+1} = Delta^2_k * mult + add, per branch.
  double delta2_0 = 0;
  double on_mult = 0, on_add = 0, off_mult = 0, off_add = 0;
  // Scalar plant.
  double alpha = 0, b = 0, l = 0, closed = 0, sigma_w = 0, sigma_w2 = 0, sigma0 = 0, sigma02 = 0;
  double G = 0;  ///< b^2 l^2 / 12 (the paper's quant_weight)
  // Vector plant.
  Matrix A, B, neg_L, closed_loop, sqrt_W, sqrt_P0, W, P0, quant_noise;  ///< neg_L = -L; quant_noise = B L L^T B^T / 12
};

Loop make_loop(const SimulationConfig& config) {
  Loop loop;
  const Plant& plant = config.plant;
  loop.n = plant.n();
  loop.m = plant.m();
  loop.scalar = plant.scalar();
  loop.finite = config.channel.finite();
  loop.kind = config.quantizer;
  loop.hold = config.on_loss == SimulationConfig::OnLoss::kHold;
  loop.layout = quantizer_layout(config);
  loop.cells = loop.layout.cells_per_dimension;
  loop.shift = std::floor(loop.cells / 2);
  loop.offset = std::fmod(loop.cells, 2.0) == 1 ? 0.5 : 0.0;
  loop.zoom2 = config.zoom_factor * config.zoom_factor;
  loop.off_after_on = config.chain.off_after_on;
  loop.off_after_off = config.chain.off_after_off;
  loop.initial_off = config.chain.initial_off;
  loop.seed = config.seed;
  loop.steps = config.steps;

  const double capacity = config.channel.capacity_bits;
  const double epsilon = config.channel.epsilon;
  // eta = 2 pi e / 2^(2C) (the paper's Lemma 3; lyapunov::paper::eta computes the same,
  // core cannot include lyapunov). Infinite capacity: eta = 0 and no quantizer.
  const double eta = loop.finite ? kTwoPiE * std::exp2(-2 * capacity) : 0.0;
  if (loop.scalar) {
    loop.alpha = plant.A(0, 0);
    loop.b = plant.B(0, 0);
    loop.l = config.L(0, 0);
    loop.closed = loop.alpha - loop.b * loop.l;
    loop.sigma_w2 = plant.W(0, 0);
    loop.sigma_w = std::sqrt(std::max(0.0, loop.sigma_w2));
    loop.sigma02 = plant.P0(0, 0);
    loop.sigma0 = std::sqrt(std::max(0.0, loop.sigma02));
    // G = b^2 l^2 / 12 (lyapunov::paper::quant_weight).
    loop.G = loop.b * loop.b * loop.l * loop.l / 12;
    if (loop.finite) {
      // Algorithm 1: Delta_0^2 = eta sigma0^2 + eps and the recursion per branch.
      const double a2 = loop.alpha * loop.alpha;
      const double c2 = loop.closed * loop.closed;
      loop.delta2_0 = eta * loop.sigma02 + epsilon;
      loop.on_mult = c2 + eta * loop.G;
      loop.on_add = eta * loop.sigma_w2 + epsilon * (1 - c2);
      loop.off_mult = a2;
      loop.off_add = eta * loop.sigma_w2 + epsilon * (1 - a2);
    }
  } else {
    loop.A = plant.A;
    loop.B = plant.B;
    loop.neg_L = -config.L;  // (-L) x equals -(L x) bit for bit; no temporary in the step
    loop.closed_loop = plant.A - plant.B * config.L;
    loop.W = symmetrize(plant.W);
    loop.P0 = symmetrize(plant.P0);
    loop.sqrt_W = psd_sqrt(plant.W);
    loop.sqrt_P0 = psd_sqrt(plant.P0);
    const Matrix BL = plant.B * config.L;
    loop.quant_noise = BL * BL.transpose() / 12;
    if (loop.finite) {
      // Algorithm 2, per dimension: |.| = |det|.
      const double n = loop.n;
      const double det_A = std::fabs(plant.A.determinant());
      const double det_closed = std::fabs(loop.closed_loop.determinant());
      const double det_W = std::max(0.0, plant.W.determinant());
      const double det_P0 = std::max(0.0, plant.P0.determinant());
      loop.delta2_0 = eta * std::pow(det_P0, 1 / n) + epsilon;
      loop.on_mult = std::pow(det_closed, 2 / n);
      loop.off_mult = std::pow(det_A, 2 / n);
      loop.on_add = kTwoPiE * std::exp2(-2 * capacity / n) * std::pow(det_W, 1 / n) + epsilon;
      loop.off_add = loop.on_add;
    }
  }
  return loop;
}

/// Per-path outcome counters (integers: their sums do not depend on the order).
struct Counters {
  std::int64_t transmitted = 0;
  std::int64_t overflow = 0;
  std::int64_t clamped = 0;
  std::int64_t frozen = 0;
  std::int64_t diverged = 0;
  void add(const Counters& other) {
    transmitted += other.transmitted;
    overflow += other.overflow;
    clamped += other.clamped;
    frozen += other.frozen;
    diverged += other.diverged;
  }
};

/// Where per-trajectory values go: rows of `recorded` steps x N trajectories.
struct Sink {
  std::int64_t trajectories = 0;
  const std::vector<std::int64_t>* record_steps = nullptr;
  double* squared_norm = nullptr;  ///< [r * N + t] = ||x_{k_r}||^2
  double* model_ratio = nullptr;   ///< [r * N + t] = x^T P^+ x / rank (nullptr: not computed)
  double* final_norm = nullptr;    ///< [t] = ||x_K||
  double threshold = 0;
};

/// Model ratio x^2 / sigma^2 with the convention 0 / 0 = 1 (sigma^2 = 0 forces x = 0).
inline double scalar_ratio(double x2, double s2) {
  if (s2 > 0) return x2 / s2;
  return x2 == 0 ? 1.0 : kInf;
}

// ---------------------------------------------------------------------------------------
// Scalar plants: kWide trajectories in lockstep (Algorithm 1).

enum class Mode { kInfinite, kIdeal, kFinite, kZoom };

template <Mode kMode>
class ScalarBlock {
 public:
  explicit ScalarBlock(const Loop& loop) : loop_(loop) {}

  void start(std::uint64_t first, int lanes) {
    first_ = first;
    lanes_ = lanes;
    // Lanes beyond `lanes` (a partial last group) run on leftover, finite buffer entries;
    // never reported.
    z_.fill(0);
    uniform_.fill(0.5);
    drawn_pair_ = kNoPair;
    draw_step_block(loop_.seed, first, lanes, kInitialStateStep, 1, z_.data(), uniform_.data());
    for (int i = 0; i < kWide; ++i) {
      x_[i] = loop_.sigma0 * z_[i];
      delta2_[i] = loop_.delta2_0;
      sigma2_[i] = loop_.sigma02;
      u_last_[i] = 0;
      gamma_[i] = 0;
      frozen_[i] = 0;
      transmitted_[i] = overflow_[i] = clamped_[i] = 0;
    }
  }

  /// Step k -> k + 1. Branch-free over the lanes (selects and non-short-circuit masks),
  /// so that GCC vectorizes the lane loop on the baseline SSE2 target. kRecord keeps the
  /// step's details of every lane for simulate_trajectory.
  template <bool kRecord>
  COVOP_SIM_INLINE void step(std::uint64_t k) {
    // Pair layout: one draw_pair_block call covers steps 2p and 2p + 1 (draws.hpp); the
    // odd step's draws sit `lanes_` entries further on.
    const std::uint64_t pair = k >> 1;
    if (pair != drawn_pair_) {
      draw_pair_block(loop_.seed, first_, lanes_, pair, z_.data(), uniform_.data());
      drawn_pair_ = pair;
    }
    const std::size_t half = (k & 1) != 0 ? static_cast<std::size_t>(lanes_) : 0;
    const double* __restrict z_step = z_.data() + half;
    const double* __restrict u_step = uniform_.data() + half;
    const bool first_step = k == 0;
    const double alpha = loop_.alpha, b = loop_.b, l = loop_.l, closed = loop_.closed;
    const double a2 = alpha * alpha, c2 = closed * closed;
    const double sigma_w = loop_.sigma_w, sigma_w2 = loop_.sigma_w2, G = loop_.G;
    const double cells = loop_.cells, shift = loop_.shift, offset = loop_.offset;
    const double lowest = -shift, highest = cells - 1 - shift;
    const double on_mult = loop_.on_mult, on_add = loop_.on_add;
    const double off_mult = loop_.off_mult, off_add = loop_.off_add, zoom2 = loop_.zoom2;
    // SwitchChain::first at k = 0 (every lane's gamma_ is 0 then), SwitchChain::next after.
    const double threshold_after_off = first_step ? loop_.initial_off : loop_.off_after_off;
    const double threshold_after_on = first_step ? loop_.initial_off : loop_.off_after_on;
    const double hold = loop_.hold ? 1.0 : 0.0;
    if constexpr (kMode != Mode::kInfinite) {
      // Correctly rounded sqrt; simulator.cpp is built with -fno-math-errno (CMakeLists),
      // so this is a plain vector sqrt without the errno branch.
      for (int i = 0; i < kWide; ++i) delta_[i] = __builtin_sqrt(delta2_[i]);
    }
    // Masks are doubles (1 or 0), combined by products: GCC if-converts and vectorizes
    // selects on double masks, not on bools combined with & (g++ 12).
    for (int i = 0; i < kWide; ++i) {
      // OFF iff u < P(OFF | previous state), as SwitchChain::first / next.
      const double threshold = gamma_[i] != 0 ? threshold_after_off : threshold_after_on;
      const double gamma = u_step[i] < threshold ? 1.0 : 0.0;
      const double on = 1.0 - gamma;
      const double x = x_[i];
      const double delta2 = delta2_[i];
      double x_hat = x, cell = 0, overflow = 0, controlled = on;
      if constexpr (kMode != Mode::kInfinite) {
        const double delta = delta_[i];
        double j = fast_floor(x / delta + offset);
        const double inside = (j >= lowest ? 1.0 : 0.0) * (j <= highest ? 1.0 : 0.0);
        if constexpr (kMode == Mode::kFinite) j = std::min(std::max(j, lowest), highest);
        x_hat = delta * (j + 0.5 - offset);
        overflow = on * (1.0 - inside);
        if constexpr (kMode == Mode::kZoom) controlled = on * inside;
        if constexpr (kRecord) {
          cell = on != 0 ? j + shift : 0.0;
          if constexpr (kMode == Mode::kZoom) cell = overflow != 0 ? cells : cell;  // the overflow symbol
        }
      }
      const double u = controlled != 0 ? -l * x_hat : hold * u_last_[i];
      const double x_next = alpha * x + b * u + sigma_w * z_step[i];
      double delta2_next = 0, sigma2_next;
      if constexpr (kMode != Mode::kInfinite) {
        delta2_next = controlled != 0 ? delta2 * on_mult + on_add : delta2 * off_mult + off_add;
        if constexpr (kMode == Mode::kZoom) delta2_next = overflow != 0 ? delta2_next * zoom2 : delta2_next;
        sigma2_next = controlled != 0 ? c2 * sigma2_[i] + G * delta2 + sigma_w2 : a2 * sigma2_[i] + sigma_w2;
      } else {
        sigma2_next = controlled != 0 ? c2 * sigma2_[i] + sigma_w2 : a2 * sigma2_[i] + sigma_w2;
      }
      // Only a quantizer has a step Delta: at infinite capacity delta2_next stays 0 unclamped.
      double clamp = 0.0;
      if constexpr (kMode != Mode::kInfinite) {
        clamp = delta2_next < kDeltaSquaredFloor ? 1.0 : 0.0;  // 0 for NaN; NaN freezes below
        delta2_next = clamp != 0 ? kDeltaSquaredFloor : delta2_next;
      }
      // Freeze on any non-finite or runaway value (the comparisons are false for NaN).
      double healthy = (std::fabs(x_next) <= kFreezeState ? 1.0 : 0.0) * (sigma2_next <= kFreezeScale ? 1.0 : 0.0);
      if constexpr (kMode != Mode::kInfinite) healthy *= delta2_next <= kFreezeScale ? 1.0 : 0.0;
      const double live = 1.0 - frozen_[i];
      const double advance = live * healthy;
      frozen_[i] = 1.0 - advance;
      x_[i] = advance != 0 ? x_next : x;
      delta2_[i] = advance != 0 ? delta2_next : delta2;
      sigma2_[i] = advance != 0 ? sigma2_next : sigma2_[i];
      u_last_[i] = advance * controlled != 0 ? u : u_last_[i];
      gamma_[i] = gamma;
      transmitted_[i] += live * on;
      overflow_[i] += live * overflow;
      clamped_[i] += live * clamp;
      if constexpr (kRecord) {
        last_u_[i] = live != 0 ? u : 0.0;
        last_cell_[i] = cell;
        last_overflow_[i] = live * overflow;
        last_controlled_[i] = live * controlled;
        last_delta_[i] = kMode == Mode::kInfinite ? 0.0 : delta_[i];
      }
    }
  }

  int lanes() const { return lanes_; }
  double x(int i) const { return x_[i]; }
  double sigma2(int i) const { return sigma2_[i]; }
  bool frozen(int i) const { return frozen_[i] != 0; }

  void counters(int i, Counters& out) const {
    out.transmitted += static_cast<std::int64_t>(transmitted_[i]);
    out.overflow += static_cast<std::int64_t>(overflow_[i]);
    out.clamped += static_cast<std::int64_t>(clamped_[i]);
    out.frozen += frozen_[i] != 0 ? 1 : 0;
  }

  // The last step's values of lane i (record path).
  double last_gamma(int i) const { return gamma_[i]; }
  double last_u(int i) const { return last_u_[i]; }
  double last_cell(int i) const { return last_cell_[i]; }
  double last_overflow(int i) const { return last_overflow_[i]; }
  double last_controlled(int i) const { return last_controlled_[i]; }
  double last_delta(int i) const { return last_delta_[i]; }

 private:
  using Lanes = std::array<double, kWide>;
  static constexpr std::uint64_t kNoPair = ~std::uint64_t{0};
  const Loop& loop_;
  std::uint64_t first_ = 0;
  int lanes_ = 0;
  std::uint64_t drawn_pair_ = kNoPair;
  // Draws of the current pair of steps: [h * lanes_ + i] for step 2p + h (2 kWide entries).
  alignas(64) std::array<double, 2 * kWide> z_{}, uniform_{};
  // Each array below starts on a cache line (alignas applies to every declarator).
  alignas(64) Lanes x_{}, delta2_{}, delta_{}, sigma2_{}, u_last_{}, gamma_{}, frozen_{};
  Lanes transmitted_{}, overflow_{}, clamped_{};  // exact integers below 2^53
  Lanes last_u_{}, last_cell_{}, last_overflow_{}, last_controlled_{}, last_delta_{};
};

/// Runs work units [block_begin, block_end) of a scalar ensemble: trajectories [block_begin kLanes, min(block_end kLanes, N)) go through the kernel in
/// groups of kWide (the last one partial); each trajectory's values depend on (seed, t)
/// only, so the grouping changes nothing.
template <Mode kMode>
COVOP_SIM_INLINE void run_scalar_blocks_body(const Loop& loop, const Sink& sink,
                                             std::int64_t block_begin, std::int64_t block_end,
                                             Counters& counters) {
  ScalarBlock<kMode> block(loop);
  const auto& records = *sink.record_steps;
  const std::int64_t N = sink.trajectories;
  const std::int64_t end = std::min(block_end * kLanes, N);
  for (std::int64_t first = block_begin * kLanes; first < end; first += kWide) {
    const int lanes = static_cast<int>(std::min<std::int64_t>(kWide, end - first));
    block.start(static_cast<std::uint64_t>(first), lanes);
    std::size_t next_record = 0;
    for (std::int64_t k = 0;; ++k) {
      if (next_record < records.size() && records[next_record] == k) {
        double* squared = sink.squared_norm + next_record * N + first;
        double* ratio = sink.model_ratio ? sink.model_ratio + next_record * N + first : nullptr;
        for (int i = 0; i < lanes; ++i) {
          const double x2 = block.x(i) * block.x(i);
          squared[i] = x2;
          if (ratio) ratio[i] = scalar_ratio(x2, block.sigma2(i));
        }
        ++next_record;
      }
      if (k == loop.steps) break;
      block.template step<false>(static_cast<std::uint64_t>(k));
    }
    for (int i = 0; i < lanes; ++i) {
      const double magnitude = std::fabs(block.x(i));
      sink.final_norm[first + i] = magnitude;
      block.counters(i, counters);
      if (block.frozen(i) || !(magnitude <= sink.threshold)) ++counters.diverged;
    }
  }
}

// The same body compiled for baseline x86-64, AVX2 and AVX-512 and picked at run time.
// Bit-identical: simulator.cpp is built with -ffp-contract=off (no FMA contraction on the
// wider targets) and the kernel uses only correctly rounded IEEE operations and selects;
// tested by Simulator.WideKernelPathsMatchTheBaselineTrajectoryInEveryMode
// (simulate_trajectory runs the baseline path; the ensemble the widest the CPU offers).
// Not tested on a machine that lacks AVX-512: there the AVX2 path is the one compared.
template <Mode kMode>
void run_scalar_blocks_baseline(const Loop& loop, const Sink& sink, std::int64_t begin,
                                std::int64_t end, Counters& counters) {
  run_scalar_blocks_body<kMode>(loop, sink, begin, end, counters);
}

#if defined(__x86_64__) && defined(__GNUC__)
#define COVOP_SIM_X86 1
template <Mode kMode>
__attribute__((target("avx2"))) void run_scalar_blocks_avx2(const Loop& loop, const Sink& sink,
                                                            std::int64_t begin, std::int64_t end,
                                                            Counters& counters) {
  run_scalar_blocks_body<kMode>(loop, sink, begin, end, counters);
}

template <Mode kMode>
__attribute__((target("avx512f,avx512vl,avx512dq,avx512bw,prefer-vector-width=512"))) void
run_scalar_blocks_avx512(const Loop& loop, const Sink& sink, std::int64_t begin,
                         std::int64_t end, Counters& counters) {
  run_scalar_blocks_body<kMode>(loop, sink, begin, end, counters);
}
#else
#define COVOP_SIM_X86 0
#endif

enum class SimPath { kBaseline, kAvx2, kAvx512 };

SimPath select_sim_path() {
#if COVOP_SIM_X86
  __builtin_cpu_init();
  if (__builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vl") &&
      __builtin_cpu_supports("avx512dq") && __builtin_cpu_supports("avx512bw"))
    return SimPath::kAvx512;
  if (__builtin_cpu_supports("avx2")) return SimPath::kAvx2;
#endif
  return SimPath::kBaseline;
}

template <Mode kMode>
void run_scalar_blocks(const Loop& loop, const Sink& sink, std::int64_t begin, std::int64_t end,
                       Counters& counters) {
  static const SimPath path = select_sim_path();
  switch (path) {
#if COVOP_SIM_X86
    case SimPath::kAvx512: return run_scalar_blocks_avx512<kMode>(loop, sink, begin, end, counters);
    case SimPath::kAvx2: return run_scalar_blocks_avx2<kMode>(loop, sink, begin, end, counters);
#endif
    default: return run_scalar_blocks_baseline<kMode>(loop, sink, begin, end, counters);
  }
}

#pragma GCC pop_options

template <Mode kMode>
TrajectoryRecord scalar_trajectory(const Loop& loop, std::uint64_t trajectory) {
  TrajectoryRecord record;
  const std::int64_t K = loop.steps;
  record.trajectory = trajectory;
  record.x.resize(1, K + 1);
  record.u.resize(1, K);
  record.gamma.resize(K);
  record.delta.resize(K);
  record.cell.resize(K);
  record.overflow.resize(K);
  record.received.resize(K);
  record.sigma2.resize(K + 1);
  ScalarBlock<kMode> block(loop);
  block.start(trajectory, 1);
  record.x(0, 0) = block.x(0);
  record.sigma2[0] = block.sigma2(0);
  for (std::int64_t k = 0; k < K; ++k) {
    block.template step<true>(static_cast<std::uint64_t>(k));
    record.x(0, k + 1) = block.x(0);
    record.sigma2[k + 1] = block.sigma2(0);
    record.u(0, k) = block.last_u(0);
    record.gamma[k] = static_cast<int>(block.last_gamma(0));
    record.delta[k] = block.last_delta(0);
    const double cell = std::clamp(block.last_cell(0), -9.0e18, 9.0e18);
    record.cell[k] = static_cast<std::int64_t>(cell);
    record.overflow[k] = block.last_overflow(0) != 0;
    record.received[k] = block.last_controlled(0) != 0;
    if (kMode == Mode::kZoom && record.overflow[k]) ++record.zoom_events;
  }
  record.diverged = block.frozen(0);
  return record;
}

// ---------------------------------------------------------------------------------------
// Vector plants: one trajectory at a time (Algorithm 2), on preallocated buffers.

class VectorPath {
 public:
  explicit VectorPath(const Loop& loop)
      : loop_(loop),
        z_(loop.n), x_(loop.n), x_next_(loop.n), x_hat_(loop.n), u_(loop.m), u_last_(loop.m),
        cell_(loop.n), P_(loop.n, loop.n), FP_(loop.n, loop.n), P_next_(loop.n, loop.n),
        solver_(loop.n) {}

  void start(std::uint64_t trajectory) {
    trajectory_ = trajectory;
    double uniform = 0;
    draw_step_block(loop_.seed, trajectory, 1, kInitialStateStep, loop_.n, z_.data(), &uniform);
    x_.noalias() = loop_.sqrt_P0 * z_;
    P_ = loop_.P0;
    delta2_ = loop_.delta2_0;
    u_last_.setZero();
    gamma_ = 0;
    frozen_ = false;
    transmitted_ = overflow_count_ = clamped_ = 0;
  }

  void step(std::uint64_t k) {
    if (frozen_) {
      last_ = {};
      cell_.setZero();
      u_.setZero();
      return;
    }
    double uniform = 0;
    draw_step_block(loop_.seed, trajectory_, 1, k, loop_.n, z_.data(), &uniform);
    const double threshold = k == 0 ? loop_.initial_off : (gamma_ != 0 ? loop_.off_after_off : loop_.off_after_on);
    const int gamma = uniform < threshold ? 1 : 0;
    const bool on = gamma == 0;
    bool controlled = on, overflow = false;
    const double delta = std::sqrt(delta2_);
    cell_.setZero();
    if (loop_.finite) {
      const double lowest = -loop_.shift, highest = loop_.cells - 1 - loop_.shift;
      bool inside = true;
      for (int i = 0; i < loop_.n; ++i) {
        double j = fast_floor(x_[i] / delta + loop_.offset);
        inside = inside && j >= lowest && j <= highest;
        if (loop_.kind == QuantizerKind::kFinite) j = std::min(std::max(j, lowest), highest);
        x_hat_[i] = delta * (j + 0.5 - loop_.offset);
        cell_[i] = on ? j + loop_.shift : 0;
      }
      overflow = on && !inside;
      if (loop_.kind == QuantizerKind::kZoom) {
        controlled = on && inside;
        if (overflow) cell_.setConstant(loop_.cells);
      }
    } else {
      x_hat_ = x_;
    }
    if (controlled) {
      u_.noalias() = loop_.neg_L * x_hat_;
      u_last_ = u_;
    } else if (loop_.hold) {
      u_ = u_last_;
    } else {
      u_.setZero();
    }
    x_next_.noalias() = loop_.A * x_;
    x_next_.noalias() += loop_.B * u_;
    x_next_.noalias() += loop_.sqrt_W * z_;
    // P_{k+1|gamma} = F P F^T + W (+ B L (Delta_k^2 / 12) L^T B^T when controlled).
    const Matrix& F = controlled ? loop_.closed_loop : loop_.A;
    FP_.noalias() = F * P_;
    P_next_.noalias() = FP_ * F.transpose();
    P_next_ += loop_.W;
    if (controlled && loop_.finite) P_next_ += delta2_ * loop_.quant_noise;
    double delta2_next = 0;
    bool clamp = false;
    if (loop_.finite) {
      delta2_next = controlled ? delta2_ * loop_.on_mult + loop_.on_add : delta2_ * loop_.off_mult + loop_.off_add;
      if (loop_.kind == QuantizerKind::kZoom && overflow) delta2_next *= loop_.zoom2;
      clamp = delta2_next < kDeltaSquaredFloor;
      if (clamp) delta2_next = kDeltaSquaredFloor;
    }
    const double trace = P_next_.trace();
    const bool healthy = x_next_.allFinite() && x_next_.cwiseAbs().maxCoeff() <= kFreezeState &&
                         trace <= kFreezeScale && (!loop_.finite || delta2_next <= kFreezeScale);
    transmitted_ += on ? 1 : 0;
    overflow_count_ += overflow ? 1 : 0;
    clamped_ += clamp ? 1 : 0;
    last_ = {gamma, controlled, overflow, loop_.finite ? delta : 0.0};
    gamma_ = gamma;
    if (!healthy) {
      frozen_ = true;
      return;
    }
    x_.swap(x_next_);
    P_.swap(P_next_);
    delta2_ = delta2_next;
  }

  /// x^T P^+ x / rank (1 when P = 0, which forces x = 0). Recorded steps only.
  double model_ratio() {
    solver_.compute(P_);
    if (solver_.info() != Eigen::Success) return kInf;
    const Vector& lambda = solver_.eigenvalues();
    const double largest = lambda.cwiseAbs().maxCoeff();
    if (!(largest > 0)) return x_.squaredNorm() == 0 ? 1.0 : kInf;
    const double cutoff = kPsdTolerance * largest;
    double sum = 0;
    int rank = 0;
    for (int i = 0; i < loop_.n; ++i) {
      if (lambda[i] <= cutoff) continue;
      const double projection = solver_.eigenvectors().col(i).dot(x_);
      sum += projection * projection / lambda[i];
      ++rank;
    }
    return sum / rank;
  }

  const Vector& x() const { return x_; }
  const Vector& u() const { return u_; }
  const Eigen::VectorXd& cells() const { return cell_; }
  double trace_P() const { return P_.trace(); }
  bool frozen() const { return frozen_; }
  void counters(Counters& out) const {
    out.transmitted += transmitted_;
    out.overflow += overflow_count_;
    out.clamped += clamped_;
    out.frozen += frozen_ ? 1 : 0;
  }
  struct Last {
    int gamma = 0;
    bool controlled = false;
    bool overflow = false;
    double delta = 0;
  };
  const Last& last() const { return last_; }

 private:
  const Loop& loop_;
  std::uint64_t trajectory_ = 0;
  Vector z_, x_, x_next_, x_hat_, u_, u_last_, cell_;
  Matrix P_, FP_, P_next_;
  Eigen::SelfAdjointEigenSolver<Matrix> solver_;
  double delta2_ = 0;
  int gamma_ = 0;
  bool frozen_ = false;
  std::int64_t transmitted_ = 0, overflow_count_ = 0, clamped_ = 0;
  Last last_;
};

void run_vector_paths(const Loop& loop, const Sink& sink, std::int64_t begin, std::int64_t end,
                      Counters& counters) {
  VectorPath path(loop);
  const auto& records = *sink.record_steps;
  const std::int64_t N = sink.trajectories;
  for (std::int64_t t = begin; t < end; ++t) {
    path.start(static_cast<std::uint64_t>(t));
    std::size_t next_record = 0;
    for (std::int64_t k = 0;; ++k) {
      if (next_record < records.size() && records[next_record] == k) {
        sink.squared_norm[next_record * N + t] = path.x().squaredNorm();
        if (sink.model_ratio) sink.model_ratio[next_record * N + t] = path.model_ratio();
        ++next_record;
      }
      if (k == loop.steps) break;
      path.step(static_cast<std::uint64_t>(k));
    }
    const double magnitude = path.x().cwiseAbs().maxCoeff();
    sink.final_norm[t] = path.x().norm();
    path.counters(counters);
    if (path.frozen() || !(magnitude <= sink.threshold)) ++counters.diverged;
  }
}

TrajectoryRecord vector_trajectory(const Loop& loop, std::uint64_t trajectory) {
  TrajectoryRecord record;
  const std::int64_t K = loop.steps;
  const int n = loop.n;
  record.trajectory = trajectory;
  record.x.resize(n, K + 1);
  record.u.resize(loop.m, K);
  record.gamma.resize(K);
  record.delta.resize(K);
  record.cell.resize(static_cast<std::size_t>(K) * n);
  record.overflow.resize(K);
  record.received.resize(K);
  record.sigma2.resize(K + 1);
  VectorPath path(loop);
  path.start(trajectory);
  record.x.col(0) = path.x();
  record.sigma2[0] = path.trace_P();
  for (std::int64_t k = 0; k < K; ++k) {
    path.step(static_cast<std::uint64_t>(k));
    record.x.col(k + 1) = path.x();
    record.sigma2[k + 1] = path.trace_P();
    record.u.col(k) = path.u();
    const auto& last = path.last();
    record.gamma[k] = last.gamma;
    record.delta[k] = last.delta;
    for (int i = 0; i < n; ++i)
      record.cell[static_cast<std::size_t>(k) * n + i] =
          static_cast<std::int64_t>(std::clamp(path.cells()[i], -9.0e18, 9.0e18));
    record.overflow[k] = last.overflow;
    record.received[k] = last.controlled;
    if (loop.kind == QuantizerKind::kZoom && loop.finite && last.overflow) ++record.zoom_events;
  }
  record.diverged = path.frozen();
  return record;
}

Mode scalar_mode(const Loop& loop) {
  if (!loop.finite) return Mode::kInfinite;
  switch (loop.kind) {
    case QuantizerKind::kIdeal: return Mode::kIdeal;
    case QuantizerKind::kFinite: return Mode::kFinite;
    case QuantizerKind::kZoom: return Mode::kZoom;
  }
  return Mode::kIdeal;
}

void run_units(const Loop& loop, const Sink& sink, std::int64_t begin, std::int64_t end, Counters& counters) {
  if (!loop.scalar) return run_vector_paths(loop, sink, begin, end, counters);
  switch (scalar_mode(loop)) {
    case Mode::kInfinite: return run_scalar_blocks<Mode::kInfinite>(loop, sink, begin, end, counters);
    case Mode::kIdeal: return run_scalar_blocks<Mode::kIdeal>(loop, sink, begin, end, counters);
    case Mode::kFinite: return run_scalar_blocks<Mode::kFinite>(loop, sink, begin, end, counters);
    case Mode::kZoom: return run_scalar_blocks<Mode::kZoom>(loop, sink, begin, end, counters);
  }
}

void check_matrix(const Matrix& M, Eigen::Index rows, Eigen::Index cols, const std::string& field) {
  if (M.rows() != rows || M.cols() != cols)
    throw InputError(field, "expected " + std::to_string(rows) + "x" + std::to_string(cols) + ", got " +
                                std::to_string(M.rows()) + "x" + std::to_string(M.cols()));
  if (!all_finite(M)) throw InputError(field, "entries must be finite");
}

void check_probability(double p, const std::string& field) {
  if (!(p >= 0 && p <= 1)) throw InputError(field, "must lie in [0, 1], got " + std::to_string(p));
}

}  // namespace

// -----------------------------------------------------------------------------------------

std::string_view to_string(SimulationConfig::OnLoss on_loss) {
  switch (on_loss) {
    case SimulationConfig::OnLoss::kZero: return "zero";
    case SimulationConfig::OnLoss::kHold: return "hold";
  }
  return "unknown";
}

SimulationConfig::OnLoss on_loss_from_string(std::string_view name, const std::string& field) {
  for (const auto value : {SimulationConfig::OnLoss::kZero, SimulationConfig::OnLoss::kHold})
    if (name == to_string(value)) return value;
  throw InputError(field, "unknown on-loss rule '" + std::string(name) + "' (allowed: zero, hold)");
}

std::vector<std::int64_t> default_record_steps(std::int64_t steps) {
  std::vector<std::int64_t> out;
  if (steps < 1) return {0};
  for (int i = 1; i <= 10; ++i) {
    const auto k = static_cast<std::int64_t>(std::llround(std::pow(static_cast<double>(steps), i / 10.0)));
    const std::int64_t clamped = std::clamp<std::int64_t>(k, 1, steps);
    if (out.empty() || clamped > out.back()) out.push_back(clamped);
  }
  if (out.back() != steps) out.push_back(steps);
  return out;
}

void SimulationConfig::validate() const {
  const Plant& p = plant;
  if (p.A.rows() < 1 || p.A.rows() != p.A.cols())
    throw InputError("simulation.plant.A", "must be square and non-empty, got " + std::to_string(p.A.rows()) +
                                               "x" + std::to_string(p.A.cols()));
  const Eigen::Index n = p.A.rows();
  if (!all_finite(p.A)) throw InputError("simulation.plant.A", "entries must be finite");
  if (p.B.rows() != n || p.B.cols() < 1)
    throw InputError("simulation.plant.B", "expected " + std::to_string(n) + " rows and at least one column, got " +
                                               std::to_string(p.B.rows()) + "x" + std::to_string(p.B.cols()));
  if (!all_finite(p.B)) throw InputError("simulation.plant.B", "entries must be finite");
  const Eigen::Index m = p.B.cols();
  check_matrix(p.W, n, n, "simulation.plant.W");
  check_matrix(p.P0, n, n, "simulation.plant.P0");
  if (!is_positive_semidefinite(p.W)) throw InputError("simulation.plant.W", "must be symmetric positive semidefinite");
  if (!is_positive_semidefinite(p.P0)) throw InputError("simulation.plant.P0", "must be symmetric positive semidefinite");
  check_matrix(L, m, n, "simulation.L");
  check_probability(chain.off_after_on, "simulation.chain.off_after_on");
  check_probability(chain.off_after_off, "simulation.chain.off_after_off");
  check_probability(chain.initial_off, "simulation.chain.initial_off");
  if (!(channel.capacity_bits >= 0))
    throw InputError("simulation.channel.capacity_bits", "must be >= 0 (infinity allowed), got " +
                                                             std::to_string(channel.capacity_bits));
  if (!(channel.epsilon >= 0) || !std::isfinite(channel.epsilon))
    throw InputError("simulation.channel.epsilon", "must be finite and >= 0, got " + std::to_string(channel.epsilon));
  if (!(zoom_factor > 1) || !std::isfinite(zoom_factor))
    throw InputError("simulation.zoom_factor", "must be finite and > 1, got " + std::to_string(zoom_factor));
  if (trajectories < 1)
    throw InputError("simulation.trajectories", "must be >= 1, got " + std::to_string(trajectories));
  if (steps < 1 || steps > kMaxSimulationSteps)
    throw InputError("simulation.steps", "must be in [1, 2^40 - 1], got " + std::to_string(steps));
  if (threads < 1) throw InputError("simulation.threads", "must be >= 1, got " + std::to_string(threads));
  for (std::size_t i = 0; i < record_steps.size(); ++i) {
    const std::int64_t k = record_steps[i];
    if (k < 0 || k > steps)
      throw InputError("simulation.record_steps", "each step must be in [0, steps = " + std::to_string(steps) +
                                                      "], got " + std::to_string(k));
    if (i > 0 && k <= record_steps[i - 1])
      throw InputError("simulation.record_steps", "must be strictly increasing, got " +
                                                      std::to_string(record_steps[i - 1]) + " then " + std::to_string(k));
  }
  if (!(divergence_threshold >= 0) || !(divergence_threshold < kFreezeState))
    throw InputError("simulation.divergence_threshold",
                     "must be in [0, 1e150) (0: the default), got " + std::to_string(divergence_threshold));
  if (!(confidence > 0 && confidence < 1))
    throw InputError("simulation.confidence", "must lie in (0, 1), got " + std::to_string(confidence));
  if (hill_top < 0 || (hill_top > 0 && hill_top >= trajectories))
    throw InputError("simulation.hill_top", "must be 0 (default) or in [1, trajectories), got " + std::to_string(hill_top));
}

std::vector<std::int64_t> SimulationConfig::resolved_record_steps() const {
  return record_steps.empty() ? default_record_steps(steps) : record_steps;
}

double SimulationConfig::resolved_divergence_threshold() const {
  if (divergence_threshold > 0) return divergence_threshold;
  const double scale = std::sqrt(std::max(max_eigenvalue(plant.P0), max_eigenvalue(plant.W)));
  return scale > 0 ? 1e3 * scale : 1e3;
}

QuantizerLayout quantizer_layout(const SimulationConfig& config) {
  QuantizerLayout layout;
  if (!config.channel.finite()) return layout;
  layout.active = true;
  const int n = config.plant.n();
  // floor(2^C) symbols per channel use, capped so that cell arithmetic stays exact.
  const double symbols = std::floor(std::exp2(std::min(config.channel.capacity_bits, 50.0 * n)));
  if (config.quantizer == QuantizerKind::kZoom) {
    layout.overflow_symbol = true;
    layout.cells_per_dimension = std::max(2.0, integer_root_floor(std::max(1.0, symbols - 1), n));
    layout.bits_used = std::log2(std::pow(layout.cells_per_dimension, n) + 1);
  } else {
    layout.cells_per_dimension = std::max(2.0, integer_root_floor(std::max(1.0, symbols), n));
    layout.bits_used = n * std::log2(layout.cells_per_dimension);
  }
  return layout;
}

TrajectoryRecord simulate_trajectory(const SimulationConfig& config, std::uint64_t trajectory) {
  config.validate();
  const Loop loop = make_loop(config);
  TrajectoryRecord record;
  if (!loop.scalar) {
    record = vector_trajectory(loop, trajectory);
  } else {
    switch (scalar_mode(loop)) {
      case Mode::kInfinite: record = scalar_trajectory<Mode::kInfinite>(loop, trajectory); break;
      case Mode::kIdeal: record = scalar_trajectory<Mode::kIdeal>(loop, trajectory); break;
      case Mode::kFinite: record = scalar_trajectory<Mode::kFinite>(loop, trajectory); break;
      case Mode::kZoom: record = scalar_trajectory<Mode::kZoom>(loop, trajectory); break;
    }
  }
  // Diverged: frozen (recorded as non-finite-bound) or beyond the threshold at the end.
  const double threshold = config.resolved_divergence_threshold();
  const double last = record.x.col(record.x.cols() - 1).cwiseAbs().maxCoeff();
  record.diverged = record.diverged || !(last <= threshold);
  return record;
}

PlainEnsembleResult run_plain_ensemble(const SimulationConfig& config) {
  config.validate();
  const Loop loop = make_loop(config);
  const std::vector<std::int64_t> records = config.resolved_record_steps();
  const std::int64_t N = config.trajectories;
  const auto R = static_cast<std::int64_t>(records.size());
  const bool model = config.on_loss == SimulationConfig::OnLoss::kZero;

  PlainEnsembleResult result;
  result.quantizer = loop.layout;
  result.bits_used = loop.layout.bits_used;
  result.trajectory_steps = N * config.steps;
  result.divergence_threshold = config.resolved_divergence_threshold();

  std::vector<double> squared(static_cast<std::size_t>(R * N));
  std::vector<double> ratio(model ? static_cast<std::size_t>(R * N) : 0);
  std::vector<double> final_norm(static_cast<std::size_t>(N));
  Sink sink;
  sink.trajectories = N;
  sink.record_steps = &records;
  sink.squared_norm = squared.data();
  sink.model_ratio = model ? ratio.data() : nullptr;
  sink.final_norm = final_norm.data();
  sink.threshold = result.divergence_threshold;

  // Work units: lane blocks (scalar) or single trajectories (vector), claimed in chunks of
  // kChunk consecutive units from a shared counter (a thread that starts late, or runs on a
  // busier core, simply claims fewer). What a unit computes depends on (seed, t) only, it
  // writes only its own trajectories' slots, and the counters are integer sums, so the
  // results are bit-identical for any thread count and any claiming order.
  const std::int64_t units = loop.scalar ? (N + kLanes - 1) / kLanes : N;
  const int threads = static_cast<int>(std::min<std::int64_t>(config.threads, units));
  std::vector<Counters> counters(static_cast<std::size_t>(threads));
  constexpr std::int64_t kChunk = 64;  // 1024 trajectories (scalar), 64 (vector)

  const auto started = std::chrono::steady_clock::now();
  // Own cache lines: the claim counter is hit once per chunk by every thread.
  struct alignas(64) Shared {
    std::atomic<std::int64_t> next{0};  ///< first unclaimed unit
    alignas(64) std::atomic<std::int64_t> done{0};  ///< units finished (progress only)
  } shared;
  auto worker = [&](int t) {
    // Counted on this thread's stack and stored once: adjacent Counters of the shared vector
    // would share cache lines between threads.
    Counters local;
    for (;;) {
      if (config.cancel && config.cancel->load(std::memory_order_relaxed)) break;
      const std::int64_t begin = shared.next.fetch_add(kChunk, std::memory_order_relaxed);
      if (begin >= units) break;
      const std::int64_t end = std::min(units, begin + kChunk);
      run_units(loop, sink, begin, end, local);
      const std::int64_t now = shared.done.fetch_add(end - begin, std::memory_order_relaxed) + (end - begin);
      if (t == 0 && config.progress) config.progress(static_cast<double>(now) / static_cast<double>(units));
    }
    counters[t] = local;
  };
  {
    // The calling thread is worker 0 and starts at once; the others join as they come up.
    std::vector<std::thread> pool;
    pool.reserve(static_cast<std::size_t>(threads - 1));
    for (int t = 1; t < threads; ++t) pool.emplace_back(worker, t);
    worker(0);
    for (auto& th : pool) th.join();
  }
  if (config.cancel && config.cancel->load()) throw Cancelled("simulation cancelled");
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();

  Counters total;
  for (const auto& c : counters) total.add(c);
  result.transmitted_steps = total.transmitted;
  result.overflow_steps = loop.finite ? total.overflow : 0;
  result.overflow_fraction =
      total.transmitted > 0 ? static_cast<double>(result.overflow_steps) / static_cast<double>(total.transmitted) : 0.0;
  result.clamped_steps = total.clamped;
  result.frozen_paths = total.frozen;
  result.diverged_fraction = static_cast<double>(total.diverged) / static_cast<double>(N);
  result.diverged = result.diverged_fraction > 0.5 || total.frozen > 0;

  // Reductions in trajectory order (independent of the thread split).
  static constexpr double kProbs[] = {0.05, 0.25, 0.5, 0.75, 0.95, 0.98, 0.99};
  std::vector<double> check_means, check_errors;
  for (std::int64_t r = 0; r < R; ++r) {
    const std::span<const double> values(squared.data() + r * N, static_cast<std::size_t>(N));
    const std::vector<double> q = quantiles(values, kProbs);
    MomentEstimate estimate;
    estimate.k = records[r];
    estimate.mean = sample_mean(values);
    estimate.standard_error = standard_error(values);
    estimate.q05 = q[0];
    estimate.q25 = q[1];
    estimate.median = q[2];
    estimate.q75 = q[3];
    estimate.q95 = q[4];
    estimate.q98 = q[5];
    estimate.q99 = q[6];
    result.moments.push_back(estimate);
    if (model) {
      const std::span<const double> ratios(ratio.data() + r * N, static_cast<std::size_t>(N));
      check_means.push_back(sample_mean(ratios));
      check_errors.push_back(standard_error(ratios));
    }
  }
  if (model) {
    const auto intervals = bonferroni_normal_intervals(check_means, check_errors, config.confidence);
    for (std::int64_t r = 0; r < R; ++r)
      result.model_check.push_back({records[r], check_means[r], check_errors[r], intervals[r].first, intervals[r].second});
  }
  result.hill_top = config.hill_top > 0 ? config.hill_top : default_hill_top(N);
  result.tail_index = hill_tail_index(final_norm, result.hill_top);

  // Warnings, each saying what cannot be trusted and why.
  if (loop.finite && result.bits_used > config.channel.capacity_bits * (1 + kBoundRelativeSlack))
    result.warnings.push_back("the quantizer uses " + format("%.4g", result.bits_used) +
                              " bits per step (at least 2 cells per dimension), more than the capacity " +
                              format("%.4g", config.channel.capacity_bits));
  if (!model)
    result.warnings.push_back("on-loss 'hold' (last received input) is outside the paper's theory; "
                              "the model check is not computed");
  if (result.tail_index && *result.tail_index < kFourthMomentTailIndex)
    result.warnings.push_back("Hill tail index of ||x_K|| is " + format("%.3g", *result.tail_index) +
                              " < 4: E||x||^4 appears infinite, so the standard error and any confidence "
                              "interval of the mean of ||x||^2 cannot be trusted (use the median, the "
                              "model check, or the conditional/importance estimators)");
  if (result.diverged)
    result.warnings.push_back("the loop diverged: " + format("%.4g", 100 * result.diverged_fraction) +
                              "% of paths end beyond " + format("%.3g", result.divergence_threshold) +
                              " or ran away (frozen past 1e150: " + std::to_string(result.frozen_paths) + ")");
  else if (total.diverged > 0)
    result.warnings.push_back(format("%.4g", 100 * result.diverged_fraction) + "% of paths end beyond " +
                              format("%.3g", result.divergence_threshold));
  if (result.clamped_steps > 0)
    result.warnings.push_back("Delta^2 fell below 0 in the step recursion (large epsilon) and was clamped at "
                              "1e-200 on " + std::to_string(result.clamped_steps) + " steps");
  return result;
}

}  // namespace covop
