#pragma once
// One-term Stein (discrete Lyapunov) equation, python-control's dlyap form:
//     X = s F X F^T + C,       s > 0 a scalar weight (default 1).
// Unique solution iff s * lambda_i(F) * lambda_j(F) != 1 for all i, j; it is
// symmetric when C is, and PSD when C is PSD and sqrt(s) F is Schur.
// Method: Bartels-Stewart (Bartels & Stewart 1972; Kitagawa 1977) on the real Schur
// form F = U T U^T (T quasi-upper-triangular, 1x1 and 2x2 blocks): with Y = U^T X U,
// Y = s T Y T^T + U^T C U is solved block column by block column from the last,
// each step a quasi-triangular solve of size n (or 2n for a 2x2 block).
// Cost: one real Schur decomposition (~25 n^3 flops) per factorization, then
// ~3 n^3 flops per right-hand side in the Schur basis plus 8 n^3 for the two basis changes.
#include <vector>

#include "covop/core/summary.hpp"
#include "covop/core/types.hpp"

namespace covop::lyapunov {

/// A real Schur factorization of F reused across right-hand sides.
class SteinSchurSolver {
 public:
  /// Factorizes F (n x n, finite). Throws std::invalid_argument on a non-square F.
  explicit SteinSchurSolver(const Matrix& F, double weight = 1.0);

  int n() const { return static_cast<int>(T_.rows()); }
  double weight() const { return weight_; }
  /// Orthogonal U and quasi-triangular T with F = U T U^T.
  const Matrix& U() const { return U_; }
  const Matrix& T() const { return T_; }
  /// False when s * lambda_i * lambda_j = 1 (numerically) for some pair: no unique solution.
  bool solvable() const { return solvable_; }

  /// X = s F X F^T + C in the original basis.
  Matrix solve(const Matrix& C) const;
  /// In the Schur basis: on entry Y holds the right-hand side C_hat, on exit the
  /// solution of Y = s T Y T^T + C_hat. Uses preallocated n x 2 workspaces: no
  /// allocation, and not safe to call concurrently on one solver object.
  void solve_in_schur_basis(Matrix& Y) const;

 private:
  Eigen::Matrix4d pair_inverse(int row_block, int column_block) const;

  Matrix U_;
  Matrix T_;
  double weight_;
  bool solvable_ = true;
  std::vector<int> blocks_;       ///< start of each diagonal block of T, then n
  std::vector<int> subdiagonal_;  ///< i with T(i+1, i) != 0 (the 2x2 blocks)
  std::vector<Eigen::Matrix4d, Eigen::aligned_allocator<Eigen::Matrix4d>> pair_inverses_;
  mutable Eigen::Matrix<double, Eigen::Dynamic, 2> work_r_, work_e_, work_tz_;
};

struct SteinSolution {
  Matrix X;
  /// relative_residual = ||X - s F X F^T - C||_F / ||X||_F; iterations = 1.
  Summary summary;
};

/// Solves X = s F X F^T + C once (factorization included in `summary.seconds`).
/// Non-square or mismatched inputs throw std::invalid_argument; a singular equation
/// (s lambda_i lambda_j = 1) is reported as Termination::kNoSolution.
SteinSolution solve_stein(const Matrix& F, const Matrix& C, double weight = 1.0);

}  // namespace covop::lyapunov
