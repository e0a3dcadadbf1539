#pragma once
/** \file
 * \brief Exact mean-square stability of the Bernoulli loop: the spectral radius of
 * \f$T_p\f$, its Perron pair, and the critical loss probability with the whole admissible set.
 *
 * Exact mean-square stability of the Bernoulli loop (docs/theory.md §2.1).
 * - \f$\rho(T_p)\f$: spectral radius of the covariance operator.
 *   - Closed forms where they are exact: \f$\rho(T_0) = \rho(G)^2\f$, \f$\rho(T_1) = \rho(A)^2\f$,
 *     and \f$T_p = (1 - p)\, G \otimes G\f$ when \f$A = 0\f$, \f$p\, A \otimes A\f$ when \f$G = 0\f$,
 *     \f$G \otimes G\f$ when \f$A = G\f$ (an \f$n \times n\f$ eigenproblem; exact also for defective
 *     and nilpotent loops, where eigensolvers of the \f$n(n+1)/2\f$ form lose digits like
 *     \f$\epsilon^{1/k}\f$ for a \f$k \times k\f$ Jordan block), and
 *     \f$\max_{i \le j} |p\, a_{ii} a_{jj} + (1 - p)\, g_{ii} g_{jj}|\f$ when \f$A\f$ and \f$G\f$ are
 *     both upper (or both lower) triangular (Jordan blocks, shifts), where \f$T_p\f$ is
 *     triangular too.
 *   - Dense eigensolve of the \f$n(n+1)/2\f$ form for small \f$n\f$ (the reference and test
 *     oracle).
 *   - Above: implicitly restarted Arnoldi (Spectra) on the matrix-free operator in the
 *     real Schur basis of \f$G\f$ (about \f$6 n^3\f$ flops an application, schur_pair.hpp),
 *     started from the identity, which has a positive component along the Perron vector
 *     (the dominant eigenvalue of a positive map has a PSD eigenvector, Krein-Rutman).
 *     Other eigenvalues may share its modulus (complex pairs of \f$G \otimes G\f$): the
 *     eigenpair is checked through the operator itself, and its eigenvector, when positive
 *     definite, gives a Collatz-Wielandt bracket \f$\mathrm{lower} \le \rho \le \mathrm{upper}\f$
 *     (\f$X > 0\f$ with \f$\mathrm{lower}\, X \le T(X) \le \mathrm{upper}\, X\f$ in the Loewner
 *     order). A failed or poor Arnoldi run falls back to the dense eigensolve (\f$n \le 40\f$)
 *     or to a cone-based power bracket with a time budget.
 * - Exact MSS \f$\iff \rho(T_p) < 1\f$.
 * - Critical loss probability
 *   \f$p^* = \sup\{p \in [0,1] : \rho(T_s) < 1 \mbox{ for all } s \le p\}\f$ and the whole
 *   admissible set \f$\{p : \rho(T_p) < 1\}\f$ as disjoint open intervals (closed at 0 or 1 when
 *   those ends are stable). Where \f$\rho(T_p) = 1\f$, 1 is an eigenvalue, so the endpoints are
 *   among the real roots of the generalized eigenproblem
 *   \f[ (I - G \otimes G)\, X = p\, (A \otimes A - G \otimes G)\, X, \quad \mbox{i.e. } 1/p
 *       \mbox{ an eigenvalue of } M = (I - G \otimes G)^{-1} (A \otimes A - G \otimes G), \f]
 *   each verified by evaluating \f$\rho\f$ at it and between candidates.
 *   - "closed-form": \f$A\f$ and \f$G\f$ jointly triangular: the candidates are the roots of
 *     \f$p\, a_{ii} a_{jj} + (1 - p)\, g_{ii} g_{jj} = \pm 1\f$.
 *   - "pencil" (small \f$n\f$): the dense pencil by QZ.
 *   - "pencil-krylov": Arnoldi for the eigenvalues of \f$M\f$ of largest real part; applying
 *     \f$M\f$ is two congruences and one Stein solve in the Schur basis of \f$G\f$, \f$O(n^3)\f$.
 *     The Krylov run is widened until the smallest real part it resolves is below 1, so
 *     that every real eigenvalue \f$\ge 1\f$ (every candidate \f$p \in (0, 1]\f$) is among them.
 *     When \f$G\f$ has \f$\lambda_i \lambda_j = 1\f$ (no unique Stein solve) the mirrored pencil
 *     \f$(I - A \otimes A)\, X = (1 - p)\, (G \otimes G - A \otimes A)\, X\f$ in the Schur basis
 *     of \f$A\f$ is used. \f$1/p^*\f$ is the largest real eigenvalue of \f$M\f$ when \f$G\f$ is
 *     stable (a larger one would be a crossing below \f$p^*\f$).
 *   - "bisection": a scan of \f$\rho\f$ on a grid plus bracketed root refinement (Illinois
 *     regula falsi), only when neither pencil can be formed or the Krylov run fails;
 *     features narrower than the grid can be missed (the Summary says so).
 */
#include <optional>
#include <string>
#include <vector>

#include "covop/core/summary.hpp"
#include "covop/core/types.hpp"
#include "covop/lyapunov/operator.hpp"
#include "covop/lyapunov/tolerances.hpp"

namespace covop::lyapunov {

struct SpectralRadiusOptions {
  int dense_max_n = 12;        ///< dense eigensolve of the svec form up to this \f$n\f$
  /// Eigenvalues Arnoldi resolves (\f$\ge 1\f$). One suffices for the value: \f$\rho\f$ is the
  /// largest modulus whichever eigenvalue of that modulus converges first, and asking for
  /// more makes the run wait for the clustered ones behind it (3-8x the products at
  /// \f$n = 80\f$).
  int arnoldi_eigenvalues = 1;
  int arnoldi_subspace = 20;   ///< first Krylov subspace size (widened x2 on failure)
  int arnoldi_max_restarts = 1000;
  /// Arnoldi convergence tolerance (Spectra's relative Ritz residual). \f$10^{-12}\f$ gives
  /// \f$\rho\f$ to \f$\approx 10^{-12}\f$ relative for a well-separated Perron root.
  double arnoldi_tolerance = kArnoldiTolerance;
  /// Wall-clock budget of the power-bracket fallback, in seconds (it stops with the
  /// bracket it has, termination max_iterations, when that is spent).
  double fallback_seconds = 20;
};

struct SpectralRadius {
  double value = -1;  ///< \f$\rho(T)\f$; -1: not computed
  /// A certified bracket \f$\mathrm{lower} \le \rho \le \mathrm{upper}\f$ where one was found:
  /// equal to `value` for
  /// the closed forms, a Collatz-Wielandt bracket from a positive definite Perron vector
  /// otherwise. Empty when the Perron vector is singular (reducible or defective maps).
  std::optional<double> lower, upper;
  /// method_used: "closed-form" | "dense" | "arnoldi" | "power"; relative_residual:
  /// \f$\|T v - \lambda v\| / (|\lambda|\, \|v\|)\f$ of the eigenpair (the bracket's relative width
  /// for "power"); operator_applications counted for "arnoldi" and "power".
  Summary summary;
};

SpectralRadius spectral_radius(const SecondMomentOperator& op,
                               const SpectralRadiusOptions& options = {});

/// The right and left Perron eigenvectors of \f$T_p\f$ (\f$T_p(V) = \rho V\f$,
/// \f$T_p^*(U) = \rho U\f$, with
/// \f$T_p^*(U) = p\, A^{\mathsf T} U A + (1 - p)\, G^{\mathsf T} U G\f$ the adjoint under the trace
/// inner product), for derivatives:
/// \f$d\rho = \langle U, dT(V) \rangle / \langle U, V \rangle\f$ for a simple Perron root. Dense
/// eigensolves of the \f$n(n+1)/2\f$ form up to options.dense_max_n; above, Arnoldi on the
/// matrix-free operator and on its adjoint in the Schur basis of \f$G\f$ (\f$O(n^3)\f$ a product),
/// mapped back to the original basis. \f$V\f$ and \f$U\f$ are symmetric, PSD up to rounding,
/// scaled to unit Frobenius norm with positive trace. `converged` false (and the matrices empty) when
/// either run fails or the top eigenvalue is not real.
struct PerronPair {
  bool converged = false;
  /// The dense path also checks that \f$\rho\f$ is a simple eigenvalue (no other within
  /// \f$10^{-6} \rho\f$); false there means the derivative formula does not apply. The Krylov
  /// path cannot count eigenvalues and leaves it true; a defective root shows as a small
  /// \f$\langle U, V \rangle\f$.
  bool simple = true;
  double rho = 0;
  Matrix right, left;  ///< \f$V\f$ and \f$U\f$
};
PerronPair bernoulli_perron_pair(const BernoulliOperator& op, const SpectralRadiusOptions& options = {});

/// A maximal interval of loss probabilities with \f$\rho(T_p) < 1\f$.
struct LossInterval {
  double lower = 0;
  double upper = 0;
  bool lower_closed = false;  ///< true when lower == 0 and \f$p = 0\f$ itself is stable
  bool upper_closed = false;  ///< true when upper == 1 and \f$p = 1\f$ itself is stable
};

enum class CriticalMethod { kAuto, kPencil, kPencilKrylov, kBisection };

struct CriticalProbabilityOptions {
  /// kAuto: the dense pencil up to dense_max_n, pencil-krylov above (bisection only as
  /// its fallback). The others force one path (the dense pencil at any \f$n\f$: \f$O(n^6)\f$).
  CriticalMethod method = CriticalMethod::kAuto;
  int dense_max_n = 12;        ///< dense generalized eigenproblem up to this \f$n\f$
  /// Largest number of eigenvalues of \f$M\f$ the Krylov run resolves while widening (its
  /// basis holds about twice as many vectors of \f$n(n+1)/2\f$ doubles: 130 MB at \f$n = 200\f$).
  int krylov_max_eigenvalues = 400;
  /// Spectra's relative Ritz tolerance for the pencil's eigenvalues. Every candidate is
  /// polished on \f$\rho\f$ itself afterwards (to \f$|\rho - 1| \le 10^{-10}\f$), so this only has to
  /// separate the eigenvalues, not resolve them to round-off.
  double krylov_tolerance = kPencilRitzTolerance;
  /// First number of eigenvalues the pencil's Krylov run asks for, at least \f$n / 2\f$
  /// (doubled while the smallest real part it resolves can still be a crossing).
  int krylov_first_eigenvalues = 6;
  int scan_points = 32;        ///< grid for the large-\f$n\f$ scan
  /// Root refinement (Illinois regula falsi) stops at this bracket width in \f$p\f$.
  double bisection_tolerance = kRootBracketWidth;
  SpectralRadiusOptions spectral;
};

struct CriticalProbability {
  double critical_p = 0;       ///< \f$p^*\f$ (0 when \f$p = 0\f$ is already unstable)
  bool stable_at_zero = false; ///< \f$\rho(T_0) = \rho(G)^2 < 1\f$
  std::vector<LossInterval> admissible;  ///< all of \f$\{p : \rho(T_p) < 1\}\f$
  std::vector<double> candidates;        ///< roots of the pencil in \f$(0, 1)\f$, verified or not
  /// method_used: "closed-form" | "pencil" | "pencil-krylov" | "bisection"; relative_residual:
  /// \f$\max |\rho(T_c) - 1|\f$ over the interval ends \f$c\f$ inside \f$(0, 1)\f$ (each should be a
  /// root of \f$\rho = 1\f$); iterations: spectral-radius evaluations; operator_applications and
  /// stein_solves: the pencil's Krylov run (pencil-krylov).
  Summary summary;
};

/// Exact \f$p^*\f$ and admissible set for the pair \f$(A, G = A - BL)\f$.
CriticalProbability critical_loss_probability(const Matrix& A, const Matrix& closed_loop,
                                              const CriticalProbabilityOptions& options = {});

}  // namespace covop::lyapunov
