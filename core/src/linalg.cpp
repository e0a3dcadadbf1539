#include "covop/core/linalg.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "covop/core/errors.hpp"

namespace covop {
namespace {

/// Extreme eigenvalues of the symmetric part, from one eigenvalue-only solve (for a
/// symmetric matrix ||M||_2 = max |lambda|, so no SVD is needed for the scale).
std::pair<double, double> symmetric_extremes(const Matrix& M) {
  COVOP_DEMAND(M.rows() == M.cols() && M.size() > 0);
  COVOP_DEMAND(all_finite(M));
  Eigen::SelfAdjointEigenSolver<Matrix> solver(symmetrize(M), Eigen::EigenvaluesOnly);
  COVOP_DEMAND(solver.info() == Eigen::Success);
  return {solver.eigenvalues().minCoeff(), solver.eigenvalues().cwiseAbs().maxCoeff()};
}

}  // namespace

bool all_finite(const Matrix& M) { return M.allFinite(); }

bool is_symmetric(const Matrix& M) {
  if (M.rows() != M.cols()) return false;
  if (M.size() == 0) return true;
  if (!all_finite(M)) return false;
  // Relative to the largest entry, with no floor: 1e-13 * [[1, 1], [0, 1]] is as
  // unsymmetric as [[1, 1], [0, 1]]. The zero matrix passes (0 <= 0).
  const double scale = M.cwiseAbs().maxCoeff();
  return (M - M.transpose()).cwiseAbs().maxCoeff() <= kPsdTolerance * scale;
}

double min_symmetric_eigenvalue(const Matrix& M) {
  COVOP_DEMAND(M.rows() == M.cols() && M.size() > 0);
  COVOP_DEMAND(all_finite(M));
  Eigen::SelfAdjointEigenSolver<Matrix> solver(symmetrize(M), Eigen::EigenvaluesOnly);
  COVOP_DEMAND(solver.info() == Eigen::Success);
  return solver.eigenvalues().minCoeff();  // sorted ascending, but minCoeff says what we mean
}

bool is_positive_semidefinite(const Matrix& M) {
  if (M.size() == 0 || !is_symmetric(M)) return false;
  if (M.isZero(0.0)) return true;  // exactly zero: PSD at any tolerance
  const auto [smallest, norm] = symmetric_extremes(M);
  return smallest >= -kPsdTolerance * norm;
}

bool is_positive_definite(const Matrix& M) {
  if (M.size() == 0 || !is_symmetric(M)) return false;
  if (M.isZero(0.0)) return false;  // exactly zero: never definite, whatever the scale
  const auto [smallest, norm] = symmetric_extremes(M);
  return smallest > kDefiniteTolerancePerDimension * static_cast<double>(M.rows()) * norm;
}

double spectral_norm(const Matrix& M) {
  if (M.size() == 0) return 0.0;
  COVOP_DEMAND(all_finite(M));
  // Divide-and-conquer SVD (values only): accurate and O(n^3) with a small constant;
  // Eigen switches to Jacobi below 16 columns.
  Eigen::BDCSVD<Matrix> svd(M);
  return svd.singularValues()(0);
}

std::vector<std::complex<double>> eigenvalues(const Matrix& M) {
  COVOP_DEMAND(M.rows() == M.cols());
  COVOP_DEMAND(all_finite(M));
  if (M.size() == 0) return {};
  Eigen::EigenSolver<Matrix> solver(M, /*computeEigenvectors=*/false);
  COVOP_DEMAND(solver.info() == Eigen::Success);
  const ComplexVector& values = solver.eigenvalues();
  return {values.data(), values.data() + values.size()};
}

double spectral_radius(const Matrix& M) {
  COVOP_DEMAND(M.rows() == M.cols());
  if (M.size() == 0) return 0.0;
  if (M.size() == 1) return std::abs(M(0, 0));  // exact; skips the eigensolver
  double radius = 0.0;
  for (const auto& lambda : eigenvalues(M)) radius = std::max(radius, std::abs(lambda));
  return radius;
}

bool is_stabilizable(const Matrix& A, const Matrix& B) {
  COVOP_DEMAND(A.rows() == A.cols());
  COVOP_DEMAND(B.rows() == A.rows());
  const Eigen::Index n = A.rows();
  const Eigen::Index m = B.cols();
  if (n == 0) return true;

  Matrix AB(n, n + m);
  AB << A, internal::normalized_input(B);
  const double threshold = internal::kPbhRankTolerance * std::max(1.0, spectral_norm(AB));

  // B of full row rank (an LQR weight Q = I in the detectability test, say): every
  // [A - lambda I, B] has full row rank, one SVD instead of one per eigenvalue.
  if (m >= n) {
    const Eigen::BDCSVD<Matrix> svd(AB.rightCols(m));
    if (svd.singularValues()(n - 1) > threshold) return true;
  }
  // Popov-Belevitch-Hautus: (A, B) is stabilizable iff [A - lambda I, B] has full row
  // rank n for every eigenvalue lambda of A outside the open unit disc. A conjugate pair
  // is tested once ([A - conj(lambda) I, B] is the conjugate matrix, with the same
  // singular values), a real eigenvalue in real arithmetic (about 4x cheaper).
  ComplexMatrix pencil = AB.cast<std::complex<double>>();
  Matrix real_pencil = AB;
  for (const auto& lambda : eigenvalues(A)) {
    if (std::abs(lambda) < 1.0 - internal::kMarginalMargin) continue;
    if (lambda.imag() < 0.0) continue;
    double smallest;
    if (lambda.imag() == 0.0) {
      real_pencil.leftCols(n) = A;
      real_pencil.leftCols(n).diagonal().array() -= lambda.real();
      smallest = Eigen::BDCSVD<Matrix>(real_pencil).singularValues()(n - 1);
    } else {
      pencil.leftCols(n) = A.cast<std::complex<double>>();
      pencil.leftCols(n).diagonal().array() -= lambda;
      // n x (n + m) with n <= n + m: the n singular values decide the row rank.
      smallest = Eigen::BDCSVD<ComplexMatrix>(pencil).singularValues()(n - 1);
    }
    if (smallest <= threshold) return false;
  }
  return true;
}

bool is_detectable(const Matrix& C, const Matrix& A) {
  COVOP_DEMAND(C.cols() == A.rows());
  return is_stabilizable(A.transpose(), C.transpose());
}

double data_rate_floor_bits(const Matrix& A) {
  double bits = 0.0;
  for (const auto& lambda : eigenvalues(A)) {
    // |lambda| <= 1 contributes log2|lambda| <= 0, which the floor does not count.
    const double modulus = std::abs(lambda);
    if (modulus > 1.0) bits += std::log2(modulus);
  }
  return bits;
}

Matrix symmetrize(const Matrix& M) {
  COVOP_DEMAND(M.rows() == M.cols());
  return 0.5 * (M + M.transpose());
}

namespace internal {

Matrix normalized_input(const Matrix& B) {
  if (B.size() == 0) return B;
  const double norm = spectral_norm(B);
  return norm > 0 ? Matrix(B / norm) : B;
}

}  // namespace internal

}  // namespace covop
