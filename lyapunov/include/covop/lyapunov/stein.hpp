#pragma once
/** \file
 * \brief The one-term Stein (discrete Lyapunov) equation and its Bartels-Stewart solver.
 *
 * One-term Stein (discrete Lyapunov) equation, python-control's `dlyap` form:
 * \f[ X = s\,F X F^{\mathsf T} + C \f]
 * with \f$s > 0\f$ a scalar weight (default 1).
 * The solution is unique iff \f$s\,\lambda_i(F)\,\lambda_j(F) \ne 1\f$ for all \f$i, j\f$; it is
 * symmetric when \f$C\f$ is, and PSD when \f$C\f$ is PSD and \f$\sqrt{s}\,F\f$ is Schur.
 *
 * **Method**: Bartels-Stewart (Bartels & Stewart 1972; Kitagawa 1977) on the real Schur
 * form \f$F = U T U^{\mathsf T}\f$ (\f$T\f$ quasi-upper-triangular, 1x1 and 2x2 blocks): with
 * \f$Y = U^{\mathsf T} X U\f$, \f$Y = s\,T Y T^{\mathsf T} + U^{\mathsf T} C U\f$ is solved in the
 * Schur basis by recursive blocking (Jonsson & Kagstrom, RECSY, ACM TOMS 28(4) 2002,
 * Section 2): split
 * \f$T = \left[\begin{array}{cc} T_{11} & T_{12} \\ 0 & T_{22} \end{array}\right]\f$ between
 * diagonal blocks, solve the Stein equation for \f$Y_{22}\f$, the Sylvester-Stein equations
 * \f$Y_{12} - s\,T_{11} Y_{12} T_{22}^{\mathsf T} = \dots\f$ (and \f$Y_{21}\f$ likewise, or
 * \f$Y_{21} = Y_{12}^{\mathsf T}\f$ when \f$C\f$ is symmetric), then the Stein equation for
 * \f$Y_{11}\f$; the couplings are matrix products and blocks of size \f$\le 24\f$ use
 * Kitagawa's column recurrence.
 *
 * **Cost**: one real Schur decomposition (\f$\approx 25 n^3\f$ flops) per factorization, then
 * \f$\approx 2\mbox{-}3\, n^3\f$ flops per right-hand side in the Schur basis (mostly GEMM) plus
 * \f$\approx 6\mbox{-}8\, n^3\f$ for the two basis changes.
 *
 * **Accuracy near resonance** (\f$s\,\lambda_i \lambda_j = 1 - 2 \cdot 10^{-10}\f$, e.g.
 * eigenvalues \f$\pm(1 - 10^{-10})\f$ or a complex pair of modulus
 * \f$\sqrt{1 - 2 \cdot 10^{-10}}\f$): the solution is then \f$\approx 5 \cdot 10^9\f$ times
 * \f$C\f$ and its forward error \f$\approx \mathrm{cond} \cdot \epsilon\f$, but the residual
 * stays at round-off: the 1x1 / 2x2 block-pair systems are solved by LU with full pivoting
 * (one refinement step where their pivots span more than \f$10^8\f$), never through a
 * precomputed inverse, and the symmetric path averages each diagonal base block with its
 * transpose rather than copying one triangle (which would keep the amplified skew round-off
 * as a residual). solve_stein() then checks the residual in the original basis and refines
 * (below).
 */
#include <vector>

#include "covop/core/summary.hpp"
#include "covop/core/types.hpp"
#include "covop/lyapunov/tolerances.hpp"

namespace covop::lyapunov {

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
  /// Orthogonal \f$U\f$ and quasi-triangular \f$T\f$ with \f$F = U T U^{\mathsf T}\f$.
  const Matrix& U() const { return U_; }
  const Matrix& T() const { return T_; }
  /// False when \f$s\,\lambda_i \lambda_j = 1\f$ (numerically) for some pair: no unique
  /// solution.
  bool solvable() const { return solvable_; }

  /// \f$X = s\,F X F^{\mathsf T} + C\f$ in the original basis (the symmetric path when \f$C\f$
  /// is exactly symmetric; \f$X\f$ is then exactly symmetric).
  Matrix solve(const Matrix& C) const;
  /// In the Schur basis: on entry \f$Y\f$ holds the right-hand side \f$\hat C\f$, on exit the
  /// solution of \f$Y = s\,T Y T^{\mathsf T} + \hat C\f$. Uses a preallocated workspace: no
  /// allocation, and not safe to call concurrently on one solver object.
  void solve_in_schur_basis(Matrix& Y) const;
  /// As solve_in_schur_basis for a symmetric \f$\hat C\f$: only its lower triangle is read,
  /// and \f$Y\f$ is exactly symmetric on exit. About 2/3 of the general solve's flops.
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
  /// relative_residual \f$= \|X - s\,F X F^{\mathsf T} - C\|_F / \|X\|_F\f$, computed in the
  /// original basis; iterations = 1 + refinement steps taken.
  Summary summary;
};

/// Solves \f$X = s\,F X F^{\mathsf T} + C\f$ once (factorization included in
/// `summary.seconds`). Non-square or mismatched inputs throw std::invalid_argument; a
/// singular equation (\f$s\,\lambda_i \lambda_j = 1\f$) is reported as Termination::kNoSolution.
/// When the first solve's relative residual is above kSteinTolerance, up to
/// kSteinRefinementSteps steps of iterative refinement follow
/// (\f$X \mathrel{+}= S(C - X + s\,F X F^{\mathsf T})\f$, each kept only if it lowers the
/// residual); the common case pays nothing for them.
/// converged means relative_residual \f$\le\f$ kSteinTolerance, never more; a finite \f$X\f$
/// above it is returned as Termination::kInaccurate (an estimate), with the residual's
/// round-off level
/// \f$\epsilon\, \| |X| + s\,|F||X||F|^{\mathsf T} + |C| \|_F / \|X\|_F\f$ in the message (far
/// from normal \f$F\f$, e.g. entries of \f$10^4\f$, can put that level itself above the
/// tolerance).
SteinSolution solve_stein(const Matrix& F, const Matrix& C, double weight = 1.0);

}  // namespace covop::lyapunov
