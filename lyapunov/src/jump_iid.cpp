// The collapsed operator of a jump system with i.i.d. modes and its exact resolvent
// (jump.hpp: IidJumpOperator; jump_iid.hpp: IidResolvent).
#include "jump_iid.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include <Eigen/SVD>

#include "covop/core/linalg.hpp"
#include "covop/lyapunov/tolerances.hpp"
#include "krylov.hpp"

namespace covop::lyapunov {

std::optional<Vector> iid_mode_distribution(const JumpSystem& system) {
  const Eigen::Index k = system.transition.rows();
  if (k < 1 || system.transition.cols() != k) return std::nullopt;
  for (Eigen::Index i = 1; i < k; ++i) {
    const double difference = (system.transition.row(i) - system.transition.row(0)).cwiseAbs().maxCoeff();
    if (difference > internal::kIidTransitionTolerance) return std::nullopt;
  }
  return Vector(system.transition.row(0).transpose());
}

SpectralRadius jump_spectral_radius(const JumpSystem& system, const SpectralRadiusOptions& options) {
  if (const std::optional<Vector> pi = iid_mode_distribution(system)) return spectral_radius(IidJumpOperator(system.F, *pi), options);
  return spectral_radius(JumpOperator(system), options);
}

IidJumpOperator::IidJumpOperator(const std::vector<Matrix>& F, const Vector& pi) {
  if (F.empty() || static_cast<Eigen::Index>(F.size()) != pi.size())
    throw std::invalid_argument("IidJumpOperator: one probability per mode matrix is required");
  const Eigen::Index N = F.front().rows();
  for (const Matrix& f : F)
    if (f.rows() != N || f.cols() != N) throw std::invalid_argument("IidJumpOperator: every mode matrix must be N x N");
  if (!((pi.array() >= 0).all()) || !(pi.sum() > 0))
    throw std::invalid_argument("IidJumpOperator: the mode probabilities must be >= 0 with a positive sum");
  const Vector w = pi / pi.sum();
  mean_ = Matrix::Zero(N, N);
  double scale = 0;
  for (std::size_t i = 0; i < F.size(); ++i) {
    mean_ += w(static_cast<Eigen::Index>(i)) * F[i];
    scale = std::max(scale, F[i].norm());
  }
  // Singular values below this are rounding in the differences F_i - Fm (which are exact
  // low-rank updates of one another in a networked loop: the command's rows).
  const double cutoff = 64 * std::numeric_limits<double>::epsilon() * std::max(scale, 1.0);
  for (std::size_t i = 0; i < F.size(); ++i) {
    const double weight = w(static_cast<Eigen::Index>(i));
    if (weight == 0.0) continue;
    const Matrix D = F[i] - mean_;
    const Eigen::JacobiSVD<Matrix> svd(D, Eigen::ComputeThinU | Eigen::ComputeThinV);
    Eigen::Index r = 0;
    while (r < svd.singularValues().size() && svd.singularValues()(r) > cutoff) ++r;
    if (r == 0) continue;
    Term term;
    term.weight = weight;
    term.U = svd.matrixU().leftCols(r) * svd.singularValues().head(r).asDiagonal();
    term.V = svd.matrixV().leftCols(r);
    terms_.push_back(std::move(term));
  }
}

int IidJumpOperator::low_rank() const {
  int total = 0;
  for (const Term& t : terms_) total += static_cast<int>(t.U.cols() * (t.U.cols() + 1) / 2);
  return total;
}

Matrix IidJumpOperator::apply(const Matrix& X) const {
  Matrix Y = mean_ * X * mean_.transpose();
  for (const Term& t : terms_) {
    const Matrix Z = t.V.transpose() * X * t.V;
    Y.noalias() += t.weight * (t.U * Z * t.U.transpose());
  }
  return symmetrize(Y);
}

void IidJumpOperator::apply(const std::vector<Matrix>& in, std::vector<Matrix>& out) const {
  if (in.size() != 1) throw std::invalid_argument("IidJumpOperator::apply: one block");
  out.resize(1);
  out[0] = apply(in[0]);
}

Matrix IidJumpOperator::to_dense_svec() const {
  Matrix M = congruence_svec(mean_);
  const int N = n();
  // The low-rank terms, column by column (their svec matrices are small-rank too).
  if (terms_.empty()) return M;
  const int d = svec_size(N);
  Vector e = Vector::Zero(d), y(d);
  Matrix X, Y;
  for (int c = 0; c < d; ++c) {
    e(c) = 1.0;
    smat(e.data(), N, X);
    Y = Matrix::Zero(N, N);
    for (const Term& t : terms_) Y.noalias() += t.weight * (t.U * (t.V.transpose() * X * t.V) * t.U.transpose());
    svec(symmetrize(Y), y.data());
    M.col(c) += y;
    e(c) = 0.0;
  }
  return M;
}

namespace internal {
namespace {

/// The Woodbury step of X - L(X) = C after the Stein solve X = S(C): the small unknowns
/// z = Z_i[a][b] from Z_i = V_i^T X V_i, then X += sum pi_i z S(U_i E_ab U_i^T).
template <class Terms, class Unknowns>
void woodbury_correction(const Terms& terms, const Unknowns& unknowns, const Eigen::PartialPivLU<Matrix>& system,
                         const std::vector<Matrix>& basis, Matrix& X) {
  const Eigen::Index R = static_cast<Eigen::Index>(unknowns.size());
  Vector rhs(R);
  for (Eigen::Index row = 0; row < R; ++row) {
    const auto& v = unknowns[row];
    const Matrix& V = terms[v.term].V;
    rhs(row) = V.col(v.a).dot(X * V.col(v.b));
  }
  const Vector z = system.solve(rhs);
  for (Eigen::Index col = 0; col < R; ++col) X += (terms[unknowns[col].term].weight * z(col)) * basis[col];
}

}  // namespace

IidResolvent::IidResolvent(const IidJumpOperator& op) : op_(op), stein_(op.mean()) {
  if (!stein_.solvable()) return;
  stein_.cache_block_solves();
  const auto& terms = op.terms();
  for (int i = 0; i < static_cast<int>(terms.size()); ++i) {
    const Eigen::Index r = terms[i].U.cols();
    for (int a = 0; a < r; ++a)
      for (int b = a; b < r; ++b) {
        unknowns_.push_back({i, a, b});
        // U E_ab U^T with E_ab = e_a e_b^T + e_b e_a^T (a != b) or e_a e_a^T.
        const auto& U = terms[i].U;
        Matrix B = U.col(a) * U.col(b).transpose();
        if (a != b) B += U.col(b) * U.col(a).transpose();
        basis_.push_back(stein_.solve(B));
        ++stein_solves_;
      }
  }
  const Eigen::Index R = static_cast<Eigen::Index>(unknowns_.size());
  if (R == 0) {  // no spread: the Stein solve alone is the resolvent
    ok_ = true;
    return;
  }
  Matrix K = Matrix::Identity(R, R);
  for (Eigen::Index col = 0; col < R; ++col) {
    const Unknown& u = unknowns_[col];
    const double weight = terms[u.term].weight;
    for (Eigen::Index row = 0; row < R; ++row) {
      const Unknown& v = unknowns_[row];
      const auto& V = terms[v.term].V;
      K(row, col) -= weight * V.col(v.a).dot(basis_[col] * V.col(v.b));
    }
  }
  if (!K.allFinite()) return;
  system_.compute(K);
  // A singular small system (rho(L) = 1 exactly) leaves a non-finite or huge inverse.
  const double rcond = system_.rcond();
  ok_ = std::isfinite(rcond) && rcond > 1e3 * std::numeric_limits<double>::epsilon();
}

Matrix IidResolvent::solve(const Matrix& C) const {
  Matrix X = stein_.solve(C);
  ++stein_solves_;
  const Eigen::Index R = static_cast<Eigen::Index>(unknowns_.size());
  if (R == 0) return X;
  woodbury_correction(op_.terms(), unknowns_, system_, basis_, X);
  return symmetrize(X);
}

IidSchurProduct::IidSchurProduct(const IidJumpOperator& op) : pair_(op.mean(), op.mean()) {
  for (const auto& t : op.terms()) terms_.push_back({t.weight, pair_.U().transpose() * t.U, pair_.U().transpose() * t.V});
}

void IidSchurProduct::perform_op(const double* x, double* y) const {
  ++applications;
  smat(x, pair_.n(), X_);
  pair_.congruence_G_lower(X_, Y_);
  for (const Term& t : terms_) {
    W_.noalias() = X_ * t.V;
    Z_.noalias() = t.V.transpose() * W_;
    W_.noalias() = t.U * Z_;
    Y_.triangularView<Eigen::Lower>() += t.weight * (W_ * t.U.transpose());
  }
  svec_lower(Y_, y);
}

namespace {

/// D = U V^T from a thin SVD, singular values below `cutoff` dropped (U carries them).
bool low_rank_factor(const Matrix& D, double cutoff, Matrix& U, Matrix& V) {
  const Eigen::JacobiSVD<Matrix> svd(D, Eigen::ComputeThinU | Eigen::ComputeThinV);
  Eigen::Index r = 0;
  while (r < svd.singularValues().size() && svd.singularValues()(r) > cutoff) ++r;
  if (r == 0) return false;
  U = svd.matrixU().leftCols(r) * svd.singularValues().head(r).asDiagonal();
  V = svd.matrixV().leftCols(r);
  return true;
}

Matrix weighted_mean(const std::vector<Matrix>& F, const Vector& pi) {
  Matrix M = Matrix::Zero(F.front().rows(), F.front().cols());
  for (std::size_t i = 0; i < F.size(); ++i) M += pi(static_cast<Eigen::Index>(i)) * F[i];
  return M;
}

}  // namespace

IidPencilSchurProduct::IidPencilSchurProduct(const std::vector<Matrix>& F, const Vector& pi0, const Vector& pi1)
    : N_(static_cast<int>(F.front().rows())), stein_(weighted_mean(F, pi0 / pi0.sum())) {
  if (!stein_.solvable()) return;
  stein_.cache_block_solves();
  const Vector w0 = pi0 / pi0.sum(), w1 = pi1 / pi1.sum();
  const Matrix& Q = stein_.U();
  const Matrix mean0 = weighted_mean(F, w0);
  double scale = 0;
  for (const Matrix& f : F) scale = std::max(scale, f.norm());
  const double cutoff = 64 * std::numeric_limits<double>::epsilon() * std::max(scale, 1.0);
  Matrix U, V;
  for (std::size_t i = 0; i < F.size(); ++i) {
    const double a = w0(static_cast<Eigen::Index>(i)), change = w1(static_cast<Eigen::Index>(i)) - a;
    if ((a == 0.0 && change == 0.0) || !low_rank_factor(F[i] - mean0, cutoff, U, V)) continue;
    const Matrix U_hat = Q.transpose() * U, V_hat = Q.transpose() * V;
    if (a != 0.0) zero_terms_.push_back({a, U_hat, V_hat});
    if (change != 0.0) change_terms_.push_back({change, U_hat, V_hat});
  }
  if (low_rank_factor(weighted_mean(F, w1) - mean0, cutoff, U, V)) {
    dF_left_ = Q.transpose() * U;
    dF_right_ = Q.transpose() * V;
  }
  // The Woodbury system of I - L(0) in the Schur basis (IidResolvent's, without basis changes).
  for (int i = 0; i < static_cast<int>(zero_terms_.size()); ++i) {
    const Matrix& Ui = zero_terms_[i].U;
    for (int a = 0; a < Ui.cols(); ++a)
      for (int b = a; b < Ui.cols(); ++b) {
        unknowns_.push_back({i, a, b});
        Matrix B = Ui.col(a) * Ui.col(b).transpose();
        if (a != b) B += Ui.col(b) * Ui.col(a).transpose();
        stein_.solve_symmetric_in_schur_basis(B);
        basis_.push_back(std::move(B));
        ++stein_solves_;
      }
  }
  const Eigen::Index R = static_cast<Eigen::Index>(unknowns_.size());
  if (R == 0) {  // L(0) has no spread (one mode at t = 0): (I - L(0))^{-1} is the Stein solve
    ok_ = true;
    return;
  }
  Matrix K = Matrix::Identity(R, R);
  for (Eigen::Index col = 0; col < R; ++col)
    for (Eigen::Index row = 0; row < R; ++row) {
      const Unknown& v = unknowns_[row];
      const Matrix& Vv = zero_terms_[v.term].V;
      K(row, col) -= zero_terms_[unknowns_[col].term].weight * Vv.col(v.a).dot(basis_[col] * Vv.col(v.b));
    }
  if (!K.allFinite()) return;
  system_.compute(K);
  const double rcond = system_.rcond();
  ok_ = std::isfinite(rcond) && rcond > 1e3 * std::numeric_limits<double>::epsilon();
}

void IidPencilSchurProduct::perform_op(const double* x, double* y) const {
  ++applications;
  smat(x, N_, X_);
  // (L(1) - L(0)) X^: the mean's cross terms and the change of the low-rank terms.
  Y_.setZero(N_, N_);
  if (dF_left_.size() > 0) {
    W_.noalias() = X_ * dF_right_;
    Z_.noalias() = stein_.T() * W_;
    Y_.noalias() = Z_ * dF_left_.transpose();
    Y_ += Y_.transpose().eval();
  }
  for (const Term& t : change_terms_) {
    W_.noalias() = X_ * t.V;
    Z_.noalias() = t.V.transpose() * W_;
    W_.noalias() = t.U * Z_;
    Y_.noalias() += t.weight * (W_ * t.U.transpose());
  }
  // (I - L(0))^{-1} by Woodbury around the Stein solve of T.
  stein_.solve_symmetric_in_schur_basis(Y_);
  ++stein_solves_;
  if (!unknowns_.empty()) woodbury_correction(zero_terms_, unknowns_, system_, basis_, Y_);
  svec(Y_, y);
}

SpectralRadius iid_spectral_radius(const IidJumpOperator& op, const SpectralRadiusOptions& options,
                                   const Matrix* start, Matrix* perron) {
#ifdef COVOP_WITH_SPECTRA
  if (op.n() > options.dense_max_n) {
    const IidSchurProduct product(op);
    const Matrix& Q = product.basis();
    Vector first = svec_identity(op.n(), 1);
    if (start && start->rows() == op.n() && start->allFinite() && start->norm() > 0) first = svec(Matrix(Q.transpose() * *start * Q));
    Vector x;
    SpectralRadius r = arnoldi_spectral_radius(product, options, &first, perron ? &x : nullptr);
    if (r.summary.converged() && r.summary.relative_residual <= kEigenpairResidual) {
      if (perron && x.size() == product.rows()) {
        Matrix X;
        smat(x.data(), op.n(), X);
        *perron = Q * X * Q.transpose();
      }
      return r;
    }
  }
#endif
  (void)start;
  if (perron) perron->resize(0, 0);
  return spectral_radius(op, options);
}

}  // namespace internal
}  // namespace covop::lyapunov
