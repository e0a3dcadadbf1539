#include "covop/core/switching.hpp"

#include <stdexcept>

namespace covop {

SwitchChain SwitchChain::of(const SwitchProcess& process) {
  if (process.states() == 1) return SwitchChain::bernoulli(process.loss(0));
  if (process.states() == 2 && process.loss(0) == 0 && process.loss(1) == 1)
    return {process.transition(0, 1), process.transition(1, 1), process.initial(1)};
  throw std::invalid_argument(
      "SwitchChain::of: the two-state fast path needs one state or two states lost with probability 0 and 1");
}

}  // namespace covop
