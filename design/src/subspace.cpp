// Identification from an output log: VARX, Ho-Kalman, delta-method standard errors and
// autocovariance least squares. The model, the method and the assumptions are in
// subspace.hpp.
#include "covop/design/subspace.hpp"

#include <ceres/ceres.h>
#include <ceres/dynamic_autodiff_cost_function.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <utility>

#include <Eigen/Eigenvalues>
#include <Eigen/QR>
#include <Eigen/SVD>

#include "covop/core/errors.hpp"
#include "covop/core/option_error.hpp"
#include "covop/core/json_io.hpp"
#include "covop/core/linalg.hpp"
#include "covop/core/spec.hpp"
#include "covop/core/text.hpp"
#include "covop/lyapunov/stein.hpp"
#include "ceres_support.hpp"

namespace covop::design {

namespace {

std::string shown(double value) { return significant(value, 6); }

using Complex = std::complex<double>;

/// ceil(a / b) for positive ints.
int ceil_div(int a, int b) { return (a + b - 1) / b; }

void check_output_log(const OutputLogData& log) {
  if (log.y.rows() < 1) throw InputError("log.y", "expected at least one output (p >= 1), got 0 rows");
  if (log.u.rows() < 1) throw InputError("log.u", "expected at least one input (m >= 1), got 0 rows");
  if (log.u.cols() != log.y.cols())
    throw InputError("log.u", "expected one column per sample (N = " + std::to_string(log.y.cols()) + "), got " +
                                  std::to_string(log.u.cols()));
  if (!all_finite(log.y)) throw InputError("log.y", "must be finite (it has NaN or Inf entries)");
  if (!all_finite(log.u)) throw InputError("log.u", "must be finite (it has NaN or Inf entries)");
  if (log.received) {
    if (static_cast<Eigen::Index>(log.received->size()) != log.y.cols())
      throw InputError("log.received", "expected one entry per sample (" + std::to_string(log.y.cols()) + "), got " +
                                           std::to_string(log.received->size()));
    for (std::size_t k = 0; k < log.received->size(); ++k)
      if ((*log.received)[k] != 0 && (*log.received)[k] != 1)
        throw InputError("log.received", "entry " + std::to_string(k) + ": expected 0 or 1, got " +
                                             std::to_string((*log.received)[k]));
  }
}

/// Regressors phi_k = [z_{k-1}; ..; z_{k-f}] as rows, k = first..N-1, z = [u; y].
Matrix regressors(const Matrix& Z, int f, Eigen::Index first) {
  const Eigen::Index N = Z.cols(), q = Z.rows();
  Matrix Phi(N - first, f * q);
  for (Eigen::Index k = first; k < N; ++k)
    for (int i = 1; i <= f; ++i) Phi.block(k - first, (i - 1) * q, 1, q) = Z.col(k - i).transpose();
  return Phi;
}

struct VarxFit {
  Matrix Theta;    ///< p x d, [Psi_1 .. Psi_f]
  Matrix Sigma;    ///< p x p
  Matrix gram_inverse;  ///< (Phi^T Phi)^{-1}, d x d
  Matrix se;       ///< p x d
};

/// Least squares of Y (rows y_k^T) on Phi by a column-pivoted Householder QR with
/// unit-norm columns. Throws InputError("log") when Phi is rank deficient.
VarxFit fit_varx(const Matrix& Phi, const Matrix& Y, int f) {
  const Eigen::Index d = Phi.cols(), rows = Phi.rows(), p = Y.cols();
  Vector norms = Phi.colwise().norm().transpose();
  Matrix scaled = Phi;
  for (Eigen::Index j = 0; j < d; ++j)
    if (norms(j) > 0) scaled.col(j) /= norms(j);
  Eigen::ColPivHouseholderQR<Matrix> qr(scaled);
  qr.setThreshold(kRankTolerance);
  if (qr.rank() < d || (norms.array() == 0).any())
    throw InputError("log", "the VARX regressors (past inputs and outputs over a window of f = " + std::to_string(f) +
                                ") have rank " + std::to_string(qr.rank()) + " < " + std::to_string(d) +
                                ": A, B, C, K are not identifiable from this log (the inputs need excitation: a "
                                "dither, losses or quantization; an input that is zero or an exact function of "
                                "the outputs identifies nothing)");
  VarxFit fit;
  const Matrix coefficients = norms.cwiseInverse().asDiagonal() * qr.solve(Y);  // d x p
  fit.Theta = coefficients.transpose();
  const Matrix E = Y - Phi * coefficients;
  fit.Sigma = symmetrize(E.transpose() * E / static_cast<double>(rows - d));
  const Matrix R = qr.matrixR().topLeftCorner(d, d).triangularView<Eigen::Upper>();
  const Matrix R_inverse = R.triangularView<Eigen::Upper>().solve(Matrix::Identity(d, d));
  const auto& P = qr.colsPermutation();
  const Matrix inverse = P * (R_inverse * R_inverse.transpose()) * P.transpose();
  const Vector inverse_norms = norms.cwiseInverse();
  fit.gram_inverse = inverse_norms.asDiagonal() * inverse * inverse_norms.asDiagonal();
  fit.se.resize(p, d);
  for (Eigen::Index i = 0; i < p; ++i)
    for (Eigen::Index j = 0; j < d; ++j)
      fit.se(i, j) = std::sqrt(std::max(0.0, fit.Sigma(i, i) * fit.gram_inverse(j, j)));
  return fit;
}

/// The window's Hankel shape: r block rows, s block columns, r + s - 1 = f.
std::pair<int, int> hankel_shape(int f) {
  const int r = (f + 1) / 2;
  return {r, f + 1 - r};
}

/// Block Hankel of the p x q blocks of Theta: block (i, j) = Psi_{i+j-1}.
Matrix hankel(const Matrix& Theta, int f, int p, int q) {
  const auto [r, s] = hankel_shape(f);
  Matrix H(r * p, s * q);
  for (int i = 0; i < r; ++i)
    for (int j = 0; j < s; ++j) H.block(i * p, j * q, p, q) = Theta.block(0, (i + j) * q, p, q);
  return H;
}

struct Realization {
  Matrix A, B, C, K, Abar;
};

/// Ho-Kalman at order n.
Realization realize(const Matrix& Theta, int f, int n, int p, int m) {
  const int q = m + p;
  const auto [r, s] = hankel_shape(f);
  (void)s;
  const Eigen::JacobiSVD<Matrix> svd(hankel(Theta, f, p, q), Eigen::ComputeThinU | Eigen::ComputeThinV);
  const Vector root = svd.singularValues().head(n).cwiseSqrt();
  const Matrix O = svd.matrixU().leftCols(n) * root.asDiagonal();
  const Matrix Ctl = root.asDiagonal() * svd.matrixV().leftCols(n).transpose();
  Realization real;
  real.C = O.topRows(p);
  real.B = Ctl.leftCols(m);
  real.K = Ctl.block(0, m, n, p);
  const Matrix up = O.topRows((r - 1) * p), down = O.bottomRows((r - 1) * p);
  real.Abar = up.colPivHouseholderQr().solve(down);
  real.A = real.Abar + real.K * real.C;
  return real;
}

/// h_1..h_H stacked column-major into one vector (p m H).
Vector markov_vector(const Realization& real, int H) {
  const Eigen::Index p = real.C.rows(), m = real.B.cols();
  Vector h(p * m * H);
  Matrix power_B = real.B;  // A^{k-1} B
  for (int k = 0; k < H; ++k) {
    const Matrix hk = real.C * power_B;
    h.segment(k * p * m, p * m) = Eigen::Map<const Vector>(hk.data(), p * m);
    power_B = real.A * power_B;
  }
  return h;
}

std::vector<Complex> sorted_eigenvalues(const Matrix& A) {
  const Eigen::EigenSolver<Matrix> solver(A, false);
  std::vector<Complex> values(solver.eigenvalues().data(), solver.eigenvalues().data() + A.rows());
  std::sort(values.begin(), values.end(), [](Complex a, Complex b) {
    if (std::abs(a) != std::abs(b)) return std::abs(a) > std::abs(b);
    return a.imag() > b.imag();
  });
  return values;
}

/// The eigenvalues of A matched to `nominal` (each to the nearest unmatched one), as
/// [Re_1, Im_1, Re_2, Im_2, ...].
Vector matched_eigenvalues(const Matrix& A, const std::vector<Complex>& nominal) {
  const Eigen::EigenSolver<Matrix> solver(A, false);
  std::vector<Complex> values(solver.eigenvalues().data(), solver.eigenvalues().data() + A.rows());
  std::vector<bool> used(values.size(), false);
  Vector out(2 * static_cast<Eigen::Index>(nominal.size()));
  for (std::size_t i = 0; i < nominal.size(); ++i) {
    std::size_t best = 0;
    double distance = std::numeric_limits<double>::infinity();
    for (std::size_t j = 0; j < values.size(); ++j)
      if (!used[j] && std::abs(values[j] - nominal[i]) < distance) distance = std::abs(values[j] - nominal[i]), best = j;
    used[best] = true;
    out(2 * static_cast<Eigen::Index>(i)) = values[best].real();
    out(2 * static_cast<Eigen::Index>(i) + 1) = values[best].imag();
  }
  return out;
}

/// The ALS residuals: (M theta(L) - c) / scale, then the ridge, theta = [vech W; vech V]
/// (lower triangles, column by column), W = L_W L_W^T, V = L_V L_V^T. One parameter
/// block: the lower triangle of L_W, then that of L_V.
struct AlsResidual {
  const Matrix* M = nullptr;
  const Vector* c = nullptr;
  int n = 0, p = 0;
  double scale = 1;       ///< ||Chat_0||_F
  double ridge_w = 0;     ///< sqrt(kAlsRidge / scale) ||C||_2
  double ridge_v = 0;     ///< sqrt(kAlsRidge / scale)

  template <typename T>
  bool operator()(T const* const* parameters, T* residuals) const {
    const T* x = parameters[0];
    // Lower-triangular factors, column by column.
    std::vector<T> Lw(static_cast<std::size_t>(n * n), T(0)), Lv(static_cast<std::size_t>(p * p), T(0));
    int index = 0;
    for (int j = 0; j < n; ++j)
      for (int i = j; i < n; ++i) Lw[static_cast<std::size_t>(i * n + j)] = x[index++];
    for (int j = 0; j < p; ++j)
      for (int i = j; i < p; ++i) Lv[static_cast<std::size_t>(i * p + j)] = x[index++];
    std::vector<T> theta;
    theta.reserve(static_cast<std::size_t>(index));
    const auto append_vech = [&theta](const std::vector<T>& L, int size) {
      for (int j = 0; j < size; ++j)
        for (int i = j; i < size; ++i) {
          T sum(0);
          for (int k = 0; k <= j; ++k) sum += L[static_cast<std::size_t>(i * size + k)] * L[static_cast<std::size_t>(j * size + k)];
          theta.push_back(sum);
        }
    };
    append_vech(Lw, n);
    append_vech(Lv, p);
    const Eigen::Index rows = M->rows();
    for (Eigen::Index r = 0; r < rows; ++r) {
      T sum(-(*c)(r));
      for (std::size_t j = 0; j < theta.size(); ++j) sum += (*M)(r, static_cast<Eigen::Index>(j)) * theta[j];
      residuals[r] = sum / scale;
    }
    Eigen::Index out = rows;
    for (const T& value : Lw) residuals[out++] = ridge_w * value;
    for (const T& value : Lv) residuals[out++] = ridge_v * value;
    return true;
  }
};

/// The model autocovariances C_0..C_J of the predictor residuals for (W, V).
std::vector<Matrix> model_autocovariances(const Realization& real, const Matrix& W, const Matrix& V, int J,
                                          const lyapunov::SteinSchurSolver& stein, Matrix* P_e = nullptr) {
  const Matrix P = stein.solve(symmetrize(W + real.K * V * real.K.transpose()));
  if (P_e) *P_e = P;
  std::vector<Matrix> C;
  C.push_back(real.C * P * real.C.transpose() + V);
  Matrix power = Matrix::Identity(real.A.rows(), real.A.rows());  // Abar^{j-1}
  const Matrix PCt = P * real.C.transpose(), KV = real.K * V;
  for (int j = 1; j <= J; ++j) {
    C.push_back(real.C * power * (real.Abar * PCt - KV));
    power = real.Abar * power;
  }
  return C;
}

}  // namespace

void OutputIdentificationOptions::validate() const {
  if (order && *order < 1) throw option_error("OutputIdentificationOptions.order", "must be >= 1", *order);
  if (past && *past < 3)
    throw option_error("OutputIdentificationOptions.past",
                       "must be >= 3 (the VARX window f; the Hankel matrix needs two block rows)", *past);
  if (markov_horizon < 1 || markov_horizon > 1000)
    throw option_error("OutputIdentificationOptions.markov_horizon", "must be in [1, 1000]", markov_horizon);
  if (max_iterations < 1) throw option_error("OutputIdentificationOptions.max_iterations", "must be >= 1", max_iterations);
}

OutputIdentification identify_output(const OutputLogData& log, const OutputIdentificationOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  options.validate();
  check_output_log(log);
  const int p = log.p(), m = log.m(), q = m + p;
  const Eigen::Index N = log.y.cols();
  Matrix Z(q, N);
  Z.topRows(m) = log.u;
  Z.bottomRows(p) = log.y;

  OutputIdentification result;
  result.source = log.source;
  result.hash = log.hash;
  result.samples = N;

  // ---- the past window f ----
  const int f_min = options.order ? 2 * ceil_div(*options.order, p) + 1 : 3;
  int f = 0;
  if (options.past) {
    f = *options.past;
    result.past_given = true;
    if (options.order && f < f_min)
      throw InputError("OutputIdentificationOptions.past", "f = " + std::to_string(f) + " is too short for order n = " + std::to_string(*options.order) +
                                   ": the Hankel matrix needs f >= 2 ceil(n / p) + 1 = " + std::to_string(f_min));
    if (N - f - static_cast<Eigen::Index>(f) * q <= 0)
      throw InputError("OutputIdentificationOptions.past", "f = " + std::to_string(f) + " leaves no degrees of freedom: N - f - f (m + p) = " +
                                   std::to_string(N - f - static_cast<Eigen::Index>(f) * q) + " <= 0 for N = " +
                                   std::to_string(N) + " samples");
  } else {
    const int f_max = static_cast<int>(std::min<Eigen::Index>(kMaxPastWindow, N / (10 * q)));
    if (f_max < f_min)
      throw InputError("log", std::to_string(N) + " samples are too few: the default past window needs N >= 10 (m + p) f_min = " +
                                  std::to_string(10 * q * f_min) + " (f_min = " + std::to_string(f_min) +
                                  (options.order ? " for the order given" : "") + "); give the past window (OutputIdentificationOptions.past) to force one");
    const Matrix Phi = regressors(Z, f_max, f_max);
    const Eigen::Index rows = Phi.rows(), D = Phi.cols();
    Matrix M(rows, D + p);
    M.leftCols(D) = Phi;
    M.rightCols(p) = log.y.rightCols(rows).transpose();
    for (Eigen::Index j = 0; j < M.cols(); ++j)
      if (const double norm = M.col(j).norm(); norm > 0) M.col(j) /= norm;
    const Vector y_norms = log.y.rightCols(rows).rowwise().norm();
    const Eigen::HouseholderQR<Matrix> qr(M);
    const Matrix R = qr.matrixQR().topRows(D + p).triangularView<Eigen::Upper>();
    double best = std::numeric_limits<double>::infinity();
    for (int g = f_min; g <= f_max; ++g) {
      const Eigen::Index c = static_cast<Eigen::Index>(g) * q;
      const Matrix tail = R.block(c, D, D + p - c, p);
      const Matrix rss = y_norms.asDiagonal() * (tail.transpose() * tail) * y_norms.asDiagonal();
      const Eigen::LDLT<Matrix> ldlt(rss / static_cast<double>(rows));
      double log_det = 0;
      bool positive = ldlt.info() == Eigen::Success;
      for (Eigen::Index i = 0; positive && i < p; ++i) {
        const double pivot = ldlt.vectorD()(i);
        if (!(pivot > 0)) positive = false;
        else log_det += std::log(pivot);
      }
      if (!positive) continue;  // an exact fit: the rank check below reports it
      const double aic = static_cast<double>(rows) * log_det + 2.0 * p * static_cast<double>(c);
      result.past_scan.emplace_back(g, aic);
      if (aic < best) best = aic, f = g;
    }
    if (f == 0) f = f_min;
    if (f == f_max && f_max > f_min)
      result.warnings.push_back("AIC chose the longest window scanned (f = " + std::to_string(f) +
                                "): a longer one may fit better (give OutputIdentificationOptions.past)");
  }
  result.past_window = f;

  // ---- VARX at f ----
  const Matrix Phi = regressors(Z, f, f);
  const Matrix Y = log.y.rightCols(N - f).transpose();
  const VarxFit varx = fit_varx(Phi, Y, f);
  result.innovation_covariance = varx.Sigma;
  const Eigen::Index d = Phi.cols();

  // ---- order ----
  const auto [r, s] = hankel_shape(f);
  const int n_max = std::min((r - 1) * p, s * q);
  const Matrix H = hankel(varx.Theta, f, p, q);
  result.hankel_singular_values = Eigen::JacobiSVD<Matrix>(H).singularValues();
  result.order_threshold = kOrderNoiseFactor * hankel(varx.se, f, p, q).norm();
  int n = 0;
  if (options.order) {
    n = *options.order;
    result.order_given = true;
    if (n > n_max)
      throw InputError("OutputIdentificationOptions.order", "n = " + std::to_string(n) + " is above what the window f = " + std::to_string(f) +
                                    " can realize (" + std::to_string(n_max) + "); give a longer OutputIdentificationOptions.past");
  } else {
    for (Eigen::Index i = 0; i < result.hankel_singular_values.size(); ++i)
      if (result.hankel_singular_values(i) > result.order_threshold) ++n;
    n = std::clamp(n, 1, n_max);
    if (n == n_max)
      result.warnings.push_back("the order rule chose the largest order the window realizes (n = " + std::to_string(n) +
                                "): give OutputIdentificationOptions.order, or a longer OutputIdentificationOptions.past");
  }
  if (n < result.hankel_singular_values.size() &&
      !(result.hankel_singular_values(n - 1) > result.hankel_singular_values(n)))
    throw InputError(options.order ? "OutputIdentificationOptions.order" : "log",
                     "the Hankel singular values " + std::to_string(n) + " and " + std::to_string(n + 1) +
                         " are equal: the realization of order " + std::to_string(n) + " is not unique");
  result.order = n;

  // ---- realization ----
  const Realization real = realize(varx.Theta, f, n, p, m);
  if (!all_finite(real.A) || !all_finite(real.C))
    throw InputError("log", "the Ho-Kalman realization of order " + std::to_string(n) +
                                " is not finite (the Hankel matrix has rank below n): give a smaller OutputIdentificationOptions.order");
  const double rho_bar = spectral_radius(real.Abar);
  if (!(rho_bar < 1))
    throw InputError("log", "the realized predictor A - K C has spectral radius " + shown(rho_bar) +
                                " >= 1: the log does not fit the model at order n = " + std::to_string(n) +
                                " and window f = " + std::to_string(f) + " (try another OutputIdentificationOptions.order or OutputIdentificationOptions.past)");
  result.A = real.A;
  result.B = real.B;
  result.C = real.C;
  result.K = real.K;
  result.eigenvalues = sorted_eigenvalues(real.A);

  // ---- Markov parameters and eigenvalues with delta-method standard errors ----
  const int Hh = options.markov_horizon;
  const Vector h0 = markov_vector(real, Hh);
  const Eigen::Index P = static_cast<Eigen::Index>(p) * d;
  Matrix J_h(h0.size(), P), J_e(2 * n, P);
  for (Eigen::Index i = 0; i < p; ++i)
    for (Eigen::Index j = 0; j < d; ++j) {
      const double step = kDeltaStep * std::max(std::abs(varx.Theta(i, j)), varx.se(i, j));
      Matrix plus = varx.Theta, minus = varx.Theta;
      plus(i, j) += step;
      minus(i, j) -= step;
      const Realization rp = realize(plus, f, n, p, m), rm = realize(minus, f, n, p, m);
      const Eigen::Index column = i * d + j;  // vec(Theta^T): rows of Theta stacked
      J_h.col(column) = (markov_vector(rp, Hh) - markov_vector(rm, Hh)) / (2 * step);
      J_e.col(column) = (matched_eigenvalues(rp.A, result.eigenvalues) -
                         matched_eigenvalues(rm.A, result.eigenvalues)) / (2 * step);
    }
  // Cov(vec(Theta^T)) = Sigma (x) G: diag(J Cov J^T) block by block.
  const auto propagated_variance = [&](const Matrix& J) {
    Vector variance = Vector::Zero(J.rows());
    for (Eigen::Index a = 0; a < p; ++a)
      for (Eigen::Index b = 0; b < p; ++b) {
        const Matrix Ja = J.middleCols(a * d, d), Jb = J.middleCols(b * d, d);
        variance += varx.Sigma(a, b) * (Ja * varx.gram_inverse).cwiseProduct(Jb).rowwise().sum();
      }
    return Vector(variance.cwiseMax(0.0).cwiseSqrt());
  };
  const Vector h_se = propagated_variance(J_h), e_se = propagated_variance(J_e);
  for (int k = 0; k < Hh; ++k) {
    MarkovParameter parameter;
    parameter.k = k + 1;
    parameter.value = Eigen::Map<const Matrix>(h0.data() + k * p * m, p, m);
    parameter.standard_error = Eigen::Map<const Matrix>(h_se.data() + k * p * m, p, m);
    result.markov_parameters.push_back(std::move(parameter));
  }
  for (int i = 0; i < n; ++i) result.eigenvalue_standard_errors.emplace_back(e_se(2 * i), e_se(2 * i + 1));

  // ---- W, V by autocovariance least squares ----
  // The identified predictor's residuals, after a burn-in where Abar^k has decayed to 1e-8.
  Eigen::Index burn = f;
  if (rho_bar > 0)
    burn = std::max<Eigen::Index>(
        burn, static_cast<Eigen::Index>(std::ceil(std::log(internal::kBurnInDecay) / std::log(rho_bar))));
  burn = std::min<Eigen::Index>(burn, N / 4);
  Matrix E(p, N - burn);
  {
    Vector x = Vector::Zero(n);
    for (Eigen::Index k = 0; k < N; ++k) {
      const Vector e = log.y.col(k) - real.C * x;
      if (k >= burn) E.col(k - burn) = e;
      x = real.A * x + real.B * log.u.col(k) + real.K * e;
    }
  }
  const Eigen::Index Ne = E.cols();
  const int J = static_cast<int>(std::min<Eigen::Index>(std::max(kAlsMinLags, 2 * n), Ne / 4));
  std::vector<Matrix> Chat;
  for (int j = 0; j <= J; ++j)
    Chat.push_back(E.rightCols(Ne - j) * E.leftCols(Ne - j).transpose() / static_cast<double>(Ne));
  Chat[0] = symmetrize(Chat[0]);
  const double scale = Chat[0].norm();
  if (!(scale > 0)) throw InputError("log", "the outputs are identically explained (zero residuals): W, V cannot be estimated");

  const lyapunov::SteinSchurSolver stein(real.Abar);
  if (!stein.solvable())
    throw InputError("log", "the realized predictor A - K C has eigenvalues whose products are 1: the error "
                            "covariance equation has no unique solution (try another OutputIdentificationOptions.order or OutputIdentificationOptions.past)");
  const int nw = n * (n + 1) / 2, nv = p * (p + 1) / 2, unknowns = nw + nv;
  const Eigen::Index rows = static_cast<Eigen::Index>(p) * (p + 1) / 2 + static_cast<Eigen::Index>(J) * p * p;
  // Stack C_0's lower triangle (column by column), then C_1..C_J column-major.
  const auto stack = [&](const std::vector<Matrix>& C) {
    Vector out(rows);
    Eigen::Index at = 0;
    for (int b = 0; b < p; ++b)
      for (int a = b; a < p; ++a) out(at++) = C[0](a, b);
    for (int j = 1; j <= J; ++j)
      for (int b = 0; b < p; ++b)
        for (int a = 0; a < p; ++a) out(at++) = C[static_cast<std::size_t>(j)](a, b);
    return out;
  };
  Matrix M(rows, unknowns);
  {
    int column = 0;
    const auto basis = [](int size, int a, int b) {
      Matrix E_ab = Matrix::Zero(size, size);
      E_ab(a, b) = E_ab(b, a) = 1;
      return E_ab;
    };
    for (int b = 0; b < n; ++b)
      for (int a = b; a < n; ++a) M.col(column++) = stack(model_autocovariances(real, basis(n, a, b), Matrix::Zero(p, p), J, stein));
    for (int b = 0; b < p; ++b)
      for (int a = b; a < p; ++a) M.col(column++) = stack(model_autocovariances(real, Matrix::Zero(n, n), basis(p, a, b), J, stein));
  }
  const Vector target = stack(Chat);
  {
    const Vector sv = Eigen::JacobiSVD<Matrix>(M).singularValues();
    int rank = 0;
    for (Eigen::Index i = 0; i < sv.size(); ++i) rank += sv(i) > kAlsRankTolerance * sv(0) ? 1 : 0;
    result.als_rank = rank;
    result.als_unknowns = unknowns;
    result.als_lags = J;
    result.noise_identifiable = rank == unknowns;
  }

  // Two starts, the better one kept: the minimum-norm unconstrained least-squares
  // solution with W's negative eigenvalues clipped to ~0 and V's to 1e-3 ||Chat_0||_F; and
  // W = w0 I with C W C^T ~ Chat_0 / 2, V = Chat_0 / 2.
  const auto misfit_of = [&](const Matrix& W, const Matrix& V) {
    return (stack(model_autocovariances(real, W, V, J, stein)) - target).norm() / scale;
  };
  double unconstrained_misfit = 0;  // a lower bound on the constrained fit's
  Matrix W_start, V_start;
  {
    const Vector theta = Eigen::JacobiSVD<Matrix>(M, Eigen::ComputeThinU | Eigen::ComputeThinV)
                             .setThreshold(kAlsRankTolerance)
                             .solve(target);
    unconstrained_misfit = (M * theta - target).norm() / scale;
    const auto unpack = [&theta](int size, int offset) {
      Matrix X(size, size);
      int index = offset;
      for (int b = 0; b < size; ++b)
        for (int a = b; a < size; ++a) X(a, b) = X(b, a) = theta(index++);
      return X;
    };
    const auto clipped = [](const Matrix& X, double floor) {
      const Eigen::SelfAdjointEigenSolver<Matrix> es(X);
      return symmetrize(es.eigenvectors() * es.eigenvalues().cwiseMax(floor).asDiagonal() * es.eigenvectors().transpose());
    };
    const double c_norm2 = std::max(real.C.squaredNorm(), std::numeric_limits<double>::min());
    const Matrix W0 = unpack(n, 0), V0 = unpack(p, nw);
    const Matrix W1 = clipped(W0, internal::kAlsStartWFloor * std::max(W0.norm(), scale / c_norm2)),
                 V1 = clipped(V0, internal::kAlsStartVFloor * scale);
    const Matrix W2 = 0.5 * Chat[0].trace() / c_norm2 * Matrix::Identity(n, n),
                 V2 = clipped(0.5 * Chat[0], internal::kAlsStartVFloor * scale);
    if (misfit_of(W1, V1) <= misfit_of(W2, V2)) W_start = W1, V_start = V1;
    else W_start = W2, V_start = V2;
  }
  std::vector<double> x(static_cast<std::size_t>(unknowns), 0.0);
  {
    const Matrix Lw0 = Eigen::LLT<Matrix>(W_start).matrixL(), Lv0 = Eigen::LLT<Matrix>(V_start).matrixL();
    int index = 0;
    for (int b = 0; b < n; ++b)
      for (int a = b; a < n; ++a) x[static_cast<std::size_t>(index++)] = Lw0(a, b);
    for (int b = 0; b < p; ++b)
      for (int a = b; a < p; ++a) x[static_cast<std::size_t>(index++)] = Lv0(a, b);
  }
  auto* functor = new AlsResidual;
  functor->M = &M;
  functor->c = &target;
  functor->n = n;
  functor->p = p;
  functor->scale = scale;
  functor->ridge_v = std::sqrt(kAlsRidge / scale);
  functor->ridge_w = functor->ridge_v * Eigen::JacobiSVD<Matrix>(real.C).singularValues()(0);
  auto* cost = new ceres::DynamicAutoDiffCostFunction<AlsResidual, 8>(functor);
  cost->AddParameterBlock(unknowns);
  cost->SetNumResiduals(static_cast<int>(rows) + n * n + p * p);
  ceres::Problem problem;
  problem.AddResidualBlock(cost, nullptr, x.data());
  internal::CeresSettings solver_settings;
  solver_settings.linear_solver = ceres::DENSE_QR;
  solver_settings.max_iterations = options.max_iterations;
  solver_settings.function_tolerance = internal::kAlsFunctionTolerance;
  solver_settings.gradient_tolerance = internal::kAlsGradientTolerance;
  solver_settings.parameter_tolerance = internal::kAlsParameterTolerance;
  const ceres::Solver::Summary ceres_summary = internal::solve_least_squares(problem, solver_settings);

  Matrix Lw = Matrix::Zero(n, n), Lv = Matrix::Zero(p, p);
  {
    int index = 0;
    for (int b = 0; b < n; ++b)
      for (int a = b; a < n; ++a) Lw(a, b) = x[static_cast<std::size_t>(index++)];
    for (int b = 0; b < p; ++b)
      for (int a = b; a < p; ++a) Lv(a, b) = x[static_cast<std::size_t>(index++)];
  }
  result.W = symmetrize(Lw * Lw.transpose());
  result.V = symmetrize(Lv * Lv.transpose());
  // A spec's V must be positive definite: a fit on the boundary (V singular) is floored.
  {
    const double floor = kAlsVFloor * scale;
    const Eigen::SelfAdjointEigenSolver<Matrix> es(result.V);
    if (!(es.eigenvalues().minCoeff() > floor)) {
      result.V = symmetrize(es.eigenvectors() * es.eigenvalues().cwiseMax(floor).asDiagonal() * es.eigenvectors().transpose());
      result.warnings.push_back("the ALS fit puts V on the boundary (singular); its eigenvalues are raised to " +
                                shown(floor) + " (" + shown(kAlsVFloor) + " ||Chat_0||_F) so that the spec's V is "
                                "positive definite");
    }
  }
  if (!all_finite(result.W) || !all_finite(result.V))
    throw std::runtime_error("identify_output: the ALS fit returned non-finite W or V (" + ceres_summary.message + ")");
  Matrix P_e;
  const std::vector<Matrix> fitted = model_autocovariances(real, result.W, result.V, J, stein, &P_e);
  result.P0 = symmetrize(P_e);
  double misfit = 0;
  for (int j = 0; j <= J; ++j) misfit += (fitted[static_cast<std::size_t>(j)] - Chat[static_cast<std::size_t>(j)]).squaredNorm();
  result.als_relative_misfit = std::sqrt(misfit) / scale;
  // The fit in stacked form (C_0 by its lower triangle, as the unconstrained bound).
  const double stacked_misfit = (stack(fitted) - target).norm() / scale;

  // ---- loss ----
  if (log.received) {
    result.loss_estimated = true;
    result.loss = estimate_loss(*log.received, options.loss_model, result.warnings);
  } else {
    result.loss.model = LossModel::kBernoulli;
    result.loss.steps = N;
    result.warnings.push_back("the log has no received column: no loss is estimated, and the written spec has a "
                              "lossless sensor link (bernoulli, p = 0)");
  }

  if (!result.noise_identifiable)
    result.warnings.push_back("W and V are not identifiable from output data (the autocovariance map has rank " +
                              std::to_string(result.als_rank) + " < " + std::to_string(unknowns) +
                              " unknowns): they are one consistent choice (smallest weighted trace) with the "
                              "identified Kalman gain K and innovation covariance; only K and Sigma are determined");

  Summary& summary = result.summary;
  summary.method_requested = "subspace+als";
  summary.method_used = "subspace (VARX + Ho–Kalman) for A, B, C, K; autocovariance least squares by Ceres for W, V";
  summary.termination = internal::termination_from_ceres(ceres_summary.termination_type);
  summary.message = ceres_summary.message;
  // Levenberg-Marquardt on Cholesky factors converges only linearly towards a rank-deficient
  // W (the usual solution: the ridge favours a small trace). When the misfit has reached
  // the unconstrained least-squares bound (to kAlsBoundTolerance), the fit is optimal and
  // only the ridge's tie-break is unfinished: that counts as converged.
  if (summary.termination == Termination::kMaxIterations &&
      stacked_misfit <= unconstrained_misfit * (1 + kAlsBoundTolerance) + kAlsBoundTolerance) {
    summary.termination = Termination::kConverged;
    summary.message += " The misfit " + shown(stacked_misfit) + " is at the unconstrained least-squares bound " +
                       shown(unconstrained_misfit) + ": the fit is optimal, the ridge's tie-break unfinished.";
  } else if (!summary.converged()) {
    summary.message += " (misfit " + shown(stacked_misfit) + ", unconstrained least-squares bound " +
                       shown(unconstrained_misfit) + ")";
  }
  summary.iterations = internal::steps_taken(ceres_summary);
  summary.relative_residual = result.als_relative_misfit;
  if (!summary.converged())
    result.warnings.push_back("Ceres did not converge on W, V (" + std::string(to_string(summary.termination)) + ": " +
                              summary.message + "); they are its last iterate");
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

nlohmann::json identified_output_spec(const OutputIdentification& id, const std::string& name) {
  using nlohmann::json;
  const int n = static_cast<int>(id.A.rows()), m = static_cast<int>(id.B.cols());
  std::ostringstream description;
  description << "Identified by covop (design::identify_output) from an output log "
              << (id.source.empty() ? std::string("built in code") : "'" + id.source + "'")
              << (id.hash.empty() ? "" : " (" + id.hash + ")") << ", " << id.samples << " samples. " << id.summary.method_used
              << ": VARX window f = " << id.past_window << (id.past_given ? " (given)" : " (AIC)") << ", order n = " << id.order
              << (id.order_given ? " (given)" : " (Hankel singular values above the noise level)")
              << "; A, B, C in the balanced basis of the Hankel SVD. W, V: "
              << (id.noise_identifiable ? "identified" : "one choice consistent with the identified Kalman gain and "
                                                         "innovation covariance (not identifiable from output data)")
              << ". P0: the steady-state prediction error covariance. Loss: ";
  if (id.loss_estimated) {
    description << to_string(id.loss.model) << ", p = " << shown(id.loss.p) << " +- " << shown(id.loss.p_se);
    if (id.loss.q) description << ", q = " << shown(*id.loss.q) << " +- " << shown(*id.loss.q_se) << ", pi0 stationary";
    description << " (1 SE)";
  } else {
    description << "not logged (no received column): lossless, bernoulli p = 0";
  }
  description << ". Gain: not identifiable from an output log, LQR with Q = I, R = I. Channel capacity is not "
                 "identifiable from a log: infinite.";
  json plant = {{"A", matrix_to_json(id.A)}, {"B", matrix_to_json(id.B)}, {"C", matrix_to_json(id.C)},
                {"W", matrix_to_json(id.W)}, {"V", matrix_to_json(id.V)}, {"P0", matrix_to_json(id.P0)}};
  json loss = {{"model", std::string(to_string(id.loss.model))}, {"p", finite_number(id.loss.p, "loss.p")}};
  if (id.loss.q) loss["q"] = finite_number(*id.loss.q, "loss.q");
  json document = {{"name", name},
                   {"description", description.str()},
                   {"plant", plant},
                   {"estimator", {{"type", "kalman"}}},
                   {"gain", {{"lqr", {{"Q", matrix_to_json(Matrix::Identity(n, n))}, {"R", matrix_to_json(Matrix::Identity(m, m))}}}}},
                   {"loss", loss},
                   {"channel", {{"capacity_bits", "inf"}}}};
  try {
    parse_spec(document);
  } catch (const InputError& error) {
    throw std::logic_error(std::string("identified_output_spec: the identified spec fails validation: ") + error.what());
  }
  return document;
}

}  // namespace covop::design
