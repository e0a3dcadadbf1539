#pragma once
// `covop analyze`: exact and paper results side by side for one spec.
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "cli_common.hpp"
#include "covop/core/spec.hpp"
#include "covop/design/estimation.hpp"
#include "covop/design/gain.hpp"
#include "covop/design/loop.hpp"
#include "covop/design/lqg.hpp"
#include "covop/lyapunov/generalized.hpp"
#include "covop/lyapunov/jump.hpp"
#include "covop/lyapunov/markov.hpp"
#include "covop/lyapunov/paper.hpp"
#include "covop/lyapunov/stability.hpp"

namespace covop::app {

/// Everything `analyze` reports. Optional fields are null in JSON.
struct Analysis {
  SpecFile spec;
  design::Loop loop;          ///< the spec resolved: gain, network, cost
  design::ResolvedGain gain;  ///< loop.gain
  Matrix closed_loop;
  double A_spectral_norm = 0, closed_loop_spectral_norm = 0;
  double A_spectral_radius = 0, closed_loop_spectral_radius = 0;

  // Bernoulli, infinite capacity (docs/theory.md §2.1).
  std::optional<double> bernoulli_p;
  std::optional<lyapunov::SpectralRadius> operator_spectral_radius;
  std::optional<bool> mean_square_stable;
  std::optional<lyapunov::GeneralizedSolution> steady_state;
  lyapunov::CriticalProbability critical;  ///< exact
  lyapunov::paper::Theorem7 theorem7;     ///< paper (sufficient only)
  std::optional<double> almost_sure_critical_p;  ///< scalar, exact
  std::optional<double> tail_index;              ///< scalar at p, exact

  // Markov losses, infinite capacity (docs/theory.md §2.2); present for Markov specs.
  struct MarkovPart {
    double p = 0, q = 0;
    std::optional<double> pi0;
    lyapunov::SpectralRadius operator_spectral_radius;  ///< exact
    bool mean_square_stable = false;                    ///< exact
    std::optional<lyapunov::MarkovSteadyState> steady_state;
    lyapunov::paper::MarkovRatioTest paper;             ///< Theorems 13/16 (approximation)
    std::optional<Matrix> paper_steady_state;           ///< Lemma 15 at the stationary pi
    std::optional<double> paper_ratio_bound_at_capacity;  ///< Theorem 13 part 2 (scalar, finite C)
    std::optional<double> paper_variance_at_capacity;     ///< Theorem 13 part 2 variance
  };
  std::optional<MarkovPart> markov;
  // The loop's network as one jump system (core/network.hpp): the `network` section, or
  // the shorthand `loss` as the sensor link with zero input; present for every spec.
  struct NetworkPart {
    JumpSystem system;
    lyapunov::SpectralRadius operator_spectral_radius;  ///< exact
    bool mean_square_stable = false;
    std::optional<lyapunov::JumpSteadyState> steady_state;
    std::optional<double> lq_cost;      ///< lim E[x'Qx + u'Ru] of the given gain, applied u
    std::string lq_cost_weights;        ///< "gain.lqr" | "identity"
    /// The critical value along each scalar loss parameter, by path.
    std::vector<std::pair<std::string, lyapunov::JumpCritical>> critical;
    /// The paper's hypotheses hold (sensor link only, zero input, Bernoulli or two-state
    /// losses): its model, bernoulli or markov; empty otherwise.
    std::optional<LossModel> paper_model;
  };
  std::optional<NetworkPart> network;

  // The `estimator` section: the intermittent Kalman filter's bounds (design/estimation.hpp);
  // present for specs with one.
  struct EstimationPart {
    std::optional<double> arrival_probability;  ///< lambda = 1 - p of a Bernoulli sensor link
    design::CriticalArrival critical;
    std::optional<design::ExpectedCovarianceBounds> bounds;  ///< at lambda (Bernoulli sensor link)
    std::string note;  ///< why the bounds at lambda are absent, when they are
  };
  std::optional<EstimationPart> estimation;

  // LQG with the Kalman filter and acknowledgements: the separated design (design/lqg.hpp);
  // present for specs with an estimator section.
  std::optional<design::LoopLqg> lqg;

  // Capacity (docs/theory.md §2.3, 2.4).
  double capacity_bits = 0;  ///< inf when infinite
  double data_rate_floor_bits = 0;
  std::optional<double> paper_critical_p;      ///< Theorem 4 parts 2-3 (scalar, finite C)
  std::optional<double> paper_floor_bits;      ///< Theorem 4 part 3 (scalar, finite C)
  std::optional<double> paper_variance;        ///< Theorem 4 part 2 variance at p
  std::optional<double> erasure_critical_p;    ///< data-rate theorem (scalar, finite C)
  std::optional<double> erasure_floor_bits;    ///< log2|alpha| (scalar, finite C)
};

/// `along`: the one parameter path of network.critical (InputError "--along" naming the
/// allowed paths otherwise); every path when absent.
Analysis run_analysis(const std::string& spec_path, const LossOverrides& overrides,
                      const std::optional<std::string>& along = std::nullopt);
/// The same for a spec already read (the Python binding's entry: a spec built in memory).
Analysis run_analysis(SpecFile file, const std::optional<std::string>& along = std::nullopt);
nlohmann::json analysis_to_json(const Analysis& analysis);
std::string analysis_report(const Analysis& analysis);

}  // namespace covop::app
