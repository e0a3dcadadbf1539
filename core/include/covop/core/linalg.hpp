#pragma once
/** \file
 * \brief Small dense linear-algebra helpers used for input checks and reports (symmetry,
 * definiteness, norms, spectra, stabilizability, detectability).
 *
 * Every test is relative to the matrices' own scale, with no absolute floor: scaling
 * \f$M\f$ by any \f$c > 0\f$ changes none of the answers of is_symmetric, is_positive_semidefinite
 * and is_positive_definite, and scaling \f$B\f$ (or \f$C\f$) by any \f$c > 0\f$ changes none of
 * is_stabilizable (is_detectable). So \f$Q = 10^{-12} I\f$ and \f$R = 10^{-13}\f$ are judged
 * exactly as \f$Q = I\f$ and \f$R = 1\f$ are. The zero matrix is symmetric and PSD, and not PD.
 * Finite entries (and square shape where eigenvalues are asked for) are preconditions,
 * checked by COVOP_DEMAND: validate user input before calling these.
 */
#include <complex>
#include <vector>

#include "covop/core/tolerances.hpp"
#include "covop/core/types.hpp"

namespace covop {

bool all_finite(const Matrix& M);
/// Square and \f$\max |M_{ij} - M_{ji}| \le \mathtt{kPsdTolerance} \cdot \max |M_{ij}|\f$
/// (relative; the zero matrix is symmetric).
bool is_symmetric(const Matrix& M);
/// Smallest eigenvalue of the symmetric part of M.
double min_symmetric_eigenvalue(const Matrix& M);
/// Symmetric and \f$\lambda_{\min}(M) \ge -\mathtt{kPsdTolerance}\,\|M\|_2\f$ (\f$M = 0\f$ is PSD).
bool is_positive_semidefinite(const Matrix& M);
/// Symmetric, \f$M \ne 0\f$ and
/// \f$\lambda_{\min}(M) > \mathtt{kDefiniteTolerancePerDimension} \cdot n\,\|M\|_2\f$.
bool is_positive_definite(const Matrix& M);

double spectral_norm(const Matrix& M);     ///< largest singular value
double spectral_radius(const Matrix& M);   ///< largest eigenvalue modulus
std::vector<std::complex<double>> eigenvalues(const Matrix& M);

/// PBH test: \f$\mathrm{rank}\,[A - \lambda I,\ B] = n\f$ for every eigenvalue
/// \f$|\lambda| \ge 1 - 10^{-10}\f$ of \f$A\f$
/// (eigenvalues that close inside the unit circle count as marginal). \f$B\f$ is first
/// divided by \f$\|B\|_2\f$ (\f$B = 0\f$ is kept), so the answer does not depend on \f$B\f$'s
/// scale; rank is decided by the smallest singular value of \f$[A - \lambda I,\ B / \|B\|_2]\f$
/// against \f$10^4\,\epsilon\,\max(1, \|[A,\ B / \|B\|_2]\|_2)\f$.
bool is_stabilizable(const Matrix& A, const Matrix& B);
/// \f$(C, A)\f$ detectable \f$\iff\f$ \f$(A^{\mathsf T}, C^{\mathsf T})\f$ stabilizable;
/// independent of \f$C\f$'s scale likewise, so \f$(Q, A)\f$ with \f$Q = 10^{-12} I\f$ is
/// detectable exactly when \f$(I, A)\f$ is.
bool is_detectable(const Matrix& C, const Matrix& A);

/// Data-rate floor: \f$\sum \log_2 |\lambda|\f$ over the eigenvalues of \f$A\f$ with
/// \f$|\lambda| \ge 1\f$ (Nair & Evans 2004; Minero et al. 2009). Bits per channel use.
double data_rate_floor_bits(const Matrix& A);

/// \f$(M + M^{\mathsf T}) / 2\f$.
Matrix symmetrize(const Matrix& M);

namespace internal {

/// B / ||B||_2, or B itself when B = 0 (or empty): the input matrix at unit scale, as
/// the PBH tests see it.
Matrix normalized_input(const Matrix& B);

}  // namespace internal

}  // namespace covop
