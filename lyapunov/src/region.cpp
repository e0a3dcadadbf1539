// Markov loss regions (see region.hpp).
#include "covop/lyapunov/region.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <thread>

#include <Eigen/Eigenvalues>

#include "covop/lyapunov/markov.hpp"
#include "covop/lyapunov/operator.hpp"

namespace covop::lyapunov {

MarkovPerronSolver::MarkovPerronSolver(const Matrix& A, const Matrix& closed_loop)
    : MG_(congruence_svec(closed_loop)), MA_(congruence_svec(A)), n_(static_cast<int>(A.rows())) {}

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
    u_ /= std::max(u_.norm(), 1e-300);
  }
  return lambda_;
}

double MarkovPerronSolver::spectral_radius(double p, double q) {
  ++evaluations_;
  const Eigen::Index d = MG_.rows();
  Matrix M(2 * d, 2 * d);
  M << (1.0 - p) * MG_, q * MA_, p * MG_, (1.0 - q) * MA_;
  if (!warm_) return dense(M);

  // Shift-and-invert from just above the neighbour's root: the Perron root is the
  // largest real eigenvalue, so a shift above it makes it the nearest one. The same LU
  // drives the right (M) and left (M^T) iterations; the two-sided Rayleigh quotient
  // u^T M v / u^T v is then accurate to the product of both residuals, i.e. to
  // round-off even for the very non-normal matrices of bursty chains.
  const double scale = std::max(lambda_, 1e-300);
  const double shift = lambda_ + 1e-3 * scale + 1e-300;
  Eigen::PartialPivLU<Matrix> lu(M - shift * Matrix::Identity(2 * d, 2 * d));
  Vector v = v_, u = u_;
  double lambda = lambda_;
  constexpr int kMaxSteps = 30;
  // Stop when both eigen-residuals are at round-off relative to ||M||_inf (1e-14: a few
  // hundred eps for these small dense matrices).
  const double tolerance = 1e-14 * std::max(1.0, M.cwiseAbs().rowwise().sum().maxCoeff());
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
    if (!(std::abs(overlap) > 1e-12)) break;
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
  if (grid < 2 || grid > 5000) throw std::invalid_argument("MarkovRegionOptions::grid: must be in [2, 5000]");
  if (threads < 1) throw std::invalid_argument("MarkovRegionOptions::threads: must be >= 1");
  if (!(boundary_tolerance > 0)) throw std::invalid_argument("MarkovRegionOptions::boundary_tolerance: must be > 0");
}

bool paper_markov_stable(const std::optional<double>& ratio, double p, double q) {
  if (!ratio) return false;
  if (std::isinf(*ratio)) return true;  // ||A||_2 <= 1 and ||G||_2 < 1: every mode contracts
  const double r = p == 0.0 ? 0.0 : (q == 0.0 ? std::numeric_limits<double>::infinity() : p / q);
  return r < *ratio;
}

namespace {

/// One q row: rho on the grid, then every crossing of rho = 1 in p refined by bisection.
void solve_row(MarkovPerronSolver& solver, double q, const std::vector<double>& p_grid,
               double tolerance, double* rho_row, std::vector<BoundaryPoint>& boundary) {
  solver.cold();
  // p = 0 first (a bracket end for crossings below the first grid point).
  std::vector<double> ps = {0.0};
  ps.insert(ps.end(), p_grid.begin(), p_grid.end());
  std::vector<double> rho(ps.size());
  for (std::size_t j = 0; j < ps.size(); ++j) rho[j] = solver.spectral_radius(ps[j], q);
  for (std::size_t j = 1; j < ps.size(); ++j) rho_row[j - 1] = rho[j];
  for (std::size_t j = 0; j + 1 < ps.size(); ++j) {
    if ((rho[j] < 1.0) == (rho[j + 1] < 1.0)) continue;
    double lo = ps[j], hi = ps[j + 1];
    const bool lo_stable = rho[j] < 1.0;
    double rho_mid = rho[j];
    solver.cold();
    solver.spectral_radius(lo, q);  // warm start at the bracket
    while (hi - lo > tolerance) {
      const double mid = 0.5 * (lo + hi);
      rho_mid = solver.spectral_radius(mid, q);
      ((rho_mid < 1.0) == lo_stable ? lo : hi) = mid;
    }
    const double p = 0.5 * (lo + hi);
    boundary.push_back({q, p, solver.spectral_radius(p, q)});
  }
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
  region.rho.resize(N, N);
  const paper::MarkovRatioTest test = paper::markov_ratio_test(A, closed_loop, 0.0, 1.0);
  if (test.applies) region.paper_ratio = test.ratio_bound;

  // Rows are dealt to threads in a fixed interleaving; each row's work is independent.
  const int threads = std::min(options.threads, N);
  std::vector<std::vector<BoundaryPoint>> boundaries(N);
  std::vector<long> fallbacks(threads, 0);
  Matrix rho_rows_major(N, N);  // row i = q_grid[i]
  auto work = [&](int t) {
    MarkovPerronSolver solver(A, closed_loop);
    for (int i = t; i < N; i += threads) {
      Vector row(N);
      solve_row(solver, region.q_grid[i], region.p_grid, options.boundary_tolerance, row.data(),
                boundaries[i]);
      rho_rows_major.row(i) = row.transpose();
    }
    fallbacks[t] = solver.dense_fallbacks();
  };
  if (threads == 1) {
    work(0);
  } else {
    std::vector<std::thread> pool;
    for (int t = 0; t < threads; ++t) pool.emplace_back(work, t);
    for (auto& th : pool) th.join();
  }
  region.rho = rho_rows_major;
  for (auto& b : boundaries) region.boundary.insert(region.boundary.end(), b.begin(), b.end());
  for (long f : fallbacks) region.dense_fallbacks += f;

  long counts[4] = {0, 0, 0, 0};
  for (int i = 0; i < N; ++i)
    for (int j = 0; j < N; ++j) {
      const bool exact = region.rho(i, j) < 1.0;
      const bool paper = paper_markov_stable(region.paper_ratio, region.p_grid[j], region.q_grid[i]);
      ++counts[exact && paper ? 0 : (!exact && !paper ? 1 : (paper ? 2 : 3))];
    }
  const double total = double(N) * N;
  region.areas = {counts[0] / total, counts[1] / total, counts[2] / total, counts[3] / total};

  double worst = 0;
  for (const auto& b : region.boundary) worst = std::max(worst, std::abs(b.rho - 1.0));
  region.summary.method_requested = "auto";
  region.summary.method_used = "warm-started shift-invert Perron iteration";
  region.summary.iterations = N * (N + 1);
  region.summary.relative_residual = worst;
  region.summary.termination = Termination::kConverged;
  region.summary.message = std::to_string(region.dense_fallbacks) + " dense fallbacks";
  region.summary.seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return region;
}

}  // namespace covop::lyapunov
