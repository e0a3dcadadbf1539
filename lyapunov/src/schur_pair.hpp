#pragma once
// Internal to the lyapunov library: a loop's two matrices in the real Schur basis of the
// closed loop, and the matrix-free operators built on them (stability.cpp, markov.cpp).
//
// With G = U T U^T (real Schur: U orthogonal, T quasi-upper-triangular) and
// A_hat = U^T A U, the congruences P -> G P G^T and P -> A P A^T act on X = U^T P U as
// X -> T X T^T and X -> A_hat X A_hat^T. The change of basis P -> U^T P U is an isometry
// of the symmetric matrices under the trace inner product (and maps the PSD cone onto
// itself), so spectra, Perron vectors (up to the basis) and cone orderings are unchanged.
// One Schur decomposition serves every operator application and every Stein solve
// Z - T Z T^T = Y (Bartels-Stewart, stein.hpp), which is what makes the pencil
// (I - G(x)G) X = s (A(x)A - G(x)G) X cheap to apply: O(n^3) per application instead of
// the O(n^6) dense n(n+1)/2 form.
#include "covop/core/types.hpp"
#include "covop/lyapunov/stein.hpp"

namespace covop::lyapunov::internal {

/// svec of the lower triangle of Y (its upper triangle is not read).
void svec_lower(const Matrix& Y, double* out);

class SchurPair {
 public:
  /// A and G n x n and finite. Factorizes G once (about 25 n^3 flops).
  SchurPair(const Matrix& A, const Matrix& G);

  int n() const { return static_cast<int>(A_hat_.rows()); }
  /// The Stein solver of G in its own Schur basis (weight 1).
  const SteinSchurSolver& stein() const { return stein_; }
  const Matrix& A_hat() const { return A_hat_; }
  const Matrix& T() const { return stein_.T(); }
  const Matrix& U() const { return stein_.U(); }

  /// The lower triangle of Y = a A_hat X A_hat^T + g T X T^T for symmetric X (full
  /// storage); Y's strict upper triangle is left unspecified. Either weight may be 0
  /// (that congruence is then skipped). About 3 n^3 flops per congruence.
  /// With the AVX2/FMA kernels (simd_gemm.hpp) the products run on zero-padded copies.
  void congruences_lower(const Matrix& X, double a, double g, Matrix& Y) const;
  /// The lower triangle of Y = A_hat X A_hat^T (g = 0) or T X T^T (a = 0), for one of them.
  void congruence_A_lower(const Matrix& X, Matrix& Y) const { congruences_lower(X, 1.0, 0.0, Y); }
  void congruence_G_lower(const Matrix& X, Matrix& Y) const { congruences_lower(X, 0.0, 1.0, Y); }

  /// Counters for Summaries: congruences applied and Stein solves done.
  long congruences() const { return congruences_; }
  long stein_solves() const { return stein_solves_; }
  /// Z = solution of Z - T Z T^T = Y (lower triangle of Y read; Z exactly symmetric).
  void stein_solve(Matrix& Y) const;

 private:
  void congruences_lower_simd(const Matrix& X, double a, double g, Matrix& Y) const;

  SteinSchurSolver stein_;
  Matrix A_hat_;
  mutable Matrix work_;
  /// The kernels' zero-padded operands (built on first use) and workspaces.
  mutable Matrix A_pad_, T_pad_, X_pad_, W_pad_, Y_pad_;
  mutable long congruences_ = 0;
  mutable long stein_solves_ = 0;
};

}  // namespace covop::lyapunov::internal
