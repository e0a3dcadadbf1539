#include "covop/design/loop.hpp"

#include <algorithm>

#include "covop/core/errors.hpp"
#include "covop/design/dare.hpp"
#include "covop/design/output_feedback_design.hpp"

namespace covop::design {

NetworkSpec network_of(const Spec& spec) {
  if (spec.network) return *spec.network;
  NetworkSpec network;  // both links lossless, on_loss zero
  if (spec.loss) network.sensor.loss = *spec.loss;
  return network;
}

Loop resolve_loop(const Spec& spec) {
  Loop loop;
  loop.plant = spec.plant;
  loop.gain = resolve_gain(spec.plant, spec.gain);
  loop.network = network_of(spec);
  loop.loss_source = spec.network ? Loop::LossSource::kNetwork
                     : spec.loss  ? Loop::LossSource::kShorthand
                                  : Loop::LossSource::kNone;
  loop.shorthand = spec.loss;
  if (spec.network && spec.network->is_paper_loop()) loop.shorthand = spec.network->sensor.loss;
  loop.channel = spec.channel;
  const int n = spec.plant.n(), m = spec.plant.m();
  const bool lqr = spec.gain.source == GainSpec::Source::kLqr;
  if (spec.cost) {
    loop.cost = *spec.cost;
    loop.cost_source = "cost";
  } else if (lqr && spec.gain.Q.size() > 0 && spec.gain.R.size() > 0) {
    loop.cost = {spec.gain.Q, spec.gain.R};
    loop.cost_source = "gain.lqr";
  } else {
    loop.cost = {Matrix::Identity(n, n), Matrix::Identity(m, m)};
    loop.cost_source = lqr ? "gain.lqr" : "identity";  // a defaulted LQR gain's weights are I
  }
  if (spec.estimator && spec.estimator->type == EstimatorSpec::Type::kFixedGain) {
    OutputFeedback f{spec.plant.C, spec.estimator->K, spec.plant.V};
    if (spec.estimator->kalman_gain) {
      std::optional<Matrix> K = steady_state_kalman_gain(spec.plant.A, spec.plant.C, spec.plant.W, spec.plant.V);
      if (!K)
        throw InputError("estimator.K", "the steady-state Kalman gain needs (A, C) detectable (the filter's Riccati "
                                        "equation has no stabilizing solution)");
      f.K = std::move(*K);
    }
    loop.feedback = std::move(f);
    loop.shorthand.reset();  // the paper's loop has the whole state
  }
  return loop;
}

JumpSystem Loop::jump_system() const { return jump_system(gain.L); }

JumpSystem Loop::jump_system(const NetworkSpec& at, bool keep_all_deliveries) const {
  if (feedback) return build_jump_system(plant.A, plant.B, gain.L, plant.W, at.network(), *feedback, keep_all_deliveries);
  return build_jump_system(plant.A, plant.B, gain.L, plant.W, at.network(), keep_all_deliveries);
}

JumpSystem Loop::jump_system(const Matrix& L) const {
  if (feedback) return build_jump_system(plant.A, plant.B, L, plant.W, network.network(), *feedback);
  return build_jump_system(plant.A, plant.B, L, plant.W, network.network());
}

std::vector<std::string> Loop::parameter_paths() const {
  if (loss_source == LossSource::kNetwork) return network.parameter_paths();
  std::vector<std::string> paths;
  for (const std::string& name : network.sensor.loss.parameters()) paths.push_back("network.sensor.loss." + name);
  return paths;
}

std::string parameter_path_list(const NetworkSpec& network) {
  std::string allowed;
  for (const std::string& path : network.parameter_paths()) allowed += (allowed.empty() ? "" : ", ") + path;
  return allowed.empty() ? "none: the links' losses have no scalar parameters" : allowed;
}

std::function<JumpSystem(double)> Loop::family(const std::string& path, const std::string& field) const {
  const std::vector<std::string> paths = network.parameter_paths();
  if (std::find(paths.begin(), paths.end(), path) == paths.end())
    throw InputError(field, "unknown parameter path '" + path + "' (allowed: " + parameter_path_list(network) + ")");
  return [A = plant.A, B = plant.B, L = gain.L, W = plant.W, network = network, feedback = feedback, path](double t) {
    if (feedback) return build_jump_system(A, B, L, W, network.with(path, t).network(), *feedback, true);
    return build_jump_system(A, B, L, W, network.with(path, t).network(), true);
  };
}

}  // namespace covop::design
