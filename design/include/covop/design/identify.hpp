#pragma once
// Plant identification from a logged run: a spec file estimated from the CSV
// that `covop simulate SPEC --log FILE` writes (or any log in that format).
//
// Log format. Header `k,x1,..,xn,u1,..,um,received`, then rows k = k0, k0 + 1, ..., k0 + K
// (consecutive). Row k holds the state x_k, the applied input u_k and received_k = 1 when
// the state reached the controller (the switch was ON, gamma_k = 0). The last row only
// contributes its state x_K: it has no transition after it (simulate pads it with u = 0,
// received = 0), so its u and received are read, checked and dropped.
//
// Model (the paper's loop, core/model.hpp):
//   x_{k+1} = A x_k + B u_k + w_k,  w_k i.i.d. with mean 0 and covariance W, k = 0..K-1,
//   gamma_k = 1 - received_k, i.i.d. Bernoulli(p) or a two-state Markov chain with
//   p = P(ON -> OFF), q = P(OFF -> ON), and u_k = -L x_k on received steps.
//
// Estimators. With z_k = [x_k; u_k] (p = n + m regressors), Z the K x p matrix of rows
// z_k^T, X+ the K x n matrix of rows x_{k+1}^T and Theta = [A B] (n x p):
//   Theta_hat  minimises (1/2) sum_k rho(||x_{k+1} - Theta z_k||_2^2), rho(s) = s for
//              ordinary least squares; solved by Ceres (one residual block per transition,
//              one parameter block per row of Theta, analytic Jacobians, Levenberg-
//              Marquardt from Theta = 0; the problem is linear, so it converges in a few
//              steps). Robust losses are Ceres' HuberLoss(a) (rho(s) = s for s <= a^2,
//              2 a sqrt(s) - a^2 beyond) and CauchyLoss(a) (rho(s) = a^2 log(1 + s/a^2)),
//              a = robust_scale in the units of ||r_k||_2; they are started from the
//              ordinary least-squares solution (a second Ceres solve). Huber bounds the
//              influence of a large residual, not of a large regressor: a glitched logged
//              state (the response of one transition, then the regressor of the next)
//              still pulls it off when the glitches are large (20 of 30 sigma in 5000
//              rows: 17 SE); Cauchy's weights fall like a^2 / ||r||^2 and recover (2 SE).
//   W_hat      = sum_k w_k r_k r_k^T / (sum_k w_k - p), r_k the residuals, w_k = rho'(s_k)
//              (= 1 without a robust loss: the unbiased OLS estimate sum r r^T / (K - p)).
//   SE         SE(Theta_ij) = sqrt(W_hat_ii [(Z^T D Z)^{-1}]_jj), D = diag(w_k): for OLS
//              (D = I) the textbook standard error, exact under white noise independent of
//              the regressors (w_k independent of z_k, which the loop guarantees: z_k depends
//              on w_0..w_{k-1} only) and asymptotically so for non-Gaussian noise. With a
//              robust loss it is the weighted least-squares formula with the weights held
//              fixed (an approximation that ignores the estimation of the weights).
//   Bernoulli  p_hat = #{k < K : gamma_k = 1} / K, SE = sqrt(p_hat (1 - p_hat) / K).
//   Markov     over pairs (k, k + 1) with k + 1 <= K - 1: N_on = #{gamma_k = 0},
//              N_off = #{gamma_k = 1}; p_hat = #{gamma_k = 0, gamma_{k+1} = 1} / N_on,
//              q_hat = #{gamma_k = 1, gamma_{k+1} = 0} / N_off (the chain's maximum-
//              likelihood estimates), SE = sqrt(p_hat (1 - p_hat) / N_on) and
//              sqrt(q_hat (1 - q_hat) / N_off) (asymptotic, given the counts).
//              pi0 is not estimated (one draw of gamma_0 says nothing about P(gamma_0 = 1)):
//              the written spec starts the chain from its stationary law.
//   L_hat      least squares of u_k = -L x_k over the received steps (QR), with
//              relative residual ||U + X L^T||_F / ||U||_F (0 when U = 0): near 0 for an
//              exact state feedback, larger with a quantizer (u_k = -L x_hat_k). With fewer
//              than n received steps, or rank-deficient states there, no gain is estimated
//              and the written spec asks for LQR with Q = I, R = I instead.
//   P0         not identifiable from one trajectory (x_0 is a single draw, x_0 x_0^T has
//              rank 1): P0 = W_hat, the covariance of a state that starts one step of
//              process noise away from rest (PSD, in the units of the data).
//   capacity   not identifiable from a log (it holds the applied inputs, not the channel's
//              symbols): the written spec has infinite capacity.
//
// Identifiability: Z must have full column rank p. A loop that closes on every step with
// an exact u = -L x has u linear in x and cannot be identified without excitation; lost
// observations (u = 0 then) or quantization provide it. Checked by a column-pivoted QR
// of Z with unit-norm columns: |R_jj| <= kRankTolerance |R_00| is rank deficient.
//
// Cost: O(K p^2 n) (QR and Ceres' dense QR on the K n x n p Jacobian; above
// kDenseQrEntries Jacobian entries Ceres uses dense normal Cholesky instead).
//
// Errors: bad input throws covop::InputError naming the field (the log's
// path for file/CSV problems, "log.x" etc. for a LogData built in code, the option's name);
// Ceres' non-convergence is a status in Identification::summary.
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

namespace covop::design {

/// A column-pivoted R_jj at or below this fraction of R_00 (unit-norm columns) means Z is
/// rank deficient: 1e6 eps leaves room for the rounding of a 17-digit log and of K-fold
/// sums while still catching an exact u = -L x on every row (which lands near 1e-16).
inline constexpr double kRankTolerance = 1e6 * 2.220446049250313e-16;
/// Ceres' dense QR stores the K n x n (n + m) Jacobian; above this many entries (32 MiB)
/// the solve switches to dense normal Cholesky (p x p normal equations).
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
  /// a of HuberLoss(a) / CauchyLoss(a), in the units of ||r_k||_2; finite and > 0.
  double robust_scale = 1;
  int max_iterations = 100;  ///< Levenberg-Marquardt iterations per Ceres solve, >= 1
  /// A log that fails the full-state test (below) is refused (InputError on "log") unless
  /// this is set; then the result carries a loud warning instead.
  bool allow_partial_state = false;
  /// Parametric bootstrap draws for the interval of p*; 0 skips it.
  int bootstrap_draws = 400;
  std::uint64_t bootstrap_seed = 1;  ///< fixed: the interval is repeatable
  /// Throws InputError naming the field ("robust_scale", "max_iterations", "bootstrap_draws").
  void validate() const;
};

/// Does the log hold the full state? Two tests, either of which refuses it:
///  * whiteness of the state-equation residuals r_k (each component winsorized at 3 robust
///    standard deviations, 1.4826 x its median absolute value, so that a few glitched
///    logged states, which leave two large residuals side by side, do not count as
///    autocorrelation): with the full state, r_k = w_k + (Theta - Theta_hat) z_k is white; with states
///    missing, the unlogged ones (velocities, say) enter r_k and are strongly
///    autocorrelated. Portmanteau statistic (Hosking, JASA 75, 1980)
///        Q = K sum_{h=1..H} tr(C_h^T C_0^{-1} C_h C_0^{-1}),  C_h = (1/K) sum_k r_{k+h} r_k^T,
///    ~ chi^2(n^2 H) for white residuals, H = kWhitenessLags; converted to a z-score by
///    the Wilson-Hilferty transform; refused above kFullStateZ.
///  * the gain: a controller u = -L x of the full state is not explained by -L x_k of the
///    logged columns, and the lagged logged state x_{k-1} (a proxy for the missing
///    derivatives) explains much of the rest. On the received steps with k >= 1, the
///    extra-sum-of-squares F statistic of adding x_{k-1} to the regression of u_k on x_k,
///    as a z-score (Wilson-Hilferty on F dof1); refused when it is above kFullStateZ and
///    x_{k-1} explains more than half of the residual sum of squares.
/// A quantized controller (u = -L x_hat) leaves a residual but no lag structure; coloured
/// process noise also fails the whiteness test (the model x+ = Ax + Bu + w with white w
/// does not hold then either).
inline constexpr int kWhitenessLags = 10;
/// p ~ 1e-9 for one test: a full-state log is refused about once in 10^9.
inline constexpr double kFullStateZ = 6;

struct FullStateTest {
  double whiteness_statistic = 0;  ///< Q
  int whiteness_dof = 0;           ///< n^2 H
  double whiteness_z = 0;          ///< Wilson-Hilferty z of Q
  std::optional<double> gain_lag_z;          ///< z of the F statistic (none: too few rows, exact fit)
  std::optional<double> gain_lag_explained;  ///< (RSS_1 - RSS_2) / RSS_1
  bool passed = true;
  std::string reason;              ///< why it failed ("" when passed)
};

/// p*(A_hat, A_hat - B_hat L_hat) with a parametric bootstrap interval: draws of Theta from
/// N(Theta_hat, W_hat (x) (Z^T D Z)^{-1}) and of L from its least-squares sampling law
/// (N(L_hat, Sigma_e (x) (X^T X)^{-1}), Sigma_e the gain residual covariance), p* of each
/// draw (0 when A - BL is not Schur); the interval is the 2.5 and 97.5 percentiles. p does
/// not enter p* (it is the tolerance of the loop, not the loss rate), so its SE does not
/// either. Without an identified gain, each draw uses LQR with Q = I, R = I on its (A, B).
struct CriticalPEstimate {
  double estimate = 0;   ///< p* of the point estimates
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
  Matrix x;                   ///< n x (K + 1): x_0 .. x_K
  Matrix u;                   ///< m x K: u_0 .. u_{K-1} (the last row's u is dropped)
  std::vector<int> received;  ///< K entries, 1: the state arrived (ON, gamma_k = 0)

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
/// ignored. Errors name "--columns" (a bad mapping) or the path (a name not in the header).
LogData read_log_csv(const std::string& path, const std::optional<std::string>& columns = std::nullopt);

/// The loss model's estimates. For Bernoulli q, q_se are empty.
struct LossEstimate {
  LossModel model = LossModel::kBernoulli;
  double p = 0;
  double p_se = 0;
  std::optional<double> q;
  std::optional<double> q_se;
  std::int64_t steps = 0;      ///< K (Bernoulli's denominator)
  std::int64_t off_steps = 0;  ///< #{k < K : gamma_k = 1}
  std::int64_t on_pairs = 0;   ///< Markov: N_on
  std::int64_t off_pairs = 0;  ///< Markov: N_off
  std::int64_t on_to_off = 0;  ///< Markov: #(ON at k, OFF at k + 1)
  std::int64_t off_to_on = 0;  ///< Markov: #(OFF at k, ON at k + 1)
  bool initial_off = false;    ///< gamma_0 (reported, not used as pi0)
};

/// The loss model's estimates (the Bernoulli and Markov estimators above) from received_k,
/// k = 0..K-1 (1: ON, gamma_k = 0). Boundary estimates (0 or 1) add a warning. Throws
/// InputError: "loss_model" for a model other than bernoulli or markov, "log.received"
/// when empty, "loss" for a Markov chain with no ON or no OFF step among k <= K - 2.
LossEstimate estimate_loss(const std::vector<int>& received, LossModel model, std::vector<std::string>& warnings);

/// The fitted state feedback u = -L x over the received steps.
struct GainEstimate {
  Matrix L;                      ///< m x n
  double relative_residual = 0;  ///< ||U + X L^T||_F / ||U||_F (0 when U = 0)
  std::int64_t rows = 0;         ///< received steps used
  Matrix residual_covariance;    ///< Sigma_e = E^T E / (rows - n), m x m
  Matrix inverse_gram;           ///< (X^T X)^{-1}, n x n
};

struct Identification {
  std::string source;  ///< LogData::source
  std::string hash;    ///< LogData::hash
  std::int64_t transitions = 0;
  Matrix A, B;         ///< estimates
  Matrix A_se, B_se;   ///< standard errors, entrywise
  Matrix W;            ///< residual covariance W_hat (symmetric PSD)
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
  /// solves; relative_residual = ||gradient of the cost||_2 / (||X+||_F ||Z||_F) at the
  /// solution (0 at an exact optimum); seconds = Ceres' total time; message = Ceres'.
  Summary summary;
};

/// Fits the model above. Throws InputError: inconsistent LogData shapes ("log.u",
/// "log.received"), non-finite entries ("log.x", "log.u"), received other than 0/1,
/// too few transitions for the n + m parameters per equation ("log": K <= n + m),
/// rank-deficient regressors ("log": not identifiable), robust weights summing to at
/// most n + m ("robust_scale": too small), and for Markov a chain with no ON or no OFF
/// step among k <= K - 2 ("loss": p or q cannot be estimated). Options are validated.
Identification identify(const LogData& log, const IdentificationOptions& options = {});

/// The spec document `covop analyze` reads: name, description (how each part was
/// estimated, P0 = W_hat, capacity not identifiable), plant {A, B, W, P0}, gain {L} or
/// {lqr: {Q: I, R: I}}, loss {model, p[, q]}, channel {capacity_bits: "inf"}.
/// The document is checked with covop::parse_spec; a failure is a bug here and throws
/// std::logic_error.
nlohmann::json identified_spec(const Identification& identification, const std::string& name);

}  // namespace covop::design
