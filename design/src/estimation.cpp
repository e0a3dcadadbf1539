#include "covop/design/estimation.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <atomic>
#include <chrono>
#include <stdexcept>
#include <thread>

#include <Eigen/Eigenvalues>

#include "covop/core/linalg.hpp"
#include "covop/core/random.hpp"
#include "covop/core/statistics.hpp"
#include "covop/core/text.hpp"
#include "covop/design/riccati.hpp"
#include "covop/design/tolerances.hpp"
#include "covop/lyapunov/stein.hpp"
#include "design_internal.hpp"

namespace covop::design {

namespace {

using internal::shape;

using internal::kEquiblockTolerance;
/// Value-iteration steps one MARE probe of the bisection may take.
constexpr int kMareProbeIterations = 100000;
/// Above this condition number of the unstable eigenvector basis, diagonalizability is
/// not decided numerically.
constexpr double kMaxEigenvectorCondition = 1e8;

void check_shapes(const char* who, const Matrix& A, const Matrix& C) {
  if (A.rows() != A.cols() || C.cols() != A.rows() || C.rows() < 1)
    throw std::invalid_argument(std::string(who) + ": A must be n x n and C p x n, got A " + shape(A) + ", C " + shape(C));
}

}  // namespace

std::optional<bool> non_degenerate(const Matrix& A, const Matrix& C) {
  check_shapes("non_degenerate", A, C);
  const Eigen::ComplexEigenSolver<Matrix> eig(A);
  if (eig.info() != Eigen::Success) return std::nullopt;
  std::vector<int> unstable;
  for (int i = 0; i < A.rows(); ++i)
    if (std::abs(eig.eigenvalues()(i)) >= 1) unstable.push_back(i);
  if (unstable.empty()) return true;
  Eigen::MatrixXcd V(A.rows(), static_cast<Eigen::Index>(unstable.size()));
  for (std::size_t j = 0; j < unstable.size(); ++j) V.col(static_cast<Eigen::Index>(j)) = eig.eigenvectors().col(unstable[j]);
  const Eigen::JacobiSVD<Eigen::MatrixXcd> svd(V);
  const auto& s = svd.singularValues();
  if (!(s(s.size() - 1) > 0) || s(0) / s(s.size() - 1) > kMaxEigenvectorCondition) return std::nullopt;
  // Group by modulus; each group's C V_I must have full column rank.
  std::vector<bool> used(unstable.size(), false);
  const Eigen::MatrixXcd CV = C.cast<std::complex<double>>() * V;
  for (std::size_t a = 0; a < unstable.size(); ++a) {
    if (used[a]) continue;
    const double modulus = std::abs(eig.eigenvalues()(unstable[a]));
    std::vector<Eigen::Index> block;
    for (std::size_t b = a; b < unstable.size(); ++b)
      if (!used[b] && std::abs(std::abs(eig.eigenvalues()(unstable[b])) - modulus) <= kEquiblockTolerance * modulus) {
        used[b] = true;
        block.push_back(static_cast<Eigen::Index>(b));
      }
    Eigen::MatrixXcd columns(CV.rows(), static_cast<Eigen::Index>(block.size()));
    for (std::size_t j = 0; j < block.size(); ++j) columns.col(static_cast<Eigen::Index>(j)) = CV.col(block[j]);
    const Eigen::JacobiSVD<Eigen::MatrixXcd> block_svd(columns);
    const auto& bs = block_svd.singularValues();
    if (static_cast<Eigen::Index>(block.size()) > columns.rows()) return false;
    if (!(bs(bs.size() - 1) > internal::kEquiblockRankTolerance * std::max(1.0, bs(0)))) return false;
  }
  return true;
}

CriticalArrival critical_arrival_probability(const Matrix& A, const Matrix& C, double relative_width) {
  check_shapes("critical_arrival_probability", A, C);
  CriticalArrival out;
  const double rho = spectral_radius(A);
  out.lower = rho <= 1 ? 0.0 : std::max(0.0, 1 - 1 / (rho * rho));
  // The MARE of (A, C) is the modified Riccati equation of the dual (A^T, C^T) with loss
  // probability 1 - lambda: its critical loss probability p_c gives lambda_bar = 1 - p_c.
  // A probe near lambda_bar converges or diverges like 1/|lambda - lambda_bar|: a budget of
  // kMareProbeIterations steps decides all but the probes within ~1e-5 of it, and the
  // bisection then reports the bracket it reached (kMaxIterations) instead of spending
  // seconds on a 2 x 2 plant.
  IntermittentLqOptions probe;
  probe.max_iterations = kMareProbeIterations;
  const RiccatiCriticalProbability dual =
      riccati_critical_probability(A.transpose(), C.transpose(), relative_width, probe);
  out.summary = dual.summary;
  out.summary.method_requested = out.summary.method_used = "bisection on MARE convergence (the dual modified Riccati equation)";
  out.upper = 1 - dual.lower;
  out.upper_bracket = {1 - dual.upper, 1 - dual.lower};
  const int n = static_cast<int>(A.rows());
  if (dual.summary.termination != Termination::kNoSolution) {
    const IntermittentLqResult at = modified_riccati(A.transpose(), C.transpose(), Matrix::Identity(n, n),
                                                     Matrix::Identity(C.rows(), C.rows()), Matrix::Identity(n, n), dual.lower);
    out.upper_residual = at.summary.relative_residual;
  }
  if (dual.summary.termination == Termination::kNoSolution) {
    out.upper = 1;
    out.upper_bracket = {1, 1};
    out.reason = "(A, C) is not detectable: the filter's error grows even with every measurement";
    return out;
  }
  if (rho < 1) {
    out.exact = 0.0;
    out.theorem = "A is Schur: E[P_k] stays bounded even with no measurement";
  } else if (n == 1) {
    out.exact = out.lower;
    out.theorem = "scalar plant: lambda_c = 1 - 1/a^2 (Sinopoli et al. 2004)";
  } else if (C.rows() == n && Eigen::FullPivLU<Matrix>(C).isInvertible()) {
    out.exact = out.lower;
    out.theorem = "C invertible: lambda_c = 1 - 1/rho(A)^2 (Sinopoli et al. 2004)";
  } else if (const std::optional<bool> nd = non_degenerate(A, C); nd && *nd) {
    out.exact = out.lower;
    out.theorem = "non-degenerate (A, C): lambda_c = 1 - 1/rho(A)^2 (Mo & Sinopoli 2012)";
  } else {
    out.reason = nd ? "degenerate (A, C) (an equiblock of unstable eigenvalues of equal modulus that one step of "
                      "C does not observe): lambda_c lies between the bounds and no theorem gives it"
                    : "A's unstable eigenvectors are too ill-conditioned to decide degeneracy: lambda_c lies between the bounds";
  }
  return out;
}

ExpectedCovarianceBounds expected_covariance_bounds(const Matrix& A, const Matrix& C, const Matrix& W, const Matrix& V,
                                                    double lambda) {
  check_shapes("expected_covariance_bounds", A, C);
  const Eigen::Index n = A.rows(), p = C.rows();
  if (W.rows() != n || W.cols() != n || V.rows() != p || V.cols() != p)
    throw std::invalid_argument("expected_covariance_bounds: W must be n x n and V p x p");
  if (!(lambda >= 0 && lambda <= 1)) throw std::invalid_argument("expected_covariance_bounds: lambda must be in [0, 1]");
  ExpectedCovarianceBounds out;
  const double rho = spectral_radius(A);
  if ((1 - lambda) * rho * rho < 1) {
    lyapunov::SteinSolution s = lyapunov::solve_stein(A, W, 1 - lambda);
    out.lower_summary = s.summary;
    if (s.summary.converged() || s.summary.termination == Termination::kInaccurate) out.lower = std::move(s.X);
  } else {
    out.lower_summary.termination = Termination::kNoSolution;
    out.lower_summary.message = "(1 - lambda) rho(A)^2 >= 1: E[P_k] diverges";
  }
  const IntermittentLqResult mare = modified_riccati(A.transpose(), C.transpose(), W, V, W, 1 - lambda);
  out.upper_summary = mare.summary;
  if (mare.summary.converged()) out.upper = mare.S;
  return out;
}

TransientCovarianceBounds expected_covariance_bounds_at(const Matrix& A, const Matrix& C, const Matrix& W,
                                                        const Matrix& V, const Matrix& P0, double lambda, int k) {
  check_shapes("expected_covariance_bounds_at", A, C);
  const Eigen::Index n = A.rows(), p = C.rows();
  if (W.rows() != n || W.cols() != n || V.rows() != p || V.cols() != p || P0.rows() != n || P0.cols() != n)
    throw std::invalid_argument("expected_covariance_bounds_at: W and P0 must be n x n, V p x p");
  if (!(lambda >= 0 && lambda <= 1) || k < 0)
    throw std::invalid_argument("expected_covariance_bounds_at: lambda must be in [0, 1] and k >= 0");
  TransientCovarianceBounds out{P0, P0};
  for (int step = 0; step < k; ++step) {
    Matrix S = (1 - lambda) * A * out.lower * A.transpose() + W;
    const Matrix AX = A * out.upper, AXC = AX * C.transpose();
    Matrix X = AX * A.transpose() + W - lambda * AXC * (C * out.upper * C.transpose() + V).ldlt().solve(AXC.transpose());
    out.lower = 0.5 * (S + S.transpose());
    out.upper = 0.5 * (X + X.transpose());
  }
  return out;
}

RiccatiMonteCarlo random_riccati_monte_carlo(const Matrix& A, const Matrix& C, const Matrix& W, const Matrix& V,
                                             const Matrix& P0, const SwitchProcess& arrivals, int steps,
                                             int trajectories, std::uint64_t seed, int threads,
                                             const std::vector<int>& record, double threshold) {
  check_shapes("random_riccati_monte_carlo", A, C);
  const Eigen::Index n = A.rows();
  if (W.rows() != n || P0.rows() != n || V.rows() != C.rows() || steps < 1 || trajectories < 1 || threads < 1)
    throw std::invalid_argument("random_riccati_monte_carlo: W, P0 n x n, V p x p, steps, trajectories, threads >= 1");
  for (std::size_t r = 0; r < record.size(); ++r)
    if (record[r] < 1 || record[r] > steps || (r > 0 && record[r] <= record[r - 1]))
      throw std::invalid_argument("random_riccati_monte_carlo: record must be increasing steps in [1, steps]");
  const auto start = std::chrono::steady_clock::now();
  const ModeSampler chain(arrivals.transition, arrivals.initial);
  // per_path[r][t]: tr P at step record[r] of path t.
  std::vector<std::vector<double>> per_path(record.size(), std::vector<double>(static_cast<std::size_t>(trajectories)));
  std::atomic<int> next{0};
  const auto work = [&] {
    Matrix P(n, n), AP(n, n);
    for (int t = next++; t < trajectories; t = next++) {
      const PhiloxStream stream(seed, static_cast<std::uint64_t>(t));
      int state = chain.first(stream.uniform(0));
      P = P0;
      std::size_t r = 0;
      for (int k = 0; k < steps && r < record.size(); ++k) {
        const bool arrived = stream.uniform(2 * static_cast<std::uint64_t>(k) + 1) >= arrivals.loss(state);
        AP.noalias() = A * P;
        Matrix next_P = AP * A.transpose() + W;
        if (arrived) {
          const Matrix PCt = P * C.transpose();
          const Eigen::LLT<Matrix> innovation(C * PCt + V);
          const Matrix gain_part = A * PCt;
          next_P -= gain_part * innovation.solve(gain_part.transpose());
        }
        P = 0.5 * (next_P + next_P.transpose());
        state = chain.next(state, stream.uniform(2 * static_cast<std::uint64_t>(k) + 2));
        if (k + 1 == record[r]) per_path[r++][static_cast<std::size_t>(t)] = P.trace();
      }
    }
  };
  const int workers = std::max(1, std::min(threads, trajectories));
  if (workers == 1) {
    work();
  } else {
    std::vector<std::thread> pool;
    for (int w = 0; w < workers; ++w) pool.emplace_back(work);
    for (std::thread& worker : pool) worker.join();
  }
  RiccatiMonteCarlo out;
  for (std::size_t r = 0; r < record.size(); ++r) {
    std::vector<double>& values = per_path[r];
    double sum = 0, sum_sq = 0;
    std::int64_t above = 0;
    for (const double v : values) {  // in path order: the same sums for any thread count
      sum += v;
      sum_sq += v * v;
      above += v > threshold ? 1 : 0;
      if (!std::isfinite(v)) out.diverged = true;
    }
    const double mean = sum / trajectories;
    const double variance = trajectories > 1 ? std::max(0.0, (sum_sq - trajectories * mean * mean) / (trajectories - 1))
                                             : std::numeric_limits<double>::quiet_NaN();
    out.k.push_back(record[r]);
    out.mean.push_back(mean);
    out.standard_error.push_back(std::sqrt(variance / trajectories));
    std::int64_t diverged = 0;
    for (const double v : values) diverged += std::isfinite(v) ? 0 : 1;
    if (r + 1 == record.size()) {
      out.diverged_fraction = static_cast<double>(diverged) / trajectories;
      std::vector<double> sorted = values;
      std::sort(sorted.begin(), sorted.end(), [](double a, double b) { return std::isnan(b) || (!std::isnan(a) && a < b); });
      for (const double q : {0.05, 0.25, 0.5, 0.75, 0.95})
        out.final_quantiles.push_back(sorted[static_cast<std::size_t>(q * static_cast<double>(sorted.size() - 1))]);
    }
    std::nth_element(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(values.size() / 2), values.end());
    out.median.push_back(values[values.size() / 2]);
    out.exceedance.push_back(static_cast<double>(above) / trajectories);
  }
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return out;
}

bool riccati_second_moment_infinite(const Matrix& A, const SwitchProcess& arrivals) {
  const double rho = spectral_radius(A);
  // Staying in losses: M(i, j) = loss(i) P(i -> j); its spectral radius is the growth rate
  // of the probability of a run of r losses (for i.i.d. links, the loss probability).
  Matrix M = arrivals.transition;
  for (int i = 0; i < arrivals.states(); ++i) M.row(i) *= arrivals.loss(i);
  return spectral_radius(M) * std::pow(rho, 4) >= 1;
}

}  // namespace covop::design
