#pragma once
/** \file
 * \brief The discrete algebraic Riccati equation and discrete LQR (dare, dlqr), solved by
 * structure-preserving doubling with Newton refinement.
 *
 * Discrete algebraic Riccati equation and discrete LQR, python-control's names and the
 * paper's sign convention \f$u = -L x\f$:
 * \f[ S = A^{\mathsf T} S A - A^{\mathsf T} S B\, (R + B^{\mathsf T} S B)^{-1} B^{\mathsf T} S A + Q,
 *     \qquad L = (R + B^{\mathsf T} S B)^{-1} B^{\mathsf T} S A, \f]
 * minimising \f$\sum_k x_k^{\mathsf T} Q x_k + u_k^{\mathsf T} R u_k\f$. A unique stabilizing
 * solution \f$S \ge 0\f$ exists iff \f$(A, B)\f$ is stabilizable, \f$(Q, A)\f$ is detectable
 * (\f$Q = C^{\mathsf T} C\f$), \f$R > 0\f$; then \f$A - B L\f$ is Schur.
 *
 * **Method**: structure-preserving doubling (SDA; Chu, Fan, Lin & Wang, Int. J. Control 77,
 * 2004; convergence: Lin & Xu, SIAM J. Matrix Anal. Appl. 28, 2006) with
 * quadratic convergence, followed by Newton (Hewer 1971) refinement, whose Stein solves
 * use lyapunov::solve_stein: one step, and up to 3 more while the relative residual is
 * above \f$10^3 \epsilon\f$ and falling (an ill-conditioned \f$R\f$, e.g. condition
 * \f$10^{13}\f$, leaves the doubling near \f$10^{-9}\f$; Newton uses \f$R\f$ itself, not
 * \f$R^{-1}\f$). An iterate is kept only if it lowers the residual.
 *
 * Every input check is relative to the data's own scale (core/linalg.hpp): scaling \f$Q\f$
 * and \f$R\f$ by one \f$c > 0\f$ gives \f$c\, S\f$ and the same \f$L\f$, so \f$Q = 10^{-12} I\f$ with
 * \f$R = 10^{-12}\f$ is solved exactly as \f$Q = I\f$ with \f$R = 1\f$ is.
 */
#include <complex>
#include <optional>
#include <string>
#include <vector>

#include "covop/core/summary.hpp"
#include "covop/core/types.hpp"
#include "covop/design/tolerances.hpp"

namespace covop::design {

struct DareOptions {
  int max_doublings = 100;
  /// Stop when \f$\|H_{k+1} - H_k\|_F \le \mathrm{tolerance} \cdot \|H_{k+1}\|_F\f$.
  /// \f$10^2 \epsilon\f$: doubling
  /// converges quadratically, so the last step lands at round-off level.
  double tolerance = kDareTolerance;
  bool newton_refinement = true;
  void validate() const;  ///< InputError "Struct.member: rule, got value" (covop::option_error)
};

struct DareResult {
  Matrix S;  ///< stabilizing solution, symmetric PSD
  Matrix L;  ///< \f$(R + B^{\mathsf T} S B)^{-1} B^{\mathsf T} S A\f$
  std::vector<std::complex<double>> closed_loop_eigenvalues;  ///< of \f$A - B L\f$
  /// relative_residual \f$= \|S - (A^{\mathsf T} S A - A^{\mathsf T} S B (R + B^{\mathsf T} S B)^{-1}
  /// B^{\mathsf T} S A + Q)\|_F / \|S\|_F\f$;
  /// iterations = doublings + Newton steps tried (1 to 4 with newton_refinement).
  Summary summary;
};

/// Validates shapes and finiteness (std::invalid_argument, "dare: ..." messages);
/// \f$R\f$ must be symmetric PD, \f$Q\f$ symmetric PSD, \f$(A, B)\f$ stabilizable, \f$(Q, A)\f$
/// detectable, otherwise std::invalid_argument explains which. Non-convergence is a status.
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
