#pragma once
// Discrete algebraic Riccati equation and discrete LQR, python-control's names and the
// paper's sign convention u = -L x:
//     S = A^T S A - A^T S B (R + B^T S B)^{-1} B^T S A + Q,
//     L = (R + B^T S B)^{-1} B^T S A,
// minimising sum_k x_k^T Q x_k + u_k^T R u_k. A unique stabilizing solution S >= 0
// exists iff (A, B) is stabilizable, (Q, A) is detectable (Q = C^T C), R > 0; then
// A - B L is Schur.
// Method: structure-preserving doubling (SDA; Chu, Fan, Lin & Wang, Int. J. Control 77,
// 2004; convergence: Lin & Xu, SIAM J. Matrix Anal. Appl. 28, 2006) with
// quadratic convergence, followed by Newton (Hewer 1971) refinement, whose Stein solves
// use lyapunov::solve_stein: one step, and up to 3 more while the relative residual is
// above 1e3 eps and falling (an ill-conditioned R, e.g. condition 1e13, leaves the
// doubling near 1e-9; Newton uses R itself, not R^{-1}). An iterate is kept only if it
// lowers the residual.
// Every input check is relative to the data's own scale (core/linalg.hpp): scaling Q
// and R by one c > 0 gives c S and the same L, so Q = 1e-12 I with R = 1e-12 is solved
// exactly as Q = I with R = 1 is.
#include <complex>
#include <optional>
#include <string>
#include <vector>

#include "covop/core/summary.hpp"
#include "covop/core/types.hpp"

namespace covop::design {

struct DareOptions {
  int max_doublings = 100;
  /// Stop when ||H_{k+1} - H_k||_F <= tolerance * ||H_{k+1}||_F. 1e2 eps: doubling
  /// converges quadratically, so the last step lands at round-off level.
  double tolerance = 1e2 * 2.220446049250313e-16;
  bool newton_refinement = true;
  void validate() const;  ///< throws std::invalid_argument naming the field
};

struct DareResult {
  Matrix S;  ///< stabilizing solution, symmetric PSD
  Matrix L;  ///< (R + B^T S B)^{-1} B^T S A
  std::vector<std::complex<double>> closed_loop_eigenvalues;  ///< of A - B L
  /// relative_residual = ||S - (A^T S A - A^T S B (R+B^T S B)^{-1} B^T S A + Q)||_F / ||S||_F;
  /// iterations = doublings + Newton steps tried (1 to 4 with newton_refinement).
  Summary summary;
};

/// Validates shapes and finiteness (std::invalid_argument, "dare: ..." messages);
/// R must be symmetric PD, Q symmetric PSD, (A, B) stabilizable, (Q, A) detectable,
/// otherwise std::invalid_argument explains which. Non-convergence is a status.
DareResult dare(const Matrix& A, const Matrix& B, const Matrix& Q, const Matrix& R,
                const DareOptions& options = {});

/// Same as dare(); the name control engineers know.
inline DareResult dlqr(const Matrix& A, const Matrix& B, const Matrix& Q, const Matrix& R,
                       const DareOptions& options = {}) {
  return dare(A, B, Q, R, options);
}

namespace internal {

/// For error messages only, after is_stabilizable(A, B) returned false: the eigenvalue
/// of A with |lambda| >= 1 whose PBH matrix [A - lambda I, B] is closest to rank
/// deficient (smallest singular value); nullopt when A has no such eigenvalue.
/// Detectability of (C, A) is the same test on (A^T, C^T).
std::optional<std::complex<double>> least_controllable_unstable_mode(const Matrix& A,
                                                                     const Matrix& B);

/// "2" or "0.5 + 1.2i", six significant digits.
std::string format_eigenvalue(std::complex<double> lambda);

}  // namespace internal

}  // namespace covop::design
