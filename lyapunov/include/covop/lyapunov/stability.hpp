#pragma once
// Exact mean-square stability of the Bernoulli loop (DESIGN.md 2.1).
//   * rho(T_p): spectral radius of the covariance operator. Dense eigensolve of the
//     n(n+1)/2 form for small n; Arnoldi (Spectra, matrix-free) above, safeguarded:
//     the Perron eigenvalue is real with a PSD eigenvector (Krein-Rutman), and other
//     eigenvalues may share its modulus (complex pairs of G (x) G), where plain power
//     iteration oscillates. The safeguard checks the Arnoldi eigenpair's residual and
//     falls back to the dense eigensolve (n <= 40) or to a cone-based power bracket.
//   * exact MSS  <=>  rho(T_p) < 1.
//   * critical loss probability p* = sup{p in [0,1] : rho(T_s) < 1 for all s <= p} and
//     the whole admissible set {p : rho(T_p) < 1} as disjoint open intervals (closed at
//     0 or 1 when those ends are stable). Where rho(T_p) = 1, 1 is an eigenvalue, so the
//     endpoints are among the real roots of the generalized eigenproblem
//       (I - G(x)G) v = p (A(x)A - G(x)G) v      (symmetric-reduced),
//     each verified by evaluating rho between candidates. For large n (no dense pencil),
//     a scan of rho on a grid plus bracketed root refinement (Illinois regula falsi)
//     to `bisection_tolerance`; features narrower than the grid can be missed.
#include <string>
#include <vector>

#include "covop/core/summary.hpp"
#include "covop/core/types.hpp"
#include "covop/lyapunov/operator.hpp"

namespace covop::lyapunov {

struct SpectralRadiusOptions {
  int dense_max_n = 12;        ///< dense eigensolve of the svec form up to this n
  int arnoldi_eigenvalues = 6; ///< eigenvalues Arnoldi resolves (>= 1)
  int arnoldi_max_restarts = 1000;
  /// Arnoldi convergence tolerance (Spectra's relative Ritz residual). 1e-12 gives
  /// rho to ~1e-12 relative for a well-separated Perron root.
  double arnoldi_tolerance = 1e-12;
};

struct SpectralRadius {
  double value = -1;  ///< rho(T); -1: not computed
  Summary summary;    ///< method_used: "dense" | "arnoldi" | "power"; residual of the eigenpair
};

SpectralRadius spectral_radius(const SecondMomentOperator& op,
                               const SpectralRadiusOptions& options = {});

/// A maximal interval of loss probabilities with rho(T_p) < 1.
struct LossInterval {
  double lower = 0;
  double upper = 0;
  bool lower_closed = false;  ///< true when lower == 0 and p = 0 itself is stable
  bool upper_closed = false;  ///< true when upper == 1 and p = 1 itself is stable
};

struct CriticalProbabilityOptions {
  int dense_max_n = 12;        ///< dense generalized eigenproblem up to this n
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
  /// method_used: "pencil" | "bisection"; relative_residual: max |rho(T_c) - 1| over the
  /// interval ends c inside (0, 1) (each should be a root of rho = 1).
  Summary summary;
};

/// Exact p* and admissible set for the pair (A, G = A - BL).
CriticalProbability critical_loss_probability(const Matrix& A, const Matrix& closed_loop,
                                              const CriticalProbabilityOptions& options = {});

}  // namespace covop::lyapunov
