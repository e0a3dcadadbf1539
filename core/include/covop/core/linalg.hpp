#pragma once
// Small dense linear-algebra helpers used for input checks and reports.
// Tolerances are relative to the matrix scale: kPsdTolerance * max(1, ||M||_2).
// Finite entries (and square shape where eigenvalues are asked for) are preconditions,
// checked by COVOP_DEMAND: validate user input before calling these.
#include <complex>
#include <vector>

#include "covop/core/types.hpp"

namespace covop {

/// Headroom for eigenvalue round-off in PSD/PD tests: a symmetric eigensolve is
/// backward stable with error of order n * eps * ||M||; 1e3 * eps covers n up to ~1000.
inline constexpr double kPsdTolerance = 1e3 * 2.220446049250313e-16;

bool all_finite(const Matrix& M);
/// Symmetric within kPsdTolerance * max(1, max|M_ij|).
bool is_symmetric(const Matrix& M);
/// Smallest eigenvalue of the symmetric part of M.
double min_symmetric_eigenvalue(const Matrix& M);
/// Symmetric and min eigenvalue >= -kPsdTolerance * max(1, ||M||_2).
bool is_positive_semidefinite(const Matrix& M);
/// Symmetric and min eigenvalue > kPsdTolerance * max(1, ||M||_2).
bool is_positive_definite(const Matrix& M);

double spectral_norm(const Matrix& M);     ///< largest singular value
double spectral_radius(const Matrix& M);   ///< largest eigenvalue modulus
std::vector<std::complex<double>> eigenvalues(const Matrix& M);

/// PBH test: rank [A - lambda I, B] = n for every eigenvalue |lambda| >= 1 of A.
/// Rank is decided by the smallest singular value against 1e4 * eps * scale.
bool is_stabilizable(const Matrix& A, const Matrix& B);
/// (C, A) detectable  <=>  (A^T, C^T) stabilizable.
bool is_detectable(const Matrix& C, const Matrix& A);

/// Data-rate floor: sum of log2|lambda| over the eigenvalues of A with |lambda| >= 1
/// (Nair & Evans 2004; Minero et al. 2009). Bits per channel use.
double data_rate_floor_bits(const Matrix& A);

/// (M + M^T) / 2.
Matrix symmetrize(const Matrix& M);

}  // namespace covop
