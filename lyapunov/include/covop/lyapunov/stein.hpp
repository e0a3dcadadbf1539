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
//
// Accuracy near resonance (s lambda_i lambda_j = 1 - 2e-10, e.g. eigenvalues
// +-(1 - 1e-10) or a complex pair of modulus sqrt(1 - 2e-10)): the solution is then
// ~5e9 times C and its forward error ~cond * eps, but the residual stays at round-off:
// the 1x1 / 2x2 block-pair systems are solved by LU with full pivoting (one refinement
// step where their pivots span more than 1e8), never through a precomputed inverse, and
// the symmetric path averages each diagonal base block with its transpose rather than
// copying one triangle (which would keep the amplified skew round-off as a residual).
// solve_stein() then checks the residual in the original basis and refines (below).
#include <vector>

#include "covop/core/summary.hpp"
#include "covop/core/types.hpp"

namespace covop::lyapunov {

/// solve_stein() calls a solve converged only if relative_residual <= this. 1e-12 =
/// 4500 eps: backward-stable solves land at ~1e-16..1e-14 for n <= 100; a residual
/// above it means resonance or non-normality the first solve did not absorb.
inline constexpr double kSteinTolerance = 1e-12;
/// Iterative-refinement steps solve_stein() may add when the first solve misses
/// kSteinTolerance (each: one residual in the original basis and one solve).
inline constexpr int kSteinRefinementSteps = 3;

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

  /// Caches the LU factors of the small (2x2-block pair) systems so that repeated
  /// solves (GMRES, the splitting) do no factorizations. Costs about one solve; worth
  /// it from the second. Cached or not, the answers are the same to round-off.
  void cache_block_solves();

 private:
  struct Recursion;  // the recursive blocked solver (stein.cpp)
  /// LU with full pivoting of one pair system I - s T_JJ (x) T_II.
  struct PairFactor {
    double lu[16];        ///< column-major, leading dimension 4; size x size used
    int row_swap[4];      ///< step k exchanged rows k and row_swap[k] ...
    int column_swap[4];   ///< ... then columns k and column_swap[k]
    int size = 0;         ///< e * d, e and d the two blocks' sizes
    bool refine = false;  ///< pivots span more than 1e8: one refinement step per solve
  };
  /// I - s T_JJ (x) T_II (column-major 4 x 4 storage; the leading e*d x e*d used).
  void pair_system(int row_block, int column_block, double* system) const;
  PairFactor pair_factor(int row_block, int column_block) const;
  /// z = (I - s T_JJ (x) T_II)^{-1} rhs (column-major vec, length e * d), from the cached
  /// factors when there are any.
  void pair_solve(int row_block, int column_block, const double* rhs, double* z) const;

  Matrix U_;
  Matrix T_;
  double weight_;
  bool solvable_ = true;
  std::vector<int> blocks_;       ///< start of each diagonal block of T, then n
  std::vector<int> block_of_;     ///< index in blocks_ of the block holding row i
  std::vector<PairFactor> pair_factors_;
  mutable std::vector<double> work_;  ///< recursion workspace (products, couplings)
};

struct SteinSolution {
  Matrix X;
  /// relative_residual = ||X - s F X F^T - C||_F / ||X||_F, computed in the original
  /// basis; iterations = 1 + refinement steps taken.
  Summary summary;
};

/// Solves X = s F X F^T + C once (factorization included in `summary.seconds`).
/// Non-square or mismatched inputs throw std::invalid_argument; a singular equation
/// (s lambda_i lambda_j = 1) is reported as Termination::kNoSolution.
/// When the first solve's relative residual is above kSteinTolerance, up to
/// kSteinRefinementSteps steps of iterative refinement follow (X += S(C - X + s F X F^T),
/// each kept only if it lowers the residual); the common case pays nothing for them.
/// converged means relative_residual <= kSteinTolerance, never more; a finite X above it
/// is returned as Termination::kInaccurate (an estimate), with the residual's round-off
/// level eps || |X| + s |F||X||F|^T + |C| ||_F / ||X||_F in the message (far from normal
/// F, e.g. entries of 1e4, can put that level itself above the tolerance).
SteinSolution solve_stein(const Matrix& F, const Matrix& C, double weight = 1.0);

}  // namespace covop::lyapunov
