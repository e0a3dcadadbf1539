#pragma once
// Plant identification from a log of outputs and inputs (the state is not logged): a
// spec with plant {A, B, C, W, V} and a Kalman estimator, estimated from the CSV
// `k,y1..yp,u1..um[,received]`.
//
// Log format. Header `k,y1,..,yp,u1,..,um[,received]`, then rows k = k0, k0 + 1, ...,
// k0 + N - 1 (consecutive). Row k holds the measured output y_k, the input u_k applied at
// step k and, optionally, received_k = 1 when y_k reached the controller (the sensor link
// delivered it, gamma_k = 0). Every row is one sample (no padding row is dropped). Without
// a received column no loss is estimated and the written spec has a lossless link
// (bernoulli, p = 0).
//
// Model (D = 0):
//   x_{k+1} = A x_k + B u_k + w_k,   y_k = C x_k + v_k,
//   w_k ~ (0, W), v_k ~ (0, V) white and uncorrelated with each other, (A, C) observable
//   on the part the data sees. Its innovation (steady-state Kalman predictor) form is
//   xhat_{k+1} = A xhat_k + B u_k + K e_k,  y_k = C xhat_k + e_k,  e_k ~ (0, Sigma) white,
//   K = A P C^T Sigma^{-1}, Sigma = C P C^T + V, P the predictor Riccati solution; and its
//   predictor form, with Abar = A - K C (Schur),
//   xhat_{k+1} = Abar xhat_k + B u_k + K y_k,  y_k = C xhat_k + e_k.
// u may be a feedback of past y (closed loop): the predictor form's regression below
// stays consistent as long as u is persistently exciting (a dither, or losses).
//
// Method: subspace (VARX + Ho-Kalman) for A, B, C, K; autocovariance least squares by
// Ceres for W, V.
//  1. VARX. Unrolling the predictor form f steps,
//        y_k = sum_{i=1..f} Psi_i z_{k-i} + e_k + C Abar^f xhat_{k-f},  z_k = [u_k; y_k],
//     with the predictor Markov parameters Psi_i = [Phi^u_i, Phi^y_i] = C Abar^{i-1} [B, K]
//     (p x (m + p)). The last term decays like rho(Abar)^f and is dropped. With the
//     N - f rows k = f..N-1, regressors phi_k = [z_{k-1}; ..; z_{k-f}] (d = f (m + p)),
//     Theta = [Psi_1 .. Psi_f] (p x d) solves min ||Y - Phi Theta^T||_F by a Householder
//     QR of Phi (columns scaled to unit norm; the scaling is undone). No intercept: the
//     data are taken as deviations from the operating point. The residuals e_k estimate
//     the innovations: Sigma_hat = E^T E / (N - f - d), and the coefficients'
//     covariance is Cov(vec(Theta^T)) = Sigma_hat (x) (Phi^T Phi)^{-1} (rows of Theta
//     stacked; the textbook least-squares law, exact for white e independent of the past
//     regressors, which the predictor form guarantees).
//     The past window f (option `past`) defaults to the minimiser of Akaike's criterion
//        AIC(f) = N' log det Sigma_f + 2 p d(f),  f = f_min .. f_max,
//     on the common rows k >= f_max (N' = N - f_max), Sigma_f = RSS_f / N' (one QR of
//     [Phi_{f_max}, Y] gives every nested RSS_f), with f_min the smallest window whose
//     Hankel matrix (below) can hold the order (order given: 2 ceil(n / p) + 1, else 3)
//     and f_max = min(kMaxPastWindow, floor(N / (10 (m + p)))). AIC rather than BIC: a
//     window too short biases the Markov parameters by Abar^f terms, one too long only
//     widens their standard errors, and BIC under-fits more often.
//  2. Ho-Kalman. The block Hankel matrix H (r p x s (m + p), r = floor((f + 1) / 2),
//     s = f + 1 - r) with block (i, j) = Psi_{i+j-1}, H = U S V^T (SVD), has rank n for
//     the true Psi. With O = U_n S_n^{1/2} (the extended observability matrix) and
//     Ctl = S_n^{1/2} V_n^T: C = the first p rows of O, [B, K] = the first m + p columns
//     of Ctl, Abar = pinv(O without its last block row) (O without its first block row),
//     then A = Abar + K C. The realization's basis is the balanced one of the SVD; only
//     basis-free quantities (Markov parameters, eigenvalues, K Sigma K^T-type products
//     after a change of basis) are comparable with another realization.
//     Order n (option `order`) defaults to the number of Hankel singular values above the
//     noise level tau = kOrderNoiseFactor ||S_H||_F, S_H the Hankel matrix of the
//     coefficients' standard errors: by Weyl's inequality the estimation error moves each
//     singular value by at most ||H_hat - H||_2 <= ||H_hat - H||_F, whose RMS is
//     ||S_H||_F; at least 1 and at most min((r - 1) p, s (m + p)). A given order must
//     be at most that too, and the n-th singular value must exceed the (n+1)-th.
//  3. Markov parameters h_k = C A^{k-1} B (p x m), k = 1..H (option `markov_horizon`),
//     of the realized plant, with standard errors by the delta method: SE(h) =
//     sqrt(diag(J Cov(vec(Theta^T)) J^T)), J the Jacobian of Theta -> h_1..h_H through
//     the whole realization (Ho-Kalman at the same order n), by central differences with
//     step kDeltaStep max(|theta_j|, SE_j) per coefficient. h_k does not depend on the
//     basis (the SVD's sign convention cancels), so the map is smooth where the n-th and
//     (n+1)-th singular values are apart. The eigenvalues of A get standard errors the
//     same way (real and imaginary parts, each perturbed eigenvalue matched to the
//     nearest unperturbed one; meaningless for repeated eigenvalues).
//  4. W, V by autocovariance least squares (Odelson, Rajamani & Rawlings, Automatica
//     2006). Only (K, Sigma) is identifiable from output data; every (W, V) with the same
//     Kalman gain and innovation covariance gives the same output statistics. Run the
//     identified predictor, e_k = y_k - C xhat_k (xhat_0 = 0, rows k < f dropped). For
//     any (W, V) its error eps_k = x_k - xhat_k obeys eps_{k+1} = Abar eps_k + w_k - K v_k,
//     so the autocovariances of e are linear in (W, V):
//        P_e = Abar P_e Abar^T + W + K V K^T,
//        C_0 = C P_e C^T + V,   C_j = C Abar^j P_e C^T - C Abar^{j-1} K V  (j >= 1).
//     They are fitted to the sample autocovariances Chat_j = (1/N'') sum_k e_{k+j} e_k^T,
//     j = 0..J, J = max(kAlsMinLags, 2 n) (capped by the data), in Frobenius norm relative
//     to ||Chat_0||_F (C_0 by its lower triangle), with W = L_W L_W^T and V = L_V L_V^T
//     (L_W, L_V lower triangular: both PSD) by Ceres (Levenberg-Marquardt, dense QR,
//     automatic derivatives), from the better (smaller misfit) of two starts: the
//     minimum-norm unconstrained least-squares solution with W's negative eigenvalues
//     clipped to ~0 and V's to 1e-3 ||Chat_0||_F, and W = w0 I (C W C^T ~ Chat_0 / 2),
//     V = Chat_0 / 2. A ridge kAlsRidge (||C||_2^2 tr W + tr V) / ||Chat_0||_F (= the
//     squared norms of the factors) picks one member of the family (small weighted
//     trace). A V that ends singular (the fit on the boundary) has its eigenvalues raised
//     to kAlsVFloor ||Chat_0||_F, with a warning, so that the spec's V is positive
//     definite. The
//     linear map vech(W, V) -> (C_0..C_J) is checked by an SVD: rank below its n(n+1)/2 +
//     p(p+1)/2 columns (the usual case: the data fix about n p + p(p+1)/2 numbers) sets
//     noise_identifiable = false, and a warning says that W, V are one consistent choice.
//  P0   not identifiable: P0 = P_e of the fitted (W, V) (the steady-state one-step
//       prediction error covariance of the identified predictor, PSD).
//  loss from the received column as design::identify does (identify.hpp: Bernoulli or
//       Markov, with binomial standard errors).
//  gain not identified (the controller's state is not in the log): the spec asks for LQR
//       with Q = I, R = I; capacity is not identifiable: infinite.
//
// Cost: O(N d^2) for the QR (d = f_max (m + p) for the AIC scan), O(p d) realizations of
// a (r p) x (s (m + p)) SVD for the delta method, O(N n^2) for the predictor run.
//
// Errors: bad input throws covop::InputError naming the field ("log" for too few rows,
// rank-deficient regressors (not identifiable: no excitation), an unstable realized
// predictor; "log.y", "log.u", "log.received" for a malformed OutputLogData; "order",
// "past", "markov_horizon", "max_iterations" for bad options; the path for CSV problems).
// Ceres' non-convergence is a status in OutputIdentification::summary plus a warning.
#include <complex>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "covop/core/model.hpp"
#include "covop/core/summary.hpp"
#include "covop/core/types.hpp"
#include "covop/design/identify.hpp"

namespace covop::design {

/// Largest default past window f of the VARX (AIC scan).
inline constexpr int kMaxPastWindow = 30;
/// Hankel singular values above kOrderNoiseFactor ||S_H||_F count towards the default order.
inline constexpr double kOrderNoiseFactor = 1;
/// Central-difference step of the delta method, relative to max(|theta_j|, SE_j):
/// ~ eps^{1/3}, balancing the O(step^2) truncation and O(eps / step) rounding.
inline constexpr double kDeltaStep = 1e-5;
/// Fewest autocovariance lags the ALS fit uses (J = max(kAlsMinLags, 2 n)).
inline constexpr int kAlsMinLags = 10;
/// Weight of the ALS ridge (see the header comment), small enough to move the fit of the
/// autocovariances by ~1e-6 of their size.
inline constexpr double kAlsRidge = 1e-6;
/// Ceres' ALS solve that stops at max_iterations counts as converged when its relative
/// misfit is within this (relative and absolute) of the unconstrained least-squares
/// misfit, a lower bound: Levenberg-Marquardt on Cholesky factors approaches a
/// rank-deficient W only linearly, while the fit itself is then already optimal.
inline constexpr double kAlsBoundTolerance = 1e-6;
/// Smallest eigenvalue of the identified V, relative to ||Chat_0||_F (see the header).
inline constexpr double kAlsVFloor = 1e-9;
/// A singular value of the ALS map at or below this fraction of the largest is zero.
inline constexpr double kAlsRankTolerance = 1e-8;

/// An output log, as read by read_output_log_csv or built in code.
struct OutputLogData {
  std::string source;           ///< where it was read from ("" when built in code)
  std::string hash;             ///< content_hash of the file's bytes ("" when built in code)
  std::int64_t first_step = 0;  ///< k of the first row
  Matrix y;                     ///< p x N: y_0 .. y_{N-1}
  Matrix u;                     ///< m x N: u_0 .. u_{N-1}
  /// N entries, 1: y_k reached the controller (ON, gamma_k = 0); absent: not logged.
  std::optional<std::vector<int>> received;

  int p() const { return static_cast<int>(y.rows()); }
  int m() const { return static_cast<int>(u.rows()); }
  std::int64_t samples() const { return static_cast<std::int64_t>(y.cols()); }
};

/// Whether the CSV at `path` is an output log: its header's second column is y1 (or, with
/// `columns`, the mapping names a y1 role). False when the file cannot be read (then
/// read_log_csv reports why).
bool is_output_log_csv(const std::string& path, const std::optional<std::string>& columns = std::nullopt);

/// Reads an output log. Throws InputError with the path as the field, as read_log_csv
/// does (unreadable or empty file, a header other than k,y1..yp,u1..um[,received] with
/// p, m >= 1, wrong column counts, non-finite numbers, non-consecutive k, a received
/// other than 0 or 1, fewer than two rows). `columns` maps names as in read_log_csv, with
/// y1..yp in place of x1..xn and received optional.
OutputLogData read_output_log_csv(const std::string& path, const std::optional<std::string>& columns = std::nullopt);

struct OutputIdentificationOptions {
  std::optional<int> order;      ///< n >= 1; default: the singular-value rule above
  std::optional<int> past;       ///< f >= 3; default: AIC over [f_min, f_max]
  int markov_horizon = 10;       ///< H >= 1 Markov parameters reported
  LossModel loss_model = LossModel::kBernoulli;
  int max_iterations = 1000;     ///< Ceres iterations of the ALS fit, >= 1
  /// Throws InputError naming the field ("order", "past", "markov_horizon", "max_iterations").
  void validate() const;
};

/// One Markov parameter h_k = C A^{k-1} B with its entrywise standard error.
struct MarkovParameter {
  int k = 0;
  Matrix value;           ///< p x m
  Matrix standard_error;  ///< p x m
};

struct OutputIdentification {
  std::string source;  ///< OutputLogData::source
  std::string hash;    ///< OutputLogData::hash
  std::int64_t samples = 0;  ///< N
  int order = 0;             ///< n
  int past_window = 0;       ///< f
  bool order_given = false, past_given = false;
  Matrix A, B, C, K;         ///< the realization (balanced basis of the Hankel SVD)
  Matrix innovation_covariance;  ///< Sigma_hat (p x p)
  Matrix W, V, P0;           ///< the ALS choice (W PSD, V PD), P0 = P_e
  Vector hankel_singular_values;  ///< all of them, descending
  double order_threshold = 0;     ///< tau of the order rule
  std::vector<MarkovParameter> markov_parameters;  ///< k = 1..H
  std::vector<std::complex<double>> eigenvalues;   ///< of A, sorted by decreasing modulus
  std::vector<std::complex<double>> eigenvalue_standard_errors;  ///< SE(Re) + i SE(Im)
  /// The AIC scan (empty when `past` was given): (f, AIC(f)).
  std::vector<std::pair<int, double>> past_scan;
  bool noise_identifiable = false;  ///< the ALS map has full column rank
  int als_rank = 0, als_unknowns = 0, als_lags = 0;
  /// ||C_model - Chat||_F / ||Chat_0||_F over lags 0..J at the ALS solution.
  double als_relative_misfit = 0;
  bool loss_estimated = false;  ///< false: no received column (lossless spec)
  LossEstimate loss;
  std::vector<std::string> warnings;
  /// method_requested "subspace+als", method_used "subspace (VARX + Ho–Kalman) for A, B,
  /// C, K; autocovariance least squares by Ceres for W, V"; termination and message from
  /// the ALS Ceres solve; iterations = its steps; relative_residual = als_relative_misfit;
  /// seconds = the whole identification.
  Summary summary;
};

/// Identifies the model above. Throws InputError (see the header comment).
OutputIdentification identify_output(const OutputLogData& log, const OutputIdentificationOptions& options = {});

/// The spec document `covop analyze` reads: name, description, plant {A, B, C, W, V, P0},
/// estimator {type: kalman}, gain {lqr: {Q: I, R: I}}, loss {model, p[, q]} (bernoulli
/// p = 0 without a received column), channel {capacity_bits: "inf"}. Checked with
/// covop::parse_spec; a failure is a bug here and throws std::logic_error.
nlohmann::json identified_output_spec(const OutputIdentification& identification, const std::string& name);

}  // namespace covop::design
