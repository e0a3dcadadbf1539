#include "covop/design/nlopt_driver.hpp"
#include "covop/core/option_error.hpp"

#include <nlopt.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <new>
#include <stdexcept>

namespace covop::design {
namespace {

/// Where the objective is undefined every algorithm sees this finite value (and a zero
/// gradient), which line searches and simplex steps back away from. Never +infinity:
/// NLopt's COBYLA then loops forever, ignoring maxeval and maxtime (NLopt issue #370).
constexpr double kUndefinedPenalty = 1e30;

std::string result_name(nlopt::result result) {
  switch (result) {
    case nlopt::SUCCESS: return "SUCCESS";
    case nlopt::STOPVAL_REACHED: return "STOPVAL_REACHED";
    case nlopt::FTOL_REACHED: return "FTOL_REACHED";
    case nlopt::XTOL_REACHED: return "XTOL_REACHED";
    case nlopt::MAXEVAL_REACHED: return "MAXEVAL_REACHED";
    case nlopt::MAXTIME_REACHED: return "MAXTIME_REACHED";
    case nlopt::FAILURE: return "FAILURE";
    case nlopt::INVALID_ARGS: return "INVALID_ARGS";
    case nlopt::OUT_OF_MEMORY: return "OUT_OF_MEMORY";
    case nlopt::ROUNDOFF_LIMITED: return "ROUNDOFF_LIMITED";
    case nlopt::FORCED_STOP: return "FORCED_STOP";
    default: return "UNKNOWN(" + std::to_string(static_cast<int>(result)) + ")";
  }
}

nlopt::algorithm algorithm_from_name(const std::string& name) {
  // nlopt_algorithm_from_string is NLopt >= 2.7; Debian 12 has 2.7.1.
  const int id = nlopt_algorithm_from_string(name.c_str());
  if (id < 0) throw std::invalid_argument("minimize: unknown NLopt algorithm '" + name + "'");
  return static_cast<nlopt::algorithm>(id);
}

struct Callback {
  const ScalarFunction* function = nullptr;
  int* evaluations = nullptr;
  std::string* error = nullptr;  ///< what a throwing callback said
};

double trampoline(unsigned dimension, const double* x, double* gradient, void* data) {
  auto* cb = static_cast<Callback*>(data);
  if (cb->evaluations) ++*cb->evaluations;
  const Eigen::Map<const Vector> point(x, dimension);
  Vector g;
  if (gradient) g = Vector::Zero(dimension);
  double value = 0;
  try {
    value = (*cb->function)(Vector(point), gradient ? &g : nullptr);
  } catch (const std::exception& e) {
    // Stop NLopt gracefully (nlopt.hpp turns forced_stop into FORCED_STOP) and keep the reason.
    if (cb->error && cb->error->empty()) *cb->error = e.what();
    throw nlopt::forced_stop();
  }
  if (!std::isfinite(value) || (gradient && !g.allFinite())) {
    if (gradient) std::fill(gradient, gradient + dimension, 0.0);
    return kUndefinedPenalty;
  }
  if (gradient) std::copy(g.data(), g.data() + dimension, gradient);
  return value;
}

}  // namespace

void OptimizationOptions::validate() const {
  if (!(xtol_rel >= 0)) throw option_error("OptimizationOptions.xtol_rel", "must be >= 0", xtol_rel);
  if (!(ftol_rel >= 0)) throw option_error("OptimizationOptions.ftol_rel", "must be >= 0", ftol_rel);
  if (max_evaluations < 1) throw option_error("OptimizationOptions.max_evaluations", "must be >= 1", max_evaluations);
  if (!(max_seconds > 0)) throw option_error("OptimizationOptions.max_seconds", "must be > 0", max_seconds);
  if (!(constraint_tolerance >= 0))
    throw option_error("OptimizationOptions.constraint_tolerance", "must be >= 0", constraint_tolerance);
  if (!(initial_step > 0)) throw option_error("OptimizationOptions.initial_step", "must be > 0", initial_step);
}

OptimizationResult minimize(const OptimizationProblem& problem, const Vector& x0,
                            const OptimizationOptions& options) {
  options.validate();
  if (problem.dimension < 1 || x0.size() != problem.dimension)
    throw std::invalid_argument("minimize: x0 must have the problem's dimension (" +
                                std::to_string(problem.dimension) + "), got " + std::to_string(x0.size()));
  if (!problem.objective) throw std::invalid_argument("minimize: the problem has no objective");
  if (!problem.constraint_names.empty() &&
      problem.constraint_names.size() != problem.inequality_constraints.size())
    throw std::invalid_argument("minimize: one constraint name per constraint");
  const auto start = std::chrono::steady_clock::now();
  const nlopt::algorithm algorithm = algorithm_from_name(options.algorithm);
  const bool gradient_based = options.algorithm.size() > 1 && options.algorithm[1] == 'D';

  OptimizationResult out;
  out.summary.method_requested = out.summary.method_used = options.algorithm;
  std::vector<double> x(x0.data(), x0.data() + x0.size());
  double best = 0;
  std::string failure, callback_error;
  Callback objective{&problem.objective, &out.evaluations, &callback_error};
  std::vector<Callback> constraints;
  constraints.reserve(problem.inequality_constraints.size());
  for (const auto& c : problem.inequality_constraints) constraints.push_back({&c, nullptr, &callback_error});
  nlopt::result result = nlopt::FAILURE;
  try {
    nlopt::opt opt(algorithm, static_cast<unsigned>(problem.dimension));
    opt.set_min_objective(trampoline, &objective);
    for (auto& c : constraints) opt.add_inequality_constraint(trampoline, &c, options.constraint_tolerance);
    opt.set_xtol_rel(options.xtol_rel);
    opt.set_ftol_rel(options.ftol_rel);
    opt.set_maxeval(options.max_evaluations);
    opt.set_maxtime(options.max_seconds);
    if (!gradient_based) {
      const double scale = std::max(1.0, x0.cwiseAbs().maxCoeff());
      opt.set_initial_step(options.initial_step * scale);
    }
    result = opt.optimize(x, best);
  } catch (const nlopt::roundoff_limited&) {
    result = nlopt::ROUNDOFF_LIMITED;
  } catch (const nlopt::forced_stop&) {
    result = nlopt::FORCED_STOP;
    failure = callback_error.empty() ? "stopped" : "a callback threw: " + callback_error;
  } catch (const std::bad_alloc&) {
    result = nlopt::OUT_OF_MEMORY;
  } catch (const std::invalid_argument& e) {
    result = nlopt::INVALID_ARGS;
    failure = e.what();
  } catch (const std::exception& e) {
    result = nlopt::FAILURE;
    failure = e.what();
  }
  out.nlopt_result = result_name(result) + (failure.empty() ? "" : ": " + failure);

  // Re-evaluate at the returned point: NLopt may stop at a point that violates a
  // constraint (XTOL/FTOL stops, or failures).
  out.x = Eigen::Map<const Vector>(x.data(), problem.dimension);
  // A callback that throws here too makes the point undefined, not the call a crash.
  const auto safely = [](const ScalarFunction& f, const Vector& at) {
    try {
      return f(at, nullptr);
    } catch (const std::exception&) {
      return std::numeric_limits<double>::infinity();
    }
  };
  out.value = safely(problem.objective, out.x);
  out.max_violation = -std::numeric_limits<double>::infinity();
  std::string violated;
  for (std::size_t i = 0; i < problem.inequality_constraints.size(); ++i) {
    const double c = safely(problem.inequality_constraints[i], out.x);
    if (!(c <= out.max_violation)) {
      out.max_violation = std::isfinite(c) ? c : std::numeric_limits<double>::infinity();
      if (c > options.constraint_tolerance || !std::isfinite(c))
        violated = problem.constraint_names.empty() ? "constraint " + std::to_string(i) : problem.constraint_names[i];
    }
  }
  if (problem.inequality_constraints.empty()) out.max_violation = 0;
  out.feasible = std::isfinite(out.value) && violated.empty();

  out.summary.iterations = out.evaluations;
  out.summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  out.summary.relative_residual = std::max(0.0, out.max_violation);
  if (!std::isfinite(out.value)) {
    out.summary.termination = Termination::kNoSolution;
    out.summary.message = out.nlopt_result + "; the objective is undefined at the returned point";
  } else if (!violated.empty()) {
    out.summary.termination = Termination::kNoSolution;
    out.summary.message = out.nlopt_result + "; the returned point violates " + violated;
  } else if (result == nlopt::MAXEVAL_REACHED || result == nlopt::MAXTIME_REACHED) {
    out.summary.termination = Termination::kMaxIterations;
    out.summary.message = out.nlopt_result + " (feasible; the budget ran out)";
  } else if (result > 0) {
    out.summary.termination = Termination::kConverged;
    out.summary.message = out.nlopt_result;
  } else if (result == nlopt::ROUNDOFF_LIMITED) {
    // Often a converged point at round-off level; feasible here, so reported as such.
    out.summary.termination = Termination::kConverged;
    out.summary.message = out.nlopt_result + " (feasible point; progress limited by round-off)";
  } else {
    out.summary.termination = Termination::kNumericalFailure;
    out.summary.message = out.nlopt_result;
  }
  return out;
}

Vector finite_difference_gradient(const ScalarFunction& f, const Vector& x, double h) {
  Vector gradient(x.size());
  for (Eigen::Index i = 0; i < x.size(); ++i) {
    const double step = h * std::max(1.0, std::abs(x(i)));
    Vector plus = x, minus = x;
    plus(i) += step;
    minus(i) -= step;
    gradient(i) = (f(plus, nullptr) - f(minus, nullptr)) / (2 * step);
  }
  return gradient;
}

}  // namespace covop::design
