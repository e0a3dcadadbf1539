#pragma once
// Admissible loss regions (issue 3, DESIGN.md 2.2).
//
// Markov: rho(A_markov(p, q)) on the grid p, q in {1/N, ..., 1}, the exact boundary
// rho = 1 traced in p for every grid q by bracketing on the grid (p = 0 included) and
// bisection, the paper's line p/q = ratio (Theorems 13/16), and the fractions of grid
// points stable by both, unstable by both, or by only one of the two tests.
//
// Speed: a dense eigensolve per grid point (~40-100 us at n = 4) is too slow for a
// 200 x 200 grid, so each row warm-starts a shift-and-invert Perron iteration from its
// neighbour's root and eigenvector. An eigenvector with positive definite blocks proves
// that its eigenvalue is the spectral radius (a cone-preserving map's interior
// eigenvector belongs to rho — Krein-Rutman); without that certificate the point falls
// back to the dense eigensolve. The root is the two-sided Rayleigh quotient of the right
// and left iterates, iterated until both eigen-residuals are below 1e-14 ||M||_inf.
// Rows are independent (each starts cold), so results do
// not depend on the thread count.
#include <optional>
#include <vector>

#include "covop/core/summary.hpp"
#include "covop/core/types.hpp"

namespace covop::lyapunov {

/// Perron root of the Markov operator for one plant over many (p, q), warm-started.
class MarkovPerronSolver {
 public:
  MarkovPerronSolver(const Matrix& A, const Matrix& closed_loop);
  /// rho(A_markov(p, q)). With a warm start (the last call's state) it runs a few
  /// shift-and-invert steps; `cold()` forgets it.
  double spectral_radius(double p, double q);
  void cold() { warm_ = false; }
  long dense_fallbacks() const { return dense_fallbacks_; }
  long evaluations() const { return evaluations_; }

 private:
  double dense(const Matrix& M);
  Matrix MG_, MA_;  ///< svec forms of P -> G P G^T and P -> A P A^T
  int n_;
  bool warm_ = false;
  double lambda_ = 0;
  Vector v_, u_;  ///< right and left Perron vectors of the last point
  long dense_fallbacks_ = 0, evaluations_ = 0;
};

struct MarkovRegionOptions {
  int grid = 100;     ///< N: p, q in {1/N, ..., 1}
  int threads = 1;    ///< rows are split over threads; results are identical for any count
  /// Bisection stops at this width in p (issue 3 asks for 1e-10).
  double boundary_tolerance = 1e-12;
  void validate() const;  ///< throws std::invalid_argument naming the field
};

struct BoundaryPoint {
  double q = 0;
  double p = 0;
  double rho = 0;  ///< rho at the reported point (|rho - 1| is the residual)
};

struct RegionAreas {
  double both_stable = 0;
  double both_unstable = 0;
  double paper_stable_exact_unstable = 0;
  double paper_unstable_exact_stable = 0;
};

struct MarkovRegion {
  std::vector<double> p_grid, q_grid;
  Matrix rho;                            ///< rho(i, j) at (p = p_grid[j], q = q_grid[i])
  std::vector<BoundaryPoint> boundary;   ///< every crossing, sorted by q then p
  std::optional<double> paper_ratio;     ///< null when ||A - BL||_2 >= 1 (no paper verdict)
  RegionAreas areas;
  long dense_fallbacks = 0;
  Summary summary;  ///< relative_residual: max |rho - 1| over the boundary points
};

/// The paper's verdict at (p, q): p/q < ratio (false when it does not apply).
bool paper_markov_stable(const std::optional<double>& ratio, double p, double q);

MarkovRegion markov_region(const Matrix& A, const Matrix& closed_loop,
                           const MarkovRegionOptions& options = {});

}  // namespace covop::lyapunov
