#include "covop/core/switching.hpp"

#include <variant>

namespace covop {

SwitchChain SwitchChain::from_loss(const LossModel& loss) {
  if (const auto* bernoulli = std::get_if<BernoulliLoss>(&loss)) return SwitchChain::bernoulli(bernoulli->p);
  const auto& chain = std::get<MarkovLoss>(loss);
  return SwitchChain::markov(chain.p, chain.q, chain.initial_off_probability());
}

}  // namespace covop
