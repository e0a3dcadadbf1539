// `covop design SPEC --objective lqr|min-norm|norm-constrained-lqr|max-loss-tolerance|
//                    min-cost-at-loss|output-feedback [--delta D] [--p-required P] [--p P] [--q Q]
//                    [--margin M] [--cost-factor K] [--max-evaluations N] [--quiet]
//                    [--json] [--write-spec FILE]`
// Designs a gain, re-verifies it with the exact analysis, and reports the theoretical
// limits beside it. --write-spec writes the spec with "gain": {"L": ...} (nothing is
// written when no gain is found; the command still exits 0 and says so). output-feedback
// designs the pair (L, K) of a loop with an estimator section and writes it as gain.L and a
// fixed-gain estimator.
#include <algorithm>
#include <cmath>
#include <limits>
#include <filesystem>
#include <functional>
#include <iostream>
#include <fstream>
#include <sstream>
#include <variant>

#include "cli_common.hpp"
#include "design.hpp"
#include "commands.hpp"
#include "covop/core/errors.hpp"
#include "covop/core/json_io.hpp"
#include "covop/core/linalg.hpp"
#include "covop/design/loop.hpp"
#include "covop/design/gain_design.hpp"
#include "covop/design/lqg.hpp"
#include "covop/design/network_design.hpp"
#include "covop/design/output_feedback_design.hpp"
#include "progress.hpp"

namespace covop::app {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;


/// How fast A - BL recovers after losses, as a time constant, and whether that is slow
/// enough to call the gain nearly marginal. Steps: tau = -1/ln rho(A - BL) (e-folding
/// time of the slowest closed-loop mode). The reference is the open loop's own time scale
/// 1/|ln rho(A)| (the fastest unstable mode's e-folding time when rho(A) > 1): nearly
/// marginal when tau exceeds kRelativeSlowness times it, or kAbsoluteSteps steps in any
/// case (1 - rho < 1e-6: round-off in the second-moment operator starts to matter). A
/// 100 Hz cart-pole's LQR loop (rho = 0.99325, tau = 148 steps, open-loop 21.5 steps) is
/// not; a gain with rho = 1 - 2e-9 is.
struct Recovery {
  double time_constant_steps = 0;             ///< +inf when rho(A - BL) >= 1
  std::optional<double> open_loop_time_constant_steps;  ///< none when rho(A) = 1
  bool nearly_marginal = false;
  std::string reason;
};
constexpr double kRelativeSlowness = 100;
constexpr double kAbsoluteSteps = 1e6;

Recovery recovery_of(double rho_closed, double rho_open) {
  Recovery r;
  r.time_constant_steps = rho_closed >= 1 ? std::numeric_limits<double>::infinity()
                          : rho_closed == 0 ? 0.0
                                            : -1 / std::log(rho_closed);
  if (rho_open > 0 && rho_open != 1) r.open_loop_time_constant_steps = 1 / std::abs(std::log(rho_open));
  if (rho_closed >= 1) {
    r.nearly_marginal = true;
    r.reason = "rho(A - BL) >= 1: the loop does not recover at all";
  } else if (r.time_constant_steps > kAbsoluteSteps) {
    r.nearly_marginal = true;
    r.reason = "recovery time constant above " + format_number(kAbsoluteSteps) + " steps";
  } else if (r.open_loop_time_constant_steps &&
             r.time_constant_steps > kRelativeSlowness * *r.open_loop_time_constant_steps) {
    r.nearly_marginal = true;
    r.reason = "recovery more than " + format_number(kRelativeSlowness) + " times slower than the open loop's " +
               (rho_open > 1 ? "unstable" : "own") + " time constant";
  }
  return r;
}

/// "142 steps = 1.42 s" (seconds only when the spec gives plant.dt).
std::string steps_text(double steps, double dt) {
  if (!std::isfinite(steps)) return "infinite";
  std::string t = format_number(steps, 4) + " steps";
  if (dt > 0) t += " = " + format_number(steps * dt, 4) + " s";
  return t;
}

json optional_number(const std::optional<double>& v) { return v && std::isfinite(*v) ? json(*v) : json(nullptr); }
/// Never NaN or Inf in the output: an undefined objective value (an unstable gain) is null.
json finite_or_null(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

json result_to_json(const design::DesignResult& r, const SpecFile& file, const std::string& weights_source,
                    const LossSpec& loss, const std::optional<std::string>& written,
                    const std::optional<std::string>& along) {
  const bool network = file.spec.network.has_value();
  const Matrix& plant_A = file.spec.plant.A;
  const double dt = file.spec.plant.dt;
  json out = provenance(file, "design");
  out["objective"] = std::string(design::to_string(r.objective));
  out["found"] = r.found;
  out["gain"] = {{"L", r.found ? matrix_to_json(r.L) : json(nullptr)}};
  out["critical_p_exact"] = optional_number(r.found ? r.critical_p_exact : std::nullopt);
  out["markov_region_area"] = optional_number(r.found ? r.markov_region_area : std::nullopt);
  out["closed_loop_spectral_norm"] = r.found ? json(r.closed_loop_spectral_norm) : json(nullptr);
  out["rho"] = r.found ? json(r.rho) : json(nullptr);
  // Loss-tolerant gains are often nearly marginal: say how close A - BL is to the unit circle.
  out["closed_loop_spectral_radius"] = r.found ? json(r.closed_loop_spectral_radius) : json(nullptr);
  if (r.found) {
    const Recovery rec = recovery_of(r.closed_loop_spectral_radius, spectral_radius(plant_A));
    const auto seconds = [&](const std::optional<double>& steps) {
      return steps && std::isfinite(*steps) && dt > 0 ? json(*steps * dt) : json(nullptr);
    };
    out["recovery"] = {
        {"time_constant_steps", finite_or_null(rec.time_constant_steps)},
        {"time_constant_seconds", seconds(rec.time_constant_steps)},
        {"open_loop_time_constant_steps", optional_number(rec.open_loop_time_constant_steps)},
        {"open_loop_time_constant_seconds", seconds(rec.open_loop_time_constant_steps)},
        {"nearly_marginal", rec.nearly_marginal},
        {"reason", rec.nearly_marginal ? json(rec.reason) : json(nullptr)}};
  } else {
    out["recovery"] = nullptr;
  }
  if (r.constraints) {
    const auto& c = *r.constraints;
    out["constraints"] = {{"margin", c.margin},
                          {"margin_defaulted", c.margin_defaulted},
                          {"spectral_radius_bound", 1 - c.margin},
                          {"cost_factor", c.cost_factor},
                          {"reference", c.reference},
                          {"reference_cost", c.reference_cost},
                          {"reference_spectral_radius", c.reference_spectral_radius},
                          {"cost_bound", finite_or_null(c.cost_factor * c.reference_cost)},  // null: unbounded
                          {"margin_active", c.margin_active},
                          {"cost_active", c.cost_active}};
  } else {
    out["constraints"] = nullptr;
  }
  out["supremum"] = r.supremum ? json{{"value", *r.supremum}, {"source", r.supremum_source}, {"attained", false}}
                               : json(nullptr);
  out["supremum_fraction"] = optional_number(r.supremum_fraction);
  out["clamped"] = r.clamp_note ? json(*r.clamp_note) : json(nullptr);
  out["spectral_norm_feasible"] = r.limits.min_norm.feasible;
  out["min_spectral_norm"] = r.limits.min_norm.spectral_norm;
  out["lq_cost"] = optional_number(r.found ? r.lq_cost : std::nullopt);
  if (network) {
    out["loss"] = nullptr;
    out["network"] = {{"along", along ? json(*along) : json(nullptr)},
                      {"critical", optional_number(r.found ? r.critical_p_exact : std::nullopt)},
                      {"operator_spectral_radius", r.found ? json(r.rho) : json(nullptr)},
                      {"lq_cost", optional_number(r.found ? r.lq_cost : std::nullopt)}};
  } else {
    out["loss"] = loss_to_json(loss);
    out["network"] = nullptr;
  }
  out["weights_source"] = weights_source;
  json limits = {{"critical_p_upper_bound", r.limits.critical_p_upper_bound},
                 {"critical_p_single_input", optional_number(r.limits.critical_p_single_input)}};
  if (r.limits.critical_p_riccati) {
    const auto& c = *r.limits.critical_p_riccati;
    limits["critical_p_riccati"] = {{"lower", c.lower}, {"upper", c.upper},
                                    {"termination", std::string(to_string(c.summary.termination))}};
  } else {
    limits["critical_p_riccati"] = nullptr;
  }
  // Markov: the region's area is at most 1/rho(A)^2 (no q <= 1 - 1/rho(A)^2 is stable).
  limits["markov_region_area_upper_bound"] =
      (loss.model == LossModel::kBernoulli) ? json(nullptr) : json(r.limits.critical_p_upper_bound);
  out["limits"] = limits;
  json starts = json::array();
  for (const auto& s : r.summary.starts)
    starts.push_back(json{{"name", s.name},
                      {"initial_gain", matrix_to_json(s.initial_gain)},
                      {"initial_value", finite_or_null(s.initial_value)},
                      {"final_gain", matrix_to_json(s.final_gain)},
                      {"final_value", finite_or_null(s.final_value)},
                      {"feasible", s.feasible},
                      {"result", s.result},
                      {"evaluations", s.evaluations}});
  out["summary"] = {{"algorithm", r.summary.algorithm},
                    {"result", r.summary.result},
                    {"termination", std::string(to_string(r.summary.termination))},
                    {"message", r.summary.message},
                    {"evaluations", r.summary.evaluations},
                    {"seconds", r.summary.seconds},
                    {"starts_tried", r.summary.starts.size()},
                    {"winner", r.summary.winner.empty() ? json(nullptr) : json(r.summary.winner)},
                    {"starts", starts}};
  out["provenance"] = {{"critical_p_exact", network ? "exact: the critical value along network.along (jump system's pencil, checked on rho)"
                                                    : "exact: rho(T_p(L)) = 1 crossing (Bernoulli) / Markov boundary at the spec's q"},
                       {"markov_region_area", "exact boundary p_bar(q), adaptive Simpson quadrature in q (absolute tolerance 1e-7)"},
                       {"lq_cost", network ? "exact: average cost per step of the jump system, lim E[x'Qx + u'Ru] with the applied u"
                                           : "exact: average cost per step, coupled Lyapunov equations"},
                       {"limits.critical_p_upper_bound", "exact bound 1/rho(A)^2"},
                       {"limits.critical_p_single_input", "exact supremum for one input (Elia 2005)"},
                       {"limits.critical_p_riccati", "exact supremum, bracketed by modified Riccati bisection"},
                       {"spectral_norm_feasible", "exact: min_L ||A - BL||_2 = ||(I - BB^+)A||_2 < 1"}};
  out["spec_written"] = written ? json(*written) : json(nullptr);
  return out;
}

std::string report(const design::DesignResult& r, const std::string& weights_source, const LossSpec& loss,
                   const std::optional<std::string>& written, const Plant& plant,
                   const std::optional<std::string>& along, bool network) {
  std::ostringstream s;
  s << "objective        " << design::to_string(r.objective) << "\n";
  if (network)
    s << "losses           network (the exact jump system)" << (along ? "; critical value along " + *along : "")
      << "; LQ weights: " << weights_source << "\n";
  else
    s << "losses           " << ((loss.model == LossModel::kBernoulli) ? "bernoulli p = " + format_number(loss.p)
                                                : "markov p = " + format_number(loss.p) + ", q = " + format_number(loss.q))
      << "; LQ weights: " << weights_source << "\n";
  if (r.found) {
    s << "gain L           " << format_matrix(r.L) << "\n";
    if (r.critical_p_exact) {
      s << (network ? "t* (exact)       " : (loss.model == LossModel::kBernoulli) ? "p* (exact)       " : "p_bar(q) (exact) ")
        << format_number(*r.critical_p_exact);
      if (r.supremum_fraction && r.supremum)
        s << " = " << format_number(100 * *r.supremum_fraction, 4) << " % of the limit " << (network ? "sup t*" : "sup p*") << " = "
          << format_number(*r.supremum) << " (" << r.supremum_source << "; a limit, approached, not a result)";
      s << "\n";
    }
    if (r.clamp_note) s << "note             " << *r.clamp_note << "\n";
    if (r.markov_region_area) s << "region area      " << format_number(*r.markov_region_area) << " (exact boundary, quadrature)\n";
    s << "||A - BL||_2     " << format_number(r.closed_loop_spectral_norm) << "\n";
    const Recovery rec = recovery_of(r.closed_loop_spectral_radius, spectral_radius(plant.A));
    s << "rho(A - BL)      " << format_number(r.closed_loop_spectral_radius) << "; recovery time constant "
      << steps_text(rec.time_constant_steps, plant.dt);
    if (rec.open_loop_time_constant_steps)
      s << " (open loop " << (spectral_radius(plant.A) > 1 ? "unstable " : "") << "time constant "
        << steps_text(*rec.open_loop_time_constant_steps, plant.dt) << ")";
    s << "\n";
    if (rec.nearly_marginal) s << "warning          nearly marginal: " << rec.reason << "; slow recovery after losses\n";
    if (r.constraints) {
      const auto& c = *r.constraints;
      s << "usable gain      rho(A - BL) <= 1 - margin = " << format_number(1 - c.margin)
        << (c.margin_defaulted ? " (default: 1 - sqrt(rho) of the reference gain)" : "")
        << (c.margin_active ? " [active]" : "") << "; LQ cost <= " << format_number(c.cost_factor) << " x "
        << format_number(c.reference_cost) << " (" << c.reference << ") = "
        << (std::isfinite(c.cost_factor * c.reference_cost) ? format_number(c.cost_factor * c.reference_cost)
                                                            : std::string("unbounded"))
        << (c.cost_active ? " [active]" : "") << "\n";
    }
    s << "rho(T) at spec   " << format_number(r.rho) << "\n";
    s << "LQ cost          " << (r.lq_cost ? format_number(*r.lq_cost) : std::string("infinite (not mean-square stable)")) << "\n";
  } else {
    s << "gain             none: " << r.summary.message << "\n";
  }
  if (network) {
    s << "limits           of the paper's loop (sensor link, zero input), for reference: ";
  } else if (!(loss.model == LossModel::kBernoulli)) {
    // Markov losses: the OFF block (1 - q) A (x) A of the mode-coupled operator alone must be
    // stable, so no q <= 1 - 1/rho(A)^2 is, and the region's area is at most 1/rho(A)^2. The
    // Bernoulli limits below bound the Bernoulli p*, not p_bar(q).
    s << "limits           Markov: region area <= 1/rho(A)^2 = " << format_number(r.limits.critical_p_upper_bound)
      << " (no q <= 1 - 1/rho(A)^2 is stable); under Bernoulli losses: ";
  } else {
    s << "limits           ";
  }
  s << "sup p* <= 1/rho(A)^2 = " << format_number(r.limits.critical_p_upper_bound);
  if (r.limits.critical_p_single_input) s << "; one input: sup p* = 1/prod|lambda_u|^2 = " << format_number(*r.limits.critical_p_single_input);
  if (r.limits.critical_p_riccati)
    s << "; modified Riccati p_c in [" << format_number(r.limits.critical_p_riccati->lower) << ", "
      << format_number(r.limits.critical_p_riccati->upper) << "]";
  s << "\n";
  s << "spectral norm    min ||A - BL||_2 = " << format_number(r.limits.min_norm.spectral_norm)
    << (r.limits.min_norm.feasible ? " < 1: spectral-norm-feasible gains exist\n"
                                   : " >= 1: no gain has ||A - BL||_2 < 1 (Theorem 7 applies to none)\n");
  s << "optimiser        " << r.summary.algorithm << "; " << to_string(r.summary.termination) << ": " << r.summary.message
    << "; " << r.summary.evaluations << " evaluations, " << format_number(r.summary.seconds, 3) << " s\n";
  for (const auto& st : r.summary.starts)
    s << "  start " << (st.name == r.summary.winner ? "* " : "  ") << st.name << ": " << format_number(st.initial_value, 10)
      << " -> " << format_number(st.final_value, 10) << (st.feasible ? "" : " (infeasible)") << "  [" << st.result << "]\n";
  if (written) s << "spec written     " << *written << "\n";
  return s.str();
}

/// --write-spec: the spec file's document (read again, comments allowed) with `set`'s
/// changes and the description noting `how`, checked by parse_spec (covop never writes a
/// spec it would refuse), then written whole.
void write_designed_spec(const SpecFile& file, const std::string& target, const std::string& how,
                         const std::function<void(json&)>& set) {
  json document = parse_json_document(read_document_file(file.path, "spec"), "spec");
  set(document);
  const std::string description = document.value("description", std::string());
  document["description"] = description + (description.empty() ? "" : " ") + "[" + how + "]";
  (void)parse_spec(document);
  write_output(target, document.dump(2) + "\n");
}

json pair_to_json(const design::OutputFeedbackPair& pair) {
  return {{"L", matrix_to_json(pair.L)},
          {"K", matrix_to_json(pair.K)},
          {"operator_spectral_radius", finite_or_null(pair.rho)},
          {"mean_square_stable", pair.rho < 1},
          {"lq_cost", optional_number(pair.cost)},
          {"critical", optional_number(pair.critical)},
          {"critical_certified", pair.critical ? json(pair.critical_certified) : json(nullptr)}};
}

std::string pair_text(const design::OutputFeedbackPair& pair) {
  std::ostringstream s;
  s << "L = " << format_matrix(pair.L) << ", K = " << format_matrix(pair.K) << "\n      rho = "
    << format_number(pair.rho) << ", LQ cost " << (pair.cost ? format_number(*pair.cost) : std::string("undefined (rho >= 1)"));
  if (pair.critical) s << ", critical value " << format_number(*pair.critical) << (pair.critical_certified ? "" : " (uncertified)");
  return s.str();
}

/// --objective output-feedback: a fixed-gain (L, K) pair on the exact jump system, against
/// the separated design (design/output_feedback_design.hpp).
void run_output_feedback(const DesignCommandOptions& o, const GlobalOptions& global, const SpecFile& file,
                         json* capture) {
  const Spec& spec = file.spec;
  if (!spec.estimator)
    throw InputError("--objective", "output-feedback designs the estimator's K with the controller's L: the spec needs "
                                    "plant.C and an estimator section (\"estimator\": {\"type\": \"kalman\"} or fixed-gain)");
  const design::Loop loop = design::resolve_loop(spec);
  if (loop.n() > design::kMaxDesignStates)
    throw InputError("plant.A", "gain design supports n <= " + std::to_string(design::kMaxDesignStates) + " states");
  design::OutputFeedbackDesignProblem problem;
  problem.A = loop.plant.A;
  problem.B = loop.plant.B;
  problem.C = loop.plant.C;
  problem.W = loop.plant.W;
  problem.V = loop.plant.V;
  problem.Q = loop.cost.Q;
  problem.R = loop.cost.R;
  problem.network = loop.network;
  problem.max_evaluations = o.max_evaluations;
  const std::vector<std::string> paths = loop.parameter_paths();
  if (o.along) {
    loop.family(*o.along, "--along");  // validates the path, naming the allowed ones
    problem.along = *o.along;
  } else if (!paths.empty()) {
    problem.along = paths.front();
    for (const std::string& path : paths)
      if (loop.network.value(path) != 0.0) {
        problem.along = path;
        break;
      }
  }
  if (o.p_required) {
    if (!(*o.p_required > 0 && *o.p_required <= 1))
      throw InputError("--p-required", "must be in (0, 1], got " + format_number(*o.p_required));
    if (problem.along.empty()) throw InputError("--along", "--p-required needs a loss parameter path, and the links have none");
    problem.required = *o.p_required;
  }
  if (o.max_evaluations < 1) throw InputError("--max-evaluations", "must be >= 1");
  if (loop.feedback) {
    problem.spec_L = loop.gain.L;
    problem.spec_K = loop.feedback->K;
  }
  design::OutputFeedbackDesign result;
  try {
    result = design::design_output_feedback(problem);
  } catch (const std::invalid_argument& error) {
    throw InputError("plant", error.what());
  }
  const design::LoopLqg lqg = design::separated_lqg(loop);

  std::optional<std::string> written;
  if (o.write_spec && result.found) {
    write_designed_spec(file, *o.write_spec, "gain and estimator: covop design --objective output-feedback",
                        [&](json& document) {
                          document["gain"] = {{"L", matrix_to_json(result.designed.L)}};
                          document["estimator"] = {{"type", "fixed-gain"},
                                                   {"K", matrix_to_json(result.designed.K)}};
                        });
    written = *o.write_spec;
  } else if (o.write_spec) {
    std::cerr << "covop design: no pair found; " << *o.write_spec << " not written\n";
  }

  if (global.json || capture) {
    json out = provenance(file, "design");
    out["objective"] = "output-feedback";
    out["found"] = result.found;
    out["along"] = problem.along.empty() ? json(nullptr) : json(problem.along);
    out["p_required"] = optional_number(problem.required);
    out["acknowledged"] = loop.network.acknowledged;
    out["separated"] = pair_to_json(result.separated);
    out["separated"]["L_source"] = result.separated_L_source;
    out["separated"]["K_source"] = "steady-state Kalman gain (no losses)";
    out["designed"] = result.found ? pair_to_json(result.designed) : json(nullptr);
    out["improvement"] = optional_number(result.improvement);
    out["separated_lqg"] = lqg.result ? json{{"applies", true},
                                             {"verdict", std::string(design::to_string(lqg.result->verdict))},
                                             {"cost_lower", optional_number(lqg.result->cost_lower)},
                                             {"cost_upper", optional_number(lqg.result->cost_upper)},
                                             {"L", lqg.result->control.summary.converged()
                                                       ? matrix_to_json(lqg.result->control.L) : json(nullptr)}}
                                      : json{{"applies", false}, {"reason", lqg.reason}};
    out["weights_source"] = loop.cost_source;
    out["starts"] = result.starts;
    out["warnings"] = result.warnings;
    out["summary"] = {{"algorithm", result.summary.method_used},
                      {"termination", std::string(to_string(result.summary.termination))},
                      {"message", result.summary.message},
                      {"evaluations", result.summary.iterations >= 0 ? json(result.summary.iterations) : json(nullptr)},
                      {"seconds", result.summary.seconds >= 0 ? json(result.summary.seconds) : json(nullptr)}};
    out["provenance"] = {
        {"separated.lq_cost", "exact: the jump system's average cost of (L, K) with the applied u and v included"},
        {"designed.lq_cost", "exact: the same, at the designed pair"},
        {"designed.critical", "exact: the critical value along `along` (jump system's pencil, checked on rho)"},
        {"separated_lqg.cost_lower", "exact bound of the time-varying Kalman filter's LQG cost (acknowledged links)"},
        {"separated_lqg.cost_upper", "exact bound of the time-varying Kalman filter's LQG cost (acknowledged links)"}};
    out["spec_written"] = written ? json(*written) : json(nullptr);
    if (capture) *capture = std::move(out);
    else write_output(std::nullopt, out.dump(2) + "\n");
    return;
  }
  std::ostringstream s;
  s << "objective        output-feedback (a fixed-gain (L, K) pair on the exact jump system, "
    << (loop.network.acknowledged ? "acknowledged" : "not acknowledged: UDP-like") << ")\n"
    << "separated        " << pair_text(result.separated) << "\n      (L: " << result.separated_L_source
    << "; K: the steady-state Kalman gain)\n";
  if (result.found) s << "designed         " << pair_text(result.designed) << "\n";
  else s << "designed         none found\n";
  if (result.improvement) s << "improvement      " << format_number(100 * *result.improvement, 4) << " % lower cost than the separated pair\n";
  if (lqg.result && (lqg.result->cost_lower || lqg.result->cost_upper))
    s << "time-varying LQG cost in [" << (lqg.result->cost_lower ? format_number(*lqg.result->cost_lower) : std::string("-"))
      << ", " << (lqg.result->cost_upper ? format_number(*lqg.result->cost_upper) : std::string("-"))
      << "] (separation, the intermittent Kalman filter: bounds)\n";
  if (!problem.along.empty()) s << "critical values  along " << problem.along << "\n";
  s << "weights          " << loop.cost_source << "\n";
  for (const std::string& start : result.starts) s << "start            " << start << "\n";
  for (const std::string& warning : result.warnings) s << "warning: " << warning << "\n";
  if (written) s << "spec written to " << *written << "\n";
  write_output(std::nullopt, s.str());
}

void run(const DesignCommandOptions& o, const GlobalOptions& global, std::optional<SpecFile> given = std::nullopt,
         json* capture = nullptr) {
  const auto objective = design::design_objective_from_string(o.objective, "--objective");
  if (o.write_spec) {
    const fs::path target(*o.write_spec);
    if (target.has_parent_path() && !fs::is_directory(target.parent_path()))
      throw InputError("--write-spec", "folder '" + target.parent_path().string() + "' does not exist");
    if (fs::is_directory(target)) throw InputError("--write-spec", "'" + target.string() + "' is a folder");
    check_output_file(*o.write_spec, "--write-spec");
  }
  const SpecFile file = given ? std::move(*given) : load_spec_with_overrides(o.spec, o.overrides);
  const Spec& spec = file.spec;
  const Plant& plant = spec.plant;
  if (objective == design::DesignObjective::kOutputFeedback) return run_output_feedback(o, global, file, capture);
  if (spec.estimator)
    throw InputError("estimator", "the state-feedback objectives design u = -L x; a loop with an estimator section "
                                  "is designed by --objective output-feedback (a fixed-gain (L, K) pair)");
  const design::Loop loop = design::resolve_loop(spec);
  const design::ResolvedGain& resolved = loop.gain;

  design::DesignProblem problem;
  problem.A = plant.A;
  problem.B = plant.B;
  problem.W = plant.W;
  const auto n = plant.A.rows();
  // The loop's cost weights: the spec's cost, else gain.lqr's, else identities.
  problem.Q = loop.cost.Q;
  problem.R = loop.cost.R;
  const std::string weights_source = loop.cost_source == "cost" ? "the spec's cost Q and R"
                                     : loop.cost_source == "identity"
                                         ? "identities (the spec gives L, not LQR weights)"
                                     : spec.gain.defaulted ? "identities (the spec has no gain)"
                                                           : "the spec's gain.lqr Q and R";
  if (n > design::kMaxDesignStates)
    throw InputError("plant.A", "gain design supports n <= " + std::to_string(design::kMaxDesignStates) + " states");
  if (o.along && !spec.network)
    throw InputError("--along", "applies to specs with a network section (a loss parameter path)");
  std::optional<design::NetworkDesignProblem> network_problem;
  std::optional<std::string> along;
  if (spec.network) {
    design::NetworkDesignProblem& np = network_problem.emplace();
    np.A = plant.A;
    np.B = plant.B;
    np.W = plant.W;
    np.Q = problem.Q;
    np.R = problem.R;
    np.network = loop.network;
    np.spec_gain = resolved.L;
    const std::vector<std::string> paths = loop.parameter_paths();
    if (o.along) {
      loop.family(*o.along, "--along");  // validates the path, naming the allowed ones
      along = *o.along;
    } else if (!paths.empty()) {
      // The first parameter that is not 0 (a link that loses packets, say), else the first.
      along = paths.front();
      for (const std::string& path : paths)
        if (loop.network.value(path) != 0.0) {
          along = path;
          break;
        }
    }
    if (!along && (objective == design::DesignObjective::kMaxLossTolerance ||
                   objective == design::DesignObjective::kMinCostAtLoss))
      throw InputError("--along", std::string(design::to_string(objective)) +
                                      " needs a loss parameter path, and the spec's links have none (chain models)");
    np.along = along.value_or("");
  } else {
    problem.loss = spec.loss.value_or(LossSpec::bernoulli(0));
    if (problem.loss.model == LossModel::kMarkov && !(problem.loss.p + problem.loss.q > 0))
      throw InputError("loss", "p + q must be > 0 for gain design (a chain that never moves has no average cost)");
  }
  problem.spec_gain = resolved.L;

  design::DesignOptions options;
  options.objective = objective;
  options.delta = o.delta;
  options.p_required = o.p_required;
  options.max_evaluations = o.max_evaluations;
  options.margin = o.margin;
  options.cost_factor = o.cost_factor;
  options.validate();
  // A progress bar on a terminal's stderr (never in JSON or piped output).
  design::DesignResult result;
  {
    ProgressBar bar(o.quiet || global.json);  // erased before the report is printed
    options.progress = [&bar, &o](double fraction) {
      bar.update(fraction);
      if (o.progress) o.progress(fraction);
    };
    result = network_problem ? design::design_network_gain(*network_problem, options)
                             : design::design_gain(problem, options);
    options.progress = nullptr;
  }

  std::optional<std::string> written;
  if (o.write_spec && result.found) {
    write_designed_spec(file, *o.write_spec, "gain: covop design --objective " + o.objective, [&](json& document) {
      document["gain"] = {{"L", matrix_to_json(result.L)}};
      // The gain was designed for the losses after --p/--q: the written spec carries them.
      if (!spec.network && (o.overrides.p || o.overrides.q)) document["loss"] = loss_to_json(*spec.loss);
    });
    written = *o.write_spec;
  } else if (o.write_spec) {
    std::cerr << "covop design: no gain found; " << *o.write_spec << " not written\n";
  }
  if (capture)
    *capture = result_to_json(result, file, weights_source, problem.loss, written, along);
  else if (global.json)
    write_output(std::nullopt, result_to_json(result, file, weights_source, problem.loss, written, along).dump(2) + "\n");
  else
    write_output(std::nullopt, report(result, weights_source, problem.loss, written, plant, along, spec.network.has_value()));
}

}  // namespace

json design_document(const DesignCommandOptions& options, SpecFile file) {
  DesignCommandOptions o = options;
  o.quiet = true;
  o.write_spec.reset();
  GlobalOptions global;
  global.json = true;
  json out;
  run(o, global, std::move(file), &out);
  return out;
}

void register_design(CLI::App& app, GlobalOptions& global) {
  auto o = std::make_shared<DesignCommandOptions>();
  auto* cmd = app.add_subcommand("design", "design a gain: LQ under losses, smallest spectral norm, the paper's "
                                           "norm-constrained LQR, the most loss-tolerant gain, or the cheapest at a "
                                           "required loss tolerance");
  cmd->add_option("spec", o->spec, "spec file (JSON)")->required();
  cmd->add_option("--objective", o->objective,
                  "lqr | min-norm | norm-constrained-lqr | max-loss-tolerance | min-cost-at-loss | output-feedback (default lqr)");
  cmd->add_option("--delta", o->delta, "norm-constrained-lqr: ||A - BL||_2 <= 1 - delta (default 0.01)");
  cmd->add_option("--p-required", o->p_required, "min-cost-at-loss: required exact p*(L); output-feedback: required t*(L, K)");
  cmd->add_option("--p", o->overrides.p, "override the spec's loss probability p");
  cmd->add_option("--q", o->overrides.q, "override the Markov q");
  cmd->add_option("--max-evaluations", o->max_evaluations, "NLopt evaluations per start and stage (default 4000)");
  cmd->add_option("--margin", o->margin,
                  "max-loss-tolerance: rho(A - BL) <= 1 - margin (default 1 - sqrt(rho(A - B L_ref)), L_ref the "
                  "optimal intermittent LQ gain)");
  cmd->add_option("--cost-factor", o->cost_factor,
                  "max-loss-tolerance: LQ cost <= factor x the optimal intermittent LQ cost (default 10)");
  cmd->add_option("--along", o->along,
                  "network specs: the loss parameter path of t* for max-loss-tolerance and min-cost-at-loss "
                  "(network.actuator.loss.p, ...; default the spec's first path whose value is not 0, else its first)");
  cmd->add_flag("--quiet", o->quiet, "no progress bar");
  cmd->add_option("--write-spec", o->write_spec, "write the spec with the designed gain to FILE");
  cmd->add_flag("--json", global.json, "JSON output");
  cmd->callback([o, &global] { run(*o, global); });
}

}  // namespace covop::app
