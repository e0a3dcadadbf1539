#include "verify.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <string_view>
#include <variant>

#include "cli_common.hpp"
#include "covop/core/errors.hpp"
#include "covop/core/json_io.hpp"
#include "covop/core/text.hpp"
#include "covop/core/linalg.hpp"
#include "covop/core/simulator.hpp"
#include "covop/core/statistics.hpp"
#include "covop/core/switch_estimators.hpp"
#include "covop/core/switching.hpp"
#include "covop/design/gain.hpp"
#include "covop/design/growth_fit.hpp"
#include "covop/lyapunov/markov.hpp"
#include "covop/lyapunov/paper.hpp"
#include "covop/lyapunov/stability.hpp"
#include "covop/lyapunov/tilt.hpp"

namespace covop::app {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;
constexpr double kInfinity = std::numeric_limits<double>::infinity();
/// Verdict threshold of the fitted growth rate, in standard errors.
constexpr double kVerdictSigmas = 3;
/// Recorded steps along the horizon (the fit uses those past its start fraction).
constexpr int kRecordedSteps = 40;

json number_or_null_json(const std::optional<double>& v) {
  return v && std::isfinite(*v) ? json(*v) : json(nullptr);
}

std::uint64_t splitmix64(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

/// rho of the 2-mode scalar recursion s+ = a_i s + b_i: E[s 1{j}]' = sum_i T_ij a_i E[s 1{i}].
double two_mode_rho(const std::array<double, 2>& a, const SwitchChain& chain) {
  Matrix M(2, 2);
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 2; ++j) M(j, i) = chain.transition(i, j) * a[i];
  return spectral_radius(M);
}

}  // namespace

std::vector<PointSpec> expand_points(const Batch& batch) {
  std::vector<PointSpec> points;
  for (std::size_t s = 0; s < batch.systems.size(); ++s) {
    const Spec& base = batch.systems[s].file.spec;
    const std::string field = "systems[" + std::to_string(s) + "]";
    const bool markov = base.loss && std::holds_alternative<MarkovLoss>(*base.loss);
    if (!base.loss && !batch.p)
      throw InputError(field, "the spec has no loss model: give one, or sweeps.p");
    std::vector<double> ps, qs, caps;
    if (batch.p) ps = *batch.p;
    else ps = {markov ? std::get<MarkovLoss>(*base.loss).p : std::get<BernoulliLoss>(*base.loss).p};
    if (markov) qs = batch.q ? *batch.q : std::vector<double>{std::get<MarkovLoss>(*base.loss).q};
    else qs = {-1};  // Bernoulli: no q
    caps = batch.capacity_bits ? *batch.capacity_bits : std::vector<double>{base.channel.capacity_bits};
    for (const double c : caps)
      for (const double q : qs)
        for (const double p : ps) {
          PointSpec point;
          point.index = static_cast<int>(points.size());
          point.system = static_cast<int>(s);
          point.spec = base;
          if (markov) {
            MarkovLoss loss = std::get<MarkovLoss>(*base.loss);
            loss.p = p;
            loss.q = q;
            if (!(p + q > 0)) throw InputError(field, "Markov point with p + q = 0 (the chain never moves)");
            loss.pi0.reset();  // the stationary start, for every point alike
            point.spec.loss = loss;
          } else {
            point.spec.loss = BernoulliLoss{p};
          }
          point.spec.channel.capacity_bits = c;
          points.push_back(std::move(point));
        }
  }
  return points;
}

std::string classify(const std::string& exact, const std::string& paper, const std::string& mc) {
  const bool mc_decided = mc == "stable" || mc == "unstable";
  const bool paper_decided = paper == "stable" || paper == "unstable";
  if (mc_decided && mc != exact) return "contradiction";
  if (paper_decided && paper != exact && mc_decided && mc == exact) return "paper_wrong";
  if (!mc_decided) return "inconclusive";
  return "agrees";
}

json evaluate_point(const Batch& batch, const PointSpec& point, int threads) {
  const auto start = std::chrono::steady_clock::now();
  const Spec& spec = point.spec;
  const Plant& plant = spec.plant;
  const design::ResolvedGain gain = design::resolve_gain(plant, spec.gain);
  const Matrix G = plant.A - plant.B * gain.L;
  const SwitchChain chain = SwitchChain::from_loss(*spec.loss);
  const bool markov = std::holds_alternative<MarkovLoss>(*spec.loss);
  const double p = markov ? std::get<MarkovLoss>(*spec.loss).p : std::get<BernoulliLoss>(*spec.loss).p;
  const std::optional<double> q = markov ? std::optional<double>(std::get<MarkovLoss>(*spec.loss).q) : std::nullopt;
  const double C = spec.channel.capacity_bits;
  const bool finite = spec.channel.finite();

  json out;
  out["index"] = point.index;
  out["system"] = spec.name.empty() ? batch.systems[point.system].label : spec.name;
  out["system_index"] = point.system;
  out["model"] = markov ? "markov" : "bernoulli";
  out["p"] = p;
  out["q"] = number_or_null_json(q);
  out["capacity_bits"] = finite ? json(C) : json("inf");

  // Exact: rho of the recursion the estimators sample (see the header).
  double rho_exact = 0;
  std::optional<ScalarModeModel> scalar_model;
  std::optional<VectorModeModel> vector_model;
  std::vector<double> theory;
  const std::int64_t K = batch.steps;
  if (plant.scalar()) {
    scalar_model = lyapunov::scalar_mode_model(plant.A(0, 0), plant.B(0, 0), gain.L(0, 0), plant.W(0, 0),
                                               plant.P0(0, 0), C, spec.channel.epsilon);
    rho_exact = two_mode_rho(scalar_model->a, chain);
    theory = lyapunov::scalar_model_second_moment(*scalar_model, chain, K);
  } else {
    vector_model = lyapunov::vector_mode_model(plant.A, plant.B, gain.L, plant.W, plant.P0, C, spec.channel.epsilon);
    const double rho_covariance =
        markov ? lyapunov::spectral_radius(lyapunov::MarkovOperator(plant.A, G, p, *q)).value
               : lyapunov::spectral_radius(lyapunov::BernoulliOperator(plant.A, G, p)).value;
    rho_exact = rho_covariance;
    if (vector_model->quantized()) rho_exact = std::max(rho_covariance, two_mode_rho(vector_model->step_factor, chain));
    theory = lyapunov::vector_model_second_moment(*vector_model, chain, K);
  }
  const std::string exact_verdict = rho_exact < 1 ? "stable" : "unstable";
  out["rho_exact"] = rho_exact;
  out["exact_of"] = finite ? "the paper's quantization-noise model at this capacity (what the switch estimators sample)"
                           : "the loop (infinite capacity)";
  out["exact_verdict"] = exact_verdict;
  std::optional<double> asymptote_exact;
  if (rho_exact < 1) {
    // The model recursion run to convergence: tail below 1e-12 relative.
    const double tail_steps = std::ceil(std::log(1e-12) / std::log(std::max(rho_exact, 1e-300)));
    const std::int64_t long_steps = std::min<std::int64_t>(200000, std::max<std::int64_t>(K, static_cast<std::int64_t>(tail_steps) + K));
    const std::vector<double> longer = scalar_model ? lyapunov::scalar_model_second_moment(*scalar_model, chain, long_steps)
                                                    : lyapunov::vector_model_second_moment(*vector_model, chain, long_steps);
    if (std::isfinite(longer.back())) asymptote_exact = longer.back();
  }
  out["asymptote_exact"] = number_or_null_json(asymptote_exact);

  // The paper's verdict.
  std::string paper_verdict = "none", paper_rule;
  std::optional<double> paper_bound;
  const double alpha = plant.A(0, 0);
  if (!markov) {
    if (plant.scalar() && finite) {
      paper_rule = "Theorem 4: p < (1 - c^2 - eta G)/(alpha^2 - c^2 - eta G)";
      paper_bound = lyapunov::paper::theorem4_critical_p(alpha, plant.B(0, 0), gain.L(0, 0), C);
    } else {
      paper_rule = "Theorem 7: p < (1 - ||A-BL||^2)/(||A||^2 - ||A-BL||^2), needs ||A-BL||_2 < 1";
      const auto t7 = lyapunov::paper::theorem7(plant.A, G);
      if (t7.applies) paper_bound = t7.bound;
    }
    if (paper_bound) paper_verdict = p < *paper_bound ? "stable" : "unstable";
  } else {
    if (plant.scalar() && finite) {
      paper_rule = "Theorem 13: p/q < ratio bound at capacity C";
      paper_bound = lyapunov::paper::theorem13_ratio_bound(alpha, plant.B(0, 0), gain.L(0, 0), C);
    } else {
      paper_rule = "Theorems 13/16: p/q < (1 - ||A-BL||^2)/(||A||^2 - 1), needs ||A-BL||_2 < 1";
      const auto test = lyapunov::paper::markov_ratio_test(plant.A, G, p, *q);
      if (test.applies) paper_bound = test.ratio_bound;
    }
    if (paper_bound) paper_verdict = (*q > 0 ? p / *q : kInfinity) < *paper_bound ? "stable" : "unstable";
  }
  out["paper_verdict"] = paper_verdict;
  out["paper_rule"] = paper_rule;
  out["paper_bound"] = number_or_null_json(paper_bound);

  // Monte Carlo.
  // Every step of the first 20 (where a stable loop's transient lives), then 40 evenly spaced.
  std::vector<std::int64_t> record;
  for (std::int64_t k = 1; k <= std::min<std::int64_t>(K, 20); ++k) record.push_back(k);
  for (int j = 1; j <= kRecordedSteps; ++j) {
    const std::int64_t k = std::max<std::int64_t>(1, (K * j) / kRecordedSteps);
    if (record.empty() || k > record.back()) record.push_back(k);
  }
  const std::uint64_t seed = splitmix64(batch.seed ^ splitmix64(static_cast<std::uint64_t>(point.index) + 1));
  std::vector<double> means, errors;
  std::string reason;
  bool heavy = false;
  if (batch.estimator == "enumerate") {
    const std::vector<double> exact = scalar_model ? enumerate_second_moment(*scalar_model, chain, static_cast<int>(K))
                                                   : enumerate_second_moment(*vector_model, chain, static_cast<int>(K));
    for (const auto k : record) {
      means.push_back(exact[k]);
      errors.push_back(0);
    }
  } else if (batch.estimator == "plain") {
    SimulationConfig config;
    config.plant = plant;
    config.L = gain.L;
    config.chain = chain;
    config.channel = spec.channel;
    config.quantizer = spec.simulation.quantizer;
    config.trajectories = batch.trajectories;
    config.steps = K;
    config.seed = seed;
    config.threads = threads;
    config.record_steps = record;
    const PlainEnsembleResult r = run_plain_ensemble(config);
    for (const auto& m : r.moments) {
      means.push_back(m.mean);
      errors.push_back(m.standard_error);
    }
    if (r.diverged) reason = "sample paths diverged (the loop left the divergence threshold)";
  } else {
    SwitchSampling sampling;
    sampling.paths = batch.trajectories;
    sampling.seed = seed;
    sampling.threads = threads;
    sampling.record_steps = record;
    SwitchEstimate e;
    if (batch.estimator == "conditional") {
      e = scalar_model ? conditional_estimate(*scalar_model, chain, sampling) : conditional_estimate(*vector_model, chain, sampling);
    } else {
      const std::array<double, 2> a = scalar_model ? scalar_model->a
                                                   : std::array<double, 2>{std::pow(spectral_norm(vector_model->F[0]), 2),
                                                                           std::pow(spectral_norm(vector_model->F[1]), 2)};
      const lyapunov::TiltedChain tilt = lyapunov::exponential_tilt(chain, a);
      e = scalar_model ? importance_estimate(*scalar_model, chain, tilt.chain, sampling, "exponential tilt")
                       : importance_estimate(*vector_model, chain, tilt.chain, sampling, "exponential tilt");
    }
    for (const auto& xs : e.samples) {
      means.push_back(sample_mean(xs));
      errors.push_back(standard_error(xs));
    }
  }
  if (batch.estimator == "plain" || batch.estimator == "conditional") {
    const std::array<double, 2> a = scalar_model ? scalar_model->a
                                                 : std::array<double, 2>{std::pow(spectral_norm(G), 2),
                                                                         std::pow(spectral_norm(plant.A), 2)};
    heavy = lyapunov::fourth_moment_growth(chain, a) >= 1;
  }

  // Fit and verdict.
  std::string mc_verdict = "inconclusive";
  json fit_json = nullptr;
  std::optional<double> rho_fitted, rho_se, asymptote, asymptote_se;
  bool usable = true;
  for (std::size_t i = 0; i < means.size(); ++i) usable &= std::isfinite(means[i]) && std::isfinite(errors[i]);
  if (!usable) {
    // Estimates beyond the double range: the second moment exploded over the horizon.
    mc_verdict = "unstable";
    reason = "the estimates overflowed the double range";
  } else {
    std::vector<double> ks(record.begin(), record.end());
    design::GrowthFitOptions fit_options;
    fit_options.start_fraction = 0.01;  // from k ~ 3: past the subdominant modes of the first steps
    const design::GrowthFit fit = design::fit_growth(ks, means, errors, fit_options);
    // An unidentified growth rate (a flat curve) is reported as null, not as a number.
    if (std::isfinite(fit.rho_se)) {
      rho_fitted = fit.rho;
      rho_se = fit.rho_se;
    }
    asymptote = fit.asymptote;
    asymptote_se = fit.asymptote_se;
    fit_json = {{"method", fit.summary.method_used},
                {"termination", std::string(to_string(fit.summary.termination))},
                {"message", fit.summary.message},
                {"iterations", fit.summary.iterations},
                {"points", fit.points},
                {"reduced_chi_square", number_or_null_json(fit.reduced_chi_square)},
                {"rho", number_or_null_json(fit.rho)},
                {"amplitude", number_or_null_json(fit.amplitude)},
                {"amplitude_se", number_or_null_json(fit.amplitude_se)}};
    const bool rho_known = std::isfinite(fit.rho_se);
    const bool flat = !(std::abs(fit.amplitude) > kVerdictSigmas * fit.amplitude_se) && fit.rho <= 1 + 1e-9;
    if (rho_known && fit.rho - kVerdictSigmas * fit.rho_se > 1) {
      mc_verdict = "unstable";
    } else if (rho_known && fit.rho + kVerdictSigmas * fit.rho_se < 1) {
      mc_verdict = "stable";
    } else if (flat && std::isfinite(fit.asymptote) && fit.asymptote > 0) {
      mc_verdict = "stable";
      reason = "no significant transient over the fit window: the curve is bounded (rho not identifiable)";
    } else {
      reason = "the budget cannot separate rho_fitted from 1 (rho_fitted = " + format_number(fit.rho, 6) +
               " +/- " + format_number(fit.rho_se, 3) + ")";
    }
    if (heavy && mc_verdict != "inconclusive") {
      reason = "heavy tails: E||x||^4 is infinite, so the " + batch.estimator +
               " estimator's error bars cannot be trusted (use importance)";
      mc_verdict = "inconclusive";
    }
  }
  out["mc_verdict"] = mc_verdict;
  out["rho_fitted"] = number_or_null_json(rho_fitted);
  out["rho_fitted_se"] = number_or_null_json(rho_se);
  out["asymptote_fitted"] = number_or_null_json(asymptote);
  out["asymptote_fitted_se"] = number_or_null_json(asymptote_se);
  out["fit_summary"] = fit_json;
  out["classification"] = classify(exact_verdict, paper_verdict, mc_verdict);
  out["reason"] = reason;
  out["estimator"] = batch.estimator;
  out["seed"] = seed;
  out["trajectories"] = batch.trajectories;
  out["steps"] = K;
  json curve = {{"k", record}, {"mc_mean", json::array()}, {"mc_se", json::array()}, {"theory", json::array()}};
  for (std::size_t i = 0; i < record.size(); ++i) {
    curve["mc_mean"].push_back(number_or_null_json(i < means.size() ? std::optional<double>(means[i]) : std::nullopt));
    curve["mc_se"].push_back(number_or_null_json(i < errors.size() ? std::optional<double>(errors[i]) : std::nullopt));
    curve["theory"].push_back(number_or_null_json(theory[record[i]]));
  }
  out["curve"] = curve;
  out["seconds"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return out;
}

}  // namespace covop::app
