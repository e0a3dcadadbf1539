#pragma once
// Switch chains (DESIGN.md 1): gamma_k = 1 is OFF (nothing received, loop open),
// gamma_k = 0 is ON. Bernoulli losses are the chain whose rows are equal; Markov losses
// T = [[1-p, p], [q, 1-q]]; importance sampling hands the simulator a tilted chain,
// which is just another SwitchChain (computed above core, DESIGN.md 3).
#include <cstdint>

#include "covop/core/model.hpp"

namespace covop {

struct SwitchChain {
  double off_after_on = 0;   ///< P(gamma_{k+1} = 1 | gamma_k = 0)
  double off_after_off = 0;  ///< P(gamma_{k+1} = 1 | gamma_k = 1)
  double initial_off = 0;    ///< P(gamma_0 = 1)

  static SwitchChain bernoulli(double p) { return {p, p, p}; }
  /// T = [[1-p, p], [q, 1-q]], P(gamma_0 = 1) = pi0.
  static SwitchChain markov(double p, double q, double pi0) { return {p, 1.0 - q, pi0}; }
  /// From a spec's loss model (pi0 defaulting to the stationary P(OFF)).
  static SwitchChain from_loss(const LossModel& loss);

  /// P(gamma_{k+1} = to | gamma_k = from), from/to in {0, 1}.
  double transition(int from, int to) const {
    const double off = from ? off_after_off : off_after_on;
    return to ? off : 1.0 - off;
  }
  double initial(int state) const { return state ? initial_off : 1.0 - initial_off; }
  /// The next state from a uniform u in (0, 1): OFF iff u < P(OFF | from).
  int next(int from, double u) const { return u < (from ? off_after_off : off_after_on) ? 1 : 0; }
  int first(double u) const { return u < initial_off ? 1 : 0; }
};

}  // namespace covop
