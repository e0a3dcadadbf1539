// Markov-jump second moments and the paper's Markov results (see markov.hpp).
#include "covop/lyapunov/markov.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "covop/core/errors.hpp"
#include "covop/core/linalg.hpp"
#include "covop/lyapunov/paper.hpp"
#include "covop/lyapunov/generalized.hpp"
#include "covop/lyapunov/stein.hpp"
#include "covop/lyapunov/tolerances.hpp"

namespace covop::lyapunov {

MarkovOperator::MarkovOperator(Matrix A, Matrix closed_loop, double p, double q)
    : A_(std::move(A)), G_(std::move(closed_loop)), p_(p), q_(q) {
  if (A_.rows() != A_.cols() || G_.rows() != A_.rows() || G_.cols() != A_.cols())
    throw std::invalid_argument("MarkovOperator: A and the closed loop must be n x n");
  if (!(p >= 0.0 && p <= 1.0) || !(q >= 0.0 && q <= 1.0))
    throw std::invalid_argument("MarkovOperator: p and q must be in [0, 1]");
}

void MarkovOperator::apply(const std::vector<Matrix>& in, std::vector<Matrix>& out) const {
  COVOP_DEMAND(in.size() == 2);
  out.resize(2);
  const Matrix closed = G_ * in[0] * G_.transpose();  // from ON
  const Matrix open = A_ * in[1] * A_.transpose();    // from OFF
  // Q_j' = sum_i T_ij F_i Q_i F_i^T, T = [[1-p, p], [q, 1-q]].
  out[0] = (1.0 - p_) * closed + q_ * open;
  out[1] = p_ * closed + (1.0 - q_) * open;
}

Matrix MarkovOperator::to_dense_svec() const {
  const Matrix MG = congruence_svec(G_), MA = congruence_svec(A_);
  const Eigen::Index d = MG.rows();
  Matrix M(2 * d, 2 * d);
  M << (1.0 - p_) * MG, q_ * MA, p_ * MG, (1.0 - q_) * MA;
  return M;
}

namespace {

/// Relative residual ||Q - A_markov(Q) - rhs||_F / ||Q||_F over both blocks, and the
/// residual itself in R when asked.
double markov_residual(const MarkovOperator& op, const std::vector<Matrix>& Q,
                       const std::vector<Matrix>& rhs, std::vector<Matrix>* R = nullptr) {
  std::vector<Matrix> image;
  op.apply(Q, image);
  double r2 = 0, s2 = 0;
  if (R) R->resize(2);
  for (int j = 0; j < 2; ++j) {
    const Matrix residual = Q[j] - image[j] - rhs[j];
    r2 += residual.squaredNorm();
    s2 += Q[j].squaredNorm();
    if (R) (*R)[j] = residual;
  }
  return s2 > 0 ? std::sqrt(r2 / s2) : std::sqrt(r2);
}

/// The componentwise magnitude of the residual's terms over both blocks,
/// || (|Q_j| + sum_i T_ij |F_i||Q_i||F_i|^T + |rhs_j|)_j ||_F: the residual is judged
/// against it (its rounding is of order n eps times it), as in generalized.cpp.
double markov_magnitude(const MarkovOperator& op, const std::vector<Matrix>& Q,
                        const std::vector<Matrix>& rhs) {
  const Matrix absG = op.closed_loop().cwiseAbs(), absA = op.A().cwiseAbs();
  const Matrix from_on = absG * Q[0].cwiseAbs() * absG.transpose();
  const Matrix from_off = absA * Q[1].cwiseAbs() * absA.transpose();
  const double on = (Q[0].cwiseAbs() + (1.0 - op.p()) * from_on + op.q() * from_off + rhs[0].cwiseAbs()).squaredNorm();
  const double off = (Q[1].cwiseAbs() + op.p() * from_on + (1.0 - op.q()) * from_off + rhs[1].cwiseAbs()).squaredNorm();
  return std::sqrt(on + off);
}

// The backward error is the residual over markov_magnitude; below kDenseReliableRcond the
// dense solve is cross-checked by the block splitting (tolerances.hpp).
using internal::kConvergedBackwardError;
using internal::kDenseReliableRcond;
constexpr int kDenseMaxN = 12;

struct BlockSolve {
  std::vector<Matrix> Q;  ///< empty when the method could not run
  std::string method;
  int iterations = 0;
  double rcond = -1;      ///< dense only
  bool exhausted = false; ///< the splitting used its whole sweep budget
  std::string failure;    ///< why Q is empty
};

/// (I - M) [svec Q_ON; svec Q_OFF] = [svec rhs_ON; svec rhs_OFF] by LU with full pivoting
/// and 3 steps of iterative refinement.
BlockSolve solve_dense(const MarkovOperator& op, const std::vector<Matrix>& rhs) {
  BlockSolve out;
  out.method = "kronecker";
  const int n = op.n();
  const Matrix M = op.to_dense_svec();
  const Eigen::Index d = M.rows() / 2;
  const Matrix system = Matrix::Identity(2 * d, 2 * d) - M;
  Eigen::FullPivLU<Matrix> lu(system);
  lu.setThreshold(0.0);  // only an exactly zero pivot stops it; rho < 1 is already known
  out.iterations = 1;
  if (!lu.isInvertible()) {
    out.rcond = 0;
    out.failure = "the dense system has a zero pivot (ill-conditioned: rho < 1 was established)";
    return out;
  }
  out.rcond = lu.rcond();
  Vector b(2 * d);
  b << svec(rhs[0]), svec(rhs[1]);
  Vector x = lu.solve(b);
  for (int step = 0; step < 3 && x.allFinite(); ++step) {
    const Vector r = b - system * x;
    if (r.norm() == 0.0) break;
    x += lu.solve(r);
    ++out.iterations;
  }
  out.Q = {smat(Vector(x.head(d)), n), smat(Vector(x.tail(d)), n)};
  return out;
}

/// Block Gauss-Seidel, a regular splitting (converges iff rho < 1):
///   Q_ON  = (1-p) G Q_ON G^T + [q A Q_OFF A^T + rhs_ON]
///   Q_OFF = (1-q) A Q_OFF A^T + [p G Q_ON G^T + rhs_OFF]
BlockSolve solve_block_splitting(const MarkovOperator& op, const std::vector<Matrix>& rhs) {
  BlockSolve out;
  out.method = "splitting";
  const int n = op.n();
  const SteinSchurSolver on(op.closed_loop(), 1.0 - op.p());
  const SteinSchurSolver off(op.A(), 1.0 - op.q());
  if (!on.solvable() || !off.solvable()) {
    out.failure = "a mode's Stein equation is singular";
    return out;
  }
  std::vector<Matrix> Q = {Matrix::Zero(n, n), Matrix::Zero(n, n)};
  constexpr int kMaxSweeps = 5000;
  // A residual that has set no new minimum for kStallSweeps sweeps sits at its round-off
  // floor (far from normal modes, e.g. entries of 1e4, put it near 1e-7): stop there and
  // let the backward error judge the answer, instead of spending the whole budget.
  constexpr int kStallSweeps = 20;
  double best = std::numeric_limits<double>::infinity();
  int since_best = 0;
  out.exhausted = true;
  for (int sweep = 1; sweep <= kMaxSweeps; ++sweep) {
    Q[0] = symmetrize(on.solve(op.q() * op.A() * Q[1] * op.A().transpose() + rhs[0]));
    Q[1] = symmetrize(off.solve(op.p() * op.closed_loop() * Q[0] * op.closed_loop().transpose() + rhs[1]));
    out.iterations = sweep;
    const double residual = markov_residual(op, Q, rhs);
    if (residual <= kIterativeSolveTolerance) {
      out.exhausted = false;
      break;
    }
    if (residual < best) {
      best = residual;
      since_best = 0;
    } else if (++since_best >= kStallSweeps) {
      out.exhausted = false;
      break;
    }
  }
  out.Q = std::move(Q);
  return out;
}

struct Judged {
  BlockSolve solve;
  double relative_residual = -1;
  double backward_error = -1;
};

Judged judge(const MarkovOperator& op, const std::vector<Matrix>& rhs, BlockSolve solve) {
  Judged j;
  if (solve.Q.size() == 2) {
    solve.Q[0] = symmetrize(solve.Q[0]);
    solve.Q[1] = symmetrize(solve.Q[1]);
    if (!solve.Q[0].allFinite() || !solve.Q[1].allFinite()) {
      solve.failure = "non-finite solution";
      solve.Q.clear();
    }
  }
  if (solve.Q.size() == 2) {
    j.relative_residual = markov_residual(op, solve.Q, rhs);
    const double scale = std::sqrt(solve.Q[0].squaredNorm() + solve.Q[1].squaredNorm());
    const double magnitude = markov_magnitude(op, solve.Q, rhs);
    j.backward_error = j.relative_residual <= kConvergedBackwardError || !(magnitude > 0)
                           ? j.relative_residual
                           : j.relative_residual * scale / magnitude;
  }
  j.solve = std::move(solve);
  return j;
}

bool accurate(const Judged& j) {
  return j.solve.Q.size() == 2 && j.backward_error <= kConvergedBackwardError;
}

/// The steady state for the right-hand sides rhs: dense up to n = 12 (cross-checked by
/// the block splitting when ill-conditioned or inaccurate), the splitting above.
Judged solve_blocks(const MarkovOperator& op, const std::vector<Matrix>& rhs) {
  if (op.n() > kDenseMaxN) return judge(op, rhs, solve_block_splitting(op, rhs));
  Judged dense = judge(op, rhs, solve_dense(op, rhs));
  if (accurate(dense) && dense.solve.rcond >= kDenseReliableRcond) return dense;
  Judged split = judge(op, rhs, solve_block_splitting(op, rhs));
  if (accurate(split)) return split;
  if (accurate(dense)) return dense;
  if (split.solve.Q.size() == 2 && (dense.solve.Q.size() != 2 || split.backward_error < dense.backward_error))
    return split;
  return dense.solve.Q.size() == 2 ? dense : split;
}

}  // namespace

MarkovSteadyState markov_steady_state(const MarkovOperator& op, const Matrix& W) {
  const auto start = std::chrono::steady_clock::now();
  MarkovSteadyState result;
  const int n = op.n();
  if (W.rows() != n || W.cols() != n || !is_positive_semidefinite(W))
    throw std::invalid_argument("markov_steady_state: W must be n x n symmetric PSD");
  auto finish = [&](Termination t, std::string message) {
    result.summary.termination = t;
    result.summary.message = std::move(message);
    result.summary.seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    return result;
  };
  result.summary.method_requested = "auto";
  if (op.p() + op.q() == 0.0)
    return finish(Termination::kNoSolution, "p = q = 0: the chain has no stationary distribution");
  const SpectralRadius rho = spectral_radius(op);
  if (!rho.summary.converged()) return finish(Termination::kNumericalFailure, rho.summary.message);
  if (rho.value >= 1.0)
    return finish(Termination::kNoSolution, "rho >= 1: not mean-square stable, no steady state");
  const double pi_on = op.q() / (op.p() + op.q()), pi_off = op.p() / (op.p() + op.q());
  const std::vector<Matrix> rhs = {pi_on * W, pi_off * W};

  const Judged solved = solve_blocks(op, rhs);
  result.summary.method_used = solved.solve.method;
  result.summary.iterations = solved.solve.iterations;
  std::string note;
  if (solved.solve.method == "splitting" && n <= kDenseMaxN)
    note = "the dense system was ill-conditioned or inaccurate; solved by the block splitting";
  else if (solved.solve.method == "kronecker" && solved.solve.rcond < kDenseReliableRcond) {
    char buffer[200];
    std::snprintf(buffer, sizeof buffer,
                  "ill-conditioned: the dense system has reciprocal condition estimate %.2e", solved.solve.rcond);
    note = buffer;
  }
  if (solved.solve.Q.size() != 2) return finish(Termination::kNumericalFailure, solved.solve.failure);
  result.closed = solved.solve.Q[0];
  result.open = solved.solve.Q[1];
  result.total = result.closed + result.open;
  result.summary.relative_residual = solved.relative_residual;

  // PSD within the answer's error level (as generalized.cpp argues): with X the steady
  // state for right-hand sides (I, I) and r >= max_j ||R_j||_2, the exact Q_j are within
  // +-r X_j of the computed ones, so lambda_min(total) >= -r v^T (X_ON + X_OFF) v must hold.
  // rho < 1 is established, so the exact total is PSD: a violation is a failed solve.
  if (!is_positive_semidefinite(result.total)) {
    const Eigen::SelfAdjointEigenSolver<Matrix> eig(result.total);
    std::optional<double> level;
    double smallest = 0;
    if (eig.info() == Eigen::Success) {
      smallest = eig.eigenvalues()(0);
      std::vector<Matrix> R;
      markov_residual(op, {result.closed, result.open}, rhs, &R);
      const double r = std::max(R[0].norm(), R[1].norm()) +
                       n * std::numeric_limits<double>::epsilon() *
                           markov_magnitude(op, {result.closed, result.open}, rhs);
      const Judged unit = solve_blocks(op, {Matrix::Identity(n, n), Matrix::Identity(n, n)});
      if (unit.solve.Q.size() == 2) {
        // X_ON + X_OFF >= 2 I: a smaller quadratic form means X is itself too inaccurate.
        const Matrix X = unit.solve.Q[0] + unit.solve.Q[1];
        const Vector v = eig.eigenvectors().col(0);
        const double along = v.dot(X * v);
        if (along >= 2.0 * (1.0 - kPsdTolerance * X.norm())) level = r * along;
      }
    }
    char buffer[320];
    if (level && smallest >= -*level) {
      std::snprintf(buffer, sizeof buffer,
                    "the total is PSD within its error level: smallest eigenvalue %.2e, error "
                    "level %.2e (a singular or nearly singular steady state)",
                    smallest, *level);
      note = note.empty() ? buffer : note + "; " + buffer;
    } else {
      if (level) {
        std::snprintf(buffer, sizeof buffer,
                      "the computed steady state is not PSD: smallest eigenvalue %.2e beyond its "
                      "error level %.2e, although rho = %.6g < 1 makes the exact one PSD",
                      smallest, *level, rho.value);
      } else {
        std::snprintf(buffer, sizeof buffer,
                      "the computed steady state is not PSD (smallest eigenvalue %.2e) and its error "
                      "level could not be estimated, although rho = %.6g < 1 makes the exact one PSD",
                      smallest, rho.value);
      }
      result.total.resize(0, 0);
      result.closed.resize(0, 0);
      result.open.resize(0, 0);
      return finish(Termination::kNumericalFailure, buffer);
    }
  }
  if (!accurate(solved)) {
    char buffer[300];
    std::snprintf(buffer, sizeof buffer,
                  "%srelative residual %.3g (backward error %.2e) is above the tolerance %.0e: the "
                  "best estimate is returned",
                  solved.solve.exhausted ? "block splitting used its whole sweep budget; " : "",
                  solved.relative_residual, solved.backward_error, kConvergedBackwardError);
    return finish(solved.solve.exhausted ? Termination::kMaxIterations : Termination::kInaccurate,
                  note.empty() ? buffer : std::string(buffer) + "; " + note);
  }
  return finish(Termination::kConverged, note);
}

std::vector<Matrix> markov_transient(const MarkovOperator& op, const Matrix& W, const Matrix& P0,
                                     double pi0, int steps) {
  if (!(pi0 >= 0.0 && pi0 <= 1.0)) throw std::invalid_argument("markov_transient: pi0 in [0, 1]");
  std::vector<Matrix> totals;
  totals.reserve(steps + 1);
  // x_0 is independent of gamma_0: Q_j(0) = P(gamma_0 = j) P0.
  std::vector<Matrix> Q = {(1.0 - pi0) * P0, pi0 * P0}, next;
  double pi_off = pi0;
  totals.push_back(P0);
  for (int k = 0; k < steps; ++k) {
    op.apply(Q, next);
    pi_off = pi_off * (1.0 - op.q()) + (1.0 - pi_off) * op.p();  // P(gamma_{k+1} = OFF)
    next[0] += (1.0 - pi_off) * W;
    next[1] += pi_off * W;
    Q.swap(next);
    totals.push_back(Q[0] + Q[1]);
  }
  return totals;
}

std::vector<Matrix> conditional_covariance(const Matrix& A, const Matrix& closed_loop,
                                           const Matrix& W, const Matrix& P0,
                                           const std::vector<int>& gammas) {
  std::vector<Matrix> out;
  out.reserve(gammas.size() + 1);
  out.push_back(P0);
  Matrix P = P0;
  for (int gamma : gammas) {
    if (gamma != 0 && gamma != 1) throw std::invalid_argument("conditional_covariance: gamma_k must be 0 or 1");
    const Matrix& F = gamma == 1 ? A : closed_loop;
    P = F * P * F.transpose() + W;
    out.push_back(P);
  }
  return out;
}

bool markov_scalar_mean_square_stable(double alpha, double c, double p, double q) {
  const double gc = (1.0 - p) * c * c, ga = (1.0 - q) * alpha * alpha;
  return gc < 1.0 && ga < 1.0 && (1.0 - gc) * (1.0 - ga) > p * q * c * c * alpha * alpha;
}

double markov_scalar_spectral_radius(double alpha, double c, double p, double q) {
  // [[a, b], [d, e]] = [[(1-p) c^2, q alpha^2], [p c^2, (1-q) alpha^2]]: a nonnegative
  // matrix, so its Perron root is the larger real eigenvalue.
  const double a = (1.0 - p) * c * c, b = q * alpha * alpha, d = p * c * c, e = (1.0 - q) * alpha * alpha;
  const double half_trace = 0.5 * (a + e);
  return half_trace + std::sqrt(0.25 * (a - e) * (a - e) + b * d);
}

namespace paper {

MarkovRatioTest markov_ratio_test(const Matrix& A, const Matrix& closed_loop, double p, double q) {
  MarkovRatioTest t;
  const double a = spectral_norm(A), g = spectral_norm(closed_loop);
  t.applies = g < 1.0;
  if (!t.applies) return t;
  t.ratio_bound = a <= 1.0 ? std::numeric_limits<double>::infinity() : (1.0 - g * g) / (a * a - 1.0);
  const double ratio = p == 0.0 ? 0.0 : (q == 0.0 ? std::numeric_limits<double>::infinity() : p / q);
  // An infinite bound (||A||_2 <= 1): every mode contracts, any p/q passes.
  t.mean_square_stable = std::isinf(*t.ratio_bound) || ratio < *t.ratio_bound;
  return t;
}

std::optional<Matrix> markov_steady_state_paper(const Matrix& A, const Matrix& closed_loop,
                                                double p, double q, const Matrix& W) {
  if (p + q == 0.0) return std::nullopt;
  const BernoulliOperator op(A, closed_loop, p / (p + q));
  if (spectral_radius(op).value >= 1.0) return std::nullopt;
  const GeneralizedSolution sol = solve_generalized_lyapunov(op, W);
  if (!sol.summary.converged()) return std::nullopt;
  return sol.P;
}

std::vector<Matrix> markov_transient_paper(const Matrix& A, const Matrix& closed_loop, double p,
                                           double q, const Matrix& W, const Matrix& P0, double pi0,
                                           int steps) {
  std::vector<Matrix> out;
  out.reserve(steps + 1);
  Matrix P = P0;
  double pi = pi0;
  out.push_back(P);
  for (int k = 0; k < steps; ++k) {
    P = pi * (A * P * A.transpose()) + (1.0 - pi) * (closed_loop * P * closed_loop.transpose()) + W;
    pi = pi * (1.0 - q) + (1.0 - pi) * p;
    out.push_back(P);
  }
  return out;
}

std::vector<double> markov_variance_transient_paper(double alpha, double b, double l, double p,
                                                    double q, double pi0, double sigma0_squared,
                                                    double noise_variance, double capacity_bits,
                                                    double epsilon, int steps) {
  const double c = alpha - b * l;
  const bool finite = !std::isinf(capacity_bits);
  const double eta_g = finite ? eta(capacity_bits) * quant_weight(b, l) : 0.0;
  const double G = finite ? quant_weight(b, l) : 0.0;
  std::vector<double> out;
  out.reserve(steps + 1);
  double sigma2 = sigma0_squared, pi = pi0;
  out.push_back(sigma2);
  for (int k = 0; k < steps; ++k) {
    const double omega2 = alpha * alpha * pi + c * c * (1.0 - pi);
    sigma2 = (omega2 + eta_g * (1.0 - pi)) * sigma2 + noise_variance + G * (1.0 - pi) * epsilon;
    pi = pi * (1.0 - q) + (1.0 - pi) * p;
    out.push_back(sigma2);
  }
  return out;
}

double theorem13_floor_bits(double alpha) { return theorem4_floor_bits(alpha); }

double theorem13_floor_bits_as_printed(double alpha) {
  return 0.5 * std::log2(alpha * alpha / (6.0 * M_PI * M_E));
}

std::optional<double> theorem13_ratio_bound(double alpha, double b, double l, double capacity_bits) {
  const double c = alpha - b * l;
  if (std::isinf(capacity_bits)) return (1.0 - c * c) / (alpha * alpha - 1.0);
  if (capacity_bits <= theorem13_floor_bits(alpha)) return std::nullopt;
  return (1.0 - c * c - eta(capacity_bits) * quant_weight(b, l)) / (alpha * alpha - 1.0);
}

std::optional<double> theorem13_variance(double alpha, double b, double l, double p, double q,
                                         double capacity_bits, double epsilon, double noise_variance) {
  if (q == 0.0) return std::nullopt;
  const double c = alpha - b * l;
  const double r = p / q;
  const double eta_g = std::isinf(capacity_bits) ? 0.0 : eta(capacity_bits) * quant_weight(b, l);
  if (!std::isinf(capacity_bits) && capacity_bits <= theorem4_floor_bits(alpha)) return std::nullopt;
  const double denominator = (1.0 + r) - (alpha * alpha * r + c * c + eta_g);
  if (denominator <= 0.0) return std::nullopt;
  const double G = std::isinf(capacity_bits) ? 0.0 : quant_weight(b, l);
  return (noise_variance * (1.0 + r) + epsilon * G) / denominator;
}

}  // namespace paper

}  // namespace covop::lyapunov
