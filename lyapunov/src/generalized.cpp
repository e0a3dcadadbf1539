// Solvers for P = p A P A^T + (1 - p) G P G^T + W (see generalized.hpp).
#include "covop/lyapunov/generalized.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <stdexcept>

#include "covop/core/errors.hpp"
#include "covop/core/linalg.hpp"
#include "covop/lyapunov/stein.hpp"

namespace covop::lyapunov {
namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

/// Copies the lower triangle of the square X onto its upper triangle.
void mirror_lower(Matrix& X) {
  for (Eigen::Index j = 0; j < X.cols(); ++j)
    for (Eigen::Index i = j + 1; i < X.rows(); ++i) X(j, i) = X(i, j);
}

/// The splitting T_p = (1-p) G . G^T  +  p A . A^T, in the real Schur basis of G:
/// Stein solves with T, the second term with A~ = U^T A U. Every matrix it handles is
/// symmetric (W is, and both terms preserve symmetry), so all of them are kept exactly
/// symmetric and only lower triangles of symmetric products are computed.
class SchurSplitting {
 public:
  SchurSplitting(const BernoulliOperator& op, const Matrix& W)
      : stein_(op.closed_loop(), 1.0 - op.p()), p_(op.p()) {
    if (!stein_.solvable()) return;
    stein_.cache_block_solves();  // every sweep / GMRES iteration reuses them
    const Matrix& U = stein_.U();
    const int n = op.n();
    work_.resize(n, n);
    work_.noalias() = op.A() * U;
    A_tilde_.noalias() = U.transpose() * work_;
    work_.noalias() = W * U;
    W_tilde_.resize(n, n);
    W_tilde_.triangularView<Eigen::Lower>() = U.transpose() * work_;
    mirror_lower(W_tilde_);
  }
  bool solvable() const { return stein_.solvable(); }
  /// U^T W U, exactly symmetric.
  const Matrix& W_tilde() const { return W_tilde_; }
  /// Y <- S(Y): solves Y' = (1-p) T Y' T^T + Y for symmetric Y (lower triangle read).
  void stein(Matrix& Y) const { stein_.solve_symmetric_in_schur_basis(Y); }
  /// out = p A~ Y A~^T for symmetric Y; out exactly symmetric.
  void second_term(const Matrix& Y, Matrix& out) {
    work_.noalias() = A_tilde_ * Y;
    out.resize(Y.rows(), Y.cols());
    out.triangularView<Eigen::Lower>() = p_ * work_ * A_tilde_.transpose();
    mirror_lower(out);
  }
  /// U Y U^T for symmetric Y.
  Matrix to_original_basis(const Matrix& Y) {
    work_.noalias() = stein_.U() * Y;
    Matrix P(Y.rows(), Y.cols());
    P.triangularView<Eigen::Lower>() = work_ * stein_.U().transpose();
    mirror_lower(P);
    return P;
  }

 private:
  SteinSchurSolver stein_;
  double p_;
  Matrix A_tilde_, W_tilde_, work_;
};

/// Symmetric matrices as svec vectors (operator.hpp's convention: the lower triangle by
/// columns, off-diagonal entries scaled by sqrt 2, so the Euclidean norm and inner
/// product are the Frobenius ones). Only the lower triangle is read or written.
void pack_lower(const Matrix& X, double* out) {
  const int n = static_cast<int>(X.rows());
  for (int j = 0; j < n; ++j) {
    const double* column = X.data() + static_cast<Eigen::Index>(j) * n;
    *out++ = column[j];
    for (int i = j + 1; i < n; ++i) *out++ = std::numbers::sqrt2 * column[i];
  }
}
void unpack_lower(const double* in, Matrix& X) {
  const int n = static_cast<int>(X.rows());
  constexpr double kInverseSqrt2 = 1.0 / std::numbers::sqrt2;
  for (int j = 0; j < n; ++j) {
    double* column = X.data() + static_cast<Eigen::Index>(j) * n;
    column[j] = *in++;
    for (int i = j + 1; i < n; ++i) column[i] = kInverseSqrt2 * *in++;
  }
}

/// The status when (1-p) lambda_i(G) lambda_j(G) = 1: the splitting's Stein equation
/// (the preconditioner of GMRES) has no unique solution.
GeneralizedSolution singular_splitting() {
  GeneralizedSolution result;
  result.summary.termination = Termination::kNoSolution;
  result.summary.message = "(1-p) lambda_i(G) lambda_j(G) = 1: the splitting's Stein equation is singular";
  return result;
}

/// The paper's n(n+1)/2 system (I - M) svec(P) = svec(W). When I - T_p is nearly
/// singular (rho(T_p) within round-off of 1, e.g. a nearly marginal gain, or entries
/// spanning many orders of magnitude) the LU's rank test would call it singular although
/// rho < 1 makes it invertible: the system is solved anyway, polished by iterative
/// refinement (residuals in the operator form), and the LU's reciprocal condition
/// estimate is reported in the message when it is small.
GeneralizedSolution solve_kronecker(const BernoulliOperator& op, const Matrix& W) {
  GeneralizedSolution result;
  const int n = op.n();
  const Matrix M = op.to_dense_svec();
  const Matrix system = Matrix::Identity(M.rows(), M.cols()) - M;
  Eigen::FullPivLU<Matrix> lu(system);
  lu.setThreshold(0.0);  // only an exactly zero pivot is singular here; accuracy is checked below
  result.summary.iterations = 1;
  if (!lu.isInvertible()) {
    result.summary.termination = Termination::kNoSolution;
    result.summary.message = "I - T_p is singular: 1 is an eigenvalue of T_p";
    return result;
  }
  const Vector b = svec(W);
  Vector x = lu.solve(b);
  // Iterative refinement: a few steps of x += (I - M)^{-1} (b - (I - M) x).
  constexpr int kRefinementSteps = 3;
  for (int step = 0; step < kRefinementSteps && x.allFinite(); ++step) {
    const Vector r = b - system * x;
    if (r.norm() == 0.0) break;
    x += lu.solve(r);
    ++result.summary.iterations;
  }
  result.P = smat(x, n);
  result.summary.termination = Termination::kConverged;
  const double rcond = lu.rcond();
  // Below 1e-8 a solve keeps fewer than about 8 correct digits in the worst case.
  if (rcond < 1e-8) {
    char buffer[200];
    std::snprintf(buffer, sizeof buffer,
                  "ill-conditioned: I - T_p is nearly singular (reciprocal condition estimate %.2e); "
                  "solved with iterative refinement",
                  rcond);
    result.summary.message = buffer;
  }
  return result;
}

GeneralizedSolution solve_splitting(const BernoulliOperator& op, const Matrix& W,
                                    const GeneralizedOptions& options) {
  GeneralizedSolution result;
  SchurSplitting split(op, W);
  if (!split.solvable()) return singular_splitting();
  const int n = op.n();
  Matrix Y = split.W_tilde();
  split.stein(Y);
  const double initial_norm = Y.norm();
  Matrix K(n, n), K_next(n, n);
  split.second_term(Y, K);
  // Divergence guard: the iterates increase in the PSD order from S(W); growth by 1e12
  // over the first iterate means rho(split) >= 1 (or 1 - rho < ~1e-12).
  constexpr double kDivergenceGrowth = 1e12;
  for (int sweep = 1; sweep <= options.max_sweeps; ++sweep) {
    Y = K + split.W_tilde();
    split.stein(Y);
    split.second_term(Y, K_next);
    // Y solves Y - (1-p) T Y T^T = K + W~, so its generalized residual is K - K_next.
    const double norm = Y.norm();
    const double residual = (K_next - K).norm() / norm;
    K.swap(K_next);
    result.summary.iterations = sweep;
    if (!std::isfinite(norm) || !std::isfinite(residual)) {
      result.summary.termination = Termination::kNumericalFailure;
      result.summary.message = "non-finite iterate";
      return result;
    }
    if (norm > kDivergenceGrowth * initial_norm) {
      result.summary.termination = Termination::kDiverged;
      result.summary.message = "the splitting iteration diverges: rho(T_p) >= 1, no steady state";
      return result;
    }
    if (residual <= options.tolerance) {
      result.summary.termination = Termination::kConverged;
      result.P = split.to_original_basis(Y);
      return result;
    }
  }
  result.summary.termination = Termination::kMaxIterations;
  result.summary.message = "sweep budget exhausted (rho of the split operator close to 1?)";
  return result;
}

/// Restarted GMRES, right-preconditioned by the Stein solve (see the header).
GeneralizedSolution solve_krylov(const BernoulliOperator& op, const Matrix& W,
                                 const GeneralizedOptions& options) {
  GeneralizedSolution result;
  SchurSplitting split(op, W);
  if (!split.solvable()) return singular_splitting();
  const int n = op.n();
  // GMRES runs on svec(V) (length n(n+1)/2): the right-hand side and the operator are
  // symmetric, so the Krylov space is, and half-length vectors halve the Gram-Schmidt
  // cost; the svec norm is the Frobenius norm, so the stopping test is unchanged.
  const Eigen::Index N = svec_size(n);
  const int m = options.krylov_restart;
  Matrix Y(n, n), K(n, n), Vmat(n, n);
  // A(V) = V - p A~ S(V) A~^T, on svec vectors.
  auto apply = [&](const double* v, double* out) {
    unpack_lower(v, Y);
    split.stein(Y);
    split.second_term(Y, K);
    pack_lower(K, out);
    Eigen::Map<Vector>(out, N) = Eigen::Map<const Vector>(v, N) - Eigen::Map<const Vector>(out, N);
  };

  Vector b(N);
  pack_lower(split.W_tilde(), b.data());
  // x0 = 0: the first Krylov vector is W~ itself, and no operator application is spent
  // on an initial residual. The answer's scale: P >= S(W) in the PSD order, so
  // ||S(W)||_F bounds ||P||_F below and makes the stopping test conservative; S(W) is
  // a by-product of the first application.
  Vector x = Vector::Zero(N);
  Matrix basis(N, m + 1);
  Matrix H = Matrix::Zero(m + 1, m);
  Vector g(m + 1), cs(m), sn(m), w(N), h(m + 1), h2(m + 1), r(N);
  double scale = -1;
  int total = 0;
  bool converged = false;
  double residual_norm = 0;
  for (int cycle = 0; !converged && total < options.max_krylov_iterations; ++cycle) {
    if (cycle == 0) {
      r = b;
    } else {  // restart (or refinement): the true residual
      apply(x.data(), w.data());
      r = b - w;
    }
    const double beta = r.norm();
    residual_norm = beta;
    if (!std::isfinite(beta)) break;
    if (beta == 0.0 || (scale > 0 && beta <= options.tolerance * scale)) {
      converged = true;
      break;
    }
    basis.col(0) = r / beta;
    g.setZero();
    g(0) = beta;
    H.setZero();
    int j = 0;
    bool cycle_converged = false;
    for (; j < m && total < options.max_krylov_iterations; ++j) {
      apply(basis.col(j).data(), w.data());
      if (scale < 0) scale = std::max(beta * Y.norm(), std::numeric_limits<double>::min());
      ++total;
      // Classical Gram-Schmidt, twice (CGS2): as accurate as modified GS, but two GEMVs.
      auto V = basis.leftCols(j + 1);
      h.head(j + 1).noalias() = V.transpose() * w;
      w.noalias() -= V * h.head(j + 1);
      h2.head(j + 1).noalias() = V.transpose() * w;
      w.noalias() -= V * h2.head(j + 1);
      h.head(j + 1) += h2.head(j + 1);
      const double h_next = w.norm();
      H.col(j).head(j + 1) = h.head(j + 1);
      H(j + 1, j) = h_next;
      for (int i = 0; i < j; ++i) {  // previous Givens rotations
        const double t = cs(i) * H(i, j) + sn(i) * H(i + 1, j);
        H(i + 1, j) = -sn(i) * H(i, j) + cs(i) * H(i + 1, j);
        H(i, j) = t;
      }
      const double denom = std::hypot(H(j, j), H(j + 1, j));
      cs(j) = H(j, j) / denom;
      sn(j) = H(j + 1, j) / denom;
      H(j, j) = denom;
      H(j + 1, j) = 0;
      g(j + 1) = -sn(j) * g(j);
      g(j) = cs(j) * g(j);
      residual_norm = std::abs(g(j + 1));
      const bool breakdown = h_next <= std::numeric_limits<double>::epsilon() * beta;
      if (!breakdown) basis.col(j + 1) = w / h_next;
      if (residual_norm <= options.tolerance * scale || breakdown) {
        cycle_converged = true;
        ++j;
        break;
      }
    }
    // x += V y with H(0:j, 0:j) y = g(0:j).
    const Vector y = H.topLeftCorner(j, j).triangularView<Eigen::Upper>().solve(g.head(j));
    x.noalias() += basis.leftCols(j) * y;
    // GMRES's recurrence tracks the true residual to round-off; the caller recomputes
    // it in the original basis and reports it.
    converged = cycle_converged;
  }
  result.summary.iterations = total;
  if (!converged) {
    result.summary.termination = std::isfinite(residual_norm) ? Termination::kMaxIterations
                                                               : Termination::kNumericalFailure;
    result.summary.message = "GMRES did not reach the tolerance";
    return result;
  }
  unpack_lower(x.data(), Vmat);
  split.stein(Vmat);
  result.P = split.to_original_basis(Vmat);
  result.summary.termination = Termination::kConverged;
  return result;
}

}  // namespace

std::string_view to_string(GeneralizedMethod method) {
  switch (method) {
    case GeneralizedMethod::kAuto: return "auto";
    case GeneralizedMethod::kKronecker: return "kronecker";
    case GeneralizedMethod::kSplitting: return "splitting";
    case GeneralizedMethod::kKrylov: return "krylov";
  }
  return "unknown";
}

GeneralizedMethod generalized_method_from_string(std::string_view name, const std::string& field) {
  for (GeneralizedMethod m : {GeneralizedMethod::kAuto, GeneralizedMethod::kKronecker,
                              GeneralizedMethod::kSplitting, GeneralizedMethod::kKrylov})
    if (name == to_string(m)) return m;
  throw InputError(field, "unknown method '" + std::string(name) +
                              "' (allowed: auto, kronecker, splitting, krylov)");
}

void GeneralizedOptions::validate() const {
  auto fail = [](const char* field, const char* rule) {
    throw std::invalid_argument(std::string("GeneralizedOptions::") + field + ": " + rule);
  };
  if (!(tolerance > 0) || !std::isfinite(tolerance)) fail("tolerance", "must be positive");
  if (max_sweeps < 1) fail("max_sweeps", "must be >= 1");
  if (krylov_restart < 1) fail("krylov_restart", "must be >= 1");
  if (max_krylov_iterations < 1) fail("max_krylov_iterations", "must be >= 1");
  if (auto_kronecker_max_n < 0) fail("auto_kronecker_max_n", "must be >= 0");
}

double generalized_residual(const BernoulliOperator& op, const Matrix& P, const Matrix& W) {
  const double scale = P.norm();
  if (P.rows() != P.cols() || !(P.array() == P.transpose().array()).all()) {
    const double r = (P - op.apply(P) - W).norm();
    return scale > 0 ? r / scale : r;
  }
  // Exactly symmetric P (every solver's output): T_p(P) is symmetric, so only the lower
  // triangles of its two congruences are computed; W enters in full.
  const int n = static_cast<int>(P.rows());
  Matrix half(n, n), congruences(n, n);
  half.noalias() = op.A() * P;
  congruences.triangularView<Eigen::Lower>() = op.p() * half * op.A().transpose();
  half.noalias() = op.closed_loop() * P;
  congruences.triangularView<Eigen::Lower>() += (1.0 - op.p()) * half * op.closed_loop().transpose();
  mirror_lower(congruences);
  const double r = (P - congruences - W).norm();
  return scale > 0 ? r / scale : r;
}

namespace {

/// A relative residual above this is not reported as converged: a backward-stable dense
/// solve lands near 1e-14, GMRES and the splitting stop at options.tolerance (1e-14).
constexpr double kAcceptableResidual = 1e-8;

/// Symmetrizes a converged P, computes its residual, and rejects non-finite or non-PSD
/// answers (P emptied).
void finish_solution(const BernoulliOperator& op, const Matrix& W, GeneralizedSolution& result) {
  if (result.summary.converged()) {
    result.P = symmetrize(result.P);
    if (!result.P.allFinite()) {
      result.summary.termination = Termination::kNumericalFailure;
      result.summary.message = "non-finite solution";
      result.P.resize(0, 0);
    } else {
      result.summary.relative_residual = generalized_residual(op, result.P, W);
      if (!is_positive_semidefinite(result.P)) {
        result.summary.termination = Termination::kNoSolution;
        result.summary.message = "the solution is not PSD: rho(T_p) >= 1, no steady state";
        result.P.resize(0, 0);
      }
    }
  } else {
    result.P.resize(0, 0);
  }
}

}  // namespace

GeneralizedSolution solve_generalized_lyapunov(const BernoulliOperator& op, const Matrix& W,
                                               const GeneralizedOptions& options) {
  options.validate();
  const int n = op.n();
  if (W.rows() != n || W.cols() != n)
    throw std::invalid_argument("solve_generalized_lyapunov: W must be n x n");
  if (!all_finite(W) || !is_positive_semidefinite(W))
    throw std::invalid_argument("solve_generalized_lyapunov: W must be symmetric PSD");

  const auto start = Clock::now();
  GeneralizedMethod method = options.method;
  if (method == GeneralizedMethod::kAuto)
    method = n <= options.auto_kronecker_max_n ? GeneralizedMethod::kKronecker
                                               : GeneralizedMethod::kKrylov;
  GeneralizedSolution result;
  switch (method) {
    case GeneralizedMethod::kKronecker: result = solve_kronecker(op, W); break;
    case GeneralizedMethod::kSplitting: result = solve_splitting(op, W, options); break;
    case GeneralizedMethod::kKrylov:
    case GeneralizedMethod::kAuto: result = solve_krylov(op, W, options); break;
  }
  if (options.method == GeneralizedMethod::kAuto && method == GeneralizedMethod::kKrylov &&
      result.summary.termination == Termination::kMaxIterations) {
    method = GeneralizedMethod::kSplitting;  // GMRES stalled: the splitting is monotone
    const int krylov_iterations = result.summary.iterations;
    result = solve_splitting(op, W, options);
    result.summary.message += (result.summary.message.empty() ? "" : "; ") +
                              std::string("GMRES stalled after ") +
                              std::to_string(krylov_iterations) + " iterations, fell back";
  }
  result.summary.method_requested = std::string(to_string(options.method));
  result.summary.method_used = std::string(to_string(method));
  finish_solution(op, W, result);

  // A nearly singular I - T_p: the dense solve may fail or leave a poor residual, and
  // GMRES may stall. With auto, try the other paths (the Stein-preconditioned Krylov
  // solve and the monotone splitting) and keep the smallest residual. If none reaches the
  // tolerance bar, the best estimate is returned as kMaxIterations with its residual and
  // a condition warning: a status, never a silent answer.
  const auto poor = [&](const GeneralizedSolution& r) {
    return !r.summary.converged() || !(r.summary.relative_residual <= kAcceptableResidual);
  };
  if (options.method == GeneralizedMethod::kAuto && poor(result) &&
      result.summary.termination != Termination::kDiverged) {
    GeneralizedSolution best = result;
    for (const GeneralizedMethod other : {GeneralizedMethod::kKrylov, GeneralizedMethod::kSplitting,
                                          GeneralizedMethod::kKronecker}) {
      if (other == method || (other == GeneralizedMethod::kKronecker && n > 40)) continue;
      GeneralizedSolution candidate = other == GeneralizedMethod::kKronecker ? solve_kronecker(op, W)
                                      : other == GeneralizedMethod::kKrylov  ? solve_krylov(op, W, options)
                                                                             : solve_splitting(op, W, options);
      candidate.summary.method_requested = result.summary.method_requested;
      candidate.summary.method_used = std::string(to_string(other));
      finish_solution(op, W, candidate);
      const bool better = candidate.P.size() > 0 &&
                          (best.P.size() == 0 || candidate.summary.relative_residual < best.summary.relative_residual);
      if (better) best = std::move(candidate);
      if (!poor(best)) break;
    }
    result = std::move(best);
  }
  if (poor(result) && result.P.size() > 0) {
    char buffer[200];
    std::snprintf(buffer, sizeof buffer,
                  "ill-conditioned: relative residual %.3g is above %.0e; the best estimate is returned", 
                  result.summary.relative_residual, kAcceptableResidual);
    result.summary.termination = Termination::kMaxIterations;
    result.summary.message = buffer + (result.summary.message.empty() ? std::string() : "; " + result.summary.message);
  }
  result.summary.seconds = seconds_since(start);
  return result;
}

}  // namespace covop::lyapunov
