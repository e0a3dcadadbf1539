#pragma once
// Exact mean-square stability of the Bernoulli loop (docs/theory.md §2.1).
//   * rho(T_p): spectral radius of the covariance operator.
//     - Closed forms where they are exact: rho(T_0) = rho(G)^2, rho(T_1) = rho(A)^2, and
//       T_p = (1 - p) G(x)G when A = 0, p A(x)A when G = 0, G(x)G when A = G (an n x n
//       eigenproblem; exact also for defective and nilpotent loops, where eigensolvers of
//       the n(n+1)/2 form lose digits like eps^(1/k) for a k x k Jordan block), and
//       max_{i<=j} |p a_ii a_jj + (1 - p) g_ii g_jj| when A and G are both upper (or both
//       lower) triangular (Jordan blocks, shifts), where T_p is triangular too.
//     - Dense eigensolve of the n(n+1)/2 form for small n (the reference and test oracle).
//     - Above: implicitly restarted Arnoldi (Spectra) on the matrix-free operator in the
//       real Schur basis of G (about 6 n^3 flops an application, schur_pair.hpp), started
//       from the identity, which has a positive component along the Perron vector (the
//       dominant eigenvalue of a positive map has a PSD eigenvector, Krein-Rutman).
//       Other eigenvalues may share its modulus (complex pairs of G (x) G): the eigenpair
//       is checked through the operator itself, and its eigenvector, when positive
//       definite, gives a Collatz-Wielandt bracket lower <= rho <= upper (X > 0 with
//       lower X <= T(X) <= upper X in the Loewner order). A failed or poor Arnoldi run
//       falls back to the dense eigensolve (n <= 40) or to a cone-based power bracket
//       with a time budget.
//   * exact MSS  <=>  rho(T_p) < 1.
//   * critical loss probability p* = sup{p in [0,1] : rho(T_s) < 1 for all s <= p} and
//     the whole admissible set {p : rho(T_p) < 1} as disjoint open intervals (closed at
//     0 or 1 when those ends are stable). Where rho(T_p) = 1, 1 is an eigenvalue, so the
//     endpoints are among the real roots of the generalized eigenproblem
//       (I - G(x)G) X = p (A(x)A - G(x)G) X,   i.e. 1/p an eigenvalue of
//       M = (I - G(x)G)^{-1} (A(x)A - G(x)G),
//     each verified by evaluating rho at it and between candidates.
//     - "closed-form": A and G jointly triangular: the candidates are the roots of
//       p a_ii a_jj + (1 - p) g_ii g_jj = +-1.
//     - "pencil" (small n): the dense pencil by QZ.
//     - "pencil-krylov": Arnoldi for the eigenvalues of M of largest real part; applying M
//       is two congruences and one Stein solve in the Schur basis of G, O(n^3). The
//       Krylov run is widened until the smallest real part it resolves is below 1, so
//       that every real eigenvalue >= 1 (every candidate p in (0, 1]) is among them.
//       When G has lambda_i lambda_j = 1 (no unique Stein solve) the mirrored pencil
//       (I - A(x)A) X = (1 - p) (G(x)G - A(x)A) X in the Schur basis of A is used.
//       1/p* is the largest real eigenvalue of M when G is stable (a larger one would be
//       a crossing below p*).
//     - "bisection": a scan of rho on a grid plus bracketed root refinement (Illinois
//       regula falsi), only when neither pencil can be formed or the Krylov run fails;
//       features narrower than the grid can be missed (the Summary says so).
#include <optional>
#include <string>
#include <vector>

#include "covop/core/summary.hpp"
#include "covop/core/types.hpp"
#include "covop/lyapunov/operator.hpp"

namespace covop::lyapunov {

struct SpectralRadiusOptions {
  int dense_max_n = 12;        ///< dense eigensolve of the svec form up to this n
  /// Eigenvalues Arnoldi resolves (>= 1). One suffices for the value: rho is the largest
  /// modulus whichever eigenvalue of that modulus converges first, and asking for more
  /// makes the run wait for the clustered ones behind it (3-8x the products at n = 80).
  int arnoldi_eigenvalues = 1;
  int arnoldi_subspace = 20;   ///< first Krylov subspace size (widened x2 on failure)
  int arnoldi_max_restarts = 1000;
  /// Arnoldi convergence tolerance (Spectra's relative Ritz residual). 1e-12 gives
  /// rho to ~1e-12 relative for a well-separated Perron root.
  double arnoldi_tolerance = 1e-12;
  /// Wall-clock budget of the power-bracket fallback, in seconds (it stops with the
  /// bracket it has, termination max_iterations, when that is spent).
  double fallback_seconds = 20;
};

struct SpectralRadius {
  double value = -1;  ///< rho(T); -1: not computed
  /// A certified bracket lower <= rho <= upper where one was found: equal to `value` for
  /// the closed forms, a Collatz-Wielandt bracket from a positive definite Perron vector
  /// otherwise. Empty when the Perron vector is singular (reducible or defective maps).
  std::optional<double> lower, upper;
  /// method_used: "closed-form" | "dense" | "arnoldi" | "power"; relative_residual:
  /// ||T v - lambda v|| / (|lambda| ||v||) of the eigenpair (the bracket's relative width
  /// for "power"); operator_applications counted for "arnoldi" and "power".
  Summary summary;
};

SpectralRadius spectral_radius(const SecondMomentOperator& op,
                               const SpectralRadiusOptions& options = {});

/// The right and left Perron eigenvectors of T_p (T_p(V) = rho V, T_p*(U) = rho U, with
/// T_p*(U) = p A^T U A + (1 - p) G^T U G the adjoint under the trace inner product), for
/// derivatives: d rho = <U, dT(V)> / <U, V> for a simple Perron root. Dense eigensolves
/// of the n(n+1)/2 form up to options.dense_max_n; above, Arnoldi on the matrix-free
/// operator and on its adjoint in the Schur basis of G (O(n^3) a product), mapped back to
/// the original basis. V and U are symmetric, PSD up to rounding, scaled to unit
/// Frobenius norm with positive trace. `converged` false (and the matrices empty) when
/// either run fails or the top eigenvalue is not real.
struct PerronPair {
  bool converged = false;
  /// The dense path also checks that rho is a simple eigenvalue (no other within 1e-6 rho);
  /// false there means the derivative formula does not apply. The Krylov path cannot
  /// count eigenvalues and leaves it true; a defective root shows as a small <U, V>.
  bool simple = true;
  double rho = 0;
  Matrix right, left;  ///< V and U
};
PerronPair bernoulli_perron_pair(const BernoulliOperator& op, const SpectralRadiusOptions& options = {});

/// A maximal interval of loss probabilities with rho(T_p) < 1.
struct LossInterval {
  double lower = 0;
  double upper = 0;
  bool lower_closed = false;  ///< true when lower == 0 and p = 0 itself is stable
  bool upper_closed = false;  ///< true when upper == 1 and p = 1 itself is stable
};

enum class CriticalMethod { kAuto, kPencil, kPencilKrylov, kBisection };

struct CriticalProbabilityOptions {
  /// kAuto: the dense pencil up to dense_max_n, pencil-krylov above (bisection only as
  /// its fallback). The others force one path (the dense pencil at any n: O(n^6)).
  CriticalMethod method = CriticalMethod::kAuto;
  int dense_max_n = 12;        ///< dense generalized eigenproblem up to this n
  /// Largest number of eigenvalues of M the Krylov run resolves while widening (its
  /// basis holds about twice as many vectors of n(n+1)/2 doubles: 130 MB at n = 200).
  int krylov_max_eigenvalues = 400;
  /// Spectra's relative Ritz tolerance for the pencil's eigenvalues. Every candidate is
  /// polished on rho itself afterwards (to |rho - 1| <= 1e-10), so this only has to
  /// separate the eigenvalues, not resolve them to round-off.
  double krylov_tolerance = 1e-10;
  /// First number of eigenvalues the pencil's Krylov run asks for, at least n / 2
  /// (doubled while the smallest real part it resolves can still be a crossing).
  int krylov_first_eigenvalues = 6;
  int scan_points = 32;        ///< grid for the large-n scan
  /// Root refinement (Illinois regula falsi) stops at this bracket width in p.
  double bisection_tolerance = 1e-14;
  SpectralRadiusOptions spectral;
};

struct CriticalProbability {
  double critical_p = 0;       ///< p* (0 when p = 0 is already unstable)
  bool stable_at_zero = false; ///< rho(T_0) = rho(G)^2 < 1
  std::vector<LossInterval> admissible;  ///< all of {p : rho(T_p) < 1}
  std::vector<double> candidates;        ///< roots of the pencil in (0, 1), verified or not
  /// method_used: "closed-form" | "pencil" | "pencil-krylov" | "bisection"; relative_residual: max
  /// |rho(T_c) - 1| over the interval ends c inside (0, 1) (each should be a root of
  /// rho = 1); iterations: spectral-radius evaluations; operator_applications and
  /// stein_solves: the pencil's Krylov run (pencil-krylov).
  Summary summary;
};

/// Exact p* and admissible set for the pair (A, G = A - BL).
CriticalProbability critical_loss_probability(const Matrix& A, const Matrix& closed_loop,
                                              const CriticalProbabilityOptions& options = {});

}  // namespace covop::lyapunov
