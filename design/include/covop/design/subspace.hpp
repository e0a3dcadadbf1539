#pragma once
/** \file
 * \brief Plant identification from a log of outputs and inputs (the state not logged):
 * subspace identification (VARX + Ho-Kalman) of \f$A, B, C, K\f$ and autocovariance least
 * squares for \f$W, V\f$.
 *
 * Plant identification from a log of outputs and inputs (the state is not logged): a
 * spec with plant {A, B, C, W, V} and a Kalman estimator, estimated from the CSV
 * `k,y1..yp,u1..um[,received]`.
 *
 * **Log format.** Header `k,y1,..,yp,u1,..,um[,received]`, then rows
 * \f$k = k_0, k_0 + 1, \dots, k_0 + N - 1\f$ (consecutive). Row \f$k\f$ holds the measured output
 * \f$y_k\f$, the input \f$u_k\f$ applied at step \f$k\f$ and, optionally, \f$\mathrm{received}_k = 1\f$
 * when \f$y_k\f$ reached the controller (the sensor link delivered it, \f$\gamma_k = 0\f$). Every
 * row is one sample (no padding row is dropped). Without a received column no loss is
 * estimated and the written spec has a lossless link (bernoulli, \f$p = 0\f$).
 *
 * **Model** (\f$D = 0\f$):
 * \f[ x_{k+1} = A x_k + B u_k + w_k, \qquad y_k = C x_k + v_k, \f]
 * \f$w_k \sim (0, W)\f$, \f$v_k \sim (0, V)\f$ white and uncorrelated with each other, \f$(A, C)\f$
 * observable on the part the data sees. Its innovation (steady-state Kalman predictor) form is
 * \f[ \hat x_{k+1} = A \hat x_k + B u_k + K e_k, \qquad y_k = C \hat x_k + e_k, \qquad
 *     e_k \sim (0, \Sigma) \mbox{ white}, \f]
 * \f$K = A P C^{\mathsf T} \Sigma^{-1}\f$, \f$\Sigma = C P C^{\mathsf T} + V\f$, \f$P\f$ the predictor
 * Riccati solution; and its predictor form, with \f$\bar A = A - K C\f$ (Schur),
 * \f[ \hat x_{k+1} = \bar A \hat x_k + B u_k + K y_k, \qquad y_k = C \hat x_k + e_k. \f]
 * \f$u\f$ may be a feedback of past \f$y\f$ (closed loop): the predictor form's regression below
 * stays consistent as long as \f$u\f$ is persistently exciting (a dither, or losses).
 *
 * **Method**: subspace (VARX + Ho-Kalman) for \f$A, B, C, K\f$; autocovariance least squares by
 * Ceres for \f$W, V\f$.
 * 1. VARX. Unrolling the predictor form \f$f\f$ steps,
 *    \f[ y_k = \sum_{i=1}^{f} \Psi_i z_{k-i} + e_k + C \bar A^f \hat x_{k-f}, \qquad
 *        z_k = [u_k; y_k], \f]
 *    with the predictor Markov parameters
 *    \f$\Psi_i = [\Phi^u_i, \Phi^y_i] = C \bar A^{i-1} [B, K]\f$ (\f$p \times (m + p)\f$). The last
 *    term decays like \f$\rho(\bar A)^f\f$ and is dropped. With the \f$N - f\f$ rows
 *    \f$k = f, \dots, N-1\f$, regressors \f$\phi_k = [z_{k-1}; \dots; z_{k-f}]\f$
 *    (\f$d = f (m + p)\f$), \f$\Theta = [\Psi_1 \dots \Psi_f]\f$ (\f$p \times d\f$) solves
 *    \f$\min \|Y - \Phi \Theta^{\mathsf T}\|_F\f$ by a Householder QR of \f$\Phi\f$ (columns scaled
 *    to unit norm; the scaling is undone). No intercept: the data are taken as deviations
 *    from the operating point. The residuals \f$e_k\f$ estimate the innovations:
 *    \f$\hat\Sigma = E^{\mathsf T} E / (N - f - d)\f$, and the coefficients' covariance is
 *    \f$\mathrm{Cov}(\mathrm{vec}(\Theta^{\mathsf T})) = \hat\Sigma \otimes (\Phi^{\mathsf T}
 *    \Phi)^{-1}\f$ (rows of \f$\Theta\f$ stacked; the textbook least-squares law, exact for white
 *    \f$e\f$ independent of the past regressors, which the predictor form guarantees).
 *    The past window \f$f\f$ (option `past`) defaults to the minimiser of Akaike's criterion
 *    \f[ \mathrm{AIC}(f) = N' \log \det \Sigma_f + 2\, p\, d(f), \qquad
 *        f = f_{\min}, \dots, f_{\max}, \f]
 *    on the common rows \f$k \ge f_{\max}\f$ (\f$N' = N - f_{\max}\f$),
 *    \f$\Sigma_f = \mathrm{RSS}_f / N'\f$ (one QR of \f$[\Phi_{f_{\max}}, Y]\f$ gives every nested
 *    \f$\mathrm{RSS}_f\f$), with \f$f_{\min}\f$ the smallest window whose Hankel matrix (below)
 *    can hold the order (order given: \f$2 \lceil n / p \rceil + 1\f$, else 3) and
 *    \f$f_{\max} = \min(\mathtt{kMaxPastWindow}, \lfloor N / (10 (m + p)) \rfloor)\f$. AIC
 *    rather than BIC: a window too short biases the Markov parameters by \f$\bar A^f\f$ terms,
 *    one too long only widens their standard errors, and BIC under-fits more often.
 * 2. Ho-Kalman. The block Hankel matrix \f$H\f$ (\f$r p \times s (m + p)\f$,
 *    \f$r = \lfloor (f + 1) / 2 \rfloor\f$, \f$s = f + 1 - r\f$) with block
 *    \f$(i, j) = \Psi_{i+j-1}\f$, \f$H = U S V^{\mathsf T}\f$ (SVD), has rank \f$n\f$ for the true
 *    \f$\Psi\f$. With \f$O = U_n S_n^{1/2}\f$ (the extended observability matrix) and
 *    \f$\mathrm{Ctl} = S_n^{1/2} V_n^{\mathsf T}\f$: \f$C\f$ = the first \f$p\f$ rows of \f$O\f$,
 *    \f$[B, K]\f$ = the first \f$m + p\f$ columns of Ctl,
 *    \f$\bar A = \mathrm{pinv}(O \mbox{ without its last block row})\,
 *    (O \mbox{ without its first block row})\f$, then \f$A = \bar A + K C\f$. The realization's
 *    basis is the balanced one of the SVD; only basis-free quantities (Markov parameters,
 *    eigenvalues, \f$K \Sigma K^{\mathsf T}\f$-type products after a change of basis) are
 *    comparable with another realization.
 *    Order \f$n\f$ (option `order`) defaults to the number of Hankel singular values above the
 *    noise level \f$\tau = \mathtt{kOrderNoiseFactor}\, \|S_H\|_F\f$, \f$S_H\f$ the Hankel matrix of
 *    the coefficients' standard errors: by Weyl's inequality the estimation error moves each
 *    singular value by at most \f$\|\hat H - H\|_2 \le \|\hat H - H\|_F\f$, whose RMS is
 *    \f$\|S_H\|_F\f$; at least 1 and at most \f$\min((r - 1)\, p, s (m + p))\f$. A given order
 *    must be at most that too, and the \f$n\f$-th singular value must exceed the
 *    \f$(n+1)\f$-th.
 * 3. Markov parameters \f$h_k = C A^{k-1} B\f$ (\f$p \times m\f$), \f$k = 1, \dots, H\f$ (option
 *    `markov_horizon`), of the realized plant, with standard errors by the delta method:
 *    \f$\mathrm{SE}(h) = \sqrt{\mathrm{diag}(J\, \mathrm{Cov}(\mathrm{vec}(\Theta^{\mathsf T}))\,
 *    J^{\mathsf T})}\f$, \f$J\f$ the Jacobian of \f$\Theta \mapsto h_1, \dots, h_H\f$ through the
 *    whole realization (Ho-Kalman at the same order \f$n\f$), by central differences with
 *    step \f$\mathtt{kDeltaStep}\, \max(|\theta_j|, \mathrm{SE}_j)\f$ per coefficient. \f$h_k\f$
 *    does not depend on the basis (the SVD's sign convention cancels), so the map is smooth
 *    where the \f$n\f$-th and \f$(n+1)\f$-th singular values are apart. The eigenvalues of \f$A\f$
 *    get standard errors the same way (real and imaginary parts, each perturbed eigenvalue
 *    matched to the nearest unperturbed one; meaningless for repeated eigenvalues).
 * 4. \f$W, V\f$ by autocovariance least squares (Odelson, Rajamani & Rawlings, Automatica
 *    2006). Only \f$(K, \Sigma)\f$ is identifiable from output data; every \f$(W, V)\f$ with the
 *    same Kalman gain and innovation covariance gives the same output statistics. Run the
 *    identified predictor, \f$e_k = y_k - C \hat x_k\f$ (\f$\hat x_0 = 0\f$, rows \f$k < f\f$
 *    dropped). For any \f$(W, V)\f$ its error \f$\varepsilon_k = x_k - \hat x_k\f$ obeys
 *    \f$\varepsilon_{k+1} = \bar A \varepsilon_k + w_k - K v_k\f$, so the autocovariances of
 *    \f$e\f$ are linear in \f$(W, V)\f$:
 *    \f[ P_e = \bar A P_e \bar A^{\mathsf T} + W + K V K^{\mathsf T}, \qquad
 *        C_0 = C P_e C^{\mathsf T} + V, \qquad
 *        C_j = C \bar A^j P_e C^{\mathsf T} - C \bar A^{j-1} K V \quad (j \ge 1). \f]
 *    They are fitted to the sample autocovariances
 *    \f$\hat C_j = \frac{1}{N''} \sum_k e_{k+j} e_k^{\mathsf T}\f$, \f$j = 0, \dots, J\f$,
 *    \f$J = \max(\mathtt{kAlsMinLags}, 2 n)\f$ (capped by the data), in Frobenius norm relative
 *    to \f$\|\hat C_0\|_F\f$ (\f$C_0\f$ by its lower triangle), with \f$W = L_W L_W^{\mathsf T}\f$ and
 *    \f$V = L_V L_V^{\mathsf T}\f$ (\f$L_W, L_V\f$ lower triangular: both PSD) by Ceres
 *    (Levenberg-Marquardt, dense QR, automatic derivatives), from the better (smaller misfit)
 *    of two starts: the minimum-norm unconstrained least-squares solution with \f$W\f$'s
 *    negative eigenvalues clipped to \f$\approx 0\f$ and \f$V\f$'s to
 *    \f$10^{-3} \|\hat C_0\|_F\f$, and \f$W = w_0 I\f$ (\f$C W C^{\mathsf T} \approx \hat C_0 / 2\f$),
 *    \f$V = \hat C_0 / 2\f$. A ridge
 *    \f$\mathtt{kAlsRidge}\, (\|C\|_2^2\, \mathrm{tr}\, W + \mathrm{tr}\, V) / \|\hat C_0\|_F\f$
 *    (= the squared norms of the factors) picks one member of the family (small weighted
 *    trace). A \f$V\f$ that ends singular (the fit on the boundary) has its eigenvalues raised
 *    to \f$\mathtt{kAlsVFloor}\, \|\hat C_0\|_F\f$, with a warning, so that the spec's \f$V\f$ is
 *    positive definite. The linear map
 *    \f$\mathrm{vech}(W, V) \mapsto (C_0, \dots, C_J)\f$ is checked by an SVD: rank below its
 *    \f$n(n+1)/2 + p(p+1)/2\f$ columns (the usual case: the data fix about
 *    \f$n p + p(p+1)/2\f$ numbers) sets noise_identifiable = false, and a warning says that
 *    \f$W, V\f$ are one consistent choice.
 *
 * Further:
 * - \f$P_0\f$: not identifiable: \f$P_0 = P_e\f$ of the fitted \f$(W, V)\f$ (the steady-state
 *   one-step prediction error covariance of the identified predictor, PSD).
 * - loss: from the received column as design::identify does (identify.hpp: Bernoulli or
 *   Markov, with binomial standard errors).
 * - gain: not identified (the controller's state is not in the log): the spec asks for LQR
 *   with \f$Q = I\f$, \f$R = I\f$; capacity is not identifiable: infinite.
 *
 * **Cost**: \f$O(N d^2)\f$ for the QR (\f$d = f_{\max} (m + p)\f$ for the AIC scan), \f$O(p d)\f$
 * realizations of a \f$(r p) \times (s (m + p))\f$ SVD for the delta method, \f$O(N n^2)\f$ for
 * the predictor run.
 *
 * **Errors**: bad input throws covop::InputError naming the field ("log" for too few rows,
 * rank-deficient regressors (not identifiable: no excitation), an unstable realized
 * predictor; "log.y", "log.u", "log.received" for a malformed OutputLogData;
 * "OutputIdentificationOptions.order" (.past, .markov_horizon, .max_iterations) for bad options; the path for CSV problems).
 * Ceres' non-convergence is a status in OutputIdentification::summary plus a warning.
 */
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
#include "covop/design/tolerances.hpp"

namespace covop::design {

/// Largest default past window \f$f\f$ of the VARX (AIC scan).
inline constexpr int kMaxPastWindow = 30;
/// Hankel singular values above \f$\mathtt{kOrderNoiseFactor}\, \|S_H\|_F\f$ count towards the
/// default order.
inline constexpr double kOrderNoiseFactor = 1;
/// Fewest autocovariance lags the ALS fit uses (\f$J = \max(\mathtt{kAlsMinLags}, 2 n)\f$).
inline constexpr int kAlsMinLags = 10;

/// An output log, as read by read_output_log_csv or built in code.
struct OutputLogData {
  std::string source;           ///< where it was read from ("" when built in code)
  std::string hash;             ///< content_hash of the file's bytes ("" when built in code)
  std::int64_t first_step = 0;  ///< k of the first row
  Matrix y;                     ///< p x N: \f$y_0, \dots, y_{N-1}\f$
  Matrix u;                     ///< m x N: \f$u_0, \dots, u_{N-1}\f$
  /// N entries, 1: \f$y_k\f$ reached the controller (ON, \f$\gamma_k = 0\f$); absent: not logged.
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
  std::optional<int> past;       ///< \f$f \ge 3\f$; default: AIC over \f$[f_{\min}, f_{\max}]\f$
  int markov_horizon = 10;       ///< H >= 1 Markov parameters reported
  LossModel loss_model = LossModel::kBernoulli;
  int max_iterations = 1000;     ///< Ceres iterations of the ALS fit, >= 1
  /// Throws InputError naming the field ("OutputIdentificationOptions.order", .past, .markov_horizon, .max_iterations).
  void validate() const;
};

/// One Markov parameter \f$h_k = C A^{k-1} B\f$ with its entrywise standard error.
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
  Matrix innovation_covariance;  ///< \f$\hat\Sigma\f$ (p x p)
  Matrix W, V, P0;           ///< the ALS choice (\f$W\f$ PSD, \f$V\f$ PD), \f$P_0 = P_e\f$
  Vector hankel_singular_values;  ///< all of them, descending
  double order_threshold = 0;     ///< \f$\tau\f$ of the order rule
  std::vector<MarkovParameter> markov_parameters;  ///< \f$k = 1, \dots, H\f$
  std::vector<std::complex<double>> eigenvalues;   ///< of A, sorted by decreasing modulus
  std::vector<std::complex<double>> eigenvalue_standard_errors;  ///< SE(Re) + i SE(Im)
  /// The AIC scan (empty when `past` was given): \f$(f, \mathrm{AIC}(f))\f$.
  std::vector<std::pair<int, double>> past_scan;
  bool noise_identifiable = false;  ///< the ALS map has full column rank
  int als_rank = 0, als_unknowns = 0, als_lags = 0;
  /// \f$\|C_{\mathrm{model}} - \hat C\|_F / \|\hat C_0\|_F\f$ over lags \f$0, \dots, J\f$ at the ALS
  /// solution.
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
/// \f$p = 0\f$ without a received column), channel {capacity_bits: "inf"}. Checked with
/// covop::parse_spec; a failure is a bug here and throws std::logic_error.
nlohmann::json identified_output_spec(const OutputIdentification& identification, const std::string& name);

}  // namespace covop::design
