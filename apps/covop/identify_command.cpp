// `covop identify LOG.csv [--write-spec SPEC] [--columns k=t,x1=pos,...,received=ok]
//   [--model bernoulli|markov] [--robust none|huber|cauchy] [--robust-scale S]
//   [--allow-partial-state] [--order N] [--past F] [--markov-horizon H] [--name NAME] [--json]`
// A spec estimated from a logged run. A state log (k,x1..xn,u1..um,received): A, B by
// least squares with Ceres, W from the residuals, the loss model from the received
// column, L from the received steps (estimators and their assumptions:
// design/identify.hpp). An output log (k,y1..yp,u1..um[,received], recognised by its y1
// column, or a y1 role in --columns): A, B, C, K by VARX + Ho-Kalman, W, V by
// autocovariance least squares, a Kalman estimator and an LQR gain in the spec
// (design/subspace.hpp).
#include <algorithm>
#include <cmath>
#include <complex>
#include <filesystem>
#include <memory>
#include <sstream>

#include "cli_common.hpp"
#include "commands.hpp"
#include "covop/core/errors.hpp"
#include "covop/core/json_io.hpp"
#include "covop/core/version.hpp"
#include "covop/design/identify.hpp"
#include "covop/design/subspace.hpp"

namespace covop::app {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;

struct IdentifyOptions {
  std::string log;
  std::optional<std::string> write_spec;
  std::optional<std::string> columns;
  bool allow_partial_state = false;
  std::string model = "bernoulli";
  std::string robust = "none";
  double robust_scale = 1;
  std::optional<std::string> name;
  std::optional<int> order;   ///< output logs only
  std::optional<int> past;    ///< output logs only
  std::optional<int> markov_horizon;  ///< output logs only
};

/// The flags, checked before any work (InputError naming the flag).
design::IdentificationOptions check_flags(const IdentifyOptions& o) {
  design::IdentificationOptions options;
  options.loss_model = loss_model_from_string(o.model, "--model", design::kIdentifiableLossModels);
  options.robust_loss = design::robust_loss_from_string(o.robust, "--robust");
  if (!(std::isfinite(o.robust_scale) && o.robust_scale > 0))
    throw InputError("--robust-scale", "must be finite and > 0, got " + format_number(o.robust_scale));
  options.robust_scale = o.robust_scale;
  options.allow_partial_state = o.allow_partial_state;
  if (!o.write_spec) return options;
  const fs::path spec(*o.write_spec);
  if (spec.empty()) throw InputError("--write-spec", "expected a file name");
  if (spec.has_parent_path() && !fs::is_directory(spec.parent_path()))
    throw InputError("--write-spec", "folder '" + spec.parent_path().string() + "' does not exist");
  if (fs::is_directory(spec)) throw InputError("--write-spec", "'" + spec.string() + "' is a folder; give a file name");
  check_output_file(*o.write_spec, "--write-spec");
  return options;
}

/// "1.2003 +- 0.0021" entries, one row per line.
std::string with_errors(const Matrix& M, const Matrix& se) {
  std::ostringstream out;
  for (Eigen::Index i = 0; i < M.rows(); ++i) {
    out << "    [";
    for (Eigen::Index j = 0; j < M.cols(); ++j) {
      char cell[64];
      std::snprintf(cell, sizeof cell, "%s%10.6g +- %-9.2g", j ? "  " : " ", M(i, j), se(i, j));
      out << cell;
    }
    out << " ]\n";
  }
  return out.str();
}

/// The written spec's name: --name, else <log stem>-identified.
std::string spec_name(const IdentifyOptions& o) {
  return o.name ? *o.name : fs::path(o.log).stem().string() + "-identified";
}

/// Writes the identified spec (validated by parse_spec when built) with --write-spec, all or
/// nothing: not at all when the fit did not converge (exit 1, saying so).
template <class Build>
void write_spec(const IdentifyOptions& o, const Summary& summary, const std::string& failure, Build build) {
  if (!summary.converged())
    throw std::runtime_error(failure + " (" + std::string(to_string(summary.termination)) + ": " + summary.message +
                             "); no spec written");
  const json spec = build();
  if (o.write_spec) write_output(*o.write_spec, spec.dump(2) + "\n");
}

/// The keys every identify document starts with.
json header(const IdentifyOptions& o, const std::string& kind, const std::string& hash, const std::string& name) {
  return {{"covop_version", kVersion}, {"command", "identify"}, {"kind", kind}, {"log_path", o.log},
          {"log_hash", hash}, {"name", name}};
}

json loss_to_json(const design::LossEstimate& loss) {
  return {{"model", std::string(covop::to_string(loss.model))},
          {"p", finite_number(loss.p, "loss.p")},
          {"p_se", finite_number(loss.p_se, "loss.p_se")},
          {"q", number_or_null(loss.q, "loss.q")},
          {"q_se", number_or_null(loss.q_se, "loss.q_se")},
          {"steps", loss.steps},
          {"off_steps", loss.off_steps},
          {"on_pairs", loss.model == LossModel::kMarkov ? json(loss.on_pairs) : json(nullptr)},
          {"off_pairs", loss.model == LossModel::kMarkov ? json(loss.off_pairs) : json(nullptr)},
          {"initial_off", loss.initial_off}};
}

/// Flags that only one kind of log takes: InputError naming the flag otherwise.
void check_flags_for_kind(const IdentifyOptions& o, bool output_log) {
  if (output_log) {
    const char* state_only = o.robust != "none" ? "--robust"
                             : o.robust_scale != 1 ? "--robust-scale"
                             : o.allow_partial_state ? "--allow-partial-state" : nullptr;
    if (state_only)
      throw InputError(state_only, "applies to state logs (k,x1..xn,u1..um,received) only; '" + o.log +
                                       "' is an output log (y columns)");
    return;
  }
  const char* output_only = o.order ? "--order" : o.past ? "--past" : o.markov_horizon ? "--markov-horizon" : nullptr;
  if (output_only)
    throw InputError(output_only, "applies to output logs (k,y1..yp,u1..um[,received]) only; '" + o.log +
                                      "' is a state log (x columns)");
}

json complex_to_json(std::complex<double> value, std::complex<double> se, const std::string& what) {
  return {{"re", finite_number(value.real(), what + ".re")},
          {"im", finite_number(value.imag(), what + ".im")},
          {"re_se", finite_number(se.real(), what + ".re_se")},
          {"im_se", finite_number(se.imag(), what + ".im_se")}};
}

std::string format_complex(std::complex<double> value) {
  if (value.imag() == 0) return format_number(value.real(), 6);
  return format_number(value.real(), 6) + (value.imag() < 0 ? " - " : " + ") + format_number(std::abs(value.imag()), 6) + "i";
}

void run_identify_output(const IdentifyOptions& o, const GlobalOptions& global) {
  design::OutputIdentificationOptions options;
  options.loss_model = loss_model_from_string(o.model, "--model", design::kIdentifiableLossModels);
  options.order = o.order;
  options.past = o.past;
  if (o.markov_horizon) options.markov_horizon = *o.markov_horizon;
  // identify_output() names its options (OutputIdentificationOptions.past); main words
  // them as the flags (cli_wording).
  options.validate();
  const design::OutputLogData log = design::read_output_log_csv(o.log, o.columns);
  const design::OutputIdentification id = design::identify_output(log, options);
  const std::string name = spec_name(o);
  write_spec(o, id.summary, "Ceres did not converge on W, V", [&] { return design::identified_output_spec(id, name); });

  if (global.json) {
    json doc = header(o, "output", log.hash, name);
    doc["p"] = log.p();
    doc["m"] = log.m();
    doc["samples"] = id.samples;
    doc["order"] = id.order;
    doc["order_given"] = id.order_given;
    doc["past_window"] = id.past_window;
    doc["past_given"] = id.past_given;
    doc["A"] = matrix_to_json(id.A);
    doc["B"] = matrix_to_json(id.B);
    doc["C"] = matrix_to_json(id.C);
    doc["K"] = matrix_to_json(id.K);
    doc["innovation_covariance"] = matrix_to_json(id.innovation_covariance);
    doc["W"] = matrix_to_json(id.W);
    doc["V"] = matrix_to_json(id.V);
    doc["P0"] = matrix_to_json(id.P0);
    json singular = json::array();
    for (Eigen::Index i = 0; i < id.hankel_singular_values.size(); ++i)
      singular.push_back(finite_number(id.hankel_singular_values(i), "hankel_singular_values"));
    doc["hankel_singular_values"] = singular;
    doc["order_threshold"] = finite_number(id.order_threshold, "order_threshold");
    json markov = json::array();
    for (const design::MarkovParameter& h : id.markov_parameters)
      markov.push_back({{"k", h.k}, {"value", matrix_to_json(h.value)}, {"standard_error", matrix_to_json(h.standard_error)}});
    doc["markov_parameters"] = markov;
    json eigenvalues = json::array();
    for (std::size_t i = 0; i < id.eigenvalues.size(); ++i)
      eigenvalues.push_back(complex_to_json(id.eigenvalues[i], id.eigenvalue_standard_errors[i], "eigenvalues"));
    doc["eigenvalues"] = eigenvalues;
    json scan = json::array();
    for (const auto& [f, aic] : id.past_scan) scan.push_back({{"f", f}, {"aic", finite_number(aic, "past_scan.aic")}});
    doc["past_scan"] = scan;
    doc["noise_identifiable"] = id.noise_identifiable;
    doc["als"] = {{"rank", id.als_rank},
                  {"unknowns", id.als_unknowns},
                  {"lags", id.als_lags},
                  {"relative_misfit", finite_number(id.als_relative_misfit, "als.relative_misfit")}};
    doc["loss"] = id.loss_estimated ? loss_to_json(id.loss) : json(nullptr);
    doc["summary"] = {{"method", id.summary.method_used},
                      {"method_requested", id.summary.method_requested},
                      {"termination", std::string(to_string(id.summary.termination))},
                      {"iterations", id.summary.iterations},
                      {"relative_residual", finite_number(id.summary.relative_residual, "summary.relative_residual")},
                      {"seconds", finite_number(id.summary.seconds, "summary.seconds")},
                      {"message", id.summary.message}};
    doc["warnings"] = id.warnings;
    doc["spec_path"] = o.write_spec ? json(*o.write_spec) : json(nullptr);
    write_output(std::nullopt, doc.dump(2) + "\n");
    return;
  }
  std::ostringstream text;
  text << "covop identify: " << o.log << " (" << log.hash << "), output log, " << id.samples << " samples, p = " << log.p()
       << ", m = " << log.m() << "\n"
       << "  method: " << id.summary.method_used << "\n"
       << "  past window f = " << id.past_window << (id.past_given ? " (given)" : " (AIC)") << ", order n = " << id.order
       << (id.order_given ? " (given)" : " (Hankel singular values above " + format_number(id.order_threshold, 3) + ")")
       << "\n  Hankel singular values:";
  for (Eigen::Index i = 0; i < std::min<Eigen::Index>(id.hankel_singular_values.size(), 12); ++i)
    text << " " << format_number(id.hankel_singular_values(i), 4);
  if (id.hankel_singular_values.size() > 12) text << " ...";
  text << "\n\n  A: " << format_matrix(id.A, 6) << "\n  B: " << format_matrix(id.B, 6) << "\n  C: "
       << format_matrix(id.C, 6) << "\n  K (Kalman predictor gain): " << format_matrix(id.K, 6)
       << "\n  innovation covariance: " << format_matrix(id.innovation_covariance, 6) << "\n  eigenvalues of A (+- SE):";
  for (std::size_t i = 0; i < id.eigenvalues.size(); ++i)
  {
    const std::complex<double> se = id.eigenvalue_standard_errors[i];
    text << (i ? "," : "") << " " << format_complex(id.eigenvalues[i]) << " (+- " << format_number(se.real(), 2);
    if (id.eigenvalues[i].imag() != 0) text << ", " << format_number(se.imag(), 2) << "i";
    text << ")";
  }
  text << "\n  Markov parameters h_k = C A^(k-1) B (+- standard error):\n";
  for (const design::MarkovParameter& h : id.markov_parameters)
    text << "  k = " << h.k << ":\n" << with_errors(h.value, h.standard_error);
  text << "  W: " << format_matrix(id.W, 6) << "\n  V: " << format_matrix(id.V, 6) << "\n  W, V "
       << (id.noise_identifiable ? "identified" : "NOT identifiable from outputs (one consistent choice)") << ": ALS rank "
       << id.als_rank << " of " << id.als_unknowns << " unknowns, lags 0.." << id.als_lags << ", relative misfit "
       << format_number(id.als_relative_misfit, 3) << "\n"
       << "  P0 = the steady-state prediction error covariance (not identifiable)\n";
  if (id.loss_estimated) {
    const design::LossEstimate& loss = id.loss;
    text << "  loss (" << covop::to_string(loss.model) << "): p = " << format_number(loss.p, 6) << " +- "
         << format_number(loss.p_se, 2);
    if (loss.q) text << ", q = " << format_number(*loss.q, 6) << " +- " << format_number(*loss.q_se, 2);
    text << "  (" << loss.off_steps << " of " << loss.steps << " steps OFF)\n";
  } else {
    text << "  loss: no received column; the spec has a lossless link (bernoulli, p = 0)\n";
  }
  text << "  gain: not identifiable from an output log; the spec designs LQR with Q = I, R = I\n"
       << "  channel: capacity is not identifiable from a log; the spec has infinite capacity\n"
       << "  ceres (W, V): " << id.summary.brief() << "\n";
  for (const std::string& warning : id.warnings) text << "  warning: " << warning << "\n";
  if (o.write_spec)
    text << "\n  spec written to " << *o.write_spec << " (name " << name << ")\n";
  else
    text << "\n  no spec written (give --write-spec FILE to write one)\n";
  write_output(std::nullopt, text.str());
}

void run_identify(const IdentifyOptions& o, const GlobalOptions& global) {
  const bool output_log = design::is_output_log_csv(o.log, o.columns);
  check_flags_for_kind(o, output_log);
  if (output_log) {
    check_flags(o);  // --model, --write-spec
    run_identify_output(o, global);
    return;
  }
  const design::IdentificationOptions options = check_flags(o);
  const design::LogData log = design::read_log_csv(o.log, o.columns);
  const design::Identification id = design::identify(log, options);  // errors worded as flags by main
  const std::string name = spec_name(o);
  write_spec(o, id.summary, "Ceres did not converge", [&] { return design::identified_spec(id, name); });

  if (global.json) {
    json doc = header(o, "state", log.hash, name);
    doc["n"] = log.n();
    doc["m"] = log.m();
    doc["transitions"] = id.transitions;
    doc["A"] = matrix_to_json(id.A);
    doc["A_se"] = matrix_to_json(id.A_se);
    doc["B"] = matrix_to_json(id.B);
    doc["B_se"] = matrix_to_json(id.B_se);
    doc["W"] = matrix_to_json(id.W);
    doc["P0"] = matrix_to_json(id.P0);
    doc["loss"] = loss_to_json(id.loss);
    doc["gain"] = id.gain ? json{{"L", matrix_to_json(id.gain->L)},
                                 {"relative_residual", finite_number(id.gain->relative_residual, "gain.relative_residual")},
                                 {"rows", id.gain->rows}}
                          : json(nullptr);
    doc["robust"] = {{"loss", std::string(design::to_string(id.robust_loss))},
                     {"scale", id.robust_loss == design::RobustLoss::kNone ? json(nullptr) : json(id.robust_scale)}};
    doc["summary"] = {{"method", id.summary.method_used},
                      {"method_requested", id.summary.method_requested},
                      {"termination", std::string(to_string(id.summary.termination))},
                      {"iterations", id.summary.iterations},
                      {"relative_residual", finite_number(id.summary.relative_residual, "summary.relative_residual")},
                      {"seconds", finite_number(id.summary.seconds, "summary.seconds")},
                      {"message", id.summary.message}};
    const auto& t = id.full_state;
    doc["full_state"] = {{"passed", t.passed},
                         {"reason", t.passed ? json(nullptr) : json(t.reason)},
                         {"allowed_partial", !t.passed && o.allow_partial_state},
                         {"whiteness_statistic", finite_number(t.whiteness_statistic, "full_state.whiteness_statistic")},
                         {"whiteness_dof", t.whiteness_dof},
                         {"whiteness_z", finite_number(t.whiteness_z, "full_state.whiteness_z")},
                         {"gain_lag_z", t.gain_lag_z && std::isfinite(*t.gain_lag_z) ? json(*t.gain_lag_z) : json(nullptr)},
                         {"gain_lag_explained", number_or_null(t.gain_lag_explained, "full_state.gain_lag_explained")},
                         {"threshold_z", design::kFullStateZ}};
    doc["critical_p"] = id.critical_p ? json{{"estimate", id.critical_p->estimate},
                                             {"lower", id.critical_p->lower},
                                             {"upper", id.critical_p->upper},
                                             {"standard_error", id.critical_p->standard_error},
                                             {"draws", id.critical_p->draws},
                                             {"method", id.critical_p->method}}
                                      : json(nullptr);
    doc["warnings"] = id.warnings;
    doc["spec_path"] = o.write_spec ? json(*o.write_spec) : json(nullptr);
    write_output(std::nullopt, doc.dump(2) + "\n");
    return;
  }
  std::ostringstream text;
  text << "covop identify: " << o.log << " (" << log.hash << "), " << id.transitions << " transitions, n = " << log.n()
       << ", m = " << log.m() << "\n\n"
       << "  A (+- standard error):\n" << with_errors(id.A, id.A_se)
       << "  B (+- standard error):\n" << with_errors(id.B, id.B_se)
       << "  W (residual covariance): " << format_matrix(id.W, 6) << "\n"
       << "  P0 = W (the initial covariance is not identifiable from one trajectory)\n";
  const design::LossEstimate& loss = id.loss;
  text << "  loss (" << covop::to_string(loss.model) << "): p = " << format_number(loss.p, 6) << " +- "
       << format_number(loss.p_se, 2);
  if (loss.q) text << ", q = " << format_number(*loss.q, 6) << " +- " << format_number(*loss.q_se, 2);
  text << "  (" << loss.off_steps << " of " << loss.steps << " steps OFF)\n";
  if (id.gain)
    text << "  gain: L = " << format_matrix(id.gain->L, 6) << " (least squares over " << id.gain->rows
         << " received steps, relative residual " << format_number(id.gain->relative_residual, 3) << ")\n";
  else
    text << "  gain: not identifiable from the log; the spec designs LQR with Q = I, R = I\n";
  text << "  channel: capacity is not identifiable from a log; the spec has infinite capacity\n";
  if (id.critical_p)
    text << "  p* (exact for the estimated model) = " << format_number(id.critical_p->estimate, 6) << ", 95 % interval ["
         << format_number(id.critical_p->lower, 6) << ", " << format_number(id.critical_p->upper, 6) << "] ("
         << id.critical_p->method << ")\n";
  text << "  full state: " << (id.full_state.passed ? "consistent" : "NOT consistent")
       << " (residual whiteness z = " << format_number(id.full_state.whiteness_z, 3);
  if (id.full_state.gain_lag_z && std::isfinite(*id.full_state.gain_lag_z))
    text << ", gain lag z = " << format_number(*id.full_state.gain_lag_z, 3);
  text << "; refused above " << format_number(design::kFullStateZ) << ")\n"
       << "  ceres: " << id.summary.brief() << "\n";
  for (const std::string& warning : id.warnings) text << "  warning: " << warning << "\n";
  if (o.write_spec)
    text << "\n  spec written to " << *o.write_spec << " (name " << name << ")\n";
  else
    text << "\n  no spec written (give --write-spec FILE to write one)\n";
  write_output(std::nullopt, text.str());
}

}  // namespace

void register_identify(CLI::App& app, GlobalOptions& global) {
  auto o = std::make_shared<IdentifyOptions>();
  CLI::App* cmd = app.add_subcommand("identify", "Estimate a spec (A, B, W, losses, gain; or A, B, C, W, V from outputs) from a logged run");
  cmd->add_option("log", o->log,
                  "log file: CSV k,x1..xn,u1..um,received (a state log, as `covop simulate --log` writes) or "
                  "k,y1..yp,u1..um[,received] (an output log)")
      ->required();
  cmd->add_option("--write-spec", o->write_spec, "write the identified spec here (all or nothing; optional)");
  cmd->add_option("--columns", o->columns,
                  "map a log with its own header: covop=log pairs, e.g. k=t,x1=pos,x2=vel,u1=force,received=ok "
                  "(an output log: y1=.. in place of x1=.., received optional)");
  cmd->add_flag("--allow-partial-state", o->allow_partial_state,
                "identify a log that fails the full-state test anyway (with a loud warning)");
  cmd->add_option("--model", o->model, "loss model: bernoulli (default) | markov");
  cmd->add_option("--robust", o->robust, "robust loss: none (default) | huber | cauchy");
  cmd->add_option("--robust-scale", o->robust_scale, "scale a of the robust loss, in units of ||r_k||_2 (default 1)");
  cmd->add_option("--order", o->order, "output logs: the state dimension n (default: Hankel singular values above the noise level)");
  cmd->add_option("--past", o->past, "output logs: the VARX past window f >= 3 (default: AIC over [f_min, min(30, N / (10 (m + p)))])");
  cmd->add_option("--markov-horizon", o->markov_horizon, "output logs: Markov parameters h_1..h_H reported (default 10)");
  cmd->add_option("--name", o->name, "the spec's name (default: <log stem>-identified)");
  cmd->add_flag("--json", global.json, "JSON output");
  cmd->callback([o, &global] { run_identify(*o, global); });
}

}  // namespace covop::app
