#pragma once
/** \file
 * \brief Admissible loss regions of the Markov loop: the \f$(p, q)\f$ grid of the exact
 * spectral radius, its certified boundary \f$\rho = 1\f$, and the comparison with the paper's
 * ratio test.
 *
 * Admissible loss regions: the \f$(p, q)\f$ set where the exact mode-coupled second-moment
 * operator (Costa, Fragoso & Marques 2005, Thm 3.9) has spectral radius below 1.
 *
 * **Markov**: \f$\rho(\mathcal{A}_{\mathrm{markov}}(p, q))\f$ on the grid
 * \f$p, q \in \{1/N, \dots, 1\}\f$, the exact boundary \f$\rho = 1\f$ traced as a contour, the
 * paper's line \f$p/q = \mathrm{ratio}\f$ (Theorems 13/16), and the fractions of grid points
 * stable by both, unstable by both, by only one of the two tests, or without a paper verdict.
 *
 * **Boundary**: the nodes are the grid extended by the edges \f$p = 0\f$ and \f$q = 0\f$, i.e.
 * \f$p, q \in \{0, 1/N, \dots, 1\}\f$. Every cell edge whose two nodes differ in the verdict
 * \f$\rho < 1\f$ holds a crossing: edges along \f$p\f$ (\f$q\f$ fixed) are searched in \f$p\f$, edges
 * along \f$q\f$ (\f$p\f$ fixed) in \f$q\f$ (Illinois regula falsi on \f$\rho - 1\f$ with bisection
 * steps as a safeguard), each to a bracket of width `boundary_tolerance` or a point where
 * \f$|\rho - 1|\f$ is at the rounding level of \f$\rho\f$. Tracing in one direction only misses
 * the parts of the contour that run nearly parallel to it (a boundary \f$q \approx\f$ const
 * crosses no row edge at all). Within each cell the crossings on its edges are joined as in
 * marching squares (a cell with four crossings is split by the verdict at its centre),
 * and the joins are chained into curves: open curves from one end on the edge of the
 * square to the other, then closed ones. So a contour that crosses a cell has a point on
 * that cell's edges, and consecutive points of a curve are neighbours along it.
 *
 * **Certification**: a crossing is reported only if \f$\rho\f$ at the point is within
 * `certify_tolerance` (\f$10^{-9}\f$) of 1, proved by a Collatz-Wielandt bracket
 * \f$\mathrm{lo} \le \rho \le \mathrm{hi}\f$ (see perron_bracket) with
 * \f$1 - \mathrm{tol} \le \mathrm{lo}\f$ and \f$\mathrm{hi} \le 1 + \mathrm{tol}\f$; where the
 * Perron vector has a singular block (a reducible map, e.g. on the edges \f$p = 0\f$ and
 * \f$q = 0\f$ of a vector plant) no bracket exists, and the dense eigenvalues of the matrix and
 * of its transpose must both lie within tol of 1 (an ill-conditioned root comes out
 * differently in the two). Matrix-free (larger plants, see Speed) the edges are closed
 * forms, and where a nearly singular Perron vector makes the bracket too wide, a first-order
 * error bound from the right and left Perron vectors stands in for it
 * (MarkovPerronSolver::certify); that is an estimate, not a proof. A crossing that fails is
 * refined by bisection with the reference eigensolve inside its cell edge (after checking
 * that the dense verdicts at the edge's ends still differ) down to adjacent doubles; one that
 * still fails is dropped and counted (`boundary_dropped`). That happens on defective plants
 * (Jordan blocks in \f$A\f$ or \f$A - BL\f$): their Perron root is ill-conditioned, the
 * eigensolver's error grows like \f$\epsilon^{1/k}\f$ for a \f$k \times k\f$ Jordan block, so a
 * warm verdict on the grid can be wrong, a bisection can converge to a bracket end where
 * \f$\rho\f$ is far from 1, and the Perron vector is nearly singular, so no tight bracket exists.
 *
 * **Speed**: a dense eigensolve per grid point (~40-100 us at \f$n = 4\f$) is too slow for a
 * 200 x 200 grid, so each row warm-starts from its neighbour's root and eigenvector.
 * - Small plants (\f$n <\f$ MarkovPerronSolver::kMatrixFreeMinN): a shift-and-invert Perron
 *   iteration on the dense \f$2\, n(n+1)/2\f$ matrix. An eigenvector with positive definite
 *   blocks proves that its eigenvalue is the spectral radius (a cone-preserving map's
 *   interior eigenvector belongs to \f$\rho\f$ — Krein-Rutman); without that certificate the
 *   point falls back to the dense eigensolve. The root is the two-sided Rayleigh
 *   quotient of the right and left iterates, iterated until both eigen-residuals are
 *   below \f$10^{-14} \|M\|_\infty\f$.
 * - Larger plants: the dense matrix (and its \f$O(n^6)\f$ eigensolve) is never formed.
 *   Arnoldi (Spectra) runs on the matrix-free mode-coupled operator in the real Schur
 *   basis of \f$A - BL\f$ (\f$O(n^3)\f$ an application), started from the neighbour's Perron
 *   vector (the identity pair when cold); a converged run whose eigenpair residual is below
 *   \f$10^{-8}\f$ gives \f$\rho\f$ (the largest modulus), otherwise the safeguarded
 *   spectral_radius (stability.hpp) decides. (A positive definite eigenvector is not
 *   required there: on nearly reducible maps the Perron vector's smallest eigenvalues are
 *   below rounding; boundary points are certified separately.) The edges \f$p = 0\f$ and
 *   \f$q = 0\f$ are block triangular and take their closed forms,
 *   \f$\max(\rho(G)^2, (1 - q)\, \rho(A)^2)\f$ and \f$\max((1 - p)\, \rho(G)^2, \rho(A)^2)\f$, with
 *   the degenerate bracket \f$[\rho, \rho]\f$. The "dense" reference of the certification is
 *   then a cold Arnoldi run at a tighter tolerance (the dense eigensolve only where no
 *   bracket exists and the matrix is small).
 *
 * Rows and columns are independent (each starts cold), so results do not depend on the
 * thread count.
 */
#include <functional>
#include <memory>
#include <optional>
#include <utility>
#include <vector>

#include "covop/core/summary.hpp"
#include "covop/core/types.hpp"
#include "covop/lyapunov/tolerances.hpp"

namespace covop::lyapunov {

/// Perron root of the Markov operator for one plant over many \f$(p, q)\f$, warm-started.
class MarkovPerronSolver {
 public:
  /// From this state dimension on, the solver is matrix-free (see the header comment);
  /// below it, dense (the \f$2\, n(n+1)/2\f$ matrix is at most 90 x 90).
  static constexpr int kMatrixFreeMinN = 9;

  MarkovPerronSolver(const Matrix& A, const Matrix& closed_loop);
  ~MarkovPerronSolver();
  MarkovPerronSolver(MarkovPerronSolver&&) noexcept;
  MarkovPerronSolver& operator=(MarkovPerronSolver&&) noexcept;
  /// \f$\rho(\mathcal{A}_{\mathrm{markov}}(p, q))\f$. With a warm start (the last call's state)
  /// it runs a few
  /// shift-and-invert steps (dense) or a short Arnoldi run (matrix-free); `cold()`
  /// forgets it.
  double spectral_radius(double p, double q);
  void cold() { warm_ = false; }
  bool matrix_free() const { return static_cast<bool>(krylov_); }
  /// The reference value of \f$\rho(\mathcal{A}_{\mathrm{markov}}(p, q))\f$ for certification:
  /// the dense eigensolve alone (eigenvalues only; of the transposed matrix with `transposed`,
  /// a second evaluation whose rounding differs). Matrix-free: a tight Arnoldi run (the
  /// closed forms on the edges), and with `transposed` the dense eigensolve of
  /// \f$M^{\mathsf T}\f$ when \f$2\, n(n+1)/2 \le 2000\f$, NaN (no second opinion) above. Leaves
  /// the warm state alone and
  /// is not counted as a fallback.
  double dense_spectral_radius(double p, double q, bool transposed = false) const;
  /// A two-sided bound on \f$\rho(\mathcal{A}_{\mathrm{markov}}(p, q))\f$ (Collatz-Wielandt for
  /// a map that preserves the cone of pairs of positive semidefinite matrices): with
  /// \f$V = (V_{\mathrm{ON}}, V_{\mathrm{OFF}})\f$ positive definite (the Perron vector),
  /// \f$T(V) \ge \mathrm{lo}\, V\f$ and \f$T(V) \le \mathrm{hi}\, V\f$ in the Loewner order, so
  /// \f$\mathrm{lo} \le \rho \le \mathrm{hi}\f$, with lo, hi the extreme eigenvalues of
  /// \f$V_j^{-1/2}\, T(V)_j\, V_j^{-1/2}\f$. nullopt when the Perron vector has a singular block
  /// (a reducible map, e.g. \f$q = 0\f$), except in matrix-free mode on the edges \f$p = 0\f$ and
  /// \f$q = 0\f$, where the closed form is exact and the bracket is \f$[\rho, \rho]\f$.
  std::optional<std::pair<double, double>> perron_bracket(double p, double q) const;
  /// Whether \f$\rho(\mathcal{A}_{\mathrm{markov}}(p, q))\f$ is proved (or, where no proof
  /// exists, estimated) to lie within `tolerance` of 1. Dense: the bracket above inside
  /// \f$[1 - \mathrm{tol}, 1 + \mathrm{tol}]\f$; without one, the dense eigenvalues of \f$M\f$ and
  /// of \f$M^{\mathsf T}\f$ both within tol. Matrix-free: the closed form on the edges; else the
  /// bracket of a tight Arnoldi run; else (a nearly singular Perron vector makes the bracket
  /// wide) the first-order error bound
  /// \f$|\lambda - 1| + \|T v - \lambda v\| / |u^{\mathsf T} v| \le \mathrm{tol}\f$ with unit right
  /// and left Perron vectors \f$v, u\f$ (the left one from Arnoldi on the adjoint, whose
  /// eigenvalue must agree within tol).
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
  int grid = 100;     ///< N: \f$p, q \in \{1/N, \dots, 1\}\f$
  int threads = 1;    ///< rows are split over threads; results are identical for any count
  /// The root search stops at this bracket width in \f$p\f$ (or \f$q\f$) (the boundary is asked
  /// to \f$10^{-10}\f$).
  double boundary_tolerance = kRegionBoundaryWidth;
  /// A boundary point is reported only with \f$|\rho - 1|\f$ below this (else refined or
  /// dropped).
  double certify_tolerance = kRegionCertifyResidual;
  /// Called with the fraction of the work done (0..1), serialised across threads, after
  /// each row and column; may be empty. For progress bars: it must not throw.
  std::function<void(double)> progress;
  void validate() const;  ///< InputError "Struct.member: rule, got value" (covop::option_error)
};

/// How a boundary point was found: bisection in \f$p\f$ along a row \f$q\f$ = const, or in
/// \f$q\f$ along a column \f$p\f$ = const.
enum class BoundaryTrace { kAlongP, kAlongQ };
const char* to_string(BoundaryTrace traced);  ///< "p" | "q"

struct BoundaryPoint {
  double q = 0;
  double p = 0;
  double rho = 0;  ///< \f$\rho\f$ at the reported point (dense eigensolve, inside the
                   ///< certified bracket)
  BoundaryTrace traced = BoundaryTrace::kAlongP;
  int curve = 0;   ///< index into MarkovRegion::curves
};

/// One connected piece of the contour \f$\rho = 1\f$: `boundary[first, first + count)`, in
/// order.
struct BoundaryCurve {
  std::size_t first = 0;
  std::size_t count = 0;
  bool closed = false;  ///< the last point joins the first (the curve is a loop)
};

/// Fractions of the \f$N^2\f$ grid points; the five sum to 1. The four paper classes count
/// only points where the paper's test gives a verdict; `paper_no_verdict` the others (the
/// whole grid when \f$\|A - BL\|_2 \ge 1\f$, where Theorems 13/16 do not apply).
struct RegionAreas {
  double both_stable = 0;
  double both_unstable = 0;
  double paper_stable_exact_unstable = 0;
  double paper_unstable_exact_stable = 0;
  double paper_no_verdict = 0;
  double exact_stable = 0;  ///< \f$\rho < 1\f$, whatever the paper says
};

struct MarkovRegion {
  std::vector<double> p_grid, q_grid;
  Matrix rho;                            ///< `rho(i, j)` at (\f$p\f$ = `p_grid[j]`,
                                         ///< \f$q\f$ = `q_grid[i]`)
  /// Certified crossings, curve after curve, each curve in order along it.
  std::vector<BoundaryPoint> boundary;
  std::vector<BoundaryCurve> curves;
  /// Crossings found on the grid but not certified (\f$|\rho - 1| >\f$ certify_tolerance after
  /// refinement), so left out of `boundary`.
  long boundary_dropped = 0;
  std::optional<double> paper_ratio;     ///< null when \f$\|A - BL\|_2 \ge 1\f$ (no paper verdict)
  RegionAreas areas;
  long dense_fallbacks = 0;
  /// relative_residual: \f$\max |\rho - 1|\f$ over the reported boundary points. Dropped
  /// crossings are counted above and named in the message; they are not a failure.
  Summary summary;
};

/// The paper's verdict at \f$(p, q)\f$: \f$p/q < \mathrm{ratio}\f$ (false when it does not
/// apply).
bool paper_markov_stable(const std::optional<double>& ratio, double p, double q);
/// The paper's verdict at \f$(p, q)\f$, or nullopt where its test does not apply (no ratio).
std::optional<bool> paper_markov_verdict(const std::optional<double>& ratio, double p, double q);

MarkovRegion markov_region(const Matrix& A, const Matrix& closed_loop,
                           const MarkovRegionOptions& options = {});

}  // namespace covop::lyapunov
