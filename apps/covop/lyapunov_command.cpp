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
#include "covop/design/gain.hpp"
#include "covop/lyapunov/generalized.hpp"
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

void run_lyapunov(const LyapunovOptions& o, const GlobalOptions& global) {
  if (o.output) check_output_file(*o.output, "--output");  // before any work
  const lyapunov::GeneralizedMethod method =
      lyapunov::generalized_method_from_string(o.method, "--method");
  if (o.repeat < 1) throw InputError("--repeat", "must be >= 1, got " + std::to_string(o.repeat));
  const SpecFile file = load_spec_with_overrides(o.spec, LossOverrides{o.p, std::nullopt}, "lyapunov");
  const Spec& spec = file.spec;
  if (spec.loss && !std::holds_alternative<BernoulliLoss>(*spec.loss))
    throw InputError("loss.model", "lyapunov solves the Bernoulli equation and the spec's losses are "
                                   "Markov (covop analyze gives the Markov steady state)");
  if (!spec.loss)
    throw InputError("--p", "no Bernoulli loss probability: give --p or a bernoulli loss in the spec");
  const double p = std::get<BernoulliLoss>(*spec.loss).p;
  const design::ResolvedGain gain = design::resolve_gain(spec.plant, spec.gain);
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
    out["summary"] = {{"method", s.method_used},
                      {"method_requested", s.method_requested},
                      {"termination", std::string(to_string(s.termination))},
                      {"message", s.message},
                      {"iterations", s.iterations},
                      {"relative_residual", have_p && s.relative_residual >= 0
                                                ? finite_number(s.relative_residual, "residual")
                                                : nlohmann::json(nullptr)},
                      {"median_seconds", finite_number(median, "median_seconds")},
                      {"repeat", o.repeat}};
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
