#pragma once
// Small dense linear-algebra helpers used for input checks and reports.
// Every test is relative to the matrices' own scale, with no absolute floor: scaling
// M by any c > 0 changes none of the answers of is_symmetric, is_positive_semidefinite
// and is_positive_definite, and scaling B (or C) by any c > 0 changes none of
// is_stabilizable (is_detectable). So Q = 1e-12 I and R = 1e-13 are judged exactly
// as Q = I and R = 1 are. The zero matrix is symmetric and PSD, and not PD.
// Finite entries (and square shape where eigenvalues are asked for) are preconditions,
// checked by COVOP_DEMAND: validate user input before calling these.
#include <complex>
#include <vector>

#include "covop/core/types.hpp"

namespace covop {

/// Headroom for eigenvalue round-off in PSD tests (and the symmetry test): a symmetric
/// eigensolve is backward stable with error of order n * eps * ||M||_2; 1e3 * eps covers
/// n up to ~1000, so a computed eigenvalue above -kPsdTolerance * ||M||_2 may well be an
/// exact 0 (a rank-deficient covariance) and is accepted.
inline constexpr double kPsdTolerance = 1e3 * 2.220446049250313e-16;
/// PD test per dimension: every eigenvalue of a symmetric M is computed to within about
/// n * eps * ||M||_2, so a computed smallest eigenvalue above 10 n eps ||M||_2 is positive
/// in M itself, not a round-off artifact of a singular M. It accepts condition numbers
/// up to 1 / (10 n eps) (2.2e14 for n = 2; SLICOT's Riccati solvers refuse R only below
/// reciprocal condition eps), where kPsdTolerance would stop at 4.5e12.
inline constexpr double kDefiniteTolerancePerDimension = 10 * 2.220446049250313e-16;

bool all_finite(const Matrix& M);
/// Square and max|M_ij - M_ji| <= kPsdTolerance * max|M_ij| (relative; the zero matrix
/// is symmetric).
bool is_symmetric(const Matrix& M);
/// Smallest eigenvalue of the symmetric part of M.
double min_symmetric_eigenvalue(const Matrix& M);
/// Symmetric and min eigenvalue >= -kPsdTolerance * ||M||_2 (M = 0 is PSD).
bool is_positive_semidefinite(const Matrix& M);
/// Symmetric, M != 0 and min eigenvalue > kDefiniteTolerancePerDimension * n * ||M||_2.
bool is_positive_definite(const Matrix& M);

double spectral_norm(const Matrix& M);     ///< largest singular value
double spectral_radius(const Matrix& M);   ///< largest eigenvalue modulus
std::vector<std::complex<double>> eigenvalues(const Matrix& M);

/// PBH test: rank [A - lambda I, B] = n for every eigenvalue |lambda| >= 1 - 1e-10 of A
/// (eigenvalues that close inside the unit circle count as marginal). B is first
/// divided by ||B||_2 (B = 0 is kept), so the answer does not depend on B's scale; rank
/// is decided by the smallest singular value of [A - lambda I, B / ||B||_2] against
/// 1e4 * eps * max(1, ||[A, B / ||B||_2]||_2).
bool is_stabilizable(const Matrix& A, const Matrix& B);
/// (C, A) detectable  <=>  (A^T, C^T) stabilizable; independent of C's scale likewise,
/// so (Q, A) with Q = 1e-12 I is detectable exactly when (I, A) is.
bool is_detectable(const Matrix& C, const Matrix& A);

/// Data-rate floor: sum of log2|lambda| over the eigenvalues of A with |lambda| >= 1
/// (Nair & Evans 2004; Minero et al. 2009). Bits per channel use.
double data_rate_floor_bits(const Matrix& A);

/// (M + M^T) / 2.
Matrix symmetrize(const Matrix& M);

namespace internal {

/// Eigenvalues with |lambda| >= 1 - kMarginalMargin are the ones the PBH tests check:
/// a computed |lambda| = 1 - 1e-12 may well be an exact 1.
inline constexpr double kMarginalMargin = 1e-10;

/// B / ||B||_2, or B itself when B = 0 (or empty): the input matrix at unit scale, as
/// the PBH tests see it.
Matrix normalized_input(const Matrix& B);

}  // namespace internal

}  // namespace covop
