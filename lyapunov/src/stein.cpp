// Bartels-Stewart for the one-term Stein equation X = s F X F^T + C (see stein.hpp).
//
// With F = U T U^T (real Schur, Eigen::RealSchur) and Y = U^T X U the equation becomes
// Y = s T Y T^T + C_hat. Partition the columns of T into its diagonal blocks J (1x1 or
// 2x2). Because T^T is lower block triangular,
//     (T Y T^T)(:, J) = T [ Y(:, J) T_JJ^T + Y(:, >J) T(J, >J)^T ],
// so block column J solves  Z - s T Z T_JJ^T = C_hat(:, J) + s T R_J  with
// R_J = Y(:, >J) T(J, >J)^T known from later columns (Kitagawa 1977). That small
// Sylvester-type equation is solved by row blocks I from the bottom: with D = T_JJ,
//     Z_I - s T_II Z_I D^T = E_I + s (sum_{K>I} T_IK Z_K) D^T,
// an (e*d) x (e*d) system, e, d in {1, 2}: (I - s D (x) T_II) vec(Z_I) = vec(rhs).
#include "covop/lyapunov/stein.hpp"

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
  Eigen::VectorXcd lambda(n);
  const std::vector<int> blocks = diagonal_blocks(T_);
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
}

void SteinSchurSolver::solve_in_schur_basis(Matrix& Y) const {
  const int n = this->n();
  COVOP_DEMAND(Y.rows() == n && Y.cols() == n);
  if (n == 0) return;
  const double s = weight_;
  const std::vector<int> blocks = diagonal_blocks(T_);
  const int num_blocks = static_cast<int>(blocks.size()) - 1;
  Eigen::Matrix<double, Eigen::Dynamic, 2> R(n, 2), E(n, 2);

  for (int bj = num_blocks - 1; bj >= 0; --bj) {
    const int j0 = blocks[bj];
    const int d = blocks[bj + 1] - j0;
    const int tail = n - (j0 + d);
    // R_J = Y(:, >J) T(J, >J)^T, then E = C_hat(:, J) + s T R_J.
    if (tail > 0) {
      R.leftCols(d).noalias() = Y.rightCols(tail) * T_.block(j0, j0 + d, d, tail).transpose();
      E.leftCols(d).noalias() = s * (T_ * R.leftCols(d));
      E.leftCols(d) += Y.middleCols(j0, d);
    } else {
      E.leftCols(d) = Y.middleCols(j0, d);
    }
    const auto D = T_.block(j0, j0, d, d);

    // Row blocks from the bottom; Z = Y(:, J) is overwritten in place.
    for (int bi = num_blocks - 1; bi >= 0; --bi) {
      const int i0 = blocks[bi];
      const int e = blocks[bi + 1] - i0;
      const int below = n - (i0 + e);
      // rhs = E_I + s (T(I, >I) Z(>I, :)) D^T
      Eigen::Matrix<double, 2, 2> rhs = Eigen::Matrix<double, 2, 2>::Zero();
      Eigen::Matrix<double, 2, 2> tz = Eigen::Matrix<double, 2, 2>::Zero();
      if (below > 0)
        tz.topLeftCorner(e, d).noalias() =
            T_.block(i0, i0 + e, e, below) * Y.block(i0 + e, j0, below, d);
      rhs.topLeftCorner(e, d) = E.block(i0, 0, e, d) + s * tz.topLeftCorner(e, d) * D.transpose();
      const auto Tii = T_.block(i0, i0, e, e);
      if (e == 1 && d == 1) {
        Y(i0, j0) = rhs(0, 0) / (1.0 - s * Tii(0, 0) * D(0, 0));
        continue;
      }
      // (I - s D (x) T_II) vec(Z_I) = vec(rhs), column-major vec.
      const int size = e * d;
      Eigen::Matrix4d system = Eigen::Matrix4d::Identity();
      Eigen::Vector4d vec_rhs = Eigen::Vector4d::Zero();
      for (int c = 0; c < d; ++c)
        for (int r = 0; r < e; ++r) {
          vec_rhs(c * e + r) = rhs(r, c);
          for (int c2 = 0; c2 < d; ++c2)
            for (int r2 = 0; r2 < e; ++r2)
              system(c * e + r, c2 * e + r2) -= s * D(c, c2) * Tii(r, r2);
        }
      Eigen::Vector4d z = Eigen::Vector4d::Zero();
      z.head(size) = system.topLeftCorner(size, size).partialPivLu().solve(vec_rhs.head(size));
      for (int c = 0; c < d; ++c)
        for (int r = 0; r < e; ++r) Y(i0 + r, j0 + c) = z(c * e + r);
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
