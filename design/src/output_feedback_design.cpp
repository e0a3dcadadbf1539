// Fixed-gain output-feedback design on the exact jump system (output_feedback_design.hpp).
#include "covop/design/output_feedback_design.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include <Eigen/Cholesky>

#include "covop/core/linalg.hpp"
#include "covop/design/dare.hpp"
#include "covop/design/nlopt_driver.hpp"
#include "covop/design/riccati.hpp"
#include "covop/lyapunov/jump.hpp"
#include "covop/design/tolerances.hpp"
#include "design_internal.hpp"

namespace covop::design {
namespace {

using internal::format_number;

constexpr double kInfinity = std::numeric_limits<double>::infinity();

/// x = [vec(L); vec(K)] (column-major), and back.
Vector pack(const Matrix& L, const Matrix& K) {
  Vector x(L.size() + K.size());
  x.head(L.size()) = Eigen::Map<const Vector>(L.data(), L.size());
  x.tail(K.size()) = Eigen::Map<const Vector>(K.data(), K.size());
  return x;
}

std::pair<Matrix, Matrix> unpack(const Vector& x, Eigen::Index m, Eigen::Index n, Eigen::Index p) {
  Matrix L = Eigen::Map<const Matrix>(x.data(), m, n);
  Matrix K = Eigen::Map<const Matrix>(x.data() + m * n, n, p);
  return {std::move(L), std::move(K)};
}

JumpSystem system_of(const OutputFeedbackDesignProblem& p, const Matrix& L, const Matrix& K, const Network& network,
                     bool keep_all = false) {
  return build_jump_system(p.A, p.B, L, p.W, network, OutputFeedback{p.C, K, p.V}, keep_all);
}

/// J(L, K), +inf where the loop is not mean-square stable or the solve fails.
double cost_of(const OutputFeedbackDesignProblem& p, const Network& network, const Matrix& L, const Matrix& K,
               double* rho = nullptr) {
  const JumpSystem s = system_of(p, L, K, network);
  const lyapunov::JumpSteadyState steady = lyapunov::jump_steady_state(s);
  if (rho) *rho = steady.spectral_radius.value;
  if (!(steady.spectral_radius.value < 1) || !steady.summary.converged()) return kInfinity;
  const std::optional<double> J = lyapunov::jump_lq_cost(s, steady, p.Q, p.R);
  return J && std::isfinite(*J) ? *J : kInfinity;
}

lyapunov::JumpCritical critical_of(const OutputFeedbackDesignProblem& p, const Matrix& L, const Matrix& K) {
  return lyapunov::jump_critical_parameter(
      [&](double t) { return system_of(p, L, K, p.network.with(p.along, t).network(), true); });
}

void check(const OutputFeedbackDesignProblem& p) {
  using internal::shape;
  const Eigen::Index n = p.A.rows();
  if (p.A.cols() != n || n == 0) throw std::invalid_argument("design_output_feedback: A must be square, got " + shape(p.A));
  if (p.B.rows() != n) throw std::invalid_argument("design_output_feedback: B must be n x m, got " + shape(p.B));
  if (p.C.cols() != n) throw std::invalid_argument("design_output_feedback: C must be p x n, got " + shape(p.C));
  if (p.W.rows() != n || p.W.cols() != n || p.Q.rows() != n || p.Q.cols() != n)
    throw std::invalid_argument("design_output_feedback: W and Q must be n x n");
  if (p.V.rows() != p.C.rows() || p.V.cols() != p.C.rows() || !is_positive_definite(p.V))
    throw std::invalid_argument("design_output_feedback: V must be p x p and positive definite");
  if (p.R.rows() != p.B.cols() || p.R.cols() != p.B.cols())
    throw std::invalid_argument("design_output_feedback: R must be m x m");
  if (!p.along.empty()) {
    const std::vector<std::string> paths = p.network.parameter_paths();
    if (std::find(paths.begin(), paths.end(), p.along) == paths.end())
      throw std::invalid_argument("design_output_feedback: unknown loss parameter path '" + p.along + "'");
  }
  if (p.required && (p.along.empty() || !(*p.required > 0 && *p.required <= 1)))
    throw std::invalid_argument("design_output_feedback: required needs a path and a value in (0, 1]");
  if (p.max_evaluations < 1) throw std::invalid_argument("design_output_feedback: max_evaluations must be >= 1");
}

}  // namespace

std::optional<Matrix> steady_state_kalman_gain(const Matrix& A, const Matrix& C, const Matrix& W, const Matrix& V) {
  // The filter's Riccati equation is the control DARE of the dual (A^T, C^T) with (W, V).
  DareResult filter;
  try {
    filter = dare(A.transpose(), C.transpose(), W, V);
  } catch (const std::invalid_argument&) {  // (A^T, C^T) not stabilizable: (A, C) not detectable
    return std::nullopt;
  }
  if (!filter.summary.converged()) return std::nullopt;
  const Matrix PCt = filter.S * C.transpose();
  return Matrix((C * PCt + V).llt().solve(PCt.transpose()).transpose());
}

OutputFeedbackPair evaluate_output_feedback(const OutputFeedbackDesignProblem& problem, const Matrix& L,
                                            const Matrix& K) {
  OutputFeedbackPair out;
  out.L = L;
  out.K = K;
  const double J = cost_of(problem, problem.network.network(), L, K, &out.rho);
  if (std::isfinite(J)) out.cost = J;
  if (!problem.along.empty()) {
    const lyapunov::JumpCritical c = critical_of(problem, L, K);
    out.critical = c.critical;
    out.critical_certified = c.certified;
  }
  return out;
}

OutputFeedbackDesign design_output_feedback(const OutputFeedbackDesignProblem& problem) {
  check(problem);
  const OutputFeedbackDesignProblem& p = problem;
  const Eigen::Index n = p.A.rows(), m = p.B.cols(), q = p.C.rows();
  OutputFeedbackDesign out;

  // The separated pair.
  const LinkSpec& actuator = p.network.actuator;
  const bool iid_zero = actuator.loss.model == LossModel::kBernoulli && actuator.on_loss == OnLoss::kZero;
  IntermittentLqResult control = modified_riccati(p.A, p.B, p.Q, p.R, p.W, iid_zero ? actuator.loss.p : 0.0);
  out.separated_L_source = iid_zero && actuator.loss.p > 0 ? "modified Riccati of the actuator link" : "LQR (loss-free)";
  if (!control.summary.converged() && iid_zero && actuator.loss.p > 0) {
    out.warnings.push_back("the actuator link's modified Riccati equation has no stabilizing solution at its loss "
                           "probability (" + control.summary.message + "); the separated L is the loss-free LQR gain");
    control = modified_riccati(p.A, p.B, p.Q, p.R, p.W, 0.0);
    out.separated_L_source = "LQR (loss-free)";
  }
  const std::optional<Matrix> kalman = steady_state_kalman_gain(p.A, p.C, p.W, p.V);
  if (!control.summary.converged() || !kalman)
    throw std::invalid_argument(std::string("design_output_feedback: no separated design: ") +
                                (!kalman ? "(A, C) is not detectable (no steady-state Kalman gain)"
                                         : "(A, B) is not stabilizable (" + control.summary.message + ")"));
  out.separated = evaluate_output_feedback(p, control.L, *kalman);
  out.designed = out.separated;

  const Network network = p.network.network();
  OptimizationProblem opt;
  opt.dimension = static_cast<int>(m * n + n * q);
  opt.objective = [&](const Vector& x, Vector*) {
    const auto [L, K] = unpack(x, m, n, q);
    return cost_of(p, network, L, K);
  };
  OptimizationOptions options;
  options.algorithm = "LN_SBPLX";
  options.max_evaluations = p.max_evaluations;
  options.max_seconds = p.max_seconds;
  options.xtol_rel = internal::kOutputFeedbackXtolRel;
  options.ftol_rel = internal::kOutputFeedbackFtolRel;
  if (p.required) {
    const double required = *p.required;
    opt.inequality_constraints.push_back([&, required](const Vector& x, Vector*) {
      const auto [L, K] = unpack(x, m, n, q);
      const lyapunov::JumpCritical c = critical_of(p, L, K);
      return required - c.critical;
    });
    opt.constraint_names.push_back("t*(L, K) >= " + format_number(required));
    options.algorithm = "LN_COBYLA";
    options.constraint_tolerance = internal::kOutputFeedbackConstraintTolerance;
  }

  const auto meets = [&](const OutputFeedbackPair& pair) {
    constexpr double kSlack = internal::kOutputFeedbackConstraintTolerance;  // COBYLA's, above
    return pair.cost && (!p.required || (pair.critical && *pair.critical >= *p.required - kSlack));
  };
  std::vector<std::pair<std::string, Vector>> starts = {{"separated", pack(out.separated.L, *kalman)}};
  if (p.spec_L && p.spec_K && p.spec_L->rows() == m && p.spec_L->cols() == n && p.spec_K->rows() == n &&
      p.spec_K->cols() == q)
    starts.emplace_back("spec", pack(*p.spec_L, *p.spec_K));
  bool have = meets(out.separated);
  // A start that is not mean-square stable gives the optimiser nothing to descend (J = +inf
  // around it): it is first moved to the pair of smallest rho (Subplex on rho itself), and
  // the cost is minimised from there.
  OptimizationProblem stabilise;
  stabilise.dimension = opt.dimension;
  stabilise.objective = [&](const Vector& x, Vector*) {
    const auto [L, K] = unpack(x, m, n, q);
    const lyapunov::SpectralRadius r = lyapunov::jump_spectral_radius(system_of(p, L, K, network));
    return r.summary.converged() && std::isfinite(r.value) ? r.value : kInfinity;
  };
  OptimizationOptions stabilise_options = options;
  stabilise_options.algorithm = "LN_SBPLX";
  stabilise_options.ftol_rel = internal::kStabiliseFtolRel;
  for (auto& [name, x0] : starts) {
    const auto [L0, K0] = unpack(x0, m, n, q);
    if (std::isfinite(cost_of(p, network, L0, K0))) continue;
    const OptimizationResult r = minimize(stabilise, x0, stabilise_options);
    out.starts.push_back(name + ": not mean-square stable; min rho " + format_number(r.value) + " (" + r.nlopt_result + ")");
    if (r.value < 1) {
      x0 = r.x;
      name += " (stabilised)";
    }
  }
  for (const auto& [name, x0] : starts) {
    const OptimizationResult r = minimize(opt, x0, options);
    const auto [L, K] = unpack(r.x, m, n, q);
    const OutputFeedbackPair pair = evaluate_output_feedback(p, L, K);
    out.starts.push_back(name + ": " + r.nlopt_result + ", " + std::to_string(r.evaluations) + " evaluations, J = " +
                         (pair.cost ? format_number(*pair.cost) : std::string("undefined")));
    if (meets(pair) && (!have || *pair.cost < *out.designed.cost)) {
      out.designed = pair;
      out.summary = r.summary;
      have = true;
    } else if (out.summary.termination == Termination::kNotRun) {
      out.summary = r.summary;
    }
  }
  out.found = have;
  if (out.separated.cost && out.designed.cost) out.improvement = 1 - *out.designed.cost / *out.separated.cost;
  if (!out.separated.cost)
    out.warnings.push_back("the separated pair is not mean-square stable at the spec's losses (rho = " +
                           format_number(out.separated.rho) + ")");
  if (!have) out.warnings.push_back(p.required ? "no pair found that meets the required loss tolerance"
                                               : "no mean-square stable pair found");
  return out;
}

}  // namespace covop::design
