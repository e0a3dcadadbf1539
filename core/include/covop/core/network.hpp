#pragma once
/** \file
 * \brief The networked loop (sensor and actuator links with their loss processes and
 * policies) as one Markov jump linear system (MJLS).
 *
 * At step \f$k\f$: plant state \f$x_k\f$; the sensor link delivers \f$x_k\f$ (\f$\gamma^s_k = 1\f$)
 * or not; the controller forms a command \f$c_k\f$; the actuator link delivers \f$c_k\f$
 * (\f$\gamma^a_k = 1\f$) or not; the applied input is \f$u_k\f$;
 * \f$x_{k+1} = A x_k + B u_k + w_k\f$, \f$w_k \sim (0, W)\f$.
 * - Sensor policy when \f$x_k\f$ is lost: `zero`: \f$c_k = 0\f$ (the paper); `hold`:
 *   \f$c_k = c_{k-1}\f$; `predict`: \f$\hat x_k = A \hat x_{k-1} + B v_{k-1}\f$,
 *   \f$c_k = -L \hat x_k\f$, with \f$v\f$ the applied input \f$u\f$ when the network is
 *   acknowledged (TCP-like), the command \f$c\f$ otherwise (UDP-like).
 * - When \f$x_k\f$ arrives: \f$c_k = -L x_k\f$ (and \f$\hat x_k = x_k\f$).
 * - Actuator policy when \f$c_k\f$ is lost: `zero`: \f$u_k = 0\f$; `hold`: \f$u_k = u_{k-1}\f$;
 *   else \f$u_k = c_k\f$.
 *
 * Each link's losses come from a SwitchProcess: a finite Markov chain \f$s_k\f$ with transition
 * matrix \f$P\f$ and a loss probability per state; given \f$s_k\f$ the packet is lost with
 * probability \f$\mathrm{loss}(s_k)\f$, independently of everything else. The two links are
 * independent.
 *
 * **The jump system.** The augmented state is
 * \f$z_k = [x_k;\ \bar x_k\ (\mbox{sensor predict});\ c_{k-1}\ (\mbox{sensor hold});\
 * u_{k-1}\ (\mbox{actuator hold})]\f$, where \f$\bar x_k = A \hat x_{k-1} + B v_{k-1}\f$ is the
 * controller's prediction of \f$x_k\f$ (so \f$\hat x_k = x_k\f$ when delivered, \f$\bar x_k\f$
 * when lost; \f$\bar x_0 = 0\f$), \f$N = n\f$, \f$n + m\f$, \f$n + 2m\f$, \f$2n\f$ or
 * \f$2n + m\f$, and the mode \f$\theta_k\f$ = (sensor chain state, sensor delivery, actuator
 * chain state, actuator delivery) — only the combinations of positive probability given the
 * chain states. Then \f$z_{k+1} = F_{\theta_k} z_k + E w_k\f$, \f$u_k = K_{\theta_k} z_k\f$, with
 * \f$E = [I;\ 0]\f$, and the modes form a Markov chain with
 * \f[ P(\theta \to \theta') = P_s(s, s')\, P(\mathrm{delivery}' \mid s')\, P_a(a, a')\,
 *     P(\mathrm{delivery}' \mid a'). \f]
 * Its exact second moments \f$Q_j(k) = \mathrm{E}[z_k z_k^{\mathsf T} \mathbf{1}\{\theta_k = j\}]\f$
 * obey (Costa, Fragoso & Marques, Discrete-Time Markov Jump Linear Systems, 2005, Ch. 3)
 * \f[ Q_j(k+1) = \sum_i P_{ij} \left( F_i Q_i(k) F_i^{\mathsf T} + \pi_i(k)\, E W E^{\mathsf T}
 *     \right), \f]
 * and the loop is mean-square stable iff the spectral radius of
 * \f$Q \mapsto \left(\sum_i P_{ij} F_i Q_i F_i^{\mathsf T}\right)_j\f$ is below 1
 * (lyapunov/jump.hpp).
 */
#include <optional>
#include <string>
#include <vector>

#include "covop/core/model.hpp"
#include "covop/core/types.hpp"

namespace covop {

/// A finite-state loss process (see the header comment).
struct SwitchProcess {
  Matrix transition;  ///< k x k, row-stochastic: transition(i, j)
                      ///< \f$= P(s_{k+1} = j \mid s_k = i)\f$
  Vector loss;        ///< k: P(packet lost | state)
  Vector initial;     ///< k: distribution of s_0

  /// i.i.d. losses with probability p (one state).
  static SwitchProcess bernoulli(double p);
  /// The paper's two-state chain over (ON, OFF), lost iff OFF:
  /// \f$p = P(\mathrm{ON} \to \mathrm{OFF})\f$, \f$q = P(\mathrm{OFF} \to \mathrm{ON})\f$;
  /// \f$\pi_0 = P(s_0 = \mathrm{OFF})\f$, default the stationary \f$p / (p + q)\f$.
  static SwitchProcess markov(double p, double q, std::optional<double> pi0 = std::nullopt);
  /// Gilbert-Elliott: two states (good, bad), \f$p = P(\mathrm{good} \to \mathrm{bad})\f$,
  /// \f$q = P(\mathrm{bad} \to \mathrm{good})\f$, lost with probability loss_good / loss_bad in
  /// the current state; \f$\pi_0 = P(s_0 = \mathrm{bad})\f$, default the stationary
  /// \f$p / (p + q)\f$.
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

/// A loss model as a spec gives it (the top-level `loss`, `network.<link>.loss`), keeping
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
  /// P(the first packet is lost) = \f$\mathrm{initial} \cdot \mathrm{loss}\f$ (Markov:
  /// \f$\pi_0\f$, default stationary).
  double initial_loss_probability() const;
  /// The long-run fraction of lost packets, \f$\mathrm{stationary} \cdot \mathrm{loss}\f$
  /// (Markov: \f$p / (p + q)\f$).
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
  std::vector<Matrix> K;        ///< per mode, m x N: the applied input \f$u_k = K_{\theta_k} z_k\f$
  Matrix transition;            ///< modes x modes, row-stochastic
  Vector initial;               ///< distribution of \f$\theta_0\f$
  Matrix noise;                 ///< N x N: \f$E W E^{\mathsf T}\f$ (the same in every mode)
  /// Per mode, N x N, when the noise a step injects depends on its mode (output feedback:
  /// the measurement noise enters through the filter's correction only when y arrives);
  /// empty: `noise` in every mode. \f$z_{k+1} = F_i z_k\f$ + (noise of covariance \f$W_i\f$).
  std::vector<Matrix> mode_noise;
  /// Per mode, m x m: the covariance of the noise part of the applied input (output
  /// feedback: \f$u_k = K_i z_k\f$ + (terms in \f$v_k\f$)); empty when \f$u_k = K_i z_k\f$
  /// exactly.
  std::vector<Matrix> input_noise;
  std::vector<std::string> labels;  ///< what each mode means, e.g. "sensor s0 delivered, actuator lost"
  int N() const { return F.empty() ? 0 : static_cast<int>(F.front().rows()); }
  int modes() const { return static_cast<int>(F.size()); }
  /// The noise covariance a step in mode \f$i\f$ injects (\f$W_i\f$).
  const Matrix& noise_in(int i) const { return mode_noise.empty() ? noise : mode_noise[static_cast<std::size_t>(i)]; }
  /// The forcing of block \f$j\f$ when the modes are distributed as \f$\pi\f$:
  /// \f$\sum_i \pi_i P_{ij} W_i\f$.
  Matrix forcing(int j, const Vector& pi) const;
  /// The stationary distribution of the mode chain.
  Vector stationary() const;
};

/// Draws a jump system's modes by inverting cumulative rows, for a uniform \f$u\f$ in
/// \f$(0, 1)\f$: `first(u)` \f$\sim\f$ initial, `next(i, u)` \f$\sim\f$ `transition(i, .)` (the
/// smallest \f$j\f$ whose cumulative probability reaches \f$u\f$). The same draw for every
/// sampler of the jump system.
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

/// Output feedback with a fixed-gain estimator: \f$y_k = C x_k + v_k\f$, \f$v \sim (0, V)\f$,
/// travels the sensor link; the controller keeps the prediction
/// \f$\bar x_k = \hat x_{k|k-1}\f$ and forms
/// \f[ \hat x_{k|k} = \bar x_k + \gamma^s_k K (y_k - C \bar x_k), \qquad
///     c_k = -L \hat x_{k|k}, \qquad \bar x_{k+1} = A \hat x_{k|k} + B v_k \f]
/// (\f$v\f$ the applied input when acknowledged, else \f$c_k\f$).
/// The sensor link's policy is the filter's (on a loss \f$\hat x_{k|k} = \bar x_k\f$: on_loss
/// zero or predict, both meaning this; hold is refused), the actuator's as above. The jump
/// system then has \f$z = [x;\ \bar x\ (;\ u_{k-1})]\f$, mode-dependent noise
/// \f$W_i = G_i\, \mathrm{diag}(W, V)\, G_i^{\mathsf T}\f$ and input noise (the \f$v\f$-part of
/// \f$u_k\f$), and everything exact about it holds unchanged.
struct OutputFeedback {
  Matrix C;  ///< p x n
  Matrix K;  ///< n x p, the corrector gain
  Matrix V;  ///< p x p, symmetric positive definite
};
JumpSystem build_jump_system(const Matrix& A, const Matrix& B, const Matrix& L, const Matrix& W,
                             const Network& network, const OutputFeedback& feedback, bool keep_all_deliveries = false);

}  // namespace covop
