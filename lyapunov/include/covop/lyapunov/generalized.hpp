#pragma once
/** \file
 * \brief The generalized Lyapunov (Stein) equation of the Bernoulli loop: its steady-state
 * covariance, four solvers and their accuracy contract.
 *
 * Generalized Lyapunov (Stein) equation of the Bernoulli loop (docs/theory.md §2.1):
 * \f[ P = p\,A P A^{\mathsf T} + (1 - p)\,G P G^{\mathsf T} + W, \qquad G = A - B L. \f]
 * It has a unique PSD solution (the steady-state covariance \f$P_\infty\f$) iff
 * \f$\rho(T_p) < 1\f$; otherwise no PSD solution exists and the solvers say so
 * (Termination::kNoSolution or kDiverged), never return a wrong \f$P\f$. "\f$\rho(T_p) \ge 1\f$"
 * is said only where \f$\rho(T_p)\f$ was computed and found \f$\ge 1\f$ (or the monotone
 * splitting diverged); an ill-conditioned dense system is not a singular operator.
 *
 * **Methods** (all report relative_residual \f$= \|P - T_p(P) - W\|_F / \|P\|_F\f$, computed
 * in the original basis after the solve):
 * - kronecker: the paper's \f$n(n+1)/2\f$ linear system (Theorem 7's text; symmetric
 *   vectorization, LU with full pivoting and 3 steps of iterative refinement). \f$O(n^6)\f$
 *   time, \f$O(n^4)\f$ memory: small \f$n\f$ only. A zero pivot leads to computing
 *   \f$\rho(T_p)\f$: \f$\ge 1\f$ is kNoSolution, \f$< 1\f$ is kNumericalFailure
 *   ("ill-conditioned, not singular"). A reciprocal condition estimate below \f$10^{-8}\f$ is
 *   reported in the message (the forward error may then reach \f$\epsilon / \mathrm{rcond}\f$
 *   although the residual is small).
 * - splitting: \f$P_{j+1} = \mathrm{Stein}_{\sqrt{1-p}\,G}(p\,A P_j A^{\mathsf T} + W)\f$, a
 *   regular splitting of \f$T_p\f$, which converges iff \f$\rho(T_p) < 1\f$ (rate: the spectral
 *   radius of the split operator). One real Schur decomposition of \f$G\f$, then
 *   \f$\approx 3 n^3 + 4 n^3\f$ flops a sweep, all in the Schur basis of \f$G\f$. A residual
 *   that sets no new minimum for 20 sweeps while below \f$10^{-8}\f$ is at its round-off floor:
 *   the iterate is returned for the accuracy contract below to judge, instead of running
 *   out the sweep budget.
 * - krylov: restarted GMRES on the same splitting, right-preconditioned by the Stein
 *   solve (\f$V - p\,\tilde A\, S(V) \tilde A^{\mathsf T} = \tilde W\f$, \f$P = S(V)\f$, in the
 *   Schur basis of \f$G\f$): the GMRES residual *is* the generalized residual, so the stopping
 *   test is exact in exact arithmetic. Same cost per iteration as a sweep, far fewer
 *   iterations.
 * - auto: kronecker for \f$n \le\f$ auto_kronecker_max_n, else krylov. When that answer is
 *   missing, inaccurate, or a dense solve with reciprocal condition below \f$10^{-8}\f$, auto
 *   also runs krylov, splitting and (\f$n \le 40\f$) kronecker, and keeps, among the accurate
 *   answers, the one with the smallest componentwise backward error
 *   \f[ \max_{ij} \frac{|R_{ij}|}{\left(|P| + p\,|A||P||A|^{\mathsf T} + (1-p)\,|G||P||G|^{\mathsf T}
 *       + |W|\right)_{ij}} \f]
 *   (values below \f$10^{-12}\f$ tie, and ties go to an answer that is not an ill-conditioned
 *   dense one): when \f$P\f$'s entries span orders of magnitude, a normwise small residual can
 *   hide a small entry wrong in its 8th digit. Failing any accurate answer, the estimate with
 *   the smallest backward error. The message says what was replaced and why (with the
 *   condition estimate). Nothing is retried once \f$\rho(T_p) \ge 1\f$ is established. The
 *   extra solves happen only in these cases.
 * - krylov checks a claimed convergence against the true residual at a restart (it
 *   reuses that application's Stein solve for \f$P\f$) and refines by further cycles while
 *   the true residual halves; where recurrence and true residual disagree beyond
 *   \f$10^{-8}\f$ (far-from-normal \f$G\f$) it reports kNumericalFailure rather than a wrong
 *   \f$P\f$.
 *
 * **Accuracy contract.** converged means a backward error
 * \f[ \frac{\|P - T_p(P) - W\|_F}{\left\| |P| + p\,|A||P||A|^{\mathsf T} + (1-p)\,|G||P||G|^{\mathsf T}
 *     + |W| \right\|_F} \le 10^{-12}, \f]
 * the residual measured against the magnitude of the terms whose rounding it contains
 * (relative_residual, against \f$\|P\|_F\f$ alone, is never smaller). For moderate entries the
 * two measures differ by a small factor; for far-from-normal \f$G\f$ (entries of \f$10^4\f$ that
 * cancel in \f$G P G^{\mathsf T}\f$) no \f$P\f$ has a relative residual below \f$\approx 10^{-8}\f$,
 * while its backward error can be \f$\approx 10^{-16}\f$. A finite \f$P\f$ above the bar is
 * returned as Termination::kInaccurate with its residual (an estimate). Every returned \f$P\f$
 * is also checked to be PSD within its own error level: with \f$X = (I - T_p)^{-1}(I)\f$ (one
 * more solve, only when the smallest eigenvalue is below \f$-\mathtt{kPsdTolerance}\,\|P\|_2\f$)
 * and \f$R\f$ the residual, the exact solution is within \f$\pm \|R\|_2 X\f$ of \f$P\f$, so
 * \f$\lambda_{\min}(P) \ge -\|R\|_2\, v^{\mathsf T} X v\f$ (\f$v\f$ its eigenvector) is required; a
 * rank-deficient steady state (\f$W = b b^{\mathsf T}\f$ with \f$(G, b)\f$ not controllable) passes.
 */
#include <string>
#include <string_view>

#include "covop/core/summary.hpp"
#include "covop/core/types.hpp"
#include "covop/lyapunov/operator.hpp"
#include "covop/lyapunov/tolerances.hpp"

namespace covop::lyapunov {

enum class GeneralizedMethod { kAuto, kKronecker, kSplitting, kKrylov };
std::string_view to_string(GeneralizedMethod method);
/// "auto" | "kronecker" | "splitting" | "krylov"; throws InputError(field, ...) otherwise.
GeneralizedMethod generalized_method_from_string(std::string_view name, const std::string& field);

struct GeneralizedOptions {
  GeneralizedMethod method = GeneralizedMethod::kAuto;
  /// Stopping tolerance of splitting and krylov on the relative residual
  /// (\f$\approx 45\,\epsilon\f$). The residual of an exactly rounded \f$P\f$ is itself about
  /// \f$\sqrt{n}\,\epsilon\,\|A\|_2^2\f$, so much tighter targets are not reliably reachable.
  /// (Whether an answer counts as converged
  /// is the accuracy contract above, the same for every method.)
  double tolerance = kIterativeSolveTolerance;
  int max_sweeps = 2000;           ///< splitting
  int krylov_restart = 40;         ///< GMRES(m) restart length
  int max_krylov_iterations = 400; ///< total GMRES iterations over all restarts
  int auto_kronecker_max_n = 12;   ///< auto picks the dense system up to this n
  /// Throws std::invalid_argument naming the field.
  void validate() const;
};

struct GeneralizedSolution {
  /// Steady-state covariance (symmetrized); empty unless converged or kInaccurate (an
  /// estimate, see the accuracy contract above).
  Matrix P;
  Summary summary;  ///< iterations: sweeps or GMRES iterations; 1 for kronecker
};

/// Solves \f$P = T_p(P) + W\f$. \f$W\f$ must be n x n symmetric PSD (std::invalid_argument).
GeneralizedSolution solve_generalized_lyapunov(const BernoulliOperator& op, const Matrix& W,
                                               const GeneralizedOptions& options = {});

/// \f$\|P - T_p(P) - W\|_F / \|P\|_F\f$.
double generalized_residual(const BernoulliOperator& op, const Matrix& P, const Matrix& W);

}  // namespace covop::lyapunov
