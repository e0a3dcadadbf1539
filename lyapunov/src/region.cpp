// Markov loss regions (see region.hpp).
#include "covop/lyapunov/region.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <limits>
#include <mutex>
#include <stdexcept>
#include <string>
#include <thread>

#include <Eigen/Eigenvalues>

#include "covop/core/option_error.hpp"
#include "covop/core/linalg.hpp"
#include "covop/lyapunov/markov.hpp"
#include "covop/lyapunov/operator.hpp"
#include "covop/lyapunov/stability.hpp"
#include "covop/lyapunov/tolerances.hpp"
#include "krylov.hpp"
#include "schur_pair.hpp"

namespace covop::lyapunov {

/// The matrix-free state: the Schur pair, rho(G)^2 and rho(A)^2 for the edge closed forms.
struct MarkovPerronSolver::Krylov {
  Krylov(const Matrix& A, const Matrix& G)
      : pair(A, G), rho_G2(std::pow(covop::spectral_radius(G), 2)), rho_A2(std::pow(covop::spectral_radius(A), 2)) {}
  internal::SchurPair pair;
  double rho_G2, rho_A2;
  /// rho on the edges, where the map is block triangular: at p = 0 (ON is absorbing, OFF
  /// feeds ON) Q_ON' = G Q_ON G^T + q A Q_OFF A^T, Q_OFF' = (1 - q) A Q_OFF A^T, so
  /// rho = max(rho(G)^2, (1 - q) rho(A)^2); at q = 0 (OFF absorbing) likewise
  /// max((1 - p) rho(G)^2, rho(A)^2).
  std::optional<double> closed_form(double p, double q) const {
    if (p == 0.0) return std::max(rho_G2, (1.0 - q) * rho_A2);
    if (q == 0.0) return std::max((1.0 - p) * rho_G2, rho_A2);
    return std::nullopt;
  }
  /// The identity pair (svec, Schur basis): the cold start.
  Vector identity() const { return internal::svec_identity(pair.n(), 2); }
#ifdef COVOP_WITH_SPECTRA
  /// One Arnoldi run of `product` from `start`; the result carries a bracket only when
  /// the Perron vector is positive definite in both blocks.
  template <class Op>
  static SpectralRadius run_on(const Op& product, const Vector& start, double tolerance, int subspace,
                               Vector* perron, long& applications) {
    SpectralRadiusOptions options;
    options.arnoldi_tolerance = tolerance;
    options.arnoldi_subspace = subspace;
    SpectralRadius r;
    try {
      r = internal::arnoldi_spectral_radius(product, options, &start, perron);
    } catch (const std::runtime_error& error) {
      r.summary.termination = Termination::kNumericalFailure;
      r.summary.message = error.what();
    }
    applications += product.applications;
    return r;
  }
  SpectralRadius run(double p, double q, const Vector& start, double tolerance, int subspace,
                     Vector* perron, long& applications) const {
    return run_on(internal::MarkovSchurProduct(pair, p, q), start, tolerance, subspace, perron, applications);
  }
#endif
};

/// Arnoldi tolerances of the matrix-free mode: the grid and bisection runs, and the
/// reference and certification runs (tolerances.hpp says why).
constexpr double kWarmTolerance = internal::kWarmArnoldiTolerance;
constexpr double kReferenceTolerance = internal::kReferenceArnoldiTolerance;
/// Krylov subspace of a warm-started run (the start is nearly the answer) and of a cold one.
constexpr int kWarmSubspace = 12;
constexpr int kColdSubspace = 20;

MarkovPerronSolver::MarkovPerronSolver(const Matrix& A, const Matrix& closed_loop)
    : A_(A), G_(closed_loop), n_(static_cast<int>(A.rows())) {
#ifdef COVOP_WITH_SPECTRA
  if (n_ >= kMatrixFreeMinN) krylov_ = std::make_unique<Krylov>(A, closed_loop);
#endif
  if (!krylov_) {
    MG_ = congruence_svec(closed_loop);
    MA_ = congruence_svec(A);
  }
}

MarkovPerronSolver::~MarkovPerronSolver() = default;

Vector MarkovPerronSolver::start_vector() const { return warm_ ? v_ : krylov_->identity(); }
MarkovPerronSolver::MarkovPerronSolver(MarkovPerronSolver&&) noexcept = default;
MarkovPerronSolver& MarkovPerronSolver::operator=(MarkovPerronSolver&&) noexcept = default;

double MarkovPerronSolver::dense(const Matrix& M) {
  ++dense_fallbacks_;
  Eigen::EigenSolver<Matrix> eig(M, /*computeEigenvectors=*/true);
  Eigen::Index top = 0;
  eig.eigenvalues().cwiseAbs().maxCoeff(&top);
  lambda_ = std::abs(eig.eigenvalues()(top));
  v_ = eig.eigenvectors().col(top).real();
  if (v_.sum() < 0) v_ = -v_;
  const double norm = v_.norm();
  warm_ = norm > 0 && std::isfinite(lambda_);
  if (warm_) {
    v_ /= norm;
    // The left Perron vector (of M^T) seeds the two-sided estimate of later calls.
    Eigen::EigenSolver<Matrix> left(M.transpose(), /*computeEigenvectors=*/true);
    Eigen::Index top_left = 0;
    left.eigenvalues().cwiseAbs().maxCoeff(&top_left);
    u_ = left.eigenvectors().col(top_left).real();
    if (u_.sum() < 0) u_ = -u_;
    u_ /= std::max(u_.norm(), kTinyScale);
  }
  return lambda_;
}

Matrix MarkovPerronSolver::assemble(double p, double q) const {
  if (krylov_) return MarkovOperator(A_, G_, p, q).to_dense_svec();
  const Eigen::Index d = MG_.rows();
  Matrix M(2 * d, 2 * d);
  M << (1.0 - p) * MG_, q * MA_, p * MG_, (1.0 - q) * MA_;
  return M;
}

double MarkovPerronSolver::dense_spectral_radius(double p, double q, bool transposed) const {
  constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
  if (krylov_ && !transposed) {
    if (const auto exact = krylov_->closed_form(p, q)) return *exact;
#ifdef COVOP_WITH_SPECTRA
    const Vector start = start_vector();
    const SpectralRadius r = krylov_->run(p, q, start, kReferenceTolerance, kColdSubspace, nullptr, applications_);
    if (r.summary.converged() && r.summary.relative_residual <= internal::kEigenpairResidual) return r.value;
#endif
    const SpectralRadius safe = covop::lyapunov::spectral_radius(MarkovOperator(A_, G_, p, q));
    return safe.summary.converged() ? safe.value : kNaN;
  }
  if (krylov_ && 2 * svec_size(n_) > 2000) return kNaN;
  const Matrix M = assemble(p, q);
  Eigen::EigenSolver<Matrix> eig(transposed ? Matrix(M.transpose()) : M, /*computeEigenvectors=*/false);
  if (eig.info() != Eigen::Success) return kNaN;
  return eig.eigenvalues().cwiseAbs().maxCoeff();
}

std::optional<std::pair<double, double>> MarkovPerronSolver::perron_bracket(double p, double q) const {
  if (krylov_) {
    if (const auto exact = krylov_->closed_form(p, q)) return std::make_pair(*exact, *exact);
#ifdef COVOP_WITH_SPECTRA
    const Vector start = start_vector();
    const SpectralRadius r = krylov_->run(p, q, start, kReferenceTolerance, kColdSubspace, nullptr, applications_);
    if (r.summary.converged() && r.lower && r.upper) return std::make_pair(*r.lower, *r.upper);
#endif
    return std::nullopt;
  }
  const Matrix M = assemble(p, q);
  Eigen::EigenSolver<Matrix> eig(M, /*computeEigenvectors=*/true);
  if (eig.info() != Eigen::Success) return std::nullopt;
  Eigen::Index top = 0;
  eig.eigenvalues().cwiseAbs().maxCoeff(&top);
  Vector v = eig.eigenvectors().col(top).real();
  const Vector Tv = M * v;
  return internal::cone_bracket(v.data(), Tv.data(), n_, 2);
}

bool MarkovPerronSolver::certify(double p, double q, double tolerance) const {
  if (!krylov_) {
    // Dense: the Collatz-Wielandt bracket; where the Perron vector has a singular block,
    // the dense eigenvalues of M and of M^T both within the tolerance.
    if (const auto bracket = perron_bracket(p, q))
      return bracket->first >= 1.0 - tolerance && bracket->second <= 1.0 + tolerance;
    return std::abs(dense_spectral_radius(p, q) - 1.0) <= tolerance &&
           std::abs(dense_spectral_radius(p, q, /*transposed=*/true) - 1.0) <= tolerance;
  }
  if (const auto exact = krylov_->closed_form(p, q)) return std::abs(*exact - 1.0) <= tolerance;
#ifdef COVOP_WITH_SPECTRA
  const Vector start = start_vector();
  Vector v;
  const SpectralRadius right = krylov_->run(p, q, start, kReferenceTolerance, kColdSubspace, &v, applications_);
  if (!right.summary.converged() || v.size() != start.size()) return false;
  if (right.lower && right.upper && *right.lower >= 1.0 - tolerance && *right.upper <= 1.0 + tolerance)
    return true;
  // No tight bracket: a nearly singular Perron vector (a nearly reducible map; the bracket's
  // width is the eigen-residual over the smallest eigenvalue of its blocks, 1e-10 relative
  // on lightly coupled random plants). Then the first-order error bound of a simple
  // eigenvalue, |lambda - rho| <~ kappa ||T v - lambda v|| with kappa = 1 / |u^T v| for
  // unit right and left Perron vectors v, u (u from Arnoldi on the adjoint), and the
  // left run's eigenvalue must agree.
  Vector u;
  const internal::MarkovSchurAdjoint adjoint(krylov_->pair, p, q);
  const SpectralRadius left =
      Krylov::run_on(adjoint, krylov_->identity(), kReferenceTolerance, kColdSubspace, &u, applications_);
  if (!left.summary.converged() || u.size() != v.size()) return false;
  const internal::MarkovSchurProduct product(krylov_->pair, p, q);
  Vector tv(v.size());
  product.perform_op(v.data(), tv.data());
  applications_ += product.applications;
  const double overlap = std::abs(u.dot(v));
  if (!(overlap > 0)) return false;
  const double lambda = u.dot(tv) / u.dot(v);
  const double error = (tv - lambda * v).norm() / overlap;
  return std::abs(lambda - 1.0) + error <= tolerance && std::abs(left.value - lambda) <= tolerance;
#else
  return false;
#endif
}

double MarkovPerronSolver::matrix_free_radius(double p, double q) {
  if (const auto exact = krylov_->closed_form(p, q)) return *exact;  // warm state kept
#ifdef COVOP_WITH_SPECTRA
  const Vector start = start_vector();
  Vector perron;
  const SpectralRadius r =
      krylov_->run(p, q, start, kWarmTolerance, warm_ ? kWarmSubspace : kColdSubspace, &perron, applications_);
  // A converged run with an accurate eigenpair gives rho: Arnoldi resolves the largest
  // modulus, whichever eigenvector carries it. A real top eigenvector seeds the next point
  // (its blocks need not be numerically definite: on nearly reducible maps the Perron
  // vector's smallest eigenvalues are ~1e-10 of its norm, below rounding; certification
  // of boundary points is separate, see certify).
  if (r.summary.converged() && r.summary.relative_residual <= internal::kEigenpairResidual && r.value >= 0) {
    if (perron.size() == start.size()) {
      v_ = perron;
      warm_ = true;
    }
    lambda_ = r.value;
    return r.value;
  }
#endif
  ++dense_fallbacks_;
  warm_ = false;
  // The safeguarded path (dense up to 2 n(n+1)/2 = 2000, else Arnoldi with a budgeted
  // power bracket): its value is its best estimate even when not converged.
  const SpectralRadius safe = covop::lyapunov::spectral_radius(MarkovOperator(A_, G_, p, q));
  return safe.value >= 0 ? safe.value : std::numeric_limits<double>::quiet_NaN();
}

double MarkovPerronSolver::spectral_radius(double p, double q) {
  ++evaluations_;
  if (krylov_) return matrix_free_radius(p, q);
  const Eigen::Index d = MG_.rows();
  const Matrix M = assemble(p, q);
  if (!warm_) return dense(M);

  // Shift-and-invert from just above the neighbour's root: the Perron root is the
  // largest real eigenvalue, so a shift above it makes it the nearest one. The same LU
  // drives the right (M) and left (M^T) iterations; the two-sided Rayleigh quotient
  // u^T M v / u^T v is then accurate to the product of both residuals, i.e. to
  // round-off even for the very non-normal matrices of bursty chains.
  const double scale = std::max(lambda_, kTinyScale);
  const double shift = lambda_ + internal::kInverseIterationShift * scale + kTinyScale;
  Eigen::PartialPivLU<Matrix> lu(M - shift * Matrix::Identity(2 * d, 2 * d));
  Vector v = v_, u = u_;
  double lambda = lambda_;
  constexpr int kMaxSteps = 30;
  // Stop when both eigen-residuals are at round-off relative to ||M||_inf (1e-14: about
  // 45 eps for these small dense matrices).
  const double tolerance =
      internal::kInverseIterationResidual * std::max(1.0, M.cwiseAbs().rowwise().sum().maxCoeff());
  bool converged = false;
  for (int step = 0; step < kMaxSteps; ++step) {
    Vector x = lu.solve(v);
    Vector y = lu.transpose().solve(u);
    const double nx = x.norm(), ny = y.norm();
    if (!(nx > 0) || !(ny > 0) || !std::isfinite(nx) || !std::isfinite(ny)) break;
    x /= nx;
    y /= ny;
    if (x.sum() < 0) x = -x;
    if (y.sum() < 0) y = -y;
    const Vector Mx = M * x;
    const Vector My = M.transpose() * y;
    const double overlap = y.dot(x);
    if (!(std::abs(overlap) > internal::kTwoSidedOverlap)) break;
    lambda = y.dot(Mx) / overlap;
    v = x;
    u = y;
    if ((Mx - lambda * x).norm() <= tolerance && (My - lambda * y).norm() <= tolerance) {
      converged = true;
      break;
    }
  }
  if (converged && lambda > 0) {
    // Certificate: both blocks of the right eigenvector positive definite.
    Matrix block;
    bool interior = true;
    for (int b = 0; b < 2 && interior; ++b) {
      smat(v.data() + b * d, n_, block);
      interior = block.llt().info() == Eigen::Success;
    }
    if (interior) {
      lambda_ = lambda;
      v_ = v;
      u_ = u;
      return lambda;
    }
  }
  return dense(M);
}

void MarkovRegionOptions::validate() const {
  if (grid < 2 || grid > 5000) throw option_error("MarkovRegionOptions.grid", "must be in [2, 5000]", grid);
  if (threads < 1) throw option_error("MarkovRegionOptions.threads", "must be >= 1", threads);
  if (!(boundary_tolerance > 0))
    throw option_error("MarkovRegionOptions.boundary_tolerance", "must be > 0", boundary_tolerance);
  if (!(certify_tolerance > 0)) throw option_error("MarkovRegionOptions.certify_tolerance", "must be > 0", certify_tolerance);
}

const char* to_string(BoundaryTrace traced) { return traced == BoundaryTrace::kAlongP ? "p" : "q"; }

bool paper_markov_stable(const std::optional<double>& ratio, double p, double q) {
  if (!ratio) return false;
  if (std::isinf(*ratio)) return true;  // ||A||_2 <= 1 and ||G||_2 < 1: every mode contracts
  const double r = p == 0.0 ? 0.0 : (q == 0.0 ? std::numeric_limits<double>::infinity() : p / q);
  return r < *ratio;
}

std::optional<bool> paper_markov_verdict(const std::optional<double>& ratio, double p, double q) {
  if (!ratio) return std::nullopt;
  return paper_markov_stable(ratio, p, q);
}

namespace {

/// A sign change of rho - 1 on one cell edge and what became of it.
struct Crossing {
  bool found = false;      ///< the verdicts at the edge's two nodes differ
  bool certified = false;  ///< a point with |rho - 1| <= certify_tolerance was found
  BoundaryPoint point;
};

/// rho = 1 on one cell edge: x in [lo, hi] is p (along_p, q = fixed) or q (p = fixed).
/// Safeguarded regula falsi with the warm solver to `boundary_tolerance`, then certification against the
/// dense eigensolve; if that fails, bisection with the dense eigensolve alone inside the
/// edge (whose dense verdicts must still differ) until |rho - 1| <= certify_tolerance or
/// the bracket is two adjacent doubles.
Crossing trace_edge(MarkovPerronSolver& solver, bool along_p, double fixed, double lo, double hi,
                    bool lo_stable, const MarkovRegionOptions& options) {
  auto warm_at = [&](double x) { return along_p ? solver.spectral_radius(x, fixed) : solver.spectral_radius(fixed, x); };
  auto dense_at = [&](double x) {
    return along_p ? solver.dense_spectral_radius(x, fixed) : solver.dense_spectral_radius(fixed, x);
  };
  auto make = [&](double x, double rho) {
    Crossing c;
    c.found = c.certified = true;
    c.point.p = along_p ? x : fixed;
    c.point.q = along_p ? fixed : x;
    c.point.rho = rho;
    c.point.traced = along_p ? BoundaryTrace::kAlongP : BoundaryTrace::kAlongQ;
    return c;
  };
  // Certified: the Collatz-Wielandt bracket lies within certify_tolerance of 1 (a proof,
  // up to the rounding of a few small products); where the Perron vector has a singular
  // block and no bracket exists, the dense eigenvalues of M and of M^T both within it.
  const auto certified = [&](double x, double rho) {
    if (!(std::abs(rho - 1.0) <= options.certify_tolerance)) return false;
    return along_p ? solver.certify(x, fixed, options.certify_tolerance)
                   : solver.certify(fixed, x, options.certify_tolerance);
  };
  const double edge_lo = lo, edge_hi = hi;
  solver.cold();
  // Illinois regula falsi on f = rho - 1 (warm start at the bracket end), with a
  // bisection step whenever a step fails to halve the bracket: superlinear on the smooth
  // simple roots of a Perron root, never slower than half the speed of bisection. It
  // stops at the bracket width `boundary_tolerance`, or at a point where |f| is at the
  // rounding level of rho (the root is then located as well as rho allows).
  double f_lo = warm_at(lo) - 1.0, f_hi = warm_at(hi) - 1.0;
  double x = 0.5 * (lo + hi);
  bool located = false;
  int side = 0;  // +1: the last two steps moved lo, -1: hi (Illinois halves the other's f)
  double width = hi - lo;
  bool bisect = !(std::isfinite(f_lo) && std::isfinite(f_hi)) || (f_lo < 0) != lo_stable || (f_hi < 0) == lo_stable;
  for (int step = 0; step < 200 && hi - lo > options.boundary_tolerance; ++step) {
    x = bisect ? 0.5 * (lo + hi) : (lo * f_hi - hi * f_lo) / (f_hi - f_lo);
    if (!(x > lo && x < hi)) x = 0.5 * (lo + hi);
    const double f = warm_at(x) - 1.0;
    if (std::abs(f) <= 8 * std::numeric_limits<double>::epsilon()) {
      located = true;
      break;
    }
    if ((f < 0.0) == lo_stable) {
      lo = x;
      f_lo = f;
      if (side == 1) f_hi *= 0.5;
      side = 1;
    } else {
      hi = x;
      f_hi = f;
      if (side == -1) f_lo *= 0.5;
      side = -1;
    }
    bisect = !(hi - lo <= 0.5 * width) || !std::isfinite(f_lo) || !std::isfinite(f_hi);
    width = hi - lo;
  }
  if (!located) x = 0.5 * (lo + hi);
  const double rho = dense_at(x);
  if (certified(x, rho)) return make(x, rho);

  // Refinement with the dense eigensolve alone (the warm verdicts may be what misled).
  Crossing dropped;
  dropped.found = true;
  double a = edge_lo, b = edge_hi;
  const double rho_a = dense_at(a), rho_b = dense_at(b);
  if (!std::isfinite(rho_a) || !std::isfinite(rho_b)) return dropped;
  const bool a_stable = rho_a < 1.0;
  if (a_stable == (rho_b < 1.0)) return dropped;  // no sign change by the reference
  while (true) {
    const double mid = 0.5 * (a + b);
    if (!(mid > a && mid < b)) return dropped;  // adjacent doubles: rho jumps across 1
    const double r = dense_at(mid);
    if (!std::isfinite(r)) return dropped;
    if (certified(mid, r)) return make(mid, r);
    ((r < 1.0) == a_stable ? a : b) = mid;
  }
}

/// Joins the certified crossings into curves, marching-squares style, on the nodes
/// p = a / N, q = b / N (a, b = 0..N). `row[b][a]`: the edge (a, b)-(a+1, b) along p;
/// `col[a][b]`: the edge (a, b)-(a, b+1) along q; `stable(a, b)`: the node verdict;
/// `centre_stable(a, b)`: the verdict at the centre of cell (a, b), for saddle cells.
template <typename Stable, typename Centre>
void chain_curves(int N, const std::vector<std::vector<Crossing>>& row, const std::vector<std::vector<Crossing>>& col,
                  Stable stable, Centre centre_stable, MarkovRegion& region) {
  // Vertex ids: row edges first (b-major), then column edges (a-major).
  const auto row_id = [&](int a, int b) { return long(b) * N + a; };
  const long column_base = long(N + 1) * N;
  const auto col_id = [&](int a, int b) { return column_base + long(a) * N + b; };
  const long vertices = 2 * column_base;
  std::vector<std::array<long, 2>> link(vertices, {-1, -1});
  const auto crossing = [&](long id) -> const Crossing& {
    if (id < column_base) return row[id / N][id % N];
    const long k = id - column_base;
    return col[k / N][k % N];
  };
  const auto join = [&](long u, long v) {
    if (!crossing(u).certified || !crossing(v).certified) return;  // a dropped point breaks the curve
    (link[u][0] < 0 ? link[u][0] : link[u][1]) = v;
    (link[v][0] < 0 ? link[v][0] : link[v][1]) = u;
  };
  for (int b = 0; b < N; ++b)
    for (int a = 0; a < N; ++a) {
      const long bottom = row_id(a, b), top = row_id(a, b + 1), left = col_id(a, b), right = col_id(a + 1, b);
      std::vector<long> cut;
      for (long e : {bottom, right, top, left})
        if (crossing(e).found) cut.push_back(e);
      if (cut.size() == 2) {
        join(cut[0], cut[1]);
      } else if (cut.size() == 4) {
        // Saddle: the corners (a, b) and (a+1, b+1) agree, the other two differ from them.
        if (centre_stable(a, b) == stable(a, b)) {
          join(bottom, right);  // cut off corner (a+1, b)
          join(top, left);      // and corner (a, b+1)
        } else {
          join(bottom, left);
          join(top, right);
        }
      }
    }
  std::vector<char> visited(vertices, 0);
  const auto walk = [&](long start) {
    BoundaryCurve curve;
    curve.first = region.boundary.size();
    long previous = -1, at = start;
    while (at >= 0 && !visited[at]) {
      visited[at] = 1;
      BoundaryPoint point = crossing(at).point;
      point.curve = static_cast<int>(region.curves.size());
      region.boundary.push_back(point);
      const long next = link[at][0] != previous ? link[at][0] : link[at][1];
      previous = at;
      at = next;
    }
    curve.count = region.boundary.size() - curve.first;
    curve.closed = at == start && curve.count >= 3;
    region.curves.push_back(curve);
  };
  // Open curves first, from an end, then loops.
  for (long id = 0; id < vertices; ++id)
    if (crossing(id).certified && !visited[id] && (link[id][0] < 0 || link[id][1] < 0)) walk(id);
  for (long id = 0; id < vertices; ++id)
    if (crossing(id).certified && !visited[id]) walk(id);
}

}  // namespace

MarkovRegion markov_region(const Matrix& A, const Matrix& closed_loop,
                           const MarkovRegionOptions& options) {
  options.validate();
  const auto start = std::chrono::steady_clock::now();
  const int N = options.grid;
  MarkovRegion region;
  for (int k = 1; k <= N; ++k) {
    region.p_grid.push_back(double(k) / N);
    region.q_grid.push_back(double(k) / N);
  }
  const paper::MarkovRatioTest test = paper::markov_ratio_test(A, closed_loop, 0.0, 1.0);
  if (test.applies) region.paper_ratio = test.ratio_bound;

  // Nodes p = a / N, q = b / N, a, b = 0..N: node(b, a). The grid proper is b, a >= 1.
  const auto coordinate = [N](int k) { return double(k) / N; };
  Matrix node(N + 1, N + 1);
  std::vector<std::vector<Crossing>> row(N + 1, std::vector<Crossing>(N));  // row[b][a]: (a,b)-(a+1,b)
  std::vector<std::vector<Crossing>> col(N + 1, std::vector<Crossing>(N));  // col[a][b]: (a,b)-(a,b+1)

  // Lines (rows, then columns) are dealt to threads in a fixed interleaving; each line
  // starts cold, so the results do not depend on the thread count.
  const int threads = std::min(options.threads, N + 1);
  std::vector<long> fallbacks(threads, 0), applied(threads, 0);
  long lines_done = 0;
  std::mutex progress_mutex;
  const double lines_total = 2.0 * (N + 1);
  const auto tick = [&] {
    if (!options.progress) return;
    std::lock_guard<std::mutex> lock(progress_mutex);
    options.progress(++lines_done / lines_total);
  };
  const auto stable = [&](int a, int b) { return node(b, a) < 1.0; };
  auto run = [&](auto&& line) {
    auto work = [&](int t) {
      MarkovPerronSolver solver(A, closed_loop);
      for (int k = t; k <= N; k += threads) {
        line(solver, k);
        tick();
      }
      fallbacks[t] += solver.dense_fallbacks();
      applied[t] += solver.operator_applications();
    };
    if (threads == 1) {
      work(0);
    } else {
      std::vector<std::thread> pool;
      for (int t = 0; t < threads; ++t) pool.emplace_back(work, t);
      for (auto& th : pool) th.join();
    }
  };
  // Rows q = b / N: rho at every node (p = 0 first, a bracket end), then each crossing in p.
  run([&](MarkovPerronSolver& solver, int b) {
    const double q = coordinate(b);
    solver.cold();
    for (int a = 0; a <= N; ++a) node(b, a) = solver.spectral_radius(coordinate(a), q);
    for (int a = 0; a < N; ++a)
      if (stable(a, b) != stable(a + 1, b))
        row[b][a] = trace_edge(solver, /*along_p=*/true, q, coordinate(a), coordinate(a + 1), stable(a, b), options);
  });
  // Columns p = a / N: each crossing in q (the nodes are known from the rows).
  run([&](MarkovPerronSolver& solver, int a) {
    const double p = coordinate(a);
    for (int b = 0; b < N; ++b)
      if (stable(a, b) != stable(a, b + 1))
        col[a][b] = trace_edge(solver, /*along_p=*/false, p, coordinate(b), coordinate(b + 1), stable(a, b), options);
  });
  for (long f : fallbacks) region.dense_fallbacks += f;
  long applications = 0;
  for (long a : applied) applications += a;
  region.rho = node.bottomRightCorner(N, N);

  for (const auto& line : {&row, &col})
    for (const auto& edges : *line)
      for (const Crossing& c : edges) region.boundary_dropped += c.found && !c.certified;
  MarkovPerronSolver centre(A, closed_loop);
  chain_curves(
      N, row, col, stable,
      [&](int a, int b) { return centre.dense_spectral_radius((a + 0.5) / N, (b + 0.5) / N) < 1.0; }, region);

  long both_stable = 0, both_unstable = 0, paper_only = 0, exact_only = 0, no_verdict = 0, exact_stable = 0;
  for (int i = 0; i < N; ++i)
    for (int j = 0; j < N; ++j) {
      const bool exact = region.rho(i, j) < 1.0;
      exact_stable += exact;
      const std::optional<bool> paper = paper_markov_verdict(region.paper_ratio, region.p_grid[j], region.q_grid[i]);
      if (!paper) {
        ++no_verdict;
        continue;
      }
      ++(exact && *paper ? both_stable : (!exact && !*paper ? both_unstable : (*paper ? paper_only : exact_only)));
    }
  const double total = double(N) * N;
  region.areas = {both_stable / total, both_unstable / total, paper_only / total,
                  exact_only / total,  no_verdict / total,    exact_stable / total};

  double worst = 0;
  for (const auto& b : region.boundary) worst = std::max(worst, std::abs(b.rho - 1.0));
  region.summary.method_requested = "auto";
  region.summary.method_used = centre.matrix_free()
                                   ? "warm-started Arnoldi (matrix-free, Schur basis)"
                                   : "warm-started shift-invert Perron iteration";
  region.summary.operator_applications = applications + centre.operator_applications();
  region.summary.iterations = (N + 1) * (N + 1);
  region.summary.relative_residual = worst;
  region.summary.termination = Termination::kConverged;
  region.summary.message = std::to_string(region.dense_fallbacks) + " dense fallbacks, " +
                           std::to_string(region.boundary.size()) + " boundary points on " +
                           std::to_string(region.curves.size()) + " curves, " +
                           std::to_string(region.boundary_dropped) + " crossings dropped (not certified)";
  region.summary.seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return region;
}

}  // namespace covop::lyapunov
