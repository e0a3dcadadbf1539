#pragma once
// Generalized Lyapunov (Stein) equation of the Bernoulli loop (docs/theory.md §2.1):
//     P = p A P A^T + (1 - p) G P G^T + W,      G = A - B L.
// It has a unique PSD solution (the steady-state covariance P_inf) iff
// rho(T_p) < 1; otherwise no PSD solution exists and the solvers say so
// (Termination::kNoSolution or kDiverged), never return a wrong P. "rho(T_p) >= 1" is
// said only where rho(T_p) was computed and found >= 1 (or the monotone splitting
// diverged); an ill-conditioned dense system is not a singular operator.
//
// Methods (all report relative_residual = ||P - T_p(P) - W||_F / ||P||_F, computed in
// the original basis after the solve):
//  * kronecker: the paper's n(n+1)/2 linear system (Theorem 7's text; symmetric
//    vectorization, LU with full pivoting and 3 steps of iterative refinement). O(n^6)
//    time, O(n^4) memory: small n only. A zero pivot leads to computing rho(T_p): >= 1
//    is kNoSolution, < 1 is kNumericalFailure ("ill-conditioned, not singular"). A
//    reciprocal condition estimate below 1e-8 is reported in the message (the forward
//    error may then reach eps / rcond although the residual is small).
//  * splitting: P_{j+1} = Stein_{sqrt(1-p) G}(p A P_j A^T + W), a regular splitting of
//    T_p, which converges iff rho(T_p) < 1 (rate: the spectral radius of the split
//    operator). One real Schur decomposition of G, then ~3 n^3 + 4 n^3 flops a sweep,
//    all in the Schur basis of G. A residual that sets no new minimum for 20 sweeps while
//    below 1e-8 is at its round-off floor: the iterate is returned for the accuracy
//    contract below to judge, instead of running out the sweep budget.
//  * krylov: restarted GMRES on the same splitting, right-preconditioned by the Stein
//    solve (V - p A~ S(V) A~^T = W~, P = S(V), in the Schur basis of G): the GMRES
//    residual *is* the generalized residual, so the stopping test is exact in exact
//    arithmetic. Same cost per iteration as a sweep, far fewer iterations.
//  * auto: kronecker for n <= auto_kronecker_max_n, else krylov. When that answer is
//    missing, inaccurate, or a dense solve with reciprocal condition below 1e-8, auto
//    also runs krylov, splitting and (n <= 40) kronecker, and keeps, among the accurate
//    answers, the one with the smallest componentwise backward error
//    max_ij |R_ij| / (|P| + p |A||P||A|^T + (1-p) |G||P||G|^T + |W|)_ij (values below
//    1e-12 tie, and ties go to an answer that is not an ill-conditioned dense one): when
//    P's entries span orders of magnitude, a normwise small residual can hide a small
//    entry wrong in its 8th digit. Failing any accurate answer, the estimate with the
//    smallest backward error. The message says what was replaced and why (with the
//    condition estimate). Nothing is retried once rho(T_p) >= 1 is established. The
//    extra solves happen only in these cases.
//  * krylov checks a claimed convergence against the true residual at a restart (it
//    reuses that application's Stein solve for P) and refines by further cycles while
//    the true residual halves; where recurrence and true residual disagree beyond 1e-8
//    (far-from-normal G) it reports kNumericalFailure rather than a wrong P.
//
// Accuracy contract. converged means a backward error
//     ||P - T_p(P) - W||_F / || |P| + p |A||P||A|^T + (1-p) |G||P||G|^T + |W| ||_F <= 1e-12,
// the residual measured against the magnitude of the terms whose rounding it contains
// (relative_residual, against ||P||_F alone, is never smaller). For moderate entries the
// two measures differ by a small factor; for far-from-normal G (entries of 1e4 that
// cancel in G P G^T) no P has a relative residual below ~1e-8, while its backward error
// can be ~1e-16. A finite P above the bar is returned as Termination::kInaccurate with
// its residual (an estimate). Every returned P is also checked to be PSD within its own
// error level: with X = (I - T_p)^{-1}(I) (one more solve, only when the smallest
// eigenvalue is below -kPsdTolerance ||P||_2) and R the residual, the exact solution is
// within +-||R||_2 X of P, so lambda_min(P) >= -||R||_2 v^T X v (v its eigenvector) is
// required; a rank-deficient steady state (W = b b^T with (G, b) not controllable) passes.
#include <string>
#include <string_view>

#include "covop/core/summary.hpp"
#include "covop/core/types.hpp"
#include "covop/lyapunov/operator.hpp"

namespace covop::lyapunov {

enum class GeneralizedMethod { kAuto, kKronecker, kSplitting, kKrylov };
std::string_view to_string(GeneralizedMethod method);
/// "auto" | "kronecker" | "splitting" | "krylov"; throws InputError(field, ...) otherwise.
GeneralizedMethod generalized_method_from_string(std::string_view name, const std::string& field);

struct GeneralizedOptions {
  GeneralizedMethod method = GeneralizedMethod::kAuto;
  /// Stopping tolerance of splitting and krylov on the relative residual (~45 eps). The
  /// residual of an exactly rounded P is itself about sqrt(n) eps ||A||_2^2, so much
  /// tighter targets are not reliably reachable. (Whether an answer counts as converged
  /// is the accuracy contract above, the same for every method.)
  double tolerance = 1e-14;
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

/// Solves P = T_p(P) + W. W must be n x n symmetric PSD (std::invalid_argument).
GeneralizedSolution solve_generalized_lyapunov(const BernoulliOperator& op, const Matrix& W,
                                               const GeneralizedOptions& options = {});

/// ||P - T_p(P) - W||_F / ||P||_F.
double generalized_residual(const BernoulliOperator& op, const Matrix& P, const Matrix& W);

}  // namespace covop::lyapunov
