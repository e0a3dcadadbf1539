#pragma once
// One-term Stein (discrete Lyapunov) equation, python-control's dlyap form:
//     X = s F X F^T + C,       s > 0 a scalar weight (default 1).
// Unique solution iff s * lambda_i(F) * lambda_j(F) != 1 for all i, j; it is
// symmetric when C is, and PSD when C is PSD and sqrt(s) F is Schur.
// Method: Bartels-Stewart (Bartels & Stewart 1972; Kitagawa 1977) on the real Schur
// form F = U T U^T (T quasi-upper-triangular, 1x1 and 2x2 blocks): with Y = U^T X U,
// Y = s T Y T^T + U^T C U is solved in the Schur basis by recursive blocking
// (Jonsson & Kagstrom, RECSY, ACM TOMS 28(4) 2002, Section 2): split T = [T11 T12; 0 T22]
// between diagonal blocks, solve the Stein equation for Y22, the Sylvester-Stein
// equations Y12 - s T11 Y12 T22^T = ... (and Y21 likewise, or Y21 = Y12^T when C is
// symmetric), then the Stein equation for Y11; the couplings are matrix products and
// blocks of size <= 24 use Kitagawa's column recurrence.
// Cost: one real Schur decomposition (~25 n^3 flops) per factorization, then
// ~2-3 n^3 flops per right-hand side in the Schur basis (mostly GEMM) plus ~6-8 n^3 for
// the two basis changes.
#include <vector>

#include "covop/core/summary.hpp"
#include "covop/core/types.hpp"

namespace covop::lyapunov {

/// A real Schur factorization of F reused across right-hand sides.
class SteinSchurSolver {
 public:
  /// Factorizes F (n x n, finite). Throws std::invalid_argument on a non-square F.
  /// Small block solves are factorized on the fly; see cache_block_solves().
  explicit SteinSchurSolver(const Matrix& F, double weight = 1.0);

  int n() const { return static_cast<int>(T_.rows()); }
  double weight() const { return weight_; }
  /// Orthogonal U and quasi-triangular T with F = U T U^T.
  const Matrix& U() const { return U_; }
  const Matrix& T() const { return T_; }
  /// False when s * lambda_i * lambda_j = 1 (numerically) for some pair: no unique solution.
  bool solvable() const { return solvable_; }

  /// X = s F X F^T + C in the original basis (the symmetric path when C is exactly
  /// symmetric; X is then exactly symmetric).
  Matrix solve(const Matrix& C) const;
  /// In the Schur basis: on entry Y holds the right-hand side C_hat, on exit the
  /// solution of Y = s T Y T^T + C_hat. Uses a preallocated workspace: no allocation,
  /// and not safe to call concurrently on one solver object.
  void solve_in_schur_basis(Matrix& Y) const;
  /// As solve_in_schur_basis for a symmetric C_hat: only its lower triangle is read,
  /// and Y is exactly symmetric on exit. About 2/3 of the general solve's flops.
  void solve_symmetric_in_schur_basis(Matrix& Y) const;

  /// Caches the small (1x1/2x2 pair) block solves so that repeated solves (GMRES, the
  /// splitting) do no factorizations. Costs about one solve; worth it from the second.
  void cache_block_solves();

 private:
  struct Recursion;  // the recursive blocked solver (stein.cpp)
  /// I - s T_JJ (x) T_II (column-major 4 x 4 storage; the leading e*d x e*d used).
  void pair_system(int row_block, int column_block, double* system) const;
  Eigen::Matrix4d pair_inverse(int row_block, int column_block) const;

  Matrix U_;
  Matrix T_;
  double weight_;
  bool solvable_ = true;
  std::vector<int> blocks_;       ///< start of each diagonal block of T, then n
  std::vector<int> block_of_;     ///< index in blocks_ of the block holding row i
  std::vector<Eigen::Matrix4d, Eigen::aligned_allocator<Eigen::Matrix4d>> pair_inverses_;
  mutable std::vector<double> work_;  ///< recursion workspace (products, couplings)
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
