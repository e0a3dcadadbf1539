#pragma once
/** \file
 * \brief Second-moment (covariance) operators of loops with intermittent observations: the
 * SecondMomentOperator interface, the Bernoulli operator \f$T_p\f$ and symmetric
 * vectorization.
 *
 * A SecondMomentOperator maps a tuple of `blocks()` symmetric \f$n \times n\f$ matrices to
 * another (Spectra-style "perform_op" on matrices). Bernoulli losses need one
 * block; the Markov mode-coupled operator (docs/theory.md §2.2) has one block per mode.
 * Dense forms exist for small \f$n\f$ and tests; solvers and eigensolvers only call apply().
 *
 * Symmetric vectorization (svec): the lower triangle, column by column, off-diagonal
 * entries scaled by \f$\sqrt{2}\f$, so that
 * \f$\langle \mathrm{svec}\, X, \mathrm{svec}\, Y \rangle = \mathrm{tr}(X Y)\f$ (an isometry).
 * Restricted to symmetric matrices an operator's spectral radius is unchanged: its
 * Perron eigenvector is PSD (Krein-Rutman), hence symmetric.
 */
#include <vector>

#include "covop/core/types.hpp"

namespace covop::lyapunov {

/// \f$n(n+1)/2\f$.
inline int svec_size(int n) { return n * (n + 1) / 2; }
/// Writes \f$\mathrm{svec}(X)\f$ of the symmetric part's lower triangle into out (length
/// \f$n(n+1)/2\f$).
void svec(const Matrix& X, double* out);
Vector svec(const Matrix& X);
/// Inverse of svec: a symmetric n x n matrix.
void smat(const double* in, int n, Matrix& X);
Matrix smat(const Vector& v, int n);

class SecondMomentOperator {
 public:
  virtual ~SecondMomentOperator() = default;
  virtual int n() const = 0;
  virtual int blocks() const = 0;
  /// out[j] = (operator applied to in)[j]; in and out have blocks() matrices n x n.
  virtual void apply(const std::vector<Matrix>& in, std::vector<Matrix>& out) const = 0;

  /// Dimension of the svec form: \f$\mathrm{blocks()} \cdot n(n+1)/2\f$.
  int svec_dimension() const { return blocks() * svec_size(n()); }
  /// y = operator(x) on the stacked svec form (used by Arnoldi). Allocates per call.
  void apply_svec(const double* x, double* y) const;
  /// The dense svec matrix (\f$\mathrm{svec\_dimension()}^2\f$ entries). Default: column by column
  /// through apply_svec; subclasses override with a direct Kronecker construction.
  virtual Matrix to_dense_svec() const;
};

/// \f$T_p(P) = p\,A P A^{\mathsf T} + (1 - p)\,G P G^{\mathsf T}\f$, \f$G = A - B L\f$
/// (docs/theory.md §2.1; the paper's Lemma 6 / eq. (vec_bern_cov_eq) without the noise term).
/// Exact MSS \f$\iff \rho(T_p) < 1\f$.
class BernoulliOperator final : public SecondMomentOperator {
 public:
  /// A and closed_loop are n x n; \f$p \in [0, 1]\f$ (std::invalid_argument otherwise).
  BernoulliOperator(Matrix A, Matrix closed_loop, double p);

  int n() const override { return static_cast<int>(A_.rows()); }
  int blocks() const override { return 1; }
  void apply(const std::vector<Matrix>& in, std::vector<Matrix>& out) const override;
  Matrix to_dense_svec() const override;

  /// \f$T_p(P)\f$ for one symmetric \f$P\f$.
  Matrix apply(const Matrix& P) const;
  const Matrix& A() const { return A_; }
  const Matrix& closed_loop() const { return G_; }
  double p() const { return p_; }
  /// The same pair at another loss probability.
  BernoulliOperator with_p(double p) const { return BernoulliOperator(A_, G_, p); }

 private:
  Matrix A_;
  Matrix G_;
  double p_;
};

/// Dense svec form of \f$P \mapsto F P F^{\mathsf T}\f$ (\f$n(n+1)/2\f$ square), built entrywise in
/// \f$O(n^4)\f$.
Matrix congruence_svec(const Matrix& F);

}  // namespace covop::lyapunov
