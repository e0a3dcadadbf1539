// Switch-sequence estimators of the loop's second moment (see switch_estimators.hpp).
#include "covop/core/switch_estimators.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <thread>

#include "covop/core/errors.hpp"
#include "covop/core/option_error.hpp"
#include "covop/core/network.hpp"
#include "covop/core/random.hpp"
#include "covop/core/statistics.hpp"
#include "covop/core/tolerances.hpp"

namespace covop {
namespace {

/// The per-mode recursion behind both model types: apply(i, y) = a_i y (scalar) or
/// F_i y F_i^T (vector), forcing(i) = b_i or W, value(y) = y or trace y.
struct ScalarOps {
  const ScalarModeModel& m;
  using State = double;
  State initial() const { return m.s0; }
  State forcing(int i) const { return m.b[i]; }
  void apply(int i, State& y) const { y *= m.a[i]; }
  double value(const State& y) const { return y; }
};

/// (P, Delta^2) of the vector model, an affine state: only the operations the
/// estimators need.
struct VectorState {
  Matrix P;
  double d = 0;
  VectorState& operator+=(const VectorState& o) {
    P += o.P;
    d += o.d;
    return *this;
  }
  VectorState& operator/=(double v) {
    P /= v;
    d /= v;
    return *this;
  }
};

struct VectorOps {
  const VectorModeModel& m;
  using State = VectorState;
  State initial() const { return {m.P0, m.quantized() ? m.d0 : 0.0}; }
  State forcing(int) const { return {m.W, m.quantized() ? m.step_forcing : 0.0}; }
  void apply(int i, State& y) const {
    Matrix next = m.F[i] * y.P * m.F[i].transpose();
    if (m.quantized()) {
      if (i == 0) next += y.d * m.noise_direction;  // the step used at this (ON) step
      y.d *= m.step_factor[i];
    }
    y.P = std::move(next);
  }
  double value(const State& y) const { return y.P.trace(); }
};

/// The jump system's conditional second moment of z given the modes (network.hpp):
/// Z+ = F_i Z F_i^T + E W E^T, Z_0 = diag(P0, 0); the value is the trace of the plant block.
struct JumpOps {
  const JumpSystem& s;
  Matrix Z0;
  using State = Matrix;
  State initial() const { return Z0; }
  State forcing(int i) const { return s.noise_in(i); }
  void apply(int i, State& y) const { y = s.F[i] * y * s.F[i].transpose(); }
  double value(const State& y) const { return y.topLeftCorner(s.n, s.n).trace(); }
};

/// The paper's two-state loss chain as the estimators' mode chain.
struct TwoStateChain {
  const SwitchChain& c;
  int modes() const { return 2; }
  double transition(int i, int j) const { return c.transition(i, j); }
  double initial(int s) const { return c.initial(s); }
  int next(int i, double u) const { return c.next(i, u); }
  int first(double u) const { return c.first(u); }
  /// P(mode_m = s) for m = 0..steps.
  std::vector<std::vector<double>> marginals(std::int64_t steps) const {
    const std::vector<double> off = off_marginals(c, steps);
    std::vector<std::vector<double>> out;
    for (const double o : off) out.push_back({1.0 - o, o});
    return out;
  }
};

/// The jump system's mode chain, drawn as lyapunov::simulate_jump draws it (ModeSampler).
struct JumpChain {
  const JumpSystem& s;
  ModeSampler sampler;
  explicit JumpChain(const JumpSystem& system) : s(system), sampler(system) {}
  int modes() const { return s.modes(); }
  double transition(int i, int j) const { return s.transition(i, j); }
  double initial(int j) const { return s.initial(j); }
  int next(int i, double u) const { return sampler.next(i, u); }
  int first(double u) const { return sampler.first(u); }
  std::vector<std::vector<double>> marginals(std::int64_t steps) const {
    std::vector<std::vector<double>> out;
    Vector mu = s.initial;
    for (std::int64_t m = 0; m <= steps; ++m) {
      out.emplace_back(mu.data(), mu.data() + mu.size());
      mu = (mu.transpose() * s.transition).transpose();
    }
    return out;
  }
};

std::int64_t last_step(const SwitchSampling& s) { return s.record_steps.back(); }

/// Runs body(path) for every path over a fixed block partition of threads.
template <class Body>
void for_each_path(const SwitchSampling& sampling, Body body) {
  const int threads = static_cast<int>(std::min<std::int64_t>(sampling.threads, sampling.paths));
  const std::int64_t block = (sampling.paths + threads - 1) / threads;
  std::atomic<std::int64_t> done{0};
  auto worker = [&](int t) {
    const std::int64_t begin = t * block, end = std::min(sampling.paths, begin + block);
    for (std::int64_t i = begin; i < end; ++i) {
      if ((i - begin) % 1024 == 0 && sampling.cancel && sampling.cancel->load(std::memory_order_relaxed)) break;
      body(i);
      if ((i - begin) % 1024 == 1023 || i + 1 == end) {
        const std::int64_t now = done.fetch_add(1024) + 1024;
        if (t == 0 && sampling.progress)
          sampling.progress(std::min(1.0, static_cast<double>(now) / static_cast<double>(sampling.paths)));
      }
    }
  };
  {
    // The calling thread is worker 0 (it reports progress, and a caller's signal checks
    // run there).
    std::vector<std::thread> pool;
    for (int t = 1; t < threads; ++t) pool.emplace_back(worker, t);
    worker(0);
    for (auto& th : pool) th.join();
  }
  if (sampling.cancel && sampling.cancel->load()) throw Cancelled("simulation cancelled");
}

void finish(SwitchEstimate& e) {
  e.effective_sample_size.clear();
  e.largest_share.clear();
  e.tail_index.clear();
  for (const auto& xs : e.samples) {
    const WeightDiagnostics d = weight_diagnostics(xs);
    e.effective_sample_size.push_back(d.effective_sample_size);
    e.largest_share.push_back(d.largest_share);
    e.tail_index.push_back(d.tail_index);
  }
}

template <class Ops, class Chain>
SwitchEstimate conditional(const Ops& ops, const Chain& chain, const SwitchSampling& sampling) {
  sampling.validate();
  const auto start = std::chrono::steady_clock::now();
  SwitchEstimate e;
  e.estimator = MonteCarloEstimator::kConditional;
  e.steps = sampling.record_steps;
  e.samples.assign(e.steps.size(), std::vector<double>(sampling.paths));
  const std::int64_t K = last_step(sampling);
  for_each_path(sampling, [&](std::int64_t path) {
    const PhiloxStream rng(sampling.seed, static_cast<std::uint64_t>(path));
    typename Ops::State y = ops.initial();
    std::size_t r = 0;
    int mode = 0;
    for (std::int64_t k = 0; k < K; ++k) {
      const double u = rng.uniform(static_cast<std::uint64_t>(k));
      mode = k == 0 ? chain.first(u) : chain.next(mode, u);
      ops.apply(mode, y);
      y += ops.forcing(mode);
      while (r < e.steps.size() && e.steps[r] == k + 1) e.samples[r++][path] = ops.value(y);
    }
  });
  finish(e);
  e.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return e;
}

/// The homogeneous proposal: a two-state chain.
struct ChainProposal {
  const SwitchChain& proposal;
  double initial(int s) const { return proposal.initial(s); }
  int first(double u) const { return proposal.first(u); }
  /// Draws the next mode, applies it to the segment state and returns log(T / T~).
  template <class Ops, class Chain>
  int step(const Ops& ops, const Chain& chain, int mode, typename Ops::State& segment, double u,
           double& log_ratio) const {
    const int next = proposal.next(mode, u);
    // The proposal drew this transition, so its probability is positive.
    log_ratio = std::log(chain.transition(mode, next) / proposal.transition(mode, next));
    ops.apply(next, segment);
    return next;
  }
};

/// The state-dependent value proposal of ValueTilt (vector model only).
struct ValueProposal {
  const ValueTilt& tilt;
  double initial(int s) const { return tilt.initial[s]; }
  int first(double u) const { return u < tilt.initial[1] ? 1 : 0; }
  int step(const VectorOps& ops, const TwoStateChain& chain, int mode, VectorState& segment, double u,
           double& log_ratio) const {
    std::array<VectorState, 2> image = {segment, segment};
    std::array<double, 2> mass{};
    double total = 0;
    for (int j = 0; j < 2; ++j) {
      ops.apply(j, image[j]);
      const double g = std::max(0.0, image[j].P.cwiseProduct(tilt.value[j]).sum());
      mass[j] = chain.transition(mode, j) * (std::isfinite(g) ? g : 0.0);
      total += mass[j];
    }
    int next;
    if (!(total > 0) || !std::isfinite(total)) {
      next = chain.next(mode, u);  // nothing to steer by: the loss chain's own row
      log_ratio = 0.0;
    } else {
      next = u < mass[1] / total ? 1 : 0;
      if (!(mass[next] > 0)) next = 1 - next;  // u fell on a boundary of a zero-mass move
      log_ratio = std::log(chain.transition(mode, next) * total / mass[next]);
    }
    segment = std::move(image[next]);
    return next;
  }
};

/// The value proposal over a jump system's modes (JumpValueTilt): the next mode j with
/// probability proportional to P_ij <G_j, Y>, G_j = F_j^T Z_j F_j (= <Z_j, F_j Y F_j^T>,
/// precomputed so that only the drawn mode is applied to Y).
struct JumpValueProposal {
  const JumpValueTilt& tilt;
  std::vector<Matrix> G;
  Vector initial_cumulative;
  JumpValueProposal(const JumpValueTilt& t, const JumpSystem& s) : tilt(t) {
    for (int j = 0; j < s.modes(); ++j) G.push_back(s.F[j].transpose() * t.value[j] * s.F[j]);
    initial_cumulative = t.initial;
    for (Eigen::Index j = 1; j < initial_cumulative.size(); ++j) initial_cumulative(j) += initial_cumulative(j - 1);
  }
  double initial(int s) const { return tilt.initial(s); }
  int first(double u) const { return ModeSampler::draw(initial_cumulative, u); }
  int step(const JumpOps& ops, const JumpChain& chain, int mode, Matrix& segment, double u, double& log_ratio) const {
    const int k = chain.modes();
    std::vector<double> mass(static_cast<std::size_t>(k), 0.0);
    double total = 0;
    for (int j = 0; j < k; ++j) {
      const double t = chain.transition(mode, j);
      if (t == 0.0) continue;
      const double g = std::max(0.0, G[j].cwiseProduct(segment).sum());
      mass[j] = t * (std::isfinite(g) ? g : 0.0);
      total += mass[j];
    }
    int next;
    if (!(total > 0) || !std::isfinite(total)) {
      next = chain.next(mode, u);  // nothing to steer by: the chain's own row
      log_ratio = 0.0;
    } else {
      next = 0;
      double cumulative = mass[0] / total;
      while (next + 1 < k && (u > cumulative || mass[next] == 0.0)) cumulative += mass[++next] / total;
      while (mass[next] == 0.0 && next > 0) --next;  // u at the very top: the last move of positive mass
      log_ratio = std::log(chain.transition(mode, next) * total / mass[next]);
    }
    ops.apply(next, segment);
    return next;
  }
};

template <class Ops, class Chain, class Proposal>
SwitchEstimate importance(const Ops& ops, const Chain& chain, const Proposal& proposal,
                          const SwitchSampling& sampling, std::string tilt) {
  sampling.validate();
  const auto start = std::chrono::steady_clock::now();
  SwitchEstimate e;
  e.estimator = MonteCarloEstimator::kImportance;
  e.tilt = std::move(tilt);
  e.steps = sampling.record_steps;
  e.samples.assign(e.steps.size(), std::vector<double>(sampling.paths));
  const std::int64_t K = last_step(sampling);
  // r_m(s) = pi_m(s) / q~(s): the start of a segment beginning at time m.
  const std::vector<std::vector<double>> marginal = chain.marginals(K);
  for (int s = 0; s < chain.modes(); ++s)
    if (proposal.initial(s) <= 0)
      throw std::invalid_argument("importance_estimate: the proposal must start in every state");
  auto ratio = [&](std::int64_t m, int s) { return marginal[m][s] / proposal.initial(s); };
  // A chain started in its stationary law (Bernoulli, or Markov from pi): the marginals are
  // constant up to rounding (1e-12 relative: a bias far below any Monte Carlo error).
  double largest = 0;
  for (const double v : marginal[0]) largest = std::max(largest, v);
  bool stationary = true;
  for (std::int64_t m = 1; m <= K && stationary; ++m)
    for (int s = 0; s < chain.modes() && stationary; ++s)
      stationary =
          std::abs(marginal[m][s] - marginal[0][s]) <= internal::kStationaryMarginalTolerance * largest;
  for_each_path(sampling, [&](std::int64_t path) {
    const PhiloxStream rng(sampling.seed, static_cast<std::uint64_t>(path));
    std::vector<double> h(K + 1, 0.0), init(K + 1, 0.0);
    int mode = 0, first = 0;
    // Over hundreds of steps the likelihood ratio and the products under- and overflow
    // separately (tilted paths are OFF-heavy: prod a ~ 10.89^400) while their product
    // stays moderate; so both are carried as log-scale times a normalised state.
    double log_w = 0.0;  // log of the transitions' likelihood ratio so far (w'_L)
    typename Ops::State segment, from_start = ops.initial();
    double log_segment = 0.0, log_from_start = 0.0;
    auto normalise = [&ops](typename Ops::State& y, double& log_scale) {
      const double v = ops.value(y);
      if (v > 0 && std::isfinite(v)) {
        y /= v;
        log_scale += std::log(v);
      }
    };
    normalise(from_start, log_from_start);
    for (std::int64_t L = 1; L <= K; ++L) {
      const double u = rng.uniform(static_cast<std::uint64_t>(L - 1));
      if (L == 1) {
        mode = first = proposal.first(u);
        segment = ops.forcing(mode);
        log_segment = 0.0;
      } else {
        double log_ratio = 0.0;
        mode = proposal.step(ops, chain, mode, segment, u, log_ratio);
        log_w += log_ratio;
      }
      normalise(segment, log_segment);
      h[L] = std::exp(log_w + log_segment) * ops.value(segment);
      ops.apply(mode, from_start);  // prod_{j < L} a_{gamma_j} applied to s_0 (P_0)
      normalise(from_start, log_from_start);
      init[L] = std::exp(log_w + log_from_start) * ops.value(from_start);
    }
    if (stationary) {
      // Constant segment-start ratios: sum_L ratio h[L] is a prefix sum, O(K) for all steps.
      double prefix = 0.0;
      std::size_t r = 0;
      for (std::int64_t L = 1; L <= K && r < e.steps.size(); ++L) {
        prefix += h[L];
        while (r < e.steps.size() && e.steps[r] == L) {
          e.samples[r][path] = ratio(0, first) * init[L] + ratio(0, first) * prefix;
          ++r;
        }
      }
    } else {
      for (std::size_t r = 0; r < e.steps.size(); ++r) {
        const std::int64_t k = e.steps[r];
        double x = ratio(0, first) * init[k];
        for (std::int64_t L = 1; L <= k; ++L) x += ratio(k - L, first) * h[L];
        e.samples[r][path] = x;
      }
    }
  });
  finish(e);
  e.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return e;
}

template <class Ops>
void enumerate(const Ops& ops, const SwitchChain& chain, int depth, int steps, int mode,
               double probability, const typename Ops::State& y, std::vector<double>& out) {
  out[depth] += probability * ops.value(y);
  if (depth == steps) return;
  for (int next = 0; next < 2; ++next) {
    const double p = depth == 0 ? chain.initial(next) : chain.transition(mode, next);
    if (p == 0.0) continue;
    typename Ops::State z = y;
    ops.apply(next, z);
    z += ops.forcing(next);
    enumerate(ops, chain, depth + 1, steps, next, probability * p, z, out);
  }
}

template <class Ops>
std::vector<double> enumerate_all(const Ops& ops, const SwitchChain& chain, int steps) {
  if (steps < 0 || steps > 20)
    throw std::invalid_argument("enumerate_second_moment: steps must be in [0, 20] (2^steps sequences)");
  std::vector<double> out(steps + 1, 0.0);
  enumerate(ops, chain, 0, steps, 0, 1.0, ops.initial(), out);
  return out;
}

}  // namespace

void SwitchSampling::validate() const {
  if (paths < 1) throw option_error("SwitchSampling.paths", "must be >= 1", paths);
  if (threads < 1) throw option_error("SwitchSampling.threads", "must be >= 1", threads);
  if (record_steps.empty()) throw option_error("SwitchSampling.record_steps", "must not be empty");
  if (!std::is_sorted(record_steps.begin(), record_steps.end()) || record_steps.front() < 1)
    throw option_error("SwitchSampling.record_steps", "must be sorted and >= 1");
}

std::vector<double> off_marginals(const SwitchChain& chain, std::int64_t steps) {
  std::vector<double> off(steps + 1);
  off[0] = chain.initial_off;
  for (std::int64_t k = 0; k < steps; ++k)
    off[k + 1] = off[k] * chain.off_after_off + (1.0 - off[k]) * chain.off_after_on;
  return off;
}

SwitchEstimate conditional_estimate(const ScalarModeModel& model, const SwitchChain& chain,
                                    const SwitchSampling& sampling) {
  return conditional(ScalarOps{model}, TwoStateChain{chain}, sampling);
}
SwitchEstimate conditional_estimate(const VectorModeModel& model, const SwitchChain& chain,
                                    const SwitchSampling& sampling) {
  return conditional(VectorOps{model}, TwoStateChain{chain}, sampling);
}
SwitchEstimate importance_estimate(const ScalarModeModel& model, const SwitchChain& chain,
                                   const SwitchChain& proposal, const SwitchSampling& sampling,
                                   std::string tilt_description) {
  return importance(ScalarOps{model}, TwoStateChain{chain}, ChainProposal{proposal}, sampling, std::move(tilt_description));
}
SwitchEstimate importance_estimate(const VectorModeModel& model, const SwitchChain& chain,
                                   const SwitchChain& proposal, const SwitchSampling& sampling,
                                   std::string tilt_description) {
  return importance(VectorOps{model}, TwoStateChain{chain}, ChainProposal{proposal}, sampling, std::move(tilt_description));
}
SwitchEstimate importance_estimate(const VectorModeModel& model, const SwitchChain& chain,
                                   const ValueTilt& tilt, const SwitchSampling& sampling,
                                   std::string tilt_description) {
  const int n = static_cast<int>(model.F[0].rows());
  for (int j = 0; j < 2; ++j) {
    if (tilt.value[j].rows() != n || tilt.value[j].cols() != n || !tilt.value[j].allFinite())
      throw std::invalid_argument("importance_estimate: ValueTilt.value must be two finite n x n matrices");
    if (!(tilt.initial[j] > 0)) throw std::invalid_argument("importance_estimate: ValueTilt.initial must be > 0");
  }
  return importance(VectorOps{model}, TwoStateChain{chain}, ValueProposal{tilt}, sampling, std::move(tilt_description));
}

namespace {

Matrix initial_augmented(const JumpSystem& system, const Matrix& P0) {
  if (P0.rows() != system.n || P0.cols() != system.n || !P0.allFinite())
    throw std::invalid_argument("jump estimators: P0 must be a finite n x n matrix");
  Matrix Z0 = Matrix::Zero(system.N(), system.N());
  Z0.topLeftCorner(system.n, system.n) = P0;
  return Z0;
}

}  // namespace

SwitchEstimate conditional_estimate(const JumpSystem& system, const Matrix& P0, const SwitchSampling& sampling) {
  return conditional(JumpOps{system, initial_augmented(system, P0)}, JumpChain(system), sampling);
}

SwitchEstimate importance_estimate(const JumpSystem& system, const Matrix& P0, const JumpValueTilt& tilt,
                                   const SwitchSampling& sampling, std::string tilt_description) {
  const int N = system.N(), k = system.modes();
  if (static_cast<int>(tilt.value.size()) != k || tilt.initial.size() != k)
    throw std::invalid_argument("importance_estimate: JumpValueTilt needs one value matrix and one start probability per mode");
  for (const Matrix& Z : tilt.value)
    if (Z.rows() != N || Z.cols() != N || !Z.allFinite())
      throw std::invalid_argument("importance_estimate: JumpValueTilt.value must be finite N x N matrices");
  if (!((tilt.initial.array() > 0).all()) ||
      std::abs(tilt.initial.sum() - 1) > internal::kProbabilitySumTolerance)
    throw std::invalid_argument("importance_estimate: JumpValueTilt.initial must be a distribution with every entry > 0");
  const JumpChain chain(system);
  return importance(JumpOps{system, initial_augmented(system, P0)}, chain, JumpValueProposal(tilt, system), sampling,
                    std::move(tilt_description));
}

WeightDiagnostics weight_diagnostics(const std::vector<double>& values) {
  WeightDiagnostics d;
  double s = 0, s2 = 0, largest = 0;
  for (const double x : values) {
    s += x;
    s2 += x * x;
    largest = std::max(largest, x);
  }
  const double N = static_cast<double>(values.size());
  d.effective_sample_size = s2 > 0 && std::isfinite(s2) ? s * s / s2 : 0.0;
  d.largest_share = s > 0 && std::isfinite(s) ? largest / s : 0.0;
  if (values.size() >= 4) d.tail_index = hill_tail_index(values, default_hill_top(static_cast<std::int64_t>(values.size())));
  char text[200] = "";
  if (!(s > 0) || !std::isfinite(s2) || values.size() < 100) {
    // All zero (an exact zero, not degenerate), beyond the double range (reported
    // elsewhere), or too few paths to tell a heavy tail from chance (the Hill estimate uses
    // the top sqrt(N) values; one of N < 20 paths always carries > 5%).
  } else if (d.tail_index && *d.tail_index < 2.0) {
    std::snprintf(text, sizeof text, "the per-path estimates have a heavy tail (Hill index %.3g < 2: infinite variance)",
                  *d.tail_index);
  } else if (d.largest_share > 0.05) {
    std::snprintf(text, sizeof text, "one path carries %.3g%% of the estimate", 100 * d.largest_share);
  } else if (d.effective_sample_size < internal::kDegenerateSampleFraction * N) {
    std::snprintf(text, sizeof text, "effective sample size %.4g of %.0f paths", d.effective_sample_size, N);
  }
  d.reason = text;
  d.degenerate = !d.reason.empty();
  return d;
}
std::vector<double> enumerate_second_moment(const ScalarModeModel& model, const SwitchChain& chain, int steps) {
  return enumerate_all(ScalarOps{model}, chain, steps);
}
std::vector<double> enumerate_second_moment(const VectorModeModel& model, const SwitchChain& chain, int steps) {
  return enumerate_all(VectorOps{model}, chain, steps);
}

}  // namespace covop
