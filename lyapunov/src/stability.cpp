// Spectral radius of second-moment operators and the exact critical loss probability
// (see stability.hpp).
#include "covop/lyapunov/stability.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>
#include <string>

#include <Eigen/Eigenvalues>

#include "covop/core/errors.hpp"
#include "covop/core/linalg.hpp"

#ifdef COVOP_WITH_SPECTRA
#include <Spectra/GenEigsSolver.h>
#endif

namespace covop::lyapunov {
namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

SpectralRadius dense_spectral_radius(const SecondMomentOperator& op) {
  SpectralRadius result;
  result.summary.method_used = "dense";
  const Matrix M = op.to_dense_svec();
  Eigen::EigenSolver<Matrix> eig(M, /*computeEigenvectors=*/true);
  if (eig.info() != Eigen::Success) {
    result.summary.termination = Termination::kNumericalFailure;
    result.summary.message = "dense eigensolve failed";
    return result;
  }
  Eigen::Index top = 0;
  eig.eigenvalues().cwiseAbs().maxCoeff(&top);
  const std::complex<double> lambda = eig.eigenvalues()(top);
  const ComplexVector v = eig.eigenvectors().col(top);
  const double scale = std::max(std::abs(lambda), std::numeric_limits<double>::min());
  result.value = std::abs(lambda);
  result.summary.iterations = 1;
  result.summary.relative_residual =
      (M.cast<std::complex<double>>() * v - lambda * v).norm() / (scale * v.norm());
  result.summary.termination = Termination::kConverged;
  return result;
}

/// Cone-based safeguard: for X > 0, the extreme eigenvalues of X^{-1/2} T(X) X^{-1/2}
/// bracket rho(T) for a positive map T (a Collatz-Wielandt bound); power iteration from
/// the identity drives X towards the Perron eigenvector and tightens the bracket. Only
/// for single-block operators.
SpectralRadius power_bracket(const SecondMomentOperator& op, int max_iterations) {
  SpectralRadius result;
  result.summary.method_used = "power";
  const int n = op.n();
  std::vector<Matrix> X{Matrix::Identity(n, n)}, Y(1);
  double lower = 0, upper = std::numeric_limits<double>::infinity();
  int it = 0;
  for (; it < max_iterations; ++it) {
    op.apply(X, Y);
    // The bracket costs two eigensolves: evaluate it every 25 power steps only.
    if (it % 25 != 24 && it + 1 < max_iterations) {
      X[0] = symmetrize(Y[0]) / Y[0].norm();
      continue;
    }
    Eigen::SelfAdjointEigenSolver<Matrix> es(symmetrize(X[0]));
    const double smallest = es.eigenvalues()(0);
    if (!(smallest > 0)) break;  // X lost definiteness: bracket no longer valid
    const Matrix inv_sqrt = es.operatorInverseSqrt();
    const Vector mu =
        Eigen::SelfAdjointEigenSolver<Matrix>(symmetrize(inv_sqrt * Y[0] * inv_sqrt),
                                              Eigen::EigenvaluesOnly)
            .eigenvalues();
    lower = std::max(lower, mu(0));
    upper = std::min(upper, mu(n - 1));
    if (upper - lower <= 1e-13 * upper) break;
    X[0] = symmetrize(Y[0]) / Y[0].norm() + 1e-300 * Matrix::Identity(n, n);
  }
  result.value = 0.5 * (lower + upper);
  result.summary.iterations = it + 1;
  result.summary.relative_residual = (upper - lower) / std::max(upper, 1e-300);
  result.summary.termination = std::isfinite(upper) && result.summary.relative_residual < 1e-8
                                   ? Termination::kConverged
                                   : Termination::kMaxIterations;
  result.summary.message = "cone bracket [" + std::to_string(lower) + ", " + std::to_string(upper) + "]";
  return result;
}

#ifdef COVOP_WITH_SPECTRA
/// Spectra's matrix-free operator concept (perform_op on the svec form).
class SvecProduct {
 public:
  using Scalar = double;
  explicit SvecProduct(const SecondMomentOperator& op) : op_(op) {}
  Eigen::Index rows() const { return op_.svec_dimension(); }
  Eigen::Index cols() const { return op_.svec_dimension(); }
  void perform_op(const double* x, double* y) const { op_.apply_svec(x, y); }

 private:
  const SecondMomentOperator& op_;
};

SpectralRadius arnoldi_spectral_radius(const SecondMomentOperator& op,
                                       const SpectralRadiusOptions& options) {
  SpectralRadius result;
  result.summary.method_used = "arnoldi";
  SvecProduct product(op);
  const Eigen::Index d = op.svec_dimension();
  const Eigen::Index nev = std::min<Eigen::Index>(options.arnoldi_eigenvalues, d - 2);
  // Clustered top moduli (G (x) G of a lightly damped G has many eigenvalues near rho)
  // slow a small Krylov space down badly: retry with a larger one before giving up.
  int total_restarts = 0;
  for (Eigen::Index ncv = std::max<Eigen::Index>(2 * nev + 1, 40);; ncv *= 2) {
    ncv = std::min(ncv, d);
    Spectra::GenEigsSolver<SvecProduct> eigs(product, nev, ncv);
    eigs.init();
    eigs.compute(Spectra::SortRule::LargestMagn, options.arnoldi_max_restarts, options.arnoldi_tolerance);
    total_restarts += static_cast<int>(eigs.num_iterations());
    if (eigs.info() == Spectra::CompInfo::Successful) {
      const ComplexVector values = eigs.eigenvalues();
      const Eigen::MatrixXcd vectors = eigs.eigenvectors();
      Eigen::Index top = 0;
      values.cwiseAbs().maxCoeff(&top);
      const std::complex<double> lambda = values(top);
      // Residual of the Perron pair through the operator itself (independent of Spectra).
      const Vector re = vectors.col(top).real(), im = vectors.col(top).imag();
      Vector y_re(d), y_im(d);
      op.apply_svec(re.data(), y_re.data());
      op.apply_svec(im.data(), y_im.data());
      const ComplexVector v = vectors.col(top);
      const ComplexVector Tv = y_re.cast<std::complex<double>>() +
                               std::complex<double>(0, 1) * y_im.cast<std::complex<double>>();
      const double scale = std::max(std::abs(lambda), std::numeric_limits<double>::min());
      result.value = std::abs(lambda);
      result.summary.iterations = total_restarts;
      result.summary.relative_residual = (Tv - lambda * v).norm() / (scale * v.norm());
      result.summary.termination = Termination::kConverged;
      result.summary.message = "Krylov subspace " + std::to_string(ncv);
      return result;
    }
    if (ncv == d || ncv >= 320) break;
  }
  result.summary.iterations = total_restarts;
  result.summary.termination = Termination::kMaxIterations;
  result.summary.message = "Arnoldi did not converge";
  return result;
}
#endif

}  // namespace

SpectralRadius spectral_radius(const SecondMomentOperator& op, const SpectralRadiusOptions& options) {
  const auto start = Clock::now();
  SpectralRadius result;
  const bool dense = op.n() <= options.dense_max_n || op.svec_dimension() <= 24;
  if (dense) {
    result = dense_spectral_radius(op);
  } else {
#ifdef COVOP_WITH_SPECTRA
    try {
      result = arnoldi_spectral_radius(op, options);
    } catch (const std::runtime_error& error) {
      // Spectra throws when the Krylov space breaks down (a zero or nilpotent operator:
      // "UpperHessenbergSchur: Schur decomposition failed"): that is no answer, not a crash.
      result.summary.termination = Termination::kMaxIterations;
      result.summary.message = std::string("Arnoldi failed (") + error.what() + ")";
    }
    // Safeguard: an unconverged run or a poor eigenpair goes to a method that cannot
    // be fooled by several eigenvalues of equal modulus.
    constexpr double kEigenpairResidual = 1e-8;
    if (!result.summary.converged() || result.summary.relative_residual > kEigenpairResidual) {
      const std::string why = result.summary.message.empty() ? "poor Arnoldi eigenpair"
                                                             : result.summary.message;
      result = op.n() <= 40 || op.blocks() > 1 ? dense_spectral_radius(op)
                                               : power_bracket(op, 20000);
      result.summary.message = why + "; fell back to " + result.summary.method_used;
    }
#else
    result = op.n() <= 40 || op.blocks() > 1 ? dense_spectral_radius(op) : power_bracket(op, 20000);
#endif
  }
  result.summary.method_requested = "auto";
  result.summary.seconds = seconds_since(start);
  return result;
}

namespace {

/// A root c of rho(T_p) = 1 counts as converged when |rho(T_c) - 1| is at most this:
/// rho itself is computed to ~1e-14 on well-scaled problems, and 1e-10 leaves room for
/// operators whose entries span many orders of magnitude.
constexpr double kRootResidual = 1e-10;

double rho_at(const Matrix& A, const Matrix& G, double p, const SpectralRadiusOptions& options) {
  const SpectralRadius r = spectral_radius(BernoulliOperator(A, G, p), options);
  if (!r.summary.converged())
    throw std::runtime_error("critical_loss_probability: spectral radius failed at p = " +
                             std::to_string(p) + ": " + r.summary.message);
  return r.value;
}

/// One Illinois (modified regula falsi) update of a bracket [lo, hi] of a sign change of f,
/// given f(mid) = f_mid: the end on f_mid's side moves to mid, and when the same end moves
/// twice running the other end's value is halved, so the next secant point is pulled
/// towards it (superlinear where f is smooth, never stuck on one side). `side` remembers
/// which end moved last (-1: lo, 1: hi, 0: none yet).
void illinois_update(double mid, double f_mid, double& lo, double& f_lo, double& hi, double& f_hi,
                     int& side) {
  if ((f_mid < 0.0) == (f_lo < 0.0)) {
    lo = mid;
    f_lo = f_mid;
    if (side == -1) f_hi *= 0.5;
    side = -1;
  } else {
    hi = mid;
    f_hi = f_mid;
    if (side == 1) f_lo *= 0.5;
    side = 1;
  }
}

/// Polishes a candidate root c of f(p) = rho(T_p) - 1 that lies between its neighbouring
/// candidates `left` < c < `right`. The pencil's eigenvalues can be far off when A (x) A
/// and G (x) G differ by many orders of magnitude (A = diag(1e8, 1e-8): a root quoted at
/// 1.57e-16 for a truth of 1e-16), so every root is re-derived from rho itself: a sign
/// change of f is bracketed between c and the midpoint towards a neighbour, then closed by
/// Illinois regula falsi with a bisection step whenever the bracket fails to halve. A
/// candidate without a sign change beside it (a tangency, where rho touches 1) is kept.
/// `evaluations` counts the spectral-radius evaluations.
double refine_root(const Matrix& A, const Matrix& G, double c, double left, double right,
                   const SpectralRadiusOptions& options, int& evaluations) {
  const double f_c = rho_at(A, G, c, options) - 1.0;
  ++evaluations;
  if (std::abs(f_c) <= kRootResidual || f_c == 0.0) return c;
  double lo = 0, hi = 0, f_lo = 0, f_hi = 0;
  bool bracketed = false;
  for (const double neighbour : {left, right}) {
    const double probe = 0.5 * (neighbour + c);
    if (!(probe != c)) continue;
    const double f_probe = rho_at(A, G, probe, options) - 1.0;
    ++evaluations;
    if ((f_probe < 0.0) != (f_c < 0.0)) {
      lo = std::min(probe, c);
      hi = std::max(probe, c);
      f_lo = lo == c ? f_c : f_probe;
      f_hi = hi == c ? f_c : f_probe;
      bracketed = true;
      break;
    }
  }
  if (!bracketed) return c;
  double best = std::abs(f_lo) < std::abs(f_hi) ? lo : hi;
  double f_best = std::min(std::abs(f_lo), std::abs(f_hi));
  int side = 0;
  double width_before = hi - lo;
  for (int it = 0; it < 200; ++it) {
    const double width = hi - lo;
    if (width <= 4 * std::numeric_limits<double>::epsilon() * std::abs(hi)) break;
    double mid = (lo * f_hi - hi * f_lo) / (f_hi - f_lo);
    // Every third step must halve the bracket; otherwise bisect (f can be very lopsided).
    if (it % 3 == 2 && width > 0.5 * width_before) mid = 0.5 * (lo + hi);
    if (it % 3 == 2) width_before = width;
    if (!(mid > lo && mid < hi)) mid = 0.5 * (lo + hi);
    const double f_mid = rho_at(A, G, mid, options) - 1.0;
    ++evaluations;
    if (std::abs(f_mid) < f_best) {
      f_best = std::abs(f_mid);
      best = mid;
    }
    if (f_mid == 0.0 || f_best <= kRootResidual * 1e-3) break;
    illinois_update(mid, f_mid, lo, f_lo, hi, f_hi, side);
  }
  return best;
}

/// Admissible intervals from sorted breakpoints in (0, 1): the sign of rho - 1 is
/// constant between consecutive roots, so one evaluation per piece decides it.
std::vector<LossInterval> intervals_from_breakpoints(const Matrix& A, const Matrix& G,
                                                     std::vector<double> breaks,
                                                     bool stable_at_zero, bool stable_at_one,
                                                     const SpectralRadiusOptions& options) {
  breaks.insert(breaks.begin(), 0.0);
  breaks.push_back(1.0);
  std::vector<LossInterval> out;
  for (std::size_t i = 0; i + 1 < breaks.size(); ++i) {
    const double a = breaks[i], b = breaks[i + 1];
    if (!(b > a)) continue;
    const double mid = 0.5 * (a + b);
    if (rho_at(A, G, mid, options) >= 1.0) continue;
    LossInterval piece{a, b, a == 0.0 && stable_at_zero, b == 1.0 && stable_at_one};
    out.push_back(piece);
  }
  return out;
}

}  // namespace

CriticalProbability critical_loss_probability(const Matrix& A, const Matrix& closed_loop,
                                              const CriticalProbabilityOptions& options) {
  if (A.rows() != A.cols() || closed_loop.rows() != A.rows() || closed_loop.cols() != A.cols())
    throw std::invalid_argument("critical_loss_probability: A and the closed loop must be n x n");
  const auto start = Clock::now();
  const int n = static_cast<int>(A.rows());
  CriticalProbability result;
  // rho(T_0) = rho(G (x) G) = rho(G)^2 and rho(T_1) = rho(A)^2 exactly.
  result.stable_at_zero = covop::spectral_radius(closed_loop) < 1.0;
  const bool stable_at_one = covop::spectral_radius(A) < 1.0;

  std::vector<double> breaks;
  if (n <= options.dense_max_n) {
    result.summary.method_used = "pencil";
    const Matrix M0 = congruence_svec(closed_loop);
    const Matrix M1 = congruence_svec(A);
    const Matrix lhs = Matrix::Identity(M0.rows(), M0.cols()) - M0;
    const Matrix rhs = M1 - M0;
    Eigen::GeneralizedEigenSolver<Matrix> pencil(lhs, rhs, /*computeEigenvectors=*/false);
    if (pencil.info() != Eigen::Success) {
      result.summary.termination = Termination::kNumericalFailure;
      result.summary.message = "QZ failed on the (I - G(x)G, A(x)A - G(x)G) pencil";
      return result;
    }
    // Real, finite roots in (0, 1). 1e-8 relative imaginary part: QZ puts a real
    // double root's two copies at +-sqrt(eps) apart in the complex plane.
    constexpr double kRealRoot = 1e-7;
    for (Eigen::Index k = 0; k < pencil.alphas().size(); ++k) {
      const std::complex<double> alpha = pencil.alphas()(k);
      const double beta = pencil.betas()(k);
      if (beta == 0.0) continue;
      const std::complex<double> root = alpha / beta;
      if (!std::isfinite(root.real()) || std::abs(root.imag()) > kRealRoot * std::max(1.0, std::abs(root)))
        continue;
      if (root.real() > 0.0 && root.real() < 1.0) breaks.push_back(root.real());
    }
    std::sort(breaks.begin(), breaks.end());
    breaks.erase(std::unique(breaks.begin(), breaks.end(),
                             [](double a, double b) { return std::abs(a - b) <= 1e-13; }),
                 breaks.end());
    result.candidates = breaks;
    // Refine every root on rho itself (the pencil's roots can be inaccurate).
    int evaluations = 0;
    std::vector<double> refined(breaks.size());
    for (std::size_t i = 0; i < breaks.size(); ++i)
      refined[i] = refine_root(A, closed_loop, breaks[i], i == 0 ? 0.0 : breaks[i - 1],
                               i + 1 == breaks.size() ? 1.0 : breaks[i + 1], options.spectral, evaluations);
    std::sort(refined.begin(), refined.end());
    breaks = refined;
    result.summary.iterations = evaluations;
  } else {
    // Grid scan + bisection: features narrower than the grid can be missed.
    result.summary.method_used = "bisection";
    const int N = options.scan_points;
    std::vector<double> rho(N + 1);
    for (int i = 0; i <= N; ++i) rho[i] = rho_at(A, closed_loop, double(i) / N, options.spectral);
    int evaluations = N + 1;
    for (int i = 0; i < N; ++i) {
      if ((rho[i] < 1.0) == (rho[i + 1] < 1.0)) continue;
      // Illinois regula falsi on f(p) = rho(T_p) - 1: bracketed like bisection,
      // superlinear where f is smooth (each evaluation is an Arnoldi run).
      double lo = double(i) / N, hi = double(i + 1) / N;
      double f_lo = rho[i] - 1.0, f_hi = rho[i + 1] - 1.0;
      int side = 0;
      while (hi - lo > options.bisection_tolerance) {
        double mid = (lo * f_hi - hi * f_lo) / (f_hi - f_lo);
        if (!(mid > lo && mid < hi)) mid = 0.5 * (lo + hi);
        const double f_mid = rho_at(A, closed_loop, mid, options.spectral) - 1.0;
        ++evaluations;
        if (f_mid == 0.0) {
          lo = hi = mid;
          break;
        }
        illinois_update(mid, f_mid, lo, f_lo, hi, f_hi, side);
        if (evaluations > 400) break;  // safety net; the bracket is still valid
      }
      breaks.push_back(0.5 * (lo + hi));
    }
    result.candidates = breaks;
    result.summary.iterations = evaluations;
    result.summary.message = "grid of " + std::to_string(N) + " + bisection";
  }
  result.admissible = intervals_from_breakpoints(A, closed_loop, breaks, result.stable_at_zero,
                                                 stable_at_one, options.spectral);
  if (result.stable_at_zero && !result.admissible.empty() && result.admissible.front().lower == 0.0)
    result.critical_p = result.admissible.front().upper;
  result.summary.method_requested = "auto";
  // Residual: how far rho is from 1 at the interval ends inside (0, 1) (each a root).
  double worst = 0;
  for (const LossInterval& piece : result.admissible)
    for (double end : {piece.lower, piece.upper})
      if (end > 0.0 && end < 1.0)
        worst = std::max(worst, std::abs(rho_at(A, closed_loop, end, options.spectral) - 1.0));
  result.summary.relative_residual = worst;
  // "converged" only when every end is a root to the tolerance.
  if (worst <= kRootResidual) {
    result.summary.termination = Termination::kConverged;
  } else {
    result.summary.termination = Termination::kMaxIterations;
    char buffer[160];
    std::snprintf(buffer, sizeof buffer,
                  "root refinement stopped with |rho(T_p) - 1| = %.3g > %.0e at an interval end: "
                  "the ends are estimates",
                  worst, kRootResidual);
    result.summary.message += (result.summary.message.empty() ? "" : "; ") + std::string(buffer);
  }
  result.summary.seconds = seconds_since(start);
  return result;
}

}  // namespace covop::lyapunov
