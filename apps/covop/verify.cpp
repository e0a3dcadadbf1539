#include "verify.hpp"

#include <algorithm>
#include <chrono>
#include <cstdlib>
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
#include "covop/design/estimation.hpp"
#include "covop/design/loop.hpp"
#include "covop/design/growth_fit.hpp"
#include "covop/core/network.hpp"
#include "covop/lyapunov/jump.hpp"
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
/// Family level of the simultaneous (Bonferroni) intervals of the Monte Carlo curve around
/// the exact one: all recorded steps cover with probability >= 99.9% when the estimator's
/// errors are honest, so a false `contradiction` from this test has probability <= 0.1%.
constexpr double kFamilyLevel = 0.999;
/// Above this reduced chi-square the single exponential does not describe the curve: its
/// growth rate decides nothing. (Common-scale errors of estimates from the same paths are
/// absorbed by the model's amplitude and asymptote, so a correct model stays near 1.)
constexpr double kMaxReducedChiSquare = 4;

json number_or_null_json(const std::optional<double>& v) {
  return v && std::isfinite(*v) ? json(*v) : json(nullptr);
}

std::uint64_t splitmix64(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

}  // namespace

namespace {

/// The points of one network system: the grid of the path sweeps over its network.
void expand_network_points(const Batch& batch, std::size_t s, std::vector<PointSpec>& points) {
  const Spec& base = batch.systems[s].file.spec;
  const std::string field = "systems[" + std::to_string(s) + "]";
  const NetworkSpec& network = *base.network;
  const std::string other = " (" + field + " has a network section: sweep its parameter paths instead)";
  if (batch.p) throw InputError("sweeps.p", "sets the paper loop's loss, which a network spec does not have" + other);
  if (batch.q) throw InputError("sweeps.q", "sets the paper loop's loss, which a network spec does not have" + other);
  const auto finite = [](double c) { return std::isfinite(c); };
  if (batch.capacity_bits && std::any_of(batch.capacity_bits->begin(), batch.capacity_bits->end(), finite))
    throw InputError("sweeps.capacity_bits", "a network spec is verified at infinite capacity (its jump system has no "
                                             "quantizer); " + field + " has a network section");
  if (base.channel.finite())
    throw InputError(field + ".channel.capacity_bits",
                     "a network spec is verified at infinite capacity (its jump system has no quantizer)");
  if (batch.estimator == MonteCarloEstimator::kEnumerate)
    throw InputError("estimator", "'enumerate' visits the paper loop's 2^k switch sequences; " + field +
                                      " has a network section (allowed: plain, conditional, importance)");
  const std::vector<std::string> paths = network.parameter_paths();
  std::string allowed;
  for (const std::string& path : paths) allowed += (allowed.empty() ? "" : ", ") + path;
  for (const auto& [path, values] : batch.path_sweeps)
    if (std::find(paths.begin(), paths.end(), path) == paths.end())
      throw InputError("sweeps." + path, "not a parameter of " + field + " (allowed: " +
                                             (allowed.empty() ? std::string("none") : allowed) + ")");
  // The grid, the last sweep varying fastest.
  std::vector<std::size_t> at(batch.path_sweeps.size(), 0);
  while (true) {
    PointSpec point;
    point.index = static_cast<int>(points.size());
    point.system = static_cast<int>(s);
    point.spec = base;
    NetworkSpec swept = network;
    for (std::size_t d = 0; d < at.size(); ++d)
      swept = swept.with(batch.path_sweeps[d].first, batch.path_sweeps[d].second[at[d]]);
    try {  // the chains must still be valid at the swept values
      const Network built = swept.network();
      built.sensor.loss.validate("network.sensor.loss");
      built.actuator.loss.validate("network.actuator.loss");
    } catch (const InputError& e) {
      throw InputError(field + "." + e.field(), e.rule() + " (at batch point " + std::to_string(points.size()) + ")");
    }
    point.spec.network = swept;
    points.push_back(std::move(point));
    std::size_t d = at.size();
    while (d > 0 && ++at[d - 1] == batch.path_sweeps[d - 1].second.size()) at[--d] = 0;
    if (d == 0) break;
  }
}

}  // namespace

std::vector<PointSpec> expand_points(const Batch& batch) {
  std::vector<PointSpec> points;
  for (const auto& [path, values] : batch.path_sweeps) {
    const bool applies = std::any_of(batch.systems.begin(), batch.systems.end(),
                                     [](const BatchSystem& s) { return s.file.spec.network.has_value(); });
    if (!applies) throw InputError("sweeps." + path, "no system of the batch has a network section to apply it to");
  }
  for (std::size_t s = 0; s < batch.systems.size(); ++s) {
    const Spec& base = batch.systems[s].file.spec;
    const std::string field = "systems[" + std::to_string(s) + "]";
    if (base.network) {
      expand_network_points(batch, s, points);
      continue;
    }
    if (!batch.path_sweeps.empty())
      throw InputError("sweeps." + batch.path_sweeps.front().first,
                       "applies to network specs; " + field + " has no network section (sweep p, q instead)");
    const bool markov = base.loss && base.loss->model == LossModel::kMarkov;
    if (!base.loss && !batch.p)
      throw InputError(field, "the spec has no loss model: give one, or sweeps.p");
    std::vector<double> ps, qs, caps;
    if (batch.p) ps = *batch.p;
    else ps = {base.loss->p};
    if (markov) qs = batch.q ? *batch.q : std::vector<double>{base.loss->q};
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
            if (!(p + q > 0)) throw InputError(field, "Markov point with p + q = 0 (the chain never moves)");
            point.spec.loss = LossSpec::markov(p, q);  // the stationary start, for every point alike
          } else {
            point.spec.loss = LossSpec::bernoulli(p);
          }
          point.spec.channel.capacity_bits = c;
          points.push_back(std::move(point));
        }
  }
  return points;
}

std::string_view to_string(StabilityVerdict verdict) {
  switch (verdict) {
    case StabilityVerdict::kStable: return "stable";
    case StabilityVerdict::kUnstable: return "unstable";
    case StabilityVerdict::kInconclusive: return "inconclusive";
  }
  return "inconclusive";
}

std::string_view to_string(BoundednessVerdict verdict) {
  switch (verdict) {
    case BoundednessVerdict::kBounded: return "bounded";
    case BoundednessVerdict::kUnbounded: return "unbounded";
    case BoundednessVerdict::kUndetermined: return "undetermined";
  }
  return "undetermined";
}

std::string_view to_string(CurveComparison status) {
  switch (status) {
    case CurveComparison::kNotApplicable: return "not_applicable";
    case CurveComparison::kConsistent: return "consistent";
    case CurveComparison::kInconsistent: return "inconsistent";
    case CurveComparison::kUntrusted: return "untrusted";
  }
  return "not_applicable";
}

std::string_view to_string(Classification classification) {
  switch (classification) {
    case Classification::kAgrees: return "agrees";
    case Classification::kPaperWrong: return "paper_wrong";
    case Classification::kInconclusive: return "inconclusive";
    case Classification::kContradiction: return "contradiction";
  }
  return "inconclusive";
}

Classification classify(StabilityVerdict exact, lyapunov::paper::PaperVerdict paper, StabilityVerdict mc,
                        CurveComparison mc_vs_exact) {
  using lyapunov::paper::PaperVerdict;
  const bool mc_decided = mc != StabilityVerdict::kInconclusive;
  const bool paper_decided = paper != PaperVerdict::kNone;
  const bool paper_agrees = (paper == PaperVerdict::kStable) == (exact == StabilityVerdict::kStable);
  if (mc_vs_exact == CurveComparison::kInconsistent) return Classification::kContradiction;
  if (mc_decided && mc != exact) return Classification::kContradiction;
  if (paper_decided && !paper_agrees && mc_decided && mc == exact) return Classification::kPaperWrong;
  if (!mc_decided) return Classification::kInconclusive;
  return Classification::kAgrees;
}

namespace {

/// What a point's model contributes to its verdicts: the exact theory, the paper's
/// verdict and the Monte Carlo estimates at the recorded steps (judge turns them into
/// mc_vs_exact, the fit, the mc verdict and the classification).
struct Evidence {
  MonteCarloEstimator estimator = MonteCarloEstimator::kImportance;  ///< the estimator that ran
  bool finite = false;     ///< finite capacity
  bool seeded_gain_sign = false;
  double rho_exact = 0;
  StabilityVerdict exact_verdict = StabilityVerdict::kInconclusive;
  lyapunov::paper::PaperVerdict paper_verdict = lyapunov::paper::PaperVerdict::kNone;
  std::int64_t K = 0;
  std::optional<double> needed_steps;
  bool horizon_adequate = false;
  std::vector<double> theory;          ///< exact E||x_k||^2, k = 0..K
  std::vector<std::int64_t> record;    ///< the recorded steps
  std::vector<double> means, errors;   ///< Monte Carlo at the recorded steps
  Matrix correlation;                  ///< between the recorded steps (empty: independent)
  std::string reason;
  bool heavy = false;
  std::string heavy_note;
  std::string heavy_remedy = " (use importance)";  ///< appended to the heavy-tail reason
  json weights = nullptr;
  std::string degenerate_reason;
  std::uint64_t seed = 0;
  std::chrono::steady_clock::time_point start;
};

/// The steps a point records: every step of the first 20, where a stable loop's transient
/// lives, then kRecordedSteps evenly spaced up to K.
std::vector<std::int64_t> recorded_steps(std::int64_t K) {
  std::vector<std::int64_t> record;
  for (std::int64_t k = 1; k <= std::min<std::int64_t>(K, 20); ++k) record.push_back(k);
  for (int j = 1; j <= kRecordedSteps; ++j) {
    const std::int64_t k = std::max<std::int64_t>(1, (K * j) / kRecordedSteps);
    if (record.empty() || k > record.back()) record.push_back(k);
  }
  return record;
}

/// The horizon of a point: the asymptotic rate shows only after a few time constants
/// 1/|1 - rho| of the slowest mode (for growth: the curve has grown by e^3 = 20 over it; for
/// decay: the transient is down to e^-3 = 5%). Sets K, needed_steps, horizon_adequate and
/// the recorded steps (every step of the first 20, where a stable loop's transient lives,
/// then kRecordedSteps evenly spaced), and reports them under "horizon".
void set_horizon(const Batch& batch, bool extendable, Evidence& ev, json& out) {
  const double gap = std::abs(1 - ev.rho_exact);
  ev.needed_steps = gap > 0 ? std::optional<double>(std::ceil(kHorizonFactor / gap)) : std::nullopt;
  ev.K = batch.steps;
  if (batch.auto_steps && extendable) {
    const double want = ev.needed_steps ? *ev.needed_steps : static_cast<double>(kAutoStepsCap);
    ev.K = std::max<std::int64_t>(ev.K, static_cast<std::int64_t>(std::min<double>(want, kAutoStepsCap)));
  }
  ev.horizon_adequate = ev.needed_steps && static_cast<double>(ev.K) >= *ev.needed_steps;
  out["horizon"] = {{"steps", ev.K},
                    {"steps_requested", batch.steps},
                    {"needed", number_or_null_json(ev.needed_steps)},
                    {"factor", kHorizonFactor},
                    {"adequate", ev.horizon_adequate},
                    {"auto_steps", batch.auto_steps},
                    {"cap", kAutoStepsCap}};
  ev.record = recorded_steps(ev.K);
}

std::uint64_t point_seed(const Batch& batch, const PointSpec& point) {
  return splitmix64(batch.seed ^ splitmix64(static_cast<std::uint64_t>(point.index) + 1));
}

/// mc_vs_exact, the growth fit, the mc verdict and the classification of a point.
void judge(const Batch& batch, Evidence& ev, json& out) {
  const MonteCarloEstimator estimator = ev.estimator;
  const std::string estimator_name(to_string(estimator));
  const bool finite = ev.finite, seeded_gain_sign = ev.seeded_gain_sign, heavy = ev.heavy;
  const double rho_exact = ev.rho_exact;
  const StabilityVerdict exact_verdict = ev.exact_verdict;
  const lyapunov::paper::PaperVerdict paper_verdict = ev.paper_verdict;
  const std::int64_t K = ev.K;
  const std::optional<double>& needed_steps = ev.needed_steps;
  const bool horizon_adequate = ev.horizon_adequate;
  const std::vector<double>& theory = ev.theory;
  const std::vector<std::int64_t>& record = ev.record;
  const std::vector<double>&means = ev.means, &errors = ev.errors;
  const Matrix& correlation = ev.correlation;
  std::string& reason = ev.reason;
  const std::string &heavy_note = ev.heavy_note, &degenerate_reason = ev.degenerate_reason;
  const json& weights = ev.weights;
  const std::uint64_t seed = ev.seed;
  const auto start = ev.start;
  // The Monte Carlo curve against the exact one, at every recorded step at once.
  // It applies where the estimator samples the recursion the theory solves: the switch
  // estimators always (the model), plain sample paths only at infinite capacity (at finite
  // capacity they run the real quantizer, which the paper's noise model only approximates).
  CurveComparison comparison_status = CurveComparison::kNotApplicable;
  json comparison = {{"status", std::string(to_string(comparison_status))}, {"worst_z", nullptr}, {"worst_k", nullptr},
                     {"threshold_z", nullptr}, {"family_level", kFamilyLevel}, {"steps_compared", 0},
                     {"method", "Bonferroni-simultaneous normal intervals mean +- z se over the recorded steps"}};
  if (estimator != MonteCarloEstimator::kPlain || !finite) {
    double worst = 0;
    std::int64_t worst_k = 0;
    int compared = 0;
    for (std::size_t r = 0; r < means.size(); ++r) {
      const double exact = theory[record[r]];
      if (!std::isfinite(exact) || !std::isfinite(means[r])) continue;
      ++compared;
      double z;
      if (errors[r] > 0 && std::isfinite(errors[r])) z = (means[r] - exact) / errors[r];
      else if (errors[r] == 0) z = std::abs(means[r] - exact) <= 1e-9 * std::abs(exact) ? 0.0 : kInfinity;
      else z = 0;  // an infinite error bar contradicts nothing
      if (!(std::abs(z) <= std::abs(worst))) {
        worst = z;
        worst_k = record[r];
      }
    }
    if (compared > 0) {
      const double threshold = bonferroni_z(compared, kFamilyLevel);
      comparison["steps_compared"] = compared;
      comparison["threshold_z"] = threshold;
      comparison["worst_z"] = std::isfinite(worst) ? json(worst) : json(nullptr);
      comparison["worst_k"] = worst_k;
      if (heavy) comparison_status = CurveComparison::kUntrusted;
      else if (!degenerate_reason.empty()) comparison_status = CurveComparison::kUntrusted;
      else
        comparison_status =
            std::abs(worst) <= threshold ? CurveComparison::kConsistent : CurveComparison::kInconsistent;
      comparison["status"] = std::string(to_string(comparison_status));
    }
  }
  comparison["note"] = comparison_status == CurveComparison::kUntrusted
                           ? (heavy ? heavy_note + ": the " + estimator_name + " error bars cannot be trusted"
                                    : "importance weights degenerate: " + degenerate_reason)
                           : std::string();
  out["mc_vs_exact"] = comparison;
  out["weights"] = weights;

  // Fit and verdict.
  StabilityVerdict mc_verdict = StabilityVerdict::kInconclusive;
  json fit_json = nullptr;
  std::optional<double> rho_fitted, rho_se, asymptote, asymptote_se;
  bool usable = true;
  for (std::size_t i = 0; i < means.size(); ++i) usable &= std::isfinite(means[i]) && std::isfinite(errors[i]);
  if (!usable) {
    // Estimates beyond the double range: the second moment exploded over the horizon.
    mc_verdict = StabilityVerdict::kUnstable;
    reason = "the estimates overflowed the double range";
  } else {
    std::vector<double> ks(record.begin(), record.end());
    design::GrowthFitOptions fit_options;
    fit_options.correlation = correlation;
    // Fit windows, the widest first: from k ~ 3 (past the fastest subdominant modes; the
    // transient of a fast stable loop is still in it), then the second half and the last
    // quarter of the horizon, where slower subdominant modes have died out too. The first
    // window whose reduced chi-square is acceptable is used (more data, smaller errors);
    // if none is, the last one's misfit is reported.
    design::GrowthFit fit;
    double window_start = 0;
    for (const double start_fraction : {0.01, 0.5, 0.75}) {
      const auto first_used = std::find_if(ks.begin(), ks.end(), [&](double k) {
        return k >= ks.front() + start_fraction * (ks.back() - ks.front());
      });
      if (start_fraction > 0.01 && ks.end() - first_used < 8) break;  // too few points left to judge a fit
      fit_options.start_fraction = start_fraction;
      fit = design::fit_growth(ks, means, errors, fit_options);
      window_start = *first_used;
      if (std::isfinite(fit.reduced_chi_square) && fit.reduced_chi_square <= kMaxReducedChiSquare) break;
    }
    // An unidentified growth rate (a flat curve) is reported as null, not as a number.
    if (std::isfinite(fit.rho_se)) {
      rho_fitted = fit.rho;
      rho_se = fit.rho_se;
    }
    asymptote = fit.asymptote;
    asymptote_se = fit.asymptote_se;
    const bool exact_data = estimator == MonteCarloEstimator::kEnumerate;
    const bool good_fit = exact_data || (std::isfinite(fit.reduced_chi_square) && fit.reduced_chi_square <= kMaxReducedChiSquare);
    fit_json = {{"method", fit.summary.method_used},
                {"termination", std::string(to_string(fit.summary.termination))},
                {"message", fit.summary.message},
                {"iterations", fit.summary.iterations},
                {"points", fit.points},
                {"window_start", window_start},
                {"degrees_of_freedom", fit.degrees_of_freedom},
                {"reduced_chi_square", number_or_null_json(fit.reduced_chi_square)},
                {"max_reduced_chi_square", kMaxReducedChiSquare},
                {"good_fit", good_fit},
                {"standard_errors", fit.standard_errors},
                {"rho", number_or_null_json(fit.rho)},
                {"amplitude", number_or_null_json(fit.amplitude)},
                {"amplitude_se", number_or_null_json(fit.amplitude_se)}};
    const bool rho_known = std::isfinite(fit.rho_se);
    // What a fit says alone: the rate 3 se away from 1, or a bounded curve.
    const auto verdict_of = [](const design::GrowthFit& f) -> StabilityVerdict {
      const bool known = std::isfinite(f.rho_se);
      const bool bounded = !(std::abs(f.amplitude) > kVerdictSigmas * f.amplitude_se) && f.rho <= 1 + 1e-9;
      if (known && f.rho - kVerdictSigmas * f.rho_se > 1) return StabilityVerdict::kUnstable;
      if (known && f.rho + kVerdictSigmas * f.rho_se < 1) return StabilityVerdict::kStable;
      if (bounded && std::isfinite(f.asymptote) && f.asymptote > 0) return StabilityVerdict::kStable;
      return StabilityVerdict::kInconclusive;
    };
    const StabilityVerdict fit_verdict = verdict_of(fit);
    std::string fit_reason;
    if (fit_verdict == StabilityVerdict::kStable && !(rho_known && fit.rho + kVerdictSigmas * fit.rho_se < 1))
      fit_reason = "no significant transient over the fit window: the curve is bounded (rho not identifiable)";
    else if (fit_verdict == StabilityVerdict::kInconclusive)
      fit_reason = "the budget cannot separate rho_fitted from 1 (rho_fitted = " + format_number(fit.rho, 6) +
                   " +/- " + format_number(fit.rho_se, 3) + ")";
    fit_json["fit_verdict"] = std::string(to_string(fit_verdict));
    const std::string agreement =
        comparison_status == CurveComparison::kConsistent || comparison_status == CurveComparison::kInconsistent
            ? "; Monte Carlo vs exact curve: worst z = " +
                  (comparison["worst_z"].is_null() ? std::string("infinity")
                                                   : format_number(comparison["worst_z"].get<double>(), 3)) +
                  " at k = " + std::to_string(comparison["worst_k"].get<std::int64_t>()) + " (simultaneous limit " +
                  format_number(comparison["threshold_z"].get<double>(), 3) + ")"
            : std::string();
    // The same fit on the exact curve over the same window with the same weights: when it
    // does not return rho_exact (within the Monte Carlo fit's 3 se) the window shows a
    // transient (slow subdominant or non-normal modes), not the asymptotic rate, and no
    // growth fit over it can decide anything, whatever the Monte Carlo does.
    std::optional<double> rho_of_exact_curve;
    std::optional<StabilityVerdict> exact_curve_verdict;
    bool theory_finite = true;
    std::vector<double> theory_at_record;
    for (const auto k : record) {
      theory_at_record.push_back(theory[k]);
      theory_finite &= std::isfinite(theory[k]) && theory[k] >= 0;
    }
    if (theory_finite) {
      try {
        const design::GrowthFit exact_fit = design::fit_growth(ks, theory_at_record, errors, fit_options);
        rho_of_exact_curve = exact_fit.rho;
        exact_curve_verdict = verdict_of(exact_fit);
      } catch (const std::invalid_argument&) {
      }
    }
    // A perfect Monte Carlo (the exact curve, with these error bars) must reach the exact
    // verdict over this window; otherwise the window shows a transient.
    const bool asymptotic_visible = !exact_curve_verdict || *exact_curve_verdict == exact_verdict;
    fit_json["rho_of_exact_curve"] = number_or_null_json(rho_of_exact_curve);
    fit_json["exact_curve_verdict"] =
        exact_curve_verdict ? json(std::string(to_string(*exact_curve_verdict))) : json(nullptr);
    if (!good_fit) {
      reason = "the single-exponential growth fit does not describe the curve (reduced chi^2 = " +
               format_number(fit.reduced_chi_square, 4) + " on " + std::to_string(fit.degrees_of_freedom) +
               " degrees of freedom > " + format_number(kMaxReducedChiSquare, 2) + "): rho_fitted decides nothing";
    } else if (!horizon_adequate) {
      reason = "horizon too short: " + std::to_string(K) + " steps < " + format_number(kHorizonFactor, 2) +
               "/|1 - rho_exact| = " + (needed_steps ? format_number(*needed_steps, 8) : std::string("infinity")) +
               " steps, the asymptotic rate is not visible yet" +
               (batch.auto_steps ? " (--auto-steps is capped at " + std::to_string(kAutoStepsCap) + ")"
                                 : " (use --auto-steps or more steps)");
    } else if (!asymptotic_visible) {
      reason = "horizon too short: over the fit window (k >= " + format_number(window_start, 8) +
               ") the exact curve itself fits rate " + format_number(*rho_of_exact_curve, 6) + " (" +
               std::string(to_string(*exact_curve_verdict)) + "), not rho_exact = " + format_number(rho_exact, 6) +
               " (a transient of slow subdominant modes), so the fitted rate decides nothing";
    } else {
      mc_verdict = fit_verdict;
      reason = fit_reason;
    }
    reason += reason.empty() && !agreement.empty() ? agreement.substr(2) : agreement;  // no leading "; "
    if (heavy && mc_verdict != StabilityVerdict::kInconclusive) {
      reason = "heavy tails: " + heavy_note + ", so the " + estimator_name +
               " estimator's error bars cannot be trusted" + ev.heavy_remedy;
      mc_verdict = StabilityVerdict::kInconclusive;
    }
    if (!degenerate_reason.empty() && mc_verdict != StabilityVerdict::kInconclusive) {
      reason = "importance weights degenerate (" + degenerate_reason + "): the error bars cannot be trusted";
      mc_verdict = StabilityVerdict::kInconclusive;
    }
  }
  if (comparison_status == CurveComparison::kInconsistent) {
    reason = "Monte Carlo differs from the exact E||x_k||^2 beyond its simultaneous " +
             format_number(100 * kFamilyLevel, 4) + "% intervals: z = " +
             (comparison["worst_z"].is_null() ? std::string("infinity") : format_number(comparison["worst_z"].get<double>(), 4)) +
             " at k = " + std::to_string(comparison["worst_k"].get<std::int64_t>()) + " (limit " +
             format_number(comparison["threshold_z"].get<double>(), 3) + ")";
  }
  if (seeded_gain_sign) reason += " [seeded fault: the simulated gain is -L]";
  out["mc_verdict"] = std::string(to_string(mc_verdict));
  out["rho_fitted"] = number_or_null_json(rho_fitted);
  out["rho_fitted_se"] = number_or_null_json(rho_se);
  out["asymptote_fitted"] = number_or_null_json(asymptote);
  out["asymptote_fitted_se"] = number_or_null_json(asymptote_se);
  out["fit_summary"] = fit_json;
  out["classification"] = std::string(to_string(classify(exact_verdict, paper_verdict, mc_verdict, comparison_status)));
  out["reason"] = reason;
  out["estimator"] = estimator_name;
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
}

bool seeded_fault_gain_sign() {
  // Self-test of the verifier: COVOP_VERIFY_SEEDED_FAULT=gain-sign simulates the loop with
  // -L while the theory keeps L (a bug a verification tool must catch as a contradiction).
  const char* fault = std::getenv("COVOP_VERIFY_SEEDED_FAULT");
  return fault && std::string(fault) == "gain-sign";
}

/// The switch estimators' evidence at a point (conditional or importance, the batch's):
/// the means and standard errors at the recorded steps, the correlation of the per-path
/// values between them, and for importance the weight diagnostics.
void switch_evidence(const Batch& batch, const lyapunov::SwitchModel& model, int threads, Evidence& ev) {
  SwitchSampling sampling;
  sampling.paths = batch.trajectories;
  sampling.seed = ev.seed;
  sampling.threads = threads;
  sampling.record_steps = ev.record;
  const lyapunov::SwitchRun run = lyapunov::run_switch_estimator(batch.estimator, model, sampling);
  const SwitchEstimate& e = run.estimate;
  std::vector<double>&means = ev.means, &errors = ev.errors;
  Matrix& correlation = ev.correlation;
  const std::vector<std::int64_t>& record = ev.record;
  std::string& degenerate_reason = ev.degenerate_reason;
  json& weights = ev.weights;
  for (const auto& xs : e.samples) {
    means.push_back(sample_mean(xs));
    errors.push_back(standard_error(xs));
  }
  // Correlation of the per-path values between recorded steps (the same paths feed every step).
  const Eigen::Index R = static_cast<Eigen::Index>(e.samples.size()), N = static_cast<Eigen::Index>(batch.trajectories);
  if (N >= 2) {
    // Accumulated over blocks of paths: the R x R cross products without an R x N copy.
    constexpr Eigen::Index kBlock = 4096;
    Matrix cross = Matrix::Zero(R, R), X(R, std::min(kBlock, N));
    for (Eigen::Index begin = 0; begin < N; begin += kBlock) {
      const Eigen::Index width = std::min(kBlock, N - begin);
      for (Eigen::Index r = 0; r < R; ++r)
        for (Eigen::Index i = 0; i < width; ++i) X(r, i) = e.samples[r][begin + i] - means[r];
      cross.noalias() += X.leftCols(width) * X.leftCols(width).transpose();
    }
    if (cross.allFinite()) {
      correlation = cross;
      const Eigen::VectorXd sd = correlation.diagonal().cwiseSqrt();
      for (Eigen::Index r = 0; r < R; ++r)
        for (Eigen::Index t = 0; t < R; ++t)
          correlation(r, t) = sd(r) > 0 && sd(t) > 0 ? correlation(r, t) / (sd(r) * sd(t)) : (r == t ? 1.0 : 0.0);
    }
  }
  if (batch.estimator == MonteCarloEstimator::kImportance) {
    // Weight degeneracy at any recorded step makes that step's error bar unreliable.
    const std::size_t last = e.samples.size() - 1;
    for (std::size_t r = 0; r < e.samples.size() && degenerate_reason.empty(); ++r) {
      const WeightDiagnostics d = weight_diagnostics(e.samples[r]);
      if (d.degenerate) degenerate_reason = d.reason + " at k = " + std::to_string(record[r]);
    }
    weights = {{"effective_sample_size", e.effective_sample_size[last]},
               {"largest_share", e.largest_share[last]},
               {"tail_index", number_or_null_json(e.tail_index[last])},
               {"degenerate", !degenerate_reason.empty()},
               {"reason", degenerate_reason}};
  }
}

/// A point of a spec with a network section: the exact theory of its jump system
/// (lyapunov/jump.hpp) against the plain Monte Carlo of the same jump system.
json evaluate_network_point(const Batch& batch, const PointSpec& point, int threads) {
  Evidence ev;
  ev.start = std::chrono::steady_clock::now();
  ev.estimator = batch.estimator;
  ev.seeded_gain_sign = seeded_fault_gain_sign();
  const Spec& spec = point.spec;
  const Plant& plant = spec.plant;
  const design::Loop loop = design::resolve_loop(spec);
  const NetworkSpec& network = loop.network;
  const design::ResolvedGain& gain = loop.gain;
  const JumpSystem system = loop.jump_system();

  json out;
  out["index"] = point.index;
  out["system"] = spec.name.empty() ? batch.systems[point.system].label : spec.name;
  out["system_index"] = point.system;
  out["model"] = "network";
  out["p"] = nullptr;
  out["q"] = nullptr;
  // The point's coordinates: the swept paths and their values here.
  json parameters = json::object();
  for (const auto& [path, values] : batch.path_sweeps) parameters[path] = network.value(path);
  out["parameters"] = parameters;
  out["capacity_bits"] = "inf";

  // The steady-state solve decides rho first (and stops there when rho >= 1): one eigenvalue
  // run for both.
  const lyapunov::JumpSteadyState steady = lyapunov::jump_steady_state(system);
  const lyapunov::SpectralRadius& rho = steady.spectral_radius;
  if (!rho.summary.converged() || !std::isfinite(rho.value))
    throw std::runtime_error("network spectral radius failed: " + rho.summary.brief());
  ev.rho_exact = rho.value;
  ev.exact_verdict = ev.rho_exact < 1 ? StabilityVerdict::kStable : StabilityVerdict::kUnstable;
  out["rho_exact"] = ev.rho_exact;
  out["exact_of"] = "the loop's jump system (network section, infinite capacity)";
  out["exact_verdict"] = std::string(to_string(ev.exact_verdict));
  set_horizon(batch, true, ev, out);
  // The batch's limits (steps <= 1e6, and kAutoStepsCap; trajectories <= 1e8) fit in an int.
  const int K = static_cast<int>(ev.K);
  ev.theory = lyapunov::jump_transient_trace(system, plant.P0, K);
  std::optional<double> asymptote_exact;
  if (ev.rho_exact < 1 && steady.summary.converged()) asymptote_exact = steady.state.trace();
  out["asymptote_exact"] = number_or_null_json(asymptote_exact);
  // The paper's verdict where its hypotheses hold (the sensor's p, and q for two states).
  if (network.is_paper_loop()) {
    const std::optional<double> q =
        network.sensor.loss.model == LossModel::kMarkov ? std::optional<double>(network.sensor.loss.q) : std::nullopt;
    const lyapunov::paper::Verdict paper =
        lyapunov::paper::verdict(plant.A, plant.B, gain.L, network.sensor.loss.p, q, spec.channel.capacity_bits);
    ev.paper_verdict = paper.verdict;
    out["paper_verdict"] = std::string(to_string(paper.verdict));
    out["paper_rule"] = paper.rule;
    out["paper_bound"] = number_or_null_json(paper.bound);
  } else {
    ev.paper_verdict = lyapunov::paper::PaperVerdict::kNone;
    out["paper_verdict"] = std::string(to_string(ev.paper_verdict));
    out["paper_rule"] =
        "n/a: the paper covers only the sensor link with zero input and Bernoulli or two-state losses";
    out["paper_bound"] = nullptr;
  }

  // Monte Carlo of the jump system with the simulated gain: plain paths, or switch
  // sequences of its joint chain (conditional, importance).
  const JumpSystem simulated =
      ev.seeded_gain_sign ? loop.jump_system(-gain.L) : system;
  ev.seed = point_seed(batch, point);
  if (batch.estimator == MonteCarloEstimator::kPlain) {
    const lyapunov::JumpMonteCarlo mc =
        lyapunov::simulate_jump(simulated, plant.W, plant.P0, K, static_cast<int>(batch.trajectories), ev.seed, threads);
    for (const std::int64_t k : ev.record) {
      ev.means.push_back(mc.mean[static_cast<std::size_t>(k)]);
      ev.errors.push_back(mc.standard_error[static_cast<std::size_t>(k)]);
    }
    if (mc.diverged) ev.reason = "sample paths diverged (they left the double range)";
  } else {
    lyapunov::SwitchModel model;
    model.jump = &simulated;
    model.P0 = &plant.P0;
    switch_evidence(batch, model, threads, ev);
  }
  // Whether the error bars are honest is a property of the loop the theory describes: the
  // curve comparison tests the hypothesis that the paths sample that loop, so its tails are
  // the theory's (a simulation bug then shows as a contradiction, not as heavy tails).
  const lyapunov::FourthMomentGrowth g = lyapunov::jump_fourth_moment_growth(system);
  ev.heavy = batch.estimator != MonteCarloEstimator::kImportance && g.verdict != lyapunov::FourthMomentVerdict::kFinite;
  ev.heavy_note = g.verdict == lyapunov::FourthMomentVerdict::kInfinite
                      ? "E||z||^4 is infinite (fourth-moment operator rho = " + format_number(g.rho, 6) + ")"
                      : "whether E||z||^4 is finite is undetermined (" + g.method + ")";
  judge(batch, ev, out);
  return out;
}

/// z-scores beyond which a Monte Carlo mean outside the exact bounds is a contradiction
/// (one-sided, the mean's standard error; 4 sigma: about 3e-5 per point).
constexpr double kKalmanContradictionZ = 4;

/// A point of a spec with a Kalman estimator: the Monte Carlo of the random Riccati
/// recursion against the exact bounds S_k <= E[P_k] <= X_k after the same number of steps
/// (design/estimation.hpp; the filter's mean obeys no linear equation, so there is no exact
/// curve to compare with, only the band). Bernoulli sensor links have the bounds; other
/// models are simulated and reported inconclusive.
json evaluate_kalman_point(const Batch& batch, const PointSpec& point, int threads) {
  const auto start = std::chrono::steady_clock::now();
  const Spec& spec = point.spec;
  const Plant& plant = spec.plant;
  const design::Loop loop = design::resolve_loop(spec);
  const LossSpec& sensor = loop.network.sensor.loss;
  const SwitchProcess arrivals = sensor.process();
  json out;
  out["index"] = point.index;
  out["system"] = spec.name.empty() ? batch.systems[point.system].label : spec.name;
  out["system_index"] = point.system;
  out["model"] = "kalman";
  out["p"] = sensor.model == LossModel::kBernoulli || sensor.model == LossModel::kMarkov ? json(sensor.p) : json(nullptr);
  out["q"] = sensor.model == LossModel::kMarkov ? json(sensor.q) : json(nullptr);
  json parameters = json::object();
  for (const auto& [path, values] : batch.path_sweeps) parameters[path] = loop.network.value(path);
  out["parameters"] = parameters;
  out["capacity_bits"] = "inf";
  out["estimator"] = std::string(to_string(MonteCarloEstimator::kPlain));
  out["quantity"] = "tr P_k of the Kalman filter with intermittent observations (random Riccati recursion)";
  const int K = static_cast<int>(batch.steps);
  out["horizon"] = {{"steps", K}, {"steps_requested", batch.steps}, {"needed", nullptr}, {"adequate", true},
                    {"auto_steps", batch.auto_steps}, {"note", "the bounds hold at every step: no horizon is needed"}};
  const design::CriticalArrival critical = design::critical_arrival_probability(plant.A, plant.C);
  std::optional<design::TransientCovarianceBounds> bounds;
  BoundednessVerdict exact_verdict = BoundednessVerdict::kUndetermined;
  std::string reason;
  if (sensor.model == LossModel::kBernoulli) {
    const double lambda = 1 - sensor.p;
    bounds = design::expected_covariance_bounds_at(plant.A, plant.C, plant.W, plant.V, plant.P0, lambda, K);
    const double decided_at = critical.exact ? *critical.exact : critical.upper;
    if (lambda > decided_at) exact_verdict = BoundednessVerdict::kBounded;
    else if (lambda <= (critical.exact ? *critical.exact : critical.lower))
      exact_verdict = BoundednessVerdict::kUnbounded;
  }
  out["exact_verdict"] = std::string(to_string(exact_verdict));
  out["exact_of"] = "bounds of the Kalman filter's E[P_k] (lambda_c bounds; S_k <= E[P_k] <= X_k)";
  out["paper_verdict"] = std::string(to_string(lyapunov::paper::PaperVerdict::kNone));
  out["paper_rule"] = "n/a: the paper has no estimator";
  out["paper_bound"] = nullptr;
  out["rho_exact"] = nullptr;
  out["rho_fitted"] = nullptr;
  out["rho_fitted_se"] = nullptr;
  out["fit_summary"] = nullptr;
  // The record of the other points (K <= 10^6 fits an int).
  std::vector<int> record;
  for (const std::int64_t k : recorded_steps(K)) record.push_back(static_cast<int>(k));
  const double threshold = bounds ? 10 * std::max(bounds->upper.trace(), 1e-300) : 10 * std::max(plant.P0.trace(), 1.0);
  const std::uint64_t seed = point_seed(batch, point);
  const design::RiccatiMonteCarlo mc = design::random_riccati_monte_carlo(
      plant.A, plant.C, plant.W, plant.V, plant.P0, arrivals, K, static_cast<int>(batch.trajectories), seed, threads,
      record, threshold);
  const bool heavy = design::riccati_second_moment_infinite(plant.A, arrivals);
  const double mean = mc.mean.back(), se = mc.standard_error.back();
  json mc_vs = {{"status", "no_bounds"}, {"worst_z", nullptr}, {"k", K}, {"mc_mean", number_or_null_json(mean)},
                {"mc_se", number_or_null_json(se)}, {"lower_bound", nullptr}, {"upper_bound", nullptr}};
  Classification classification = Classification::kInconclusive;
  if (mc.diverged) {
    reason = "sample paths left the double range";
    if (exact_verdict == BoundednessVerdict::kBounded && !heavy) classification = Classification::kContradiction;
  } else if (bounds) {
    const double lo = bounds->lower.trace(), hi = bounds->upper.trace();
    const double distance = mean < lo ? lo - mean : mean > hi ? mean - hi : 0.0;
    const double z = se > 0 ? distance / se : (distance > 0 ? std::numeric_limits<double>::infinity() : 0.0);
    mc_vs["lower_bound"] = lo;
    mc_vs["upper_bound"] = hi;
    mc_vs["worst_z"] = number_or_null_json(z);
    mc_vs["status"] = distance == 0 ? "within_bounds" : "outside_bounds";
    if (heavy) {
      reason = "E[(tr P_k)^2] grows without bound (runs of losses): the mean's error bar cannot be trusted";
    } else if (z > kKalmanContradictionZ) {
      classification = Classification::kContradiction;
      reason = "the Monte Carlo mean of tr P_" + std::to_string(K) + " lies " + format_number(z, 3) +
               " standard errors outside the exact bounds";
    } else {
      classification = Classification::kAgrees;
      reason = distance == 0 ? "the Monte Carlo mean lies between the exact bounds"
                             : "the Monte Carlo mean lies within " + format_number(kKalmanContradictionZ) +
                                   " standard errors of the exact bounds";
    }
  } else {
    reason = "the bounds are for i.i.d. arrivals (a Bernoulli sensor link); this one is " +
             std::string(to_string(sensor.model));
  }
  out["mc_verdict"] = mc.diverged ? "diverged" : "bounded";
  out["mc_vs_exact"] = mc_vs;
  out["classification"] = std::string(to_string(classification));
  out["reason"] = reason;
  out["heavy_tails"] = heavy;
  json ks = json::array(), means = json::array(), errors = json::array(), theory = json::array();
  for (std::size_t i = 0; i < mc.k.size(); ++i) {
    ks.push_back(mc.k[i]);
    means.push_back(number_or_null_json(mc.mean[i]));
    errors.push_back(number_or_null_json(mc.standard_error[i]));
    theory.push_back(nullptr);
  }
  out["curve"] = {{"k", ks}, {"mc_mean", means}, {"mc_se", errors}, {"theory", theory}};
  out["seed"] = seed;
  out["trajectories"] = batch.trajectories;
  out["steps"] = K;
  out["seconds"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return out;
}

}  // namespace

json evaluate_point(const Batch& batch, const PointSpec& point, int threads) {
  if (point.spec.estimator && point.spec.estimator->type == EstimatorSpec::Type::kKalman)
    return evaluate_kalman_point(batch, point, threads);
  if (point.spec.network) return evaluate_network_point(batch, point, threads);
  Evidence ev;
  ev.start = std::chrono::steady_clock::now();
  ev.estimator = batch.estimator;
  const Spec& spec = point.spec;
  const Plant& plant = spec.plant;
  const design::Loop loop = design::resolve_loop(spec);
  const design::ResolvedGain& gain = loop.gain;
  const Matrix G = plant.A - plant.B * gain.L;
  // Self-test of the verifier: COVOP_VERIFY_SEEDED_FAULT=gain-sign simulates the loop with
  // -L while the theory keeps L (a bug a verification tool must catch as a contradiction).
  const bool seeded_gain_sign = ev.seeded_gain_sign = seeded_fault_gain_sign();
  const Matrix simulated_L = seeded_gain_sign ? Matrix(-gain.L) : gain.L;
  const SwitchChain chain = SwitchChain::of(spec.loss->process());
  const bool markov = spec.loss->model == LossModel::kMarkov;
  const double p = spec.loss->p;
  const std::optional<double> q = markov ? std::optional<double>(spec.loss->q) : std::nullopt;
  const double C = spec.channel.capacity_bits;
  const bool finite = ev.finite = spec.channel.finite();

  json out;
  out["index"] = point.index;
  out["system"] = spec.name.empty() ? batch.systems[point.system].label : spec.name;
  out["system_index"] = point.system;
  out["model"] = markov ? "markov" : "bernoulli";
  out["p"] = p;
  out["q"] = number_or_null_json(q);
  out["capacity_bits"] = finite ? json(C) : json("inf");

  // Exact: rho of the recursion the estimators sample (see the header).
  double& rho_exact = ev.rho_exact;
  std::optional<ScalarModeModel> scalar_model;
  std::optional<VectorModeModel> vector_model;
  if (plant.scalar()) {
    scalar_model = lyapunov::scalar_mode_model(plant.A(0, 0), plant.B(0, 0), gain.L(0, 0), plant.W(0, 0),
                                               plant.P0(0, 0), C, spec.channel.epsilon);
    rho_exact = lyapunov::product_growth(chain, scalar_model->a);
  } else {
    vector_model = lyapunov::vector_mode_model(plant.A, plant.B, gain.L, plant.W, plant.P0, C, spec.channel.epsilon);
    const double rho_covariance =
        markov ? lyapunov::spectral_radius(lyapunov::MarkovOperator(plant.A, G, p, *q)).value
               : lyapunov::spectral_radius(lyapunov::BernoulliOperator(plant.A, G, p)).value;
    rho_exact = rho_covariance;
    if (vector_model->quantized()) rho_exact = std::max(rho_covariance, lyapunov::product_growth(chain, vector_model->step_factor));
  }
  set_horizon(batch, batch.estimator != MonteCarloEstimator::kEnumerate, ev, out);
  const std::int64_t K = ev.K;
  ev.theory = scalar_model ? lyapunov::scalar_model_second_moment(*scalar_model, chain, K)
                           : lyapunov::vector_model_second_moment(*vector_model, chain, K);
  const StabilityVerdict exact_verdict = ev.exact_verdict =
      rho_exact < 1 ? StabilityVerdict::kStable : StabilityVerdict::kUnstable;
  out["rho_exact"] = rho_exact;
  out["exact_of"] = finite ? "the paper's quantization-noise model at this capacity (what the switch estimators sample)"
                           : "the loop (infinite capacity)";
  out["exact_verdict"] = std::string(to_string(exact_verdict));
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
  const lyapunov::paper::Verdict paper = lyapunov::paper::verdict(plant.A, plant.B, gain.L, p, q, C);
  ev.paper_verdict = paper.verdict;
  const std::string& paper_rule = paper.rule;
  const std::optional<double>& paper_bound = paper.bound;
  out["paper_verdict"] = std::string(to_string(paper.verdict));
  out["paper_rule"] = paper_rule;
  out["paper_bound"] = number_or_null_json(paper_bound);

  // Monte Carlo, of the model with the simulated gain (the same as the theory's unless a
  // fault is seeded).
  std::optional<ScalarModeModel> sim_scalar = scalar_model;
  std::optional<VectorModeModel> sim_vector = vector_model;
  if (seeded_gain_sign) {
    if (plant.scalar())
      sim_scalar = lyapunov::scalar_mode_model(plant.A(0, 0), plant.B(0, 0), simulated_L(0, 0), plant.W(0, 0),
                                               plant.P0(0, 0), C, spec.channel.epsilon);
    else
      sim_vector = lyapunov::vector_mode_model(plant.A, plant.B, simulated_L, plant.W, plant.P0, C, spec.channel.epsilon);
  }
  const std::vector<std::int64_t>& record = ev.record;
  const std::uint64_t seed = ev.seed = point_seed(batch, point);
  std::vector<double>&means = ev.means, &errors = ev.errors;
  std::string& reason = ev.reason;
  bool& heavy = ev.heavy;
  std::string& heavy_note = ev.heavy_note;
  if (batch.estimator == MonteCarloEstimator::kEnumerate) {
    const std::vector<double> exact = sim_scalar ? enumerate_second_moment(*sim_scalar, chain, static_cast<int>(K))
                                                 : enumerate_second_moment(*sim_vector, chain, static_cast<int>(K));
    for (const auto k : record) {
      means.push_back(exact[k]);
      errors.push_back(0);
    }
  } else if (batch.estimator == MonteCarloEstimator::kPlain) {
    SimulationConfig config;
    config.plant = plant;
    config.L = simulated_L;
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
    lyapunov::SwitchModel model;
    model.chain = &chain;
    model.scalar = sim_scalar ? &*sim_scalar : nullptr;
    model.vector = sim_vector ? &*sim_vector : nullptr;
    switch_evidence(batch, model, threads, ev);
  }
  if (batch.estimator == MonteCarloEstimator::kPlain || batch.estimator == MonteCarloEstimator::kConditional) {
    if (scalar_model) {
      heavy = lyapunov::fourth_moment_growth(chain, sim_scalar->a) >= 1;
      heavy_note = "E||x||^4 is infinite";
    } else {
      const lyapunov::FourthMomentGrowth g = lyapunov::fourth_moment_growth_exact(chain, sim_vector->F);
      heavy = g.verdict != lyapunov::FourthMomentVerdict::kFinite;
      heavy_note = g.verdict == lyapunov::FourthMomentVerdict::kInfinite ? "E||x||^4 is infinite (fourth-moment operator rho = " + format_number(g.rho, 6) + ")"
                                           : "whether E||x||^4 is finite is undetermined";
    }
  }
  judge(batch, ev, out);
  return out;
}

}  // namespace covop::app
