// `covop simulate SPEC [--trajectories N] [--steps K] [--threads T] [--seed S]
//   [--estimator plain|conditional|importance|enumerate] [--quantizer ideal|finite|zoom]
//   [--record k1,k2,...] [--on-loss zero|hold] [--out DIR] [--log FILE] [--quiet] [--json]`
// Monte Carlo evidence for the second moment, with the estimator and the theory it is
// compared with named in every output (docs/theory.md §2.5).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <limits>
#include <memory>
#include <sstream>

#include "cli_common.hpp"
#include "cli_enum.hpp"
#include "commands.hpp"
#include "covop/core/errors.hpp"
#include "covop/core/json_io.hpp"
#include "covop/core/linalg.hpp"
#include "covop/core/simulator.hpp"
#include "covop/core/statistics.hpp"
#include "covop/core/switch_estimators.hpp"
#include "covop/design/estimation.hpp"
#include "covop/design/loop.hpp"
#include "covop/lyapunov/paper.hpp"
#include "covop/lyapunov/jump.hpp"
#include "covop/lyapunov/tilt.hpp"
#include "plot.hpp"
#include "progress.hpp"
#include "simulate.hpp"

namespace covop::app {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;

std::vector<std::int64_t> parse_steps(const std::string& text, std::int64_t K) {
  std::vector<std::int64_t> steps;
  std::stringstream in(text);
  std::string item;
  while (std::getline(in, item, ',')) {
    try {
      std::size_t used = 0;
      const long long v = std::stoll(item, &used);
      if (used != item.size()) throw std::invalid_argument("");
      if (v < 1 || v > K)
        throw InputError("--record", "steps must be in [1, " + std::to_string(K) + "], got " + item);
      steps.push_back(v);
    } catch (const InputError&) {
      throw;
    } catch (const std::exception&) {
      throw InputError("--record", "expected comma-separated step numbers, got '" + item + "'");
    }
  }
  if (steps.empty()) throw InputError("--record", "expected at least one step");
  std::sort(steps.begin(), steps.end());
  steps.erase(std::unique(steps.begin(), steps.end()), steps.end());
  return steps;
}

}  // namespace

namespace {

/// --trajectories, --steps and --seed (or the spec's simulation defaults), validated.
void read_run_size(const SimulateOptions& o, const Spec& spec, SimulateSetup& s) {
  s.trajectories = o.trajectories ? *o.trajectories : spec.simulation.trajectories;
  s.steps = o.steps ? *o.steps : spec.simulation.steps;
  s.seed = o.seed ? *o.seed : spec.simulation.seed;
  if (s.trajectories < 1 || s.trajectories > 100000000)
    throw InputError("--trajectories", "must be in [1, 1e8], got " + std::to_string(s.trajectories));
  if (s.steps < 1 || s.steps > 10000000) throw InputError("--steps", "must be in [1, 1e7], got " + std::to_string(s.steps));
}

/// A spec with a network section: the plain Monte Carlo of its jump system against the
/// jump system's exact transient. The paper loop's options do not apply and are refused.
void prepare_network_simulation(const SimulateOptions& o, SimulateSetup& s) {
  const Spec& spec = s.file.spec;
  if (s.estimator == MonteCarloEstimator::kEnumerate)
    throw InputError("--estimator", "unknown estimator '" + std::string(to_string(s.estimator)) +
                                        "' for a network spec (allowed: plain, conditional, importance; enumerate "
                                        "visits the paper loop's 2^k switch sequences)");
  if (o.quantizer) throw InputError("--quantizer", "a network spec is simulated at infinite capacity (no quantizer)");
  if (spec.channel.finite())
    throw InputError("channel.capacity_bits", "a network spec is simulated at infinite capacity (its jump system has "
                                              "no quantizer)");
  if (o.on_loss != "zero")
    throw InputError("--on-loss", "the network section sets the policies (network.<link>.on_loss)");
  if (o.log) throw InputError("--log", "no trajectory log for network specs in this version");
  // read_run_size's limits (1e8 paths, 1e7 steps) fit the jump simulator's int counts.
  const Plant& plant = spec.plant;
  s.network = s.loop.jump_system();
  s.theory = lyapunov::jump_transient_trace(*s.network, plant.P0, static_cast<int>(s.steps));
  s.theory_label = "exact";
  const lyapunov::FourthMomentGrowth g = lyapunov::jump_fourth_moment_growth(*s.network);
  s.fourth_moment_growth = g.rho;
  s.fourth_moment_verdict = g.verdict;
  s.fourth_moment_note = "rho = " + format_number(g.rho, 4) + " of the " + g.method;
}

}  // namespace

SimulateSetup prepare_simulation(const SimulateOptions& o) { return prepare_simulation(o, load_spec_with_overrides(o.spec, {})); }

SimulateSetup prepare_simulation(const SimulateOptions& o, SpecFile file) {
  SimulateSetup s;
  s.file = std::move(file);
  const Spec& spec = s.file.spec;
  if (spec.estimator && spec.estimator->type == EstimatorSpec::Type::kKalman) {
    if (o.estimator != MonteCarloEstimator::kPlain)
      throw InputError("--estimator", "the estimator section's random Riccati recursion is simulated by plain paths only");
    if (o.quantizer) throw InputError("--quantizer", "the filter's covariance is simulated without a quantizer");
    if (o.on_loss != "zero") throw InputError("--on-loss", "does not apply to the filter's covariance");
    if (o.log) throw InputError("--log", "no trajectory log for the filter's covariance");
    s.estimator = MonteCarloEstimator::kPlain;
    s.kalman = true;
    read_run_size(o, spec, s);
    if (o.threads < 1 || o.threads > 256) throw InputError("--threads", "must be in [1, 256]");
    s.threads = o.threads;
    s.record = o.record ? parse_steps(*o.record, s.steps) : default_record_steps(s.steps);
    s.loop = design::resolve_loop(spec);
    if (o.files) check_output_folder(o.out, "--out");
    return s;
  }
  if (spec.network) {
    s.estimator = o.estimator;
    read_run_size(o, spec, s);
    if (o.threads < 1 || o.threads > 256) throw InputError("--threads", "must be in [1, 256]");
    s.threads = o.threads;
    s.record = o.record ? parse_steps(*o.record, s.steps) : default_record_steps(s.steps);
    s.loop = design::resolve_loop(spec);
    prepare_network_simulation(o, s);
    if (o.files) check_output_folder(o.out, "--out");
    return s;
  }
  if (!spec.loss) throw InputError("loss", "simulate needs a loss model (bernoulli or markov) in the spec");
  s.estimator = o.estimator;
  read_run_size(o, spec, s);
  if (s.estimator == MonteCarloEstimator::kEnumerate && s.steps > 20)
    throw InputError("--steps", "enumerate visits all 2^k switch sequences: k must be <= 20, got " +
                                    std::to_string(s.steps));
  if (o.threads < 1 || o.threads > 256) throw InputError("--threads", "must be in [1, 256]");
  s.threads = o.threads;
  s.quantizer = o.quantizer ? quantizer_from_string(*o.quantizer, "--quantizer") : spec.simulation.quantizer;
  if (o.on_loss != "zero" && o.on_loss != "hold")
    throw InputError("--on-loss", "unknown policy '" + o.on_loss + "' (allowed: zero, hold)");
  s.hold = o.on_loss == "hold";
  if (s.hold && s.estimator != MonteCarloEstimator::kPlain)
    throw InputError("--on-loss", "hold is simulated by the plain estimator only (the switch estimators sample the "
                                  "zero-input model's recursion)");
  s.record = o.record ? parse_steps(*o.record, s.steps) : default_record_steps(s.steps);
  s.loop = design::resolve_loop(spec);
  s.chain = SwitchChain::of(spec.loss->process());
  s.theory_label = spec.channel.finite() ? "paper model" : "exact";
  // The exact (infinite C) or paper-model (finite C, scalar) mean second moment.
  const Plant& plant = spec.plant;
  if (plant.scalar()) {
    s.scalar_model = lyapunov::scalar_mode_model(plant.A(0, 0), plant.B(0, 0), s.loop.gain.L(0, 0), plant.W(0, 0),
                                                 plant.P0(0, 0), spec.channel.capacity_bits, spec.channel.epsilon);
    s.theory = lyapunov::scalar_model_second_moment(*s.scalar_model, s.chain, s.steps);
    s.fourth_moment_growth = lyapunov::fourth_moment_growth(s.chain, s.scalar_model->a);
    s.fourth_moment_verdict = s.fourth_moment_growth < 1 ? lyapunov::FourthMomentVerdict::kFinite
                                                         : lyapunov::FourthMomentVerdict::kInfinite;
    s.fourth_moment_note = "rho(diag(a^2) T) = " + format_number(s.fourth_moment_growth, 4) + ", exact for the scalar model";
  } else {
    s.vector_model = lyapunov::vector_mode_model(plant.A, plant.B, s.loop.gain.L, plant.W, plant.P0,
                                                 spec.channel.capacity_bits, spec.channel.epsilon);
    s.theory = lyapunov::vector_model_second_moment(*s.vector_model, s.chain, s.steps);
    const lyapunov::FourthMomentGrowth g = lyapunov::fourth_moment_growth_exact(s.chain, s.vector_model->F);
    s.fourth_moment_growth = g.rho;
    s.fourth_moment_verdict = g.verdict;
    s.fourth_moment_note = "rho = " + format_number(g.rho, 4) + " of the " + g.method;
  }
  if (s.hold) {
    // The exact recursion is the zero-input loop's: with the last input held it is not the
    // theory of this loop, so no column may carry it.
    s.theory.clear();
    s.theory_label.clear();
  }
  {
    if (o.files) check_output_folder(o.out, "--out");
    if (o.log) {
      const fs::path log(*o.log);
      if (log.has_parent_path() && !fs::is_directory(log.parent_path()))
        throw InputError("--log", "folder '" + log.parent_path().string() + "' does not exist");
      if (fs::is_directory(log)) throw InputError("--log", "'" + log.string() + "' is a folder");
      check_output_file(*o.log, "--log");
    }
  }
  return s;
}

}  // namespace covop::app

namespace covop::app {
namespace {

/// What one estimator run produced, ready for the files and the JSON.
struct SimulationOutput {
  std::vector<MomentRow> rows;
  double seconds = 0;
  std::int64_t trajectory_steps = 0;
  std::optional<double> overflow_fraction;
  bool diverged = false;
  std::optional<double> tail_index;
  json model_check = nullptr;
  json extra = json::object();
  std::vector<std::string> warnings;
};

/// The warning that the mean's interval cannot be trusted when `moment` (the fourth moment)
/// is infinite or undetermined; `remedy` is appended to the advice.
void add_heavy_tail_warning(const SimulateSetup& s, const std::string& moment, const std::string& remedy,
                            std::vector<std::string>& warnings) {
  switch (s.fourth_moment_verdict) {
    case lyapunov::FourthMomentVerdict::kInfinite:
      warnings.push_back("heavy tails: " + moment + " is infinite (" + s.fourth_moment_note +
                         " >= 1): the mean of ||x_k||^2 converges slowly and its confidence interval cannot be "
                         "trusted; read the median and quantiles" + remedy);
      break;
    case lyapunov::FourthMomentVerdict::kUndetermined:
      warnings.push_back("whether " + moment + " is finite is undetermined (" + s.fourth_moment_note +
                         "); if it is not, the confidence interval of the mean of ||x_k||^2 cannot be trusted");
      break;
    case lyapunov::FourthMomentVerdict::kFinite:
      break;
  }
}

/// The theory's E||x_k||^2; null where none exists or where it overflows a double
/// (an unstable loop over many steps).
std::optional<double> theory_at(const SimulateSetup& s, std::int64_t k) {
  if (s.theory.empty() || s.theory_label.empty() || !std::isfinite(s.theory[k])) return std::nullopt;
  return s.theory[k];
}

/// conditional | importance | enumerate: sample (or enumerate) switch sequences only.
SimulationOutput run_switch_estimator(const SimulateSetup& s, ProgressBar& bar) {
  SimulationOutput out;
  if (s.estimator == MonteCarloEstimator::kEnumerate) {
    const std::vector<double> exact = s.scalar_model
                                          ? enumerate_second_moment(*s.scalar_model, s.chain, static_cast<int>(s.steps))
                                          : enumerate_second_moment(*s.vector_model, s.chain, static_cast<int>(s.steps));
    for (std::int64_t k : s.record) out.rows.push_back({k, exact[k], exact[k], exact[k], std::nullopt, theory_at(s, k)});
    out.trajectory_steps = (std::int64_t{1} << s.steps) * s.steps;
    out.extra["sequences"] = std::int64_t{1} << s.steps;
    return out;
  }
  SwitchSampling sampling;
  sampling.paths = s.trajectories;
  sampling.seed = s.seed;
  sampling.threads = s.threads;
  sampling.record_steps = s.record;
  sampling.progress = [&bar, &s](double fraction) {
    bar.update(fraction);
    if (s.progress) s.progress(fraction);
  };
  sampling.cancel = s.cancel;
  lyapunov::SwitchModel model;
  model.chain = &s.chain;
  model.scalar = s.scalar_model ? &*s.scalar_model : nullptr;
  model.vector = s.vector_model ? &*s.vector_model : nullptr;
  model.jump = s.network ? &*s.network : nullptr;
  model.P0 = &s.file.spec.plant.P0;
  const lyapunov::SwitchRun run = lyapunov::run_switch_estimator(s.estimator, model, sampling);
  const SwitchEstimate& e = run.estimate;
  if (s.estimator == MonteCarloEstimator::kConditional) {
    const std::string recursion = s.network ? "the conditional second moment of z" : "sigma^2_{k|gamma}";
    switch (s.fourth_moment_verdict) {
      case lyapunov::FourthMomentVerdict::kInfinite:
        out.warnings.push_back(
            "heavy tails: " + recursion + " is a Kesten recursion whose second moment is infinite (" +
            s.fourth_moment_note + " >= 1); the mean converges slowly and its confidence interval cannot be trusted "
            "— use --estimator importance");
        break;
      case lyapunov::FourthMomentVerdict::kUndetermined:
        out.warnings.push_back("whether the second moment of " + recursion +
                               " (and E||x||^4) is finite is undetermined (" + s.fourth_moment_note +
                               "); if it is not, the confidence interval cannot be trusted");
        break;
      case lyapunov::FourthMomentVerdict::kFinite:
        break;
    }
  } else if (run.tilted_chain) {
    out.extra["tilt"] = {{"kind", run.tilt_kind},
                         {"description", run.tilt_description},
                         {"rho", run.tilt_rho},
                         {"off_after_on", run.tilted_chain->off_after_on},
                         {"off_after_off", run.tilted_chain->off_after_off},
                         {"initial_off", run.tilted_chain->initial_off}};
  } else {
    out.extra["tilt"] = {{"kind", run.tilt_kind}, {"description", run.tilt_description}, {"rho", run.tilt_rho},
                         {"initial_off", run.initial_off ? json(*run.initial_off) : json(nullptr)}};
    if (!run.initial.empty()) out.extra["tilt"]["initial"] = run.initial;  // a network's modes
  }
  const double z = inverse_normal_cdf(0.975);
  json ess = json::array();
  std::string withheld;
  for (std::size_t r = 0; r < e.steps.size(); ++r) {
    const auto& xs = e.samples[r];
    const double m = sample_mean(xs), se = standard_error(xs);
    // A median of per-path importance estimates says nothing about ||x_k||^2: omitted.
    const bool importance = s.estimator == MonteCarloEstimator::kImportance;
    const std::optional<double> mid = s.estimator == MonteCarloEstimator::kConditional
                                          ? std::optional<double>(median(xs))
                                          : std::nullopt;
    MomentRow row{e.steps[r], m, m - z * se, m + z * se, mid, theory_at(s, e.steps[r])};
    const WeightDiagnostics d = weight_diagnostics(xs);
    if (importance && d.degenerate) {
      // The standard error of a mean that a few paths decide is itself unreliable: no interval.
      row.ci_low = row.ci_high = std::numeric_limits<double>::quiet_NaN();
      if (withheld.empty()) withheld = d.reason + " at k = " + std::to_string(e.steps[r]);
    }
    out.rows.push_back(row);
    ess.push_back({{"k", e.steps[r]},
                   {"effective_sample_size", e.effective_sample_size[r]},
                   {"largest_share", e.largest_share[r]},
                   {"tail_index", e.tail_index[r] ? json(*e.tail_index[r]) : json(nullptr)},
                   {"degenerate", importance && d.degenerate}});
  }
  if (!withheld.empty())
    out.warnings.push_back("importance weights degenerate (" + withheld +
                           "): the 95% intervals of those steps are withheld (empty), their standard errors cannot be "
                           "trusted; use more paths");
  out.extra["effective_sample_size"] = ess;
  out.seconds = e.seconds;
  out.trajectory_steps = s.trajectories * s.steps;
  return out;
}

/// Estimates over heavy-tailed or exploding paths can leave the double range: such a
/// value is an empty CSV cell, JSON null and "-" in the report — never inf or NaN.
std::optional<double> finite(double v) { return std::isfinite(v) ? std::optional<double>(v) : std::nullopt; }
std::string csv_cell(const std::optional<double>& v) { return v && std::isfinite(*v) ? format_number(*v, 15) : ""; }
json json_cell(const std::optional<double>& v) { return v && std::isfinite(*v) ? json(*v) : json(nullptr); }
std::string text_cell(const std::optional<double>& v, int digits) {
  return v && std::isfinite(*v) ? format_number(*v, digits) : "-";
}

/// simulate.json's document (no files written).
json simulation_json(const SimulateSetup& s, const SimulationOutput& out) {
  const Spec& spec = s.file.spec;
  json doc = provenance(s.file, "simulate");
  doc["estimator"] = std::string(to_string(s.estimator));
  doc["seed"] = s.seed;
  doc["threads"] = s.threads;
  doc["trajectories"] =
      s.estimator == MonteCarloEstimator::kEnumerate ? json(out.extra["sequences"]) : json(s.trajectories);
  doc["steps"] = s.steps;
  doc["trajectory_steps"] = out.trajectory_steps;
  doc["seconds"] = out.seconds;
  doc["steps_per_second"] = out.seconds > 0 ? json(out.trajectory_steps / out.seconds) : json(nullptr);
  const MomentRow& last = out.rows.back();
  doc["final"] = {{"k", last.k}, {"mean", json_cell(finite(last.estimate))},
                  {"ci_low", json_cell(finite(last.ci_low))}, {"ci_high", json_cell(finite(last.ci_high))},
                  {"median", json_cell(last.median)}};
  doc["theory_final"] = json_cell(last.theory);
  doc["theory"] = s.theory_label.empty() ? json(nullptr) : json(s.theory_label);
  doc["overflow_fraction"] = number_or_null(out.overflow_fraction, "overflow_fraction");
  doc["diverged"] = out.diverged;
  doc["tail_index"] = number_or_null(out.tail_index, "tail_index");
  // Kesten's kappa of the scalar loop at infinite capacity (the multipliers xi^2 = c^2, alpha^2).
  std::optional<double> kappa;
  if (spec.plant.scalar() && !spec.network) {
    const double alpha = spec.plant.A(0, 0), c = alpha - spec.plant.B(0, 0) * s.loop.gain.L(0, 0);
    kappa = lyapunov::markov_tail_index(s.chain, {c * c, alpha * alpha});
  }
  doc["tail_index_theory"] = number_or_null(kappa, "tail_index_theory");
  doc["model_check"] = out.model_check;
  doc["fourth_moment"] = {{"verdict", std::string(to_string(s.fourth_moment_verdict))},
                          {"rho", std::isfinite(s.fourth_moment_growth) ? json(s.fourth_moment_growth) : json(nullptr)},
                          {"method", s.fourth_moment_note}};
  doc["warnings"] = out.warnings;
  json rows = json::array();
  for (const MomentRow& r : out.rows)
    rows.push_back({{"k", r.k}, {"estimate", json_cell(finite(r.estimate))}, {"ci_low", json_cell(finite(r.ci_low))},
                    {"ci_high", json_cell(finite(r.ci_high))}, {"median", json_cell(r.median)},
                    {"theory", json_cell(r.theory)}});
  doc["moments"] = rows;
  for (auto it = out.extra.begin(); it != out.extra.end(); ++it) doc[it.key()] = it.value();
  return doc;
}

void write_outputs(const SimulateSetup& s, const SimulationOutput& out, const SimulateOptions& o,
                   const GlobalOptions& global) {
  const fs::path dir(o.out);
  std::ostringstream csv;
  csv << "k,estimate,ci_low,ci_high,median,theory\n";
  for (const MomentRow& r : out.rows)
    csv << r.k << "," << csv_cell(finite(r.estimate)) << "," << csv_cell(finite(r.ci_low)) << ","
        << csv_cell(finite(r.ci_high)) << "," << csv_cell(r.median) << "," << csv_cell(r.theory) << "\n";
  write_output((dir / "moments.csv").string(), csv.str());

  const Spec& spec = s.file.spec;
  std::optional<double> asymptote;  // the paper's steady-state formula, for the plot
  if (spec.plant.scalar() && spec.loss) {
    const double alpha = spec.plant.A(0, 0), b = spec.plant.B(0, 0), l = s.loop.gain.L(0, 0);
    if (spec.loss->model == LossModel::kBernoulli)
      asymptote = lyapunov::paper::theorem4_variance(alpha, b, l, spec.loss->p, spec.channel.capacity_bits,
                                                     spec.channel.epsilon, spec.plant.W(0, 0));
  }
  std::ostringstream gp;
  const std::string estimator(to_string(s.estimator));
  gp << "set title " << plot::quoted(spec.name + ": E ||x_k||^2, estimator " + estimator) << "\n"
     << "set xlabel 'step k'\nset ylabel 'E ||x_k||^2'\nset logscale y\nset grid\nset key top left box opaque\n"
     << plot::seconds_axis(spec.plant.dt)
     << "set datafile separator ','\n";
  std::string plots = "plot 'moments.csv' skip 1 using 1:3:4 with filledcurves lc rgb '#c6dbef' title '95% interval', "
                      "'moments.csv' skip 1 using 1:2 with linespoints lw 2 pt 7 lc rgb '#2166ac' title 'estimate (" +
                      estimator + ")'";
  if (!s.theory_label.empty())
    plots += ", 'moments.csv' skip 1 using 1:6 with lines lw 2 dt 2 lc rgb '#b2182b' title 'theory (" + s.theory_label + ")'";
  if (asymptote)
    plots += ", " + format_number(*asymptote, 15) + " with lines dt 3 lc rgb '#1b7837' title 'paper asymptote'";
  gp << plots << "\n";
  const plot::Rendered rendered = plot::render(dir, {"variance", gp.str()});

  const json doc = simulation_json(s, out);
  write_output((dir / "simulate.json").string(), doc.dump(1) + "\n");

  if (global.json) {
    write_output(std::nullopt, doc.dump(2) + "\n");
    return;
  }
  std::ostringstream text;
  text << "covop simulate: " << spec.name << ", estimator " << estimator << ", seed " << s.seed << ", "
       << doc["trajectories"] << " " << (s.estimator == MonteCarloEstimator::kEnumerate ? "sequences" : "paths")
       << " x " << s.steps
       << " steps";
  if (out.seconds > 0) text << " in " << format_number(out.seconds, 3) << " s";
  text << "\n\n";
  char line[200];
  std::snprintf(line, sizeof line, "  %8s  %14s  %30s  %14s  %14s\n", "k", "estimate", "95% interval", "median",
                ("theory (" + (s.theory_label.empty() ? std::string("none") : s.theory_label) + ")").c_str());
  text << line;
  for (const MomentRow& r : out.rows) {
    const std::string interval = "[" + text_cell(finite(r.ci_low), 6) + ", " + text_cell(finite(r.ci_high), 6) + "]";
    std::snprintf(line, sizeof line, "  %8lld  %14s  %30s  %14s  %14s\n", static_cast<long long>(r.k),
                  text_cell(finite(r.estimate), 7).c_str(), interval.c_str(), text_cell(r.median, 6).c_str(),
                  text_cell(r.theory, 7).c_str());
    text << line;
  }
  for (const std::string& w : out.warnings) text << "\n  warning: " << w << "\n";
  text << "\n  files: " << (dir / "moments.csv").string() << ", " << (dir / "simulate.json").string() << ", "
       << (dir / "variance.{png,svg}").string();
  text << ", " << (dir / "trajectories.csv").string() << ", " << (dir / "trajectory.{png,svg}").string();
  text << "\n";
  if (!rendered.rendered) text << rendered.message << "\n";
  write_output(std::nullopt, text.str());
}

/// The loop of the spec as the simulator runs it.
SimulationConfig loop_config(const SimulateSetup& s) {
  const Spec& spec = s.file.spec;
  SimulationConfig config;
  config.plant = spec.plant;
  config.L = s.loop.gain.L;
  config.chain = s.chain;
  config.channel = spec.channel;
  config.quantizer = s.quantizer;
  config.on_loss = s.hold ? SimulationConfig::OnLoss::kHold : SimulationConfig::OnLoss::kZero;
  config.trajectories = s.trajectories;
  config.steps = s.steps;
  config.seed = s.seed;
  config.threads = s.threads;
  config.record_steps = s.record;
  return config;
}

/// The first columns of trajectories.csv: trajectory, k, x1..xn, u1..um.
std::string path_columns(int n, int m) {
  std::string out = "trajectory,k";
  for (int i = 1; i <= n; ++i) out += ",x" + std::to_string(i);
  for (int j = 1; j <= m; ++j) out += ",u" + std::to_string(j);
  return out;
}

/// Whatever the estimator: five sample paths through the real loop (trajectories.csv),
/// the trajectory figure, and --log (trajectory 0).
void write_sample_paths(const SimulateSetup& s, const SimulateOptions& o, std::vector<std::string>& warnings) {
  const Spec& spec = s.file.spec;
  const SimulationConfig config = loop_config(s);
  const fs::path dir(o.out);
  const int n = spec.plant.n(), m = spec.plant.m();
  const std::int64_t shown = std::min<std::int64_t>(5, s.trajectories);
  std::ostringstream paths;
  paths << path_columns(n, m) << ",received,delta,overflow,covered\n";
  const QuantizerLayout layout = quantizer_layout(config);
  const double half_cells = layout.active ? 0.5 * layout.cells_per_dimension : 0.0;
  std::optional<TrajectoryRecord> first;
  for (std::int64_t t = 0; t < shown; ++t) {
    TrajectoryRecord rec = simulate_trajectory(config, static_cast<std::uint64_t>(t));
    for (std::int64_t k = 0; k < s.steps; ++k) {
      paths << t << "," << k;
      for (int i = 0; i < n; ++i) paths << "," << format_number(rec.x(i, k), 15);
      for (int j = 0; j < m; ++j) paths << "," << format_number(rec.u(j, k), 15);
      paths << "," << rec.received[k] << "," << format_number(rec.delta[k], 15) << "," << rec.overflow[k] << ","
            << format_number(half_cells * rec.delta[k], 15) << "\n";
    }
    if (t == 0) first = std::move(rec);
  }
  write_output((dir / "trajectories.csv").string(), paths.str());
  if (o.log) {
    std::ostringstream log;
    log << "k";
    for (int i = 1; i <= n; ++i) log << ",x" << i;
    for (int j = 1; j <= m; ++j) log << ",u" << j;
    log << ",received\n";
    for (std::int64_t k = 0; k <= s.steps; ++k) {  // the last row carries x_K (u = 0, not received)
      log << k;
      for (int i = 0; i < n; ++i) log << "," << format_number(first->x(i, k), 17);
      for (int j = 0; j < m; ++j) log << "," << (k < s.steps ? format_number(first->u(j, k), 17) : std::string("0"));
      log << "," << (k < s.steps ? first->received[k] : 0) << "\n";
    }
    write_output(*o.log, log.str());
  }
  std::ostringstream gp;
  gp << "set title " << plot::quoted(spec.name + ": a sample trajectory (x_1), quantizer " +
                                     std::string(to_string(s.quantizer))) << "\n"
     << "set xlabel 'step k'\nset ylabel 'x_1'\nset grid\nset key top right box opaque\n"
     << plot::seconds_axis(spec.plant.dt)
     << "set datafile separator ','\n";
  std::string plots = "plot 'trajectories.csv' skip 1 using ($1 == 0 ? $2 : NaN):3 with lines lw 1.5 lc rgb '#2166ac' title 'x_1'";
  if (layout.active) {
    // Columns of trajectories.csv: trajectory, k, x (n), u (m), received, delta, overflow, covered.
    const std::string overflow_col = std::to_string(5 + n + m), covered_col = std::to_string(6 + n + m);
    plots += ", 'trajectories.csv' skip 1 using ($1 == 0 ? $2 : NaN):" + covered_col +
             " with lines dt 2 lc rgb '#999999' title 'covered range (cells/2) {/Symbol D}_k', "
             "'trajectories.csv' skip 1 using ($1 == 0 ? $2 : NaN):(-$" + covered_col +
             ") with lines dt 2 lc rgb '#999999' notitle, "
             "'trajectories.csv' skip 1 using ($1 == 0 && $" + overflow_col +
             " == 1 ? $2 : NaN):3 with points pt 7 ps 0.6 lc rgb '#b2182b' title 'overflow'";
  }
  gp << plots << "\n";
  const plot::Rendered rendered = plot::render(dir, {"trajectory", gp.str()});
  if (!rendered.rendered) warnings.push_back(rendered.message);
}

/// A network spec: five sample paths of its jump system (path t is the plain Monte Carlo's
/// path t, the same draws), trajectories.csv with columns trajectory, k, x1..xn, u1..um (the
/// applied input), mode (the index of network.labels in simulate.json), and the figure.
void write_network_sample_paths(const SimulateSetup& s, const SimulateOptions& o, std::vector<std::string>& warnings) {
  const Spec& spec = s.file.spec;
  const fs::path dir(o.out);
  const int n = spec.plant.n(), m = spec.plant.m();
  const std::int64_t shown = std::min<std::int64_t>(5, s.trajectories);
  std::ostringstream paths;
  paths << path_columns(n, m) << ",mode\n";
  for (std::int64_t t = 0; t < shown; ++t) {
    const lyapunov::JumpPath path = lyapunov::jump_sample_path(*s.network, spec.plant.W, spec.plant.P0,
                                                               static_cast<int>(s.steps), s.seed, static_cast<std::uint64_t>(t));
    for (std::int64_t k = 0; k < s.steps; ++k) {
      paths << t << "," << k;
      for (int i = 0; i < n; ++i) paths << "," << format_number(path.x(i, k), 15);
      for (int j = 0; j < m; ++j) paths << "," << format_number(path.u(j, k), 15);
      paths << "," << path.modes[static_cast<std::size_t>(k)] << "\n";
    }
  }
  write_output((dir / "trajectories.csv").string(), paths.str());
  std::ostringstream gp;
  gp << "set title " << plot::quoted(spec.name + ": a sample trajectory (x_1 and the applied u_1)") << "\n"
     << "set xlabel 'step k'\nset ylabel 'x_1, u_1'\nset grid\nset key top right box opaque\n"
     << plot::seconds_axis(spec.plant.dt) << "set datafile separator ','\n"
     << "plot 'trajectories.csv' skip 1 using ($1 == 0 ? $2 : NaN):3 with lines lw 1.5 lc rgb '#2166ac' title 'x_1', "
     << "'trajectories.csv' skip 1 using ($1 == 0 ? $2 : NaN):" << 3 + n
     << " with steps lw 1 lc rgb '#b2182b' title 'u_1 (applied)'\n";
  const plot::Rendered rendered = plot::render(dir, {"trajectory", gp.str()});
  if (!rendered.rendered) warnings.push_back(rendered.message);
}

/// plain: sample paths through the real loop (quantizer, losses), the moments of
/// ||x_k||^2, the hidden overflow, divergence, the Hill tail index and the model check.
SimulationOutput run_plain(const SimulateSetup& s, const SimulateOptions& /*o*/, ProgressBar& bar) {
  SimulationConfig config = loop_config(s);
  config.progress = [&bar, &s](double fraction) {
    bar.update(fraction);
    if (s.progress) s.progress(fraction);
  };
  config.cancel = s.cancel;
  const PlainEnsembleResult r = run_plain_ensemble(config);
  config.progress = nullptr;

  SimulationOutput out;
  const double z = inverse_normal_cdf(0.975);
  for (const MomentEstimate& m : r.moments)
    out.rows.push_back({m.k, m.mean, m.mean - z * m.standard_error, m.mean + z * m.standard_error, m.median,
                        theory_at(s, m.k)});
  out.seconds = r.seconds;
  out.trajectory_steps = r.trajectory_steps;
  out.overflow_fraction = r.overflow_fraction;
  out.diverged = r.diverged;
  out.tail_index = r.tail_index;
  json check = json::array();
  for (const ModelCheck& c : r.model_check)
    check.push_back({{"k", c.k}, {"mean", c.mean}, {"ci_low", c.ci_low}, {"ci_high", c.ci_high}});
  out.model_check = r.model_check.empty() ? json(nullptr) : check;
  out.warnings = r.warnings;
  // (With the last input held, the zero-input loop's moments say nothing about the loop.)
  if (!s.hold) add_heavy_tail_warning(s, "E||x||^4", ", or use --estimator importance", out.warnings);
  const MomentEstimate& last = r.moments.back();
  out.extra["final_quantiles"] = {{"q05", last.q05}, {"q25", last.q25}, {"median", last.median},
                                  {"q75", last.q75}, {"q95", last.q95}, {"q98", last.q98},
                                  {"q99", last.q99}};
  out.extra["diverged_fraction"] = r.diverged_fraction;
  out.extra["bits_used"] = r.bits_used;
  out.extra["transmitted_steps"] = r.transmitted_steps;
  out.extra["quantizer"] = std::string(to_string(s.quantizer));
  if (!s.theory.empty() && s.theory.back() > 1e6 * std::max(1.0, s.theory.front()) && !r.diverged)
    out.warnings.push_back("the theory's E||x_k||^2 grows without bound (" +
                           (std::isfinite(s.theory.back()) ? format_number(s.theory.back(), 4) : std::string("beyond 1e308")) +
                           " at k = " + std::to_string(s.steps) + ") while the sample paths stay bounded (median " +
                           format_number(last.median, 4) + ", 95% quantile " + format_number(last.q95, 4) +
                           " of ||x_K||^2): almost-sure stability without mean-square stability");

  return out;
}

/// A network spec: plain Monte Carlo of its jump system (lyapunov::simulate_jump: counter-
/// based, the same bits for any thread count), the moments with the median, the final
/// quantiles and the Hill tail index of ||x_K|| from the per-path values.
SimulationOutput run_network_plain(const SimulateSetup& s) {
  const Plant& plant = s.file.spec.plant;
  std::vector<int> record(s.record.begin(), s.record.end());
  std::vector<std::vector<double>> per_path;
  const auto start = std::chrono::steady_clock::now();
  const lyapunov::JumpMonteCarlo mc =
      lyapunov::simulate_jump(*s.network, plant.W, plant.P0, static_cast<int>(s.steps), static_cast<int>(s.trajectories),
                              s.seed, s.threads, &record, &per_path);
  SimulationOutput out;
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  out.trajectory_steps = s.trajectories * s.steps;
  const double z = inverse_normal_cdf(0.975);
  for (std::size_t r = 0; r < record.size(); ++r) {
    const double mean = mc.mean[static_cast<std::size_t>(record[r])];
    const double se = mc.standard_error[static_cast<std::size_t>(record[r])];
    out.rows.push_back({s.record[r], mean, mean - z * se, mean + z * se, median(per_path[r]), theory_at(s, s.record[r])});
  }
  out.diverged = mc.diverged;
  if (mc.diverged) out.warnings.push_back("some sample paths left the double range: the loop diverges");
  std::vector<double> norms(per_path.back().size());
  for (std::size_t t = 0; t < norms.size(); ++t) norms[t] = std::sqrt(per_path.back()[t]);
  out.tail_index = hill_tail_index(norms, default_hill_top(static_cast<std::int64_t>(norms.size())));
  add_heavy_tail_warning(s, "E||z||^4", "", out.warnings);
  const std::vector<double> probs = {0.05, 0.25, 0.5, 0.75, 0.95, 0.98, 0.99};
  const std::vector<double> q = quantiles(per_path.back(), probs);
  out.extra["final_quantiles"] = {{"q05", q[0]}, {"q25", q[1]}, {"median", q[2]}, {"q75", q[3]},
                                  {"q95", q[4]}, {"q98", q[5]}, {"q99", q[6]}};
  const auto unbounded = std::count_if(per_path.back().begin(), per_path.back().end(), [](double e) { return !std::isfinite(e); });
  out.extra["diverged_fraction"] = double(unbounded) / double(per_path.back().size());
  out.extra["bits_used"] = nullptr;  // infinite capacity: nothing is quantized
  out.extra["network"] = {{"modes", s.network->modes()}, {"augmented_states", s.network->N()},
                          {"labels", s.network->labels}};
  return out;
}

/// The estimator section: plain Monte Carlo of the filter's random Riccati recursion
/// (design::random_riccati_monte_carlo) beside the bounds on its mean, with the tail
/// P(tr P_k > M) at M = the trace of the upper bound (else 10 times the lower bound's,
/// else 10 tr P_0).
void run_kalman_simulation(const SimulateSetup& s, const SimulateOptions& o, const GlobalOptions& global) {
  const Spec& spec = s.file.spec;
  const Plant& plant = spec.plant;
  const LossSpec& sensor = s.loop.network.sensor.loss;
  const SwitchProcess arrivals = sensor.process();
  std::optional<design::ExpectedCovarianceBounds> bounds;
  if (sensor.model == LossModel::kBernoulli)
    bounds = design::expected_covariance_bounds(plant.A, plant.C, plant.W, plant.V, 1 - sensor.p);
  const std::optional<double> lower =
      bounds && bounds->lower ? std::optional<double>(bounds->lower->trace()) : std::nullopt;
  const std::optional<double> upper =
      bounds && bounds->upper ? std::optional<double>(bounds->upper->trace()) : std::nullopt;
  const double threshold = upper ? *upper : lower ? 10 * *lower : 10 * plant.P0.trace();
  std::vector<int> record;
  for (const std::int64_t k : s.record)
    if (k >= 1) record.push_back(static_cast<int>(k));
  const design::RiccatiMonteCarlo mc = design::random_riccati_monte_carlo(
      plant.A, plant.C, plant.W, plant.V, plant.P0, arrivals, static_cast<int>(s.steps),
      static_cast<int>(s.trajectories), s.seed, s.threads, record, threshold);
  const double z = inverse_normal_cdf(0.975);
  const bool one = s.trajectories < 2;
  std::vector<std::string> warnings;
  const bool heavy = design::riccati_second_moment_infinite(plant.A, arrivals);
  if (heavy)
    warnings.push_back("heavy tails: E[(tr P_k)^2] grows without bound (runs of losses multiply P by A^r (.) A^rT "
                       "faster than they become rare): the interval of the mean cannot be trusted; read the median "
                       "and P(tr P_k > M)");
  if (one) warnings.push_back("one trajectory: no confidence interval (it needs at least 2); the intervals are left empty");
  if (mc.diverged) warnings.push_back("some paths left the double range: E[P_k] diverges (lambda below the bounds?)");

  const fs::path dir(o.out);
  std::ostringstream csv;
  csv << "k,estimate,ci_low,ci_high,median,theory,lower_bound,upper_bound,exceedance\n";
  json moments = json::array();
  for (std::size_t r = 0; r < mc.k.size(); ++r) {
    const double mean = mc.mean[r], se = mc.standard_error[r];
    const std::optional<double> lo = one ? std::nullopt : finite(mean - z * se),
                                hi = one ? std::nullopt : finite(mean + z * se);
    csv << mc.k[r] << "," << csv_cell(finite(mean)) << "," << csv_cell(lo) << "," << csv_cell(hi) << ","
        << csv_cell(finite(mc.median[r])) << ",," << csv_cell(lower) << "," << csv_cell(upper) << ","
        << format_number(mc.exceedance[r], 15) << "\n";
    moments.push_back({{"k", mc.k[r]}, {"estimate", json_cell(finite(mean))}, {"ci_low", json_cell(lo)},
                       {"ci_high", json_cell(hi)}, {"median", json_cell(finite(mc.median[r]))}, {"theory", nullptr},
                       {"exceedance", mc.exceedance[r]}});
  }
  OutputFolder staged(o.out);  // the whole set appears at once, or none of it
  write_output((dir / "moments.csv").string(), csv.str());
  std::ostringstream gp;
  gp << "set title " << plot::quoted(spec.name + ": E[tr P_k], the Kalman filter with intermittent observations") << "\n"
     << "set xlabel 'step k'\nset ylabel 'tr P_k'\nset logscale y\nset grid\nset key top left box opaque\n"
     << plot::seconds_axis(plant.dt) << "set datafile separator ','\n"
     << "plot 'moments.csv' skip 1 using 1:3:4 with filledcurves lc rgb '#c6dbef' title '95% interval', "
     << "'moments.csv' skip 1 using 1:2 with linespoints lw 2 pt 7 lc rgb '#2166ac' title 'mean (Monte Carlo)', "
     << "'moments.csv' skip 1 using 1:5 with linespoints lw 1 pt 6 lc rgb '#4d4d4d' title 'median'";
  if (lower) gp << ", " << format_number(*lower, 15) << " with lines dt 2 lw 2 lc rgb '#1b7837' title 'lower bound (tr S)'";
  if (upper) gp << ", " << format_number(*upper, 15) << " with lines dt 2 lw 2 lc rgb '#b2182b' title 'upper bound (tr MARE)'";
  gp << "\n";
  const plot::Rendered rendered = plot::render(dir, {"variance", gp.str()});
  if (!rendered.rendered) warnings.push_back(rendered.message);

  json doc = provenance(s.file, "simulate");
  doc["estimator"] = std::string(to_string(MonteCarloEstimator::kPlain));
  doc["seed"] = s.seed;
  doc["threads"] = s.threads;
  doc["trajectories"] = s.trajectories;
  doc["steps"] = s.steps;
  doc["trajectory_steps"] = s.trajectories * s.steps;
  doc["seconds"] = mc.seconds;
  doc["steps_per_second"] = mc.seconds > 0 ? json(double(s.trajectories * s.steps) / mc.seconds) : json(nullptr);
  doc["final"] = {{"k", mc.k.back()}, {"mean", moments.back()["estimate"]}, {"ci_low", moments.back()["ci_low"]},
                  {"ci_high", moments.back()["ci_high"]}, {"median", moments.back()["median"]}};
  doc["theory_final"] = nullptr;
  doc["theory"] = nullptr;
  doc["overflow_fraction"] = nullptr;
  doc["diverged"] = mc.diverged;
  doc["diverged_fraction"] = mc.diverged_fraction;
  doc["final_quantiles"] = {{"q05", json_cell(finite(mc.final_quantiles[0]))}, {"q25", json_cell(finite(mc.final_quantiles[1]))},
                            {"median", json_cell(finite(mc.final_quantiles[2]))}, {"q75", json_cell(finite(mc.final_quantiles[3]))},
                            {"q95", json_cell(finite(mc.final_quantiles[4]))}};
  doc["bits_used"] = nullptr;
  doc["tail_index"] = nullptr;
  doc["tail_index_theory"] = nullptr;
  doc["model_check"] = nullptr;
  doc["fourth_moment"] = {{"verdict", std::string(to_string(heavy ? lyapunov::FourthMomentVerdict::kInfinite
                                                                  : lyapunov::FourthMomentVerdict::kUndetermined))},
                          {"rho", nullptr},
                          {"method", "runs of losses: rho(diag(loss) T) rho(A)^4 >= 1 (the second moment of tr P_k)"}};
  doc["warnings"] = warnings;
  doc["moments"] = moments;
  doc["kalman"] = {{"quantity", "tr P_k, the filter's prediction error covariance P_{k|k-1}"},
                   {"arrival_probability", sensor.model == LossModel::kBernoulli ? json(1 - sensor.p) : json(nullptr)},
                   {"expected_covariance_lower_trace", json_cell(lower)},
                   {"expected_covariance_upper_trace", json_cell(upper)},
                   {"threshold", threshold}};
  write_output((dir / "simulate.json").string(), doc.dump(2) + "\n");
  staged.commit();
  if (global.json) {
    write_output(std::nullopt, doc.dump(2) + "\n");
    return;
  }
  std::ostringstream text;
  text << "covop simulate: " << spec.name << ", the Kalman filter's random Riccati recursion, seed " << s.seed << ", "
       << s.trajectories << " paths x " << s.steps << " steps in " << format_number(mc.seconds, 3) << " s\n";
  text << "  bounds on lim E[tr P_k]: " << (lower ? format_number(*lower, 7) : std::string("-")) << " <= . <= "
       << (upper ? format_number(*upper, 7) : std::string("-")) << "\n\n";
  char line[200];
  std::snprintf(line, sizeof line, "  %8s  %14s  %30s  %14s  %16s\n", "k", "mean tr P_k", "95% interval", "median",
                ("P(tr P > " + format_number(threshold, 4) + ")").c_str());
  text << line;
  for (std::size_t r = 0; r < mc.k.size(); ++r) {
    const std::string interval = "[" + text_cell(moments[r]["ci_low"].is_null() ? std::nullopt : std::optional<double>(moments[r]["ci_low"].get<double>()), 6) +
                                 ", " + text_cell(moments[r]["ci_high"].is_null() ? std::nullopt : std::optional<double>(moments[r]["ci_high"].get<double>()), 6) + "]";
    std::snprintf(line, sizeof line, "  %8d  %14s  %30s  %14s  %16s\n", mc.k[r], text_cell(finite(mc.mean[r]), 7).c_str(),
                  interval.c_str(), text_cell(finite(mc.median[r]), 6).c_str(), format_number(mc.exceedance[r], 4).c_str());
    text << line;
  }
  for (const std::string& w : warnings) text << "\n  warning: " << w << "\n";
  text << "\n  files: " << (dir / "moments.csv").string() << ", " << (dir / "simulate.json").string() << ", "
       << (dir / "variance.{png,svg}").string() << "\n";
  write_output(std::nullopt, text.str());
}

SimulationOutput compute_simulation(const SimulateSetup& setup, bool quiet);

void run_simulate(const SimulateOptions& o, const GlobalOptions& global) {
  const SimulateSetup setup = prepare_simulation(o);
  if (setup.kalman) {
    run_kalman_simulation(setup, o, global);
    return;
  }
  SimulationOutput out = compute_simulation(setup, o.quiet);
  OutputFolder staged(o.out);  // the whole set appears at once, or none of it
  if (setup.network)
    write_network_sample_paths(setup, o, out.warnings);
  else
    write_sample_paths(setup, o, out.warnings);  // the paper loop's paths
  write_outputs(setup, out, o, global);
  staged.commit();
}

}  // namespace

json simulate_document(const SimulateSetup& setup) {
  if (setup.kalman)
    throw InputError("estimator", "the Kalman filter's random Riccati recursion is simulated by `covop simulate` only "
                                  "in this version");
  return simulation_json(setup, compute_simulation(setup, true));
}

namespace {

/// Runs the setup's estimator and adds the warnings every run gets (no files).
SimulationOutput compute_simulation(const SimulateSetup& setup, bool quiet) {
  SimulationOutput out;
  {
    ProgressBar bar(quiet);
    const bool plain = setup.estimator == MonteCarloEstimator::kPlain;
    out = plain ? (setup.network ? run_network_plain(setup) : run_plain(setup, SimulateOptions{}, bar))
                : run_switch_estimator(setup, bar);
    if (setup.network && !plain)
      out.extra["network"] = {{"modes", setup.network->modes()}, {"augmented_states", setup.network->N()},
                              {"labels", setup.network->labels}};
  }
  if (setup.trajectories < 2 && setup.estimator != MonteCarloEstimator::kEnumerate) {
    // One path gives an estimate but no error bar: its interval is empty, not an explosion.
    for (MomentRow& r : out.rows) r.ci_low = r.ci_high = std::numeric_limits<double>::quiet_NaN();
    out.warnings.push_back("one trajectory: no confidence interval (it needs at least 2); the intervals are left empty");
  }
  for (const MomentRow& r : out.rows)
    // (A withheld interval is NaN here, an overflowed one infinite.)
    if (!std::isfinite(r.estimate) || std::isinf(r.ci_low) || std::isinf(r.ci_high)) {
      out.warnings.push_back("some estimates or intervals exceed the double range (from step " + std::to_string(r.k) +
                             "): they are left empty (null); the loop's second moment explodes there");
      break;
    }
  return out;
}

}  // namespace

void register_simulate(CLI::App& app, GlobalOptions& global) {
  auto o = std::make_shared<SimulateOptions>();
  CLI::App* cmd = app.add_subcommand("simulate", "Monte Carlo second moments with heavy-tail-aware estimators");
  cmd->add_option("spec", o->spec, "spec file (JSON)")->required();
  cmd->add_option("--trajectories", o->trajectories, "paths (default: the spec's simulation.trajectories)");
  cmd->add_option("--steps", o->steps, "steps per path (default: the spec's simulation.steps)");
  cmd->add_option("--threads", o->threads, "threads (results identical for any count)");
  cmd->add_option("--seed", o->seed, "seed of the Philox streams (default: the spec's)");
  // (_no_stream: CLI11 would render the default with covop's to_string, found by ADL.)
  cmd->add_option_no_stream("--estimator", o->estimator, "plain|conditional|importance|enumerate (default plain)")
      ->transform(enum_words(kMonteCarloEstimators, "estimator"))
      ->type_name("TEXT");
  cmd->add_option("--quantizer", o->quantizer, "ideal|finite|zoom (default: the spec's)");
  cmd->add_option("--record", o->record, "steps to record, comma-separated (default: 10 log-spaced and the last)");
  cmd->add_option("--on-loss", o->on_loss, "zero (the paper) | hold (last input; outside the theory)");
  cmd->add_option("--out", o->out, "output folder (default out; created if missing)");
  cmd->add_option("--log", o->log, "write one trajectory as CSV k,x1..xn,u1..um,received");
  cmd->add_flag("--quiet", o->quiet, "no progress bar");
  cmd->add_flag("--json", global.json, "print simulate.json to stdout");
  cmd->callback([o, &global] { run_simulate(*o, global); });
}

}  // namespace covop::app
