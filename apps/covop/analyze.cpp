#include "analyze.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <vector>

#include "covop/core/errors.hpp"
#include "covop/core/json_io.hpp"
#include "covop/core/linalg.hpp"
#include "covop/core/version.hpp"

namespace covop::app {

using nlohmann::json;
namespace paper = lyapunov::paper;
namespace scalar_exact = lyapunov::scalar_exact;

namespace {

/// The critical value along the sensor's p of the paper's Bernoulli loop, as the jump
/// system's result: the same family (the sensor link's i.i.d. losses, zero input), so
/// the same number, computed once.
lyapunov::JumpCritical as_jump_critical(const lyapunov::CriticalProbability& c) {
  lyapunov::JumpCritical out;
  out.critical = c.critical_p;
  out.candidates = c.candidates;
  out.admissible = c.admissible;
  out.certified = c.summary.converged();
  out.summary = c.summary;
  return out;
}

/// Above this many svec unknowns (modes x N(N+1)/2) the shorthand's Markov loop gets no
/// default critical values along p and q: the mode-coupled pencil is a dense QZ of that
/// order (seconds at 1600), while analyze of the paper's loop takes milliseconds there.
/// --along asks for one anyway.
constexpr int kShorthandCriticalMaxUnknowns = 1000;

Analysis::NetworkPart network_part(const Analysis& a, const std::optional<std::string>& along) {
  Analysis::NetworkPart net;
  const design::Loop& loop = a.loop;
  std::vector<std::string> paths = loop.parameter_paths();
  if (along) {
    loop.family(*along, "--along");  // validates the path, naming the allowed ones
    paths = {*along};
  }
  net.system = loop.jump_system();
  net.lq_cost_weights = loop.cost_source;
  // The paper's loop (the shorthand, or a network section that is the paper's loop): its
  // numbers come from the paper sections' own solves.
  const JumpSystem& system = net.system;
  // (Not when a lossless actuator link holds its input: that adds u_{k-1} to the state.)
  const bool shorthand =
      (loop.shorthand.has_value() || loop.loss_source == design::Loop::LossSource::kNone) && system.N() == system.n;
  if (shorthand && a.operator_spectral_radius) {
    // The paper's Bernoulli loop: its modes are i.i.d., so Q_j = pi_j P with P the
    // Bernoulli steady state already solved (the jump operator is the Bernoulli one).
    net.operator_spectral_radius = *a.operator_spectral_radius;
    if (a.steady_state && a.steady_state->P.size() > 0) {
      lyapunov::JumpSteadyState steady;
      const Vector pi = system.stationary();
      for (int j = 0; j < system.modes(); ++j) steady.modes.push_back(pi(j) * a.steady_state->P);
      steady.augmented = steady.state = a.steady_state->P;
      steady.spectral_radius = net.operator_spectral_radius;
      steady.summary = a.steady_state->summary;
      net.steady_state = std::move(steady);
    }
  } else if (shorthand && a.markov && system.modes() == 2) {
    // The paper's Markov loop: mode 0 is ON (delivered), mode 1 OFF (lost), the operator
    // the Markov one, its mode-conditioned steady state already solved.
    net.operator_spectral_radius = a.markov->operator_spectral_radius;
    if (a.markov->steady_state && a.markov->steady_state->total.size() > 0) {
      lyapunov::JumpSteadyState steady;
      steady.modes = {a.markov->steady_state->closed, a.markov->steady_state->open};
      steady.augmented = steady.state = a.markov->steady_state->total;
      steady.spectral_radius = net.operator_spectral_radius;
      steady.summary = a.markov->steady_state->summary;
      net.steady_state = std::move(steady);
    }
  } else {
    // The steady-state solve decides rho first: one spectral radius for both.
    net.steady_state = lyapunov::jump_steady_state(system);
    net.operator_spectral_radius = net.steady_state->spectral_radius;
  }
  if (!net.operator_spectral_radius.summary.converged())
    throw std::runtime_error("network spectral radius failed: " + net.operator_spectral_radius.summary.brief());
  net.mean_square_stable = net.operator_spectral_radius.value < 1.0;
  if (!net.mean_square_stable) net.steady_state.reset();
  if (net.steady_state && !net.steady_state->modes.empty())
    net.lq_cost = lyapunov::jump_lq_cost(system, *net.steady_state, loop.cost.Q, loop.cost.R);
  const int unknowns = system.modes() * system.N() * (system.N() + 1) / 2;
  for (const std::string& path : paths) {
    if (shorthand && loop.network.sensor.loss.model == LossModel::kBernoulli && path == "network.sensor.loss.p") {
      net.critical.emplace_back(path, as_jump_critical(a.critical));
    } else if (shorthand && !along && unknowns > kShorthandCriticalMaxUnknowns) {
      lyapunov::JumpCritical skipped;
      skipped.summary.method_requested = "auto";
      skipped.summary.termination = Termination::kNotRun;
      skipped.summary.message = "not computed by default above " + std::to_string(kShorthandCriticalMaxUnknowns) +
                                " svec unknowns (this loop has " + std::to_string(unknowns) +
                                "): ask for it with --along " + path;
      net.critical.emplace_back(path, std::move(skipped));
    } else {
      net.critical.emplace_back(path, lyapunov::jump_critical_parameter(loop.family(path)));
    }
  }
  // The paper's loop: losses on the sensor link only, zero input, Bernoulli or two-state.
  if (loop.is_paper_loop()) net.paper_model = loop.network.sensor.loss.model;
  return net;
}

}  // namespace

Analysis run_analysis(const std::string& spec_path, const LossOverrides& overrides,
                      const std::optional<std::string>& along) {
  return run_analysis(load_spec_with_overrides(spec_path, overrides), along);
}

Analysis run_analysis(SpecFile file, const std::optional<std::string>& along) {
  Analysis a;
  a.spec = std::move(file);
  const Spec& spec = a.spec.spec;
  const Plant& plant = spec.plant;
  a.loop = design::resolve_loop(spec);
  a.gain = a.loop.gain;
  a.closed_loop = plant.A - plant.B * a.gain.L;
  a.A_spectral_norm = spectral_norm(plant.A);
  a.closed_loop_spectral_norm = spectral_norm(a.closed_loop);
  a.A_spectral_radius = spectral_radius(plant.A);
  a.closed_loop_spectral_radius = spectral_radius(a.closed_loop);

  a.critical = lyapunov::critical_loss_probability(plant.A, a.closed_loop);
  a.theorem7 = paper::theorem7(plant.A, a.closed_loop);
  // The paper's sections speak for the paper's loop, given as `loss` or as a network section.
  const std::optional<LossSpec>& paper_loss = a.loop.shorthand;
  if (paper_loss && paper_loss->model == LossModel::kBernoulli) a.bernoulli_p = paper_loss->p;

  const bool scalar = plant.scalar();
  const double alpha = plant.A(0, 0);
  const double b = plant.B(0, 0);
  const double l = a.gain.L(0, 0);
  const double c = a.closed_loop(0, 0);
  if (scalar) a.almost_sure_critical_p = scalar_exact::almost_sure_critical_p(alpha, c);

  if (a.bernoulli_p) {
    const lyapunov::BernoulliOperator op(plant.A, a.closed_loop, *a.bernoulli_p);
    a.operator_spectral_radius = lyapunov::spectral_radius(op);
    if (!a.operator_spectral_radius->summary.converged())
      throw std::runtime_error("spectral radius failed: " + a.operator_spectral_radius->summary.brief());
    a.mean_square_stable = a.operator_spectral_radius->value < 1.0;
    if (*a.mean_square_stable) {
      // An ill-conditioned solve (rho within round-off of 1) is a status: the estimate,
      // if any, is reported with its residual and the solver's warning.
      a.steady_state = lyapunov::solve_generalized_lyapunov(op, plant.W);
    }
    if (scalar) a.tail_index = scalar_exact::tail_index(alpha, c, *a.bernoulli_p);
  }

  if (paper_loss && paper_loss->model == LossModel::kMarkov) {
    const LossSpec& chain = *paper_loss;
    Analysis::MarkovPart m;
    m.p = chain.p;
    m.q = chain.q;
    m.pi0 = chain.pi0;
    const lyapunov::MarkovOperator op(plant.A, a.closed_loop, chain.p, chain.q);
    m.operator_spectral_radius = lyapunov::spectral_radius(op);
    if (!m.operator_spectral_radius.summary.converged())
      throw std::runtime_error("Markov spectral radius failed: " +
                               m.operator_spectral_radius.summary.brief());
    m.mean_square_stable = m.operator_spectral_radius.value < 1.0;
    if (m.mean_square_stable && chain.p + chain.q > 0) {
      m.steady_state = lyapunov::markov_steady_state(op, plant.W);
    }
    m.paper = paper::markov_ratio_test(plant.A, a.closed_loop, chain.p, chain.q);
    if (m.paper.mean_square_stable)
      m.paper_steady_state =
          paper::markov_steady_state_paper(plant.A, a.closed_loop, chain.p, chain.q, plant.W);
    if (scalar && spec.channel.finite()) {
      m.paper_ratio_bound_at_capacity = paper::theorem13_ratio_bound(alpha, b, l, spec.channel.capacity_bits);
      m.paper_variance_at_capacity = paper::theorem13_variance(
          alpha, b, l, chain.p, chain.q, spec.channel.capacity_bits, spec.channel.epsilon, plant.W(0, 0));
    }
    a.markov = std::move(m);
  }

  // Every loop as one jump system: the network section, or the shorthand's sensor link.
  a.network = network_part(a, along);

  if (spec.estimator) {
    Analysis::EstimationPart e;
    e.critical = design::critical_arrival_probability(plant.A, plant.C);
    const LossSpec& sensor = a.loop.network.sensor.loss;
    if (sensor.model == LossModel::kBernoulli) {
      e.arrival_probability = 1 - sensor.p;
      e.bounds = design::expected_covariance_bounds(plant.A, plant.C, plant.W, plant.V, *e.arrival_probability);
    } else {
      e.note = "the expected-covariance bounds are for i.i.d. arrivals (a Bernoulli sensor link); this one is " +
               std::string(to_string(sensor.model));
    }
    a.estimation = std::move(e);
    a.lqg = design::separated_lqg(a.loop);
  }

  a.capacity_bits = spec.channel.capacity_bits;
  a.data_rate_floor_bits = data_rate_floor_bits(plant.A);
  if (scalar && spec.channel.finite()) {
    a.paper_critical_p = paper::theorem4_critical_p(alpha, b, l, a.capacity_bits);
    // (1/2) log2(pi e alpha^2 / 6) is -inf at alpha = 0: the paper then sets no floor.
    if (const double floor = paper::theorem4_floor_bits(alpha); std::isfinite(floor))
      a.paper_floor_bits = floor;
    a.erasure_critical_p = scalar_exact::erasure_critical_p(alpha, a.capacity_bits);
    a.erasure_floor_bits = std::max(0.0, std::log2(std::abs(alpha)));
    if (a.bernoulli_p)
      a.paper_variance = paper::theorem4_variance(alpha, b, l, *a.bernoulli_p, a.capacity_bits,
                                                  spec.channel.epsilon, plant.W(0, 0));
  }
  return a;
}

namespace {

json opt(const std::optional<double>& v, const std::string& what) { return number_or_null(v, what); }


/// The e-folding time in seconds of a quantity that decays like rho^(k / power) at sample
/// time Ts: -power Ts / ln rho (power 1 for x_k under A - BL, 2 for the RMS of x_k from the
/// second-moment operator's rho). nullopt without Ts or when rho is not in (0, 1).
std::optional<double> time_constant_seconds(double rho, double Ts, double power) {
  if (!(Ts > 0) || !(rho > 0 && rho < 1)) return std::nullopt;
  return -power * Ts / std::log(rho);
}

/// "  (time constant 0.0122 s)" or "".
std::string time_constant_text(double rho, double Ts, double power) {
  const std::optional<double> t = time_constant_seconds(rho, Ts, power);
  return t ? "  (time constant " + format_number(*t, 4) + " s)" : "";
}

/// The steady-state cell: the matrix (marked as an estimate when its solve did not reach
/// the tolerance), or why there is none.
std::string steady_state_text(const Matrix* P, const Summary* s) {
  if (!P || !s) return "none (not mean-square stable)";
  if (P->size() == 0) return "n/a: " + (s->message.empty() ? std::string(to_string(s->termination)) : s->message);
  if (s->converged()) return format_matrix(*P);
  return format_matrix(*P) + " (estimate, relative residual " +
         (s->relative_residual >= 0 ? format_number(s->relative_residual, 3) : std::string("n/a")) + ")";
}

/// [lower, upper]: a certified bracket of rho (closed form or Collatz-Wielandt), or null.
json bracket_json(const lyapunov::SpectralRadius& r) {
  if (!r.lower || !r.upper || !std::isfinite(*r.lower) || !std::isfinite(*r.upper)) return nullptr;
  return json::array({*r.lower, *r.upper});
}

json summary_json(const Summary& s) {
  return {{"method", s.method_used},
          {"method_requested", s.method_requested},
          {"termination", std::string(to_string(s.termination))},
          {"message", s.message},
          // -1 means "not computed": null, never the sentinel.
          {"iterations", s.iterations >= 0 ? json(s.iterations) : json(nullptr)},
          {"relative_residual", s.relative_residual >= 0 ? finite_number(s.relative_residual, "summary.relative_residual") : json(nullptr)},
          {"seconds", s.seconds >= 0 ? finite_number(s.seconds, "summary.seconds") : json(nullptr)},
          // Matrix-free work where the solver counts it (null: not counted).
          {"operator_applications", s.operator_applications >= 0 ? json(s.operator_applications) : json(nullptr)},
          {"stein_solves", s.stein_solves >= 0 ? json(s.stein_solves) : json(nullptr)}};
}

json optional_matrix(const std::optional<Matrix>& M) { return M ? matrix_to_json(*M) : json(nullptr); }

json lqg_to_json(const design::LoopLqg& part) {
  json out;
  out["applies"] = part.result.has_value();
  out["reason"] = part.result ? json(nullptr) : json(part.reason);
  if (!part.result) return out;
  const design::SeparatedLqg& r = *part.result;
  out["sensor_arrival"] = finite_number(r.sensor_arrival, "lqg.sensor_arrival");
  out["actuator_arrival"] = finite_number(r.actuator_arrival, "lqg.actuator_arrival");
  // nu_c = 1 - p_c of the actuator's modified Riccati equation: the bracket's ends swap.
  out["stability_region"] = {
      {"sensor_arrival_critical_lower", finite_number(r.estimator.lower, "lqg.sensor_arrival_critical_lower")},
      {"sensor_arrival_critical_upper", finite_number(r.estimator.upper, "lqg.sensor_arrival_critical_upper")},
      {"sensor_arrival_critical_exact", opt(r.estimator.exact, "lqg.sensor_arrival_critical_exact")},
      {"sensor_arrival_critical_theorem", r.estimator.exact ? json(r.estimator.theorem) : json(nullptr)},
      {"actuator_arrival_critical_lower", finite_number(1 - r.controller.upper, "lqg.actuator_arrival_critical_lower")},
      {"actuator_arrival_critical_upper", finite_number(1 - r.controller.lower, "lqg.actuator_arrival_critical_upper")},
      {"actuator_critical_summary", summary_json(r.controller.summary)}};
  out["verdict"] = std::string(design::to_string(r.verdict));
  out["verdict_reason"] = r.reason;
  const bool control = r.control.summary.converged();
  out["L"] = control ? matrix_to_json(r.control.L) : json(nullptr);
  out["S"] = control ? matrix_to_json(r.control.S) : json(nullptr);
  out["controller_summary"] = summary_json(r.control.summary);
  out["cost_lower"] = opt(r.cost_lower, "lqg.cost_lower");
  out["cost_upper"] = opt(r.cost_upper, "lqg.cost_upper");
  out["cost_state_feedback"] = opt(r.cost_state_feedback, "lqg.cost_state_feedback");
  out["filtered_covariance_lower"] = optional_matrix(r.filtered_lower);
  out["filtered_covariance_upper"] = optional_matrix(r.filtered_upper);
  return out;
}

json intervals_json(const std::vector<lyapunov::LossInterval>& intervals) {
  json out = json::array();
  for (const auto& piece : intervals)
    out.push_back({{"lower", finite_number(piece.lower, "interval.lower")},
                   {"upper", finite_number(piece.upper, "interval.upper")},
                   {"lower_closed", piece.lower_closed},
                   {"upper_closed", piece.upper_closed}});
  return out;
}

std::string interval_text(const std::vector<lyapunov::LossInterval>& intervals) {
  if (intervals.empty()) return "none";
  std::string out;
  for (const auto& piece : intervals) {
    if (!out.empty()) out += " U ";
    out += (piece.lower_closed ? "[" : "(") + format_number(piece.lower, 8) + ", " +
           format_number(piece.upper, 8) + (piece.upper_closed ? "]" : ")");
  }
  return out;
}

}  // namespace

json analysis_to_json(const Analysis& a) {
  const Spec& spec = a.spec.spec;
  json out = provenance(a.spec, "analyze");
  out["plant"] = {{"n", spec.plant.n()}, {"m", spec.plant.m()},
                  {"Ts", spec.plant.dt > 0 ? json(spec.plant.dt) : json(nullptr)}};
  if (spec.plant.continuous()) {
    // The model as given and its zero-order-hold discretisation, which every result uses.
    out["plant"]["continuous"] = {{"A", matrix_to_json(spec.plant.A_continuous)},
                                  {"B", matrix_to_json(spec.plant.B_continuous)},
                                  {"W", matrix_to_json(spec.plant.W_continuous)}};
    out["plant"]["discrete"] = {{"A", matrix_to_json(spec.plant.A)},
                                {"B", matrix_to_json(spec.plant.B)},
                                {"W", matrix_to_json(spec.plant.W)}};
  }
  json loss = nullptr;
  if (spec.loss) {
    loss = loss_to_json(*spec.loss);
    if (spec.loss->model == LossModel::kMarkov && !spec.loss->pi0) loss["pi0"] = nullptr;  // stationary
  }
  out["loss"] = loss;

  json gain = {{"L", matrix_to_json(a.gain.L)}, {"source", std::string(to_string(a.gain.source))}};
  if (a.gain.lqr) {
    gain["lqr"] = {{"S", matrix_to_json(a.gain.lqr->S)},
                   {"defaulted", spec.gain.defaulted},
                   {"summary", summary_json(a.gain.lqr->summary)}};
  }
  out["gain"] = gain;
  out["norms"] = {{"A_spectral_norm", finite_number(a.A_spectral_norm, "norms.A_spectral_norm")},
                  {"closed_loop_spectral_norm",
                   finite_number(a.closed_loop_spectral_norm, "norms.closed_loop_spectral_norm")},
                  {"A_spectral_radius", finite_number(a.A_spectral_radius, "norms.A_spectral_radius")},
                  {"closed_loop_spectral_radius",
                   finite_number(a.closed_loop_spectral_radius, "norms.closed_loop_spectral_radius")},
                  {"closed_loop_time_constant_seconds",
                   opt(time_constant_seconds(a.closed_loop_spectral_radius, spec.plant.dt, 1),
                       "norms.closed_loop_time_constant_seconds")}};

  json bern;
  bern["p"] = opt(a.bernoulli_p, "bernoulli.p");
  bern["operator_spectral_radius"] =
      a.operator_spectral_radius ? finite_number(a.operator_spectral_radius->value, "rho") : json(nullptr);
  bern["mean_square_stable"] = a.mean_square_stable ? json(*a.mean_square_stable) : json(nullptr);
  bern["steady_state_covariance"] =
      a.steady_state && a.steady_state->P.size() > 0 ? matrix_to_json(a.steady_state->P) : json(nullptr);
  bern["critical_p_exact"] = finite_number(a.critical.critical_p, "bernoulli.critical_p_exact");
  bern["critical_p_paper"] = opt(a.theorem7.bound, "bernoulli.critical_p_paper");
  bern["critical_p_paper_applies"] = a.theorem7.applies;
  bern["stable_at_p_zero"] = a.critical.stable_at_zero;
  bern["admissible_p_exact"] = intervals_json(a.critical.admissible);
  bern["almost_sure_critical_p"] = opt(a.almost_sure_critical_p, "bernoulli.almost_sure_critical_p");
  bern["tail_index"] = opt(a.tail_index, "bernoulli.tail_index");
  bern["critical_p_summary"] = summary_json(a.critical.summary);
  if (a.operator_spectral_radius) {
    bern["operator_spectral_radius_summary"] = summary_json(a.operator_spectral_radius->summary);
    bern["operator_spectral_radius_bracket"] = bracket_json(*a.operator_spectral_radius);
  }
  if (a.steady_state) bern["steady_state_summary"] = summary_json(a.steady_state->summary);
  out["bernoulli"] = bern;

  if (a.markov) {
    const auto& m = *a.markov;
    json mk;
    mk["p"] = m.p;
    mk["q"] = m.q;
    mk["pi0"] = m.pi0 ? json(*m.pi0) : json(nullptr);
    mk["stationary_off_probability"] =
        m.p + m.q > 0 ? json(m.p / (m.p + m.q)) : json(nullptr);
    mk["operator_spectral_radius"] = finite_number(m.operator_spectral_radius.value, "markov.rho");
    mk["mean_square_stable"] = m.mean_square_stable;
    const bool markov_p = m.steady_state && m.steady_state->total.size() > 0;
    mk["steady_state_covariance"] = markov_p ? matrix_to_json(m.steady_state->total) : json(nullptr);
    mk["steady_state_covariance_per_mode"] =
        markov_p ? json{{"closed", matrix_to_json(m.steady_state->closed)},
                              {"open", matrix_to_json(m.steady_state->open)}}
                       : json(nullptr);
    mk["paper_test_applies"] = m.paper.applies;
    mk["paper_ratio_bound"] =
        m.paper.ratio_bound ? (std::isinf(*m.paper.ratio_bound) ? json("inf") : json(*m.paper.ratio_bound))
                            : json(nullptr);
    mk["paper_mean_square_stable"] = m.paper.mean_square_stable;
    mk["paper_verdict_differs"] = m.paper.mean_square_stable != m.mean_square_stable;
    mk["paper_steady_state_covariance"] =
        m.paper_steady_state ? matrix_to_json(*m.paper_steady_state) : json(nullptr);
    mk["paper_ratio_bound_at_capacity"] = opt(m.paper_ratio_bound_at_capacity, "markov.paper_ratio_bound_at_capacity");
    mk["paper_variance_at_capacity"] = opt(m.paper_variance_at_capacity, "markov.paper_variance_at_capacity");
    mk["operator_spectral_radius_summary"] = summary_json(m.operator_spectral_radius.summary);
    mk["operator_spectral_radius_bracket"] = bracket_json(m.operator_spectral_radius);
    if (m.steady_state) mk["steady_state_summary"] = summary_json(m.steady_state->summary);
    out["markov"] = mk;
  } else {
    out["markov"] = nullptr;
  }

  json cap;
  cap["bits"] = std::isinf(a.capacity_bits) ? json(nullptr) : json(a.capacity_bits);
  cap["epsilon"] = spec.channel.epsilon;
  cap["data_rate_floor_bits"] = finite_number(a.data_rate_floor_bits, "capacity.data_rate_floor_bits");
  cap["paper_critical_p"] = opt(a.paper_critical_p, "capacity.paper_critical_p");
  cap["paper_floor_bits"] = opt(a.paper_floor_bits, "capacity.paper_floor_bits");
  cap["paper_variance"] = opt(a.paper_variance, "capacity.paper_variance");
  cap["erasure_critical_p"] = opt(a.erasure_critical_p, "capacity.erasure_critical_p");
  cap["erasure_floor_bits"] = opt(a.erasure_floor_bits, "capacity.erasure_floor_bits");
  out["capacity"] = cap;

  if (a.network) {
    const auto& nw = *a.network;
    json net;
    net["modes"] = {{"count", nw.system.modes()}, {"labels", nw.system.labels}};
    net["augmented_states"] = nw.system.N();
    net["operator_spectral_radius"] = finite_number(nw.operator_spectral_radius.value, "network.rho");
    net["operator_spectral_radius_summary"] = summary_json(nw.operator_spectral_radius.summary);
    net["mean_square_stable"] = nw.mean_square_stable;
    net["rms_time_constant_seconds"] =
        opt(time_constant_seconds(nw.operator_spectral_radius.value, spec.plant.dt, 2), "network.rms_time_constant_seconds");
    const bool solved = nw.steady_state && !nw.steady_state->modes.empty();
    net["steady_state_covariance"] = solved ? matrix_to_json(nw.steady_state->state) : json(nullptr);
    net["augmented_steady_state_covariance"] =
        solved && nw.system.N() > nw.system.n ? matrix_to_json(nw.steady_state->augmented) : json(nullptr);
    if (nw.steady_state) net["steady_state_summary"] = summary_json(nw.steady_state->summary);
    net["lq_cost"] = nw.lq_cost ? finite_number(*nw.lq_cost, "network.lq_cost") : json(nullptr);
    net["lq_cost_weights"] = nw.lq_cost_weights;
    json critical = json::object();
    for (const auto& [path, c] : nw.critical) {
      const bool known = c.summary.termination != Termination::kNotRun &&
                         c.summary.termination != Termination::kNumericalFailure;
      critical[path] = {{"value", known ? json(c.critical) : json(nullptr)},
                        {"certified", c.certified},
                        {"admissible", intervals_json(c.admissible)},
                        {"candidates", c.candidates},
                        {"summary", summary_json(c.summary)}};
    }
    net["critical"] = critical;
    // Where the paper's hypotheses hold, its Bernoulli bound on the sensor's p (Theorem 7,
    // sufficient) is shown beside the exact critical value; elsewhere it says why not.
    json paper = {{"applies", nw.paper_model.has_value()}};
    if (!nw.paper_model) {
      paper["note"] = a.loop.feedback ? "n/a: the paper covers state feedback only"
                                      : "n/a: the paper covers only the sensor link with zero input and Bernoulli or "
                                        "two-state losses";
    } else if (nw.paper_model == LossModel::kBernoulli) {
      paper["note"] = "the paper's loop: Theorem 7 bounds network.sensor.loss.p (sufficient, needs ||A-BL||_2 < 1)";
      paper["theorem7_bound"] = a.theorem7.applies && a.theorem7.bound ? json(*a.theorem7.bound) : json(nullptr);
    } else {
      paper["note"] = "the paper's loop with two-state losses: the Theorems 13/16 verdicts are under markov";
    }
    net["paper"] = paper;
    out["network"] = net;
  } else {
    out["network"] = nullptr;
  }

  if (a.estimation) {
    const auto& e = *a.estimation;
    json est;
    est["arrival_probability"] = opt(e.arrival_probability, "estimation.arrival_probability");
    est["critical_arrival_lower"] = finite_number(e.critical.lower, "estimation.critical_arrival_lower");
    est["critical_arrival_upper"] = finite_number(e.critical.upper, "estimation.critical_arrival_upper");
    est["critical_arrival_upper_bracket"] = {finite_number(e.critical.upper_bracket.first, "estimation.bracket"),
                                             finite_number(e.critical.upper_bracket.second, "estimation.bracket")};
    est["critical_arrival_upper_residual"] =
        e.critical.upper_residual >= 0 ? json(e.critical.upper_residual) : json(nullptr);
    est["critical_arrival_exact"] = opt(e.critical.exact, "estimation.critical_arrival_exact");
    est["critical_arrival_theorem"] = e.critical.exact ? json(e.critical.theorem) : json(nullptr);
    est["critical_arrival_reason"] = e.critical.exact ? json(nullptr) : json(e.critical.reason);
    est["critical_arrival_summary"] = summary_json(e.critical.summary);
    const bool lower = e.bounds && e.bounds->lower, upper = e.bounds && e.bounds->upper;
    est["expected_covariance_lower"] = lower ? matrix_to_json(*e.bounds->lower) : json(nullptr);
    est["expected_covariance_upper"] = upper ? matrix_to_json(*e.bounds->upper) : json(nullptr);
    est["note"] = e.note.empty() ? json(nullptr) : json(e.note);
    // A fixed-gain estimator: its loop is the network section (exact); here its gain and
    // the steady-state error covariance lim E[(x - xb)(x - xb)^T] of the prediction.
    if (a.loop.feedback && a.network) {
      const auto& nw = *a.network;
      json fixed = {{"K", matrix_to_json(a.loop.feedback->K)},
                    {"K_source", spec.estimator->kalman_gain ? "kalman" : "given"}};
      const int n = spec.plant.n();
      if (nw.steady_state && nw.steady_state->augmented.rows() >= 2 * n) {
        const Matrix& Z = nw.steady_state->augmented;
        const Matrix E = Z.topLeftCorner(n, n) - Z.block(0, n, n, n) - Z.block(n, 0, n, n) + Z.block(n, n, n, n);
        fixed["error_covariance"] = matrix_to_json(0.5 * (E + E.transpose()));
      } else {
        fixed["error_covariance"] = nullptr;
      }
      est["fixed_gain"] = fixed;
    } else {
      est["fixed_gain"] = nullptr;
    }
    out["estimation"] = est;
  } else {
    out["estimation"] = nullptr;
  }
  out["lqg"] = a.lqg ? lqg_to_json(*a.lqg) : json(nullptr);

  // What each number is: exact, or the paper's bound/approximation.
  out["provenance"] = {
      {"bernoulli.operator_spectral_radius", "exact: rho(p A(x)A + (1-p) G(x)G)"},
      {"bernoulli.steady_state_covariance", "exact: P = p A P A' + (1-p) G P G' + W"},
      {"bernoulli.critical_p_exact", "exact: sup{p : rho(T_s) < 1 for s <= p}"},
      {"bernoulli.critical_p_paper", "paper: Theorem 7, sufficient only, needs ||A-BL||_2 < 1"},
      {"bernoulli.almost_sure_critical_p", "exact (scalar): p log|a| + (1-p) log|a-bl| < 0"},
      {"bernoulli.tail_index", "exact (scalar): p |a|^k + (1-p) |a-bl|^k = 1 (Kesten)"},
      {"markov.operator_spectral_radius",
       "exact: rho((T' (x) I) blockdiag(F_i (x) F_i)), Costa et al. 2005 Thm 3.9"},
      {"markov.steady_state_covariance", "exact: sum of the mode-conditioned second moments"},
      {"markov.paper_ratio_bound",
       "paper: Theorems 13/16, p/q < (1-||A-BL||^2)/(||A||^2-1); an approximation that ignores "
       "the correlation of gamma_k and x_k, neither necessary nor sufficient unless p + q = 1"},
      {"markov.paper_steady_state_covariance", "paper: Lemma 15 at the stationary pi"},
      {"markov.paper_ratio_bound_at_capacity",
       "paper: Theorem 13 part 2, with the proof's floor (1/2) log2(pi e a^2/6) (the theorem "
       "prints (1/2) log2(a^2/(6 pi e)), a slip)"},
      {"network.operator_spectral_radius",
       "exact: rho of the jump system's second-moment operator (both links, policies, channel chains)"},
      {"network.lq_cost", "exact: sum_j tr((E'QE + K_j'R K_j) Q_j) at the jump system's steady state"},
      {"network.critical", "exact: sup{t : rho < 1 on [0, t)} along each loss parameter (dense pencil, checked on rho)"},
      {"estimation.critical_arrival_lower",
       "exact bound (necessary): lambda_c >= 1 - 1/rho(A)^2, Sinopoli et al. 2004 (intermittent Kalman filter)"},
      {"estimation.critical_arrival_upper",
       "exact bound (sufficient): the MARE's critical value, bracketed by bisection on its iteration's convergence"},
      {"estimation.critical_arrival_exact", "exact where critical_arrival_theorem names the theorem, else null"},
      {"estimation.expected_covariance_lower", "exact bound: S = (1 - lambda) A S A' + W <= lim E[P_k]"},
      {"estimation.expected_covariance_upper", "exact bound: lim E[P_k] <= the MARE fixed point at lambda"},
      {"lqg.stability_region",
       "exact bounds: the sensor's lambda_c between 1 - 1/rho(A)^2 and the MARE's critical value (exact where a "
       "theorem gives it); the actuator's nu_c the modified Riccati equation's, exact up to its bisection bracket "
       "(Schenato et al. 2007, TCP-like)"},
      {"lqg.verdict", "exact where the point lies outside both brackets, else undetermined"},
      {"lqg.L", "exact: the modified Riccati gain of the actuator link (the optimal controller under separation)"},
      {"lqg.cost_lower", "exact bound: tr(SW) + (1 - lambda) tr(M S), S = (1 - lambda) A S A' + W, M = A'SA + Q - S"},
      {"lqg.cost_upper", "exact bound: tr(SW) + tr(M (X - lambda X C'(CXC' + V)^-1 C X)), X the MARE fixed point"},
      {"lqg.cost_state_feedback", "exact: tr(SW), the optimum with the state measured on every step"},
      {"capacity.data_rate_floor_bits", "exact: sum of log2|lambda| over unstable eigenvalues of A"},
      {"capacity.paper_critical_p", "paper: Theorem 4 parts 2-3 (its quantization-noise model)"},
      {"capacity.paper_floor_bits", "paper: Theorem 4 part 3, (1/2) log2(pi e a^2 / 6)"},
      {"capacity.paper_variance", "paper: Theorem 4 part 2 variance formula"},
      {"capacity.erasure_critical_p", "exact (scalar): data-rate theorem, (p + (1-p) 2^-2C) a^2 < 1"},
      {"capacity.erasure_floor_bits", "exact (scalar): log2|a|, the limit for any coder"}};
  return out;
}

namespace {

/// A three-column table: label | exact | paper, aligned.
class Table {
 public:
  void add(std::string label, std::string exact, std::string paper = "") {
    rows_.push_back({std::move(label), std::move(exact), std::move(paper)});
  }
  std::string render() const {
    std::size_t w0 = 0, w1 = 0;
    for (const auto& r : rows_) {
      w0 = std::max(w0, r[0].size());
      w1 = std::max(w1, r[1].size());
    }
    std::ostringstream out;
    for (const auto& r : rows_) {
      out << "  " << r[0] << std::string(w0 - r[0].size() + 2, ' ') << r[1];
      if (!r[2].empty()) out << std::string(w1 - r[1].size() + 2, ' ') << r[2];
      out << "\n";
    }
    return out.str();
  }

 private:
  std::vector<std::array<std::string, 3>> rows_;
};

std::string yes_no(bool v) { return v ? "yes" : "no"; }
std::string opt_text(const std::optional<double>& v, const std::string& none = "-") {
  return v ? format_number(*v) : none;
}

}  // namespace

std::string analysis_report(const Analysis& a) {
  const Spec& spec = a.spec.spec;
  const Plant& plant = spec.plant;
  std::ostringstream out;
  out << "covop " << kVersion << " analyze: " << spec.name << "  (" << a.spec.hash << ")\n";
  if (!spec.description.empty()) out << spec.description << "\n";
  out << "\nPlant: n = " << plant.n() << ", m = " << plant.m()
      << (plant.dt > 0 ? ", Ts = " + format_number(plant.dt) + " s" : std::string()) << ". Gain ("
      << (a.gain.source == GainSpec::Source::kGiven ? "given" : "LQR") << "): L = "
      << format_matrix(a.gain.L);
  if (a.gain.lqr)
    out << "  [DARE " << a.gain.lqr->summary.method_used << ", residual "
        << format_number(a.gain.lqr->summary.relative_residual, 3) << "]";
  if (plant.continuous())
    out << "\nContinuous-time model (A_c = " << format_matrix(plant.A_continuous) << ", B_c = "
        << format_matrix(plant.B_continuous) << ", W_c = " << format_matrix(plant.W_continuous)
        << ") discretised by zero-order hold at Ts = " << format_number(plant.dt) << " s: A = "
        << format_matrix(plant.A) << ", B = " << format_matrix(plant.B) << ", W = " << format_matrix(plant.W)
        << " (Van Loan).";
  if (plant.C.size() > 0 && !spec.estimator)
    out << "\nplant.C" << (plant.D.size() > 0 ? " and plant.D are" : " is")
        << " validated but not used: the analysis is of state feedback, u = -L x (an estimator section filters y).";
  out << "\n\nNorms\n";
  Table norms;
  norms.add("||A||_2", format_number(a.A_spectral_norm));
  norms.add("||A - BL||_2", format_number(a.closed_loop_spectral_norm));
  norms.add("rho(A)", format_number(a.A_spectral_radius));
  norms.add("rho(A - BL)", format_number(a.closed_loop_spectral_radius) +
                              time_constant_text(a.closed_loop_spectral_radius, plant.dt, 1));
  out << norms.render();

  out << "\nBernoulli losses, infinite capacity\n";
  Table bern;
  bern.add("", "exact", "paper (Theorem 7)");
  bern.add("loss probability p", a.bernoulli_p ? format_number(*a.bernoulli_p) : "- (no Bernoulli p)");
  if (a.bernoulli_p) {
    const double rho = a.operator_spectral_radius->value;
    bern.add("spectral radius rho(T_p)", format_number(rho));
    std::string paper_verdict = "no verdict (needs ||A-BL||_2 < 1)";
    if (a.theorem7.applies)
      paper_verdict = *a.bernoulli_p < *a.theorem7.bound ? "yes" : "no";
    bern.add("mean-square stable", yes_no(*a.mean_square_stable), paper_verdict);
    bern.add("steady-state covariance", steady_state_text(a.steady_state ? &a.steady_state->P : nullptr,
                                                          a.steady_state ? &a.steady_state->summary : nullptr));
  }
  bern.add("critical p*", format_number(a.critical.critical_p),
           a.theorem7.applies ? format_number(*a.theorem7.bound) : "does not apply (||A-BL||_2 >= 1)");
  bern.add("admissible p", interval_text(a.critical.admissible));
  if (a.almost_sure_critical_p) bern.add("almost-sure critical p", format_number(*a.almost_sure_critical_p));
  if (a.bernoulli_p && plant.scalar())
    bern.add("tail index kappa at p", opt_text(a.tail_index, "none (no heavy tail or not a.s. stable)"));
  out << bern.render();
  if (a.steady_state) {
    const Summary& s = a.steady_state->summary;  // no timings: reports are reproducible
    out << "  steady-state solve: " << s.method_used << ", " << std::string(to_string(s.termination)) << ", "
        << s.iterations << " iteration" << (s.iterations == 1 ? "" : "s") << ", relative residual "
        << (s.relative_residual >= 0 ? format_number(s.relative_residual, 3) : std::string("n/a")) << "\n";
    if (!s.message.empty()) out << "  warning: " << s.message << "\n";
  }
  if (!a.critical.summary.converged())
    out << "  warning: p* is an estimate (" << std::string(to_string(a.critical.summary.termination)) << "): "
        << a.critical.summary.message << "\n";
  if (a.theorem7.applies && *a.theorem7.bound < a.critical.critical_p - 1e-12)
    out << "  Theorem 7 is conservative here: it certifies p < " << format_number(*a.theorem7.bound)
        << ", the exact limit is " << format_number(a.critical.critical_p) << ".\n";
  if (a.bernoulli_p && a.almost_sure_critical_p && !*a.mean_square_stable &&
      *a.bernoulli_p < *a.almost_sure_critical_p)
    out << "  At this p sample paths converge almost surely, yet the second moment diverges.\n";
  if (a.network) {
    const auto& nw = *a.network;
    out << "\nNetwork ("
        << (a.loop.loss_source == design::Loop::LossSource::kNetwork ? "both links"
                                                                     : "the sensor link, zero input,")
        << " as one jump system: " << nw.system.modes() << " modes, augmented state of " << nw.system.N() << ")\n";
    Table net;
    net.add("", "exact", "paper");
    net.add("spectral radius", format_number(nw.operator_spectral_radius.value) +
                                   time_constant_text(nw.operator_spectral_radius.value, plant.dt, 2),
            !nw.paper_model ? "n/a: the paper covers only the sensor link with zero input"
                            : "the paper's loop (" + std::string(to_string(*nw.paper_model)) + " sensor losses, zero input)");
    net.add("mean-square stable", yes_no(nw.mean_square_stable));
    net.add("LQ cost of the gain (" + nw.lq_cost_weights + " weights)",
            nw.lq_cost ? format_number(*nw.lq_cost) : std::string(nw.mean_square_stable ? "not computed" : "- (unstable)"));
    for (const auto& [path, c] : nw.critical) {
      const bool known = c.summary.termination != Termination::kNotRun &&
                         c.summary.termination != Termination::kNumericalFailure;
      const bool theorem7 = nw.paper_model == LossModel::kBernoulli && path == "network.sensor.loss.p";
      net.add("critical " + path, known ? format_number(c.critical) + (c.certified ? "" : " (unverified)")
                                        : "not computed: " + c.summary.message,
              !theorem7 ? std::string()
              : a.theorem7.applies && a.theorem7.bound ? "Theorem 7: p < " + format_number(*a.theorem7.bound) + " (sufficient)"
                                                       : "Theorem 7: no verdict (needs ||A-BL||_2 < 1)");
    }
    out << net.render();
    if (nw.steady_state && !nw.steady_state->summary.converged() && !nw.steady_state->summary.message.empty())
      out << "  steady state: " << nw.steady_state->summary.message << "\n";
  }
  if (a.markov) {
    const auto& m = *a.markov;
    out << "  The spec's loss model is Markov: the per-p Bernoulli rows above are left empty.\n";
    out << "\nMarkov losses, infinite capacity (p = P(ON->OFF) = " << format_number(m.p)
        << ", q = P(OFF->ON) = " << format_number(m.q) << ")\n";
    Table mk;
    mk.add("", "exact (Markov jump)", "paper (Theorems 13/16)");
    std::string paper_verdict = "no verdict (needs ||A-BL||_2 < 1)";
    if (m.paper.applies) paper_verdict = m.paper.mean_square_stable ? "yes" : "no";
    mk.add("spectral radius", format_number(m.operator_spectral_radius.value));
    mk.add("mean-square stable", yes_no(m.mean_square_stable), paper_verdict);
    if (m.paper.ratio_bound)
      mk.add("p/q vs bound", "", (m.q > 0 ? format_number(m.p / m.q) : std::string("inf")) +
                                     " vs " + format_number(*m.paper.ratio_bound));
    mk.add("steady-state covariance",
           steady_state_text(m.steady_state ? &m.steady_state->total : nullptr,
                             m.steady_state ? &m.steady_state->summary : nullptr),
           m.paper_steady_state ? format_matrix(*m.paper_steady_state) : "-");
    if (m.paper_ratio_bound_at_capacity)
      mk.add("p/q bound at C (Theorem 13.2)", "", format_number(*m.paper_ratio_bound_at_capacity));
    out << mk.render();
    if (m.paper.applies && m.paper.mean_square_stable != m.mean_square_stable)
      out << "  The paper's verdict differs from the exact one: the paper says "
          << (m.paper.mean_square_stable ? "stable" : "unstable") << ", the loop is "
          << (m.mean_square_stable ? "mean-square stable" : "NOT mean-square stable") << ".\n";
  }

  if (a.estimation) {
    const auto& e = *a.estimation;
    out << "\nEstimation: the Kalman filter with intermittent observations (y = C x + v over the sensor link)\n";
    Table est;
    est.add("", "value", "what it is");
    est.add("critical arrival probability", e.critical.exact ? format_number(*e.critical.exact) : "-",
            e.critical.exact ? "exact: " + e.critical.theorem : "not known exactly: " + e.critical.reason);
    est.add("  lower bound 1 - 1/rho(A)^2", format_number(e.critical.lower), "bound: below it E[P_k] diverges");
    est.add("  upper bound (MARE)", format_number(e.critical.upper),
            "bound: above it E[P_k] stays bounded; bracket [" + format_number(e.critical.upper_bracket.first, 8) + ", " +
                format_number(e.critical.upper_bracket.second, 8) + "]");
    if (e.arrival_probability) {
      est.add("arrival probability lambda", format_number(*e.arrival_probability), "1 - p of the sensor link");
      est.add("lim E[P_k] >=", e.bounds && e.bounds->lower ? format_matrix(*e.bounds->lower) : "- (diverges)",
              "bound: S = (1 - lambda) A S A' + W");
      est.add("lim E[P_k] <=", e.bounds && e.bounds->upper ? format_matrix(*e.bounds->upper) : "- (the MARE has no fixed point)",
              "bound: the MARE fixed point");
    }
    out << est.render();
    if (!e.note.empty()) out << "  " << e.note << "\n";
    if (a.loop.feedback)
      out << "  The network section above is the loop with the controller acting on the fixed-gain estimate\n"
             "  (K = " << format_matrix(a.loop.feedback->K) << (spec.estimator->kalman_gain ? ", the steady-state Kalman gain" : "")
          << "), exact; the bounds here are of the time-varying Kalman filter. The Bernoulli section is of\n"
             "  state feedback, u = -L x.\n";
    else
      out << "  The sections above are of state feedback, u = -L x. The loop with the controller acting on the\n"
             "  Kalman filter's estimate has no exact moment equation: where separation holds its optimal design is\n"
             "  bounded below (LQG); a fixed-gain estimator makes the loop exact.\n";
  }

  if (a.lqg) {
    out << "\nLQG with acknowledgements (TCP-like): the separated design, Kalman filter + modified-Riccati controller\n";
    if (!a.lqg->result) {
      out << "  not applicable: " << a.lqg->reason << "\n";
    } else {
      const design::SeparatedLqg& r = *a.lqg->result;
      Table t;
      t.add("", "value", "what it is");
      t.add("verdict", std::string(design::to_string(r.verdict)), r.reason);
      t.add("sensor arrival lambda", format_number(r.sensor_arrival),
            "critical in [" + format_number(r.estimator.lower) + ", " + format_number(r.estimator.upper) + "]" +
                (r.estimator.exact ? ", exactly " + format_number(*r.estimator.exact) : std::string(" (bounds)")));
      t.add("actuator arrival nu", format_number(r.actuator_arrival),
            "critical in [" + format_number(1 - r.controller.upper, 8) + ", " + format_number(1 - r.controller.lower, 8) +
                "] (the modified Riccati equation's, bracketed)");
      t.add("controller L", r.control.summary.converged() ? format_matrix(r.control.L) : "- (" + r.control.summary.message + ")",
            "u = -L xh_{k|k}, the modified Riccati gain");
      t.add("cost J >=", opt_text(r.cost_lower, "-"), "bound: tr(SW) + (1 - lambda) tr(M S_low)");
      t.add("cost J <=", opt_text(r.cost_upper, "-"), "bound: tr(SW) + tr(M (X - lambda X C'(CXC'+V)^-1 CX))");
      t.add("state-feedback cost tr(SW)", opt_text(r.cost_state_feedback, "-"), "exact: the state measured every step");
      out << t.render();
    }
  }

  out << "\nFinite capacity";
  if (std::isinf(a.capacity_bits)) {
    out << ": the channel is of infinite capacity.\n";
    Table cap;
    cap.add("data-rate floor (bits)", format_number(a.data_rate_floor_bits));
    out << cap.render();
  } else {
    out << ", C = " << format_number(a.capacity_bits) << " bits per use\n";
    Table cap;
    if (plant.scalar()) {
      cap.add("", "exact (data-rate theorem)", "paper (Theorem 4)");
      cap.add("critical p at C", opt_text(a.erasure_critical_p), opt_text(a.paper_critical_p));
      cap.add("capacity floor (bits)", opt_text(a.erasure_floor_bits), opt_text(a.paper_floor_bits));
      if (a.bernoulli_p)
        cap.add("steady-state variance at p", "-",
                opt_text(a.paper_variance, "none (outside the paper's condition)"));
    } else {
      cap.add("data-rate floor (bits)", format_number(a.data_rate_floor_bits));
      cap.add("", "the paper gives no finite-capacity condition for vector plants");
    }
    out << cap.render();
  }
  return out.str();
}

}  // namespace covop::app
