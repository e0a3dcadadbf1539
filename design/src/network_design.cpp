// Gain design on the exact jump system of a networked loop (network_design.hpp).
#include "covop/design/network_design.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "covop/core/errors.hpp"
#include "covop/core/linalg.hpp"
#include "covop/design/dare.hpp"
#include "covop/lyapunov/jump.hpp"
#include "covop/design/tolerances.hpp"
#include "design_internal.hpp"

namespace covop::design {
namespace {

using internal::add_start;
using internal::format_number;
using internal::optimise_start;
using internal::to_gain;
using internal::to_vector;
using Clock = std::chrono::steady_clock;
constexpr double kInfinity = std::numeric_limits<double>::infinity();

/// sum of the entrywise products: <X, Y>_F.
double frobenius(const Matrix& X, const Matrix& Y) { return X.cwiseProduct(Y).sum(); }

/// G_ab = 2 sum_i <dF_i^ab, MF_i> + 2 sum_j <dK_j^ab, MK_j>, with dF^ab, dK^ab the change of
/// the jump system's matrices per unit of L_ab: F_i and K_i are affine in L, so that change
/// is the system of the unit gain E_ab minus the system of the zero gain (the same modes in
/// the same order: the mode set depends on the network only).
Matrix gain_gradient(const NetworkDesignProblem& p, const Network& network, bool keep_all_deliveries,
                     const std::vector<Matrix>& MF, const std::vector<Matrix>* MK) {
  const Eigen::Index m = p.B.cols(), n = p.A.rows();
  const JumpSystem zero = build_jump_system(p.A, p.B, Matrix::Zero(m, n), p.W, network, keep_all_deliveries);
  Matrix G(m, n);
  for (Eigen::Index b = 0; b < n; ++b)
    for (Eigen::Index a = 0; a < m; ++a) {
      Matrix E = Matrix::Zero(m, n);
      E(a, b) = 1;
      const JumpSystem unit = build_jump_system(p.A, p.B, E, p.W, network, keep_all_deliveries);
      if (unit.modes() != zero.modes() || unit.modes() != static_cast<int>(MF.size()))
        throw std::logic_error("gain_gradient: the mode set changed with the gain");
      double g = 0;
      for (int i = 0; i < unit.modes(); ++i) g += frobenius(unit.F[i] - zero.F[i], MF[i]);
      if (MK)
        for (int j = 0; j < unit.modes(); ++j) g += frobenius(unit.K[j] - zero.K[j], (*MK)[j]);
      G(a, b) = 2 * g;
    }
  return G;
}

}  // namespace

NetworkCost network_lq_cost(const NetworkDesignProblem& problem, const Matrix& L, bool with_gradient) {
  NetworkCost out;
  const Network network = problem.network.network();
  const JumpSystem s = build_jump_system(problem.A, problem.B, L, problem.W, network);
  lyapunov::JumpSteadyState steady = lyapunov::jump_steady_state(s);
  out.rho = steady.spectral_radius.value;
  if (!(out.rho < 1) || !steady.summary.converged() || static_cast<int>(steady.modes.size()) != s.modes()) return out;
  out.cost = lyapunov::jump_lq_cost(s, steady, problem.Q, problem.R);
  if (!with_gradient || !out.cost) return out;
  const int n = s.n;
  std::vector<Matrix> C;
  for (int j = 0; j < s.modes(); ++j) {
    Matrix c = s.K[j].transpose() * problem.R * s.K[j];
    c.topLeftCorner(n, n) += problem.Q;
    C.push_back(std::move(c));
  }
  const std::optional<std::vector<Matrix>> Y = lyapunov::jump_adjoint_solve(s, C);
  if (!Y) return out;
  const std::vector<Matrix> Ybar = lyapunov::mix_by_transition(s, *Y);
  std::vector<Matrix> MF, MK;
  for (int i = 0; i < s.modes(); ++i) {
    MF.push_back(Ybar[i] * s.F[i] * steady.modes[i]);
    MK.push_back(problem.R * s.K[i] * steady.modes[i]);
  }
  out.gradient = gain_gradient(problem, network, false, MF, &MK);
  return out;
}

NetworkCritical network_critical_with_gradient(const NetworkDesignProblem& problem, const Matrix& L,
                                               bool with_gradient) {
  NetworkCritical out;
  const auto network_at = [&](double t) { return problem.network.with(problem.along, t).network(); };
  const auto family = [&](double t) {
    return build_jump_system(problem.A, problem.B, L, problem.W, network_at(t), true);
  };
  const lyapunov::JumpCritical c = lyapunov::jump_critical_parameter(family);
  out.critical = c.critical;
  out.certified = c.certified;
  if (!with_gradient || !c.certified || !(c.critical > 0 && c.critical < 1)) return out;
  const double t = c.critical;
  const JumpSystem at = family(t);
  const lyapunov::JumpPerronPair pair = lyapunov::jump_perron_pair(at);
  // Unit-norm U, V: a tiny overlap is a (nearly) defective Perron root, where the
  // derivative does not exist.
  if (!pair.converged || std::abs(pair.rho - 1) > internal::kPerronAtCritical ||
      !(std::abs(pair.inner) > internal::kDefectiveOverlap))
    return out;
  const Matrix dP = family(1.0).transition - family(0.0).transition;
  double drho_dt = 0;
  for (int i = 0; i < at.modes(); ++i) {
    const Matrix image = at.F[i] * pair.right[i] * at.F[i].transpose();
    for (int j = 0; j < at.modes(); ++j)
      if (dP(i, j) != 0.0) drho_dt += dP(i, j) * frobenius(pair.left[j], image);
  }
  drho_dt /= pair.inner;
  if (!(std::abs(drho_dt) > internal::kFlatCriticalDerivative)) return out;
  const std::vector<Matrix> Ubar = lyapunov::mix_by_transition(at, pair.left);
  std::vector<Matrix> MF;
  for (int i = 0; i < at.modes(); ++i) MF.push_back(Ubar[i] * at.F[i] * pair.right[i] / pair.inner);
  const Matrix drho_dL = gain_gradient(problem, network_at(t), true, MF, nullptr);
  out.gradient = -drho_dL / drho_dt;
  return out;
}

std::optional<double> network_critical_upper_bound(const NetworkDesignProblem& problem) {
  const auto bernoulli_p = [&](const char* link, const LinkSpec& spec) {
    return problem.along == std::string("network.") + link + ".loss.p" && spec.loss.model == LossModel::kBernoulli;
  };
  if (!bernoulli_p("sensor", problem.network.sensor) && !bernoulli_p("actuator", problem.network.actuator))
    return std::nullopt;
  const double rho_A = spectral_radius(problem.A);
  return rho_A <= 1 ? 1.0 : std::min(1.0, 1 / (rho_A * rho_A));
}

DesignResult design_network_gain(const NetworkDesignProblem& problem, const DesignOptions& options) {
  options.validate();
  const auto start = Clock::now();
  const Matrix& A = problem.A;
  const Matrix& B = problem.B;
  const Eigen::Index n = A.rows(), m = B.cols();
  const bool needs_path =
      options.objective == DesignObjective::kMaxLossTolerance || options.objective == DesignObjective::kMinCostAtLoss;
  const std::vector<std::string> paths = problem.network.parameter_paths();
  const bool has_path = std::find(paths.begin(), paths.end(), problem.along) != paths.end();
  if (needs_path && !has_path)
    throw InputError("NetworkDesignProblem.along", "needs one of the spec's loss parameter paths, got '" + problem.along + "'");
  DesignResult out;
  out.objective = options.objective;
  const bool stabilizable = is_stabilizable(A, B);
  out.limits = design_limits(A, B, false);
  const std::optional<double> bound = has_path ? network_critical_upper_bound(problem) : std::nullopt;
  DesignSummary& summary = out.summary;

  const auto cost_of = [&](const Matrix& L, Matrix* gradient) {
    const NetworkCost c = network_lq_cost(problem, L, gradient != nullptr);
    if (gradient) *gradient = c.gradient;
    return c.cost.value_or(kInfinity);
  };
  const auto critical_of = [&](const Matrix& L) {
    return network_critical_with_gradient(problem, L).critical;
  };
  const auto finish = [&](Termination termination, std::string message) {
    summary.termination = termination;
    summary.message = std::move(message);
    summary.evaluations = 0;
    for (const auto& s : summary.starts) summary.evaluations += s.evaluations;
    for (const auto& s : summary.starts)
      if (!summary.winner.empty() && s.name == summary.winner) {
        summary.result = s.result;
        const Matrix G = A - B * s.final_gain;
        out.L = s.final_gain;
        out.found = true;
        out.closed_loop_spectral_norm = spectral_norm(G);
        out.closed_loop_spectral_radius = spectral_radius(G);
        if (has_path) out.critical_p_exact = critical_of(s.final_gain);
        const NetworkCost c = network_lq_cost(problem, s.final_gain);
        out.rho = c.rho;
        out.lq_cost = c.cost;
      }
    if (out.found && out.critical_p_exact && bound) {
      if (*out.critical_p_exact > *bound) {
        out.clamp_note = "the computed t* " + format_number(*out.critical_p_exact) + " exceeded the limit " +
                         format_number(*bound) + " by " + format_number(*out.critical_p_exact - *bound) +
                         " (round-off in the root): clamped to the limit";
        out.critical_p_exact = *bound;
      }
      if (options.objective == DesignObjective::kMaxLossTolerance) {
        out.supremum = *bound;
        out.supremum_source = "upper bound 1/rho(A)^2 (the modes that lose this link's packet grow like rho(A)^2)";
        out.supremum_fraction = *bound > 0 ? std::min(1.0, *out.critical_p_exact / *bound) : 1.0;
      }
    }
    summary.seconds = std::chrono::duration<double>(Clock::now() - start).count();
    if (options.progress) options.progress(1.0);
    return out;
  };
  OptimizationOptions nl;
  nl.max_evaluations = options.max_evaluations;
  nl.max_seconds = options.max_seconds;
  nl.xtol_rel = options.xtol_rel;
  const auto pick_lowest = [&] {
    double best = kInfinity;
    summary.winner.clear();
    for (const auto& s : summary.starts)
      if (s.feasible && std::isfinite(s.final_value) && s.final_value < best) {
        best = s.final_value;
        summary.winner = s.name;
      }
  };
  const auto last_stage_limited = [&] {
    for (const auto& s : summary.starts) {
      if (s.name != summary.winner) continue;
      const auto last = s.result.rfind(" + ");
      const std::string stage = last == std::string::npos ? s.result : s.result.substr(last + 3);
      return stage.find("MAXEVAL_REACHED") != std::string::npos || stage.find("MAXTIME_REACHED") != std::string::npos;
    }
    return false;
  };
  const auto finish_optimised = [&](const std::string& message) {
    if (summary.winner.empty())
      return finish(Termination::kNoSolution, "no start produced a feasible gain with a finite cost (" +
                                                  std::to_string(summary.starts.size()) + " starts)");
    if (last_stage_limited())
      return finish(Termination::kMaxIterations,
                    message + "; the optimiser stopped on its evaluation or time limit: the best gain found so "
                              "far, not a converged optimum");
    return finish(Termination::kConverged, message);
  };

  if (!stabilizable && options.objective != DesignObjective::kMinNorm) {
    summary.algorithm = "none";
    return finish(Termination::kNoSolution, "(A, B) is not stabilizable: no gain stabilizes the loop even without losses");
  }
  const Matrix L_lqr = dlqr(A, B, problem.Q, problem.R).L;
  OptimizationProblem cost_problem;
  cost_problem.dimension = static_cast<int>(m * n);
  cost_problem.objective = [&](const Vector& x, Vector* g) {
    Matrix grad;
    const double J = cost_of(to_gain(x, m, n), g ? &grad : nullptr);
    if (g) *g = grad.size() > 0 ? to_vector(grad) : Vector::Zero(x.size());
    return J;
  };
  // Whether the adjoint gradient exists for this network: a property of its structure, the
  // same for every gain.
  const bool cost_gradient =
      lyapunov::jump_adjoint_available(build_jump_system(A, B, L_lqr, problem.W, problem.network.network()));
  const char* cost_algorithm = cost_gradient ? "LD_SLSQP" : "LN_COBYLA";
  // The network's min J(L) from the nominal LQR gain and the spec's gain: SLSQP on the
  // adjoint gradient (COBYLA without one), COBYLA where a start has no finite cost.
  const auto minimise_cost = [&](DesignSummary& into, const std::vector<std::pair<std::string, Matrix>>& gains,
                                 const OptimizationProblem& op) {
    for (const auto& [name, L] : gains) {
      add_start(into, name, L, cost_of(L, nullptr));
      into.starts.back().feasible = std::isfinite(into.starts.back().initial_value);
    }
    for (std::size_t i = 0; i < into.starts.size(); ++i) {
      auto& s = into.starts[i];
      if (options.progress) options.progress(0.5 * static_cast<double>(i) / into.starts.size());
      nl.algorithm = cost_algorithm;
      optimise_start(s, op, nl, m, n);
      if (!s.feasible && cost_gradient) {
        nl.algorithm = "LN_COBYLA";
        optimise_start(s, op, nl, m, n);
      }
    }
  };
  std::vector<std::pair<std::string, Matrix>> cost_starts = {{"lqr", L_lqr}};
  if (problem.spec_gain && !problem.spec_gain->isApprox(L_lqr)) cost_starts.emplace_back("spec gain", *problem.spec_gain);

  switch (options.objective) {
    case DesignObjective::kOutputFeedback:
      throw std::invalid_argument("design_network_gain: output-feedback (L, K) pairs are designed by design_output_feedback");
    case DesignObjective::kLqr: {
      summary.algorithm = "NLopt LD_SLSQP on the exact network LQ cost (adjoint gradient; LN_COBYLA fallback)";
      minimise_cost(summary, cost_starts, cost_problem);
      pick_lowest();
      return finish_optimised("best of " + std::to_string(summary.starts.size()) + " starts: " + summary.winner);
    }
    case DesignObjective::kMinNorm: {
      summary.algorithm = "closed form L = B^+ A";
      internal::add_min_norm_start(summary, out.limits.min_norm);
      return finish(Termination::kConverged,
                    "min ||A - BL||_2 = " + format_number(out.limits.min_norm.spectral_norm) + " (a plant property)");
    }
    case DesignObjective::kNormConstrainedLqr: {
      summary.algorithm = "NLopt LD_SLSQP on the exact network LQ cost (LN_COBYLA fallback)";
      const double norm_bound = 1 - options.delta;
      if (out.limits.min_norm.spectral_norm > norm_bound)
        return finish(Termination::kNoSolution, "infeasible: every gain has ||A - BL||_2 >= " +
                                                    format_number(out.limits.min_norm.spectral_norm) +
                                                    " > 1 - delta = " + format_number(norm_bound));
      OptimizationProblem op = cost_problem;
      internal::add_norm_constraint(op, A, B, norm_bound);
      // The min-norm gain (feasible) and the LQR gain pulled toward it until feasible.
      bool inside = false;
      const Matrix pulled = internal::pull_into_norm_ball(A, B, out.limits.min_norm.L, L_lqr, norm_bound, inside);
      minimise_cost(summary, {{"min-norm", out.limits.min_norm.L},
                              {inside ? "lqr" : "lqr pulled into the norm ball", pulled}}, op);
      pick_lowest();
      return finish_optimised("best of " + std::to_string(summary.starts.size()) + " starts: " + summary.winner);
    }
    case DesignObjective::kMaxLossTolerance:
    case DesignObjective::kMinCostAtLoss:
      break;
  }

  // Both remaining objectives need the network's cheapest gain: the reference of "usable"
  // (max-loss-tolerance) and the first candidate (min-cost-at-loss).
  DesignSummary reference_runs;
  minimise_cost(reference_runs, cost_starts, cost_problem);
  summary.starts = reference_runs.starts;
  pick_lowest();
  if (summary.winner.empty())
    return finish(Termination::kNoSolution, "no gain with a finite LQ cost on this network was found");
  Matrix L_ref;
  double J_ref = kInfinity;
  for (const auto& s : summary.starts)
    if (s.name == summary.winner) {
      L_ref = s.final_gain;
      J_ref = s.final_value;
    }
  for (auto& s : summary.starts) s.name = "network-lqr from " + s.name;
  const std::string ref_name = "network-lqr from " + summary.winner;

  if (options.objective == DesignObjective::kMinCostAtLoss) {
    const double required = *options.p_required;
    summary.algorithm = "NLopt LD_SLSQP (analytic gradients of J and t*; LN_COBYLA fallback)";
    if (bound && required > *bound * (1 + kBoundRelativeSlack))
      return finish(Termination::kNoSolution, "infeasible: p_required = " + format_number(required) +
                                                  " > sup_L t*(L) <= 1/rho(A)^2 = " + format_number(*bound));
    if (critical_of(L_ref) >= required) {
      for (auto& s : summary.starts)
        s.feasible = s.feasible && (s.name == ref_name || critical_of(s.final_gain) >= required);
      summary.winner = ref_name;
      return finish(Termination::kConverged, "the network's cheapest gain already tolerates p_required");
    }
    OptimizationProblem op = cost_problem;
    op.inequality_constraints.push_back([&](const Vector& x, Vector* g) {
      const NetworkCritical c = network_critical_with_gradient(problem, to_gain(x, m, n), g != nullptr);
      if (g) *g = c.gradient.size() > 0 ? Vector(-to_vector(c.gradient)) : Vector::Zero(x.size());
      return required - c.critical;
    });
    op.constraint_names = {"t*(L) >= p_required"};
    summary.starts.clear();
    add_start(summary, "network-lqr", L_ref, J_ref);
    add_start(summary, "lqr", L_lqr, cost_of(L_lqr, nullptr));
    if (const Matrix d = internal::deadbeat_gain(A, B); d.size() > 0) add_start(summary, "deadbeat", d, cost_of(d, nullptr));
    for (std::size_t i = 0; i < summary.starts.size(); ++i) {
      auto& s = summary.starts[i];
      s.feasible = false;  // none meets the requirement yet
      if (options.progress) options.progress(0.5 + 0.5 * static_cast<double>(i) / summary.starts.size());
      nl.algorithm = "LD_SLSQP";
      optimise_start(s, op, nl, m, n);
      nl.algorithm = "LN_COBYLA";
      optimise_start(s, op, nl, m, n);
    }
    pick_lowest();
    return finish_optimised("best of " + std::to_string(summary.starts.size()) + " starts: " + summary.winner);
  }

  // max-loss-tolerance: the usable gains, then Subplex on a barrier, COBYLA with the
  // constraints explicit, and an SLSQP polish on dt*/dL (gain_design.hpp, same stages).
  UsableGainConstraints usable;
  usable.reference = "network-lqr";
  usable.reference_cost = J_ref;
  usable.reference_spectral_radius = spectral_radius(Matrix(A - B * L_ref));
  usable.cost_factor = options.cost_factor;
  usable.margin_defaulted = !options.margin;
  usable.margin = options.margin ? *options.margin : 1 - std::sqrt(usable.reference_spectral_radius);
  const double rho_bound = 1 - usable.margin, cost_bound = usable.cost_factor * J_ref;
  out.constraints = usable;
  summary.algorithm = "NLopt LN_SBPLX (barrier) + LN_COBYLA + LD_SLSQP polish (analytic dt*/dL) on the exact jump system";
  internal::UsableSearch search;
  search.A = A;
  search.B = B;
  search.cost = cost_of;
  search.tolerance = critical_of;
  search.tolerance_with_gradient = [&](const Matrix& L) {
    const NetworkCritical c = network_critical_with_gradient(problem, L, true);
    return std::make_pair(c.critical, c.gradient);
  };
  search.margin = usable.margin;
  search.cost_bound = cost_bound;
  search.limit = bound.value_or(1.0);
  std::vector<std::pair<std::string, Matrix>> gains = {{"network-lqr", L_ref}, {"lqr", L_lqr}};
  if (problem.spec_gain && !problem.spec_gain->isApprox(L_lqr)) gains.emplace_back("spec gain", *problem.spec_gain);
  if (const Matrix d = internal::deadbeat_gain(A, B); d.size() > 0) gains.emplace_back("deadbeat", d);
  gains.emplace_back("min-norm", out.limits.min_norm.L);
  summary.starts.clear();
  internal::add_usable_starts(summary, search, gains);
  internal::run_usable_search(summary, search, nl, [&](double fraction) {
    if (options.progress) options.progress(0.5 + 0.5 * fraction);
  }, *out.constraints);
  if (summary.winner.empty())
    return finish(Termination::kNoSolution, "no start produced a usable gain (rho(A - BL) <= " +
                                                format_number(rho_bound) + ", J <= " + format_number(cost_bound) +
                                                "): relax DesignOptions.margin or DesignOptions.cost_factor");
  return finish_optimised("best usable gain of " + std::to_string(summary.starts.size()) + " starts: " + summary.winner);
}

}  // namespace covop::design
