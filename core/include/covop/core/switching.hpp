#pragma once
/** \file
 * \brief SwitchChain: the two-state switch of the paper's loop, the simulator's fast path.
 *
 * The paper's loop's fast path: a two-state SwitchProcess whose state is the delivery
 * itself, \f$\gamma_k = 1\f$ is OFF (nothing received, loop open), \f$\gamma_k = 0\f$ is ON,
 * stored as the three probabilities the simulator's inner loop draws from. Bernoulli losses
 * are the chain whose rows are equal; Markov losses
 * \f$T = \left[\begin{array}{cc} 1-p & p \\ q & 1-q \end{array}\right]\f$; importance
 * sampling hands the simulator a tilted chain, which is just another SwitchChain
 * (computed above core, docs/theory.md §3). Every other loss process runs as a jump system
 * (covop/core/network.hpp).
 */
#include <cstdint>

#include "covop/core/model.hpp"
#include "covop/core/network.hpp"

namespace covop {

struct SwitchChain {
  double off_after_on = 0;   ///< \f$P(\gamma_{k+1} = 1 \mid \gamma_k = 0)\f$
  double off_after_off = 0;  ///< \f$P(\gamma_{k+1} = 1 \mid \gamma_k = 1)\f$
  double initial_off = 0;    ///< \f$P(\gamma_0 = 1)\f$

  static SwitchChain bernoulli(double p) { return {p, p, p}; }
  /// \f$T = \left[\begin{array}{cc} 1-p & p \\ q & 1-q \end{array}\right]\f$,
  /// \f$P(\gamma_0 = 1) = \pi_0\f$.
  static SwitchChain markov(double p, double q, double pi0) { return {p, 1.0 - q, pi0}; }
  /// The two-state view of a process whose state is its delivery: one state (i.i.d.,
  /// \f$P(\mathrm{OFF}) = \mathrm{loss}(0)\f$) or two states lost with probability 0 and 1 (the
  /// Markov chain).
  /// std::invalid_argument for any other process.
  static SwitchChain of(const SwitchProcess& process);

  /// \f$P(\gamma_{k+1} = \mathrm{to} \mid \gamma_k = \mathrm{from})\f$, from/to in {0, 1}.
  double transition(int from, int to) const {
    const double off = from ? off_after_off : off_after_on;
    return to ? off : 1.0 - off;
  }
  double initial(int state) const { return state ? initial_off : 1.0 - initial_off; }
  /// The next state from a uniform \f$u\f$ in \f$(0, 1)\f$: OFF iff
  /// \f$u < P(\mathrm{OFF} \mid \mathrm{from})\f$.
  int next(int from, double u) const { return u < (from ? off_after_off : off_after_on) ? 1 : 0; }
  int first(double u) const { return u < initial_off ? 1 : 0; }
};

}  // namespace covop
