// `covop lyapunov SPEC [--p P] [--method M] [--repeat N] [--json] [--output FILE]`
#include <algorithm>
#include <cmath>
#include <memory>
#include <sstream>

#include "analyze.hpp"
#include "cli_common.hpp"
#include "commands.hpp"
#include "covop/core/errors.hpp"
#include "covop/core/json_io.hpp"
#include "covop/design/loop.hpp"
#include "covop/core/network.hpp"
#include "covop/lyapunov/generalized.hpp"
#include "covop/lyapunov/jump.hpp"
#include "covop/lyapunov/stability.hpp"

namespace covop::app {
namespace {

struct LyapunovOptions {
  std::string spec;
  std::optional<double> p;
  std::string method = "auto";
  int repeat = 1;
  std::optional<std::string> output;
};

/// The JSON summary of a solve: its residual only where there is a P.
nlohmann::json summary_json(const Summary& s, const std::string& method_requested, bool have_p, double median,
                            int repeat) {
  return {{"method", s.method_used},
          {"method_requested", method_requested},
          {"termination", std::string(to_string(s.termination))},
          {"message", s.message},
          {"iterations", s.iterations},
          {"relative_residual",
           have_p && s.relative_residual >= 0 ? finite_number(s.relative_residual, "residual") : nlohmann::json(nullptr)},
          {"median_seconds", finite_number(median, "median_seconds")},
          {"repeat", repeat}};
}

/// A spec with a network section: the steady state of its jump system (lyapunov/jump.hpp).
void run_network_lyapunov(const LyapunovOptions& o, const SpecFile& file, const GlobalOptions& global) {
  if (o.method != "auto")
    throw InputError("--method", "the methods name the Bernoulli equation's solvers; a network spec's steady state "
                                 "picks its own (allowed here: auto)");
  const Spec& spec = file.spec;
  const design::Loop loop = design::resolve_loop(spec);
  const JumpSystem system = loop.jump_system();
  lyapunov::JumpSteadyState steady;
  std::vector<double> seconds;
  for (int r = 0; r < o.repeat; ++r) {
    steady = lyapunov::jump_steady_state(system);
    seconds.push_back(steady.summary.seconds);
  }
  std::sort(seconds.begin(), seconds.end());
  const double median = seconds[seconds.size() / 2];
  const lyapunov::SpectralRadius& rho = steady.spectral_radius;
  const bool rho_known = rho.summary.converged() && rho.value >= 0 && std::isfinite(rho.value);
  const bool stable = rho_known && rho.value < 1.0;
  const bool have_p = stable && !steady.modes.empty() && steady.state.allFinite();
  const bool augmented = system.N() > system.n;
  std::string text;
  if (global.json) {
    nlohmann::json out = provenance(file, "lyapunov");
    out["model"] = "network";
    out["p"] = nullptr;
    out["operator_spectral_radius"] = rho_known ? finite_number(rho.value, "operator_spectral_radius") : nlohmann::json(nullptr);
    out["mean_square_stable"] = stable;
    out["P"] = have_p ? matrix_to_json(steady.state) : nlohmann::json(nullptr);
    out["augmented_P"] = have_p && augmented ? matrix_to_json(steady.augmented) : nlohmann::json(nullptr);
    const Summary& s = steady.summary;
    out["summary"] = summary_json(s, "auto", have_p, median, o.repeat);
    text = out.dump(2) + "\n";
  } else {
    std::ostringstream out;
    out << "covop lyapunov: " << spec.name << "  (" << file.hash << ")\n"
        << "the network's jump system (" << system.modes() << " modes, augmented state of " << system.N()
        << "): Q_j = sum_i P_ij (F_i Q_i F_i' + pi_i E W E'), rho = "
        << (rho_known ? format_number(rho.value) + " (exact)" : "n/a (" + rho.summary.message + ")") << "\n\n";
    if (have_p) {
      out << "P = lim E[x x'] = " << format_matrix(steady.state) << "\n";
      if (augmented) out << "augmented (z = [x; held values]) = " << format_matrix(steady.augmented) << "\n";
      out << (steady.summary.converged() ? "" : "warning: an estimate, not converged: " + steady.summary.message + "\n")
          << "\n";
    } else {
      out << "No steady-state covariance: "
          << (stable ? steady.summary.message : "rho >= 1, the loop is not mean-square stable") << "\n\n";
    }
    out << "Summary\n" << steady.summary.full();
    if (o.repeat > 1) out << "  median seconds     " << format_number(median, 6) << " over " << o.repeat << " solves\n";
    text = out.str();
  }
  write_output(o.output, text);
}

void run_lyapunov(const LyapunovOptions& o, const GlobalOptions& global) {
  if (o.output) check_output_file(*o.output, "--output");  // before any work
  const lyapunov::GeneralizedMethod method =
      lyapunov::generalized_method_from_string(o.method, "--method");
  if (o.repeat < 1) throw InputError("--repeat", "must be >= 1, got " + std::to_string(o.repeat));
  const SpecFile file = load_spec_with_overrides(o.spec, LossOverrides{o.p, std::nullopt});
  const Spec& spec = file.spec;
  if (spec.network) {
    run_network_lyapunov(o, file, global);
    return;
  }
  if (spec.loss && spec.loss->model != LossModel::kBernoulli)
    throw InputError("loss.model", "lyapunov solves the Bernoulli equation and the spec's losses are "
                                   "Markov (covop analyze gives the Markov steady state)");
  if (!spec.loss)
    throw InputError("--p", "no Bernoulli loss probability: give --p or a bernoulli loss in the spec");
  const double p = spec.loss->p;
  const design::Loop loop = design::resolve_loop(spec);
  const design::ResolvedGain& gain = loop.gain;
  const lyapunov::BernoulliOperator op(spec.plant.A, spec.plant.A - spec.plant.B * gain.L, p);
  const lyapunov::SpectralRadius rho = lyapunov::spectral_radius(op);
  const bool stable = rho.summary.converged() && rho.value < 1.0;

  lyapunov::GeneralizedOptions options;
  options.method = method;
  lyapunov::GeneralizedSolution solution;
  std::vector<double> seconds;
  for (int r = 0; r < o.repeat; ++r) {
    solution = lyapunov::solve_generalized_lyapunov(op, spec.plant.W, options);
    seconds.push_back(solution.summary.seconds);
  }
  std::sort(seconds.begin(), seconds.end());
  const double median = seconds[seconds.size() / 2];
  // An ill-conditioned solve returns its best estimate (termination inaccurate, the
  // residual and the reason in the message): shown, marked as an estimate.
  const bool have_p = solution.P.size() > 0 && stable;

  std::string text;
  if (global.json) {
    nlohmann::json out = provenance(file, "lyapunov");
    out["p"] = p;
    // -1 means "not computed" (a failed eigensolve): null, never the sentinel.
    out["operator_spectral_radius"] = rho.summary.converged() && rho.value >= 0 && std::isfinite(rho.value)
                                          ? finite_number(rho.value, "operator_spectral_radius")
                                          : nlohmann::json(nullptr);
    out["mean_square_stable"] = stable;
    out["P"] = have_p ? matrix_to_json(solution.P) : nlohmann::json(nullptr);
    const Summary& s = solution.summary;
    out["summary"] = summary_json(s, s.method_requested, have_p, median, o.repeat);
    text = out.dump(2) + "\n";
  } else {
    std::ostringstream out;
    out << "covop lyapunov: " << spec.name << "  (" << file.hash << ")\n"
        << "P = p A P A' + (1-p) (A-BL) P (A-BL)' + W at p = " << format_number(p)
        << ", rho(T_p) = "
        << (rho.summary.converged() && rho.value >= 0 && std::isfinite(rho.value)
                ? format_number(rho.value) + " (exact)"
                : "n/a (the spectral radius was not computed: " + rho.summary.message + ")")
        << "\n\n";
    if (have_p)
      out << "P = " << format_matrix(solution.P) << "\n"
          << (solution.summary.converged() ? "" : "warning: an estimate, not converged: " + solution.summary.message + "\n")
          << "\n";
    else
      out << "No steady-state covariance: "
          << (stable ? solution.summary.message : "rho(T_p) >= 1, the loop is not mean-square stable")
          << "\n\n";
    out << "Summary\n" << solution.summary.full();
    if (o.repeat > 1) out << "  median seconds     " << format_number(median, 6) << " over " << o.repeat << " solves\n";
    text = out.str();
  }
  write_output(o.output, text);
}

}  // namespace

void register_lyapunov(CLI::App& app, GlobalOptions& global) {
  auto options = std::make_shared<LyapunovOptions>();
  CLI::App* cmd = app.add_subcommand(
      "lyapunov", "Steady-state covariance P = p A P A' + (1-p)(A-BL) P (A-BL)' + W with the solver's summary");
  cmd->add_option("spec", options->spec, "spec file (JSON)")->required();
  cmd->add_option("--p", options->p, "Bernoulli loss probability (overrides the spec)");
  cmd->add_option("--method", options->method, "auto|kronecker|splitting|krylov (default auto)");
  cmd->add_option("--repeat", options->repeat, "solve N times and report the median seconds");
  cmd->add_option("--output", options->output, "write the result to FILE (all or nothing) instead of stdout");
  cmd->add_flag("--json", global.json, "JSON output");
  cmd->callback([options, &global] { run_lyapunov(*options, global); });
}

}  // namespace covop::app
