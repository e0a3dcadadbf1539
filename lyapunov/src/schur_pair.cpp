// The loop's matrices in the Schur basis of the closed loop (see schur_pair.hpp).
#include "schur_pair.hpp"

#include <numbers>
#include <stdexcept>

namespace covop::lyapunov::internal {

void svec_lower(const Matrix& Y, double* out) {
  const Eigen::Index n = Y.rows();
  for (Eigen::Index j = 0; j < n; ++j) {
    const double* column = Y.data() + j * n;
    *out++ = column[j];
    for (Eigen::Index i = j + 1; i < n; ++i) *out++ = std::numbers::sqrt2 * column[i];
  }
}

SchurPair::SchurPair(const Matrix& A, const Matrix& G) : stein_(G, 1.0) {
  if (A.rows() != A.cols() || G.rows() != A.rows() || G.cols() != A.cols())
    throw std::invalid_argument("SchurPair: A and G must be n x n");
  if (stein_.U().rows() != G.rows())
    throw std::runtime_error("SchurPair: the real Schur decomposition of the closed loop failed");
  A_hat_ = stein_.U().transpose() * A * stein_.U();
  if (stein_.solvable()) stein_.cache_block_solves();
}

void SchurPair::congruences_lower(const Matrix& X, double a, double g, Matrix& Y) const {
  const Eigen::Index n = A_hat_.rows();
  Y.resize(n, n);
  work_.resize(n, n);
  bool written = false;
  if (a != 0.0) {
    work_.noalias() = A_hat_ * X;
    Y.triangularView<Eigen::Lower>() = a * work_ * A_hat_.transpose();
    written = true;
    ++congruences_;
  }
  if (g != 0.0) {
    // T is quasi-upper-triangular: its upper triangle times X (a triangular product, half
    // the flops of a GEMM), then the subdiagonal entries of its 2 x 2 blocks.
    const Matrix& T = stein_.T();
    work_.noalias() = T.triangularView<Eigen::Upper>() * X;
    for (Eigen::Index i = 0; i + 1 < n; ++i)
      if (T(i + 1, i) != 0.0) work_.row(i + 1) += T(i + 1, i) * X.row(i);
    if (written)
      Y.triangularView<Eigen::Lower>() += g * work_ * T.transpose();
    else
      Y.triangularView<Eigen::Lower>() = g * work_ * T.transpose();
    written = true;
    ++congruences_;
  }
  if (!written) Y.triangularView<Eigen::Lower>().setZero();
}

void SchurPair::stein_solve(Matrix& Y) const {
  stein_.solve_symmetric_in_schur_basis(Y);
  ++stein_solves_;
}

}  // namespace covop::lyapunov::internal
