#include "covop/lyapunov/operator.hpp"

#include <cmath>
#include <numbers>
#include <stdexcept>

#include "covop/core/errors.hpp"

namespace covop::lyapunov {

void svec(const Matrix& X, double* out) {
  const int n = static_cast<int>(X.rows());
  int k = 0;
  for (int j = 0; j < n; ++j) {
    out[k++] = X(j, j);
    for (int i = j + 1; i < n; ++i) out[k++] = std::numbers::sqrt2 * 0.5 * (X(i, j) + X(j, i));
  }
}

Vector svec(const Matrix& X) {
  Vector v(svec_size(static_cast<int>(X.rows())));
  svec(X, v.data());
  return v;
}

void smat(const double* in, int n, Matrix& X) {
  X.resize(n, n);
  int k = 0;
  for (int j = 0; j < n; ++j) {
    X(j, j) = in[k++];
    for (int i = j + 1; i < n; ++i) X(i, j) = X(j, i) = in[k++] / std::numbers::sqrt2;
  }
}

Matrix smat(const Vector& v, int n) {
  COVOP_DEMAND(v.size() == svec_size(n));
  Matrix X;
  smat(v.data(), n, X);
  return X;
}

void SecondMomentOperator::apply_svec(const double* x, double* y) const {
  const int nn = n();
  const int size = svec_size(nn);
  std::vector<Matrix> in(blocks()), out(blocks());
  for (int b = 0; b < blocks(); ++b) smat(x + b * size, nn, in[b]);
  apply(in, out);
  for (int b = 0; b < blocks(); ++b) svec(out[b], y + b * size);
}

Matrix SecondMomentOperator::to_dense_svec() const {
  const int d = svec_dimension();
  Matrix M(d, d);
  Vector e = Vector::Zero(d);
  for (int k = 0; k < d; ++k) {
    e(k) = 1.0;
    apply_svec(e.data(), M.col(k).data());
    e(k) = 0.0;
  }
  return M;
}

BernoulliOperator::BernoulliOperator(Matrix A, Matrix closed_loop, double p)
    : A_(std::move(A)), G_(std::move(closed_loop)), p_(p) {
  if (A_.rows() != A_.cols() || G_.rows() != A_.rows() || G_.cols() != A_.cols())
    throw std::invalid_argument("BernoulliOperator: A and the closed loop must be n x n");
  if (!(p >= 0.0 && p <= 1.0))
    throw std::invalid_argument("BernoulliOperator: p must be in [0, 1]");
}

Matrix BernoulliOperator::apply(const Matrix& P) const {
  Matrix out = p_ * (A_ * P * A_.transpose());
  out.noalias() += (1.0 - p_) * (G_ * P * G_.transpose());
  return out;
}

void BernoulliOperator::apply(const std::vector<Matrix>& in, std::vector<Matrix>& out) const {
  COVOP_DEMAND(in.size() == 1);
  out.resize(1);
  out[0] = apply(in[0]);
}

Matrix congruence_svec(const Matrix& F) {
  // Column (k, l) of the svec matrix is svec(F E_kl F^T) with the orthonormal basis
  // E_kk = e_k e_k^T, E_kl = (e_k e_l^T + e_l e_k^T) / sqrt2 (k > l); entry (i, j) of
  // F E_kl F^T is (F_ik F_jl + F_il F_jk) / sqrt2, and svec scales i > j by sqrt2.
  const int n = static_cast<int>(F.rows());
  const int d = svec_size(n);
  Matrix M(d, d);
  constexpr double r2 = std::numbers::sqrt2;
  int col = 0;
  for (int l = 0; l < n; ++l)
    for (int k = l; k < n; ++k, ++col) {
      int row = 0;
      for (int j = 0; j < n; ++j)
        for (int i = j; i < n; ++i, ++row) {
          double v;
          if (k == l)
            v = (i == j) ? F(i, k) * F(i, k) : r2 * F(i, k) * F(j, k);
          else
            v = (i == j) ? r2 * F(i, k) * F(i, l) : F(i, k) * F(j, l) + F(i, l) * F(j, k);
          M(row, col) = v;
        }
    }
  return M;
}

Matrix BernoulliOperator::to_dense_svec() const {
  return p_ * congruence_svec(A_) + (1.0 - p_) * congruence_svec(G_);
}

}  // namespace covop::lyapunov
