#pragma once
// The networked loop as one Markov jump linear system (MJLS).
//
// At step k: plant state x_k; the sensor link delivers x_k (gamma^s_k = 1) or not; the
// controller forms a command c_k; the actuator link delivers c_k (gamma^a_k = 1) or not;
// the applied input is u_k; x_{k+1} = A x_k + B u_k + w_k, w_k ~ (0, W).
//   sensor policy when x_k is lost:   zero: c_k = 0 (the paper);  hold: c_k = c_{k-1};
//                                     predict: xh_k = A xh_{k-1} + B v_{k-1}, c_k = -L xh_k,
//                                     with v the applied input u when the network is
//                                     acknowledged (TCP-like), the command c otherwise
//                                     (UDP-like);
//   when x_k arrives:                 c_k = -L x_k (and xh_k = x_k);
//   actuator policy when c_k is lost: zero: u_k = 0;  hold: u_k = u_{k-1};  else u_k = c_k.
// Each link's losses come from a SwitchProcess: a finite Markov chain s_k with transition
// matrix P and a loss probability per state; given s_k the packet is lost with probability
// loss(s_k), independently of everything else. The two links are independent.
//
// The jump system. The augmented state is z_k = [x_k; xb_k (sensor predict); c_{k-1}
// (sensor hold); u_{k-1} (actuator hold)], where xb_k = A xh_{k-1} + B v_{k-1} is the
// controller's prediction of x_k (so xh_k = x_k when delivered, xb_k when lost; xb_0 = 0),
// N = n, n + m, n + 2m, 2n or 2n + m, and the mode theta_k = (sensor chain state,
// sensor delivery, actuator chain state, actuator delivery) — only the combinations of
// positive probability given the chain states. Then z_{k+1} = F_theta z_k + E w_k,
// u_k = K_theta z_k, with E = [I; 0], and the modes form a Markov chain with
//     P(theta -> theta') = P_s(s, s') P(delivery' | s') P_a(a, a') P(delivery' | a').
// Its exact second moments Q_j(k) = E[z_k z_k^T 1{theta_k = j}] obey (Costa, Fragoso &
// Marques, Discrete-Time Markov Jump Linear Systems, 2005, Ch. 3)
//     Q_j(k+1) = sum_i P_ij (F_i Q_i(k) F_i^T + pi_i(k) E W E^T),
// and the loop is mean-square stable iff the spectral radius of Q -> (sum_i P_ij F_i Q_i
// F_i^T)_j is below 1 (lyapunov/jump.hpp).
#include <optional>
#include <string>
#include <vector>

#include "covop/core/model.hpp"
#include "covop/core/types.hpp"

namespace covop {

/// A finite-state loss process (see the header comment).
struct SwitchProcess {
  Matrix transition;  ///< k x k, row-stochastic: transition(i, j) = P(s_{k+1} = j | s_k = i)
  Vector loss;        ///< k: P(packet lost | state)
  Vector initial;     ///< k: distribution of s_0

  /// i.i.d. losses with probability p (one state).
  static SwitchProcess bernoulli(double p);
  /// The paper's two-state chain over (ON, OFF), lost iff OFF: p = P(ON -> OFF),
  /// q = P(OFF -> ON); pi0 = P(s_0 = OFF), default the stationary p / (p + q).
  static SwitchProcess markov(double p, double q, std::optional<double> pi0 = std::nullopt);
  /// Gilbert-Elliott: two states (good, bad), p = P(good -> bad), q = P(bad -> good),
  /// lost with probability loss_good / loss_bad in the current state; pi0 = P(s_0 = bad),
  /// default the stationary p / (p + q).
  static SwitchProcess gilbert_elliott(double p, double q, double loss_good, double loss_bad,
                                       std::optional<double> pi0 = std::nullopt);

  int states() const { return static_cast<int>(loss.size()); }
  /// A stationary distribution (the left Perron vector of the transition matrix, summing to 1).
  Vector stationary() const;
  /// Throws InputError naming `field` (e.g. "network.sensor.loss") when the shapes
  /// disagree, a row is not a probability distribution (to 1e-12), or a probability is
  /// outside [0, 1].
  void validate(const std::string& field) const;
};

/// What a link's receiver does with a lost packet; kPredict is for the sensor link only.
enum class OnLoss { kZero, kHold, kPredict };

struct Link {
  SwitchProcess loss = SwitchProcess::bernoulli(0);
  OnLoss on_loss = OnLoss::kZero;
};

struct Network {
  Link sensor, actuator;
  /// TCP-like: the controller learns whether its command arrived, so the predict policy
  /// propagates the applied input; UDP-like (false): the commanded one.
  bool acknowledged = true;
};

/// A loss model as a spec gives it (the top-level `loss`, network.<link>.loss), keeping
/// its named scalar parameters so that any one can be swept:
///   bernoulli {p}; markov {p, q, pi0}; gilbert-elliott {p, q, loss_good, loss_bad, pi0};
///   chain {transition (k x k row-stochastic), loss (k probabilities), initial (k)}.
/// process() is the chain it stands for; every analysis works on that.
struct LossSpec {
  LossModel model = LossModel::kBernoulli;
  double p = 0, q = 0, loss_good = 0, loss_bad = 1;
  std::optional<double> pi0;
  Matrix transition;  ///< chain only
  Vector loss;        ///< chain only
  Vector initial;     ///< chain only

  static LossSpec bernoulli(double p);
  static LossSpec markov(double p, double q, std::optional<double> pi0 = std::nullopt);

  SwitchProcess process() const;
  /// Bernoulli or the two-state Markov chain: the models the paper's theorems cover.
  bool paper_model() const { return model == LossModel::kBernoulli || model == LossModel::kMarkov; }
  /// P(the first packet is lost) = initial . loss (Markov: pi0, default stationary).
  double initial_loss_probability() const;
  /// The long-run fraction of lost packets, stationary . loss (Markov: p / (p + q)).
  double stationary_loss_probability() const;
  /// The scalar parameters a sweep may vary, in spec order: bernoulli {p}; markov {p, q};
  /// gilbert-elliott {p, q, loss_good, loss_bad}; chain: none.
  std::vector<std::string> parameters() const;
  /// A copy with one scalar parameter set (std::invalid_argument for an unknown name).
  LossSpec with(const std::string& parameter, double value) const;
  /// The value of one scalar parameter (std::invalid_argument for an unknown name).
  double value(const std::string& parameter) const;
};

struct LinkSpec {
  LossSpec loss;
  OnLoss on_loss = OnLoss::kZero;
};

/// The spec's `network` section.
struct NetworkSpec {
  LinkSpec sensor, actuator;
  bool acknowledged = true;  ///< TCP-like (see Network::acknowledged)
  Network network() const;
  /// A copy with `path` ("network.actuator.loss.p", ...) set to value.
  NetworkSpec with(const std::string& path, double value) const;
  /// The value at `path` (std::invalid_argument for an unknown path).
  double value(const std::string& path) const;
  /// Every sweepable path, "network.sensor.loss.p", ... (sensor first).
  std::vector<std::string> parameter_paths() const;
  /// Whether this is the paper's loop, where its theorems speak: losses on the sensor link
  /// only (the actuator's loss probabilities are all 0), zero input, Bernoulli or two-state
  /// Markov losses (`sensor.loss.model`).
  bool is_paper_loop() const;
};

/// The loop as a jump system (see the header comment).
struct JumpSystem {
  int n = 0;                    ///< plant states
  int m = 0;                    ///< inputs
  std::vector<Matrix> F;        ///< per mode, N x N
  std::vector<Matrix> K;        ///< per mode, m x N: the applied input u_k = K_theta z_k
  Matrix transition;            ///< modes x modes, row-stochastic
  Vector initial;               ///< distribution of theta_0
  Matrix noise;                 ///< N x N: E W E^T (the same in every mode)
  /// Per mode, N x N, when the noise a step injects depends on its mode (output feedback:
  /// the measurement noise enters through the filter's correction only when y arrives);
  /// empty: `noise` in every mode. z_{k+1} = F_i z_k + (noise of covariance W_i).
  std::vector<Matrix> mode_noise;
  /// Per mode, m x m: the covariance of the noise part of the applied input (output
  /// feedback: u_k = K_i z_k + (terms in v_k)); empty when u_k = K_i z_k exactly.
  std::vector<Matrix> input_noise;
  std::vector<std::string> labels;  ///< what each mode means, e.g. "sensor s0 delivered, actuator lost"
  int N() const { return F.empty() ? 0 : static_cast<int>(F.front().rows()); }
  int modes() const { return static_cast<int>(F.size()); }
  /// The noise covariance a step in mode i injects (W_i).
  const Matrix& noise_in(int i) const { return mode_noise.empty() ? noise : mode_noise[static_cast<std::size_t>(i)]; }
  /// The forcing of block j when the modes are distributed as pi: sum_i pi_i P_ij W_i.
  Matrix forcing(int j, const Vector& pi) const;
  /// The stationary distribution of the mode chain.
  Vector stationary() const;
};

/// Draws a jump system's modes by inverting cumulative rows, for a uniform u in (0, 1):
/// first(u) ~ initial, next(i, u) ~ transition(i, .) (the smallest j whose cumulative
/// probability reaches u). The same draw for every sampler of the jump system.
struct ModeSampler {
  explicit ModeSampler(const JumpSystem& system);
  /// The same draw for any finite chain (a link's SwitchProcess, say).
  ModeSampler(const Matrix& transition, const Vector& initial);
  int first(double u) const { return draw(initial_cumulative, u); }
  int next(int mode, double u) const { return draw(cumulative.row(mode), u); }
  Matrix cumulative;         ///< row i: partial sums of transition(i, .)
  Vector initial_cumulative; ///< partial sums of initial
  /// The inversion itself, for any row of partial sums.
  template <class Row>
  static int draw(const Row& row, double u) {
    int j = 0;
    while (j + 1 < row.size() && u > row(j)) ++j;
    return j;
  }
};

/// Builds the jump system of the loop (A, B, L, W) over `network`. A n x n, B n x m,
/// L m x n, W n x n; std::invalid_argument on mismatched shapes; the processes are
/// validated (InputError naming network.sensor.loss / network.actuator.loss);
/// kPredict on the actuator link is an InputError naming network.actuator.on_loss.
/// `keep_all_deliveries`: keep both delivery outcomes of every chain state even where
/// one has probability 0 (then the mode set does not depend on the loss probabilities,
/// as the affine families along a parameter need).
JumpSystem build_jump_system(const Matrix& A, const Matrix& B, const Matrix& L, const Matrix& W,
                             const Network& network, bool keep_all_deliveries = false);

/// Output feedback with a fixed-gain estimator: y_k = C x_k + v_k, v ~ (0, V), travels the
/// sensor link; the controller keeps the prediction xb_k = x^_{k|k-1} and forms
///     x^_{k|k} = xb_k + gamma^s_k K (y_k - C xb_k),   c_k = -L x^_{k|k},
///     xb_{k+1} = A x^_{k|k} + B v_k   (v the applied input when acknowledged, else c_k).
/// The sensor link's policy is the filter's (on a loss x^_{k|k} = xb_k: on_loss zero or
/// predict, both meaning this; hold is refused), the actuator's as above. The jump system
/// then has z = [x; xb (; u_{k-1})], mode-dependent noise W_i = G_i diag(W, V) G_i^T and
/// input noise (the v-part of u_k), and everything exact about it holds unchanged.
struct OutputFeedback {
  Matrix C;  ///< p x n
  Matrix K;  ///< n x p, the corrector gain
  Matrix V;  ///< p x p, symmetric positive definite
};
JumpSystem build_jump_system(const Matrix& A, const Matrix& B, const Matrix& L, const Matrix& W,
                             const Network& network, const OutputFeedback& feedback, bool keep_all_deliveries = false);

}  // namespace covop
