// Spectral radius of second-moment operators and the exact critical loss probability
// (see stability.hpp).
#include "covop/lyapunov/stability.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>
#include <map>
#include <memory>
#include <stdexcept>
#include <string>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include "covop/core/errors.hpp"
#include "covop/core/linalg.hpp"
#include "covop/lyapunov/markov.hpp"
#include "covop/lyapunov/tolerances.hpp"
#include "krylov.hpp"
#include "jump_iid.hpp"
#include "roots.hpp"
#include "schur_pair.hpp"

namespace covop::lyapunov {
namespace {

using internal::cone_bracket;
using internal::kEigenpairResidual;
#ifdef COVOP_WITH_SPECTRA
using internal::arnoldi;
using internal::illinois_update;
using internal::arnoldi_spectral_radius;
using internal::BernoulliSchurProduct;
using internal::MarkovSchurProduct;
using internal::real_vector;
using internal::RitzPairs;
using internal::SvecProduct;
#endif

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

SpectralRadius exact_value(double value, const char* why) {
  SpectralRadius result;
  result.value = value;
  result.lower = result.upper = value;
  result.summary.method_used = "closed-form";
  result.summary.iterations = 1;
  result.summary.relative_residual = 0;
  result.summary.termination = Termination::kConverged;
  result.summary.message = why;
  return result;
}

/// The cases where rho is an n x n eigenvalue problem: rho(F (x) F) = rho(F)^2 on the
/// symmetric matrices (the Perron vector of a complex top eigenvalue lambda, eigenvector
/// v, is Re(v v^H), PSD, with eigenvalue |lambda|^2). Exact for defective and nilpotent F,
/// where any eigensolver of the n(n+1)/2 form loses digits.
/// Both upper or both lower triangular (exactly): then A(x)A and G(x)G are triangular in
/// one ordering of the basis E_ij of the symmetric matrices, and the eigenvalues of T_p
/// are f_ij(p) = p a_ii a_jj + (1 - p) g_ii g_jj, i <= j. Jordan blocks and shifts are of
/// this kind; their n(n+1)/2 forms are so non-normal that Krylov methods return Ritz values
/// far from any eigenvalue with small residuals.
bool jointly_triangular(const Matrix& A, const Matrix& G) {
  const bool upper = A.triangularView<Eigen::StrictlyLower>().toDenseMatrix().isZero(0.0) &&
                     G.triangularView<Eigen::StrictlyLower>().toDenseMatrix().isZero(0.0);
  const bool lower = A.triangularView<Eigen::StrictlyUpper>().toDenseMatrix().isZero(0.0) &&
                     G.triangularView<Eigen::StrictlyUpper>().toDenseMatrix().isZero(0.0);
  return upper || lower;
}

/// max_{i <= j} |f_ij(p)| for a jointly triangular pair (see jointly_triangular).
double triangular_spectral_radius(const Matrix& A, const Matrix& G, double p) {
  const Vector a = A.diagonal(), g = G.diagonal();
  double rho = 0;
  for (Eigen::Index j = 0; j < a.size(); ++j)
    for (Eigen::Index i = 0; i <= j; ++i)
      rho = std::max(rho, std::abs(p * a(i) * a(j) + (1.0 - p) * g(i) * g(j)));
  return rho;
}

std::optional<SpectralRadius> closed_form(const SecondMomentOperator& op) {
  if (const auto* b = dynamic_cast<const BernoulliOperator*>(&op)) {
    const Matrix& A = b->A();
    const Matrix& G = b->closed_loop();
    const double p = b->p();
    auto squared = [](const Matrix& F) {
      const double r = covop::spectral_radius(F);
      return r * r;
    };
    if (p == 0.0 || A == G) return exact_value(squared(G), "rho(G)^2: T_p = G(x)G");
    if (p == 1.0) return exact_value(squared(A), "rho(A)^2: T_1 = A(x)A");
    if (A.isZero(0.0)) return exact_value((1.0 - p) * squared(G), "(1 - p) rho(G)^2: A = 0");
    if (G.isZero(0.0)) return exact_value(p * squared(A), "p rho(A)^2: G = 0");
    if (jointly_triangular(A, G))
      return exact_value(triangular_spectral_radius(A, G, p),
                         "max |p a_ii a_jj + (1 - p) g_ii g_jj|: A and G triangular");
  }
  if (const auto* m = dynamic_cast<const MarkovOperator*>(&op)) {
    // One mode matrix F for both: the total second moment follows F(x)F and the mode
    // difference (1 - p - q) F(x)F, so rho = rho(F)^2 max(1, |1 - p - q|) = rho(F)^2.
    if (m->A() == m->closed_loop()) {
      const double r = covop::spectral_radius(m->A());
      return exact_value(r * r, "rho(F)^2: both modes are F");
    }
  }
  return std::nullopt;
}

/// Whether the dense eigensolve of the svec form is the path (small n, or an operator so
/// small that Arnoldi's subspace would not fit: svec dimension <= 24).
bool dense_path(const SecondMomentOperator& op, const SpectralRadiusOptions& options) {
  return op.n() <= options.dense_max_n || op.svec_dimension() <= 24;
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
/// for single-block operators. Stops at max_iterations or after `budget_seconds`.
SpectralRadius power_bracket(const SecondMomentOperator& op, int max_iterations, double budget_seconds) {
  const auto start = Clock::now();
  SpectralRadius result;
  result.summary.method_used = "power";
  const int n = op.n();
  std::vector<Matrix> X{Matrix::Identity(n, n)}, Y(1);
  double lower = 0, upper = std::numeric_limits<double>::infinity();
  int it = 0;
  bool out_of_time = false;
  for (; it < max_iterations; ++it) {
    op.apply(X, Y);
    if (!Y[0].allFinite()) break;
    if (Y[0].norm() == 0.0) {  // T^k(I) = 0: T is nilpotent on the cone, rho = 0
      lower = upper = 0;
      break;
    }
    out_of_time = seconds_since(start) > budget_seconds;
    // The bracket costs two eigensolves: evaluate it every 25 power steps only.
    if (it % 25 != 24 && it + 1 < max_iterations && !out_of_time) {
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
    if (upper - lower <= internal::kPowerBracketWidth * upper || out_of_time) break;
    X[0] = symmetrize(Y[0]) / Y[0].norm() + kTinyScale * Matrix::Identity(n, n);
  }
  result.value = 0.5 * (lower + upper);
  result.summary.iterations = it + 1;
  result.summary.operator_applications = it + 1;
  result.summary.relative_residual = upper > 0 ? (upper - lower) / upper : 0.0;
  const bool tight =
      std::isfinite(upper) && result.summary.relative_residual < internal::kPowerBracketConverged;
  result.summary.termination = tight ? Termination::kConverged : Termination::kMaxIterations;
  if (std::isfinite(upper)) {
    result.lower = lower;
    result.upper = upper;
  }
  char buffer[160];
  std::snprintf(buffer, sizeof buffer, "cone bracket [%.12g, %.12g]%s", lower, upper,
                out_of_time && !tight ? " when the time budget ran out" : "");
  result.summary.message = buffer;
  return result;
}


/// The safeguard ladder after a failed or poor Arnoldi run: dense for n <= 40 (or a
/// multi-block operator small enough), the power bracket otherwise.
SpectralRadius fallback(const SecondMomentOperator& op, const SpectralRadiusOptions& options,
                        const std::string& why) {
  SpectralRadius result;
  if (op.n() <= 40 || (op.blocks() > 1 && op.svec_dimension() <= 2000))
    result = dense_spectral_radius(op);
  else if (op.blocks() == 1)
    result = power_bracket(op, 20000, options.fallback_seconds);
  else {
    result.summary.method_used = "arnoldi";
    result.summary.termination = Termination::kMaxIterations;
  }
  result.summary.message = why + "; fell back to " + result.summary.method_used +
                           (result.summary.message.empty() ? "" : " (" + result.summary.message + ")");
  return result;
}

}  // namespace

SpectralRadius spectral_radius(const SecondMomentOperator& op, const SpectralRadiusOptions& options) {
  const auto start = Clock::now();
  SpectralRadius result;
  const bool dense = dense_path(op, options);
  if (auto exact = closed_form(op)) {
    result = *exact;
  } else if (dense) {
    result = dense_spectral_radius(op);
  } else {
#ifdef COVOP_WITH_SPECTRA
    const Vector identity = internal::svec_identity(op.n(), op.blocks());
    try {
      if (const auto* b = dynamic_cast<const BernoulliOperator*>(&op)) {
        const internal::SchurPair pair(b->A(), b->closed_loop());
        result = arnoldi_spectral_radius(BernoulliSchurProduct(pair, b->p()), options, &identity);
      } else if (const auto* m = dynamic_cast<const MarkovOperator*>(&op)) {
        const internal::SchurPair pair(m->A(), m->closed_loop());
        result = arnoldi_spectral_radius(MarkovSchurProduct(pair, m->p(), m->q()), options, &identity);
      } else if (const auto* c = dynamic_cast<const IidJumpOperator*>(&op)) {
        result = arnoldi_spectral_radius(internal::IidSchurProduct(*c), options, &identity);
      } else {
        result = arnoldi_spectral_radius(SvecProduct(op), options, &identity);
      }
    } catch (const std::runtime_error& error) {
      result.summary.termination = Termination::kMaxIterations;
      result.summary.message = std::string("Arnoldi failed (") + error.what() + ")";
    }
    // Safeguard: an unconverged run or a poor eigenpair goes to a method that cannot
    // be fooled by several eigenvalues of equal modulus.
    if (!result.summary.converged() || result.summary.relative_residual > kEigenpairResidual) {
      const std::string why = result.summary.message.empty() || result.summary.converged()
                                  ? "poor Arnoldi eigenpair"
                                  : result.summary.message;
      result = fallback(op, options, why);
    }
#else
    result = fallback(op, options, "built without Spectra");
#endif
  }
  result.summary.method_requested = "auto";
  result.summary.seconds = seconds_since(start);
  return result;
}

PerronPair bernoulli_perron_pair(const BernoulliOperator& op, const SpectralRadiusOptions& options) {
  PerronPair out;
  const int n = op.n();
  // Unit Frobenius norm, positive trace (svec is an isometry: the vector's norm is ||X||_F).
  const auto normalize = [](Matrix X) {
    X = symmetrize(X);
    const double norm = X.norm();
    if (norm > 0) X /= (X.trace() < 0 ? -norm : norm);
    return X;
  };
  if (dense_path(op, options)) {
    const Matrix M = op.to_dense_svec();
    const Eigen::EigenSolver<Matrix> right(M), left(M.transpose());
    if (right.info() != Eigen::Success || left.info() != Eigen::Success) return out;
    Eigen::Index r = 0, l = 0;
    right.eigenvalues().cwiseAbs().maxCoeff(&r);
    left.eigenvalues().cwiseAbs().maxCoeff(&l);
    const std::complex<double> lambda = right.eigenvalues()(r);
    if (std::abs(lambda.imag()) > internal::kRealPerronRoot * std::abs(lambda)) return out;
    out.rho = lambda.real();
    int near = 0;
    for (Eigen::Index i = 0; i < right.eigenvalues().size(); ++i)
      near += std::abs(right.eigenvalues()(i) - lambda) < internal::kIsolatedEigenvalue * std::abs(lambda);
    out.simple = near == 1;
    out.right = normalize(smat(Vector(right.eigenvectors().col(r).real()), n));
    out.left = normalize(smat(Vector(left.eigenvectors().col(l).real()), n));
    out.converged = true;
    return out;
  }
#ifdef COVOP_WITH_SPECTRA
  const internal::SchurPair pair(op.A(), op.closed_loop());
  const Vector identity = internal::svec_identity(n, 1);
  Vector v, u;
  try {
    const SpectralRadius right =
        arnoldi_spectral_radius(BernoulliSchurProduct(pair, op.p()), options, &identity, &v);
    const SpectralRadius left =
        arnoldi_spectral_radius(internal::BernoulliSchurAdjoint(pair, op.p()), options, &identity, &u);
    if (!right.summary.converged() || !left.summary.converged() || v.size() != identity.size() ||
        u.size() != identity.size())
      return out;
    out.rho = right.value;
  } catch (const std::runtime_error&) {
    return out;
  }
  const Matrix& U = pair.U();
  out.right = normalize(U * smat(v, n) * U.transpose());
  out.left = normalize(U * smat(u, n) * U.transpose());
  out.converged = true;
#endif
  return out;
}

namespace {

/// A root c of rho(T_p) = 1 counts as converged when |rho(T_c) - 1| <= kRootResidual
/// (tolerances.hpp: 1e-10 leaves room for operators whose entries span many orders of magnitude).
using internal::kRootResidual;
using internal::kRootPolishResidual;

/// rho(T_s) for one pair (A, G) at many s: the closed forms at s = 0 and 1, the dense
/// eigensolve for small n, and above it Arnoldi on the Schur-basis product sharing one
/// Schur factorization of G, warm-started from the previous Perron vector; the full
/// safeguarded spectral_radius when that run is poor. Values are memoized.
class RhoEvaluator {
 public:
  RhoEvaluator(const Matrix& A, const Matrix& G, const SpectralRadiusOptions& options)
      : A_(A), G_(G), options_(options) {}

  double operator()(double s) {
    if (const auto it = memo_.find(s); it != memo_.end()) return it->second;
    ++evaluations_;
    const BernoulliOperator op(A_, G_, s);
    const bool small = dense_path(op, options_);
    SpectralRadius r;
    if (auto exact = closed_form(op)) {
      r = *exact;
    } else if (small) {
      r = spectral_radius(op, options_);
    } else {
#ifdef COVOP_WITH_SPECTRA
      try {
        if (!pair_) pair_ = std::make_unique<internal::SchurPair>(A_, G_);
        const BernoulliSchurProduct product(*pair_, s);
        Vector start = warm_;
        if (start.size() != product.rows()) start = internal::svec_identity(op.n(), 1);
        r = arnoldi_spectral_radius(product, options_, &start, &warm_);
        applications_ += product.applications;
      } catch (const std::runtime_error& error) {
        r.summary.termination = Termination::kNumericalFailure;
        r.summary.message = error.what();
      }
      if (!r.summary.converged() || r.summary.relative_residual > kEigenpairResidual)
        r = spectral_radius(op, options_);
#else
      r = spectral_radius(op, options_);
#endif
    }
    if (!r.summary.converged())
      throw std::runtime_error("critical_loss_probability: spectral radius failed at p = " +
                               std::to_string(s) + ": " + r.summary.message);
    if (r.summary.operator_applications > 0 && r.summary.method_used != "arnoldi")
      applications_ += r.summary.operator_applications;
    memo_[s] = r.value;
    return r.value;
  }
  /// Records a value known otherwise (a certified crossing).
  void remember(double s, double value) { memo_[s] = value; }
  /// The next Arnoldi run starts from v (svec, Schur basis of G): a Perron vector nearby.
  void warm(const Vector& v) { warm_ = v; }
  int evaluations() const { return evaluations_; }
  long applications() const { return applications_; }

 private:
  const Matrix& A_;
  const Matrix& G_;
  SpectralRadiusOptions options_;
#ifdef COVOP_WITH_SPECTRA
  std::unique_ptr<internal::SchurPair> pair_;
#endif
  Vector warm_;
  std::map<double, double> memo_;
  int evaluations_ = 0;
  long applications_ = 0;
};

/// Polishes a candidate root c of f(p) = rho(T_p) - 1 that lies between its neighbouring
/// candidates `left` < c < `right`. The pencil's eigenvalues can be far off when A (x) A
/// and G (x) G differ by many orders of magnitude (A = diag(1e8, 1e-8): a root quoted at
/// 1.57e-16 for a truth of 1e-16), so every root is re-derived from rho itself: a sign
/// change of f is bracketed between c and the midpoint towards a neighbour, then closed by
/// Illinois regula falsi with a bisection step whenever the bracket fails to halve. A
/// candidate without a sign change beside it (a tangency, where rho touches 1) is kept.
double refine_root(RhoEvaluator& rho, double c, double left, double right) {
  const double f_c = rho(c) - 1.0;
  // Polished well below kRootResidual: |rho - 1| <= 1e-10 alone leaves p uncertain by
  // 1e-10 / |d rho / dp|, about 1e-9 relative for a slope of 0.1.
  if (std::abs(f_c) <= kRootPolishResidual || f_c == 0.0) return c;
  double lo = 0, hi = 0, f_lo = 0, f_hi = 0;
  bool bracketed = false;
  for (const double neighbour : {left, right}) {
    const double probe = 0.5 * (neighbour + c);
    if (!(probe != c)) continue;
    const double f_probe = rho(probe) - 1.0;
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
    const double f_mid = rho(mid) - 1.0;
    if (std::abs(f_mid) < f_best) {
      f_best = std::abs(f_mid);
      best = mid;
    }
    if (f_mid == 0.0 || f_best <= kRootPolishResidual) break;
    illinois_update(mid, f_mid, lo, f_lo, hi, f_hi, side);
  }
  return best;
}

/// Admissible intervals from sorted breakpoints in (0, 1): the sign of rho - 1 is
/// constant between consecutive roots. With a complete list (every p in (0, 1) where 1
/// is an eigenvalue of T_p, as the pencils give) the outer pieces take the sign at their
/// end p = 0 or 1 (closed forms) unless rho is exactly 1 there; otherwise, and for the
/// inner pieces, one evaluation at the piece's midpoint decides.
std::vector<LossInterval> intervals_from_breakpoints(RhoEvaluator& rho, std::vector<double> breaks,
                                                     bool complete, bool stable_at_zero,
                                                     bool stable_at_one) {
  breaks.insert(breaks.begin(), 0.0);
  breaks.push_back(1.0);
  std::vector<LossInterval> out;
  for (std::size_t i = 0; i + 1 < breaks.size(); ++i) {
    const double a = breaks[i], b = breaks[i + 1];
    if (!(b > a)) continue;
    double value;
    if (complete && a == 0.0 && rho(0.0) != 1.0)
      value = rho(0.0);
    else if (complete && b == 1.0 && rho(1.0) != 1.0)
      value = rho(1.0);
    else
      value = rho(0.5 * (a + b));
    if (value >= 1.0) continue;
    // A breakpoint with stable pieces on both sides where rho itself is below 1 is no
    // boundary (a root of the pencil perturbed off p = 0 where rho(T_0) = 1, say): merge.
    if (!out.empty() && out.back().upper == a && rho(a) < 1.0) {
      out.back().upper = b;
      out.back().upper_closed = b == 1.0 && stable_at_one;
      continue;
    }
    out.push_back(LossInterval{a, b, a == 0.0 && stable_at_zero, b == 1.0 && stable_at_one});
  }
  return out;
}

/// The real roots in (0, 1) of the dense pencil (I - G(x)G) v = p (A(x)A - G(x)G) v by
/// QZ; nullopt when QZ fails.
std::optional<std::vector<double>> dense_pencil_roots(const Matrix& A, const Matrix& G) {
  const Matrix M0 = congruence_svec(G);
  const Matrix M1 = congruence_svec(A);
  const Matrix lhs = Matrix::Identity(M0.rows(), M0.cols()) - M0;
  const Matrix rhs = M1 - M0;
  Eigen::GeneralizedEigenSolver<Matrix> pencil(lhs, rhs, /*computeEigenvectors=*/false);
  if (pencil.info() != Eigen::Success) return std::nullopt;
  // Real, finite roots in (0, 1) (internal::kRealRoot: QZ puts a real double root's two
  // copies at +-sqrt(eps) apart in the complex plane).
  using internal::kRealRoot;
  std::vector<double> roots;
  for (Eigen::Index k = 0; k < pencil.alphas().size(); ++k) {
    const std::complex<double> alpha = pencil.alphas()(k);
    const double beta = pencil.betas()(k);
    if (beta == 0.0) continue;
    const std::complex<double> root = alpha / beta;
    if (!std::isfinite(root.real()) || std::abs(root.imag()) > kRealRoot * std::max(1.0, std::abs(root)))
      continue;
    if (root.real() > 0.0 && root.real() < 1.0) roots.push_back(root.real());
  }
  return roots;
}

void sort_unique(std::vector<double>& values) {
  std::sort(values.begin(), values.end());
  values.erase(std::unique(values.begin(), values.end(),
                           [](double a, double b) { return std::abs(a - b) <= internal::kDuplicateRoot; }),
               values.end());
}

#ifdef COVOP_WITH_SPECTRA
/// M = (I - T(x)T)^{-1} (A^(x)A^ - T(x)T) on svec in the Schur basis of a SchurPair. With
/// S(C) the solution Z of Z - T Z T^T = C, S(T X T^T) = S(X) - X, so
///     M(X) = S(A^ X A^^T - X) + X:
/// one congruence and one Stein solve an application.
class PencilProduct {
 public:
  using Scalar = double;
  explicit PencilProduct(const internal::SchurPair& pair) : pair_(pair) {}
  Eigen::Index rows() const { return svec_size(pair_.n()); }
  Eigen::Index cols() const { return rows(); }
  void perform_op(const double* x, double* y) const {
    smat(x, pair_.n(), X_);
    pair_.congruence_A_lower(X_, Y_);
    Y_.triangularView<Eigen::Lower>() -= X_;
    pair_.stein_solve(Y_);
    Y_ += X_;
    internal::svec_lower(Y_, y);
  }

 private:
  const internal::SchurPair& pair_;
  mutable Matrix X_, Y_;
};

struct PencilKrylov {
  bool complete = false;          ///< every real eigenvalue >= 1 of M was resolved
  /// p in (0, 1) with 1 an eigenvalue of T_p: all of them, and those whose eigenvector
  /// is PSD (to kIndefinite), the only ones that can be crossings.
  std::vector<double> all_candidates, candidates;
  /// The PSD eigenvectors (svec, Schur basis of G; not for the mirrored pencil): Perron
  /// vectors of T_p at the candidates, warm starts for rho there.
  std::map<double, Vector> vectors;
  /// Candidates whose eigenvector is positive definite with a cone bracket of T_p within
  /// kRootResidual of 1: certified crossings (rho(T_p) = 1), with that bracket's midpoint.
  std::map<double, double> certified;
  long applications = 0;
  long stein_solves = 0;
  long eigenvalues = 0;
  std::string message;
};

/// Candidates from the eigenvalues of M of largest real part, widening the run until the
/// smallest real part it resolves is below 1 (then every real eigenvalue >= 1 is among
/// them). Mirrored (Schur basis of A, t = 1 - p) when G's Stein equation is singular.
PencilKrylov pencil_krylov(const Matrix& A, const Matrix& G, const CriticalProbabilityOptions& options) {
  PencilKrylov out;
  bool mirrored = false;
  auto pair = std::make_unique<internal::SchurPair>(A, G);
  if (!pair->stein().solvable()) {
    pair = std::make_unique<internal::SchurPair>(G, A);
    mirrored = true;
    if (!pair->stein().solvable()) {
      out.message = "both G and A have eigenvalue products lambda_i lambda_j = 1: no pencil";
      return out;
    }
  }
  const int n = pair->n();
  // Which eigenvalues can be crossings: T_p >= p A(x)A and T_p >= (1 - p) G(x)G in the
  // cone order, so rho(T_p) >= max(p rho(A)^2, (1 - p) rho(G)^2), and rho(T_p) = 1 needs
  // p <= 1 / rho(A)^2, i.e. mu = 1/p >= rho(A)^2 (mirrored: mu = 1/(1 - p) >= rho(G)^2).
  // The run is complete once its smallest real part is below max(1, that bound).
  const double rho_other = covop::spectral_radius(mirrored ? G : A);
  const double threshold = std::max(1.0, rho_other * rho_other);
  const PencilProduct product(*pair);
  const Eigen::Index d = product.rows();
  const Eigen::Index cap = std::min<Eigen::Index>(options.krylov_max_eigenvalues, d - 3);
  // Large plants have many eigenvalues of large real part (about n / 2 at n = 200 for
  // the benchmark's random plants); widening from a handful would repeat most of the work.
  Eigen::Index nev = std::min<Eigen::Index>(std::max(options.krylov_first_eigenvalues, n / 2), cap);
  RitzPairs ritz;
  for (;;) {
    ritz = arnoldi(product, nev, Spectra::SortRule::LargestReal, nullptr,
                   options.spectral.arnoldi_max_restarts, options.krylov_tolerance);
    if (!ritz.converged) {
      out.message = "pencil Krylov run: " + ritz.message;
      break;
    }
    out.eigenvalues = ritz.values.size();
    if (ritz.values.real().minCoeff() < threshold || ritz.values.size() >= d - 2) {
      out.complete = true;
      break;
    }
    if (nev >= cap) {
      out.message = "the pencil's " + std::to_string(ritz.values.size()) +
                    " eigenvalues of largest real part all have real part >= " + std::to_string(threshold) +
                    ": candidates may be incomplete";
      break;
    }
    nev = std::min(2 * nev, cap);
  }
  out.applications = pair->congruences();
  out.stein_solves = pair->stein_solves();
  if (!ritz.converged) return out;
  using internal::kRealRoot;
  for (Eigen::Index k = 0; k < ritz.values.size(); ++k) {
    const std::complex<double> mu = ritz.values(k);
    if (!(mu.real() >= threshold * (1 - kBoundRelativeSlack) && mu.real() > 1.0) ||
        std::abs(mu.imag()) > kRealRoot * std::max(1.0, std::abs(mu)))
      continue;
    const double s = mirrored ? 1.0 - 1.0 / mu.real() : 1.0 / mu.real();
    if (!(s > 0.0 && s < 1.0)) continue;
    // The eigenvector X of M is the eigenvector of T_s for the eigenvalue 1.
    const Vector x = real_vector(ritz.vectors.col(k));
    Matrix X, Y;
    smat(x.data(), n, X);
    if (mirrored)
      pair->congruences_lower(X, 1.0 - s, s, Y);  // A^ is G here, T is A's Schur form
    else
      pair->congruences_lower(X, s, 1.0 - s, Y);
    Vector tx(d);
    internal::svec_lower(Y, tx.data());
    out.all_candidates.push_back(s);
    // At a crossing rho(T_s) = 1 and the eigenvalue 1 of T_s has a PSD (Perron)
    // eigenvector; a clearly indefinite eigenvector belongs to another eigenvalue 1 of
    // T_s with rho(T_s) > 1 (simple eigenvalues assumed; the caller checks the signs).
    const double sign = X.trace() >= 0 ? 1.0 : -1.0;
    // A multiple eigenvalue's Ritz vectors are arbitrary combinations (decoupled copies
    // of one subsystem, say): only an isolated eigenvalue is judged by its vector.
    bool isolated = true;
    for (Eigen::Index j = 0; j < ritz.values.size() && isolated; ++j)
      if (j != k && std::abs(ritz.values(j) - mu) <= internal::kIsolatedEigenvalue * std::abs(mu)) isolated = false;
    if (isolated && !internal::nearly_semidefinite(X)) continue;
    out.candidates.push_back(s);
    if (!mirrored) out.vectors[s] = sign * x;
    if (const auto bracket = cone_bracket(x.data(), tx.data(), n, 1);
        bracket && std::abs(bracket->first - 1.0) <= kRootResidual &&
        std::abs(bracket->second - 1.0) <= kRootResidual)
      out.certified[s] = 0.5 * (bracket->first + bracket->second);
  }
  out.applications = pair->congruences();
  sort_unique(out.candidates);
  sort_unique(out.all_candidates);
  return out;
}
#endif

/// Grid scan + Illinois refinement of every sign change of rho(T_p) - 1.
std::vector<double> scan_breakpoints(RhoEvaluator& rho, const CriticalProbabilityOptions& options) {
  const int N = options.scan_points;
  std::vector<double> values(N + 1), breaks;
  for (int i = 0; i <= N; ++i) values[i] = rho(double(i) / N);
  for (int i = 0; i < N; ++i) {
    if ((values[i] < 1.0) == (values[i + 1] < 1.0)) continue;
    double lo = double(i) / N, hi = double(i + 1) / N;
    double f_lo = values[i] - 1.0, f_hi = values[i + 1] - 1.0;
    int side = 0, steps = 0;
    while (hi - lo > options.bisection_tolerance && steps++ < 400) {
      double mid = (lo * f_hi - hi * f_lo) / (f_hi - f_lo);
      if (!(mid > lo && mid < hi)) mid = 0.5 * (lo + hi);
      const double f_mid = rho(mid) - 1.0;
      if (f_mid == 0.0) {
        lo = hi = mid;
        break;
      }
      illinois_update(mid, f_mid, lo, f_lo, hi, f_hi, side);
    }
    breaks.push_back(0.5 * (lo + hi));
  }
  return breaks;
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
  RhoEvaluator rho(A, closed_loop, options.spectral);

  CriticalMethod method = options.method;
  if (method == CriticalMethod::kAuto)
    method = n <= options.dense_max_n ? CriticalMethod::kPencil : CriticalMethod::kPencilKrylov;
#ifndef COVOP_WITH_SPECTRA
  if (method == CriticalMethod::kPencilKrylov) method = CriticalMethod::kBisection;
#endif
  std::vector<double> breaks;
  std::map<double, Vector> warm_vectors;
  bool complete = false;
  if (options.method == CriticalMethod::kAuto && jointly_triangular(A, closed_loop)) {
    // rho(T_p) = max |f_ij(p)| with f_ij affine in p: every crossing is a root of some
    // f_ij = +-1, an exact list of candidates (sorted, verified like a pencil's roots).
    result.summary.method_used = "closed-form";
    const Vector a = A.diagonal(), g = closed_loop.diagonal();
    for (Eigen::Index j = 0; j < a.size(); ++j)
      for (Eigen::Index i = 0; i <= j; ++i) {
        const double f0 = g(i) * g(j), slope = a(i) * a(j) - f0;
        if (slope == 0.0) continue;
        for (const double level : {1.0, -1.0}) {
          const double root = (level - f0) / slope;
          if (root > 0.0 && root < 1.0) breaks.push_back(root);
        }
      }
    sort_unique(breaks);
    complete = true;
    method = CriticalMethod::kPencil;  // skip the other paths below
  } else if (method == CriticalMethod::kPencil) {
    result.summary.method_used = "pencil";
    const auto roots = dense_pencil_roots(A, closed_loop);
    if (!roots) {
      result.summary.termination = Termination::kNumericalFailure;
      result.summary.message = "QZ failed on the (I - G(x)G, A(x)A - G(x)G) pencil";
      return result;
    }
    breaks = *roots;
    sort_unique(breaks);
    complete = true;
  }
#ifdef COVOP_WITH_SPECTRA
  if (method == CriticalMethod::kPencilKrylov) {
    const PencilKrylov krylov = pencil_krylov(A, closed_loop, options);
    result.summary.operator_applications = krylov.applications;
    result.summary.stein_solves = krylov.stein_solves;
    if (krylov.complete) {
      result.summary.method_used = "pencil-krylov";
      result.summary.message = std::to_string(krylov.eigenvalues) + " eigenvalues of the pencil, " +
                               std::to_string(krylov.all_candidates.size()) + " real in (0, 1), " +
                               std::to_string(krylov.candidates.size()) + " with a PSD eigenvector (" +
                               std::to_string(krylov.certified.size()) + " certified by it)";
      breaks = krylov.candidates;
      for (const auto& [s, value] : krylov.certified) rho.remember(s, value);
      warm_vectors = krylov.vectors;
      complete = true;
    } else {
      result.summary.message = krylov.message + "; fell back to the scan";
      method = CriticalMethod::kBisection;
    }
  }
#endif
  result.candidates = breaks;
  if (complete) {
    // Refine every root on rho itself (the pencil's roots can be inaccurate); certified
    // ones return at once.
    std::vector<double> refined(breaks.size());
    for (std::size_t i = 0; i < breaks.size(); ++i) {
      if (const auto it = warm_vectors.find(breaks[i]); it != warm_vectors.end()) rho.warm(it->second);
      refined[i] = refine_root(rho, breaks[i], i == 0 ? 0.0 : breaks[i - 1],
                               i + 1 == breaks.size() ? 1.0 : breaks[i + 1]);
    }
    std::sort(refined.begin(), refined.end());
    breaks = refined;
  } else {
    // Grid scan + bisection: features narrower than the grid can be missed.
    result.summary.method_used = "bisection";
    breaks = scan_breakpoints(rho, options);
    result.candidates = breaks;
    result.summary.message += (result.summary.message.empty() ? "" : "; ") + std::string("grid of ") +
                              std::to_string(options.scan_points) + " + bisection";
  }
  result.admissible =
      intervals_from_breakpoints(rho, breaks, complete, result.stable_at_zero, stable_at_one);
  if (result.stable_at_zero && !result.admissible.empty() && result.admissible.front().lower == 0.0)
    result.critical_p = result.admissible.front().upper;
  result.summary.method_requested = "auto";
  // Residual: how far rho is from 1 at the interval ends inside (0, 1) (each a root).
  double worst = 0;
  for (const LossInterval& piece : result.admissible)
    for (double end : {piece.lower, piece.upper})
      if (end > 0.0 && end < 1.0) worst = std::max(worst, std::abs(rho(end) - 1.0));
  result.summary.relative_residual = worst;
  result.summary.iterations = rho.evaluations();
  if (rho.applications() > 0)
    result.summary.operator_applications =
        std::max<long>(result.summary.operator_applications, 0) + rho.applications();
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
