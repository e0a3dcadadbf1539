#pragma once
/** \file
 * \brief Plant identification from a logged state run: \f$A\f$, \f$B\f$, \f$W\f$, the loss model and
 * the gain estimated from a `covop simulate --log` CSV, with standard errors, a full-state
 * test and a bootstrap interval of \f$p^*\f$.
 *
 * Plant identification from a logged run: a spec file estimated from the CSV
 * that `covop simulate SPEC --log FILE` writes (or any log in that format).
 *
 * **Log format.** Header `k,x1,..,xn,u1,..,um,received`, then rows
 * \f$k = k_0, k_0 + 1, \dots, k_0 + K\f$ (consecutive). Row \f$k\f$ holds the state \f$x_k\f$, the
 * applied input \f$u_k\f$ and \f$\mathrm{received}_k = 1\f$ when the state reached the controller
 * (the switch was ON, \f$\gamma_k = 0\f$). The last row only contributes its state \f$x_K\f$: it
 * has no transition after it (simulate pads it with \f$u = 0\f$, received = 0), so its u and
 * received are read, checked and dropped.
 *
 * **Model** (the paper's loop, core/model.hpp):
 * \f$x_{k+1} = A x_k + B u_k + w_k\f$, \f$w_k\f$ i.i.d. with mean 0 and covariance \f$W\f$,
 * \f$k = 0, \dots, K-1\f$, \f$\gamma_k = 1 - \mathrm{received}_k\f$, i.i.d. Bernoulli(\f$p\f$) or a
 * two-state Markov chain with \f$p = P(\mathrm{ON} \to \mathrm{OFF})\f$,
 * \f$q = P(\mathrm{OFF} \to \mathrm{ON})\f$, and \f$u_k = -L x_k\f$ on received steps.
 *
 * **Estimators.** With \f$z_k = [x_k; u_k]\f$ (\f$p = n + m\f$ regressors), \f$Z\f$ the
 * \f$K \times p\f$ matrix of rows \f$z_k^{\mathsf T}\f$, \f$X_+\f$ the \f$K \times n\f$ matrix of rows
 * \f$x_{k+1}^{\mathsf T}\f$ and \f$\Theta = [A\ B]\f$ (\f$n \times p\f$):
 * - \f$\hat\Theta\f$ minimises \f$\frac{1}{2} \sum_k \rho(\|x_{k+1} - \Theta z_k\|_2^2)\f$,
 *   \f$\rho(s) = s\f$ for ordinary least squares; solved by Ceres (one residual block per
 *   transition, one parameter block per row of \f$\Theta\f$, analytic Jacobians,
 *   Levenberg-Marquardt from \f$\Theta = 0\f$; the problem is linear, so it converges in a few
 *   steps). Robust losses are Ceres' HuberLoss(a) (\f$\rho(s) = s\f$ for \f$s \le a^2\f$,
 *   \f$2 a \sqrt{s} - a^2\f$ beyond) and CauchyLoss(a) (\f$\rho(s) = a^2 \log(1 + s/a^2)\f$),
 *   \f$a\f$ = robust_scale in the units of \f$\|r_k\|_2\f$; they are started from the ordinary
 *   least-squares solution (a second Ceres solve). Huber bounds the influence of a large
 *   residual, not of a large regressor: a glitched logged state (the response of one
 *   transition, then the regressor of the next) still pulls it off when the glitches are
 *   large (20 of 30 sigma in 5000 rows: 17 SE); Cauchy's weights fall like
 *   \f$a^2 / \|r\|^2\f$ and recover (2 SE).
 * - \f$\hat W = \sum_k w_k r_k r_k^{\mathsf T} / (\sum_k w_k - p)\f$, \f$r_k\f$ the residuals,
 *   \f$w_k = \rho'(s_k)\f$ (\f$= 1\f$ without a robust loss: the unbiased OLS estimate
 *   \f$\sum r r^{\mathsf T} / (K - p)\f$).
 * - SE: \f$\mathrm{SE}(\Theta_{ij}) = \sqrt{\hat W_{ii}\, [(Z^{\mathsf T} D Z)^{-1}]_{jj}}\f$,
 *   \f$D = \mathrm{diag}(w_k)\f$: for OLS (\f$D = I\f$) the textbook standard error, exact under
 *   white noise independent of the regressors (\f$w_k\f$ independent of \f$z_k\f$, which the loop
 *   guarantees: \f$z_k\f$ depends on \f$w_0, \dots, w_{k-1}\f$ only) and asymptotically so for
 *   non-Gaussian noise. With a robust loss it is the weighted least-squares formula with the
 *   weights held fixed (an approximation that ignores the estimation of the weights).
 * - Bernoulli: \f$\hat p = \#\{k < K : \gamma_k = 1\} / K\f$,
 *   \f$\mathrm{SE} = \sqrt{\hat p (1 - \hat p) / K}\f$.
 * - Markov: over pairs \f$(k, k + 1)\f$ with \f$k + 1 \le K - 1\f$:
 *   \f$N_{\mathrm{on}} = \#\{\gamma_k = 0\}\f$, \f$N_{\mathrm{off}} = \#\{\gamma_k = 1\}\f$;
 *   \f$\hat p = \#\{\gamma_k = 0, \gamma_{k+1} = 1\} / N_{\mathrm{on}}\f$,
 *   \f$\hat q = \#\{\gamma_k = 1, \gamma_{k+1} = 0\} / N_{\mathrm{off}}\f$ (the chain's maximum-
 *   likelihood estimates), \f$\mathrm{SE} = \sqrt{\hat p (1 - \hat p) / N_{\mathrm{on}}}\f$ and
 *   \f$\sqrt{\hat q (1 - \hat q) / N_{\mathrm{off}}}\f$ (asymptotic, given the counts).
 *   \f$\pi_0\f$ is not estimated (one draw of \f$\gamma_0\f$ says nothing about
 *   \f$P(\gamma_0 = 1)\f$): the written spec starts the chain from its stationary law.
 * - \f$\hat L\f$: least squares of \f$u_k = -L x_k\f$ over the received steps (QR), with
 *   relative residual \f$\|U + X L^{\mathsf T}\|_F / \|U\|_F\f$ (0 when \f$U = 0\f$): near 0 for
 *   an exact state feedback, larger with a quantizer (\f$u_k = -L \hat x_k\f$). With fewer
 *   than \f$n\f$ received steps, or rank-deficient states there, no gain is estimated and the
 *   written spec asks for LQR with \f$Q = I\f$, \f$R = I\f$ instead.
 * - \f$P_0\f$: not identifiable from one trajectory (\f$x_0\f$ is a single draw,
 *   \f$x_0 x_0^{\mathsf T}\f$ has rank 1): \f$P_0 = \hat W\f$, the covariance of a state that
 *   starts one step of process noise away from rest (PSD, in the units of the data).
 * - capacity: not identifiable from a log (it holds the applied inputs, not the channel's
 *   symbols): the written spec has infinite capacity.
 *
 * **Identifiability**: \f$Z\f$ must have full column rank \f$p\f$. A loop that closes on every
 * step with an exact \f$u = -L x\f$ has \f$u\f$ linear in \f$x\f$ and cannot be identified without
 * excitation; lost observations (\f$u = 0\f$ then) or quantization provide it. Checked by a
 * column-pivoted QR of \f$Z\f$ with unit-norm columns: \f$|R_{jj}| \le \mathtt{kRankTolerance}\,
 * |R_{00}|\f$ is rank deficient.
 *
 * **Cost**: \f$O(K p^2 n)\f$ (QR and Ceres' dense QR on the \f$K n \times n p\f$ Jacobian; above
 * kDenseQrEntries Jacobian entries Ceres uses dense normal Cholesky instead).
 *
 * **Errors**: bad input throws covop::InputError naming the field (the log's
 * path for file/CSV problems, "log.x" etc. for a LogData built in code, the option's name);
 * Ceres' non-convergence is a status in Identification::summary.
 */
#include <cstdint>
#include <initializer_list>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "covop/core/model.hpp"
#include "covop/core/summary.hpp"
#include "covop/core/types.hpp"
#include "covop/design/tolerances.hpp"

namespace covop::design {

/// Ceres' dense QR stores the \f$K n \times n (n + m)\f$ Jacobian; above this many entries
/// (32 MiB) the solve switches to dense normal Cholesky (\f$p \times p\f$ normal equations).
inline constexpr std::int64_t kDenseQrEntries = std::int64_t{1} << 22;

/// The loss models a log identifies (covop::LossModel): bernoulli and markov.
inline constexpr std::initializer_list<LossModel> kIdentifiableLossModels = {LossModel::kBernoulli, LossModel::kMarkov};

enum class RobustLoss { kNone, kHuber, kCauchy };
std::string_view to_string(RobustLoss loss);     ///< "none" | "huber" | "cauchy"
/// Throws InputError(field, ...) for an unknown name, listing the allowed ones.
RobustLoss robust_loss_from_string(std::string_view name, const std::string& field);

struct IdentificationOptions {
  LossModel loss_model = LossModel::kBernoulli;
  RobustLoss robust_loss = RobustLoss::kNone;
  /// \f$a\f$ of HuberLoss(a) / CauchyLoss(a), in the units of \f$\|r_k\|_2\f$; finite and > 0.
  double robust_scale = 1;
  int max_iterations = 100;  ///< Levenberg-Marquardt iterations per Ceres solve, >= 1
  /// A log that fails the full-state test (below) is refused (InputError on "log") unless
  /// this is set; then the result carries a loud warning instead.
  bool allow_partial_state = false;
  /// Parametric bootstrap draws for the interval of \f$p^*\f$; 0 skips it.
  int bootstrap_draws = 400;
  std::uint64_t bootstrap_seed = 1;  ///< fixed: the interval is repeatable
  /// Throws InputError naming the field ("robust_scale", "max_iterations", "bootstrap_draws").
  void validate() const;
};

/// Does the log hold the full state? Two tests, either of which refuses it:
/// - whiteness of the state-equation residuals \f$r_k\f$ (each component winsorized at 3
///   robust standard deviations, 1.4826 x its median absolute value, so that a few glitched
///   logged states, which leave two large residuals side by side, do not count as
///   autocorrelation): with the full state, \f$r_k = w_k + (\Theta - \hat\Theta)\, z_k\f$ is
///   white; with states missing, the unlogged ones (velocities, say) enter \f$r_k\f$ and are
///   strongly autocorrelated. Portmanteau statistic (Hosking, JASA 75, 1980)
///   \f[ Q = K \sum_{h=1}^{H} \mathrm{tr}(C_h^{\mathsf T} C_0^{-1} C_h C_0^{-1}), \qquad
///       C_h = \frac{1}{K} \sum_k r_{k+h} r_k^{\mathsf T}, \f]
///   \f$\sim \chi^2(n^2 H)\f$ for white residuals, \f$H\f$ = kWhitenessLags; converted to a
///   z-score by the Wilson-Hilferty transform; refused above kFullStateZ.
/// - the gain: a controller \f$u = -L x\f$ of the full state is not explained by
///   \f$-L x_k\f$ of the logged columns, and the lagged logged state \f$x_{k-1}\f$ (a proxy for
///   the missing derivatives) explains much of the rest. On the received steps with
///   \f$k \ge 1\f$, the extra-sum-of-squares F statistic of adding \f$x_{k-1}\f$ to the regression
///   of \f$u_k\f$ on \f$x_k\f$, as a z-score (Wilson-Hilferty on F dof1); refused when it is above
///   kFullStateZ and \f$x_{k-1}\f$ explains more than half of the residual sum of squares.
///
/// A quantized controller (\f$u = -L \hat x\f$) leaves a residual but no lag structure;
/// coloured process noise also fails the whiteness test (the model
/// \f$x^+ = Ax + Bu + w\f$ with white \f$w\f$ does not hold then either).
inline constexpr int kWhitenessLags = 10;
/// \f$p \approx 10^{-9}\f$ for one test: a full-state log is refused about once in \f$10^9\f$.
inline constexpr double kFullStateZ = 6;

struct FullStateTest {
  double whiteness_statistic = 0;  ///< Q
  int whiteness_dof = 0;           ///< \f$n^2 H\f$
  double whiteness_z = 0;          ///< Wilson-Hilferty z of Q
  std::optional<double> gain_lag_z;          ///< z of the F statistic (none: too few rows, exact fit)
  std::optional<double> gain_lag_explained;  ///< (RSS_1 - RSS_2) / RSS_1
  bool passed = true;
  std::string reason;              ///< why it failed ("" when passed)
};

/// \f$p^*(\hat A, \hat A - \hat B \hat L)\f$ with a parametric bootstrap interval: draws of
/// \f$\Theta\f$ from \f$\mathcal{N}(\hat\Theta, \hat W \otimes (Z^{\mathsf T} D Z)^{-1})\f$ and of
/// \f$L\f$ from its least-squares sampling law
/// (\f$\mathcal{N}(\hat L, \Sigma_e \otimes (X^{\mathsf T} X)^{-1})\f$, \f$\Sigma_e\f$ the gain
/// residual covariance), \f$p^*\f$ of each draw (0 when \f$A - BL\f$ is not Schur); the interval
/// is the 2.5 and 97.5 percentiles. \f$p\f$ does not enter \f$p^*\f$ (it is the tolerance of the
/// loop, not the loss rate), so its SE does not either. Without an identified gain, each draw
/// uses LQR with \f$Q = I\f$, \f$R = I\f$ on its \f$(A, B)\f$.
struct CriticalPEstimate {
  double estimate = 0;   ///< \f$p^*\f$ of the point estimates
  double lower = 0;      ///< 2.5 % percentile of the draws
  double upper = 0;      ///< 97.5 % percentile
  double standard_error = 0;  ///< standard deviation of the draws
  int draws = 0;
  std::string method;    ///< "parametric bootstrap, N draws, seed S"
};

/// A logged run, as read by read_log_csv or built in code.
struct LogData {
  std::string source;         ///< where it was read from ("" when built in code)
  std::string hash;           ///< content_hash of the file's bytes ("" when built in code)
  std::int64_t first_step = 0;  ///< k of the first row
  Matrix x;                   ///< n x (K + 1): \f$x_0, \dots, x_K\f$
  Matrix u;                   ///< m x K: \f$u_0, \dots, u_{K-1}\f$ (the last row's u is dropped)
  std::vector<int> received;  ///< K entries, 1: the state arrived (ON, \f$\gamma_k = 0\f$)

  int n() const { return static_cast<int>(x.rows()); }
  int m() const { return static_cast<int>(u.rows()); }
  std::int64_t transitions() const { return static_cast<std::int64_t>(u.cols()); }
};

/// Reads a log. Throws InputError with the path as the field: unreadable file ("cannot
/// read ..."), empty file, a header other than k,x1..xn,u1..um,received (n, m >= 1),
/// "line L: expected C columns (header), got D", a non-numeric or non-finite number
/// ("line L: x2: expected a finite number, got 'nan'"), a k that is not an integer one
/// above the previous row's, a received other than 0 or 1, fewer than two rows.
///
/// `columns` maps covop's column names onto a log with its own header, as a comma list of
/// covop=log pairs: "k=t,x1=pos,x2=vel,x3=ang,x4=rate,u1=force,received=ok". x1..xn and
/// u1..um must be consecutive from 1, received is required, k optional (without it the
/// rows are consecutive steps from 0; with it, the column holds consecutive integers, or
/// equally spaced times, e.g. seconds, to 1e-6 of their spacing). Columns not named are
/// ignored. Errors name "read_log_csv.columns" (a bad mapping) or the path (a name not in the header).
LogData read_log_csv(const std::string& path, const std::optional<std::string>& columns = std::nullopt);

/// The loss model's estimates. For Bernoulli q, q_se are empty.
struct LossEstimate {
  LossModel model = LossModel::kBernoulli;
  double p = 0;
  double p_se = 0;
  std::optional<double> q;
  std::optional<double> q_se;
  std::int64_t steps = 0;      ///< K (Bernoulli's denominator)
  std::int64_t off_steps = 0;  ///< \f$\#\{k < K : \gamma_k = 1\}\f$
  std::int64_t on_pairs = 0;   ///< Markov: \f$N_{\mathrm{on}}\f$
  std::int64_t off_pairs = 0;  ///< Markov: \f$N_{\mathrm{off}}\f$
  std::int64_t on_to_off = 0;  ///< Markov: #(ON at k, OFF at k + 1)
  std::int64_t off_to_on = 0;  ///< Markov: #(OFF at k, ON at k + 1)
  bool initial_off = false;    ///< \f$\gamma_0\f$ (reported, not used as \f$\pi_0\f$)
};

/// The loss model's estimates (the Bernoulli and Markov estimators above) from
/// \f$\mathrm{received}_k\f$, \f$k = 0, \dots, K-1\f$ (1: ON, \f$\gamma_k = 0\f$). Boundary
/// estimates (0 or 1) add a warning. Throws
/// InputError: "loss_model" for a model other than bernoulli or markov, "log.received"
/// when empty, "loss" for a Markov chain with no ON or no OFF step among \f$k \le K - 2\f$.
LossEstimate estimate_loss(const std::vector<int>& received, LossModel model, std::vector<std::string>& warnings);

/// The fitted state feedback u = -L x over the received steps.
struct GainEstimate {
  Matrix L;                      ///< m x n
  double relative_residual = 0;  ///< \f$\|U + X L^{\mathsf T}\|_F / \|U\|_F\f$ (0 when \f$U = 0\f$)
  std::int64_t rows = 0;         ///< received steps used
  Matrix residual_covariance;    ///< \f$\Sigma_e = E^{\mathsf T} E / (\mathrm{rows} - n)\f$, m x m
  Matrix inverse_gram;           ///< \f$(X^{\mathsf T} X)^{-1}\f$, n x n
};

struct Identification {
  std::string source;  ///< LogData::source
  std::string hash;    ///< LogData::hash
  std::int64_t transitions = 0;
  Matrix A, B;         ///< estimates
  Matrix A_se, B_se;   ///< standard errors, entrywise
  Matrix W;            ///< residual covariance \f$\hat W\f$ (symmetric PSD)
  Matrix P0;           ///< = W (see the header comment)
  LossEstimate loss;
  std::optional<GainEstimate> gain;  ///< empty: too few received steps (LQR fallback)
  RobustLoss robust_loss = RobustLoss::kNone;
  double robust_scale = 1;
  FullStateTest full_state;
  std::optional<CriticalPEstimate> critical_p;  ///< empty when bootstrap_draws = 0
  /// Things a reader must know: a fallback gain, a probability estimated at 0 or 1 (its
  /// binomial SE is then 0 and says nothing), Ceres not converging.
  std::vector<std::string> warnings;
  /// Ceres: method_requested "least_squares" | "huber(a)" | "cauchy(a)", method_used
  /// "ceres dense_qr" | "ceres dense_normal_cholesky"; termination from Ceres'
  /// (CONVERGENCE -> converged, NO_CONVERGENCE -> max_iterations, FAILURE and
  /// USER_FAILURE -> numerical_failure); iterations = Ceres' steps, summed over its
  /// solves; relative_residual \f$= \|\nabla \mathrm{cost}\|_2 / (\|X_+\|_F\, \|Z\|_F)\f$ at the
  /// solution (0 at an exact optimum); seconds = Ceres' total time; message = Ceres'.
  Summary summary;
};

/// Fits the model above. Throws InputError: inconsistent LogData shapes ("log.u",
/// "log.received"), non-finite entries ("log.x", "log.u"), received other than 0/1,
/// too few transitions for the \f$n + m\f$ parameters per equation ("log": \f$K \le n + m\f$),
/// rank-deficient regressors ("log": not identifiable), robust weights summing to at
/// most \f$n + m\f$ ("robust_scale": too small), and for Markov a chain with no ON or no OFF
/// step among \f$k \le K - 2\f$ ("loss": \f$p\f$ or \f$q\f$ cannot be estimated). Options are
/// validated.
Identification identify(const LogData& log, const IdentificationOptions& options = {});

/// The spec document `covop analyze` reads: name, description (how each part was
/// estimated, \f$P_0 = \hat W\f$, capacity not identifiable), plant {A, B, W, P0}, gain {L} or
/// {lqr: {Q: I, R: I}}, loss {model, p[, q]}, channel {capacity_bits: "inf"}.
/// The document is checked with covop::parse_spec; a failure is a bug here and throws
/// std::logic_error.
nlohmann::json identified_spec(const Identification& identification, const std::string& name);

}  // namespace covop::design
