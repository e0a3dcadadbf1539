#include "covop/design/gain_design.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <complex>
#include <cstdio>
#include <functional>
#include <limits>
#include <stdexcept>

#include "covop/core/errors.hpp"
#include "covop/core/option_error.hpp"
#include "covop/core/linalg.hpp"
#include "covop/design/dare.hpp"
#include "covop/design/nlopt_driver.hpp"
#include "covop/design/tolerances.hpp"
#include "covop/lyapunov/markov.hpp"
#include "covop/lyapunov/operator.hpp"
#include "covop/lyapunov/stability.hpp"
#include "design_internal.hpp"

namespace covop::design {
namespace {

using internal::add_start;
using internal::deadbeat_gain;
using internal::format_number;
using internal::optimise_start;
using internal::to_gain;
using internal::to_vector;
using Clock = std::chrono::steady_clock;
constexpr double kInfinity = std::numeric_limits<double>::infinity();

/// 1/prod|lambda_u(A)|^2 over the eigenvalues with |lambda| >= 1 (1 when there are none).
double single_input_limit(const Matrix& A) {
  double product = 1;
  for (const auto& lambda : eigenvalues(A))
    if (std::abs(lambda) >= 1) product *= std::abs(lambda);
  return std::min(1.0, 1 / (product * product));
}

using internal::kOptimisationAreaTolerance;

/// Everything the result reports about one gain, recomputed by lyapunov/.
void verify_gain(const DesignProblem& problem, const Matrix& L, DesignResult& out) {
  const Matrix G = problem.A - problem.B * L;
  out.L = L;
  out.found = true;
  out.closed_loop_spectral_norm = spectral_norm(G);
  out.closed_loop_spectral_radius = spectral_radius(G);
  if ((problem.loss.model == LossModel::kBernoulli)) {
    out.critical_p_exact = lyapunov::critical_loss_probability(problem.A, G).critical_p;
  } else {
    out.critical_p_exact = markov_critical_p(problem.A, G, problem.loss.q);
    out.markov_region_area = markov_region_area(problem.A, G);
  }
  const LqEvaluation ev = evaluate_lq(problem.A, problem.B, problem.Q, problem.R, problem.W, problem.loss, L);
  out.rho = ev.rho;
  out.lq_cost = ev.cost;
}

}  // namespace

double spectral_norm_with_gradient(const Matrix& A, const Matrix& B, const Matrix& L, Matrix* gradient) {
  const Matrix G = A - B * L;
  const Eigen::BDCSVD<Matrix> svd(G, Eigen::ComputeThinU | Eigen::ComputeThinV);
  if (gradient) *gradient = -B.transpose() * svd.matrixU().col(0) * svd.matrixV().col(0).transpose();
  return svd.singularValues()(0);
}

double spectral_radius_with_gradient(const Matrix& A, const Matrix& B, const Matrix& L, Matrix* gradient) {
  const Matrix G = A - B * L;
  if (!gradient) return spectral_radius(G);
  // |lambda| of the top eigenvalue: d lambda = w^T dG v / (w^T v) (v right, w left
  // eigenvector), dG = -B dL, and d|lambda| = Re(conj(lambda) d lambda) / |lambda|.
  const Eigen::EigenSolver<Matrix> right(G), left(Matrix(G.transpose()));
  Eigen::Index top = 0;
  right.eigenvalues().cwiseAbs().maxCoeff(&top);
  const std::complex<double> lambda = right.eigenvalues()(top);
  Eigen::Index match = 0;
  (left.eigenvalues().array() - lambda).abs().minCoeff(&match);
  const ComplexVector v = right.eigenvectors().col(top), w = left.eigenvectors().col(match);
  const std::complex<double> inner = (w.transpose() * v)(0);
  const double modulus = std::abs(lambda);
  if (std::abs(inner) < kTinyScale || modulus == 0) {
    *gradient = Matrix::Zero(L.rows(), L.cols());
    return modulus;
  }
  const Eigen::MatrixXcd dlambda = -(B.transpose().cast<std::complex<double>>() * w) * v.transpose() / inner;
  *gradient = (std::conj(lambda) * dlambda).real() / modulus;
  return modulus;
}

std::string_view to_string(DesignObjective objective) {
  switch (objective) {
    case DesignObjective::kLqr: return "lqr";
    case DesignObjective::kMinNorm: return "min-norm";
    case DesignObjective::kNormConstrainedLqr: return "norm-constrained-lqr";
    case DesignObjective::kMaxLossTolerance: return "max-loss-tolerance";
    case DesignObjective::kMinCostAtLoss: return "min-cost-at-loss";
    case DesignObjective::kOutputFeedback: return "output-feedback";
  }
  return "?";
}

DesignObjective design_objective_from_string(std::string_view name, const std::string& field) {
  for (auto o : {DesignObjective::kLqr, DesignObjective::kMinNorm, DesignObjective::kNormConstrainedLqr,
                 DesignObjective::kMaxLossTolerance, DesignObjective::kMinCostAtLoss, DesignObjective::kOutputFeedback})
    if (name == to_string(o)) return o;
  throw InputError(field, "expected lqr | min-norm | norm-constrained-lqr | max-loss-tolerance | "
                          "min-cost-at-loss | output-feedback, got '" + std::string(name) + "'");
}

void DesignOptions::validate() const {
  if (!(delta >= 0 && delta < 1)) throw option_error("DesignOptions.delta", "must be in [0, 1)", delta);
  if (p_required && !(*p_required > 0 && *p_required <= 1))
    throw option_error("DesignOptions.p_required", "must be in (0, 1]", *p_required);
  if (objective == DesignObjective::kMinCostAtLoss && !p_required)
    throw option_error("DesignOptions.p_required", "min-cost-at-loss needs the required loss tolerance");
  if (max_evaluations < 1) throw option_error("DesignOptions.max_evaluations", "must be >= 1", max_evaluations);
  if (!(max_seconds > 0)) throw option_error("DesignOptions.max_seconds", "must be > 0", max_seconds);
  if (!(xtol_rel > 0)) throw option_error("DesignOptions.xtol_rel", "must be > 0", xtol_rel);
  if (margin && !(*margin >= 0 && *margin < 1)) throw option_error("DesignOptions.margin", "must be in [0, 1)", *margin);
  if (!(cost_factor >= 1) || !std::isfinite(cost_factor))
    throw option_error("DesignOptions.cost_factor", "must be a finite number >= 1", cost_factor);
}

MinNormGain min_norm_gain(const Matrix& A, const Matrix& B) {
  MinNormGain out;
  const Eigen::CompleteOrthogonalDecomposition<Matrix> cod(B);
  out.L = cod.solve(A).array() + 0.0;  // B^+ A, the minimum-norm least-squares solution (+0.0: no "-0")
  out.spectral_norm = spectral_norm(A - B * out.L);
  out.feasible = out.spectral_norm < 1;
  return out;
}

CriticalProbabilityGradient critical_p_with_gradient(const Matrix& A, const Matrix& B, const Matrix& L) {
  CriticalProbabilityGradient out;
  const Matrix G = A - B * L;
  const double p = lyapunov::critical_loss_probability(A, G).critical_p;
  out.critical_p = p;
  if (!(p > 0 && p < 1)) return out;
  // d rho = <U, dT(V)> / <U, V> from the right and left Perron vectors of T_{p*}
  // (matrix-free above small n: no n(n+1)/2 matrix is formed).
  const lyapunov::PerronPair perron = lyapunov::bernoulli_perron_pair(lyapunov::BernoulliOperator(A, G, p));
  if (!perron.converged || !perron.simple) return out;
  const Matrix& V = perron.right;
  const Matrix& U = perron.left;
  const double inner = (U * V).trace();
  // Unit-norm U, V: a tiny overlap is a (nearly) defective Perron root, where the
  // derivative does not exist.
  if (!(std::abs(inner) > internal::kDefectiveOverlap)) return out;
  const double drho_dp = (U * (A * V * A.transpose() - G * V * G.transpose())).trace() / inner;
  if (std::abs(drho_dp) < kTinyScale) return out;
  const Matrix drho_dL = -2 * (1 - p) * B.transpose() * U * G * V / inner;
  out.gradient = -drho_dL / drho_dp;
  return out;
}

double markov_critical_p(const Matrix& A, const Matrix& closed_loop, double q) {
  if (!(q >= 0 && q <= 1)) throw std::invalid_argument("markov_critical_p: q must be in [0, 1]");
  return lyapunov::markov_critical_probability(A, closed_loop, q).critical_p;
}

namespace {

/// Adaptive Simpson on [a, b] with f(a), f(m), f(b) known (Lyness' correction).
double adaptive_simpson(const std::function<double(double)>& f, double a, double b, double fa, double fm,
                        double fb, double whole, double tolerance, int depth) {
  const double m = 0.5 * (a + b);
  const double lm = 0.5 * (a + m), rm = 0.5 * (m + b);
  const double flm = f(lm), frm = f(rm);
  const double left = (m - a) / 6 * (fa + 4 * flm + fm);
  const double right = (b - m) / 6 * (fm + 4 * frm + fb);
  const double error = left + right - whole;
  if (depth <= 0 || std::abs(error) <= 15 * tolerance) return left + right + error / 15;
  return adaptive_simpson(f, a, m, fa, flm, fm, left, tolerance / 2, depth - 1) +
         adaptive_simpson(f, m, b, fm, frm, fb, right, tolerance / 2, depth - 1);
}

}  // namespace

double markov_region_area(const Matrix& A, const Matrix& closed_loop, double tolerance) {
  if (!(tolerance > 0)) throw std::invalid_argument("markov_region_area: tolerance must be > 0");
  // Below q0 = 1 - 1/rho(A)^2 the OFF mode alone diverges ((1 - q) rho(A)^2 >= 1): p_bar = 0.
  const double rho_A = spectral_radius(A);
  const double q0 = rho_A <= 1 ? 0.0 : 1 - 1 / (rho_A * rho_A);
  const auto p_bar = [&](double q) { return markov_critical_p(A, closed_loop, q); };
  // Four panels to start, so that a narrow rise is not stepped over by the first test.
  double area = 0;
  constexpr int kPanels = 4;
  for (int i = 0; i < kPanels; ++i) {
    const double a = q0 + (1 - q0) * i / kPanels, b = q0 + (1 - q0) * (i + 1) / kPanels;
    const double fa = p_bar(a), fb = p_bar(b), fm = p_bar(0.5 * (a + b));
    area += adaptive_simpson(p_bar, a, b, fa, fm, fb, (b - a) / 6 * (fa + 4 * fm + fb), tolerance / kPanels, 30);
  }
  return area;
}

DesignLimits design_limits(const Matrix& A, const Matrix& B, bool riccati_bracket) {
  DesignLimits out;
  const double rho_A = spectral_radius(A);
  out.critical_p_upper_bound = rho_A <= 1 ? 1.0 : std::min(1.0, 1 / (rho_A * rho_A));
  // Elia's formula assumes (A, B) stabilizable; otherwise no gain stabilizes: sup p* = 0.
  if (B.cols() == 1) out.critical_p_single_input = is_stabilizable(A, B) ? single_input_limit(A) : 0.0;
  if (riccati_bracket) {
    IntermittentLqOptions options;
    options.max_iterations = 200'000;
    out.critical_p_riccati = riccati_critical_probability(A, B, kRiccatiBracketWidth, options);
  }
  out.min_norm = min_norm_gain(A, B);
  return out;
}

DesignResult design_gain(const DesignProblem& problem, const DesignOptions& options) {
  options.validate();
  validate_two_state_loss(problem.loss);
  const auto start = Clock::now();
  const Matrix& A = problem.A;
  const Matrix& B = problem.B;
  const Eigen::Index n = A.rows(), m = B.cols();
  DesignResult out;
  out.objective = options.objective;
  const bool stabilizable = is_stabilizable(A, B);
  out.limits = design_limits(A, B, stabilizable && options.riccati_bracket && m > 1 &&
                                       options.objective == DesignObjective::kMaxLossTolerance);
  DesignSummary& summary = out.summary;
  const auto evaluate_cost = [&](const Matrix& L) {
    return evaluate_lq(A, B, problem.Q, problem.R, problem.W, problem.loss, L);
  };
  const auto finish = [&](Termination termination, std::string message) {
    summary.termination = termination;
    summary.message = std::move(message);
    summary.evaluations = 0;
    for (const auto& s : summary.starts) summary.evaluations += s.evaluations;
    if (!summary.winner.empty()) {
      for (const auto& s : summary.starts)
        if (s.name == summary.winner) {
          summary.result = s.result;
          verify_gain(problem, s.final_gain, out);
        }
    }
    // No printed p* may exceed a printed limit: compare exactly and clamp (with a note)
    // when round-off in the root puts it above (a nearly marginal gain's p* sits at the
    // supremum to ~1e-8).
    if (out.found && (problem.loss.model == LossModel::kBernoulli) && out.critical_p_exact) {
      double bound = out.limits.critical_p_upper_bound;
      if (out.limits.critical_p_single_input) bound = std::min(bound, *out.limits.critical_p_single_input);
      if (out.limits.critical_p_riccati) bound = std::min(bound, out.limits.critical_p_riccati->upper);
      if (*out.critical_p_exact > bound) {
        out.clamp_note = "the computed p* " + format_number(*out.critical_p_exact) + " exceeded the limit " +
                         format_number(bound) + " by " + format_number(*out.critical_p_exact - bound) +
                         " (round-off in the root): clamped to the limit";
        out.critical_p_exact = bound;
      }
      if (out.supremum) {
        out.supremum = std::max(*out.supremum, 0.0);
        out.supremum_fraction = *out.supremum > 0 ? std::min(1.0, *out.critical_p_exact / *out.supremum) : 1.0;
      }
    }
    summary.seconds = std::chrono::duration<double>(Clock::now() - start).count();
    if (options.progress) options.progress(1.0);
    return out;
  };
  // "converged" only when the winner's last optimiser stage stopped on a tolerance; a run
  // that ran out of evaluations or time says so.
  const auto finish_limited = [&](const std::string& message) {
    for (const auto& s : summary.starts) {
      if (s.name != summary.winner) continue;
      const auto last = s.result.rfind(" + ");
      const std::string stage = last == std::string::npos ? s.result : s.result.substr(last + 3);
      if (stage.find("MAXEVAL_REACHED") != std::string::npos || stage.find("MAXTIME_REACHED") != std::string::npos)
        return finish(Termination::kMaxIterations,
                      message + "; the optimiser stopped on its " +
                          (stage.find("MAXTIME") != std::string::npos ? std::string("time limit")
                                                                     : "evaluation limit (DesignOptions.max_evaluations)") +
                          ": the best gain found so far, not a converged optimum");
    }
    return finish(Termination::kConverged, message);
  };
  OptimizationOptions nl;
  nl.max_evaluations = options.max_evaluations;
  nl.max_seconds = options.max_seconds;
  nl.xtol_rel = options.xtol_rel;

  if (!stabilizable && options.objective != DesignObjective::kMinNorm) {
    summary.algorithm = "none";
    return finish(Termination::kNoSolution,
                  "(A, B) is not stabilizable: no gain stabilizes the loop even without losses (sup p* = 0)");
  }
  // The optimal intermittent LQ gain (also a starting point for the others).
  const IntermittentLqResult lq = intermittent_lqr(A, B, problem.Q, problem.R, problem.W, problem.loss);
  const bool cost_defined = lq.summary.converged();
  const auto no_finite_cost = [&] {
    return finish(Termination::kNoSolution,
                  "no gain has a finite LQ cost at the spec's losses (" + lq.summary.message + ")");
  };

  switch (options.objective) {
    case DesignObjective::kOutputFeedback:
      throw std::invalid_argument("design_gain: output-feedback (L, K) pairs are designed by design_output_feedback");
    case DesignObjective::kLqr: {
      summary.algorithm = lq.summary.method_requested + " (" + lq.summary.method_used + ")";
      if (!lq.summary.converged()) return finish(lq.summary.termination, lq.summary.message);
      add_start(summary, "intermittent-lqr", lq.L, lq.cost.value_or(kInfinity));
      summary.starts.back().feasible = true;
      summary.starts.back().result = "closed form: " + lq.summary.brief();
      summary.starts.back().evaluations = lq.summary.iterations;
      summary.winner = "intermittent-lqr";
      return finish(Termination::kConverged, lq.summary.message);
    }
    case DesignObjective::kMinNorm: {
      summary.algorithm = "closed form L = B^+ A";
      internal::add_min_norm_start(summary, out.limits.min_norm);
      return finish(Termination::kConverged,
                    out.limits.min_norm.feasible
                        ? "min ||A - BL||_2 = " + format_number(out.limits.min_norm.spectral_norm) + " < 1: spectral-norm-feasible gains exist"
                        : "min ||A - BL||_2 = " + format_number(out.limits.min_norm.spectral_norm) +
                              " >= 1: no gain has ||A - BL||_2 < 1 (the paper's Theorem 7 cannot apply to any gain)");
    }
    case DesignObjective::kNormConstrainedLqr: {
      summary.algorithm = "NLopt LD_SLSQP (LN_COBYLA fallback)";
      const double bound = 1 - options.delta;
      if (!cost_defined) return no_finite_cost();
      if (out.limits.min_norm.spectral_norm > bound) {
        return finish(Termination::kNoSolution,
                      "infeasible: every gain has ||A - BL||_2 >= " + format_number(out.limits.min_norm.spectral_norm) +
                          " > 1 - delta = " + format_number(bound));
      }
      OptimizationProblem op;
      op.dimension = static_cast<int>(m * n);
      op.objective = [&](const Vector& x, Vector* g) {
        const LqEvaluation ev = internal::evaluate_lq_unchecked(A, B, problem.Q, problem.R, problem.W, problem.loss,
                                                                to_gain(x, m, n), g != nullptr);
        if (!ev.cost) return kInfinity;
        if (g) *g = to_vector(ev.gradient);
        return *ev.cost;
      };
      internal::add_norm_constraint(op, A, B, bound);
      // Starts: the min-norm gain (feasible), and the LQ gain pulled toward it until feasible.
      add_start(summary, "min-norm", out.limits.min_norm.L, evaluate_cost(out.limits.min_norm.L).cost.value_or(kInfinity));
      summary.starts.back().feasible = std::isfinite(summary.starts.back().initial_value);
      if (lq.summary.converged()) {
        bool inside = false;
        const Matrix L0 = internal::pull_into_norm_ball(A, B, out.limits.min_norm.L, lq.L, bound, inside);
        add_start(summary, inside ? "intermittent-lqr" : "intermittent-lqr pulled into the norm ball", L0,
                  evaluate_cost(L0).cost.value_or(kInfinity));
        summary.starts.back().feasible = std::isfinite(summary.starts.back().initial_value);
      }
      for (std::size_t i = 0; i < summary.starts.size(); ++i) {
        auto& s = summary.starts[i];
        if (options.progress) options.progress(static_cast<double>(i) / summary.starts.size());
        nl.algorithm = "LD_SLSQP";
        optimise_start(s, op, nl, m, n);
        if (!s.feasible) {
          nl.algorithm = "LN_COBYLA";
          optimise_start(s, op, nl, m, n);
        }
      }
      break;
    }
    case DesignObjective::kMaxLossTolerance: {
      const bool bernoulli = (problem.loss.model == LossModel::kBernoulli);
      // The reference gain and cost that define "usable" (see the header).
      UsableGainConstraints usable;
      Matrix L_ref;
      LossSpec cost_chain = problem.loss;
      if (lq.summary.converged() && lq.cost) {
        L_ref = lq.L;
        usable.reference = "intermittent-lqr";
      } else {
        L_ref = dlqr(A, B, problem.Q, problem.R).L;
        cost_chain = LossSpec::bernoulli(0);
        usable.reference = "lqr (loss-free cost: the spec's losses leave no finite LQ cost)";
      }
      const LqEvaluation ref_ev = evaluate_lq(A, B, problem.Q, problem.R, problem.W, cost_chain, L_ref);
      if (!ref_ev.cost) return no_finite_cost();
      usable.reference_cost = *ref_ev.cost;
      usable.reference_spectral_radius = spectral_radius(Matrix(A - B * L_ref));
      usable.cost_factor = options.cost_factor;
      usable.margin_defaulted = !options.margin;
      usable.margin = options.margin ? *options.margin : 1 - std::sqrt(usable.reference_spectral_radius);
      const double rho_bound = 1 - usable.margin;
      const double cost_bound = usable.cost_factor * usable.reference_cost;
      out.constraints = usable;

      internal::UsableSearch search;
      search.A = A;
      search.B = B;
      search.cost = [&](const Matrix& L, Matrix* gradient) {
        const LqEvaluation ev = internal::evaluate_lq_unchecked(A, B, problem.Q, problem.R, problem.W, cost_chain, L,
                                                                gradient != nullptr);
        if (gradient && ev.cost) *gradient = ev.gradient;
        return ev.cost.value_or(kInfinity);
      };
      search.tolerance = [&](const Matrix& L) {
        const Matrix G = A - B * L;
        return bernoulli ? lyapunov::critical_loss_probability(A, G).critical_p
                         : markov_region_area(A, G, kOptimisationAreaTolerance);
      };
      if (bernoulli)
        search.tolerance_with_gradient = [&](const Matrix& L) {
          const CriticalProbabilityGradient cg = critical_p_with_gradient(A, B, L);
          return std::make_pair(cg.critical_p, cg.gradient);
        };
      search.margin = usable.margin;
      search.cost_bound = cost_bound;
      summary.algorithm = bernoulli ? "NLopt LN_SBPLX (barrier) + LN_COBYLA + LD_SLSQP polish (analytic gradients)"
                                    : "NLopt LN_SBPLX (barrier) + LN_COBYLA (exact region area)";
      // Starting gains: the reference, the spec's own, nominal LQR, the modified Riccati
      // gain near p_c, deadbeat (one input), the min-norm gain.
      std::vector<std::pair<std::string, Matrix>> gains;
      gains.emplace_back(usable.reference == "intermittent-lqr" ? "intermittent-lqr" : "lqr", L_ref);
      if (problem.spec_gain) gains.emplace_back("spec gain", *problem.spec_gain);
      if (usable.reference == "intermittent-lqr") gains.emplace_back("lqr", dlqr(A, B, problem.Q, problem.R).L);
      {
        double p_near = -1;
        if (out.limits.critical_p_single_input) p_near = 0.999 * *out.limits.critical_p_single_input;
        if (out.limits.critical_p_riccati && out.limits.critical_p_riccati->lower > 0) {
          gains.emplace_back("modified-riccati near p_c", out.limits.critical_p_riccati->gain_at_lower);
        } else if (p_near > 0) {
          const Matrix I = Matrix::Identity(n, n), Im = Matrix::Identity(m, m);
          const auto near = modified_riccati(A, B, I, Im, I, p_near);
          if (near.summary.converged()) gains.emplace_back("modified-riccati near p_c", near.L);
        }
      }
      if (const Matrix d = deadbeat_gain(A, B); d.size() > 0) gains.emplace_back("deadbeat", d);
      gains.emplace_back("min-norm", out.limits.min_norm.L);
      internal::add_usable_starts(summary, search, gains);
      // Markov areas cost ~100 boundary solves each: a smaller budget per start and stage
      // (two stages of 250; 150 stopped the example two-input Markov design short of
      // COBYLA's tolerance at an unchanged optimum).
      if (!bernoulli) nl.max_evaluations = std::min(options.max_evaluations, 250);
      // The value no gain can beat: Elia's supremum (one input), the Riccati bracket's
      // upper end, or 1/rho(A)^2 — which also bounds the Markov area, since p_bar = 0
      // for q < 1 - 1/rho(A)^2 and p_bar <= 1.
      double limit = out.limits.critical_p_upper_bound;
      if (bernoulli && out.limits.critical_p_single_input) limit = *out.limits.critical_p_single_input;
      else if (bernoulli && out.limits.critical_p_riccati) limit = out.limits.critical_p_riccati->upper;
      search.limit = limit;
      internal::run_usable_search(summary, search, nl, options.progress, *out.constraints);
      if (summary.winner.empty())
        return finish(Termination::kNoSolution,
                      "no start produced a usable gain (rho(A - BL) <= " + format_number(rho_bound) +
                          ", J <= " + format_number(cost_bound) + "): relax DesignOptions.margin or DesignOptions.cost_factor");
      out.supremum = limit;
      out.supremum_source = !bernoulli ? "1/rho(A)^2 (bounds the region's area)"
                            : out.limits.critical_p_single_input ? "exact supremum for one input, 1/prod|lambda_u(A)|^2 (Elia 2005)"
                            : out.limits.critical_p_riccati ? "upper end of the modified Riccati p_c bracket"
                                                             : "upper bound 1/rho(A)^2";
      return finish_limited("best usable gain of " + std::to_string(summary.starts.size()) + " starts: " + summary.winner);
    }
    case DesignObjective::kMinCostAtLoss: {
      const double required = *options.p_required;
      const bool bernoulli = (problem.loss.model == LossModel::kBernoulli);
      summary.algorithm = bernoulli ? "NLopt LD_SLSQP (analytic gradients; LN_COBYLA fallback)" : "NLopt LN_COBYLA";
      if (!cost_defined) return no_finite_cost();
      const double limit = out.limits.critical_p_single_input.value_or(out.limits.critical_p_upper_bound);
      // The supremum can be attained (p*(L) = 1/prod|lambda_u|^2 at a finite gain, p* = 1
      // for a Schur plant): only requirements strictly above it are infeasible.
      if (bernoulli && required > limit * (1 + kBoundRelativeSlack)) {
        return finish(Termination::kNoSolution,
                      "infeasible: p_required = " + format_number(required) + " > sup_L p*(L) " +
                          (out.limits.critical_p_single_input ? "= 1/prod|lambda_u|^2 = " : "<= 1/rho(A)^2 = ") +
                          format_number(limit));
      }
      const auto tolerance_of = [&](const Matrix& L) {
        const Matrix G = A - B * L;
        if (spectral_radius(G) >= 1) return 0.0;
        return bernoulli ? lyapunov::critical_loss_probability(A, G).critical_p : markov_critical_p(A, G, problem.loss.q);
      };
      OptimizationProblem op;
      op.dimension = static_cast<int>(m * n);
      op.objective = [&](const Vector& x, Vector* g) {
        const LqEvaluation ev = internal::evaluate_lq_unchecked(A, B, problem.Q, problem.R, problem.W, problem.loss,
                                                                to_gain(x, m, n), g != nullptr);
        if (!ev.cost) return kInfinity;
        if (g) *g = to_vector(ev.gradient);
        return *ev.cost;
      };
      op.inequality_constraints.push_back([&](const Vector& x, Vector* g) {
        const Matrix L = to_gain(x, m, n);
        if (!g) return required - tolerance_of(L);
        if (spectral_radius(Matrix(A - B * L)) >= 1) return kInfinity;
        const CriticalProbabilityGradient cg = critical_p_with_gradient(A, B, L);
        if (cg.gradient.size() == 0) {
          if (cg.critical_p >= 1) { g->setZero(); return required - 1; }
          return kInfinity;
        }
        *g = -to_vector(cg.gradient);
        return required - cg.critical_p;
      });
      op.constraint_names = {"p*(L) >= p_required"};
      const auto add = [&](const std::string& name, const Matrix& L) {
        add_start(summary, name, L, evaluate_cost(L).cost.value_or(kInfinity));
        summary.starts.back().feasible = std::isfinite(summary.starts.back().initial_value) && tolerance_of(L) >= required;
      };
      if (lq.summary.converged()) {
        add("intermittent-lqr", lq.L);
        if (summary.starts.back().feasible) {
          summary.starts.back().result = "closed form: the unconstrained optimum already meets p_required";
          summary.winner = "intermittent-lqr";
          return finish(Termination::kConverged, "the optimal intermittent LQ gain already tolerates p_required");
        }
      }
      const LossSpec at_required = problem.loss.with("p", required);
      const IntermittentLqResult lq_required = intermittent_lqr(A, B, problem.Q, problem.R, problem.W, at_required);
      if (lq_required.summary.converged()) add("intermittent-lqr at p_required", lq_required.L);
      for (std::size_t i = 0; i < summary.starts.size(); ++i) {
        auto& s = summary.starts[i];
        if (options.progress) options.progress(static_cast<double>(i) / summary.starts.size());
        nl.algorithm = bernoulli ? "LD_SLSQP" : "LN_COBYLA";
        optimise_start(s, op, nl, m, n);
        if (bernoulli) {
          nl.algorithm = "LN_COBYLA";
          optimise_start(s, op, nl, m, n);
        }
      }
      break;
    }
  }
  // Minimised objectives (norm-constrained-lqr, min-cost-at-loss): the feasible start
  // with the lowest cost wins.
  double best = kInfinity;
  for (const auto& s : summary.starts)
    if (s.feasible && std::isfinite(s.final_value) && s.final_value < best) {
      best = s.final_value;
      summary.winner = s.name;
    }
  if (summary.winner.empty())
    return finish(Termination::kNoSolution, "no feasible gain with a finite cost was found from " +
                                                std::to_string(summary.starts.size()) + " starts");
  return finish_limited("best of " + std::to_string(summary.starts.size()) + " starts: " + summary.winner);
}

}  // namespace covop::design
