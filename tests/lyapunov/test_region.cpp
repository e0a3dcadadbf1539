// Admissible Markov loss regions (the exact mode-coupled operator, Costa, Fragoso & Marques 2005, Thm 3.9): the grid of rho(A_markov(p, q)) against
// the scalar closed form, the exact boundary rho = 1 (a contour traced in p and in q,
// ordered along its curves, every point certified) against the closed-form roots, the
// areas against an independent classification, thread-count invariance, and the
// warm-started Perron solver against the dense eigensolve on vector plants.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "covop/lyapunov/markov.hpp"
#include "covop/lyapunov/region.hpp"
#include "covop/lyapunov/stability.hpp"
#include "lyapunov/fixtures.hpp"
#include "support/random_loops.hpp"
#include "support/random_systems.hpp"
#include "support/tolerances.hpp"

using covop::testing::kAreaSum;
using covop::testing::kArnoldiVsDense;
using covop::testing::kBoundaryP;
using covop::testing::kBoundaryRho;
using covop::testing::kClosedFormRounding;
using covop::testing::kDenseEigenSmall;
using covop::testing::kPerronStopRule;
using covop::testing::kPerronVsDense;

namespace covop::lyapunov {
namespace {

using covop::testing::kEps;

// The paper's scalar loop (paper-markov-scalar*.json, fixtures.hpp): alpha = 3.3,
// c = alpha - b l = 0.4.
constexpr double kAlpha = 3.3;
constexpr double kClosed = 0.4;
constexpr double kAlpha2 = kAlpha * kAlpha;    // 10.89
constexpr double kClosed2 = kClosed * kClosed;  // 0.16
/// Theorems 13/16 for the scalar loop: (1 - c^2) / (alpha^2 - 1) = 0.84 / 9.89.
constexpr double kPaperRatio = 0.84 / 9.89;
/// docs/theory.md §2.2: every q <= 1 - 1/alpha^2 (~0.9082) is unstable for every p > 0.
constexpr double kLongBurstQ = 1.0 - 1.0 / kAlpha2;

/// A Rayleigh quotient with residual r is an exact eigenvalue of M - r x^T, so its error
/// is <= kappa(rho) ||r|| to first order; 2x covers the second-order term.
constexpr double kFirstOrderHeadroom = 2.0;

/// The exact scalar test written out from docs/theory.md §2.2 (independent of markov.cpp):
/// (1-p) c^2 < 1, (1-q) alpha^2 < 1 and (1 - (1-p) c^2)(1 - (1-q) alpha^2) > p q c^2 alpha^2.
bool ScalarExactStable(double p, double q) {
  const double on = (1.0 - p) * kClosed2, off = (1.0 - q) * kAlpha2;
  return on < 1.0 && off < 1.0 && (1.0 - on) * (1.0 - off) > p * q * kClosed2 * kAlpha2;
}

/// The root in p of det(I - M(p, q)) = 0 for the 2x2 matrix
/// M = [[(1-p) c^2, q alpha^2], [p c^2, (1-q) alpha^2]]: the determinant is linear in p,
/// (1 - c^2 + p c^2)(1 - (1-q) alpha^2) - p q c^2 alpha^2 = 0, so
/// p*(q) = (1 - c^2)(1 - (1-q) alpha^2) / (c^2 (alpha^2 - 1)).
double ScalarBoundaryP(double q) {
  return (1.0 - kClosed2) * (1.0 - (1.0 - q) * kAlpha2) / (kClosed2 * (kAlpha2 - 1.0));
}

/// First-order error bound of the warm-started Perron root at (p, q) for the scalar loop:
/// kappa(rho) * 1e-14 * max(1, ||M||_inf), kappa = ||x|| ||y|| / |y^T x| from the right
/// and left Perron vectors of the 2x2 matrix M (closed form).
double ScalarPerronErrorBound(double p, double q) {
  const double rho = markov_scalar_spectral_radius(kAlpha, kClosed, p, q);
  Eigen::Matrix2d M;
  M << (1 - p) * kClosed2, q * kAlpha2, p * kClosed2, (1 - q) * kAlpha2;
  // (M - rho I) x = 0 and y^T (M - rho I) = 0, using the first row / first column.
  Eigen::Vector2d x(q * kAlpha2, rho - (1 - p) * kClosed2);
  Eigen::Vector2d y(p * kClosed2, rho - (1 - p) * kClosed2);
  if (x.norm() == 0.0 || y.norm() == 0.0 || std::abs(y.dot(x)) == 0.0) return kClosedFormRounding * rho;
  const double kappa = x.norm() * y.norm() / std::abs(y.dot(x));
  const double stop = kPerronStopRule * std::max(1.0, M.cwiseAbs().rowwise().sum().maxCoeff());
  return kFirstOrderHeadroom * kappa * stop + kClosedFormRounding * rho;
}

MarkovRegion ScalarRegion(int grid, int threads = 1) {
  const covop::testing::PaperScalar loop;
  MarkovRegionOptions options;
  options.grid = grid;
  options.threads = threads;
  return markov_region(loop.A, loop.G, options);
}

/// A seeded random 3x3 pair: rho(A) = 1.2 (unstable plant), rho(G) = 0.6 (stable loop).
struct RandomPair {
  Matrix A, G;
};
RandomPair Random3x3(std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  RandomPair pair;
  pair.A = covop::testing::random_with_spectral_radius(3, 1.2, rng);
  pair.G = covop::testing::random_with_spectral_radius(3, 0.6, rng);
  return pair;
}

// ---- the scalar loop: grid, boundary, areas -----------------------------------------

TEST(RegionScalar, GridMatchesItsDefinition) {
  const int N = 20;
  const MarkovRegion r = ScalarRegion(N);
  ASSERT_EQ(r.p_grid.size(), std::size_t(N));
  ASSERT_EQ(r.q_grid.size(), std::size_t(N));
  ASSERT_EQ(r.rho.rows(), N);
  ASSERT_EQ(r.rho.cols(), N);
  // P, q in {1/N, 2/N, ..., 1}.
  for (int k = 0; k < N; ++k) {
    EXPECT_DOUBLE_EQ(r.p_grid[k], double(k + 1) / N);
    EXPECT_DOUBLE_EQ(r.q_grid[k], double(k + 1) / N);
  }
  EXPECT_TRUE(r.summary.converged()) << r.summary.brief();
  EXPECT_GE(r.summary.seconds, 0.0);
}

TEST(RegionScalar, RhoMatchesTheClosedForm) {
  // docs/theory.md §2.2: rho is the Perron root of the 2x2 matrix. The warm-started iteration
  // returns the two-sided Rayleigh quotient, whose error is the product of the right and
  // left residuals (~1e-28 relative), far inside both its first-order bound
  // (ScalarPerronErrorBound) and the required 1e-12; the closed form rounds at ~64 eps.
  constexpr double kTwoSidedRelative = 1e-12;
  const int N = 100;
  const MarkovRegion r = ScalarRegion(N);
  double worst_relative = 0;
  for (int i = 0; i < N; ++i)
    for (int j = 0; j < N; ++j) {
      const double p = r.p_grid[j], q = r.q_grid[i];
      const double exact = markov_scalar_spectral_radius(kAlpha, kClosed, p, q);
      EXPECT_NEAR(r.rho(i, j), exact, ScalarPerronErrorBound(p, q)) << "p = " << p << ", q = " << q;
      EXPECT_NEAR(r.rho(i, j), exact, kTwoSidedRelative * exact) << "p = " << p << ", q = " << q;
      worst_relative = std::max(worst_relative, std::abs(r.rho(i, j) - exact) / exact);
    }
  ::testing::Test::RecordProperty("worst_relative_error_vs_closed_form", std::to_string(worst_relative));
}

TEST(RegionScalar, NoStablePointWithLongOffBursts) {
  // docs/theory.md §2.2: for q <= 1 - 1/alpha^2 ~ 0.9082,
  // (1-q) alpha^2 >= 1 is a diagonal entry of the nonnegative 2x2 matrix, so rho >= 1.
  ASSERT_NEAR(kLongBurstQ, 0.9082, covop::testing::kQuoted4Digits);  // the quoted reference value
  for (int N : {20, 100}) {
    SCOPED_TRACE("grid " + std::to_string(N));
    const MarkovRegion r = ScalarRegion(N);
    int rows_checked = 0;
    for (int i = 0; i < N; ++i) {
      if (r.q_grid[i] > kLongBurstQ) continue;
      ++rows_checked;
      for (int j = 0; j < N; ++j) EXPECT_GE(r.rho(i, j), 1.0) << "p = " << r.p_grid[j] << ", q = " << r.q_grid[i];
    }
    EXPECT_EQ(rows_checked, int(std::floor(kLongBurstQ * N)));
    // The boundary meets q = 1 - 1/alpha^2 only on the edge p = 0 (rho(0, q) =
    // max(c^2, (1-q) alpha^2)); everywhere else it lies above.
    for (const BoundaryPoint& b : r.boundary) {
      if (b.p == 0.0) {
        EXPECT_NEAR(b.q, kLongBurstQ, kBoundaryP);
      } else {
        EXPECT_GT(b.q, kLongBurstQ) << "crossing at q = " << b.q << ", p = " << b.p;
      }
    }
  }
}

TEST(RegionScalar, BoundaryPointsAreRootsOfTheClosedForm) {
  const int N = 100;
  const MarkovRegion r = ScalarRegion(N);
  // Along p: one crossing for every grid q above the long-burst threshold: rho(p = 0) =
  // max(c^2, (1-q) alpha^2) < 1 there, rho(p = 1) > 1, and det(I - M) is linear in p.
  // The row q = 0 has none: rho(p, 0) >= (1-0) alpha^2 > 1.
  std::vector<double> expected_q;
  for (double q : r.q_grid)
    if (q > kLongBurstQ) {
      ASSERT_GT(ScalarBoundaryP(q), 0.0);
      ASSERT_LT(ScalarBoundaryP(q), 1.0);
      expected_q.push_back(q);
    }
  // Along q: one crossing for every column p = a / N (p = 0 included) left of the root at
  // q = 1, p*(1) = (1 - c^2) / (c^2 (alpha^2 - 1)) ~ 0.5308, at the closed-form root in q.
  const double p_top = ScalarBoundaryP(1.0);
  std::vector<double> expected_p;
  for (int a = 0; a <= N; ++a)
    if (double(a) / N < p_top) expected_p.push_back(double(a) / N);
  std::vector<BoundaryPoint> along_p, along_q;
  for (const BoundaryPoint& b : r.boundary) (b.traced == BoundaryTrace::kAlongP ? along_p : along_q).push_back(b);
  std::sort(along_p.begin(), along_p.end(), [](const auto& x, const auto& y) { return x.q < y.q; });
  std::sort(along_q.begin(), along_q.end(), [](const auto& x, const auto& y) { return x.p < y.p; });
  ASSERT_EQ(along_p.size(), expected_q.size());
  ASSERT_EQ(along_q.size(), expected_p.size());
  EXPECT_EQ(r.boundary_dropped, 0);
  double worst = 0;
  for (std::size_t k = 0; k < along_p.size(); ++k) {
    const BoundaryPoint& b = along_p[k];
    SCOPED_TRACE("along p, q = " + std::to_string(b.q));
    EXPECT_EQ(b.q, expected_q[k]);  // grid values, copied
    EXPECT_LE(std::abs(b.rho - 1.0), kBoundaryRho);
    EXPECT_NEAR(b.p, ScalarBoundaryP(b.q), kBoundaryP);
    EXPECT_NEAR(markov_scalar_spectral_radius(kAlpha, kClosed, b.p, b.q), 1.0, kBoundaryRho);
  }
  for (std::size_t k = 0; k < along_q.size(); ++k) {
    const BoundaryPoint& b = along_q[k];
    SCOPED_TRACE("along q, p = " + std::to_string(b.p));
    EXPECT_EQ(b.p, expected_p[k]);  // grid values, copied
    EXPECT_LE(std::abs(b.rho - 1.0), kBoundaryRho);
    // The root in q of the same linear determinant: 1 - (1-q) alpha^2 = p c^2 (alpha^2 - 1) / (1 - c^2).
    const double q_root = 1.0 - (1.0 - b.p * kClosed2 * (kAlpha2 - 1.0) / (1.0 - kClosed2)) / kAlpha2;
    EXPECT_NEAR(b.q, q_root, kBoundaryP);
    EXPECT_NEAR(markov_scalar_spectral_radius(kAlpha, kClosed, b.p, b.q), 1.0, kBoundaryRho);
  }
  for (const BoundaryPoint& b : r.boundary) worst = std::max(worst, std::abs(b.rho - 1.0));
  // The summary's residual is the worst |rho - 1| over the boundary (region.hpp).
  EXPECT_DOUBLE_EQ(r.summary.relative_residual, worst);
  EXPECT_LE(r.summary.relative_residual, kBoundaryRho);
}

/// The curves partition `boundary` in order, each point carries its curve's index, and
/// consecutive points of a curve (and the last and first of a closed one) lie on the
/// edges of one grid cell of side 1/N: they are neighbours along the contour.
void ExpectOrderedAlongCurves(const MarkovRegion& r) {
  const int N = static_cast<int>(r.p_grid.size());
  // A cell's edges: both coordinates within one spacing (plus the rounding of k / N).
  const double cell = 1.0 / N + 4 * kEps;
  std::size_t next = 0;
  for (std::size_t c = 0; c < r.curves.size(); ++c) {
    const BoundaryCurve& curve = r.curves[c];
    EXPECT_EQ(curve.first, next) << "curve " << c;
    ASSERT_GT(curve.count, 0u) << "curve " << c;
    next = curve.first + curve.count;
    for (std::size_t k = curve.first; k < next; ++k) EXPECT_EQ(r.boundary[k].curve, int(c)) << k;
    for (std::size_t k = curve.first + 1; k < next; ++k) {
      EXPECT_LE(std::abs(r.boundary[k].p - r.boundary[k - 1].p), cell) << "curve " << c << ", point " << k;
      EXPECT_LE(std::abs(r.boundary[k].q - r.boundary[k - 1].q), cell) << "curve " << c << ", point " << k;
    }
    if (curve.closed) {
      EXPECT_GE(curve.count, 3u);
      EXPECT_LE(std::abs(r.boundary[next - 1].p - r.boundary[curve.first].p), cell) << "curve " << c;
      EXPECT_LE(std::abs(r.boundary[next - 1].q - r.boundary[curve.first].q), cell) << "curve " << c;
    }
  }
  EXPECT_EQ(next, r.boundary.size());
}

/// Every grid cell [a/N, (a+1)/N] x [b/N, (b+1)/N] (a, b = 0..N-1, the edges p = 0 and
/// q = 0 included) whose corners the predicate `stable` splits has a boundary point on its
/// edges. Returns the number of such cells.
template <typename Stable>
int ExpectAPointInEveryCrossedCell(const MarkovRegion& r, Stable stable) {
  const int N = static_cast<int>(r.p_grid.size());
  const double slack = 4 * kEps;  // k / N rounding
  int crossed = 0;
  for (int b = 0; b < N; ++b)
    for (int a = 0; a < N; ++a) {
      const bool s = stable(double(a) / N, double(b) / N);
      if (s == stable(double(a + 1) / N, double(b) / N) && s == stable(double(a) / N, double(b + 1) / N) &&
          s == stable(double(a + 1) / N, double(b + 1) / N))
        continue;
      ++crossed;
      const bool has = std::any_of(r.boundary.begin(), r.boundary.end(), [&](const BoundaryPoint& x) {
        return x.p >= double(a) / N - slack && x.p <= double(a + 1) / N + slack && x.q >= double(b) / N - slack &&
               x.q <= double(b + 1) / N + slack;
      });
      EXPECT_TRUE(has) << "no boundary point in the cell p in [" << a << ", " << a + 1 << "]/N, q in [" << b << ", "
                       << b + 1 << "]/N";
    }
  return crossed;
}

TEST(RegionScalar, BoundaryIsOneCurveThroughEveryCrossedCell) {
  // The paper's scalar loop: the exact boundary is the straight segment p = p*(q) from
  // (0, 1 - 1/alpha^2) to (p*(1), 1), steep in the (p, q) square (dq/dp ~ 0.17): tracing
  // in p along the rows alone gives one point per row above q = 0.908, i.e. 6 on a 60 grid.
  // As a contour it is one open curve with a point in every cell it crosses.
  const int N = 60;
  const MarkovRegion r = ScalarRegion(N);
  ASSERT_EQ(r.curves.size(), 1u);
  EXPECT_FALSE(r.curves[0].closed);
  EXPECT_EQ(r.boundary_dropped, 0);
  ExpectOrderedAlongCurves(r);
  const int crossed = ExpectAPointInEveryCrossedCell(r, ScalarExactStable);
  // The segment spans p in [0, 0.531] (32 columns) and q in [0.908, 1] (6 rows).
  EXPECT_GE(crossed, 32);
  EXPECT_GT(r.boundary.size(), 30u);
  for (const BoundaryPoint& b : r.boundary)
    EXPECT_NEAR(markov_scalar_spectral_radius(kAlpha, kClosed, b.p, b.q), 1.0, kBoundaryRho) << b.p << ", " << b.q;
  // Its ends: on the edge p = 0 at q = 1 - 1/alpha^2 (rho(0, q) = max(c^2, (1-q) alpha^2)),
  // and on the top edge q = 1 at p*(1).
  const BoundaryPoint &first = r.boundary.front(), &last = r.boundary.back();
  const BoundaryPoint& at_p0 = first.p == 0.0 ? first : last;
  const BoundaryPoint& at_top = first.p == 0.0 ? last : first;
  EXPECT_EQ(at_p0.p, 0.0);
  EXPECT_NEAR(at_p0.q, kLongBurstQ, kBoundaryP);
  EXPECT_EQ(at_top.q, 1.0);
  EXPECT_NEAR(at_top.p, ScalarBoundaryP(1.0), kBoundaryP);
}

TEST(RegionScalar, HorizontalBoundaryIsTracedInQ) {
  // A deadbeat loop (c = 0): M = [[0, q alpha^2], [0, (1-q) alpha^2]], rho = (1-q) alpha^2
  // whatever p is, so the boundary is the horizontal line q = 1 - 1/alpha^2 (0.5556 for
  // alpha = 1.5). No row crosses it, so tracing in p finds nothing; in q every column does.
  const double alpha = 1.5;
  const double q_line = 1.0 - 1.0 / (alpha * alpha);
  const int N = 20;
  MarkovRegionOptions options;
  options.grid = N;
  const MarkovRegion r = markov_region(Matrix::Constant(1, 1, alpha), Matrix::Zero(1, 1), options);
  ASSERT_EQ(r.boundary.size(), std::size_t(N + 1));  // the columns p = 0, 1/N, ..., 1
  ASSERT_EQ(r.curves.size(), 1u);
  EXPECT_EQ(r.boundary_dropped, 0);
  ExpectOrderedAlongCurves(r);
  for (const BoundaryPoint& b : r.boundary) {
    EXPECT_EQ(b.traced, BoundaryTrace::kAlongQ);
    EXPECT_NEAR(b.q, q_line, kBoundaryP) << "p = " << b.p;
    EXPECT_LE(std::abs(b.rho - 1.0), kBoundaryRho) << "p = " << b.p;
  }
  // Ordered along the line: p runs monotonically from one end to the other.
  const bool increasing = r.boundary.front().p < r.boundary.back().p;
  for (std::size_t k = 1; k < r.boundary.size(); ++k)
    EXPECT_EQ(r.boundary[k].p > r.boundary[k - 1].p, increasing) << k;
  ExpectAPointInEveryCrossedCell(r, [&](double, double q) { return (1.0 - q) * alpha * alpha < 1.0; });
}

TEST(RegionVector, PendulumBoundaryIsOrderedAlongItsCurves) {
  const covop::testing::Pendulum pendulum;  // several crossings per row for some q
  MarkovRegionOptions options;
  options.grid = 40;
  const MarkovRegion r = markov_region(pendulum.A, pendulum.G, options);
  ASSERT_FALSE(r.boundary.empty());
  ExpectOrderedAlongCurves(r);
  // The reference verdict for the crossed cells: the dense eigensolve at the corners.
  ExpectAPointInEveryCrossedCell(
      r, [&](double p, double q) { return spectral_radius(MarkovOperator(pendulum.A, pendulum.G, p, q)).value < 1.0; });
}

TEST(RegionScalar, AreasMatchAnIndependentClassification) {
  const int N = 100;
  const MarkovRegion r = ScalarRegion(N);
  ASSERT_TRUE(r.paper_ratio.has_value());
  EXPECT_NEAR(*r.paper_ratio, kPaperRatio, kClosedFormRounding);
  long both_stable = 0, both_unstable = 0, paper_only = 0, exact_only = 0;
  for (int i = 0; i < N; ++i)
    for (int j = 0; j < N; ++j) {
      const double p = double(j + 1) / N, q = double(i + 1) / N;
      const bool exact = ScalarExactStable(p, q);
      const bool paper = p / q < kPaperRatio;
      EXPECT_EQ(r.rho(i, j) < 1.0, exact) << "p = " << p << ", q = " << q;
      (exact && paper ? both_stable : !exact && !paper ? both_unstable : paper ? paper_only : exact_only) += 1;
    }
  const double total = double(N) * N;
  EXPECT_DOUBLE_EQ(r.areas.both_stable, both_stable / total);
  EXPECT_DOUBLE_EQ(r.areas.both_unstable, both_unstable / total);
  EXPECT_DOUBLE_EQ(r.areas.paper_stable_exact_unstable, paper_only / total);
  EXPECT_DOUBLE_EQ(r.areas.paper_unstable_exact_stable, exact_only / total);
  EXPECT_EQ(r.areas.paper_no_verdict, 0.0);  // ||A - BL||_2 = 0.4 < 1: a verdict everywhere
  EXPECT_DOUBLE_EQ(r.areas.exact_stable, (both_stable + exact_only) / total);
  EXPECT_NEAR(r.areas.both_stable + r.areas.both_unstable + r.areas.paper_stable_exact_unstable +
                  r.areas.paper_unstable_exact_stable + r.areas.paper_no_verdict,
              1.0, kAreaSum);
  // The paper's test is neither necessary nor sufficient (docs/theory.md §2.2): both kinds of
  // disagreement occur on this grid, e.g. (0.05, 0.9) and (0.5, 1.0).
  EXPECT_GT(paper_only, 0);
  EXPECT_GT(exact_only, 0);
}

TEST(RegionScalar, ReferencePointsOnTheGrid) {
  // (p, q) = (0.05, 0.9): rho = 1.16630239098, paper says stable;
  // (0.5, 1.0): rho = 0.974237657130, paper says unstable. Both lie on the 20-point grid.
  const MarkovRegion r = ScalarRegion(20);
  const auto at = [&](double p, double q) { return r.rho(int(std::lround(q * 20)) - 1, int(std::lround(p * 20)) - 1); };
  // Quoted to 12 significant digits; the grid value carries the Perron iteration's first-order error.
  EXPECT_NEAR(at(0.05, 0.9), 1.16630239098, covop::testing::kQuoted12Digits + ScalarPerronErrorBound(0.05, 0.9));
  EXPECT_NEAR(at(0.5, 1.0), 0.974237657130, covop::testing::kQuoted12Digits + ScalarPerronErrorBound(0.5, 1.0));
  EXPECT_TRUE(paper_markov_stable(r.paper_ratio, 0.05, 0.9));
  EXPECT_FALSE(paper_markov_stable(r.paper_ratio, 0.5, 1.0));
}

// ---- threads --------------------------------------------------------------------------

void ExpectIdentical(const MarkovRegion& a, const MarkovRegion& b) {
  EXPECT_TRUE(a.rho == b.rho) << "rho differs (max diff " << (a.rho - b.rho).cwiseAbs().maxCoeff() << ")";
  ASSERT_EQ(a.boundary.size(), b.boundary.size());
  for (std::size_t k = 0; k < a.boundary.size(); ++k) {
    EXPECT_EQ(a.boundary[k].q, b.boundary[k].q) << k;
    EXPECT_EQ(a.boundary[k].p, b.boundary[k].p) << k;
    EXPECT_EQ(a.boundary[k].rho, b.boundary[k].rho) << k;
    EXPECT_EQ(a.boundary[k].curve, b.boundary[k].curve) << k;
    EXPECT_EQ(a.boundary[k].traced, b.boundary[k].traced) << k;
  }
  ASSERT_EQ(a.curves.size(), b.curves.size());
  for (std::size_t c = 0; c < a.curves.size(); ++c) {
    EXPECT_EQ(a.curves[c].first, b.curves[c].first) << c;
    EXPECT_EQ(a.curves[c].count, b.curves[c].count) << c;
    EXPECT_EQ(a.curves[c].closed, b.curves[c].closed) << c;
  }
  EXPECT_EQ(a.boundary_dropped, b.boundary_dropped);
  EXPECT_EQ(a.areas.both_stable, b.areas.both_stable);
  EXPECT_EQ(a.areas.both_unstable, b.areas.both_unstable);
  EXPECT_EQ(a.areas.paper_stable_exact_unstable, b.areas.paper_stable_exact_unstable);
  EXPECT_EQ(a.areas.paper_unstable_exact_stable, b.areas.paper_unstable_exact_stable);
  EXPECT_EQ(a.dense_fallbacks, b.dense_fallbacks);
}

TEST(RegionThreads, ResultsIdenticalForOneTwoThreeThreads) {
  // region.hpp: rows start cold, so results do not depend on the thread count (bit for bit).
  const covop::testing::PaperScalar scalar;
  const RandomPair random = Random3x3(1);
  for (const auto& [name, A, G, grid] :
       {std::tuple<std::string, Matrix, Matrix, int>{"scalar", scalar.A, scalar.G, 41},
        std::tuple<std::string, Matrix, Matrix, int>{"random 3x3", random.A, random.G, 23}}) {
    SCOPED_TRACE(name);
    MarkovRegionOptions options;
    options.grid = grid;
    options.threads = 1;
    const MarkovRegion one = markov_region(A, G, options);
    for (int threads : {2, 3}) {
      SCOPED_TRACE(std::to_string(threads) + " threads");
      options.threads = threads;
      ExpectIdentical(one, markov_region(A, G, options));
    }
  }
}

TEST(RegionThreads, MoreThreadsThanRows) {
  // threads > grid: the pool is capped at the row count; the result is unchanged.
  const MarkovRegion one = ScalarRegion(3, 1);
  ExpectIdentical(one, ScalarRegion(3, 8));
}

// ---- vector plants: warm-started Perron vs dense ---------------------------------------

/// Walks the rows q = 1/N..1 left to right as markov_region does (cold at each row) and
/// compares every warm value with the dense eigensolve of the Markov operator.
void CheckRowsAgainstDense(const Matrix& A, const Matrix& G, int N) {
  MarkovPerronSolver solver(A, G);
  long crossings = 0;
  double worst = 0;
  for (int i = 1; i <= N; ++i) {
    solver.cold();
    double previous = -1;
    for (int j = 1; j <= N; ++j) {
      const double p = double(j) / N, q = double(i) / N;
      const double warm = solver.spectral_radius(p, q);
      const SpectralRadius dense = spectral_radius(MarkovOperator(A, G, p, q));
      ASSERT_TRUE(dense.summary.converged()) << dense.summary.brief();
      EXPECT_NEAR(warm, dense.value, kPerronVsDense * dense.value) << "p = " << p << ", q = " << q;
      worst = std::max(worst, std::abs(warm - dense.value) / dense.value);
      if (previous >= 0 && ((previous < 1.0) != (warm < 1.0))) ++crossings;
      previous = warm;
    }
  }
  EXPECT_EQ(solver.evaluations(), long(N) * N);
  // Each row's first point is a cold start, hence dense by design; the warm steps that
  // fall back (no positive-definite certificate, or no convergence in 30 steps) must be
  // rare, otherwise the warm start buys nothing. Bar: at most 5% of the warm evaluations.
  const long cold_starts = N;
  const long warm_evaluations = long(N) * (N - 1);
  EXPECT_GE(solver.dense_fallbacks(), cold_starts);
  EXPECT_LE(solver.dense_fallbacks() - cold_starts, warm_evaluations / 20)
      << solver.dense_fallbacks() << " fallbacks, " << N << " rows, " << crossings << " crossings";
  ::testing::Test::RecordProperty("dense_fallbacks", std::to_string(solver.dense_fallbacks()));
  ::testing::Test::RecordProperty("grid_crossings", std::to_string(crossings));
  ::testing::Test::RecordProperty("worst_relative_vs_dense", std::to_string(worst));
}

TEST(MarkovPerronSolver, PendulumRowsAgreeWithDense) {
  const covop::testing::Pendulum pendulum;
  CheckRowsAgainstDense(pendulum.A, pendulum.G, 20);
}

TEST(MarkovPerronSolver, RandomThreeByThreeRowsAgreeWithDense) {
  const RandomPair pair = Random3x3(1);
  CheckRowsAgainstDense(pair.A, pair.G, 30);
}

TEST(MarkovPerronSolver, ColdStartIsTheDenseEigensolve) {
  // A cold call is one dense eigensolve (counted as a fallback) and so is exact to the
  // dense eigensolver's rounding.
  const covop::testing::Pendulum pendulum;
  MarkovPerronSolver solver(pendulum.A, pendulum.G);
  EXPECT_EQ(solver.dense_fallbacks(), 0);
  EXPECT_EQ(solver.evaluations(), 0);
  // Pendulum-2x2.json as Markov with p = 0.1, q = 0.6: exact rho = 0.857187724620.
  const double rho = solver.spectral_radius(0.1, 0.6);
  EXPECT_NEAR(rho, 0.857187724620, covop::testing::kQuoted12Digits);
  EXPECT_EQ(solver.dense_fallbacks(), 1);
  EXPECT_EQ(solver.evaluations(), 1);
  // The same point again, warm: a converged shift-invert step, no new fallback.
  EXPECT_NEAR(solver.spectral_radius(0.1, 0.6), rho, kPerronVsDense * rho);
  EXPECT_EQ(solver.dense_fallbacks(), 1);
  solver.cold();
  solver.spectral_radius(0.1, 0.6);
  EXPECT_EQ(solver.dense_fallbacks(), 2);
}

TEST(RegionVector, BoundaryAndGridAgreeWithDense) {
  // The region's boundary points and grid values of vector plants against the dense
  // eigensolve (|rho - 1| <= 1e-9 at the boundary).
  const covop::testing::Pendulum pendulum;
  const RandomPair random = Random3x3(1);
  for (const auto& [name, A, G] : {std::tuple<std::string, Matrix, Matrix>{"pendulum", pendulum.A, pendulum.G},
                                   std::tuple<std::string, Matrix, Matrix>{"random 3x3", random.A, random.G}}) {
    SCOPED_TRACE(name);
    MarkovRegionOptions options;
    options.grid = 20;
    const MarkovRegion r = markov_region(A, G, options);
    ASSERT_FALSE(r.boundary.empty());
    for (const BoundaryPoint& b : r.boundary) {
      EXPECT_LE(std::abs(b.rho - 1.0), kBoundaryRho) << "q = " << b.q << ", p = " << b.p;
      const double dense = spectral_radius(MarkovOperator(A, G, b.p, b.q)).value;
      EXPECT_LE(std::abs(dense - 1.0), kBoundaryRho + kDenseEigenSmall) << "q = " << b.q << ", p = " << b.p;
    }
    for (int i = 0; i < options.grid; ++i)
      for (int j = 0; j < options.grid; ++j) {
        const double dense = spectral_radius(MarkovOperator(A, G, r.p_grid[j], r.q_grid[i])).value;
        EXPECT_NEAR(r.rho(i, j), dense, kPerronVsDense * dense) << "p = " << r.p_grid[j] << ", q = " << r.q_grid[i];
      }
    // Dense solves by design (region.cpp): each of the N + 1 rows (q = 0 included) starts
    // cold, the row q = 0 is block triangular (its Perron vector has a zero block, so no
    // certificate: N + 1 more), and each traced crossing starts cold. Warm failures on top
    // of those stay below as many again.
    const long cold = 2L * (options.grid + 1) + long(r.boundary.size()) + r.boundary_dropped;
    EXPECT_LE(r.dense_fallbacks, 2 * cold) << r.dense_fallbacks << " fallbacks, " << cold << " cold starts";
  }
}

TEST(RegionVector, PendulumHasNoPaperVerdict) {
  // ||A - BL||_2 = 1.741887705921 >= 1: the paper's test does not apply, so its verdict is
  // "none" at every grid point, not "unstable": the four paper classes are empty and
  // paper_no_verdict is the whole grid; the exact split is kept in exact_stable.
  const covop::testing::Pendulum pendulum;
  MarkovRegionOptions options;
  options.grid = 20;
  const MarkovRegion r = markov_region(pendulum.A, pendulum.G, options);
  EXPECT_FALSE(r.paper_ratio.has_value());
  EXPECT_EQ(r.areas.both_stable, 0.0);
  EXPECT_EQ(r.areas.both_unstable, 0.0);
  EXPECT_EQ(r.areas.paper_stable_exact_unstable, 0.0);
  EXPECT_EQ(r.areas.paper_unstable_exact_stable, 0.0);
  EXPECT_EQ(r.areas.paper_no_verdict, 1.0);
  long stable = 0;
  for (int i = 0; i < options.grid; ++i)
    for (int j = 0; j < options.grid; ++j) stable += r.rho(i, j) < 1.0;
  ASSERT_GT(stable, 0);
  EXPECT_DOUBLE_EQ(r.areas.exact_stable, stable / 400.0);
  EXPECT_FALSE(paper_markov_verdict(r.paper_ratio, 0.5, 0.5).has_value());
}

// ---- defective plants: certify or drop ----------------------------------------------------

TEST(RegionDefective, EveryPointIsCertifiedTheRestDroppedAndCounted) {
  // A defective loop: A the companion matrix of (z - 1.2)^3 (one 3x3 Jordan block,
  // rho(A) = 1.2), B = e3 and the deadbeat gain L = A's last row, so A - BL is the shift
  // (one 3x3 Jordan block at 0). On the edge p = 0 the map is block triangular and
  // rho(0, q) = (1 - q) rho(A)^2, so the boundary meets that edge at q = 1 - 1/1.44; there
  // the root is the OFF block's, a defective eigenvalue of P -> A P A^T (a 5x5 Jordan
  // block on symmetric matrices), which a dense eigensolve resolves only to about
  // eps^(1/5) ~ 1e-3, and whose Perron vector (x x^T, x the eigenvector of A) is singular:
  // no point there can be certified to 1e-9, so that crossing is dropped and counted.
  const Matrix A{{0, 1, 0}, {0, 0, 1}, {1.728, -4.32, 3.6}};
  const Matrix G{{0, 1, 0}, {0, 0, 1}, {0, 0, 0}};
  MarkovRegionOptions options;
  options.grid = 10;
  const MarkovRegion r = markov_region(A, G, options);
  EXPECT_GE(r.boundary_dropped, 1);
  ASSERT_FALSE(r.boundary.empty());
  ExpectOrderedAlongCurves(r);
  MarkovPerronSolver solver(A, G);
  int bracketed = 0;
  for (const BoundaryPoint& b : r.boundary) {
    SCOPED_TRACE("p = " + std::to_string(b.p) + ", q = " + std::to_string(b.q));
    EXPECT_GT(b.p, 0.0);  // the crossing on p = 0 is the one that cannot be certified
    EXPECT_LE(std::abs(b.rho - 1.0), kBoundaryRho);
    // The certificate again: a Collatz-Wielandt bracket inside [1 - 1e-9, 1 + 1e-9], or,
    // where the Perron vector has a singular block (e.g. q = 1 here: V_OFF = p G V_ON G^T
    // with G of rank 2), the dense eigenvalues of M and M^T both within 1e-9 of 1.
    const auto bracket = solver.perron_bracket(b.p, b.q);
    if (bracket) {
      ++bracketed;
      EXPECT_GE(bracket->first, 1.0 - kBoundaryRho);
      EXPECT_LE(bracket->second, 1.0 + kBoundaryRho);
      EXPECT_LE(bracket->first, b.rho + kDenseEigenSmall);
      EXPECT_GE(bracket->second, b.rho - kDenseEigenSmall);
    } else {
      EXPECT_LE(std::abs(solver.dense_spectral_radius(b.p, b.q) - 1.0), kBoundaryRho);
      EXPECT_LE(std::abs(solver.dense_spectral_radius(b.p, b.q, /*transposed=*/true) - 1.0), kBoundaryRho);
    }
  }
  EXPECT_GT(bracketed, 0);
  EXPECT_LE(r.summary.relative_residual, kBoundaryRho);
  EXPECT_NE(r.summary.message.find(std::to_string(r.boundary_dropped) + " crossings dropped"), std::string::npos)
      << r.summary.message;
}

TEST(RegionDefective, PerronBracketHoldsTheSpectralRadius) {
  // Collatz-Wielandt on a regular point: the bracket contains rho and is narrow enough to
  // certify (certification needs a width below 2e-9; the Perron vector is interior and
  // accurate here, so the width is first order in its round-off).
  const covop::testing::Pendulum pendulum;
  MarkovPerronSolver solver(pendulum.A, pendulum.G);
  const auto bracket = solver.perron_bracket(0.1, 0.6);
  ASSERT_TRUE(bracket.has_value());
  const double rho = 0.857187724620;  // pendulum-2x2.json as Markov (0.1, 0.6), quoted to 12 digits
  EXPECT_LE(bracket->first, rho + covop::testing::kQuoted12Digits);
  EXPECT_GE(bracket->second, rho - covop::testing::kQuoted12Digits);
  EXPECT_LE(bracket->second - bracket->first, kBoundaryRho);
  ::testing::Test::RecordProperty("bracket_width", std::to_string(bracket->second - bracket->first));
  // q = 0: OFF absorbs, the map is block triangular, the Perron vector has a zero block.
  EXPECT_FALSE(solver.perron_bracket(0.3, 0.0).has_value());
}

// ---- options and the paper's verdict ---------------------------------------------------

/// Expects std::invalid_argument whose message names `field`.
template <typename F>
void ExpectInvalidNaming(F&& call, const std::string& field) {
  try {
    call();
    ADD_FAILURE() << "no exception; expected one naming " << field;
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
  }
}

TEST(RegionOptions, GridBelowTwoThrows) {
  MarkovRegionOptions options;
  options.grid = 1;
  ExpectInvalidNaming([&] { options.validate(); }, "MarkovRegionOptions.grid");
  options.grid = 0;
  ExpectInvalidNaming([&] { options.validate(); }, "MarkovRegionOptions.grid");
  // markov_region validates before any work.
  const covop::testing::PaperScalar loop;
  options.grid = 1;
  ExpectInvalidNaming([&] { markov_region(loop.A, loop.G, options); }, "MarkovRegionOptions.grid");
  options.grid = 2;
  EXPECT_NO_THROW(options.validate());
}

TEST(RegionOptions, ThreadsBelowOneThrows) {
  MarkovRegionOptions options;
  options.threads = 0;
  ExpectInvalidNaming([&] { options.validate(); }, "MarkovRegionOptions.threads");
  options.threads = -3;
  ExpectInvalidNaming([&] { options.validate(); }, "MarkovRegionOptions.threads");
  options.threads = 1;
  EXPECT_NO_THROW(options.validate());
}

TEST(RegionOptions, DefaultsAreValid) {
  const MarkovRegionOptions options;
  EXPECT_EQ(options.grid, 100);
  EXPECT_EQ(options.threads, 1);
  EXPECT_LE(options.boundary_tolerance, kBoundaryP);  // 1e-10 in p
  EXPECT_EQ(options.certify_tolerance, kBoundaryRho);
  EXPECT_NO_THROW(options.validate());
}

TEST(RegionOptions, CertifyToleranceMustBePositive) {
  MarkovRegionOptions options;
  options.certify_tolerance = 0;
  ExpectInvalidNaming([&] { options.validate(); }, "MarkovRegionOptions.certify_tolerance");
}

TEST(RegionOptions, ProgressReachesOneMonotonically) {
  // The callback sees the fraction of lines (N + 1 rows, N + 1 columns) done, serialised,
  // with any thread count.
  const covop::testing::PaperScalar loop;
  for (int threads : {1, 3}) {
    std::vector<double> seen;
    MarkovRegionOptions options;
    options.grid = 10;
    options.threads = threads;
    options.progress = [&](double f) { seen.push_back(f); };
    markov_region(loop.A, loop.G, options);
    ASSERT_EQ(seen.size(), std::size_t(2 * (options.grid + 1))) << threads;
    EXPECT_TRUE(std::is_sorted(seen.begin(), seen.end())) << threads;
    EXPECT_GT(seen.front(), 0.0);
    EXPECT_EQ(seen.back(), 1.0);
  }
}

TEST(RegionPaperVerdict, NullRatioCertifiesNothing) {
  // ||A - BL||_2 >= 1: no ratio, so no point is paper-stable, not even p = 0.
  const std::optional<double> none;
  for (double p : {0.0, 0.01, 0.5, 1.0})
    for (double q : {0.0, 0.5, 1.0}) EXPECT_FALSE(paper_markov_stable(none, p, q)) << p << ", " << q;
}

TEST(RegionPaperVerdict, PZeroIsStableForAPositiveRatio) {
  // p = 0: the loop never drops; p/q = 0 < ratio for every q, q = 0 included (no 0/0).
  for (double q : {0.0, 0.3, 1.0}) EXPECT_TRUE(paper_markov_stable(kPaperRatio, 0.0, q)) << q;
}

TEST(RegionPaperVerdict, QZeroWithLossesIsUnstable) {
  // q = 0, p > 0: OFF is absorbing, p/q = +inf, never below a finite ratio.
  for (double p : {1e-9, 0.05, 1.0}) EXPECT_FALSE(paper_markov_stable(kPaperRatio, p, 0.0)) << p;
}

TEST(RegionPaperVerdict, StrictInequalityAndAgreementWithRatioTest) {
  // p/q < ratio, strictly: 0.25 / 0.5 = 0.5 exactly in binary.
  EXPECT_FALSE(paper_markov_stable(0.5, 0.25, 0.5));
  EXPECT_TRUE(paper_markov_stable(0.5, 0.25 * (1 - kEps), 0.5));
  // The region's verdict and analyze's (paper::markov_ratio_test) are the same rule.
  const covop::testing::PaperScalar loop;
  for (int i = 0; i <= 20; ++i)
    for (int j = 0; j <= 20; ++j) {
      const double p = j / 20.0, q = i / 20.0;
      const paper::MarkovRatioTest t = paper::markov_ratio_test(loop.A, loop.G, p, q);
      ASSERT_TRUE(t.applies);
      EXPECT_EQ(paper_markov_stable(t.ratio_bound, p, q), t.mean_square_stable) << p << ", " << q;
      EXPECT_EQ(paper_markov_stable(kPaperRatio, p, q), p == 0.0 || (q > 0 && p / q < kPaperRatio)) << p << ", " << q;
    }
}

// ---- matrix-free solver (n >= MarkovPerronSolver::kMatrixFreeMinN) ------------------------

/// A 10-state seeded loop (the benchmarks' generator): matrix-free in the region solver,
/// while the dense eigensolve of its 110 x 110 Markov matrix is still a cheap reference.
/// rho(A) = 1.2, so the edge p = 0 is unstable for q < 1 - 1/1.44 and the boundary
/// crosses the grid.
testing::RandomLoop TenStateLoop() { return testing::random_loop(10, 1, 3); }

double DenseMarkovRadius(const Matrix& A, const Matrix& G, double p, double q) {
  const SpectralRadius r = spectral_radius(MarkovOperator(A, G, p, q));
  EXPECT_EQ(r.summary.method_used, "dense");
  return r.value;
}

TEST(RegionMatrixFree, GridAndBoundaryAgreeWithDense) {
  const testing::RandomLoop loop = TenStateLoop();
  ASSERT_TRUE(MarkovPerronSolver(loop.A, loop.G).matrix_free());
  MarkovRegionOptions options;
  options.grid = 8;
  const MarkovRegion r = markov_region(loop.A, loop.G, options);
  EXPECT_NE(r.summary.method_used.find("Arnoldi"), std::string::npos) << r.summary.method_used;
  EXPECT_GT(r.summary.operator_applications, 0);
  for (int i = 0; i < options.grid; ++i)
    for (int j = 0; j < options.grid; ++j) {
      const double dense = DenseMarkovRadius(loop.A, loop.G, r.p_grid[j], r.q_grid[i]);
      EXPECT_NEAR(r.rho(i, j), dense, kArnoldiVsDense * dense) << "p = " << r.p_grid[j] << ", q = " << r.q_grid[i];
    }
  ASSERT_FALSE(r.boundary.empty());
  EXPECT_EQ(r.boundary_dropped, 0);
  for (const BoundaryPoint& b : r.boundary) {
    EXPECT_LE(std::abs(b.rho - 1.0), kBoundaryRho) << "q = " << b.q << ", p = " << b.p;
    EXPECT_LE(std::abs(DenseMarkovRadius(loop.A, loop.G, b.p, b.q) - 1.0), kBoundaryRho + kArnoldiVsDense)
        << "q = " << b.q << ", p = " << b.p;
  }
  ExpectOrderedAlongCurves(r);
}

TEST(RegionMatrixFree, EdgesAreTheBlockTriangularClosedForms) {
  // p = 0: Q_OFF' = (1 - q) A Q_OFF A^T does not see Q_ON, so rho = max(rho(G)^2,
  // (1 - q) rho(A)^2); q = 0: likewise max((1 - p) rho(G)^2, rho(A)^2) (region.hpp).
  const testing::RandomLoop loop = TenStateLoop();
  const double g2 = std::pow(loop.G.eigenvalues().cwiseAbs().maxCoeff(), 2);
  const double a2 = std::pow(loop.A.eigenvalues().cwiseAbs().maxCoeff(), 2);
  MarkovPerronSolver solver(loop.A, loop.G);
  for (double x : {0.1, 0.5, 1.0}) {
    SCOPED_TRACE("x = " + std::to_string(x));
    const double on_edge = solver.spectral_radius(0.0, x), off_edge = solver.spectral_radius(x, 0.0);
    EXPECT_NEAR(on_edge, std::max(g2, (1.0 - x) * a2), 8 * kEps);
    EXPECT_NEAR(off_edge, std::max((1.0 - x) * g2, a2), 8 * kEps);
    // And against the dense eigensolve of the whole map (an independent computation).
    EXPECT_NEAR(on_edge, DenseMarkovRadius(loop.A, loop.G, 0.0, x), kArnoldiVsDense * on_edge);
    EXPECT_NEAR(off_edge, DenseMarkovRadius(loop.A, loop.G, x, 0.0), kArnoldiVsDense * off_edge);
    // The closed form is exact, so its bracket is the point itself.
    const auto bracket = solver.perron_bracket(0.0, x);
    ASSERT_TRUE(bracket.has_value());
    EXPECT_EQ(bracket->first, on_edge);
    EXPECT_EQ(bracket->second, on_edge);
  }
  EXPECT_EQ(solver.dense_fallbacks(), 0);
  EXPECT_EQ(solver.operator_applications(), 0);  // no Arnoldi run on the edges
}

TEST(RegionMatrixFree, WarmRowsAgreeWithDenseWithoutFallbacks) {
  // A row walked as markov_region walks it: each point warm-started from its neighbour's
  // Perron vector; every value certified by a Collatz-Wielandt bracket, none falls back.
  const testing::RandomLoop loop = TenStateLoop();
  MarkovPerronSolver solver(loop.A, loop.G);
  const long before = solver.operator_applications();
  for (double q : {0.4, 0.8}) {
    solver.cold();
    for (int a = 1; a <= 10; ++a) {
      const double p = a / 10.0;
      const double dense = DenseMarkovRadius(loop.A, loop.G, p, q);
      EXPECT_NEAR(solver.spectral_radius(p, q), dense, kArnoldiVsDense * dense) << "p = " << p << ", q = " << q;
    }
  }
  EXPECT_EQ(solver.dense_fallbacks(), 0);
  EXPECT_GT(solver.operator_applications(), before);
}

TEST(RegionMatrixFree, CertifyAcceptsCrossingsOnly) {
  const testing::RandomLoop loop = TenStateLoop();
  MarkovRegionOptions options;
  options.grid = 6;
  const MarkovRegion r = markov_region(loop.A, loop.G, options);
  ASSERT_FALSE(r.boundary.empty());
  MarkovPerronSolver solver(loop.A, loop.G);
  for (const BoundaryPoint& b : r.boundary) EXPECT_TRUE(solver.certify(b.p, b.q, kBoundaryRho)) << b.p << ", " << b.q;
  // Grid points with |rho - 1| > 1e-3 (a million times the tolerance) must not be
  // certified; at least one such point must exist for the check to mean anything.
  int checked = 0;
  for (int i = 0; i < options.grid; ++i)
    for (int j = 0; j < options.grid; ++j)
      if (std::abs(r.rho(i, j) - 1.0) > 1e-3) {
        ++checked;
        EXPECT_FALSE(solver.certify(r.p_grid[j], r.q_grid[i], kBoundaryRho));
      }
  EXPECT_GT(checked, 0);
}

TEST(RegionMatrixFree, ResultsIdenticalForOneAndTwoThreads) {
  const testing::RandomLoop loop = TenStateLoop();
  MarkovRegionOptions options;
  options.grid = 6;
  options.threads = 1;
  const MarkovRegion one = markov_region(loop.A, loop.G, options);
  options.threads = 2;
  ExpectIdentical(one, markov_region(loop.A, loop.G, options));
}

}  // namespace
}  // namespace covop::lyapunov
