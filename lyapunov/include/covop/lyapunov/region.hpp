#pragma once
// Admissible loss regions: the (p, q) set where the exact mode-coupled second-moment operator
// (Costa, Fragoso & Marques 2005, Thm 3.9) has spectral radius below 1.
//
// Markov: rho(A_markov(p, q)) on the grid p, q in {1/N, ..., 1}, the exact boundary
// rho = 1 traced as a contour, the paper's line p/q = ratio (Theorems 13/16), and the
// fractions of grid points stable by both, unstable by both, by only one of the two
// tests, or without a paper verdict.
//
// Boundary: the nodes are the grid extended by the edges p = 0 and q = 0, i.e.
// p, q in {0, 1/N, ..., 1}. Every cell edge whose two nodes differ in the verdict
// rho < 1 holds a crossing: edges along p (q fixed) are searched in p, edges along q
// (p fixed) in q (Illinois regula falsi on rho - 1 with bisection steps as a safeguard),
// each to a bracket of width `boundary_tolerance` or a point where |rho - 1| is at the
// rounding level of rho. Tracing in one direction only misses the
// parts of the contour that run nearly parallel to it (a boundary q ~ const crosses no
// row edge at all). Within each cell the crossings on its edges are joined as in
// marching squares (a cell with four crossings is split by the verdict at its centre),
// and the joins are chained into curves: open curves from one end on the edge of the
// square to the other, then closed ones. So a contour that crosses a cell has a point on
// that cell's edges, and consecutive points of a curve are neighbours along it.
//
// Certification: a crossing is reported only if rho at the point is within
// `certify_tolerance` (1e-9) of 1, proved by a Collatz-Wielandt bracket lo <= rho <= hi
// (see perron_bracket) with 1 - tol <= lo and hi <= 1 + tol; where the Perron vector has
// a singular block (a reducible map, e.g. on the edges p = 0 and q = 0 of a vector plant)
// no bracket exists, and the dense eigenvalues of the matrix and of its transpose must
// both lie within tol of 1 (an ill-conditioned root comes out differently in the two).
// Matrix-free (larger plants, see Speed) the edges are closed forms, and where a nearly
// singular Perron vector makes the bracket too wide, a first-order error bound from the
// right and left Perron vectors stands in for it (MarkovPerronSolver::certify); that is
// an estimate, not a proof. A crossing that fails is refined by
// bisection with the reference eigensolve inside its cell edge (after checking that the dense
// verdicts at the edge's ends still differ) down to adjacent doubles; one that still fails
// is dropped and counted (`boundary_dropped`). That happens on defective plants (Jordan
// blocks in A or A - BL): their Perron root is ill-conditioned, the eigensolver's error
// grows like eps^(1/k) for a k x k Jordan block, so a warm verdict on the grid can be
// wrong, a bisection can converge to a bracket end where rho is far from 1, and the
// Perron vector is nearly singular, so no tight bracket exists.
//
// Speed: a dense eigensolve per grid point (~40-100 us at n = 4) is too slow for a
// 200 x 200 grid, so each row warm-starts from its neighbour's root and eigenvector.
//   * Small plants (n < MarkovPerronSolver::kMatrixFreeMinN): a shift-and-invert Perron
//     iteration on the dense 2 n(n+1)/2 matrix. An eigenvector with positive definite
//     blocks proves that its eigenvalue is the spectral radius (a cone-preserving map's
//     interior eigenvector belongs to rho — Krein-Rutman); without that certificate the
//     point falls back to the dense eigensolve. The root is the two-sided Rayleigh
//     quotient of the right and left iterates, iterated until both eigen-residuals are
//     below 1e-14 ||M||_inf.
//   * Larger plants: the dense matrix (and its O(n^6) eigensolve) is never formed.
//     Arnoldi (Spectra) runs on the matrix-free mode-coupled operator in the real Schur
//     basis of A - BL (O(n^3) an application), started from the neighbour's Perron vector
//     (the identity pair when cold); a converged run whose eigenpair residual is below
//     1e-8 gives rho (the largest modulus), otherwise the safeguarded spectral_radius
//     (stability.hpp) decides. (A positive definite eigenvector is not required there:
//     on nearly reducible maps the Perron vector's smallest eigenvalues are below
//     rounding; boundary points are certified separately.) The edges p = 0 and q = 0 are block
//     triangular and take their closed forms, max(rho(G)^2, (1 - q) rho(A)^2) and
//     max((1 - p) rho(G)^2, rho(A)^2), with the degenerate bracket [rho, rho]. The
//     "dense" reference of the certification is then a cold Arnoldi run at a tighter
//     tolerance (the dense eigensolve only where no bracket exists and the matrix is small).
// Rows and columns are independent (each starts cold), so results do not depend on the
// thread count.
#include <functional>
#include <memory>
#include <optional>
#include <utility>
#include <vector>

#include "covop/core/summary.hpp"
#include "covop/core/types.hpp"

namespace covop::lyapunov {

/// Perron root of the Markov operator for one plant over many (p, q), warm-started.
class MarkovPerronSolver {
 public:
  /// From this state dimension on, the solver is matrix-free (see the header comment);
  /// below it, dense (the 2 n(n+1)/2 matrix is at most 90 x 90).
  static constexpr int kMatrixFreeMinN = 9;

  MarkovPerronSolver(const Matrix& A, const Matrix& closed_loop);
  ~MarkovPerronSolver();
  MarkovPerronSolver(MarkovPerronSolver&&) noexcept;
  MarkovPerronSolver& operator=(MarkovPerronSolver&&) noexcept;
  /// rho(A_markov(p, q)). With a warm start (the last call's state) it runs a few
  /// shift-and-invert steps (dense) or a short Arnoldi run (matrix-free); `cold()`
  /// forgets it.
  double spectral_radius(double p, double q);
  void cold() { warm_ = false; }
  bool matrix_free() const { return static_cast<bool>(krylov_); }
  /// The reference value of rho(A_markov(p, q)) for certification: the dense eigensolve
  /// alone (eigenvalues only; of the transposed matrix with `transposed`, a second
  /// evaluation whose rounding differs). Matrix-free: a tight Arnoldi run (the closed
  /// forms on the edges), and with `transposed` the dense eigensolve of M^T when
  /// 2 n(n+1)/2 <= 2000, NaN (no second opinion) above. Leaves the warm state alone and
  /// is not counted as a fallback.
  double dense_spectral_radius(double p, double q, bool transposed = false) const;
  /// A two-sided bound on rho(A_markov(p, q)) (Collatz-Wielandt for a map that preserves
  /// the cone of pairs of positive semidefinite matrices): with V = (V_ON, V_OFF) positive
  /// definite (the Perron vector), T(V) >= lo V and T(V) <= hi V in the Loewner order,
  /// so lo <= rho <= hi, with lo, hi the extreme eigenvalues of V_j^{-1/2} T(V)_j V_j^{-1/2}.
  /// nullopt when the Perron vector has a singular block (a reducible map, e.g. q = 0),
  /// except in matrix-free mode on the edges p = 0 and q = 0, where the closed form is
  /// exact and the bracket is [rho, rho].
  std::optional<std::pair<double, double>> perron_bracket(double p, double q) const;
  /// Whether rho(A_markov(p, q)) is proved (or, where no proof exists, estimated) to lie
  /// within `tolerance` of 1. Dense: the bracket above inside [1 - tol, 1 + tol]; without
  /// one, the dense eigenvalues of M and of M^T both within tol. Matrix-free: the closed
  /// form on the edges; else the bracket of a tight Arnoldi run; else (a nearly singular
  /// Perron vector makes the bracket wide) the first-order error bound |lambda - 1| +
  /// ||T v - lambda v|| / |u^T v| <= tol with unit right and left Perron vectors v, u (the
  /// left one from Arnoldi on the adjoint, whose eigenvalue must agree within tol).
  bool certify(double p, double q, double tolerance) const;
  long dense_fallbacks() const { return dense_fallbacks_; }
  long evaluations() const { return evaluations_; }
  /// Operator applications of the matrix-free mode (0 when dense).
  long operator_applications() const { return applications_; }

 private:
  struct Krylov;  ///< the matrix-free state (region.cpp)
  double dense(const Matrix& M);
  double matrix_free_radius(double p, double q);
  /// Matrix-free: the last Perron vector when warm, the identity pair when cold.
  Vector start_vector() const;
  Matrix assemble(double p, double q) const;
  Matrix A_, G_;    ///< kept for the safeguarded fallback of the matrix-free mode
  Matrix MG_, MA_;  ///< svec forms of P -> G P G^T and P -> A P A^T (dense mode only)
  int n_;
  std::unique_ptr<Krylov> krylov_;
  bool warm_ = false;
  double lambda_ = 0;
  Vector v_, u_;  ///< right and left Perron vectors of the last point
  long dense_fallbacks_ = 0, evaluations_ = 0;
  mutable long applications_ = 0;
};

struct MarkovRegionOptions {
  int grid = 100;     ///< N: p, q in {1/N, ..., 1}
  int threads = 1;    ///< rows are split over threads; results are identical for any count
  /// The root search stops at this bracket width in p (or q) (the boundary is asked to 1e-10).
  double boundary_tolerance = 1e-12;
  /// A boundary point is reported only with |rho - 1| below this (else refined or dropped).
  double certify_tolerance = 1e-9;
  /// Called with the fraction of the work done (0..1), serialised across threads, after
  /// each row and column; may be empty. For progress bars: it must not throw.
  std::function<void(double)> progress;
  void validate() const;  ///< throws std::invalid_argument naming the field
};

/// How a boundary point was found: bisection in p along a row q = const, or in q along a
/// column p = const.
enum class BoundaryTrace { kAlongP, kAlongQ };
const char* to_string(BoundaryTrace traced);  ///< "p" | "q"

struct BoundaryPoint {
  double q = 0;
  double p = 0;
  double rho = 0;  ///< rho at the reported point (dense eigensolve, inside the certified bracket)
  BoundaryTrace traced = BoundaryTrace::kAlongP;
  int curve = 0;   ///< index into MarkovRegion::curves
};

/// One connected piece of the contour rho = 1: boundary[first, first + count), in order.
struct BoundaryCurve {
  std::size_t first = 0;
  std::size_t count = 0;
  bool closed = false;  ///< the last point joins the first (the curve is a loop)
};

/// Fractions of the N^2 grid points; the five sum to 1. The four paper classes count only
/// points where the paper's test gives a verdict; `paper_no_verdict` the others (the whole
/// grid when ||A - BL||_2 >= 1, where Theorems 13/16 do not apply).
struct RegionAreas {
  double both_stable = 0;
  double both_unstable = 0;
  double paper_stable_exact_unstable = 0;
  double paper_unstable_exact_stable = 0;
  double paper_no_verdict = 0;
  double exact_stable = 0;  ///< rho < 1, whatever the paper says
};

struct MarkovRegion {
  std::vector<double> p_grid, q_grid;
  Matrix rho;                            ///< rho(i, j) at (p = p_grid[j], q = q_grid[i])
  /// Certified crossings, curve after curve, each curve in order along it.
  std::vector<BoundaryPoint> boundary;
  std::vector<BoundaryCurve> curves;
  /// Crossings found on the grid but not certified (|rho - 1| > certify_tolerance after
  /// refinement), so left out of `boundary`.
  long boundary_dropped = 0;
  std::optional<double> paper_ratio;     ///< null when ||A - BL||_2 >= 1 (no paper verdict)
  RegionAreas areas;
  long dense_fallbacks = 0;
  /// relative_residual: max |rho - 1| over the reported boundary points. Dropped
  /// crossings are counted above and named in the message; they are not a failure.
  Summary summary;
};

/// The paper's verdict at (p, q): p/q < ratio (false when it does not apply).
bool paper_markov_stable(const std::optional<double>& ratio, double p, double q);
/// The paper's verdict at (p, q), or nullopt where its test does not apply (no ratio).
std::optional<bool> paper_markov_verdict(const std::optional<double>& ratio, double p, double q);

MarkovRegion markov_region(const Matrix& A, const Matrix& closed_loop,
                           const MarkovRegionOptions& options = {});

}  // namespace covop::lyapunov
