// Markov-jump second moments and the paper's Markov results (see markov.hpp).
#include "covop/lyapunov/markov.hpp"

#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "covop/core/errors.hpp"
#include "covop/core/linalg.hpp"
#include "covop/lyapunov/paper.hpp"
#include "covop/lyapunov/generalized.hpp"
#include "covop/lyapunov/stein.hpp"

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

double markov_residual(const MarkovOperator& op, const std::vector<Matrix>& Q,
                       const std::array<double, 2>& pi, const Matrix& W) {
  std::vector<Matrix> image;
  op.apply(Q, image);
  double r2 = 0, s2 = 0;
  for (int j = 0; j < 2; ++j) {
    r2 += (Q[j] - image[j] - pi[j] * W).squaredNorm();
    s2 += Q[j].squaredNorm();
  }
  return s2 > 0 ? std::sqrt(r2 / s2) : std::sqrt(r2);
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
  const std::array<double, 2> pi = {op.q() / (op.p() + op.q()), op.p() / (op.p() + op.q())};

  std::vector<Matrix> Q(2);
  constexpr int kDenseMaxN = 12;
  if (n <= kDenseMaxN) {
    result.summary.method_used = "kronecker";
    const Matrix M = op.to_dense_svec();
    const Eigen::Index d = M.rows() / 2;
    Vector rhs(2 * d);
    rhs << pi[0] * svec(W), pi[1] * svec(W);
    const Vector x = (Matrix::Identity(2 * d, 2 * d) - M).partialPivLu().solve(rhs);
    Q[0] = smat(Vector(x.head(d)), n);
    Q[1] = smat(Vector(x.tail(d)), n);
    result.summary.iterations = 1;
  } else {
    // Block Gauss-Seidel, a regular splitting (converges iff rho < 1):
    //   Q_ON  = (1-p) G Q_ON G^T + [q A Q_OFF A^T + pi_ON W]
    //   Q_OFF = (1-q) A Q_OFF A^T + [p G Q_ON G^T + pi_OFF W]
    result.summary.method_used = "splitting";
    const SteinSchurSolver on(op.closed_loop(), 1.0 - op.p());
    const SteinSchurSolver off(op.A(), 1.0 - op.q());
    if (!on.solvable() || !off.solvable())
      return finish(Termination::kNumericalFailure, "a mode's Stein equation is singular");
    Q[0] = Matrix::Zero(n, n);
    Q[1] = Matrix::Zero(n, n);
    constexpr int kMaxSweeps = 5000;
    constexpr double kTolerance = 1e-14;
    for (int sweep = 1; sweep <= kMaxSweeps; ++sweep) {
      Q[0] = symmetrize(on.solve(op.q() * op.A() * Q[1] * op.A().transpose() + pi[0] * W));
      Q[1] = symmetrize(off.solve(op.p() * op.closed_loop() * Q[0] * op.closed_loop().transpose() +
                                  pi[1] * W));
      result.summary.iterations = sweep;
      if (markov_residual(op, Q, pi, W) <= kTolerance) break;
    }
  }
  result.closed = symmetrize(Q[0]);
  result.open = symmetrize(Q[1]);
  result.total = result.closed + result.open;
  result.summary.relative_residual = markov_residual(op, {result.closed, result.open}, pi, W);
  if (!result.total.allFinite()) return finish(Termination::kNumericalFailure, "non-finite solution");
  constexpr double kAccepted = 1e-10;  // far above round-off; a failed splitting lands far above it
  if (result.summary.relative_residual > kAccepted)
    return finish(Termination::kMaxIterations, "block splitting did not reach the tolerance");
  return finish(Termination::kConverged, "");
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
