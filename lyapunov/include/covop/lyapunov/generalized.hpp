#pragma once
// Generalized Lyapunov (Stein) equation of the Bernoulli loop (DESIGN.md 2.1):
//     P = p A P A^T + (1 - p) G P G^T + W,      G = A - B L.
// It has a unique PSD solution (the steady-state covariance P_inf) iff
// rho(T_p) < 1; otherwise no PSD solution exists and the solvers say so
// (Termination::kNoSolution or kDiverged), never return a wrong P.
//
// Methods (all report relative_residual = ||P - T_p(P) - W||_F / ||P||_F, computed in
// the original basis after the solve):
//  * kronecker: the paper's n(n+1)/2 linear system (Theorem 7's text; symmetric
//    vectorization, dense LU). O(n^6) time, O(n^4) memory: small n only.
//  * splitting: P_{j+1} = Stein_{sqrt(1-p) G}(p A P_j A^T + W), a regular splitting of
//    T_p, which converges iff rho(T_p) < 1 (rate: the spectral radius of the split
//    operator). One real Schur decomposition of G, then ~3 n^3 + 4 n^3 flops a sweep,
//    all in the Schur basis of G.
//  * krylov: restarted GMRES on the same splitting, right-preconditioned by the Stein
//    solve (V - p A~ S(V) A~^T = W~, P = S(V), in the Schur basis of G): the GMRES
//    residual *is* the generalized residual, so the stopping test is exact in exact
//    arithmetic. Same cost per iteration as a sweep, far fewer iterations.
//  * auto: kronecker for n <= auto_kronecker_max_n, else krylov, falling back to
//    splitting if GMRES stalls.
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
  /// Target relative residual (~45 eps). The residual of an exactly rounded P is itself
  /// about sqrt(n) eps ||A||_2^2, so much tighter targets are not reliably reachable.
  double tolerance = 1e-14;
  int max_sweeps = 2000;           ///< splitting
  int krylov_restart = 40;         ///< GMRES(m) restart length
  int max_krylov_iterations = 400; ///< total GMRES iterations over all restarts
  int auto_kronecker_max_n = 12;   ///< auto picks the dense system up to this n
  /// Throws std::invalid_argument naming the field.
  void validate() const;
};

struct GeneralizedSolution {
  Matrix P;         ///< steady-state covariance (symmetrized); empty unless converged
  Summary summary;  ///< iterations: sweeps or GMRES iterations; 1 for kronecker
};

/// Solves P = T_p(P) + W. W must be n x n symmetric PSD (std::invalid_argument).
GeneralizedSolution solve_generalized_lyapunov(const BernoulliOperator& op, const Matrix& W,
                                               const GeneralizedOptions& options = {});

/// ||P - T_p(P) - W||_F / ||P||_F.
double generalized_residual(const BernoulliOperator& op, const Matrix& P, const Matrix& W);

}  // namespace covop::lyapunov
