// Bartels-Stewart for the one-term Stein equation X = s F X F^T + C (see stein.hpp).
//
// With F = U T U^T (real Schur, Eigen::RealSchur) and Y = U^T X U the equation becomes
// Y = s T Y T^T + C_hat, a special case (A = B = T) of the Sylvester-Stein equation
//     X - s A X B^T = F,     A (m x m), B (k x k) quasi-upper-triangular,
// here always diagonal blocks of T that start and end on diagonal-block boundaries.
//
// Recursive blocking (Jonsson & Kagstrom 2002, RECSY). For T = [T11 T12; 0 T22]:
//     Y22 - s T22 Y22 T22^T = C22,
//     Y12 - s T11 Y12 T22^T = C12 + s T12 Y22 T22^T,
//     Y21 - s T22 Y21 T11^T = C21 + s T22 Y22 T12^T          (Y21 = Y12^T if C = C^T),
//     Y11 - s T11 Y11 T11^T = C11 + s [(T11 Y12 + T12 Y22) T12^T + T12 Y21 T11^T];
// for symmetric C the last coupling is s (H T12^T + T12 H^T), H = T11 Y12 + T12 Y22 / 2,
// a symmetric rank-2k update. The Sylvester-Stein equation splits the larger of A, B:
//     B = [B11 B12; 0 B22]:  X2 - s A X2 B22^T = F2,  X1 - s A X1 B11^T = F1 + s A X2 B12^T;
//     A = [A11 A12; 0 A22]:  X2 - s A22 X2 B^T = F2,  X1 - s A11 X1 B^T = F1 + s A12 X2 B^T.
//
// Base case (both sizes <= kBaseSize): Kitagawa's (1977) column recurrence. Because B^T
// is lower block triangular, block column J of X solves
//     Z - s A Z D^T = F(:, J) + s A R_J,   D = B_JJ,   R_J = X(:, >J) B(J, >J)^T,
// by row blocks I from the bottom:
//     Z_I - s A_II Z_I D^T = E_I + s (sum_{K>I} A_IK Z_K) D^T,
// an (e*d) x (e*d) system, e, d in {1, 2}: (I - s D (x) A_II) vec(Z_I) = vec(rhs).
#include "covop/lyapunov/stein.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <stdexcept>
#include <vector>

#include <Eigen/Eigenvalues>

#include "covop/core/errors.hpp"

namespace covop::lyapunov {
namespace {

/// Start index of each diagonal block of the quasi-triangular T, plus n at the end.
std::vector<int> diagonal_blocks(const Matrix& T) {
  std::vector<int> starts;
  const int n = static_cast<int>(T.rows());
  for (int i = 0; i < n;) {
    starts.push_back(i);
    i += (i + 1 < n && T(i + 1, i) != 0.0) ? 2 : 1;
  }
  starts.push_back(n);
  return starts;
}

/// Blocks up to this size use the column recurrence; larger ones are split. Small
/// enough that the recurrence's level-2 work is a minor share, large enough that the
/// products of the splits are efficient GEMMs (measured: 16..32 are within noise).
constexpr int kBaseSize = 24;

using MatrixView = Eigen::Map<Matrix, 0, Eigen::OuterStride<>>;

}  // namespace

SteinSchurSolver::SteinSchurSolver(const Matrix& F, double weight) : weight_(weight) {
  if (F.rows() != F.cols()) throw std::invalid_argument("SteinSchurSolver: F must be square");
  if (!std::isfinite(weight) || weight < 0)
    throw std::invalid_argument("SteinSchurSolver: weight must be non-negative and finite");
  const int n = static_cast<int>(F.rows());
  if (n == 0) return;
  Eigen::RealSchur<Matrix> schur(F, /*computeU=*/true);
  if (schur.info() != Eigen::Success) {
    solvable_ = false;
    return;
  }
  T_ = schur.matrixT();
  U_ = schur.matrixU();
  // Zero the round-off below the quasi-triangular structure so block detection is exact.
  for (int j = 0; j < n; ++j)
    for (int i = j + 2; i < n; ++i) T_(i, j) = 0.0;

  // Unique solvability: s * lambda_i * lambda_j != 1. The margin 1e3 eps covers the
  // eigenvalue round-off of a backward-stable Schur decomposition of a modest matrix.
  blocks_ = diagonal_blocks(T_);
  const std::vector<int>& blocks = blocks_;
  for (std::size_t b = 0; b + 1 < blocks_.size(); ++b)
    if (blocks_[b + 1] - blocks_[b] == 2) subdiagonal_.push_back(blocks_[b]);
  work_r_.resize(n, 2);
  work_e_.resize(n, 2);
  work_tz_.resize(n, 2);
  Eigen::VectorXcd lambda(n);
  for (std::size_t b = 0; b + 1 < blocks.size(); ++b) {
    const int i = blocks[b];
    if (blocks[b + 1] - i == 1) {
      lambda(i) = T_(i, i);
    } else {
      const double half_trace = 0.5 * (T_(i, i) + T_(i + 1, i + 1));
      const double det = T_(i, i) * T_(i + 1, i + 1) - T_(i, i + 1) * T_(i + 1, i);
      const std::complex<double> root = std::sqrt(std::complex<double>(half_trace * half_trace - det));
      lambda(i) = half_trace + root;
      lambda(i + 1) = half_trace - root;
    }
  }
  constexpr double kSingularMargin = 1e3 * 2.220446049250313e-16;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j)
      if (std::abs(1.0 - weight_ * lambda(i) * lambda(j)) <=
          kSingularMargin * std::max(1.0, weight_ * std::abs(lambda(i) * lambda(j))))
        solvable_ = false;
  // Cache the small inverses of every (row block, column block) pair that involves a
  // 2x2 block, so repeated solves (GMRES) do no factorizations; skip for huge n.
  const int num_blocks = static_cast<int>(blocks_.size()) - 1;
  constexpr int kMaxCachedBlocks = 400;
  if (solvable_ && num_blocks <= kMaxCachedBlocks) {
    pair_inverses_.resize(static_cast<std::size_t>(num_blocks) * num_blocks);
    for (int bi = 0; bi < num_blocks; ++bi)
      for (int bj = 0; bj < num_blocks; ++bj)
        if (blocks_[bi + 1] - blocks_[bi] == 2 || blocks_[bj + 1] - blocks_[bj] == 2)
          pair_inverses_[bi * num_blocks + bj] = pair_inverse(bi, bj);
  }
}

Eigen::Matrix4d SteinSchurSolver::pair_inverse(int bi, int bj) const {
  // (I - s D (x) T_II)^{-1} for row block I, column block J (column-major vec).
  const int i0 = blocks_[bi], e = blocks_[bi + 1] - i0;
  const int j0 = blocks_[bj], d = blocks_[bj + 1] - j0;
  const int size = e * d;
  Eigen::Matrix4d system = Eigen::Matrix4d::Identity();
  for (int c = 0; c < d; ++c)
    for (int r = 0; r < e; ++r)
      for (int c2 = 0; c2 < d; ++c2)
        for (int r2 = 0; r2 < e; ++r2)
          system(c * e + r, c2 * e + r2) -= weight_ * T_(j0 + c, j0 + c2) * T_(i0 + r, i0 + r2);
  Eigen::Matrix4d inverse = Eigen::Matrix4d::Zero();
  inverse.topLeftCorner(size, size) = system.topLeftCorner(size, size).inverse();
  return inverse;
}

void SteinSchurSolver::solve_in_schur_basis(Matrix& Y) const {
  const int n = this->n();
  COVOP_DEMAND(Y.rows() == n && Y.cols() == n);
  if (n == 0) return;
  const double s = weight_;
  const int num_blocks = static_cast<int>(blocks_.size()) - 1;
  const bool cached = !pair_inverses_.empty();
  Eigen::Matrix<double, Eigen::Dynamic, 2>& R = work_r_;
  Eigen::Matrix<double, Eigen::Dynamic, 2>& E = work_e_;
  Eigen::Matrix<double, Eigen::Dynamic, 2>& TZ = work_tz_;

  for (int bj = num_blocks - 1; bj >= 0; --bj) {
    const int j0 = blocks_[bj];
    const int d = blocks_[bj + 1] - j0;
    const int tail = n - (j0 + d);
    // R_J = Y(:, >J) T(J, >J)^T, then E = C_hat(:, J) + s T R_J.
    E.leftCols(d) = Y.middleCols(j0, d);
    if (tail > 0) {
      R.leftCols(d).noalias() = Y.rightCols(tail) * T_.block(j0, j0 + d, d, tail).transpose();
      // T is upper triangular plus the subdiagonal entries of its 2x2 blocks.
      R.leftCols(d) *= s;
      E.leftCols(d).noalias() += T_.triangularView<Eigen::Upper>() * R.leftCols(d);
      for (int i : subdiagonal_)
        E.row(i + 1).head(d) += T_(i + 1, i) * R.row(i).head(d);
    }
    const auto D = T_.block(j0, j0, d, d);

    // Row blocks from the bottom. TZ accumulates T(I, >I) Z(>I, :) column-wise (axpy
    // on contiguous columns of T), so each row block costs O(size of the block).
    TZ.leftCols(d).setZero();
    for (int bi = num_blocks - 1; bi >= 0; --bi) {
      const int i0 = blocks_[bi];
      const int e = blocks_[bi + 1] - i0;
      Eigen::Matrix<double, 2, 2> rhs;
      rhs.topLeftCorner(e, d) = E.block(i0, 0, e, d);
      rhs.topLeftCorner(e, d).noalias() += s * TZ.block(i0, 0, e, d) * D.transpose();
      if (e == 1 && d == 1) {
        Y(i0, j0) = rhs(0, 0) / (1.0 - s * T_(i0, i0) * D(0, 0));
      } else {
        const Eigen::Matrix4d inverse = cached ? pair_inverses_[bi * num_blocks + bj]
                                               : pair_inverse(bi, bj);
        Eigen::Vector4d vec_rhs = Eigen::Vector4d::Zero();
        for (int c = 0; c < d; ++c)
          for (int r = 0; r < e; ++r) vec_rhs(c * e + r) = rhs(r, c);
        const Eigen::Vector4d z = inverse * vec_rhs;
        for (int c = 0; c < d; ++c)
          for (int r = 0; r < e; ++r) Y(i0 + r, j0 + c) = z(c * e + r);
      }
      if (i0 > 0)
        TZ.topRows(i0).leftCols(d).noalias() += T_.block(0, i0, i0, e) * Y.block(i0, j0, e, d);
    }
  }
}

Matrix SteinSchurSolver::solve(const Matrix& C) const {
  if (C.rows() != n() || C.cols() != n())
    throw std::invalid_argument("SteinSchurSolver::solve: C must be n x n");
  Matrix Y = U_.transpose() * C * U_;
  solve_in_schur_basis(Y);
  return U_ * Y * U_.transpose();
}

SteinSolution solve_stein(const Matrix& F, const Matrix& C, double weight) {
  if (F.rows() != F.cols()) throw std::invalid_argument("solve_stein: F must be square");
  if (C.rows() != F.rows() || C.cols() != F.cols())
    throw std::invalid_argument("solve_stein: C must have the shape of F");
  const auto start = std::chrono::steady_clock::now();
  SteinSolution result;
  result.summary.method_requested = "bartels-stewart";
  result.summary.method_used = "bartels-stewart";
  SteinSchurSolver solver(F, weight);
  if (!solver.solvable()) {
    result.summary.termination = Termination::kNoSolution;
    result.summary.message = "s * lambda_i(F) * lambda_j(F) = 1 for some pair: no unique solution";
  } else {
    result.X = solver.solve(C);
    const Matrix residual = result.X - weight * F * result.X * F.transpose() - C;
    const double scale = result.X.norm();
    result.summary.iterations = 1;
    result.summary.relative_residual = scale > 0 ? residual.norm() / scale : residual.norm();
    const bool finite = result.X.allFinite();
    result.summary.termination = finite ? Termination::kConverged : Termination::kNumericalFailure;
    if (!finite) result.summary.message = "non-finite solution";
  }
  result.summary.seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

}  // namespace covop::lyapunov
