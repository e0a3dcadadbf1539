#pragma once
// The paper's loop's fast path: a two-state SwitchProcess whose state is the delivery
// itself, gamma_k = 1 is OFF (nothing received, loop open), gamma_k = 0 is ON, stored as
// the three probabilities the simulator's inner loop draws from. Bernoulli losses are
// the chain whose rows are equal; Markov losses T = [[1-p, p], [q, 1-q]]; importance
// sampling hands the simulator a tilted chain, which is just another SwitchChain
// (computed above core, docs/theory.md §3). Every other loss process runs as a jump system
// (covop/core/network.hpp).
#include <cstdint>

#include "covop/core/model.hpp"
#include "covop/core/network.hpp"

namespace covop {

struct SwitchChain {
  double off_after_on = 0;   ///< P(gamma_{k+1} = 1 | gamma_k = 0)
  double off_after_off = 0;  ///< P(gamma_{k+1} = 1 | gamma_k = 1)
  double initial_off = 0;    ///< P(gamma_0 = 1)

  static SwitchChain bernoulli(double p) { return {p, p, p}; }
  /// T = [[1-p, p], [q, 1-q]], P(gamma_0 = 1) = pi0.
  static SwitchChain markov(double p, double q, double pi0) { return {p, 1.0 - q, pi0}; }
  /// The two-state view of a process whose state is its delivery: one state (i.i.d.,
  /// P(OFF) = loss(0)) or two states lost with probability 0 and 1 (the Markov chain).
  /// std::invalid_argument for any other process.
  static SwitchChain of(const SwitchProcess& process);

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
