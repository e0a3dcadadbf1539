// Solvers for P = p A P A^T + (1 - p) G P G^T + W (see generalized.hpp).
#include "covop/lyapunov/generalized.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>
#include <optional>
#include <stdexcept>
#include <utility>
#include <vector>

#include "covop/core/errors.hpp"
#include "covop/core/option_error.hpp"
#include "covop/core/linalg.hpp"
#include "covop/lyapunov/stability.hpp"
#include "covop/lyapunov/stein.hpp"
#include "covop/lyapunov/tolerances.hpp"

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
/// (the preconditioner of GMRES) has no unique solution, so this method cannot run; the
/// generalized equation itself may still be uniquely solvable (auto tries the dense one).
GeneralizedSolution singular_splitting() {
  GeneralizedSolution result;
  result.summary.termination = Termination::kNumericalFailure;
  result.summary.message =
      "(1-p) lambda_i(G) lambda_j(G) = 1: the splitting's Stein equation is singular, so this "
      "method cannot be used";
  return result;
}

std::string format(const char* pattern, double a, double b = 0, double c = 0) {
  char buffer[400];
  std::snprintf(buffer, sizeof buffer, pattern, a, b, c);
  return buffer;
}

/// A solve with what auto needs to judge it beyond its Summary.
struct Attempt {
  GeneralizedSolution solution;
  GeneralizedMethod method = GeneralizedMethod::kAuto;
  double rcond = -1;              ///< dense LU's reciprocal condition estimate; -1: not dense
  double backward_error = -1;     ///< normwise, see finish_attempt(); -1: not computed
  double componentwise = -1;      ///< componentwise backward error; -1: not computed
  bool unstable_established = false;  ///< rho(T_p) >= 1 was established (no retry helps)
};

// Below kDenseReliableRcond (tolerances.hpp) auto prefers the Schur-based solvers, which
// work with G's triangular form instead of I - T_p.
using internal::kDenseReliableRcond;

/// The paper's n(n+1)/2 system (I - M) svec(P) = svec(W) by LU with full pivoting,
/// polished by iterative refinement (residuals in the svec form). A zero pivot is not
/// taken as proof that 1 is an eigenvalue of T_p: entries spanning many orders of
/// magnitude (G = [[0.9, 1e4], [0, 0.9]]) make I - T_p ill-conditioned while
/// rho(T_p) = 0.81. Singularity is decided from rho(T_p) (stability.hpp) instead; an
/// ill-conditioned system is reported with its reciprocal condition estimate.
Attempt solve_kronecker(const BernoulliOperator& op, const Matrix& W) {
  Attempt attempt;
  attempt.method = GeneralizedMethod::kKronecker;
  GeneralizedSolution& result = attempt.solution;
  const int n = op.n();
  const Matrix M = op.to_dense_svec();
  const Matrix system = Matrix::Identity(M.rows(), M.cols()) - M;
  Eigen::FullPivLU<Matrix> lu(system);
  lu.setThreshold(0.0);  // only an exactly zero pivot stops the solve; accuracy is checked below
  result.summary.iterations = 1;
  attempt.rcond = lu.isInvertible() ? lu.rcond() : 0.0;
  if (!lu.isInvertible()) {
    const SpectralRadius rho = spectral_radius(op);
    if (rho.summary.converged() && rho.value >= 1.0) {
      result.summary.termination = Termination::kNoSolution;
      result.summary.message =
          format("rho(T_p) = %.6g >= 1: I - T_p is singular or T_p unstable, no steady state", rho.value);
      attempt.unstable_established = true;
    } else {
      result.summary.termination = Termination::kNumericalFailure;
      result.summary.message =
          rho.summary.converged()
              ? format("the dense n(n+1)/2 system has a zero pivot, yet rho(T_p) = %.6g < 1: "
                       "I - T_p is ill-conditioned, not singular",
                       rho.value)
              : std::string("the dense n(n+1)/2 system has a zero pivot (and rho(T_p) was not computed)");
    }
    return attempt;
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
  if (attempt.rcond < kDenseReliableRcond) {
    result.summary.message = format(
        "ill-conditioned: the dense n(n+1)/2 system I - T_p has reciprocal condition estimate %.2e "
        "(solved with iterative refinement; its forward error may reach eps / rcond)",
        attempt.rcond);
  }
  return attempt;
}

using internal::kFloorAcceptance;
/// Sweeps without a new smallest residual after which the splitting counts as stalled.
constexpr int kStallSweeps = 20;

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
  double best = std::numeric_limits<double>::infinity();
  int since_best = 0;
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
    // A linearly converging residual keeps setting new minima; one that has not for
    // kStallSweeps sweeps, below kFloorAcceptance, sits at its round-off floor.
    if (residual < best) {
      best = residual;
      since_best = 0;
    } else if (++since_best >= kStallSweeps && best <= kFloorAcceptance) {
      result.summary.termination = Termination::kConverged;
      result.summary.message = format("the splitting's residual stalled at %.2e (its round-off floor)", best);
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
  // GMRES's recurrence tracks the true residual only as well as the operator is applied;
  // far from normal G (G = [[0.9, 1e4], [0, 0.9]], p = 0.3: S(V) ~ 1e10 V, and
  // p A~ S(V) A~^T is formed from products 1e8 times larger) the two part completely
  // (recurrence 6e-25, true residual 1.36 of 1.41). So a cycle's claim of convergence is
  // verified by the true residual at the next restart and refined by further cycles while
  // that keeps halving (at most kRefinementCycles). A residual that stops falling within
  // kFloorAcceptance of the scale is at its round-off floor and goes to the caller, which
  // judges the answer's backward error; one that stops above it is a failure.
  constexpr int kRefinementCycles = 3;
  bool claimed = false;
  bool disagreement = false;
  int refinement_cycles = 0;
  double cycle_start_residual = std::numeric_limits<double>::infinity();
  // apply() leaves S(V) in Y; after a restart's true residual, Y = S(x) is the answer
  // itself, so the verification costs one second term, not one more Stein solve.
  bool y_is_answer = false;
  for (int cycle = 0; !converged && total < options.max_krylov_iterations; ++cycle) {
    if (cycle == 0) {
      r = b;
    } else {  // restart (or refinement): the true residual
      apply(x.data(), w.data());
      r = b - w;
      y_is_answer = true;
    }
    const double beta = r.norm();
    residual_norm = beta;
    if (!std::isfinite(beta)) break;
    if (beta == 0.0 || (scale > 0 && beta <= options.tolerance * scale)) {
      converged = true;
      break;
    }
    if (claimed) {
      if (!(beta < 0.5 * cycle_start_residual) || refinement_cycles >= kRefinementCycles) {
        converged = beta <= kFloorAcceptance * scale;
        disagreement = !converged;
        break;
      }
      ++refinement_cycles;
    }
    cycle_start_residual = beta;
    y_is_answer = false;  // the cycle below moves x and overwrites Y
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
    if (cycle_converged) claimed = true;
  }
  result.summary.iterations = total;
  // Out of iterations while refining a claimed answer: it is still an answer to judge.
  if (!converged && !disagreement && claimed && std::isfinite(residual_norm) &&
      residual_norm <= kFloorAcceptance * scale)
    converged = true;
  if (!converged) {
    if (disagreement) {
      result.summary.termination = Termination::kNumericalFailure;
      result.summary.message = format(
          "GMRES's recurrence claimed convergence but the true residual stays at %.2e relative "
          "to the answer's scale: the Stein-preconditioned operator is too ill-conditioned here "
          "(G far from normal)",
          residual_norm / scale);
    } else {
      result.summary.termination = std::isfinite(residual_norm) ? Termination::kMaxIterations
                                                                 : Termination::kNumericalFailure;
      result.summary.message = "GMRES did not reach the tolerance";
    }
    return result;
  }
  if (y_is_answer) {
    result.P = split.to_original_basis(Y);
  } else {
    unpack_lower(x.data(), Vmat);
    split.stein(Vmat);
    result.P = split.to_original_basis(Vmat);
  }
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
  if (!(tolerance > 0) || !std::isfinite(tolerance))
    throw option_error("GeneralizedOptions.tolerance", "must be positive and finite", tolerance);
  if (max_sweeps < 1) throw option_error("GeneralizedOptions.max_sweeps", "must be >= 1", max_sweeps);
  if (krylov_restart < 1) throw option_error("GeneralizedOptions.krylov_restart", "must be >= 1", krylov_restart);
  if (max_krylov_iterations < 1)
    throw option_error("GeneralizedOptions.max_krylov_iterations", "must be >= 1", max_krylov_iterations);
  if (auto_kronecker_max_n < 0)
    throw option_error("GeneralizedOptions.auto_kronecker_max_n", "must be >= 0", auto_kronecker_max_n);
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

/// The componentwise magnitude of the residual's terms,
///   || |P| + p |A| |P| |A|^T + (1-p) |G| |P| |G|^T + |W| ||_F:
/// rounding in forming P - T_p(P) - W is of order n eps times it, so a residual is judged
/// against it (a backward error), not against ||P|| alone. For moderate entries the two
/// differ by a small factor; for G = [[0.5, 1e4], [0, 0.3]] rotated, with P of rank 1,
/// G P G^T = P / 4 is formed from products of size 1e8 ||P|| and no P has a relative
/// residual below ~1e-8.
double residual_magnitude(const BernoulliOperator& op, const Matrix& P, const Matrix& W) {
  const Matrix absP = P.cwiseAbs(), absA = op.A().cwiseAbs(), absG = op.closed_loop().cwiseAbs();
  return (absP + op.p() * absA * absP * absA.transpose() +
          (1.0 - op.p()) * absG * absP * absG.transpose() + W.cwiseAbs())
      .norm();
}

// The backward error ||P - T_p(P) - W||_F / residual_magnitude is judged against it.
using internal::kConvergedBackwardError;

Attempt run_method(GeneralizedMethod method, const BernoulliOperator& op, const Matrix& W,
                   const GeneralizedOptions& options) {
  if (method == GeneralizedMethod::kKronecker) return solve_kronecker(op, W);
  Attempt attempt;
  attempt.method = method;
  attempt.solution = method == GeneralizedMethod::kSplitting ? solve_splitting(op, W, options)
                                                             : solve_krylov(op, W, options);
  attempt.unstable_established = attempt.solution.summary.termination == Termination::kDiverged;
  return attempt;
}

void finish_attempt(const BernoulliOperator& op, const Matrix& W, const GeneralizedOptions& options,
                    Attempt& attempt, bool check_psd);

/// The PSD test of a converged P, allowing P's own error level. With R the residual
/// (exact plus its rounding, bounded by ||R||_F + n eps residual_magnitude) and
/// X = (I - T_p)^{-1}(I): T_p is positive and rho(T_p) < 1, so -||R||_2 X <= P* - P <=
/// ||R||_2 X in the PSD order, and along P's eigenvector v of its smallest eigenvalue
/// lambda_min(P) >= -||R||_2 v^T X v must hold if the exact P* is PSD. X costs one more
/// solve with the same method, spent only when lambda_min(P) < -kPsdTolerance ||P||_2.
/// A P within its level is kept (a rank-deficient steady state, e.g. W = b b^T with
/// (G, b) not controllable); one beyond it is a failed solve, and "rho(T_p) >= 1" is
/// said only where rho(T_p) was computed and is >= 1.
void check_semidefinite(const BernoulliOperator& op, const Matrix& W, const GeneralizedOptions& options,
                        Attempt& attempt) {
  GeneralizedSolution& result = attempt.solution;
  // Eigenvalues only on the common path; the eigenvector only when it is needed.
  if (is_positive_semidefinite(result.P)) return;
  const Eigen::SelfAdjointEigenSolver<Matrix> eig(result.P);
  if (eig.info() != Eigen::Success) {
    result.summary.termination = Termination::kNumericalFailure;
    result.summary.message = "the eigensolve of the computed P failed";
    result.P.resize(0, 0);
    return;
  }
  const double smallest = eig.eigenvalues()(0);

  const int n = op.n();
  const double residual_bound =
      (result.P - op.apply(result.P) - W).norm() +
      n * std::numeric_limits<double>::epsilon() * residual_magnitude(op, result.P, W);
  Attempt unit = run_method(attempt.method, op, Matrix::Identity(n, n), options);
  finish_attempt(op, Matrix::Identity(n, n), options, unit, /*check_psd=*/false);
  std::optional<double> error_level;
  if (unit.solution.P.size() > 0) {
    // X >= I, so v^T X v >= 1 for the unit v: a smaller value means X itself is not
    // accurate enough to bound anything.
    const Vector v = eig.eigenvectors().col(0);
    const double along = v.dot(unit.solution.P * v);
    if (along >= 1.0 - kPsdTolerance * unit.solution.P.norm()) error_level = residual_bound * along;
  }
  if (error_level && smallest >= -*error_level) {
    const std::string note =
        format("P is PSD within its error level: smallest eigenvalue %.2e, error level %.2e "
               "(a singular or nearly singular steady state)",
               smallest, *error_level);
    result.summary.message = result.summary.message.empty() ? note : result.summary.message + "; " + note;
    return;
  }
  const SpectralRadius rho = spectral_radius(op);
  const std::string level = error_level ? format("beyond its error level %.2e", *error_level)
                                        : std::string("(its error level could not be estimated: the "
                                                      "solve for (I - T_p)^{-1}(I) is itself inaccurate)");
  if (rho.summary.converged() && rho.value >= 1.0) {
    result.summary.termination = Termination::kNoSolution;
    result.summary.message = format("rho(T_p) = %.6g >= 1: no PSD steady state (the computed P has "
                                    "smallest eigenvalue %.2e)",
                                    rho.value, smallest);
    attempt.unstable_established = true;
  } else {
    result.summary.termination = Termination::kNumericalFailure;
    result.summary.message =
        format("the computed P is not PSD: smallest eigenvalue %.2e ", smallest) + level +
        (rho.summary.converged()
             ? format(", although rho(T_p) = %.6g < 1 makes the exact steady state PSD", rho.value)
             : std::string());
  }
  result.P.resize(0, 0);
}

/// Symmetrizes a converged P, computes its residual and backward error, and checks it is
/// PSD within its error level (P emptied when not). Unconverged attempts lose P.
void finish_attempt(const BernoulliOperator& op, const Matrix& W, const GeneralizedOptions& options,
                    Attempt& attempt, bool check_psd) {
  GeneralizedSolution& result = attempt.solution;
  if (!result.summary.converged()) {
    result.P.resize(0, 0);
    return;
  }
  result.P = symmetrize(result.P);
  if (!result.P.allFinite()) {
    result.summary.termination = Termination::kNumericalFailure;
    result.summary.message = "non-finite solution";
    result.P.resize(0, 0);
    return;
  }
  const double relative = generalized_residual(op, result.P, W);
  result.summary.relative_residual = relative;
  // The magnitude is >= ||P||_F, so the backward error is <= the relative residual: it
  // is computed only when the relative residual alone does not pass.
  if (relative <= kConvergedBackwardError) {
    attempt.backward_error = relative;
  } else {
    const double magnitude = residual_magnitude(op, result.P, W);
    const double scale = result.P.norm();
    attempt.backward_error = magnitude > 0 ? relative * scale / magnitude : relative;
  }
  if (check_psd) check_semidefinite(op, W, options, attempt);
}

/// max_ij |R_ij| / D_ij over D_ij > 0, R = P - T_p(P) - W and D the entrywise magnitude
/// of residual_magnitude (Oettli-Prager): the rounded exact solution has O(n eps) here,
/// and so does every answer whose small entries are right. A normwise small residual can
/// hide an entry of P that is wrong in its 8th digit when P's entries span orders of
/// magnitude (A = [[0, 1e4], [0, 0]], p = 0.1: P = diag(1e8 + 1, 1), GMRES's P22 =
/// 1 - 9.4e-8 with relative residual 1.4e-15). Entries with D_ij = 0 have R_ij = 0 exactly.
double componentwise_backward_error(const BernoulliOperator& op, const Matrix& P, const Matrix& W) {
  const Matrix absP = P.cwiseAbs(), absA = op.A().cwiseAbs(), absG = op.closed_loop().cwiseAbs();
  const Matrix D = absP + op.p() * absA * absP * absA.transpose() +
                   (1.0 - op.p()) * absG * absP * absG.transpose() + W.cwiseAbs();
  const Matrix R = P - op.apply(P) - W;
  double worst = 0;
  for (Eigen::Index j = 0; j < P.cols(); ++j)
    for (Eigen::Index i = 0; i < P.rows(); ++i)
      if (D(i, j) > 0) worst = std::max(worst, std::abs(R(i, j)) / D(i, j));
  return worst;
}

using internal::kComponentwiseTie;

bool has_answer(const Attempt& a) { return a.solution.summary.converged() && a.solution.P.size() > 0; }
bool accurate(const Attempt& a) { return has_answer(a) && a.backward_error <= kConvergedBackwardError; }
/// Accurate, and not a dense solve whose condition makes its forward error doubtful.
bool reliable(const Attempt& a) {
  return accurate(a) && !(a.method == GeneralizedMethod::kKronecker && a.rcond < kDenseReliableRcond);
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
  const bool automatic = options.method == GeneralizedMethod::kAuto;
  const GeneralizedMethod first_method =
      !automatic ? options.method
                 : (n <= options.auto_kronecker_max_n ? GeneralizedMethod::kKronecker
                                                      : GeneralizedMethod::kKrylov);
  std::vector<Attempt> attempts;
  attempts.push_back(run_method(first_method, op, W, options));
  finish_attempt(op, W, options, attempts.back(), /*check_psd=*/true);

  // auto: when the first answer is missing, inaccurate, or a dense solve of doubtful
  // condition, try the Schur-based solvers (Krylov, then the monotone splitting) and the
  // dense system (up to n = 40); keep the first reliable answer, else the best estimate.
  // No retry where rho(T_p) >= 1 has been established (no steady state exists).
  const Attempt* chosen = nullptr;
  if (automatic && !reliable(attempts.front()) && !attempts.front().unstable_established) {
    // The fallback: every other method (the dense one up to n = 40), stopping early at a
    // reliable answer that is also componentwise accurate.
    const auto judge = [&](Attempt& a) {
      if (accurate(a)) a.componentwise = componentwise_backward_error(op, a.solution.P, W);
    };
    judge(attempts.front());
    for (const GeneralizedMethod other : {GeneralizedMethod::kKrylov, GeneralizedMethod::kSplitting,
                                          GeneralizedMethod::kKronecker}) {
      if (other == first_method || (other == GeneralizedMethod::kKronecker && n > 40)) continue;
      attempts.push_back(run_method(other, op, W, options));
      Attempt& a = attempts.back();
      finish_attempt(op, W, options, a, /*check_psd=*/true);
      judge(a);
      if ((reliable(a) && a.componentwise <= kComponentwiseTie) || a.unstable_established) break;
    }
    // The choice among accurate answers: the smallest componentwise backward error (both
    // below kComponentwiseTie count as equal), then one that is not an ill-conditioned
    // dense solve, then the order tried.
    const auto key = [](const Attempt& a) {
      return std::pair{a.componentwise <= kComponentwiseTie ? 0.0 : a.componentwise, reliable(a) ? 0 : 1};
    };
    for (const auto& a : attempts)
      if (accurate(a) && (!chosen || key(a) < key(*chosen))) chosen = &a;
  } else if (accurate(attempts.front())) {
    chosen = &attempts.front();
  }
  // No accurate answer: an established instability; else the estimate with the smallest
  // backward error; else the first attempt's failure.
  for (const auto& a : attempts)
    if (!chosen && a.unstable_established) chosen = &a;
  if (!chosen) {
    for (const auto& a : attempts)
      if (has_answer(a) && (!chosen || a.backward_error < chosen->backward_error)) chosen = &a;
  }
  if (!chosen) chosen = &attempts.front();

  GeneralizedSolution result = chosen->solution;
  result.summary.method_requested = std::string(to_string(options.method));
  result.summary.method_used = std::string(to_string(chosen->method));
  // Say what auto did when the first method's answer was not kept.
  if (chosen != &attempts.front()) {
    const Attempt& first = attempts.front();
    std::string why = std::string(to_string(first.method)) + " ";
    if (first.method == GeneralizedMethod::kKrylov &&
        first.solution.summary.termination == Termination::kMaxIterations)
      why += "stalled after " + std::to_string(first.solution.summary.iterations) + " iterations";
    else if (!has_answer(first))
      why += "failed (" + first.solution.summary.message + ")";
    else if (first.method == GeneralizedMethod::kKronecker && first.rcond < kDenseReliableRcond)
      why += format("was ill-conditioned (reciprocal condition estimate %.2e)", first.rcond);
    else if (!accurate(first))
      why += format("left backward error %.2e", first.backward_error);
    else
      why += format("left componentwise backward error %.2e", first.componentwise);
    const std::string note = why + "; solved by " + std::string(to_string(chosen->method)) + " instead";
    result.summary.message = result.summary.message.empty() ? note : result.summary.message + "; " + note;
  }
  if (has_answer(*chosen) && !accurate(*chosen)) {
    result.summary.termination = Termination::kInaccurate;
    const std::string note =
        format("relative residual %.3g (backward error %.2e) is above the tolerance %.0e: the best "
               "estimate is returned",
               result.summary.relative_residual, chosen->backward_error, kConvergedBackwardError);
    result.summary.message = result.summary.message.empty() ? note : note + "; " + result.summary.message;
  }
  result.summary.seconds = seconds_since(start);
  return result;
}

}  // namespace covop::lyapunov
