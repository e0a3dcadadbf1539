// max-loss-tolerance's search over usable gains (design_internal.hpp: run_usable_search).
#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include "design_internal.hpp"

#include "covop/core/linalg.hpp"
#include "covop/design/tolerances.hpp"

namespace covop::design::internal {
namespace {

constexpr double kInfinity = std::numeric_limits<double>::infinity();
constexpr double kViolationCap = 1e6;  // COBYLA needs finite constraint values

}  // namespace

double UsableSearch::objective(const Matrix& L) const {
  const double rho_G = spectral_radius(Matrix(A - B * L));
  if (rho_G >= 1) return rho_G * rho_G - 1;
  return -tolerance(L);
}

double UsableSearch::rho_violation(const Matrix& L, Matrix* gradient) const {
  return spectral_radius_with_gradient(A, B, L, gradient) - (1 - margin);
}

double UsableSearch::cost_violation(const Matrix& L, Matrix* gradient) const {
  const double J = cost(L, gradient);
  if (gradient && std::isfinite(J) && gradient->size() > 0) *gradient /= cost_bound;
  return std::isfinite(J) ? std::min(kViolationCap, J / cost_bound - 1) : kViolationCap;
}

bool UsableSearch::usable(const Matrix& L) const {
  return rho_violation(L, nullptr) <= kUsableRhoViolation &&
         cost_violation(L, nullptr) <= kUsableCostViolation;
}

bool UsableSearch::stabilising(const Matrix& L) const { return spectral_radius(Matrix(A - B * L)) < 1; }

void add_usable_starts(DesignSummary& summary, const UsableSearch& search,
                       const std::vector<std::pair<std::string, Matrix>>& gains) {
  for (const auto& [name, L] : gains) {
    const double value = search.objective(L);
    const bool usable = search.usable(L);
    add_start(summary, name, L, -value);
    summary.starts.back().feasible = usable;
    // Internally minimised: final_value holds the minimised value while optimising.
    summary.starts.back().final_value = usable ? value : kInfinity;
  }
}

bool run_usable_search(DesignSummary& summary, const UsableSearch& search, OptimizationOptions nl,
                       const std::function<void(double)>& progress, UsableGainConstraints& constraints) {
  const Eigen::Index m = search.B.cols(), n = search.A.rows();
  const int dimension = static_cast<int>(m * n);
  OptimizationProblem barrier;
  barrier.dimension = dimension;
  barrier.objective = [&](const Vector& x, Vector*) {
    const Matrix L = to_gain(x, m, n);
    const double v = std::max(0.0, search.rho_violation(L, nullptr)) / std::max(search.margin, kMarginFloor) +
                     std::max(0.0, search.cost_violation(L, nullptr));
    return v > 0 ? 1 + v : search.objective(L);
  };
  const auto add_constraints = [&](OptimizationProblem& op) {
    op.inequality_constraints.push_back([&](const Vector& x, Vector* g) {
      Matrix grad;
      const double c = search.rho_violation(to_gain(x, m, n), g ? &grad : nullptr);
      if (g) *g = to_vector(grad);
      return c;
    });
    op.inequality_constraints.push_back([&](const Vector& x, Vector* g) {
      Matrix grad;
      const double c = search.cost_violation(to_gain(x, m, n), g ? &grad : nullptr);
      if (g) *g = grad.size() > 0 ? to_vector(grad) : Vector::Zero(x.size());
      return c;
    });
    op.constraint_names = {"rho(A - BL) <= 1 - margin", "J(L) <= cost_factor * J_ref"};
  };
  OptimizationProblem constrained;
  constrained.dimension = dimension;
  constrained.objective = [&](const Vector& x, Vector*) { return search.objective(to_gain(x, m, n)); };
  add_constraints(constrained);
  // The polish: minus the tolerance with minus its gradient; undefined for a gain that does
  // not stabilise the loss-free loop or where the gradient does not exist, except at a
  // tolerance of 1 (flat there: a zero gradient).
  OptimizationProblem polish;
  polish.dimension = dimension;
  polish.objective = [&](const Vector& x, Vector* g) {
    const Matrix L = to_gain(x, m, n);
    if (!g) return search.objective(L);
    if (!search.stabilising(L)) return kInfinity;
    const auto [tolerance, gradient] = search.tolerance_with_gradient(L);
    if (gradient.size() == 0) {
      if (tolerance >= 1) {
        g->setZero();
        return -1.0;
      }
      return kInfinity;
    }
    *g = -to_vector(gradient);
    return -tolerance;
  };
  add_constraints(polish);

  // Best-first: once a start reaches the limit, the others are not run.
  std::vector<std::size_t> order(summary.starts.size());
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    const auto& sa = summary.starts[a];
    const auto& sb = summary.starts[b];
    if (sa.feasible != sb.feasible) return sa.feasible;
    return sa.initial_value > sb.initial_value;
  });
  bool limit_reached = false;
  const double stages = search.tolerance_with_gradient ? 3 : 2;
  std::size_t done = 0;
  for (const std::size_t index : order) {
    DesignStart& s = summary.starts[index];
    if (progress) progress(static_cast<double>(done) / order.size());
    if (limit_reached) {
      s.result = "not run: another start reached the limit";
      ++done;
      continue;
    }
    int stage = 0;
    const auto run_stage = [&](const OptimizationProblem& op, const char* algorithm) {
      nl.algorithm = algorithm;
      // A start that is not usable yet counts as infeasible: any usable result improves it.
      s.feasible = s.feasible && std::isfinite(s.final_value);
      optimise_start(s, op, nl, m, n);
      ++stage;
      if (progress) progress((done + stage / stages) / order.size());
    };
    run_stage(barrier, "LN_SBPLX");
    // The barrier's values above 0 mark unusable gains: not a result (COBYLA starts again
    // from the initial gain).
    if (s.final_value > 0) {
      s.feasible = false;
      s.final_value = kInfinity;
      s.final_gain = s.initial_gain;
    }
    run_stage(constrained, "LN_COBYLA");
    if (search.tolerance_with_gradient && std::isfinite(s.final_value) && s.final_value < 0 && s.final_value > -1)
      run_stage(polish, "LD_SLSQP");
    limit_reached = std::isfinite(s.final_value) && -s.final_value >= search.limit * (1 - kLimitReachedSlack);
    ++done;
  }
  for (auto& s : summary.starts) {
    // feasible: usable (both constraints) and stabilizing without losses; the value is the
    // objective of the final gain either way (an unusable start keeps its gain).
    s.feasible = search.usable(s.final_gain) && search.stabilising(s.final_gain);
    s.final_value = std::max(0.0, -search.objective(s.final_gain));
    if (s.initial_value < 0) s.initial_value = 0;  // "rho(G)^2 - 1" slope: the tolerance is 0
  }
  summary.winner.clear();
  double best = -kInfinity, best_move = kInfinity;
  for (const auto& s : summary.starts) {
    if (!s.feasible) continue;
    const double move = (s.final_gain - s.initial_gain).norm();
    const bool tie = std::abs(s.final_value - best) <= kObjectiveTie * std::max(1.0, std::abs(best));
    if ((!tie && s.final_value > best) || (tie && move < best_move)) {
      best = std::max(best, s.final_value);
      best_move = move;
      summary.winner = s.name;
    }
  }
  for (const auto& s : summary.starts)
    if (s.name == summary.winner) {
      const double rho_bound = 1 - search.margin;
      constraints.margin_active =
          std::abs(spectral_radius(Matrix(search.A - search.B * s.final_gain)) - rho_bound) <=
          kActiveConstraint * rho_bound;
      constraints.cost_active =
          std::abs(search.cost(s.final_gain, nullptr) - search.cost_bound) <=
          kActiveConstraint * search.cost_bound;
    }
  return !summary.winner.empty();
}

}  // namespace covop::design::internal
