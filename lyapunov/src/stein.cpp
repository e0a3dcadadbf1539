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
// These small systems are solved by LU with full pivoting (factored once per pair when
// cached), never through a precomputed inverse: near resonance, s lambda_i lambda_j = 1
// - 2e-10, the inverse has entries ~5e9 and multiplying by it leaves a residual of
// cond * eps (~1e-6) where elimination leaves eps. Pairs whose pivots span more than
// 1e8 get one step of iterative refinement on top.
//
// The symmetric path solves a diagonal base block with both triangles and then
// averages Y and Y^T: the Stein operator commutes with transposition, so the average
// keeps the residual of the general solve (it is the symmetric part of that residual).
// Copying one triangle onto the other instead would discard the skew part of the
// round-off, which near resonance is amplified by 1 / (1 - s |lambda|^2) (a rotation of
// radius sqrt(1 - 2e-10): relative residual 1.8e-7 against 1.4e-17 with the average).
//
// solve_stein() checks its residual in the original basis and, when it is above the
// tolerance, refines: X += S(C - (X - s F X F^T)), at most three steps, each kept only
// if it lowers the residual.
#include "covop/lyapunov/stein.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Eigenvalues>

#include "covop/core/errors.hpp"
#include "covop/lyapunov/tolerances.hpp"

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
/// products of the splits are efficient GEMMs (measured at n = 40, 80: 20..32 are within noise, 8 and 40 are slower).
constexpr int kBaseSize = 24;

using MatrixView = Eigen::Map<Matrix, 0, Eigen::OuterStride<>>;

/// Copies the lower triangle of the square X onto its upper triangle.
void mirror_lower(Matrix& X) {
  for (Eigen::Index j = 0; j < X.cols(); ++j)
    for (Eigen::Index i = j + 1; i < X.rows(); ++i) X(j, i) = X(i, j);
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
  // Zero the round-off below the quasi-triangular structure so block detection is exact
  // (and so dense products with diagonal blocks of T see the exact structure).
  for (int j = 0; j < n; ++j)
    for (int i = j + 2; i < n; ++i) T_(i, j) = 0.0;

  blocks_ = diagonal_blocks(T_);
  const int num_blocks = static_cast<int>(blocks_.size()) - 1;
  block_of_.resize(n);
  for (int b = 0; b < num_blocks; ++b)
    for (int i = blocks_[b]; i < blocks_[b + 1]; ++i) block_of_[i] = b;
  // Largest recursion workspace: a Stein split holds at most two couplings of
  // n1 x n2 (<= n^2 / 2 together, splits being within one row of the middle) while a
  // Sylvester-Stein split below it holds a product of at most half its block.
  work_.resize(static_cast<std::size_t>(n) * n + 4 * static_cast<std::size_t>(n));

  // Unique solvability: s * lambda_i * lambda_j != 1. The margin 1e3 eps covers the
  // eigenvalue round-off of a backward-stable Schur decomposition of a modest matrix.
  Eigen::VectorXcd lambda(n);
  for (int b = 0; b < num_blocks; ++b) {
    const int i = blocks_[b];
    if (blocks_[b + 1] - i == 1) {
      lambda(i) = T_(i, i);
    } else {
      const double half_trace = 0.5 * (T_(i, i) + T_(i + 1, i + 1));
      const double det = T_(i, i) * T_(i + 1, i + 1) - T_(i, i + 1) * T_(i + 1, i);
      const std::complex<double> root = std::sqrt(std::complex<double>(half_trace * half_trace - det));
      lambda(i) = half_trace + root;
      lambda(i + 1) = half_trace - root;
    }
  }
  for (int i = 0; i < n && solvable_; ++i)
    for (int j = 0; j < n; ++j)
      if (std::abs(1.0 - weight_ * lambda(i) * lambda(j)) <=
          internal::kSteinSingularMargin * std::max(1.0, weight_ * std::abs(lambda(i) * lambda(j)))) {
        solvable_ = false;
        break;
      }
}

void SteinSchurSolver::cache_block_solves() {
  // The LU factors of every (row block, column block) pair that involves a 2x2 block;
  // skipped for huge n, where the cache would dominate memory.
  const int num_blocks = static_cast<int>(blocks_.size()) - 1;
  constexpr int kMaxCachedBlocks = 400;
  if (!solvable_ || num_blocks <= 0 || num_blocks > kMaxCachedBlocks || !pair_factors_.empty())
    return;
  pair_factors_.resize(static_cast<std::size_t>(num_blocks) * num_blocks);
  for (int bi = 0; bi < num_blocks; ++bi)
    for (int bj = 0; bj < num_blocks; ++bj)
      if (blocks_[bi + 1] - blocks_[bi] == 2 || blocks_[bj + 1] - blocks_[bj] == 2)
        pair_factors_[bi * num_blocks + bj] = pair_factor(bi, bj);
}

namespace {

using internal::kRefinePivotRatio;

/// In-place LU with full pivoting of the Size x Size matrix M (column-major, leading
/// dimension 4): rows k and row_swap[k], then columns k and column_swap[k], are exchanged
/// at step k; on exit M holds the unit-lower L below the diagonal and U on and above.
/// Fixed sizes so that the compiler unrolls it: it runs once per block pair.
template <int Size>
void factor_full_pivot(double* M, int* row_swap, int* column_swap) {
  for (int k = 0; k < Size; ++k) {
    int pivot_row = k, pivot_column = k;
    double largest = -1;
    for (int j = k; j < Size; ++j)
      for (int i = k; i < Size; ++i)
        if (std::abs(M[i + 4 * j]) > largest) {
          largest = std::abs(M[i + 4 * j]);
          pivot_row = i;
          pivot_column = j;
        }
    row_swap[k] = pivot_row;
    column_swap[k] = pivot_column;
    if (pivot_row != k)
      for (int j = 0; j < Size; ++j) std::swap(M[k + 4 * j], M[pivot_row + 4 * j]);
    if (pivot_column != k)
      for (int i = 0; i < Size; ++i) std::swap(M[i + 4 * k], M[i + 4 * pivot_column]);
    const double pivot = M[k + 4 * k];
    if (pivot == 0.0) continue;  // an exactly singular rest; the solvability test excludes it
    for (int i = k + 1; i < Size; ++i) {
      const double factor = (M[i + 4 * k] /= pivot);
      for (int j = k + 1; j < Size; ++j) M[i + 4 * j] -= factor * M[k + 4 * j];
    }
  }
}

/// Solves M z = b in place with the factors of factor_full_pivot.
template <int Size>
void solve_factored(const double* LU, const int* row_swap, const int* column_swap, double* b) {
  for (int k = 0; k < Size; ++k)
    if (row_swap[k] != k) std::swap(b[k], b[row_swap[k]]);
  for (int i = 1; i < Size; ++i) {
    double sum = b[i];
    for (int j = 0; j < i; ++j) sum -= LU[i + 4 * j] * b[j];
    b[i] = sum;
  }
  for (int i = Size - 1; i >= 0; --i) {
    double sum = b[i];
    for (int j = i + 1; j < Size; ++j) sum -= LU[i + 4 * j] * b[j];
    b[i] = sum / LU[i + 4 * i];
  }
  for (int k = Size - 1; k >= 0; --k)
    if (column_swap[k] != k) std::swap(b[k], b[column_swap[k]]);
}

}  // namespace

SteinSchurSolver::PairFactor SteinSchurSolver::pair_factor(int bi, int bj) const {
  PairFactor f;
  f.size = (blocks_[bi + 1] - blocks_[bi]) * (blocks_[bj + 1] - blocks_[bj]);
  pair_system(bi, bj, f.lu);
  switch (f.size) {
    case 4: factor_full_pivot<4>(f.lu, f.row_swap, f.column_swap); break;
    case 2: factor_full_pivot<2>(f.lu, f.row_swap, f.column_swap); break;
    default: factor_full_pivot<1>(f.lu, f.row_swap, f.column_swap); break;
  }
  // Full pivoting puts the largest entry first, so |U_00| >= |U_kk|.
  double smallest = std::abs(f.lu[0]);
  for (int k = 1; k < f.size; ++k) smallest = std::min(smallest, std::abs(f.lu[k + 4 * k]));
  f.refine = smallest < kRefinePivotRatio * std::abs(f.lu[0]);
  return f;
}

void SteinSchurSolver::pair_solve(int bi, int bj, const double* rhs, double* z) const {
  const int num_blocks = static_cast<int>(blocks_.size()) - 1;
  PairFactor local;
  const PairFactor* f = nullptr;
  if (!pair_factors_.empty()) {
    f = &pair_factors_[bi * num_blocks + bj];
  } else {
    local = pair_factor(bi, bj);
    f = &local;
  }
  const int size = f->size;
  const auto solve = [&](double* b) {
    switch (size) {
      case 4: solve_factored<4>(f->lu, f->row_swap, f->column_swap, b); break;
      case 2: solve_factored<2>(f->lu, f->row_swap, f->column_swap, b); break;
      default: solve_factored<1>(f->lu, f->row_swap, f->column_swap, b); break;
    }
  };
  std::copy_n(rhs, size, z);
  solve(z);
  if (!f->refine) return;
  // One refinement step: z += M^{-1} (rhs - M z), M rebuilt from T (16 entries).
  double system[16], correction[4];
  pair_system(bi, bj, system);
  for (int r = 0; r < size; ++r) {
    double sum = rhs[r];
    for (int c = 0; c < size; ++c) sum -= system[r + 4 * c] * z[c];
    correction[r] = sum;
  }
  solve(correction);
  for (int r = 0; r < size; ++r) z[r] += correction[r];
}

void SteinSchurSolver::pair_system(int bi, int bj, double* system) const {
  // I - s D (x) T_II for row block I, column block J (column-major vec), leading dim 4:
  // entry (c e + r, c2 e + r2) is delta - s D(c, c2) T_II(r, r2).
  const int i0 = blocks_[bi], e = blocks_[bi + 1] - i0;
  const int j0 = blocks_[bj], d = blocks_[bj + 1] - j0;
  const double* t = T_.data();
  const Eigen::Index ld = T_.rows();
  const double a[2][2] = {{t[i0 + i0 * ld], e == 2 ? t[i0 + (i0 + 1) * ld] : 0.0},
                          {e == 2 ? t[i0 + 1 + i0 * ld] : 0.0,
                           e == 2 ? t[i0 + 1 + (i0 + 1) * ld] : 0.0}};
  const double b[2][2] = {{t[j0 + j0 * ld], d == 2 ? t[j0 + (j0 + 1) * ld] : 0.0},
                          {d == 2 ? t[j0 + 1 + j0 * ld] : 0.0,
                           d == 2 ? t[j0 + 1 + (j0 + 1) * ld] : 0.0}};
  for (int c = 0; c < d; ++c)
    for (int r = 0; r < e; ++r)
      for (int c2 = 0; c2 < d; ++c2)
        for (int r2 = 0; r2 < e; ++r2)
          system[(c * e + r) + 4 * (c2 * e + r2)] =
              (c == c2 && r == r2 ? 1.0 : 0.0) - weight_ * b[c][c2] * a[r][r2];
}

/// The recursive blocked solver of the file comment. Blocks of T are addressed by
/// their global offsets; X and Y are views (column-major, any leading dimension) into
/// the caller's matrix, and products use the solver's workspace, carved stack-wise.
struct SteinSchurSolver::Recursion {
  const SteinSchurSolver& solver;
  const double s;
  const double* t;
  const Eigen::Index ldt;
  const double* work_end;

  explicit Recursion(const SteinSchurSolver& owner)
      : solver(owner),
        s(owner.weight_),
        t(owner.T_.data()),
        ldt(owner.T_.rows()),
        work_end(owner.work_.data() + owner.work_.size()) {}

  double T(int i, int j) const { return t[i + j * ldt]; }
  auto block(int i, int j, int rows, int cols) const { return solver.T_.block(i, j, rows, cols); }
  static MatrixView view(MatrixView X, int i, int j, int rows, int cols) {
    return MatrixView(&X(i, j), rows, cols, Eigen::OuterStride<>(X.outerStride()));
  }
  MatrixView carve(double* work, int rows, int cols) const {
    COVOP_DEMAND(work + static_cast<std::ptrdiff_t>(rows) * cols <= work_end);
    return MatrixView(work, rows, cols, Eigen::OuterStride<>(rows));
  }
  /// A split of [offset, offset + size) near its middle that does not cut a 2x2 block.
  int split(int offset, int size) const {
    int mid = size / 2;
    if (solver.blocks_[solver.block_of_[offset + mid]] != offset + mid) ++mid;
    return mid;
  }

  /// X - s A X B^T = F by the column recurrence; m, k <= kBaseSize.
  void kernel(int a0, int m, int b0, int k, double* x, Eigen::Index ldx) const {
    COVOP_DEMAND(m <= kBaseSize && k <= kBaseSize);
    double E[2][kBaseSize], R[2][kBaseSize], TZ[2][kBaseSize];
    for (int jend = k; jend > 0;) {
      const int bj = solver.block_of_[b0 + jend - 1];
      const int gj0 = solver.blocks_[bj];
      const int jl = gj0 - b0;
      const int d = jend - jl;
      for (int c = 0; c < d; ++c) std::copy_n(x + (jl + c) * ldx, m, E[c]);
      if (jend < k) {
        // R = X(:, >J) B(J, >J)^T, then E += s A R (A quasi-upper: A(i, l) = 0 for i > l + 1).
        for (int c = 0; c < d; ++c) std::fill_n(R[c], m, 0.0);
        for (int l = jend; l < k; ++l) {
          const double* xl = x + l * ldx;
          for (int c = 0; c < d; ++c) {
            const double b = T(gj0 + c, b0 + l);
            for (int i = 0; i < m; ++i) R[c][i] += xl[i] * b;
          }
        }
        for (int c = 0; c < d; ++c)
          for (int l = 0; l < m; ++l) {
            const double r = s * R[c][l];
            const double* al = t + a0 + (a0 + l) * ldt;
            const int rows = std::min(l + 2, m);
            for (int i = 0; i < rows; ++i) E[c][i] += al[i] * r;
          }
      }
      double D[2][2] = {{T(gj0, gj0), 0.0}, {0.0, 0.0}};
      if (d == 2) {
        D[0][1] = T(gj0, gj0 + 1);
        D[1][0] = T(gj0 + 1, gj0);
        D[1][1] = T(gj0 + 1, gj0 + 1);
      }
      for (int c = 0; c < d; ++c) std::fill_n(TZ[c], m, 0.0);
      // Row blocks from the bottom; TZ accumulates A(I, >I) Z(>I, :) by columns of A.
      for (int iend = m; iend > 0;) {
        const int bi = solver.block_of_[a0 + iend - 1];
        const int gi0 = solver.blocks_[bi];
        const int il = gi0 - a0;
        const int e = iend - il;
        double z[4];
        if (e == 1 && d == 1) {
          z[0] = (E[0][il] + s * TZ[0][il] * D[0][0]) / (1.0 - s * T(gi0, gi0) * D[0][0]);
        } else {
          double rhs[4];
          for (int c = 0; c < d; ++c)
            for (int r = 0; r < e; ++r) {
              double acc = 0;
              for (int c2 = 0; c2 < d; ++c2) acc += TZ[c2][il + r] * D[c][c2];
              rhs[c * e + r] = E[c][il + r] + s * acc;
            }
          solver.pair_solve(bi, bj, rhs, z);
        }
        for (int c = 0; c < d; ++c)
          for (int r = 0; r < e; ++r) x[il + r + (jl + c) * ldx] = z[c * e + r];
        for (int q = 0; q < e; ++q) {
          const double* aq = t + a0 + (gi0 + q) * ldt;
          for (int c = 0; c < d; ++c) {
            const double zq = z[c * e + q];
            for (int i = 0; i < il; ++i) TZ[c][i] += aq[i] * zq;
          }
        }
        iend = il;
      }
      jend = jl;
    }
  }

  /// X - s A X B^T = F (in place), A = T(a0.., a0..) m x m, B = T(b0.., b0..) k x k.
  void sylvester(int a0, int m, int b0, int k, MatrixView X, double* work) const {
    if (m <= kBaseSize && k <= kBaseSize) {
      kernel(a0, m, b0, k, X.data(), X.outerStride());
      return;
    }
    if (k >= m) {  // split B: X1 - s A X1 B11^T = F1 + s A (X2 B12^T)
      const int k1 = split(b0, k), k2 = k - k1;
      MatrixView X1 = view(X, 0, 0, m, k1), X2 = view(X, 0, k1, m, k2);
      sylvester(a0, m, b0 + k1, k2, X2, work);
      MatrixView P = carve(work, m, k1);
      P.noalias() = X2 * block(b0, b0 + k1, k1, k2).transpose();
      X1.noalias() += s * block(a0, a0, m, m) * P;
      sylvester(a0, m, b0, k1, X1, work);
    } else {  // split A: X1 - s A11 X1 B^T = F1 + s A12 (X2 B^T)
      const int m1 = split(a0, m), m2 = m - m1;
      MatrixView X1 = view(X, 0, 0, m1, k), X2 = view(X, m1, 0, m2, k);
      sylvester(a0 + m1, m2, b0, k, X2, work);
      MatrixView P = carve(work, m2, k);
      P.noalias() = X2 * block(b0, b0, k, k).transpose();
      X1.noalias() += s * block(a0, a0 + m1, m1, m2) * P;
      sylvester(a0, m1, b0, k, X1, work);
    }
  }

  static void mirror_lower(MatrixView Y) {
    for (Eigen::Index j = 0; j < Y.cols(); ++j)
      for (Eigen::Index i = j + 1; i < Y.rows(); ++i) Y(j, i) = Y(i, j);
  }
  /// Y <- (Y + Y^T) / 2, exactly symmetric.
  static void average_with_transpose(MatrixView Y) {
    for (Eigen::Index j = 0; j < Y.cols(); ++j)
      for (Eigen::Index i = j + 1; i < Y.rows(); ++i) Y(j, i) = Y(i, j) = 0.5 * (Y(i, j) + Y(j, i));
  }

  /// Y - s T Y T^T = C for T = T(offset.., offset..) and a symmetric C (both triangles
  /// held); Y exactly symmetric on exit.
  void stein_symmetric(int offset, int size, MatrixView Y, double* work) const {
    if (size <= kBaseSize) {
      // Both triangles solved, then averaged (not mirrored): see the file comment.
      kernel(offset, size, offset, size, Y.data(), Y.outerStride());
      average_with_transpose(Y);
      return;
    }
    const int n1 = split(offset, size), n2 = size - n1;
    const auto T11 = block(offset, offset, n1, n1);
    const auto T12 = block(offset, offset + n1, n1, n2);
    const auto T22 = block(offset + n1, offset + n1, n2, n2);
    MatrixView Y11 = view(Y, 0, 0, n1, n1), Y12 = view(Y, 0, n1, n1, n2);
    MatrixView Y22 = view(Y, n1, n1, n2, n2);
    stein_symmetric(offset + n1, n2, Y22, work);
    MatrixView Q = carve(work, n1, n2);
    Q.noalias() = T12 * Y22;
    Y12.noalias() += s * Q * T22.transpose();
    sylvester(offset, n1, offset + n1, n2, Y12, work + Q.size());
    // H = T11 Y12 + T12 Y22 / 2; C11 += s (H T12^T + T12 H^T), lower triangle only.
    Q *= 0.5;
    Q.noalias() += T11 * Y12;
    Y11.triangularView<Eigen::Lower>() += s * Q * T12.transpose();
    Y11.triangularView<Eigen::Lower>() += s * T12 * Q.transpose();
    mirror_lower(Y11);
    stein_symmetric(offset, n1, Y11, work);
    view(Y, n1, 0, n2, n1) = Y12.transpose();
  }

  /// Y - s T Y T^T = C for T = T(offset.., offset..) and any C.
  void stein_general(int offset, int size, MatrixView Y, double* work) const {
    if (size <= kBaseSize) {
      kernel(offset, size, offset, size, Y.data(), Y.outerStride());
      return;
    }
    const int n1 = split(offset, size), n2 = size - n1;
    const auto T11 = block(offset, offset, n1, n1);
    const auto T12 = block(offset, offset + n1, n1, n2);
    const auto T22 = block(offset + n1, offset + n1, n2, n2);
    MatrixView Y11 = view(Y, 0, 0, n1, n1), Y12 = view(Y, 0, n1, n1, n2);
    MatrixView Y21 = view(Y, n1, 0, n2, n1), Y22 = view(Y, n1, n1, n2, n2);
    stein_general(offset + n1, n2, Y22, work);
    MatrixView Q = carve(work, n1, n2);                   // T12 Y22
    MatrixView Q21 = carve(work + Q.size(), n2, n1);      // Y22 T12^T, then Y21 T11^T
    double* rest = work + Q.size() + Q21.size();
    Q.noalias() = T12 * Y22;
    Q21.noalias() = Y22 * T12.transpose();
    Y12.noalias() += s * Q * T22.transpose();
    sylvester(offset, n1, offset + n1, n2, Y12, rest);
    Y21.noalias() += s * T22 * Q21;
    sylvester(offset + n1, n2, offset, n1, Y21, rest);
    // C11 += s [(T11 Y12 + T12 Y22) T12^T + T12 (Y21 T11^T)].
    Q.noalias() += T11 * Y12;
    Y11.noalias() += s * Q * T12.transpose();
    Q21.noalias() = Y21 * T11.transpose();
    Y11.noalias() += s * T12 * Q21;
    stein_general(offset, n1, Y11, work);
  }
};

void SteinSchurSolver::solve_in_schur_basis(Matrix& Y) const {
  const int n = this->n();
  COVOP_DEMAND(Y.rows() == n && Y.cols() == n);
  if (n == 0) return;
  const Recursion recursion(*this);
  recursion.stein_general(0, n, MatrixView(Y.data(), n, n, Eigen::OuterStride<>(n)), work_.data());
}

void SteinSchurSolver::solve_symmetric_in_schur_basis(Matrix& Y) const {
  const int n = this->n();
  COVOP_DEMAND(Y.rows() == n && Y.cols() == n);
  if (n == 0) return;
  MatrixView view(Y.data(), n, n, Eigen::OuterStride<>(n));
  Recursion::mirror_lower(view);
  const Recursion recursion(*this);
  recursion.stein_symmetric(0, n, view, work_.data());
}

Matrix SteinSchurSolver::solve(const Matrix& C) const {
  if (C.rows() != n() || C.cols() != n())
    throw std::invalid_argument("SteinSchurSolver::solve: C must be n x n");
  const int n = this->n();
  if (n == 0) return Matrix(0, 0);
  if ((C.array() == C.transpose().array()).all()) {
    // Symmetric C: the basis changes need only lower triangles of their second products.
    Matrix work = C * U_;
    Matrix Y(n, n);
    Y.triangularView<Eigen::Lower>() = U_.transpose() * work;
    solve_symmetric_in_schur_basis(Y);
    work.noalias() = U_ * Y;
    Matrix X(n, n);
    X.triangularView<Eigen::Lower>() = work * U_.transpose();
    mirror_lower(X);
    return X;
  }
  Matrix Y = U_.transpose() * C * U_;
  solve_in_schur_basis(Y);
  return U_ * Y * U_.transpose();
}

namespace {

/// R = C - (X - s F X F^T); returns ||R||_F. When X is exactly symmetric (the symmetric
/// path), F X F^T is formed from its lower triangle and mirrored, so R is exactly
/// symmetric when C is and a correction solve takes the symmetric path again.
double stein_residual(const Matrix& F, const Matrix& X, const Matrix& C, double s, Matrix& R) {
  const Eigen::Index n = F.rows();
  const Matrix FX = F * X;
  Matrix congruence(n, n);
  if ((X.array() == X.transpose().array()).all()) {
    congruence.triangularView<Eigen::Lower>() = s * FX * F.transpose();
    mirror_lower(congruence);
  } else {
    congruence.noalias() = s * FX * F.transpose();
  }
  R = C - X + congruence;
  return R.norm();
}

double relative(double residual_norm, const Matrix& X) {
  const double scale = X.norm();
  return scale > 0 ? residual_norm / scale : residual_norm;
}

}  // namespace

SteinSolution solve_stein(const Matrix& F, const Matrix& C, double weight) {
  if (F.rows() != F.cols()) throw std::invalid_argument("solve_stein: F must be square");
  if (C.rows() != F.rows() || C.cols() != F.cols())
    throw std::invalid_argument("solve_stein: C must have the shape of F");
  const auto start = std::chrono::steady_clock::now();
  SteinSolution result;
  Summary& summary = result.summary;
  summary.method_requested = "bartels-stewart";
  summary.method_used = "bartels-stewart";
  SteinSchurSolver solver(F, weight);
  if (!solver.solvable()) {
    summary.termination = Termination::kNoSolution;
    summary.message = "s * lambda_i(F) * lambda_j(F) = 1 for some pair: no unique solution";
  } else {
    result.X = solver.solve(C);
    Matrix R;
    double residual = relative(stein_residual(F, result.X, C, weight, R), result.X);
    summary.iterations = 1;
    int refinements = 0;
    // Iterative refinement, only when the first solve misses the tolerance (near
    // resonance or a far-from-normal F): X += S(R), kept only if it lowers the residual.
    while (residual > kSteinTolerance && refinements < kSteinRefinementSteps &&
           std::isfinite(residual)) {
      ++refinements;
      Matrix candidate = result.X + solver.solve(R);
      Matrix candidate_residual;
      const double r = relative(stein_residual(F, candidate, C, weight, candidate_residual), candidate);
      if (!(r < residual)) break;
      result.X = std::move(candidate);
      R = std::move(candidate_residual);
      residual = r;
    }
    summary.iterations += refinements;
    summary.relative_residual = residual;
    if (!result.X.allFinite()) {
      summary.termination = Termination::kNumericalFailure;
      summary.message = "non-finite solution";
    } else if (residual <= kSteinTolerance) {
      summary.termination = Termination::kConverged;
    } else {
      // An estimate: say how far it is from the round-off level of its own residual,
      // eps || |X| + s |F| |X| |F|^T + |C| ||_F / ||X||_F.
      const Matrix absF = F.cwiseAbs();
      const double roundoff =
          std::numeric_limits<double>::epsilon() *
          relative((result.X.cwiseAbs() + weight * absF * result.X.cwiseAbs() * absF.transpose() +
                    C.cwiseAbs()).norm(),
                   result.X);
      char buffer[320];
      std::snprintf(buffer, sizeof buffer,
                    "relative residual %.2e is above the tolerance %.0e after %d refinement step%s "
                    "(the residual's own round-off level is %.1e): X is an estimate; "
                    "s lambda_i lambda_j is close to 1 or F is far from normal",
                    residual, kSteinTolerance, refinements, refinements == 1 ? "" : "s", roundoff);
      summary.termination = Termination::kInaccurate;
      summary.message = buffer;
    }
  }
  summary.seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

}  // namespace covop::lyapunov
