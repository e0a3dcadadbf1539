// `covop design SPEC --objective lqr|min-norm|norm-constrained-lqr|max-loss-tolerance|
//                    min-cost-at-loss [--delta D] [--p-required P] [--p P] [--q Q]
//                    [--max-evaluations N] [--json] [--write-spec FILE]`
// Designs a gain, re-verifies it with the exact analysis, and reports the theoretical
// limits beside it. --write-spec writes the spec with "gain": {"L": ...} (nothing is
// written when no gain is found; the command still exits 0 and says so).
#include <cmath>
#include <filesystem>
#include <iostream>
#include <fstream>
#include <sstream>
#include <variant>

#include "cli_common.hpp"
#include "commands.hpp"
#include "covop/core/errors.hpp"
#include "covop/core/json_io.hpp"
#include "covop/core/linalg.hpp"
#include "covop/design/gain.hpp"
#include "covop/design/gain_design.hpp"

namespace covop::app {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;

struct DesignCommandOptions {
  std::string spec;
  std::string objective = "lqr";
  double delta = 0.01;
  std::optional<double> p_required;
  LossOverrides overrides;
  int max_evaluations = 4000;
  std::optional<std::string> write_spec;
};

json optional_number(const std::optional<double>& v) { return v && std::isfinite(*v) ? json(*v) : json(nullptr); }
/// Never NaN or Inf in the output: an undefined objective value (an unstable gain) is null.
json finite_or_null(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

json result_to_json(const design::DesignResult& r, const SpecFile& file, const std::string& weights_source,
                    const design::LossChain& loss, const std::optional<std::string>& written) {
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
  out["spectral_norm_feasible"] = r.limits.min_norm.feasible;
  out["min_spectral_norm"] = r.limits.min_norm.spectral_norm;
  out["lq_cost"] = optional_number(r.found ? r.lq_cost : std::nullopt);
  out["loss"] = loss.bernoulli ? json{{"model", "bernoulli"}, {"p", loss.p}}
                               : json{{"model", "markov"}, {"p", loss.p}, {"q", loss.q}};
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
  out["provenance"] = {{"critical_p_exact", "exact: rho(T_p(L)) = 1 crossing (Bernoulli) / Markov boundary at the spec's q"},
                       {"markov_region_area", "exact boundary p_bar(q), adaptive Simpson quadrature in q (absolute tolerance 1e-7)"},
                       {"lq_cost", "exact: average cost per step, coupled Lyapunov equations"},
                       {"limits.critical_p_upper_bound", "exact bound 1/rho(A)^2"},
                       {"limits.critical_p_single_input", "exact supremum for one input (Elia 2005)"},
                       {"limits.critical_p_riccati", "exact supremum, bracketed by modified Riccati bisection"},
                       {"spectral_norm_feasible", "exact: min_L ||A - BL||_2 = ||(I - BB^+)A||_2 < 1"}};
  out["spec_written"] = written ? json(*written) : json(nullptr);
  return out;
}

std::string report(const design::DesignResult& r, const std::string& weights_source, const design::LossChain& loss,
                   const std::optional<std::string>& written) {
  std::ostringstream s;
  s << "objective        " << design::to_string(r.objective) << "\n";
  s << "losses           " << (loss.bernoulli ? "bernoulli p = " + format_number(loss.p)
                                              : "markov p = " + format_number(loss.p) + ", q = " + format_number(loss.q))
    << "; LQ weights: " << weights_source << "\n";
  if (r.found) {
    s << "gain L           " << format_matrix(r.L) << "\n";
    if (r.critical_p_exact)
      s << (loss.bernoulli ? "p* (exact)       " : "p_bar(q) (exact) ") << format_number(*r.critical_p_exact) << "\n";
    if (r.markov_region_area) s << "region area      " << format_number(*r.markov_region_area) << " (exact boundary, quadrature)\n";
    s << "||A - BL||_2     " << format_number(r.closed_loop_spectral_norm) << "\n";
    s << "rho(A - BL)      " << format_number(r.closed_loop_spectral_radius)
      << (r.closed_loop_spectral_radius > 0.95 ? " (nearly marginal: slow recovery after losses)" : "") << "\n";
    s << "rho(T) at spec   " << format_number(r.rho) << "\n";
    s << "LQ cost          " << (r.lq_cost ? format_number(*r.lq_cost) : std::string("infinite (not mean-square stable)")) << "\n";
  } else {
    s << "gain             none: " << r.summary.message << "\n";
  }
  s << "limits           sup p* <= 1/rho(A)^2 = " << format_number(r.limits.critical_p_upper_bound);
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

void run(const DesignCommandOptions& o, const GlobalOptions& global) {
  const auto objective = design::design_objective_from_string(o.objective, "--objective");
  if (o.write_spec) {
    const fs::path target(*o.write_spec);
    if (target.has_parent_path() && !fs::is_directory(target.parent_path()))
      throw InputError("--write-spec", "folder '" + target.parent_path().string() + "' does not exist");
    if (fs::is_directory(target)) throw InputError("--write-spec", "'" + target.string() + "' is a folder");
    check_output_file(*o.write_spec, "--write-spec");
  }
  const SpecFile file = load_spec_with_overrides(o.spec, o.overrides);
  const Spec& spec = file.spec;
  const Plant& plant = spec.plant;
  const design::ResolvedGain resolved = design::resolve_gain(plant, spec.gain);

  design::DesignProblem problem;
  problem.A = plant.A;
  problem.B = plant.B;
  problem.W = plant.W;
  const auto n = plant.A.rows(), m = plant.B.cols();
  std::string weights_source = "identities (the spec gives L, not LQR weights)";
  if (spec.gain.source == GainSpec::Source::kLqr) {
    problem.Q = spec.gain.Q;
    problem.R = spec.gain.R;
    weights_source = spec.gain.defaulted ? "identities (the spec has no gain)" : "the spec's gain.lqr Q and R";
  } else {
    problem.Q = Matrix::Identity(n, n);
    problem.R = Matrix::Identity(m, m);
  }
  if (n > design::kMaxDesignStates)
    throw InputError("plant.A", "gain design supports n <= " + std::to_string(design::kMaxDesignStates) + " states");
  problem.loss = design::LossChain::from(spec.loss);
  if (!(problem.loss.p + problem.loss.q > 0))
    throw InputError("loss", "p + q must be > 0 for gain design (a chain that never moves has no average cost)");
  problem.spec_gain = resolved.L;

  design::DesignOptions options;
  options.objective = objective;
  options.delta = o.delta;
  options.p_required = o.p_required;
  options.max_evaluations = o.max_evaluations;
  options.validate();
  const design::DesignResult result = design::design_gain(problem, options);

  std::optional<std::string> written;
  if (o.write_spec && result.found) {
    std::ifstream in(file.path);
    std::stringstream text;
    text << in.rdbuf();
    json document = json::parse(text.str());
    document["gain"] = {{"L", matrix_to_json(result.L)}};
    // The gain was designed for the losses after --p/--q: the written spec carries them.
    if (o.overrides.p || o.overrides.q) {
      if (const auto* m = std::get_if<MarkovLoss>(&*spec.loss)) {
        document["loss"] = {{"model", "markov"}, {"p", m->p}, {"q", m->q}};
        if (m->pi0) document["loss"]["pi0"] = *m->pi0;
      } else {
        document["loss"] = {{"model", "bernoulli"}, {"p", std::get<BernoulliLoss>(*spec.loss).p}};
      }
    }
    document["description"] = document.value("description", std::string()) +
                              (document.value("description", std::string()).empty() ? "" : " ") +
                              "[gain: covop design --objective " + o.objective + "]";
    (void)parse_spec(document);  // never write a spec covop would refuse
    write_output(*o.write_spec, document.dump(2) + "\n");
    written = *o.write_spec;
  } else if (o.write_spec) {
    std::cerr << "covop design: no gain found; " << *o.write_spec << " not written\n";
  }
  if (global.json)
    std::cout << result_to_json(result, file, weights_source, problem.loss, written).dump(2) << "\n";
  else
    std::cout << report(result, weights_source, problem.loss, written);
}

}  // namespace

void register_design(CLI::App& app, GlobalOptions& global) {
  auto o = std::make_shared<DesignCommandOptions>();
  auto* cmd = app.add_subcommand("design", "design a gain: LQ under losses, smallest spectral norm, the paper's "
                                           "norm-constrained LQR, the most loss-tolerant gain, or the cheapest at a "
                                           "required loss tolerance");
  cmd->add_option("spec", o->spec, "spec file (JSON)")->required();
  cmd->add_option("--objective", o->objective,
                  "lqr | min-norm | norm-constrained-lqr | max-loss-tolerance | min-cost-at-loss (default lqr)");
  cmd->add_option("--delta", o->delta, "norm-constrained-lqr: ||A - BL||_2 <= 1 - delta (default 0.01)");
  cmd->add_option("--p-required", o->p_required, "min-cost-at-loss: required exact p*(L)");
  cmd->add_option("--p", o->overrides.p, "override the spec's loss probability p");
  cmd->add_option("--q", o->overrides.q, "override the Markov q");
  cmd->add_option("--max-evaluations", o->max_evaluations, "NLopt evaluations per start and stage (default 4000)");
  cmd->add_option("--write-spec", o->write_spec, "write the spec with the designed gain to FILE");
  cmd->add_flag("--json", global.json, "JSON output");
  cmd->callback([o, &global] { run(*o, global); });
}

}  // namespace covop::app
