#pragma once
// Internal to the lyapunov library: Krylov machinery shared by the spectral radius, the
// critical-probability pencil and the Markov region tracer (stability.cpp, region.cpp).
//   * cone_bracket: the Collatz-Wielandt bracket of a positive map from a candidate
//     Perron vector (any svec basis: the change to a Schur basis is an isometry that maps
//     the PSD cone onto itself);
//   * the matrix-free Bernoulli and Markov operators in the real Schur basis of G
//     (schur_pair.hpp), in Spectra's operator concept;
//   * implicitly restarted Arnoldi with subspace widening, and rho from it with the
//     eigenpair's residual and the cone bracket.
#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include "covop/core/linalg.hpp"
#include "covop/lyapunov/operator.hpp"
#include "covop/lyapunov/stability.hpp"
#include "covop/lyapunov/tolerances.hpp"
#include "schur_pair.hpp"

#ifdef COVOP_WITH_SPECTRA
#include <Spectra/GenEigsSolver.h>
#endif

namespace covop::lyapunov::internal {

/// The identity in each of `blocks` blocks, as stacked svec vectors (in any orthonormal
/// basis, the Schur basis included): inside the cone, so it has a positive component along
/// the Perron vector; Arnoldi runs start there when cold.
inline Vector svec_identity(int n, int blocks) {
  const int size = svec_size(n);
  Vector v = Vector::Zero(blocks * size);
  for (int b = 0; b < blocks; ++b)
    for (int j = 0, k = b * size; j < n; k += n - j, ++j) v(k) = 1.0;
  return v;
}

/// Collatz-Wielandt bracket of a positive map from a candidate Perron vector V (stacked
/// svec blocks) and its image TV: with every block V_j positive definite, lo V <= T(V) <=
/// hi V in the Loewner order for lo, hi the extreme eigenvalues of V_j^{-1/2} T(V)_j
/// V_j^{-1/2}, and then lo <= rho <= hi. The sign of V is chosen so that its trace is
/// positive. nullopt when a block is not positive definite.
inline std::optional<std::pair<double, double>> cone_bracket(const double* v, const double* tv, int n,
                                                      int blocks) {
  const int size = svec_size(n);
  double trace = 0;
  for (int b = 0; b < blocks; ++b) {
    int k = 0;
    for (int j = 0; j < n; ++j) {
      trace += v[b * size + k];
      k += n - j;
    }
  }
  const double sign = trace >= 0 ? 1.0 : -1.0;
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  Matrix V, TV;
  for (int b = 0; b < blocks; ++b) {
    smat(v + b * size, n, V);
    smat(tv + b * size, n, TV);
    V *= sign;
    TV *= sign;
    const Eigen::LLT<Matrix> llt(V);
    if (llt.info() != Eigen::Success) return std::nullopt;
    // L^{-1} TV L^{-T}: congruent to V^{-1/2} TV V^{-1/2} (same eigenvalues).
    Matrix M = llt.matrixL().solve(TV);
    M = llt.matrixL().solve(M.transpose()).transpose();
    const Vector mu =
        Eigen::SelfAdjointEigenSolver<Matrix>(symmetrize(M), Eigen::EigenvaluesOnly).eigenvalues();
    if (!mu.allFinite()) return std::nullopt;
    lo = std::min(lo, mu(0));
    hi = std::max(hi, mu(n - 1));
  }
  if (!(lo <= hi)) return std::nullopt;
  return std::make_pair(std::max(lo, 0.0), hi);
}

#ifdef COVOP_WITH_SPECTRA
/// Spectra's matrix-free operator concept for any SecondMomentOperator (allocates).
class SvecProduct {
 public:
  using Scalar = double;
  explicit SvecProduct(const SecondMomentOperator& op) : op_(op) {}
  Eigen::Index rows() const { return op_.svec_dimension(); }
  Eigen::Index cols() const { return op_.svec_dimension(); }
  int n() const { return op_.n(); }
  int blocks() const { return op_.blocks(); }
  void perform_op(const double* x, double* y) const {
    ++applications;
    op_.apply_svec(x, y);
  }
  mutable long applications = 0;

 private:
  const SecondMomentOperator& op_;
};

/// The part of Spectra's operator concept that the Schur-basis operators share: `Blocks`
/// blocks of svec(n) doubles, the pair, and a count of applications.
template <int Blocks>
class SchurOperator {
 public:
  using Scalar = double;
  explicit SchurOperator(const internal::SchurPair& pair) : pair_(pair) {}
  Eigen::Index rows() const { return Blocks * svec_size(pair_.n()); }
  Eigen::Index cols() const { return rows(); }
  int n() const { return pair_.n(); }
  int blocks() const { return Blocks; }
  mutable long applications = 0;

 protected:
  const internal::SchurPair& pair_;
};

/// T_p = p A(x)A + (1 - p) G(x)G in the Schur basis of G, on svec.
class BernoulliSchurProduct : public SchurOperator<1> {
 public:
  BernoulliSchurProduct(const internal::SchurPair& pair, double p) : SchurOperator(pair), p_(p) {}
  void set_p(double p) { p_ = p; }
  void perform_op(const double* x, double* y) const {
    ++applications;
    smat(x, pair_.n(), X_);
    pair_.congruences_lower(X_, p_, 1.0 - p_, Y_);
    internal::svec_lower(Y_, y);
  }

 private:
  double p_;
  mutable Matrix X_, Y_;
};

/// The Markov mode-coupled operator (markov.hpp) in the Schur basis of G: block 0 = ON,
/// Q_ON' = (1-p) T Q_ON T^T + q A^ Q_OFF A^^T, Q_OFF' = p T Q_ON T^T + (1-q) A^ Q_OFF A^^T.
class MarkovSchurProduct : public SchurOperator<2> {
 public:
  MarkovSchurProduct(const internal::SchurPair& pair, double p, double q) : SchurOperator(pair), p_(p), q_(q) {}
  void perform_op(const double* x, double* y) const {
    ++applications;
    const int n = pair_.n();
    const int size = svec_size(n);
    smat(x, n, X_);
    pair_.congruence_G_lower(X_, closed_);
    smat(x + size, n, X_);
    pair_.congruence_A_lower(X_, open_);
    Y_.resize(n, n);
    Y_.triangularView<Eigen::Lower>() = (1.0 - p_) * closed_ + q_ * open_;
    internal::svec_lower(Y_, y);
    Y_.triangularView<Eigen::Lower>() = p_ * closed_ + (1.0 - q_) * open_;
    internal::svec_lower(Y_, y + size);
  }

 private:
  double p_, q_;
  mutable Matrix X_, Y_, closed_, open_;
};

/// The adjoint of BernoulliSchurProduct under the trace inner product:
/// Y -> p A^^T Y A^ + (1 - p) T^T Y T.
class BernoulliSchurAdjoint : public SchurOperator<1> {
 public:
  BernoulliSchurAdjoint(const internal::SchurPair& pair, double p) : SchurOperator(pair), p_(p) {}
  void perform_op(const double* x, double* y) const {
    ++applications;
    smat(x, pair_.n(), X_);
    W_.noalias() = pair_.A_hat().transpose() * X_;
    Y_.noalias() = p_ * W_ * pair_.A_hat();
    W_.noalias() = pair_.T().transpose() * X_;
    Y_.noalias() += (1.0 - p_) * W_ * pair_.T();
    internal::svec_lower(Y_, y);
  }

 private:
  double p_;
  mutable Matrix X_, W_, Y_;
};

/// The adjoint of MarkovSchurProduct under the trace inner product (svec is an isometry,
/// so this is the transpose of its svec matrix): with T* Y = T^T Y T and A^* Y = A^^T Y A^,
/// Y_ON' = T*((1-p) Y_ON + p Y_OFF), Y_OFF' = A^*(q Y_ON + (1-q) Y_OFF). Its Perron vector
/// is the left Perron vector of the Markov operator (a PSD pair as well).
class MarkovSchurAdjoint : public SchurOperator<2> {
 public:
  MarkovSchurAdjoint(const internal::SchurPair& pair, double p, double q) : SchurOperator(pair), p_(p), q_(q) {}
  void perform_op(const double* x, double* y) const {
    ++applications;
    const int n = pair_.n();
    const int size = svec_size(n);
    smat(x, n, on_);
    smat(x + size, n, off_);
    X_ = (1.0 - p_) * on_ + p_ * off_;
    W_.noalias() = pair_.T().transpose() * X_;
    Y_.noalias() = W_ * pair_.T();
    internal::svec_lower(Y_, y);
    X_ = q_ * on_ + (1.0 - q_) * off_;
    W_.noalias() = pair_.A_hat().transpose() * X_;
    Y_.noalias() = W_ * pair_.A_hat();
    internal::svec_lower(Y_, y + size);
  }

 private:
  double p_, q_;
  mutable Matrix on_, off_, X_, W_, Y_;
};

/// What one Arnoldi run returns: the Ritz pairs (all converged), or why there are none.
struct RitzPairs {
  bool converged = false;
  ComplexVector values;
  Eigen::MatrixXcd vectors;
  long restarts = 0;
  Eigen::Index subspace = 0;
  std::string message;
};

/// Implicitly restarted Arnoldi for nev eigenvalues by `rule`, widening the Krylov
/// subspace (x2, up to 320 or the dimension) when a run does not converge: clustered
/// moduli (G (x) G of a lightly damped G) slow a small subspace down badly. `start`
/// (optional) is the starting vector; Spectra's own deterministic random start otherwise.
template <class Op>
RitzPairs arnoldi(const Op& op, Eigen::Index nev, Spectra::SortRule rule, const Vector* start,
                  int max_restarts, double tolerance, Eigen::Index first_subspace = 20) {
  RitzPairs out;
  const Eigen::Index d = op.rows();
  nev = std::max<Eigen::Index>(1, std::min(nev, d - 2));
  for (Eigen::Index ncv = std::max(2 * nev + 1, first_subspace);; ncv *= 2) {
    ncv = std::min(ncv, d);
    out.subspace = ncv;
    try {
      Spectra::GenEigsSolver<const Op> eigs(op, nev, ncv);
      if (start && start->size() == d && start->norm() > 0)
        eigs.init(start->data());
      else
        eigs.init();
      eigs.compute(rule, max_restarts, tolerance, rule);
      out.restarts += static_cast<long>(eigs.num_iterations());
      if (eigs.info() == Spectra::CompInfo::Successful) {
        out.values = eigs.eigenvalues();
        out.vectors = eigs.eigenvectors();
        out.converged = true;
        return out;
      }
      out.message = "Arnoldi did not converge";
    } catch (const std::runtime_error& error) {
      // Spectra throws when the Krylov space breaks down (a zero or nilpotent operator:
      // "UpperHessenbergSchur: Schur decomposition failed"): no answer, not a crash.
      out.message = std::string("Arnoldi failed (") + error.what() + ")";
    }
    if (ncv == d || ncv >= 320) break;
  }
  return out;
}

/// The real vector of a Ritz pair with a real eigenvalue: the larger of its real and
/// imaginary parts (Spectra's eigenvectors carry an arbitrary complex phase).
inline Vector real_vector(const ComplexVector& v) {
  const Vector re = v.real(), im = v.imag();
  Vector out = re.norm() >= im.norm() ? re : im;
  const double norm = out.norm();
  if (norm > 0) out /= norm;
  return out;
}

/// rho by Arnoldi on a Schur-basis (or generic) product, with the eigenpair's residual
/// through the operator and the cone bracket of its eigenvector. `perron` (optional)
/// receives the real Perron vector (for warm starts).
template <class Op>
SpectralRadius arnoldi_spectral_radius(const Op& product, const SpectralRadiusOptions& options,
                                       const Vector* start, Vector* perron = nullptr) {
  SpectralRadius result;
  result.summary.method_used = "arnoldi";
  const Eigen::Index d = product.rows();
  const RitzPairs ritz = arnoldi(product, options.arnoldi_eigenvalues, Spectra::SortRule::LargestMagn,
                                 start, options.arnoldi_max_restarts, options.arnoldi_tolerance,
                                 options.arnoldi_subspace);
  result.summary.iterations = static_cast<int>(ritz.restarts);
  if (!ritz.converged) {
    result.summary.termination = Termination::kMaxIterations;
    result.summary.message = ritz.message;
    result.summary.operator_applications = product.applications;
    return result;
  }
  // The Perron root is real and of largest modulus; a complex pair of the same modulus
  // (to rounding) may be listed first, so prefer the real Ritz value at the top modulus.
  const double top = ritz.values.cwiseAbs().maxCoeff();
  Eigen::Index pick = 0;
  double best_imag = std::numeric_limits<double>::infinity();
  for (Eigen::Index k = 0; k < ritz.values.size(); ++k) {
    if (std::abs(ritz.values(k)) < top * (1 - kTopModulusTie)) continue;
    const double imag = std::abs(ritz.values(k).imag());
    if (imag < best_imag) {
      best_imag = imag;
      pick = k;
    }
  }
  const std::complex<double> lambda = ritz.values(pick);
  const ComplexVector v = ritz.vectors.col(pick);
  const Vector re = v.real(), im = v.imag();
  Vector y_re(d), y_im(d);
  product.perform_op(re.data(), y_re.data());
  product.perform_op(im.data(), y_im.data());
  const ComplexVector Tv = y_re.cast<std::complex<double>>() +
                           std::complex<double>(0, 1) * y_im.cast<std::complex<double>>();
  const double scale = std::max(std::abs(lambda), std::numeric_limits<double>::min());
  result.value = top;
  result.summary.relative_residual = (Tv - lambda * v).norm() / (scale * v.norm());
  result.summary.termination = Termination::kConverged;
  result.summary.message = "Krylov subspace " + std::to_string(ritz.subspace);
  // Certificate from the Perron vector (real eigenvalue only).
  if (best_imag <= kRealPerronRoot * top) {
    const Vector x = real_vector(v);
    Vector tx(d);
    product.perform_op(x.data(), tx.data());
    if (perron) *perron = x;
    if (const auto bracket = cone_bracket(x.data(), tx.data(), product.n(), product.blocks())) {
      result.lower = bracket->first;
      result.upper = bracket->second;
      // A Ritz value outside a valid bracket is wrong (a defective operator's eigenvalue
      // is ill-conditioned): the bracket is the better answer.
      result.value = std::clamp(result.value, bracket->first, bracket->second);
    }
  }
  result.summary.operator_applications = product.applications;
  return result;
}
#endif

}  // namespace covop::lyapunov::internal
