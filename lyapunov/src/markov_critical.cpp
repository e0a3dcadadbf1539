// The exact Markov boundary p_bar(q) along p at a fixed q (see markov.hpp).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <complex>
#include <cstdio>
#include <limits>
#include <map>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Eigenvalues>

#include "covop/core/linalg.hpp"
#include "covop/lyapunov/markov.hpp"
#include "covop/lyapunov/operator.hpp"
#include "covop/lyapunov/region.hpp"
#include "covop/lyapunov/stein.hpp"
#include "krylov.hpp"
#include "roots.hpp"
#include "schur_pair.hpp"

namespace covop::lyapunov {

namespace {

using Clock = std::chrono::steady_clock;

/// rho(A_markov(p, q)) along p for one plant and q, with the count of evaluations: warm
/// started (MarkovPerronSolver) on the matrix-free path, the safeguarded spectral_radius
/// from scratch otherwise (a value that does not depend on the evaluations before it).
class LineRho {
 public:
  LineRho(const Matrix& A, const Matrix& G, double q, bool warm, const SpectralRadiusOptions& options)
      : A_(A), G_(G), q_(q), options_(options) {
    if (warm) solver_.emplace(A, G);
  }
  /// Memoized: the root search revisits the midpoints that bracketed it.
  double operator()(double p) {
    if (const auto it = known_.find(p); it != known_.end()) return it->second;
    ++evaluations_;
    return known_[p] = solver_ ? solver_->spectral_radius(p, q_)
                               : spectral_radius(MarkovOperator(A_, G_, p, q_), options_).value;
  }
  int evaluations() const { return evaluations_; }

 private:
  const Matrix& A_;
  const Matrix& G_;
  double q_;
  SpectralRadiusOptions options_;
  std::optional<MarkovPerronSolver> solver_;
  std::map<double, double> known_;
  int evaluations_ = 0;
};

std::vector<double> dense_candidates(const Matrix& A, const Matrix& G, double q, bool& ok) {
  const Matrix M0 = MarkovOperator(A, G, 0, q).to_dense_svec();
  const Matrix M1 = MarkovOperator(A, G, 1, q).to_dense_svec() - M0;
  return internal::affine_pencil_roots(M0, M1, ok);
}

#ifdef COVOP_WITH_SPECTRA
/// K = (I - G(x)G)^{-1} (q A(x)A S_A - I) G(x)G on svec in the Schur basis of G (see
/// markov.hpp), S_A = (I - (1-q) A(x)A)^{-1} solved in the Schur basis of A: with
/// R = V^T U (A = V S V^T, G = U T U^T), a symmetric Y in G's basis is R Y R^T in A's.
class MarkovPencilProduct {
 public:
  using Scalar = double;
  MarkovPencilProduct(const internal::SchurPair& pair, const Matrix& A, double q)
      : pair_(pair), off_(A, 1.0 - q), q_(q) {
    R_ = off_.U().transpose() * pair_.U();
    if (off_.solvable()) off_.cache_block_solves();
  }
  bool solvable() const { return pair_.stein().solvable() && off_.solvable(); }
  Eigen::Index rows() const { return svec_size(pair_.n()); }
  Eigen::Index cols() const { return rows(); }

  /// Y = S_A(G(x)G X) (full symmetric, G's basis) and the lower triangle of G(x)G X in GX.
  void open_block(const Matrix& X, Matrix& GX, Matrix& Y) const {
    pair_.congruence_G_lower(X, GX);
    GX.triangularView<Eigen::StrictlyUpper>() = GX.transpose();
    if (q_ == 1.0) {
      Y = GX;  // S_A = I
      return;
    }
    Z_.noalias() = R_ * GX;
    Y.noalias() = Z_ * R_.transpose();
    off_.solve_symmetric_in_schur_basis(Y);
    ++stein_solves;
    Z_.noalias() = R_.transpose() * Y;
    Y.noalias() = Z_ * R_;
    Y = 0.5 * (Y + Y.transpose()).eval();
  }

  void perform_op(const double* x, double* y) const {
    ++applications;
    smat(x, pair_.n(), X_);
    if (q_ > 0) {
      open_block(X_, GX_, S_);
      pair_.congruence_A_lower(S_, W_);
      W_.triangularView<Eigen::Lower>() = q_ * W_ - GX_;
    } else {
      // q = 0: K = -(I - G(x)G)^{-1} G(x)G, no OFF block to solve for.
      pair_.congruence_G_lower(X_, W_);
      W_.triangularView<Eigen::Lower>() = -W_;
    }
    pair_.stein_solve(W_);
    ++stein_solves;
    internal::svec_lower(W_, y);
  }

  mutable long applications = 0;
  mutable long stein_solves = 0;

 private:
  const internal::SchurPair& pair_;
  SteinSchurSolver off_;
  double q_;
  Matrix R_;
  mutable Matrix X_, GX_, S_, W_, Z_;
};
#endif

}  // namespace

MarkovCriticalProbability markov_critical_probability(const Matrix& A, const Matrix& closed_loop, double q,
                                                      const CriticalProbabilityOptions& options) {
  if (A.rows() != A.cols() || closed_loop.rows() != A.rows() || closed_loop.cols() != A.cols())
    throw std::invalid_argument("markov_critical_probability: A and the closed loop must be n x n");
  if (!(q >= 0 && q <= 1)) throw std::invalid_argument("markov_critical_probability: q must be in [0, 1]");
  const auto start = Clock::now();
  const int n = static_cast<int>(A.rows());
  MarkovCriticalProbability result;
  result.summary.method_requested = options.method == CriticalMethod::kAuto ? "auto"
                                    : options.method == CriticalMethod::kPencil ? "pencil"
                                    : options.method == CriticalMethod::kPencilKrylov ? "pencil-krylov"
                                                                                       : "bisection";
  const auto finish = [&](const char* method, Termination termination, std::string message) {
    result.summary.method_used = method;
    result.summary.termination = termination;
    result.summary.message = std::move(message);
    result.summary.seconds = std::chrono::duration<double>(Clock::now() - start).count();
    return result;
  };
  // p = 0: block triangular, rho = max(rho(G)^2, (1 - q) rho(A)^2).
  const double rho_G = covop::spectral_radius(closed_loop), rho_A = covop::spectral_radius(A);
  if (!(std::max(rho_G * rho_G, (1 - q) * rho_A * rho_A) < 1)) {
    result.critical_p = 0;
    result.certified = true;
    return finish("closed-form", Termination::kConverged,
                  rho_G >= 1 ? "rho(G) >= 1: unstable at p = 0" : "(1 - q) rho(A)^2 >= 1: the OFF mode alone diverges");
  }
  LineRho rho(A, closed_loop, q, n > options.spectral.dense_max_n, options.spectral);
  const auto take = [&](const internal::RootOutcome& outcome, const char* method, std::string note) {
    result.critical_p = outcome.p;
    result.certified = outcome.certified;
    result.summary.relative_residual = outcome.residual;
    result.summary.iterations = rho.evaluations();
    if (!outcome.message.empty()) note = note.empty() ? outcome.message : note + "; " + outcome.message;
    return finish(method, outcome.certified ? Termination::kConverged : Termination::kInaccurate, note);
  };
  CriticalMethod method = options.method;
  if (method == CriticalMethod::kAuto)
    method = n <= options.dense_max_n ? CriticalMethod::kPencil : CriticalMethod::kPencilKrylov;
  std::string note;
  if (method == CriticalMethod::kPencil) {
    bool ok = false;
    result.candidates = dense_candidates(A, closed_loop, q, ok);
    if (ok) return take(internal::first_unstable(rho, result.candidates), "pencil", "");
    note = "QZ failed on the dense pencil";
    method = CriticalMethod::kBisection;
  }
#ifdef COVOP_WITH_SPECTRA
  if (method == CriticalMethod::kPencilKrylov) {
    const internal::SchurPair pair(A, closed_loop);
    const MarkovPencilProduct product(pair, A, q);
    const auto count = [&] {
      result.summary.operator_applications = pair.congruences();
      result.summary.stein_solves = product.stein_solves;
    };
    if (!product.solvable()) {
      note = "a mode's Stein equation is numerically singular: no pencil";
    } else {
      const Eigen::Index d = product.rows();
      const Eigen::Index cap = std::min<Eigen::Index>(options.krylov_max_eigenvalues, d - 3);
      Eigen::Index nev = std::min<Eigen::Index>(std::max(options.krylov_first_eigenvalues, 1), std::max<Eigen::Index>(cap, 1));
      for (;;) {
        const internal::RitzPairs ritz = internal::arnoldi(product, nev, Spectra::SortRule::LargestReal, nullptr,
                                                           options.spectral.arnoldi_max_restarts,
                                                           options.krylov_tolerance);
        if (!ritz.converged) {
          note = "pencil Krylov run: " + ritz.message;
          break;
        }
        // Real eigenvalues mu > 1 are roots p = 1/mu in (0, 1); the largest real one is the
        // smallest root, and every eigenvalue of larger real part is in the list.
        std::vector<double> roots;
        Eigen::Index best = -1;
        for (Eigen::Index k = 0; k < ritz.values.size(); ++k) {
          const std::complex<double> mu = ritz.values(k);
          if (!(mu.real() > 1) || std::abs(mu.imag()) > internal::kRealRoot * std::abs(mu)) continue;
          roots.push_back(1 / mu.real());
          if (best < 0 || mu.real() > ritz.values(best).real()) best = k;
        }
        std::sort(roots.begin(), roots.end());
        const bool complete = ritz.values.real().minCoeff() < 1 || ritz.values.size() >= d - 2;
        if (best >= 0) {
          // The eigenvector pair (Q_ON, Q_OFF = c S_A G(x)G Q_ON) at the smallest root c is the
          // Perron pair when rho(c) = 1: its cone bracket certifies the root outright.
          const double c = roots.front();
          const Vector x = internal::real_vector(ritz.vectors.col(best));
          Matrix X, GX, S;
          smat(x.data(), n, X);
          product.open_block(X, GX, S);
          Vector v(2 * d), tv(2 * d);
          v.head(d) = x;
          v.tail(d) = c * svec(S);
          internal::MarkovSchurProduct(pair, c, q).perform_op(v.data(), tv.data());
          const auto bracket = internal::cone_bracket(v.data(), tv.data(), n, 2);
          if (bracket && std::abs(bracket->first - 1) <= internal::kRootResidual && std::abs(bracket->second - 1) <= internal::kRootResidual) {
            result.candidates = roots;
            result.critical_p = c;
            result.certified = true;
            result.summary.relative_residual = std::max(std::abs(bracket->first - 1), std::abs(bracket->second - 1));
            result.summary.iterations = 0;
            count();
            return finish("pencil-krylov", Termination::kConverged, "cone bracket of the root's eigenvector pair");
          }
        }
        if (best >= 0 || complete || nev >= cap) {
          result.candidates = roots;
          count();
          std::string incomplete = best < 0 && !complete ? "no real eigenvalue > 1 among the pencil's " +
                                                               std::to_string(ritz.values.size()) +
                                                               " eigenvalues of largest real part; checked on rho"
                                                         : "";
          return take(internal::first_unstable(rho, roots), "pencil-krylov", incomplete);
        }
        nev = std::min(2 * nev, cap);
      }
      count();
    }
    method = CriticalMethod::kBisection;
  }
#else
  if (method == CriticalMethod::kPencilKrylov) {
    note = "built without Spectra";
    method = CriticalMethod::kBisection;
  }
#endif
  return take(internal::scan(rho, options.scan_points), "bisection", note);
}

}  // namespace covop::lyapunov
