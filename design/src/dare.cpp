#include "covop/design/dare.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>
#include <string>

#include "covop/core/option_error.hpp"
#include "covop/core/linalg.hpp"
#include "covop/lyapunov/stein.hpp"

#include "covop/design/tolerances.hpp"
#include "design_internal.hpp"

namespace covop::design {
namespace {

using internal::shape;

using internal::format_short;

[[noreturn]] void fail(const std::string& rule) { throw std::invalid_argument("dare: " + rule); }

void check_inputs(const Matrix& A, const Matrix& B, const Matrix& Q, const Matrix& R) {
  if (A.rows() == 0 || A.rows() != A.cols())
    fail("A must be square and non-empty, got " + shape(A));
  const Eigen::Index n = A.rows();
  if (B.rows() != n || B.cols() == 0)
    fail("B must be " + std::to_string(n) + " x m with m >= 1, got " + shape(B));
  const Eigen::Index m = B.cols();
  if (Q.rows() != n || Q.cols() != n)
    fail("Q must be " + std::to_string(n) + " x " + std::to_string(n) + ", got " + shape(Q));
  if (R.rows() != m || R.cols() != m)
    fail("R must be " + std::to_string(m) + " x " + std::to_string(m) + ", got " + shape(R));
  const std::pair<const char*, const Matrix*> named[] = {
      {"A", &A}, {"B", &B}, {"Q", &Q}, {"R", &R}};
  for (const auto& [name, M] : named) {
    if (!all_finite(*M)) fail(std::string(name) + " must be finite (it has NaN or Inf entries)");
  }
  if (!is_positive_definite(R)) {
    fail("R must be symmetric positive definite (" +
         (is_symmetric(R) ? "smallest eigenvalue " + format_short(min_symmetric_eigenvalue(R))
                          : std::string("it is not symmetric")) +
         ")");
  }
  if (!is_positive_semidefinite(Q)) {
    fail("Q must be symmetric positive semidefinite (" +
         (is_symmetric(Q) ? "smallest eigenvalue " + format_short(min_symmetric_eigenvalue(Q))
                          : std::string("it is not symmetric")) +
         ")");
  }
  if (!is_stabilizable(A, B)) {
    const auto mode = internal::least_controllable_unstable_mode(A, B);
    fail("(A, B) must be stabilizable: " +
         (mode ? "mode lambda = " + internal::format_eigenvalue(*mode) + " is uncontrollable"
               : std::string("a mode with |lambda| >= 1 is uncontrollable")));
  }
  // Detectability of (Q^{1/2}, A) equals that of (Q, A): both have the null space of Q.
  if (!is_detectable(Q, A)) {
    const auto mode = internal::least_controllable_unstable_mode(A.transpose(), Q);
    fail("(Q, A) must be detectable: " +
         (mode ? "mode lambda = " + internal::format_eigenvalue(*mode) + " is unobservable"
               : std::string("a mode with |lambda| >= 1 is unobservable")) +
         " through Q");
  }
}

/// L = (R + B^T S B)^{-1} B^T S A by a Cholesky solve; empty when R + B^T S B is not
/// numerically PD (only possible for a non-finite or badly indefinite S).
Matrix optimal_gain(const Matrix& A, const Matrix& B, const Matrix& R, const Matrix& S) {
  const Matrix BtS = B.transpose() * S;
  const Eigen::LLT<Matrix> llt(symmetrize(R + BtS * B));
  if (llt.info() != Eigen::Success) return {};
  return llt.solve(BtS * A);
}

/// ||S - (A^T S A - A^T S B L + Q)||_F / ||S||_F with L the optimal gain of S (the
/// header's residual: A^T S B (R + B^T S B)^{-1} B^T S A = A^T S B L). When S = 0
/// (Q = 0, A Schur) the absolute residual is returned.
double relative_residual(const Matrix& A, const Matrix& B, const Matrix& Q, const Matrix& S,
                         const Matrix& L) {
  const Matrix AtS = A.transpose() * S;
  const double residual = (S - (AtS * A - (AtS * B) * L + Q)).norm();
  const double scale = S.norm();
  return scale > 0 ? residual / scale : residual;
}

struct DoublingOutcome {
  Matrix S;
  int doublings = 0;
  Termination termination = Termination::kNotRun;
  std::string message;
};

/// Structure-preserving doubling (Chu, Fan & Lin 2005, Alg. 2.1): with A_0 = A,
/// G_0 = B R^{-1} B^T, H_0 = Q and W_k = I + G_k H_k,
///   A_{k+1} = A_k W_k^{-1} A_k,
///   G_{k+1} = G_k + A_k W_k^{-1} G_k A_k^T,
///   H_{k+1} = H_k + A_k^T H_k W_k^{-1} A_k,
/// H_k -> S quadratically (H_k is the 2^k-step Riccati iterate from S_0 = Q). G_k and
/// H_k stay PSD, so G_k H_k has non-negative eigenvalues and W_k is never singular.
DoublingOutcome structure_preserving_doubling(const Matrix& A, const Matrix& B, const Matrix& Q,
                                              const Matrix& R, const DareOptions& options) {
  const Eigen::Index n = A.rows();
  DoublingOutcome out;
  Matrix Ak = A;
  Matrix Gk = symmetrize(B * Eigen::LLT<Matrix>(R).solve(B.transpose()));
  Matrix Hk = Q;
  Matrix rhs(n, 2 * n);
  for (int k = 0; k < options.max_doublings; ++k) {
    const Eigen::PartialPivLU<Matrix> lu(Matrix::Identity(n, n) + Gk * Hk);
    rhs << Ak, Gk;
    const Matrix solved = lu.solve(rhs);  // [W^{-1} A_k, W^{-1} G_k]
    const auto WinvA = solved.leftCols(n);
    const auto WinvG = solved.rightCols(n);
    Matrix Hnext = symmetrize(Hk + Ak.transpose() * (Hk * WinvA));
    Gk = symmetrize(Gk + Ak * WinvG * Ak.transpose());
    Ak = Ak * WinvA;
    out.doublings = k + 1;
    if (!all_finite(Hnext) || !all_finite(Gk) || !all_finite(Ak)) {
      out.S = std::move(Hk);
      out.termination = Termination::kNumericalFailure;
      out.message = "doubling produced non-finite values at step " + std::to_string(k + 1);
      return out;
    }
    // Also true when H is exactly constant, including H = 0 (Q = 0, A Schur).
    const bool converged = (Hnext - Hk).norm() <= options.tolerance * Hnext.norm();
    Hk = std::move(Hnext);
    if (converged) {
      out.S = std::move(Hk);
      out.termination = Termination::kConverged;
      return out;
    }
  }
  out.S = std::move(Hk);
  out.termination = Termination::kMaxIterations;
  out.message = "doubling did not reach the tolerance " + format_short(options.tolerance) +
                " within max_doublings = " + std::to_string(options.max_doublings);
  return out;
}

using internal::kNewtonTarget;
/// At most this many Newton steps after the first (quadratic convergence: from a 1e-9
/// residual, one or two reach round-off).
constexpr int kExtraNewtonSteps = 3;

/// One Newton step (Hewer 1971): with L the gain of S and F = A - B L, the next iterate
/// solves the closed-loop Stein equation S' = F^T S' F + Q + L^T R L. It is the exact
/// cost of the gain L, so it removes the doubling's accumulated round-off. Empty when
/// the Stein equation has no unique solution.
Matrix newton_step(const Matrix& A, const Matrix& B, const Matrix& Q, const Matrix& R,
                   const Matrix& L) {
  const Matrix closed_loop = A - B * L;
  const Matrix cost = symmetrize(Q + L.transpose() * R * L);
  lyapunov::SteinSolution solution = lyapunov::solve_stein(closed_loop.transpose(), cost);
  // An inaccurate Stein solve is still a candidate: the caller keeps it only if it lowers
  // the DARE residual, which it measures itself.
  const bool usable = solution.summary.converged() ||
                      solution.summary.termination == Termination::kInaccurate;
  if (!usable || !all_finite(solution.X)) return {};
  return symmetrize(solution.X);
}

}  // namespace

void DareOptions::validate() const {
  if (max_doublings < 1) throw option_error("DareOptions.max_doublings", "must be >= 1", max_doublings);
  if (!(tolerance > 0) || !std::isfinite(tolerance))
    throw option_error("DareOptions.tolerance", "must be positive and finite", tolerance);
}

DareResult dare(const Matrix& A, const Matrix& B, const Matrix& Q, const Matrix& R,
                const DareOptions& options) {
  options.validate();
  check_inputs(A, B, Q, R);
  const auto start = std::chrono::steady_clock::now();

  DareResult result;
  Summary& summary = result.summary;
  summary.method_requested = options.newton_refinement ? "sda+newton" : "sda";
  summary.method_used = "sda";

  DoublingOutcome doubling = structure_preserving_doubling(A, B, Q, R, options);
  summary.iterations = doubling.doublings;
  summary.termination = doubling.termination;
  summary.message = std::move(doubling.message);
  result.S = std::move(doubling.S);
  result.L = optimal_gain(A, B, R, result.S);
  if (result.L.size() == 0 && summary.termination == Termination::kConverged) {
    summary.termination = Termination::kNumericalFailure;
    summary.message = "R + B^T S B is not positive definite at the doubling's solution";
  }

  if (summary.converged()) {
    summary.relative_residual = relative_residual(A, B, Q, result.S, result.L);
    if (options.newton_refinement) {
      // One Newton step, then up to kExtraNewtonSteps more while the residual is above
      // kNewtonTarget and still falling. The extra steps matter where B R^{-1} B^T is
      // ill-conditioned: for R = [[1, 1], [1, 1 + 2^-42]] (condition 1.8e13) the first step
      // from the doubling's answer leaves 1.5e-9, the second 8e-16 (Newton uses R itself,
      // not its inverse, and converges quadratically).
      bool kept = false;
      for (int step = 0; step <= kExtraNewtonSteps; ++step) {
        if (step > 0 && !(summary.relative_residual > kNewtonTarget)) break;
        ++summary.iterations;
        Matrix refined = newton_step(A, B, Q, R, result.L);
        Matrix refined_gain = refined.size() > 0 ? optimal_gain(A, B, R, refined) : Matrix();
        // Keep a Newton iterate only where it helps: at round-off level it may not.
        if (refined_gain.size() == 0) break;
        const double refined_residual = relative_residual(A, B, Q, refined, refined_gain);
        if (!(refined_residual < summary.relative_residual)) break;
        result.S = std::move(refined);
        result.L = std::move(refined_gain);
        summary.relative_residual = refined_residual;
        kept = true;
      }
      if (kept) {
        summary.method_used = "sda+newton";
      } else {
        summary.message = "Newton step not kept: it did not lower the residual";
      }
    }
  } else if (result.L.size() > 0) {
    summary.relative_residual = relative_residual(A, B, Q, result.S, result.L);
  }

  if (result.L.size() > 0) {
    result.closed_loop_eigenvalues = eigenvalues(A - B * result.L);
    double radius = 0;
    for (const auto& lambda : result.closed_loop_eigenvalues)
      radius = std::max(radius, std::abs(lambda));
    if (summary.converged() && !(radius < 1)) {
      summary.termination = Termination::kNumericalFailure;
      summary.message =
          "the solution is not stabilizing: spectral radius of A - B L is " + format_short(radius);
    }
  }
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

namespace internal {

std::optional<std::complex<double>> least_controllable_unstable_mode(const Matrix& A,
                                                                     const Matrix& B) {
  // The eigenvalues and the unit-scale B that is_stabilizable checks, so that the mode
  // named is one that test found wanting (B's scale would otherwise tilt the choice).
  const Eigen::Index n = A.rows();
  const Matrix unit_B = covop::internal::normalized_input(B);
  std::optional<std::complex<double>> worst;
  double worst_singular_value = std::numeric_limits<double>::infinity();
  ComplexMatrix pbh(n, n + B.cols());
  for (const auto& lambda : eigenvalues(A)) {
    if (std::abs(lambda) < 1 - covop::internal::kMarginalMargin) continue;
    pbh.leftCols(n) = A.cast<std::complex<double>>() - lambda * ComplexMatrix::Identity(n, n);
    pbh.rightCols(B.cols()) = unit_B.cast<std::complex<double>>();
    const double smallest = Eigen::BDCSVD<ComplexMatrix>(pbh).singularValues()(n - 1);
    if (smallest < worst_singular_value) {
      worst_singular_value = smallest;
      worst = lambda;
    }
  }
  return worst;
}

std::string format_eigenvalue(std::complex<double> lambda) {
  if (lambda.imag() == 0) return format_short(lambda.real());
  return format_short(lambda.real()) + (lambda.imag() < 0 ? " - " : " + ") +
         format_short(std::abs(lambda.imag())) + "i";
}

}  // namespace internal

}  // namespace covop::design
