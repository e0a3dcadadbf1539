#pragma once
// Internal to the lyapunov library: the exact solve X - L(X) = C of the collapsed i.i.d.
// operator (jump.hpp: IidJumpOperator) by one Stein solve of the mean and a Woodbury
// system, and the Spectra product of its critical-value pencil (jump.cpp).
#include <vector>

#include <Eigen/LU>

#include "covop/core/types.hpp"
#include "covop/lyapunov/jump.hpp"
#include "covop/lyapunov/stability.hpp"
#include "covop/lyapunov/stein.hpp"
#include "schur_pair.hpp"

namespace covop::lyapunov::internal {

/// X = L(X) + C for L = Fm X Fm^T + sum_i pi_i U_i (V_i^T X V_i) U_i^T. With S the Stein
/// solution map of Fm (S(Y) = Fm S(Y) Fm^T + Y) and Z_i = V_i^T X V_i (symmetric r_i x r_i),
///     X = S(C) + sum_i pi_i S(U_i Z_i U_i^T),
/// and the Z_i solve the small linear system Z_j = V_j^T X V_j. The solutions
/// S(U_i E_ab U_i^T) for the symmetric basis E_ab are computed once (low_rank() Stein
/// solves); each solve then costs one Stein solve and O(N^2 low_rank()). Requires rho(Fm) < 1
/// (implied by rho(L) < 1, since L - Fm (.) Fm^T is a positive map): ok() is false otherwise,
/// or when the small system is singular.
class IidResolvent {
 public:
  explicit IidResolvent(const IidJumpOperator& op);
  bool ok() const { return ok_; }
  /// X with X - L(X) = C (C symmetric N x N).
  Matrix solve(const Matrix& C) const;
  int stein_solves() const { return stein_solves_; }

 private:
  struct Unknown {
    int term, a, b;  ///< Z_term[a][b], a <= b
  };
  const IidJumpOperator& op_;
  SteinSchurSolver stein_;
  std::vector<Unknown> unknowns_;
  std::vector<Matrix> basis_;  ///< S(U_i E_ab U_i^T), one per unknown
  Eigen::PartialPivLU<Matrix> system_;
  bool ok_ = false;
  mutable int stein_solves_ = 0;
};

/// The collapsed operator in the real Schur basis of its mean Fm = Q T Q^T, on svec, in
/// Spectra's operator concept: X^ -> T X^ T^T + sum_i pi_i U^_i (V^_i^T X^ V^_i) U^_i^T with
/// U^_i = Q^T U_i, V^_i = Q^T V_i (the basis change is an isometry that keeps the PSD cone,
/// so the spectrum and the cone brackets are the operator's). The triangular congruence runs
/// on SchurPair's kernels (AVX2/FMA where available).
class IidSchurProduct {
 public:
  using Scalar = double;
  explicit IidSchurProduct(const IidJumpOperator& op);
  Eigen::Index rows() const { return svec_size(pair_.n()); }
  Eigen::Index cols() const { return rows(); }
  int n() const { return pair_.n(); }
  int blocks() const { return 1; }
  void perform_op(const double* x, double* y) const;
  /// The Schur basis Q (X^ = Q^T X Q).
  const Matrix& basis() const { return pair_.U(); }
  mutable long applications = 0;

 private:
  SchurPair pair_;
  struct Term {
    double weight;
    Matrix U, V;
  };
  std::vector<Term> terms_;
  mutable Matrix X_, Y_, Z_, W_;
};

/// The collapsed pencil of an affine i.i.d. family, L(t) = sum_i pi_i(t) F_i (.) F_i^T with
/// pi(t) = (1 - t) pi0 + t pi1: the product X -> (I - L(0))^{-1} (L(1) - L(0)) X on svec, in
/// the real Schur basis of the mean Fm0 = Q T Q^T of L(0), in Spectra's operator concept.
/// Its eigenvalues mu are the roots t = 1/mu. Since sum_i (pi1_i - pi0_i) = 0,
///     L(1) - L(0) = Fm0 X dF^T + dF X Fm0^T + sum_i dpi_i D_i X D_i^T,
/// dF = Fm1 - Fm0 and D_i = F_i - Fm0 low rank: O(N^2 r) per application; the resolvent is
/// IidResolvent's Woodbury system with the Stein solve in the Schur basis (no basis change).
class IidPencilSchurProduct {
 public:
  using Scalar = double;
  IidPencilSchurProduct(const std::vector<Matrix>& F, const Vector& pi0, const Vector& pi1);
  /// False when Fm0's Stein equation is singular or the Woodbury system is.
  bool ok() const { return ok_; }
  Eigen::Index rows() const { return svec_size(N_); }
  Eigen::Index cols() const { return rows(); }
  void perform_op(const double* x, double* y) const;
  /// The Schur basis Q (X^ = Q^T X Q).
  const Matrix& basis() const { return stein_.U(); }
  int stein_solves() const { return stein_solves_; }
  mutable long applications = 0;

 private:
  struct Term {
    double weight;
    Matrix U, V;  ///< in the Schur basis
  };
  struct Unknown {
    int term, a, b;
  };
  int N_;
  SteinSchurSolver stein_;
  std::vector<Term> zero_terms_, change_terms_;
  Matrix dF_left_, dF_right_;  ///< dF^ = left right^T (Schur basis)
  std::vector<Unknown> unknowns_;
  std::vector<Matrix> basis_;  ///< S^(U^_i E_ab U^_i^T)
  Eigen::PartialPivLU<Matrix> system_;
  bool ok_ = false;
  mutable int stein_solves_ = 0;
  mutable Matrix X_, Y_, W_, Z_;
};

/// rho of the collapsed operator by Arnoldi on IidSchurProduct, started from `start` (a
/// symmetric N x N matrix in the original basis, e.g. the Perron vector of a nearby t) when
/// given; `perron` (optional) receives the Perron vector in the original basis. Falls back to
/// spectral_radius() when the run does not converge to an accurate eigenpair.
SpectralRadius iid_spectral_radius(const IidJumpOperator& op, const SpectralRadiusOptions& options,
                                   const Matrix* start, Matrix* perron);

}  // namespace covop::lyapunov::internal
