// The loop's matrices in the Schur basis of the closed loop (see schur_pair.hpp).
#include "schur_pair.hpp"

#include <atomic>
#include <cstdlib>
#include <numbers>
#include <stdexcept>

#include "simd_gemm.hpp"

namespace covop::lyapunov::internal {

namespace simd {
namespace {
bool supported() {
#if defined(COVOP_SIMD_GEMM) && (defined(__GNUC__) || defined(__clang__))
  return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
#else
  return false;
#endif
}
std::atomic<bool>& flag() {
  static std::atomic<bool> on{supported() && std::getenv("COVOP_NO_SIMD") == nullptr};
  return on;
}
}  // namespace

bool enabled() { return flag().load(std::memory_order_relaxed); }

bool set_enabled(bool on) { return flag().exchange(on && supported()); }
}  // namespace simd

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

void SchurPair::congruences_lower_simd(const Matrix& X, double a, double g, Matrix& Y) const {
  const int n = this->n(), N = simd::padded(n);
  if (A_pad_.rows() != N) {
    A_pad_ = Matrix::Zero(N, N);
    T_pad_ = Matrix::Zero(N, N);
    X_pad_ = Matrix::Zero(N, N);
    W_pad_.resize(N, N);
    Y_pad_ = Matrix::Zero(N, N);
    A_pad_.topLeftCorner(n, n) = A_hat_;
    T_pad_.topLeftCorner(n, n) = stein_.T();
  }
  // The padding of X, A_pad and T_pad is zero, so W and Y are zero outside n x n.
  X_pad_.topLeftCorner(n, n) = X;
  bool written = false;
  if (a != 0.0) {
    simd::gemm_nn(N, A_pad_.data(), X_pad_.data(), W_pad_.data());
    simd::gemm_nt_lower(N, a, W_pad_.data(), A_pad_.data(), Y_pad_.data(), false);
    written = true;
    ++congruences_;
  }
  if (g != 0.0) {
    simd::gemm_nn(N, T_pad_.data(), X_pad_.data(), W_pad_.data(), /*quasi_upper=*/true);
    simd::gemm_nt_lower(N, g, W_pad_.data(), T_pad_.data(), Y_pad_.data(), written, /*quasi_upper=*/true);
    written = true;
    ++congruences_;
  }
  Y.resize(n, n);
  if (written)
    Y.triangularView<Eigen::Lower>() = Y_pad_.topLeftCorner(n, n);
  else
    Y.triangularView<Eigen::Lower>().setZero();
}

void SchurPair::congruences_lower(const Matrix& X, double a, double g, Matrix& Y) const {
  if (simd::enabled()) return congruences_lower_simd(X, a, g, Y);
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
