// The switch estimators with their proposals chosen from the exact analysis (tilt.hpp:
// run_switch_estimator): one dispatch for every command that samples switch sequences.
#include <stdexcept>

#include "covop/core/text.hpp"
#include "covop/lyapunov/jump.hpp"
#include "covop/lyapunov/tilt.hpp"

namespace covop::lyapunov {
SwitchRun run_switch_estimator(MonteCarloEstimator estimator, const SwitchModel& model, const SwitchSampling& sampling) {
  const int set = (model.scalar != nullptr) + (model.vector != nullptr) + (model.jump != nullptr);
  if (set != 1) throw std::invalid_argument("run_switch_estimator: exactly one of scalar, vector, jump must be set");
  if ((model.scalar || model.vector) && !model.chain)
    throw std::invalid_argument("run_switch_estimator: the paper's loop needs its loss chain");
  if (model.jump && !model.P0) throw std::invalid_argument("run_switch_estimator: a jump system needs P0");
  SwitchRun run;
  if (estimator == MonteCarloEstimator::kConditional) {
    run.estimate = model.scalar ? conditional_estimate(*model.scalar, *model.chain, sampling)
                   : model.vector ? conditional_estimate(*model.vector, *model.chain, sampling)
                                  : conditional_estimate(*model.jump, *model.P0, sampling);
    return run;
  }
  if (estimator != MonteCarloEstimator::kImportance)
    throw std::invalid_argument("run_switch_estimator: not a switch estimator: '" + std::string(to_string(estimator)) +
                                "'");
  if (model.scalar) {
    const std::array<double, 2> a = model.scalar->a;
    const TiltedChain tilt = exponential_tilt(*model.chain, a);
    run.tilt_kind = "exponential";
    run.tilt_description = "exponential tilt with the modes' second-moment factors a = (" + significant(a[0], 6) + ", " +
                           significant(a[1], 6) + ")";
    run.tilt_rho = tilt.rho;
    run.tilted_chain = tilt.chain;
    run.estimate = importance_estimate(*model.scalar, *model.chain, tilt.chain, sampling, run.tilt_description);
  } else if (model.vector) {
    const ValueTilt tilt = value_tilt(*model.chain, *model.vector);
    run.tilt_kind = "value";
    run.tilt_description =
        "value tilt: the next mode drawn in proportion to T_ij <Z_j, F_j P F_j^T>, Z the Perron eigenvector of the "
        "adjoint of the exact mode-coupled second-moment operator (rho = " + significant(tilt.rho, 6) + ")";
    run.tilt_rho = tilt.rho;
    run.initial_off = tilt.initial[1];
    run.estimate = importance_estimate(*model.vector, *model.chain, tilt, sampling, run.tilt_description);
  } else {
    const JumpTilt tilt = jump_value_tilt(*model.jump);
    run.tilt_kind = "value";
    run.tilt_description = tilt.description;
    run.tilt_rho = tilt.tilt.rho;
    run.initial.assign(tilt.tilt.initial.data(), tilt.tilt.initial.data() + tilt.tilt.initial.size());
    run.estimate = importance_estimate(*model.jump, *model.P0, tilt.tilt, sampling, run.tilt_description);
  }
  return run;
}

}  // namespace covop::lyapunov
