#pragma once
/** \file
 * \brief Loop: the loop every analysis works on (plant, gain, network, channel, cost
 * weights, estimator), resolved once from a spec.
 *
 * The loop every analysis works on, resolved once from a spec: the plant, the gain (LQR
 * gains computed here, which is why this lives in design/), the network of both links,
 * the channel and the LQ weights of the cost. Commands resolve a spec into a Loop and
 * pass it on; the jump system of the network (covop/core/network.hpp) and the families
 * along one loss parameter are built from it in one place.
 *
 * The top-level `loss` of a spec is the sensor link's shorthand with on_loss zero: the
 * paper's loop. A Loop made from it carries that network like any other, so results on
 * the network (`network.*` keys) exist for every spec, and keeps the paper's loss model
 * (from the shorthand, or from a network section that is the paper's loop) for the
 * paper's closed forms and the `bernoulli.*` / `markov.*` results.
 */
#include <functional>
#include <optional>
#include <string>

#include "covop/core/network.hpp"
#include "covop/core/spec.hpp"
#include "covop/design/gain.hpp"

namespace covop::design {

struct Loop {
  /// Where the spec's losses came from.
  enum class LossSource {
    kNone,       ///< neither `loss` nor `network`: a lossless network
    kShorthand,  ///< the top-level `loss` (bernoulli or markov, sensor link, zero input)
    kNetwork,    ///< a `network` section
  };

  Plant plant;
  ResolvedGain gain;
  /// Both links: the spec's `network`, else its `loss` as the sensor link with on_loss
  /// zero and a lossless actuator link, else no losses at all.
  NetworkSpec network;
  LossSource loss_source = LossSource::kNone;
  /// The paper's loss model where the loop is the paper's, for its closed forms and
  /// theorems: the spec's `loss`, or the sensor link's losses of a network section that is
  /// the paper's loop (is_paper_loop()); nullopt otherwise and for a spec without losses.
  std::optional<LossSpec> shorthand;
  Channel channel;
  /// The LQ weights of the gain's cost: the spec's `cost`, else gain.lqr's Q and R, else
  /// identities; cost_source says which ("cost" | "gain.lqr" | "identity").
  CostWeights cost;
  std::string cost_source;
  /// A fixed-gain estimator (spec estimator.type fixed-gain): the controller acts on its
  /// estimate, and every jump system below is the output-feedback one. Its K is the spec's,
  /// or the steady-state Kalman gain \f$P C^{\mathsf T} (C P C^{\mathsf T} + V)^{-1}\f$ of
  /// \f$(A, C, W, V)\f$ without losses.
  std::optional<OutputFeedback> feedback;

  int n() const { return plant.n(); }
  int m() const { return plant.m(); }
  /// \f$A - B L\f$.
  Matrix closed_loop() const { return plant.A - plant.B * gain.L; }
  /// The network's jump system with gain \f$L\f$ (the loop's own by default).
  JumpSystem jump_system() const;
  JumpSystem jump_system(const Matrix& L) const;
  /// The jump system of another network (a point of a sweep or a region) with the loop's
  /// plant, gain and estimator.
  JumpSystem jump_system(const NetworkSpec& at, bool keep_all_deliveries = false) const;
  /// The family \f$t \mapsto\f$ the jump system with the network's parameter `path` set to
  /// \f$t\f$, with every delivery outcome kept (the mode set then does not depend on \f$t\f$, as
  /// the affine families of lyapunov::jump_critical_parameter need). InputError naming
  /// `field` and the allowed paths when `path` is not one of network.parameter_paths().
  std::function<JumpSystem(double)> family(const std::string& path, const std::string& field = "path") const;
  /// The loss parameters the loop's results are reported along: every path of a network
  /// section; the shorthand's own (network.sensor.loss.p, and .q for markov); the sensor
  /// link's p for a spec without losses (the paper's critical loss probability). Any of
  /// network.parameter_paths() can still be asked for (family()).
  std::vector<std::string> parameter_paths() const;
  /// Whether the paper's theorems speak: sensor-link losses only, zero input, Bernoulli or
  /// two-state Markov losses.
  bool is_paper_loop() const { return !feedback && network.is_paper_loop(); }
};

/// The network a spec describes (see Loop::network).
NetworkSpec network_of(const Spec& spec);

/// Resolves the spec's gain (resolve_gain's checks and errors), its network and its cost.
Loop resolve_loop(const Spec& spec);

/// The names of the network's parameter paths, comma separated, or a sentence saying
/// there are none (for error messages).
std::string parameter_path_list(const NetworkSpec& network);

}  // namespace covop::design
