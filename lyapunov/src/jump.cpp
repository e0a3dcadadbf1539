// Exact second moments of the networked loop as a jump system (see jump.hpp).
#include "covop/lyapunov/jump.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <stdexcept>
#include <string>
#include <thread>
#include <utility>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <unsupported/Eigen/KroneckerProduct>

#include "covop/core/random.hpp"
#include "covop/core/text.hpp"

#include "covop/core/linalg.hpp"
#include "covop/lyapunov/tolerances.hpp"
#include "jump_iid.hpp"
#include "krylov.hpp"
#include "roots.hpp"

namespace covop::lyapunov {

namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

struct GmresResult {
  Vector x;
  int iterations = 0;
  bool converged = false;  ///< the recurrence's residual reached tolerance * ||b||
};

/// Restarted GMRES(restart) for (I - J) x = b from x = 0 (modified Gram-Schmidt with one
/// reorthogonalisation, Givens rotations; Saad & Schultz 1986). `apply` computes J(v).
GmresResult gmres(const JumpOperator& op, const Vector& b, int restart, int max_iterations, double tolerance) {
  const Eigen::Index d = b.size();
  GmresResult out;
  out.x = Vector::Zero(d);
  const double b_norm = b.norm();
  if (b_norm == 0.0) {
    out.converged = true;
    return out;
  }
  Matrix V(d, restart + 1);
  Matrix H = Matrix::Zero(restart + 1, restart);
  Vector g(restart + 1), cs(restart), sn(restart), w(d), Jw(d);
  const auto residual_of = [&](const Vector& x) {
    op.apply_svec(x.data(), Jw.data());
    return Vector(b - (x - Jw));
  };
  Vector r = b;
  double previous = std::numeric_limits<double>::infinity();
  while (out.iterations < max_iterations) {
    const double beta = r.norm();
    if (beta <= tolerance * b_norm) {
      out.converged = true;
      return out;
    }
    // A restart cycle that did not halve the true residual has reached the round-off floor
    // (about eps ||x|| ||I - J||): stop there and let the caller judge the residual.
    if (!(beta < 0.5 * previous)) break;
    previous = beta;
    V.col(0) = r / beta;
    g.setZero();
    g(0) = beta;
    H.setZero();
    int k = 0;
    for (; k < restart && out.iterations < max_iterations; ++k) {
      ++out.iterations;
      op.apply_svec(V.col(k).data(), Jw.data());
      w = V.col(k) - Jw;
      for (int pass = 0; pass < 2; ++pass)
        for (int i = 0; i <= k; ++i) {
          const double h = V.col(i).dot(w);
          H(i, k) += h;
          w -= h * V.col(i);
        }
      H(k + 1, k) = w.norm();
      if (H(k + 1, k) > 0) V.col(k + 1) = w / H(k + 1, k);
      for (int i = 0; i < k; ++i) {
        const double t = cs(i) * H(i, k) + sn(i) * H(i + 1, k);
        H(i + 1, k) = -sn(i) * H(i, k) + cs(i) * H(i + 1, k);
        H(i, k) = t;
      }
      const double rho = std::hypot(H(k, k), H(k + 1, k));
      cs(k) = rho > 0 ? H(k, k) / rho : 1.0;
      sn(k) = rho > 0 ? H(k + 1, k) / rho : 0.0;
      H(k, k) = rho;
      H(k + 1, k) = 0;
      g(k + 1) = -sn(k) * g(k);
      g(k) = cs(k) * g(k);
      if (std::abs(g(k + 1)) <= tolerance * b_norm || (H(k + 1, k) == 0.0 && rho == 0.0)) {
        ++k;
        break;
      }
    }
    // x += V_k y, H_k y = g_k (upper triangular).
    const Vector y = H.topLeftCorner(k, k).triangularView<Eigen::Upper>().solve(g.head(k));
    out.x += V.leftCols(k) * y;
    r = residual_of(out.x);  // the true residual, not the recurrence's
  }
  out.converged = r.norm() <= tolerance * b_norm;
  return out;
}

}  // namespace

JumpOperator::JumpOperator(JumpSystem system) : system_(std::move(system)) {
  const int k = system_.modes();
  if (k < 1) throw std::invalid_argument("JumpOperator: the jump system has no modes");
  if (system_.transition.rows() != k || system_.transition.cols() != k)
    throw std::invalid_argument("JumpOperator: the transition matrix must be modes x modes");
  for (const Matrix& F : system_.F)
    if (F.rows() != system_.N() || F.cols() != system_.N())
      throw std::invalid_argument("JumpOperator: every mode matrix must be N x N");
}

void JumpOperator::apply(const std::vector<Matrix>& in, std::vector<Matrix>& out) const {
  const int k = blocks(), N = n();
  if (static_cast<int>(in.size()) != k) throw std::invalid_argument("JumpOperator::apply: one block per mode");
  out.assign(k, Matrix::Zero(N, N));
  for (int i = 0; i < k; ++i) {
    const Matrix image = system_.F[i] * in[i] * system_.F[i].transpose();
    for (int j = 0; j < k; ++j)
      if (system_.transition(i, j) != 0.0) out[j] += system_.transition(i, j) * image;
  }
}

Matrix JumpOperator::to_dense_svec() const {
  const int k = blocks(), d = svec_size(n());
  Matrix M = Matrix::Zero(static_cast<Eigen::Index>(k) * d, static_cast<Eigen::Index>(k) * d);
  for (int i = 0; i < k; ++i) {
    const Matrix C = congruence_svec(system_.F[i]);
    for (int j = 0; j < k; ++j)
      if (system_.transition(i, j) != 0.0)
        M.block(static_cast<Eigen::Index>(j) * d, static_cast<Eigen::Index>(i) * d, d, d) = system_.transition(i, j) * C;
  }
  return M;
}

namespace {

/// Fills the steady state from the per-mode blocks and judges it by its residual in matrix
/// form, independent of how the blocks were solved.
JumpSteadyState& judge_steady_state(const JumpSystem& system, const JumpOperator& op, std::vector<Matrix> modes,
                                    const Vector& pi, JumpSteadyState& out, Clock::time_point start) {
  const int k = op.blocks(), N = op.n();
  out.modes = std::move(modes);
  out.augmented = Matrix::Zero(N, N);
  for (int j = 0; j < k; ++j) out.augmented += out.modes[j];
  out.state = out.augmented.topLeftCorner(system.n, system.n);
  std::vector<Matrix> image;
  op.apply(out.modes, image);
  double r2 = 0, s2 = 0;
  for (int j = 0; j < k; ++j) {
    r2 += (out.modes[j] - image[j] - system.forcing(j, pi)).squaredNorm();
    s2 += out.modes[j].squaredNorm();
  }
  out.summary.relative_residual = s2 > 0 ? std::sqrt(r2 / s2) : std::sqrt(r2);
  out.summary.seconds = seconds_since(start);
  if (out.summary.relative_residual <= internal::kSteadyStateResidual) {
    out.summary.termination = Termination::kConverged;
    out.summary.message.clear();
    return out;
  }
  char buffer[160];
  std::snprintf(buffer, sizeof buffer, "relative residual %.2e is above 1e-12: an estimate%s",
                out.summary.relative_residual,
                out.summary.method_used == "gmres" ? " (GMRES stopped at its iteration budget)" : "");
  out.summary.termination = out.summary.method_used == "gmres" ? Termination::kMaxIterations : Termination::kInaccurate;
  out.summary.message = buffer;
  return out;
}

/// The i.i.d. steady state Q_j = pi_j X, judged as any other.
JumpSteadyState& finish_steady_state(const JumpSystem& system, const JumpOperator& op, const Matrix& X,
                                     const Vector& pi, JumpSteadyState& out, Clock::time_point start) {
  std::vector<Matrix> modes(op.blocks());
  for (int j = 0; j < op.blocks(); ++j) modes[j] = pi(j) * X;
  return judge_steady_state(system, op, std::move(modes), pi, out, start);
}

}  // namespace

JumpSteadyState jump_steady_state(const JumpSystem& system, const SpectralRadiusOptions& options) {
  const auto start = Clock::now();
  JumpSteadyState out;
  out.summary.method_requested = "auto";
  const auto finish = [&](Termination termination, std::string message) {
    out.summary.termination = termination;
    out.summary.message = std::move(message);
    out.summary.seconds = seconds_since(start);
    return out;
  };
  const JumpOperator op(system);
  const int k = op.blocks(), N = op.n(), d = svec_size(N);
  if (const std::optional<Vector> pi = iid_mode_distribution(system)) {
    const IidJumpOperator collapsed(system.F, *pi);
    if (collapsed.low_rank() <= kIidMaxLowRank) {
      out.summary.method_used = "iid-woodbury";
      out.spectral_radius = spectral_radius(collapsed, options);
      const SpectralRadius& rho = out.spectral_radius;
      if (!(rho.value >= 0)) return finish(Termination::kNumericalFailure, "spectral radius: " + rho.summary.message);
      if (rho.value >= 1.0) return finish(Termination::kNoSolution, "rho >= 1: not mean-square stable, no steady state");
      const internal::IidResolvent resolvent(collapsed);
      if (resolvent.ok()) {
        // i.i.d. modes: the forcing of block j is pi_j sum_i pi_i W_i.
        Matrix mean_noise = system.noise;
        if (!system.mode_noise.empty()) {
          mean_noise.setZero();
          for (int i = 0; i < system.modes(); ++i) mean_noise += (*pi)(i) * system.noise_in(i);
        }
        const Matrix X = resolvent.solve(mean_noise);
        out.summary.iterations = 1;
        out.summary.stein_solves = resolvent.stein_solves();
        if (X.allFinite()) return finish_steady_state(system, op, X, *pi, out, start);
      }
      out.summary.method_used.clear();  // the generic solve below decides
    }
  }
  out.spectral_radius = spectral_radius(op, options);
  const SpectralRadius& rho = out.spectral_radius;
  if (!(rho.value >= 0)) return finish(Termination::kNumericalFailure, "spectral radius: " + rho.summary.message);
  if (rho.value >= 1.0) return finish(Termination::kNoSolution, "rho >= 1: not mean-square stable, no steady state");
  const Vector pi = system.stationary();
  Vector b(static_cast<Eigen::Index>(k) * d);
  for (int j = 0; j < k; ++j) b.segment(static_cast<Eigen::Index>(j) * d, d) = svec(system.forcing(j, pi));
  Vector x;
  if (op.svec_dimension() > kJumpDenseMaxDimension) {
    // Matrix-free: restarted GMRES on (I - J) x = b, one operator application per step.
    out.summary.method_used = "gmres";
    const GmresResult solved = gmres(op, b, 60, kJumpGmresMaxIterations, internal::kJumpGmresTolerance);
    out.summary.iterations = solved.iterations;
    out.summary.operator_applications = solved.iterations;
    x = solved.x;
  } else {
    out.summary.method_used = "kronecker";
    const Matrix system_matrix = Matrix::Identity(b.size(), b.size()) - op.to_dense_svec();
    const Eigen::PartialPivLU<Matrix> lu(system_matrix);
    x = lu.solve(b);
    out.summary.iterations = 1;
    for (int step = 0; step < 2 && x.allFinite(); ++step) {
      x += lu.solve(b - system_matrix * x);
      ++out.summary.iterations;
    }
  }
  if (!x.allFinite()) return finish(Termination::kNumericalFailure, "the solve produced non-finite values");
  std::vector<Matrix> modes(k);
  for (int j = 0; j < k; ++j) modes[j] = smat(Vector(x.segment(static_cast<Eigen::Index>(j) * d, d)), N);
  return judge_steady_state(system, op, std::move(modes), pi, out, start);
}

namespace {

/// The exact recursion of jump_transient, handing E[x_k x_k^T] of every step to `visit`.
template <class Visit>
void run_transient(const JumpSystem& system, const Matrix& P0, int steps, const char* who, Visit&& visit) {
  const JumpOperator op(system);
  const int k = op.blocks(), N = op.n(), n = system.n;
  if (P0.rows() != n || P0.cols() != n) throw std::invalid_argument(std::string(who) + ": P0 must be n x n");
  Matrix Z0 = Matrix::Zero(N, N);
  Z0.topLeftCorner(n, n) = P0;
  std::vector<Matrix> Q(k), next;
  Vector pi = system.initial;
  for (int j = 0; j < k; ++j) Q[j] = pi(j) * Z0;
  Matrix X(n, n);
  const auto state = [&] {
    X.setZero();
    for (const Matrix& q : Q) X += q.topLeftCorner(n, n);
    return X;
  };
  visit(state());
  for (int step = 0; step < steps; ++step) {
    op.apply(Q, next);
    // Noise enters after the mode's step: E[w w^T 1{theta_k = i, theta_{k+1} = j}] = pi_i(k) P_ij W.
    const Vector pi_next = system.transition.transpose() * pi;
    for (int j = 0; j < k; ++j) next[j] += system.forcing(j, pi);
    Q.swap(next);
    pi = pi_next;
    visit(state());
  }
}

}  // namespace

std::vector<Matrix> jump_transient(const JumpSystem& system, const Matrix& P0, int steps) {
  std::vector<Matrix> out;
  out.reserve(static_cast<std::size_t>(steps) + 1);
  run_transient(system, P0, steps, "jump_transient", [&](const Matrix& X) { out.push_back(X); });
  return out;
}

std::vector<double> jump_transient_trace(const JumpSystem& system, const Matrix& P0, int steps) {
  std::vector<double> out;
  out.reserve(static_cast<std::size_t>(steps) + 1);
  run_transient(system, P0, steps, "jump_transient_trace", [&](const Matrix& X) { out.push_back(X.trace()); });
  return out;
}

namespace {

/// One Monte Carlo path of a jump system, drawn from Philox stream t of the seed: x_0 ~
/// N(0, P0) and theta_0 from the counters of step "-1" (ceil(n / 2) normal pairs, then one
/// uniform), w_k and theta_{k+1} from those of step k + 1. Shared by the ensemble and the
/// sample paths, so that sample path t is the ensemble's path t, bit for bit.
class JumpPathDraws {
 public:
  /// `mode_roots`: square-root factors of the modes' noise covariances (N x N) when it
  /// depends on the mode; then each step draws N normals, else n for w_k.
  JumpPathDraws(const JumpSystem& system, const Matrix& w_root, const Matrix& p0_root, const ModeSampler& modes,
                std::uint64_t seed, std::uint64_t trajectory, const std::vector<Matrix>* mode_roots = nullptr)
      : system_(system), w_root_(w_root), p0_root_(p0_root), modes_(modes), mode_roots_(mode_roots),
        stream_(seed, trajectory), n_(system.n), dim_(mode_roots ? system.N() : system.n),
        pairs_((dim_ + 1) / 2), w_(dim_), next_(system.N()) {}

  /// z = [x_0; 0], returns theta_0.
  int start(Vector& z) {
    z.setZero(system_.N());
    normals(0);
    z.head(n_) = p0_root_ * w_.head(n_);
    return modes_.first(stream_.uniform(pairs_));
  }
  /// z <- F_theta z + E w_k (the draws of step k + 1), returns theta_{k+1}.
  int advance(int step, int mode, Vector& z) {
    const std::uint64_t base = (pairs_ + 1) * static_cast<std::uint64_t>(step + 1);
    normals(base);
    next_.noalias() = system_.F[mode] * z;
    if (mode_roots_)
      next_.noalias() += (*mode_roots_)[static_cast<std::size_t>(mode)] * w_;
    else
      next_.head(n_) += w_root_ * w_;
    z.swap(next_);
    return modes_.next(mode, stream_.uniform(base + pairs_));
  }

 private:
  void normals(std::uint64_t base) {
    for (std::uint64_t c = 0; c < pairs_; ++c) {
      const auto [a, b] = stream_.normal_pair(base + c);
      w_(static_cast<Eigen::Index>(2 * c)) = a;
      if (2 * c + 1 < static_cast<std::uint64_t>(dim_)) w_(static_cast<Eigen::Index>(2 * c + 1)) = b;
    }
  }
  const JumpSystem& system_;
  const Matrix &w_root_, &p0_root_;
  const ModeSampler& modes_;
  const std::vector<Matrix>* mode_roots_;
  const PhiloxStream stream_;
  const int n_, dim_;
  const std::uint64_t pairs_;
  Vector w_, next_;
};

/// A square-root factor of a PSD covariance (eigendecomposition: it may be singular).
Matrix psd_root(const Matrix& S) {
  const Eigen::SelfAdjointEigenSolver<Matrix> eig(S);
  return Matrix(eig.eigenvectors() * eig.eigenvalues().cwiseMax(0.0).cwiseSqrt().asDiagonal());
}

/// Square-root factors of the modes' noise covariances; empty when the noise is the same
/// in every mode (then w_k ~ N(0, W) enters x alone).
std::vector<Matrix> noise_roots(const JumpSystem& system) {
  std::vector<Matrix> roots;
  for (const Matrix& Wi : system.mode_noise) roots.push_back(psd_root(Wi));
  return roots;
}

}  // namespace

JumpMonteCarlo simulate_jump(const JumpSystem& system, const Matrix& W, const Matrix& P0, int steps,
                             int trajectories, std::uint64_t seed, int threads, const std::vector<int>* record,
                             std::vector<std::vector<double>>* per_path) {
  const int n = system.n;
  if (W.rows() != n || P0.rows() != n || steps < 0 || trajectories < 1 || threads < 1)
    throw std::invalid_argument("simulate_jump: W and P0 n x n, steps >= 0, trajectories >= 1, threads >= 1");
  if (record && per_path) {
    for (std::size_t r = 0; r < record->size(); ++r)
      if ((*record)[r] < 0 || (*record)[r] > steps || (r > 0 && (*record)[r] <= (*record)[r - 1]))
        throw std::invalid_argument("simulate_jump: record must be increasing steps in [0, steps]");
    per_path->assign(record->size(), std::vector<double>(static_cast<std::size_t>(trajectories)));
  }
  const Matrix w_root = psd_root(W), p0_root = psd_root(P0);
  const std::vector<Matrix> mode_roots = noise_roots(system);
  const std::vector<Matrix>* roots = mode_roots.empty() ? nullptr : &mode_roots;
  const ModeSampler modes(system);
  const int blocks = (trajectories + kJumpMonteCarloBlock - 1) / kJumpMonteCarloBlock;
  const std::size_t width = static_cast<std::size_t>(steps) + 1;
  // Per block: sums of ||x_k||^2 and of its square, combined in block order at the end.
  std::vector<double> block_sum(static_cast<std::size_t>(blocks) * width, 0.0), block_sq(block_sum.size(), 0.0);
  const auto run_block = [&](int b) {
    Vector z;
    double* sum = block_sum.data() + static_cast<std::size_t>(b) * width;
    double* sum_sq = block_sq.data() + static_cast<std::size_t>(b) * width;
    const int end = std::min(trajectories, (b + 1) * kJumpMonteCarloBlock);
    for (int t = b * kJumpMonteCarloBlock; t < end; ++t) {
      JumpPathDraws path(system, w_root, p0_root, modes, seed, static_cast<std::uint64_t>(t), roots);
      int mode = path.start(z);
      std::size_t next_record = 0;
      for (int step = 0; step <= steps; ++step) {
        const double e = z.head(n).squaredNorm();
        sum[step] += e;
        sum_sq[step] += e * e;
        if (per_path && record && next_record < record->size() && (*record)[next_record] == step)
          (*per_path)[next_record++][static_cast<std::size_t>(t)] = e;
        if (step == steps) break;
        mode = path.advance(step, mode, z);
      }
    }
  };
  const int workers = std::min(threads, blocks);
  if (workers <= 1) {
    for (int b = 0; b < blocks; ++b) run_block(b);
  } else {
    std::atomic<int> next_block{0};
    std::vector<std::thread> pool;
    for (int t = 0; t < workers; ++t)
      pool.emplace_back([&] {
        for (int b = next_block++; b < blocks; b = next_block++) run_block(b);
      });
    for (std::thread& worker : pool) worker.join();
  }
  JumpMonteCarlo out;
  for (std::size_t step = 0; step < width; ++step) {
    double sum = 0, sum_sq = 0;
    for (int b = 0; b < blocks; ++b) {
      sum += block_sum[static_cast<std::size_t>(b) * width + step];
      sum_sq += block_sq[static_cast<std::size_t>(b) * width + step];
    }
    const double mean = sum / trajectories;
    const double variance =
        trajectories > 1 ? std::max(0.0, (sum_sq - trajectories * mean * mean) / (trajectories - 1))
                         : std::numeric_limits<double>::quiet_NaN();  // no error bar from one path
    if (!std::isfinite(mean) || !std::isfinite(sum_sq)) out.diverged = true;
    out.mean.push_back(mean);
    out.standard_error.push_back(std::sqrt(variance / trajectories));
  }
  return out;
}

JumpPath jump_sample_path(const JumpSystem& system, const Matrix& W, const Matrix& P0, int steps, std::uint64_t seed,
                          std::uint64_t trajectory) {
  const int n = system.n, m = system.m;
  if (W.rows() != n || P0.rows() != n || steps < 0)
    throw std::invalid_argument("jump_sample_path: W and P0 n x n, steps >= 0");
  const Matrix w_root = psd_root(W), p0_root = psd_root(P0);
  const std::vector<Matrix> mode_roots = noise_roots(system);
  const ModeSampler modes(system);
  JumpPathDraws draws(system, w_root, p0_root, modes, seed, trajectory, mode_roots.empty() ? nullptr : &mode_roots);
  JumpPath out;
  out.x.resize(n, steps + 1);
  out.u.resize(m, steps);
  out.modes.resize(static_cast<std::size_t>(steps));
  Vector z;
  int mode = draws.start(z);
  for (int step = 0; step <= steps; ++step) {
    out.x.col(step) = z.head(n);
    if (step == steps) break;
    out.u.col(step) = system.K[mode] * z;
    out.modes[static_cast<std::size_t>(step)] = mode;
    mode = draws.advance(step, mode, z);
  }
  return out;
}

FourthMomentGrowth jump_fourth_moment_growth(const JumpSystem& system) {
  FourthMomentGrowth g;
  const int N = system.N();
  g.method = "spectral radius of the mode-coupled operator of z (x) z, sum_i P_ij (F_i (x) F_i) Q_i (F_i (x) F_i)^T "
             "(Arnoldi on " + std::to_string(system.modes()) + " blocks of " + std::to_string(N * N) + " x " +
             std::to_string(N * N) + ")";
  if (N > kJumpFourthMomentMaxDimension) {
    g.method += "; not run: augmented state " + std::to_string(N) + " > " + std::to_string(kJumpFourthMomentMaxDimension);
    return g;
  }
  JumpSystem squared = system;
  for (Matrix& F : squared.F) F = Matrix(Eigen::kroneckerProduct(F, F));
  squared.noise = Matrix::Zero(N * N, N * N);
  squared.K.clear();  // inputs are not defined on z (x) z
  const SpectralRadius r = spectral_radius(JumpOperator(std::move(squared)));
  g.converged = r.summary.converged();
  if (!g.converged || !std::isfinite(r.value)) {
    g.method += "; the eigensolve did not converge";
    return g;
  }
  g.rho = r.value;
  g.verdict = std::abs(g.rho - 1) <= internal::kFourthMomentUndecided ? FourthMomentVerdict::kUndetermined
            : g.rho < 1 ? FourthMomentVerdict::kFinite
                        : FourthMomentVerdict::kInfinite;
  return g;
}

std::optional<double> jump_lq_cost(const JumpSystem& system, const JumpSteadyState& steady, const Matrix& Q,
                                   const Matrix& R) {
  if (Q.rows() != system.n || Q.cols() != system.n || R.rows() != system.m || R.cols() != system.m)
    throw std::invalid_argument("jump_lq_cost: Q must be n x n and R m x m");
  if (static_cast<int>(steady.modes.size()) != system.modes()) return std::nullopt;
  const Vector pi = system.input_noise.empty() ? Vector() : system.stationary();
  double cost = 0;
  for (int j = 0; j < system.modes(); ++j) {
    const Matrix& X = steady.modes[j];
    cost += (Q * X.topLeftCorner(system.n, system.n)).trace() +
            (R * system.K[j] * X * system.K[j].transpose()).trace();
    // The noise part of u_k (output feedback), independent of z_k: pi_j tr(R U_j).
    if (!system.input_noise.empty()) cost += pi(j) * (R * system.input_noise[static_cast<std::size_t>(j)]).trace();
  }
  return std::isfinite(cost) ? std::optional<double>(cost) : std::nullopt;
}

namespace {

/// The same mode matrices (the collapsed pencil needs L(t) = sum_i pi_i(t) F_i (.) F_i^T).
bool same_modes(const JumpSystem& a, const JumpSystem& b) {
  if (a.modes() != b.modes()) return false;
  for (int i = 0; i < a.modes(); ++i)
    if (a.F[i] != b.F[i]) return false;
  return true;
}

}  // namespace

JumpCritical jump_critical_parameter(const std::function<JumpSystem(double)>& family,
                                     const SpectralRadiusOptions& options) {
  const auto start = Clock::now();
  JumpCritical out;
  out.summary.method_requested = "pencil";
  const JumpSystem system_zero = family(0.0), system_one = family(1.0);
  const JumpOperator at_zero(system_zero), at_one(system_one);
  if (at_zero.blocks() != at_one.blocks() || at_zero.n() != at_one.n())
    throw std::invalid_argument("jump_critical_parameter: the family's mode set must not depend on the parameter");
  // The collapsed operators when the modes are i.i.d. along the whole family (both ends
  // i.i.d. with the same mode matrices: the rows are affine in t, so every t is i.i.d.).
  const std::optional<Vector> pi_zero = iid_mode_distribution(system_zero), pi_one = iid_mode_distribution(system_one);
  const bool iid = pi_zero && pi_one && same_modes(system_zero, system_one);
  // Memoized: the root search, the pieces' midpoints and the merge test revisit points.
  int evaluations = 0;
  std::map<double, double> known;
  Matrix warm_start;  // the last Perron vector (original basis), for the i.i.d. path
  // The Krylov pencil listed every root in (0, 1): rho < 1 on [0, t1) follows from rho(0) < 1.
  bool complete_roots = false;
  const auto rho = [&](double t) {
    if (const auto it = known.find(t); it != known.end()) return it->second;
    ++evaluations;
    if (iid) {
      // Warm started from the Perron vector of the point before (or the pencil's eigenvector
      // at its first root): neighbouring points have nearby Perron vectors.
      Matrix perron;
      const SpectralRadius r = internal::iid_spectral_radius(
          IidJumpOperator(system_zero.F, (1 - t) * *pi_zero + t * *pi_one), options,
          warm_start.size() > 0 ? &warm_start : nullptr, &perron);
      if (perron.size() > 0) warm_start = perron;
      return known[t] = r.value;
    }
    return known[t] = spectral_radius(JumpOperator(family(t)), options).value;
  };
  // Whether rho(t) < 1, without an eigenvalue run where the modes are i.i.d.: for the
  // positive map L, rho(L) < 1 iff the solution X of X - L(X) = I is positive definite (if
  // rho < 1, X = sum_k L^k(I) > 0; if rho > 1, pairing with the dual Perron vector Z >= 0
  // gives (1 - rho) <Z, X> = tr Z > 0, so X is not PSD). One Woodbury solve and a Cholesky.
  std::map<double, bool> known_stable;
  int lyapunov_tests = 0;
  const auto stable = [&](double t) {
    if (const auto it = known.find(t); it != known.end()) return it->second < 1;
    if (const auto it = known_stable.find(t); it != known_stable.end()) return it->second;
    if (iid) {
      const IidJumpOperator at(system_zero.F, (1 - t) * *pi_zero + t * *pi_one);
      if (at.low_rank() <= kIidMaxLowRank) {
        const internal::IidResolvent resolvent(at);
        if (resolvent.ok()) {
          const Matrix X = resolvent.solve(Matrix::Identity(at.n(), at.n()));
          if (X.allFinite()) {
            ++lyapunov_tests;
            return known_stable[t] = Eigen::LLT<Matrix>(X).info() == Eigen::Success;
          }
        }
      }
    }
    return rho(t) < 1;
  };
  const auto finish = [&](Termination termination, std::string message) {
    if (lyapunov_tests > 0)
      message += (message.empty() ? "" : "; ") + std::to_string(lyapunov_tests) +
                 " stability tests by the Lyapunov solve X - L(X) = I (X > 0 iff rho < 1)";
    out.summary.iterations = evaluations;
    out.summary.termination = termination;
    out.summary.message = std::move(message);
    out.summary.seconds = seconds_since(start);
    return out;
  };
  // i.i.d. families: the collapsed pencil, dense while it is small, else by Arnoldi (a
  // dense pencil of all the modes' blocks would be modes^3 times the work).
  const bool collapsed_dense = iid && svec_size(at_zero.n()) <= kIidDensePencilMaxDimension;
  std::optional<IidJumpOperator> zero, one;
  if (iid && !collapsed_dense) {
    zero.emplace(system_zero.F, *pi_zero);
    one.emplace(system_one.F, *pi_one);
  }
  bool krylov = zero && zero->low_rank() <= kIidMaxLowRank && one->low_rank() <= kIidMaxLowRank;
#ifndef COVOP_WITH_SPECTRA
  krylov = false;
#endif
  if (!collapsed_dense && !krylov && at_zero.svec_dimension() > kJumpDenseMaxDimension) {
    // No pencil: rho on a grid of kJumpScanPoints steps, each sign change closed by the
    // root search on rho (upward crossings directly, downward ones on the reflected
    // parameter 1 - t). Every end is a root of rho = 1, but a stretch narrower than the
    // grid can be missed, so nothing is certified.
    out.summary.method_used = "bisection";
    std::vector<double> grid, values;
    for (int i = 0; i <= kJumpScanPoints; ++i) {
      grid.push_back(static_cast<double>(i) / kJumpScanPoints);
      values.push_back(rho(grid.back()));
    }
    const auto reflected = [&](double u) { return rho(1.0 - u); };
    bool stable_now = values[0] < 1;
    double lower = 0.0, worst = 0.0;
    for (int i = 0; i < kJumpScanPoints; ++i) {
      if ((values[i] < 1) == (values[i + 1] < 1)) continue;
      internal::RootOutcome root;
      if (values[i] < 1) {
        root = internal::polish(rho, grid[i], grid[i], grid[i + 1]);
      } else {
        root = internal::polish(reflected, 1.0 - grid[i + 1], 1.0 - grid[i + 1], 1.0 - grid[i]);
        root.p = 1.0 - root.p;
      }
      worst = std::max(worst, root.residual);
      out.candidates.push_back(root.p);
      if (stable_now) out.admissible.push_back(LossInterval{lower, root.p, lower == 0.0, false});
      lower = root.p;
      stable_now = !stable_now;
    }
    if (stable_now) out.admissible.push_back(LossInterval{lower, 1.0, lower == 0.0, values.back() < 1});
    out.critical = !out.admissible.empty() && out.admissible.front().lower == 0.0 && values[0] < 1
                       ? out.admissible.front().upper
                       : 0.0;
    out.certified = false;
    out.summary.relative_residual = out.candidates.empty() ? -1 : worst;
    return finish(worst <= internal::kRootResidual ? Termination::kConverged : Termination::kInaccurate,
                  "above the dense pencil's limit of " + std::to_string(kJumpDenseMaxDimension) +
                      " unknowns and the modes are not i.i.d.: grid of " + std::to_string(kJumpScanPoints) +
                      " steps + root search on rho (every end is a root of rho = 1; an unstable stretch narrower "
                      "than the grid can be missed: not certified)");
  }
  if (krylov) {
#ifdef COVOP_WITH_SPECTRA
    out.summary.method_used = "pencil-krylov";
    if (!stable(0.0)) {
      out.critical = 0;
      out.certified = true;
      return finish(Termination::kConverged, "unstable at 0");
    }
    const internal::IidPencilSchurProduct product(system_zero.F, *pi_zero, *pi_one);
    if (!product.ok()) return finish(Termination::kNumericalFailure, "the Woodbury system of I - L(0) is singular");
    // Which eigenvalues mu = 1/t can be crossings: each term is a positive map, so
    // rho(L(t)) >= pi_i(t) rho(F_i)^2 with pi_i(t) = a_i + b_i t, and rho(L(t)) = 1 needs
    // a_i + b_i / mu <= 1 / rho(F_i)^2: for b_i > 0, mu >= b_i / (1 / rho(F_i)^2 - a_i).
    // The run is complete once its smallest real part is below the largest such bound.
    const Vector w0 = *pi_zero / pi_zero->sum(), w1 = *pi_one / pi_one->sum();
    double threshold = 1.0;
    for (int i = 0; i < system_zero.modes(); ++i) {
      const double a = w0(i), b = w1(i) - a;
      if (!(b > 0)) continue;
      const double r = covop::spectral_radius(system_zero.F[i]);
      if (const double room = 1 / (r * r) - a; room > 0 && std::isfinite(room)) threshold = std::max(threshold, b / room);
    }
    const Eigen::Index d = product.rows();
    const Eigen::Index cap = std::min<Eigen::Index>(400, d - 3);
    // Large loops have many eigenvalues of large real part (about N / 2 for random
    // plants): widening from a handful would repeat most of the work.
    Eigen::Index nev = std::min<Eigen::Index>(std::max<Eigen::Index>(6, zero->n() / 2), cap);
    for (;;) {
      const internal::RitzPairs ritz = internal::arnoldi(product, nev, Spectra::SortRule::LargestReal, nullptr,
                                                         options.arnoldi_max_restarts, kPencilRitzTolerance);
      if (!ritz.converged) {
        out.summary.operator_applications = product.applications;
        return finish(Termination::kNumericalFailure, "pencil Krylov run: " + ritz.message);
      }
      const bool complete = ritz.values.real().minCoeff() < threshold || ritz.values.size() >= d - 2;
      if (!complete && nev < cap) {
        nev = std::min(2 * nev, cap);
        continue;
      }
      // Real mu > 1 are the roots t = 1/mu in (0, 1). At a crossing rho(L(t)) = 1 and the
      // eigenvalue 1 of L(t) has the PSD Perron vector: a root whose eigenvector is
      // isolated and clearly indefinite belongs to another eigenvalue 1 of L(t) and cannot
      // change the sign of rho - 1 (kIndefinite), so only the others split [0, 1].
      std::vector<double> roots;
      int real_roots = 0;
      for (Eigen::Index k = 0; k < ritz.values.size(); ++k) {
        const std::complex<double> mu = ritz.values(k);
        if (!(mu.real() > 1) || std::abs(mu.imag()) > internal::kRealRoot * std::abs(mu)) continue;
        ++real_roots;
        const double t = 1 / mu.real();
        const Vector x_hat = internal::real_vector(ritz.vectors.col(k));
        Matrix X;
        smat(x_hat.data(), zero->n(), X);
        bool isolated = true;
        for (Eigen::Index j = 0; j < ritz.values.size() && isolated; ++j)
          if (j != k && std::abs(ritz.values(j) - mu) <= internal::kIsolatedEigenvalue * std::abs(mu)) isolated = false;
        if (isolated && !internal::nearly_semidefinite(X)) continue;
        if (roots.empty() || t < roots.front()) {
          // The smallest crossing's eigenvector X satisfies L(t) X = X: when it is
          // definite, its Collatz-Wielandt bracket pins rho(t) = 1 without an Arnoldi run.
          X = product.basis() * X * product.basis().transpose();  // back to the original basis
          const Vector x = svec(X);
          const IidJumpOperator at_root(system_zero.F, (1 - t) * *pi_zero + t * *pi_one);
          const Vector tx = svec(at_root.apply(X));
          if (const auto bracket = internal::cone_bracket(x.data(), tx.data(), zero->n(), 1);
              bracket && std::abs(bracket->first - 1) <= internal::kRootResidual &&
              std::abs(bracket->second - 1) <= internal::kRootResidual)
            known[t] = 0.5 * (bracket->first + bracket->second);
          else
            warm_start = X;  // rho(t) is then computed, from this start
        }
        roots.push_back(t);
      }
      std::sort(roots.begin(), roots.end());
      out.candidates = roots;
      complete_roots = complete;
      out.summary.message = std::to_string(ritz.values.size()) + " eigenvalues of the pencil, " +
                            std::to_string(real_roots) + " real in (0, 1), " + std::to_string(roots.size()) +
                            " with a PSD eigenvector";
      if (!complete) out.summary.message += "; the pencil's eigenvalues above 1 may be incomplete (widening capped)";
      break;
    }
    out.summary.operator_applications = product.applications;
    out.summary.stein_solves = product.stein_solves();
#endif
  } else {
    out.summary.method_used = "pencil";
    if (rho(0.0) >= 1.0) {
      out.critical = 0;
      out.certified = true;
      return finish(Termination::kConverged, "unstable at 0");
    }
    const Matrix M0 = collapsed_dense ? IidJumpOperator(system_zero.F, *pi_zero).to_dense_svec() : at_zero.to_dense_svec();
    const Matrix M1 = (collapsed_dense ? IidJumpOperator(system_one.F, *pi_one).to_dense_svec() : at_one.to_dense_svec()) - M0;
    bool ok = false;
    out.candidates = internal::affine_pencil_roots(M0, M1, ok);
    // Eigen's QZ can stall on pencils with many infinite eigenvalues (a low-rank M1): the
    // transposed pencil has the same eigenvalues, and the modes' full pencil the same roots.
    if (!ok) out.candidates = internal::affine_pencil_roots(M0.transpose(), M1.transpose(), ok);
    if (!ok && collapsed_dense && at_zero.svec_dimension() <= kJumpDenseMaxDimension) {
      const Matrix F0 = at_zero.to_dense_svec();
      out.candidates = internal::affine_pencil_roots(F0, at_one.to_dense_svec() - F0, ok);
    }
    if (!ok) return finish(Termination::kNumericalFailure, "QZ failed on the dense pencil");
  }
  // With every root listed, rho < 1 on [0, t1) and rho(t1) >= 1 (1 is an eigenvalue of
  // L(t1)): t1 is the critical value, and only its residual is to be shown.
  const internal::RootOutcome root =
      complete_roots && !out.candidates.empty()
          ? internal::polish(rho, out.candidates.front(), 0.0, out.candidates.front())
          : internal::first_unstable(rho, out.candidates);
  // The admissible set: pieces between consecutive roots, judged at their midpoints; a
  // root between two stable pieces where rho < 1 is no boundary (merged). Inner ends
  // are polished on rho between the piece's midpoint and its neighbour's.
  std::vector<double> points = {0.0};
  for (const double c : out.candidates)
    if (c - points.back() > internal::kRootSeparation) points.push_back(c);
  if (1.0 - points.back() > internal::kRootSeparation) points.push_back(1.0);
  const bool stable_at_zero = stable(0.0);
  const auto stable_at_one = [&] { return stable(1.0); };  // asked only of a stable last piece
  std::vector<bool> stable_piece;
  std::vector<double> mids;
  for (std::size_t i = 0; i + 1 < points.size(); ++i) {
    mids.push_back(0.5 * (points[i] + points[i + 1]));
    stable_piece.push_back((i == 0 && complete_roots && stable_at_zero) || stable(mids.back()));
  }
  for (std::size_t i = 0; i < stable_piece.size(); ++i) {
    if (!stable_piece[i]) continue;
    double lower = points[i], upper = points[i + 1];
    if (i > 0) {
      // Unstable on the left, stable on the right: polish on the reflected parameter 1 - t,
      // where the root search's bracket runs from its stable end upwards.
      const auto reflected = [&](double u) { return rho(1.0 - u); };
      lower = 1.0 - internal::polish(reflected, 1.0 - lower, 1.0 - mids[i], 1.0 - mids[i - 1]).p;
    }
    std::size_t j = i;
    while (j + 1 < stable_piece.size() && stable_piece[j + 1] && stable(points[j + 1])) ++j;  // no boundary
    upper = points[j + 1];
    if (j + 1 < stable_piece.size()) upper = internal::polish(rho, upper, mids[j], mids[j + 1]).p;
    out.admissible.push_back(LossInterval{lower, upper, lower == 0.0 && stable_at_zero, upper == 1.0 && stable_at_one()});
    i = j;
  }
  out.critical = root.p;
  out.certified = root.certified;
  out.summary.relative_residual = root.residual;
  std::string message = out.summary.message;
  if (!root.message.empty()) message += (message.empty() ? "" : "; ") + root.message;
  return finish(root.certified ? Termination::kConverged : Termination::kInaccurate, message);
}

}  // namespace covop::lyapunov

namespace covop::lyapunov {
namespace {

/// The eigenvector of the eigenvalue of largest modulus of M, when that eigenvalue is real.
std::optional<std::pair<double, Vector>> dense_perron(const Matrix& M) {
  const Eigen::EigenSolver<Matrix> eig(M, /*computeEigenvectors=*/true);
  if (eig.info() != Eigen::Success) return std::nullopt;
  Eigen::Index top = 0;
  eig.eigenvalues().cwiseAbs().maxCoeff(&top);
  const std::complex<double> lambda = eig.eigenvalues()(top);
  if (std::abs(lambda.imag()) > internal::kRealRoot * std::max(1.0, std::abs(lambda))) return std::nullopt;
  return std::make_pair(lambda.real(), Vector(eig.eigenvectors().col(top).real()));
}

/// Unit norm over the blocks, positive total trace.
void normalize_blocks(std::vector<Matrix>& blocks) {
  double norm = 0, trace = 0;
  for (Matrix& X : blocks) {
    X = symmetrize(X);
    norm += X.squaredNorm();
    trace += X.trace();
  }
  norm = std::sqrt(norm);
  if (!(norm > 0)) return;
  const double scale = trace < 0 ? -1 / norm : 1 / norm;
  for (Matrix& X : blocks) X *= scale;
}

std::vector<Matrix> blocks_of(const Vector& v, int N, int modes) {
  std::vector<Matrix> out(static_cast<std::size_t>(modes));
  const int size = svec_size(N);
  for (int j = 0; j < modes; ++j) smat(v.data() + static_cast<Eigen::Index>(j) * size, N, out[j]);
  return out;
}

Vector stacked_svec(const std::vector<Matrix>& blocks) {
  const int N = static_cast<int>(blocks.front().rows()), size = svec_size(N);
  Vector v(static_cast<Eigen::Index>(size) * static_cast<Eigen::Index>(blocks.size()));
  for (std::size_t j = 0; j < blocks.size(); ++j) v.segment(static_cast<Eigen::Index>(j) * size, size) = svec(blocks[j]);
  return v;
}

}  // namespace

JumpPerronPair jump_perron_pair(const JumpSystem& system) {
  JumpPerronPair out;
  const int N = system.N(), k = system.modes();
  if (const std::optional<Vector> pi = iid_mode_distribution(system)) {
    const IidJumpOperator op(system.F, *pi);
    std::vector<Matrix> Ft;
    for (const Matrix& F : system.F) Ft.push_back(F.transpose());
    const IidJumpOperator adjoint(Ft, *pi);
    Matrix V, U;
    double rho = 0;
    if (svec_size(N) <= kJumpPerronDenseDimension) {
      out.method = "dense (collapsed operator)";
      const Matrix M = op.to_dense_svec();
      const auto right = dense_perron(M), left = dense_perron(M.transpose());
      if (!right || !left) {
        out.message = "the top eigenvalue of the collapsed operator is not real, or the eigensolve failed";
        return out;
      }
      rho = right->first;
      V = smat(right->second, N);
      U = smat(left->second, N);
    } else {
      out.method = "arnoldi (collapsed operator and its adjoint)";
      SpectralRadiusOptions options;
      options.dense_max_n = 0;
      const SpectralRadius r = internal::iid_spectral_radius(op, options, nullptr, &V);
      const SpectralRadius l = internal::iid_spectral_radius(adjoint, options, nullptr, &U);
      if (!r.summary.converged() || !l.summary.converged() || V.size() == 0 || U.size() == 0) {
        out.message = "Arnoldi on the collapsed operator: " + r.summary.brief() + "; on its adjoint: " + l.summary.brief();
        return out;
      }
      rho = r.value;
    }
    if (!(rho > 0)) {
      out.message = "rho = 0: no Perron direction";
      return out;
    }
    const Vector w = *pi / pi->sum();
    for (int j = 0; j < k; ++j) {
      out.right.push_back(w(j) * V);
      out.left.push_back(system.F[j].transpose() * U * system.F[j] / rho);
    }
    out.rho = rho;
  } else {
    out.method = "dense (mode-coupled operator)";
    const JumpOperator op(system);
    if (op.svec_dimension() > kJumpDenseMaxDimension) {
      out.message = "above the dense limit of " + std::to_string(kJumpDenseMaxDimension) +
                    " unknowns and the modes are not i.i.d.: no Perron pair";
      return out;
    }
    const Matrix M = op.to_dense_svec();
    const auto right = dense_perron(M), left = dense_perron(M.transpose());
    if (!right || !left) {
      out.message = "the top eigenvalue is not real, or the eigensolve failed";
      return out;
    }
    out.rho = right->first;
    out.right = blocks_of(right->second, N, k);
    out.left = blocks_of(left->second, N, k);
  }
  normalize_blocks(out.right);
  normalize_blocks(out.left);
  for (int j = 0; j < k; ++j) out.inner += (out.left[j] * out.right[j]).trace();
  out.converged = std::isfinite(out.inner);
  return out;
}

bool jump_adjoint_available(const JumpSystem& system) {
  if (const std::optional<Vector> pi = iid_mode_distribution(system)) {
    std::vector<Matrix> Ft;
    for (const Matrix& F : system.F) Ft.push_back(F.transpose());
    return IidJumpOperator(Ft, *pi).low_rank() <= kIidMaxLowRank || svec_size(system.N()) <= kJumpDenseMaxDimension;
  }
  return JumpOperator(system).svec_dimension() <= kJumpDenseMaxDimension;
}

std::vector<Matrix> mix_by_transition(const JumpSystem& system, const std::vector<Matrix>& Y) {
  if (static_cast<int>(Y.size()) != system.modes())
    throw std::invalid_argument("mix_by_transition: one block per mode");
  std::vector<Matrix> out;
  for (int i = 0; i < system.modes(); ++i) {
    Matrix M = Matrix::Zero(system.N(), system.N());
    for (int j = 0; j < system.modes(); ++j)
      if (system.transition(i, j) != 0.0) M += system.transition(i, j) * Y[j];
    out.push_back(std::move(M));
  }
  return out;
}

std::optional<std::vector<Matrix>> jump_adjoint_solve(const JumpSystem& system, const std::vector<Matrix>& C) {
  const int N = system.N(), k = system.modes();
  if (static_cast<int>(C.size()) != k) throw std::invalid_argument("jump_adjoint_solve: one block of C per mode");
  for (const Matrix& c : C)
    if (c.rows() != N || c.cols() != N) throw std::invalid_argument("jump_adjoint_solve: every block of C must be N x N");
  std::vector<Matrix> Y;
  if (const std::optional<Vector> pi = iid_mode_distribution(system)) {
    std::vector<Matrix> Ft;
    for (const Matrix& F : system.F) Ft.push_back(F.transpose());
    const IidJumpOperator adjoint(Ft, *pi);
    const Vector w = *pi / pi->sum();
    Matrix Cbar = Matrix::Zero(N, N);
    for (int i = 0; i < k; ++i) Cbar += w(i) * C[i];
    Matrix Ybar;
    if (adjoint.low_rank() <= kIidMaxLowRank) {
      const internal::IidResolvent resolvent(adjoint);
      if (!resolvent.ok()) return std::nullopt;
      Ybar = resolvent.solve(symmetrize(Cbar));
    } else if (svec_size(N) <= kJumpDenseMaxDimension) {
      const Matrix M = adjoint.to_dense_svec();
      const Vector y = (Matrix::Identity(M.rows(), M.cols()) - M).partialPivLu().solve(svec(symmetrize(Cbar)));
      Ybar = smat(y, N);
    } else {
      return std::nullopt;
    }
    for (int i = 0; i < k; ++i) Y.push_back(symmetrize(Matrix(system.F[i].transpose() * Ybar * system.F[i] + C[i])));
  } else {
    const JumpOperator op(system);
    if (op.svec_dimension() > kJumpDenseMaxDimension) return std::nullopt;
    const Matrix M = op.to_dense_svec();
    std::vector<Matrix> Cs;
    for (const Matrix& c : C) Cs.push_back(symmetrize(c));
    const Vector y = (Matrix::Identity(M.rows(), M.cols()) - M.transpose()).partialPivLu().solve(stacked_svec(Cs));
    Y = blocks_of(y, N, k);
  }
  for (const Matrix& y : Y)
    if (!y.allFinite()) return std::nullopt;
  return Y;
}

}  // namespace covop::lyapunov

namespace covop::lyapunov {

JumpTilt jump_value_tilt(const JumpSystem& system) {
  JumpTilt out;
  const int N = system.N(), k = system.modes();
  const JumpPerronPair pair = jump_perron_pair(system);
  std::vector<Matrix>& Z = out.tilt.value;
  if (pair.converged) {
    for (const Matrix& z : mix_by_transition(system, pair.left)) Z.push_back(symmetrize(z));
    out.tilt.rho = pair.rho;
    out.description = "value tilt: the next mode drawn in proportion to P_ij <Z_j, F_j Y F_j^T>, Z_i = sum_j P_ij U_j "
                      "with U the left Perron vector of the exact jump operator (rho = " +
                      significant(pair.rho, 6) + ", " + pair.method + ")";
  } else {
    Z.assign(static_cast<std::size_t>(k), Matrix::Identity(N, N));
    out.description = "value tilt with Z_i = I (no Perron pair: " + pair.message + "); unbiased, not variance-reduced";
  }
  double trace = 0;
  for (const Matrix& z : Z) trace += z.trace();
  const double scale = trace > 0 && std::isfinite(trace) ? k * N / trace : 1.0;
  for (Matrix& z : Z) {
    z = z * scale + internal::kTiltValueFloor * Matrix::Identity(N, N);
    z.topLeftCorner(system.n, system.n) += kJumpTiltEstimandWeight * Matrix::Identity(system.n, system.n);
  }
  const Vector pi = system.stationary();
  Vector start(k);
  for (int i = 0; i < k; ++i)
    start(i) = std::max(0.0, pi(i)) * std::max(0.0, Z[i].cwiseProduct(system.noise_in(i)).sum());
  const double total = start.sum();
  out.tilt.initial = Vector::Constant(k, 0.5 / k);
  if (total > 0 && std::isfinite(total)) out.tilt.initial += 0.5 * start / total;
  else out.tilt.initial = Vector::Constant(k, 1.0 / k);
  out.tilt.initial /= out.tilt.initial.sum();
  return out;
}

}  // namespace covop::lyapunov
