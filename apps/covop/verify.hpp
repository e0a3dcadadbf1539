#pragma once
// `covop verify`: batch checks of theory against simulation.
//
// Each point (a system at one p, q, capacity) gets three verdicts:
//  * exact: rho < 1 for the exact spectral radius of the second-moment recursion the
//    Monte Carlo estimators sample — the loop itself at infinite capacity; at finite
//    capacity the paper's quantization-noise model (scalar: Lemmas 2-3/11-12; vector:
//    Algorithm 2, whose mean recursion is block triangular in (E[P 1{j}], E[Delta^2 1{j}]),
//    so rho = max(rho of the covariance operator, rho of the step recursion)). The
//    `exact_of` field says which.
//  * paper: Theorem 4 (scalar, finite C) or Theorem 7 (Bernoulli); Theorem 13 (scalar,
//    finite C) or the Theorem 13/16 ratio test (Markov); "none" where the paper's
//    premise fails (||A - BL||_2 >= 1).
//  * mc_vs_exact: the Monte Carlo curve against the exact E||x_k||^2 (the model's recursion
//    from P0) at every recorded step at once: z_k = (mean_k - exact_k) / se_k against the
//    Bonferroni limit for a 99.9% family level. "consistent" / "inconsistent", "untrusted"
//    when the error bars are not honest (heavy tails of plain/conditional, degenerate
//    importance weights), "not_applicable" (plain sample paths at finite capacity run the
//    real quantizer, not the paper's noise model).
//  * mc: the growth rate fitted (Ceres, design/growth_fit.hpp) to the estimated
//    E ||x_k||^2, standard errors by the sandwich estimator over the per-path values (the
//    steps of one path are correlated; plain: independent steps, said in fit_summary):
//    "unstable" when rho_fitted - 3 se > 1, "stable" when rho_fitted + 3 se < 1 or when the
//    curve shows no significant transient over the fit window (bounded); "inconclusive",
//    with the reason, when the fit does not describe the data (reduced chi^2 > 4), the
//    horizon is shorter than 3 / |1 - rho_exact| steps or the same fit of the exact curve
//    over the window misses rho_exact (a transient), the error bars cannot be trusted
//    (heavy tails, degenerate weights), or the budget cannot separate rho from 1.
// classification, the first that applies: contradiction (mc_vs_exact inconsistent, or mc
// decided and differs from exact: a bug alarm), paper_wrong (paper decided, differs from
// exact, mc agrees with exact), inconclusive (mc undecided), agrees.
//
// Randomness: point i of the batch uses the seed splitmix64(seed, i) for its paths, so
// a point's result does not depend on which thread or MPI rank computes it.
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "covop/core/spec.hpp"
#include "covop/core/switch_estimators.hpp"
#include "covop/lyapunov/paper.hpp"

namespace covop::app {

/// A stability verdict of a point: exact_verdict (kStable | kUnstable), mc_verdict and the
/// growth fits' verdicts (kStable | kUnstable | kInconclusive).
enum class StabilityVerdict { kStable, kUnstable, kInconclusive };
std::string_view to_string(StabilityVerdict verdict);  ///< "stable" | "unstable" | "inconclusive"

/// The exact verdict of a point with a Kalman estimator: whether the filter's E[P_k] stays
/// bounded (decided where the arrival probability lies outside the bounds on lambda_c).
enum class BoundednessVerdict { kBounded, kUnbounded, kUndetermined };
std::string_view to_string(BoundednessVerdict verdict);  ///< "bounded" | "unbounded" | "undetermined"

/// mc_vs_exact.status: the Monte Carlo curve against the exact one (see above).
enum class CurveComparison { kNotApplicable, kConsistent, kInconsistent, kUntrusted };
/// "not_applicable" | "consistent" | "inconsistent" | "untrusted"
std::string_view to_string(CurveComparison status);

/// A point's classification (see above).
enum class Classification { kAgrees, kPaperWrong, kInconclusive, kContradiction };
/// "agrees" | "paper_wrong" | "inconclusive" | "contradiction"
std::string_view to_string(Classification classification);
/// Every classification (the counts of verify.json list them all).
inline constexpr Classification kClassifications[] = {Classification::kAgrees, Classification::kPaperWrong,
                                                      Classification::kInconclusive, Classification::kContradiction};

struct BatchSystem {
  std::string label;  ///< the path as written, or "systems[i] (inline)"
  SpecFile file;
};

struct Batch {
  std::string path;
  std::string hash;
  std::vector<BatchSystem> systems;
  std::optional<std::vector<double>> p, q, capacity_bits;
  /// Sweeps of network parameter paths ("network.actuator.loss.p", ...), in key order;
  /// they apply to the systems with a network section (see expand_points).
  std::vector<std::pair<std::string, std::vector<double>>> path_sweeps;
  MonteCarloEstimator estimator = MonteCarloEstimator::kImportance;
  bool estimator_given = false;  ///< the batch names its estimator (else network points run plain)
  std::int64_t trajectories = 20000;
  std::int64_t steps = 200;
  std::uint64_t seed = 1;
  bool auto_steps = false;  ///< --auto-steps: extend each point's horizon (see kAutoStepsCap)
};

/// The horizon must reach kHorizonFactor / |1 - rho_exact| steps for the growth fit to see
/// the asymptotic rate; --auto-steps extends a point's steps up to that, at most kAutoStepsCap.
constexpr double kHorizonFactor = 3;
constexpr std::int64_t kAutoStepsCap = 20000;

/// Reads and validates a batch file (InputError naming the field, e.g. "systems[2]",
/// "sweeps.p[1]"). Spec paths are relative to the batch file's folder or absolute.
Batch load_batch(const std::string& path);
/// Parses batch text; `batch` carries the path (relative spec paths are resolved against
/// its folder) and hash. Throws InputError. load_batch reads the file and calls this.
Batch parse_batch(const std::string& text, Batch batch);

/// One (system, p, q, capacity) to check, or for a network system one combination of its
/// swept parameter paths.
struct PointSpec {
  int index = 0;
  int system = 0;
  Spec spec;  ///< with the point's loss and capacity (or network parameters) applied
};
/// The points of the batch, systems in order, each system's sweeps as a grid.
/// A system with a network section takes the path sweeps (each must be one of its
/// parameter paths) and refuses sweeps.p / sweeps.q (they set the paper loop's loss) and a
/// finite capacity (the jump system has no quantizer); its Monte Carlo is the plain
/// estimator of the jump system, so a batch naming another estimator is refused for it.
/// A path sweep with no network system to apply to is refused. InputError names the field.
std::vector<PointSpec> expand_points(const Batch& batch);

/// Everything verify reports about a point, as JSON (the unit that MPI ranks exchange).
/// Keys: index, system, system_index, model ("bernoulli", "markov", or "network"), p, q
/// (null for network points), parameters (network points: the swept parameter paths with
/// their values at the point), capacity_bits, exact_verdict,
/// paper_verdict, mc_verdict, rho_exact, exact_of, rho_fitted, rho_fitted_se,
/// asymptote_fitted, asymptote_fitted_se, asymptote_exact, paper_rule, paper_bound,
/// classification, reason, estimator, seed, trajectories, steps, seconds, curve
/// {k, mc_mean, mc_se, theory}, fit_summary.
nlohmann::json evaluate_point(const Batch& batch, const PointSpec& point, int threads);

/// classification from the three verdicts (the header's order).
/// mc_vs_exact: the status of the curve comparison (kInconsistent is a contradiction).
Classification classify(StabilityVerdict exact, lyapunov::paper::PaperVerdict paper, StabilityVerdict mc,
                        CurveComparison mc_vs_exact = CurveComparison::kNotApplicable);

}  // namespace covop::app
