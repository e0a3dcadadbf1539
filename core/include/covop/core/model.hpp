#pragma once
/** \file
 * \brief The loop's description (plant, gain, loss model, estimator, cost, channel), as
 * validated from a spec file.
 *
 * The loop's description, as validated from a spec file (docs/theory.md §1):
 * - plant: \f$x^+ = A x + B u + w\f$, \f$w \sim \mathcal{N}(0, W)\f$,
 *   \f$x_0 \sim \mathcal{N}(0, P_0)\f$;
 * - gain: \f$u = -L \hat x\f$ (the paper's sign), given or LQR-designed;
 * - switch: \f$\gamma_k = 1\f$: OFF (nothing received, loop open); \f$\gamma_k = 0\f$: ON;
 * - channel: `capacity_bits` per use (infinite allowed), the step recursion's
 *   \f$\epsilon\f$.
 */
#include <cstdint>
#include <initializer_list>
#include <limits>
#include <optional>
#include <string>
#include <string_view>

#include "covop/core/tolerances.hpp"
#include "covop/core/types.hpp"

namespace covop {

struct Plant {
  Matrix A;   ///< n x n
  Matrix B;   ///< n x m
  Matrix W;   ///< n x n noise covariance, PSD (default I)
  Matrix P0;  ///< n x n initial covariance, PSD (default I)
  /// Sample time in seconds (spec `plant.Ts`, or its older name `plant.dt`): step counts
  /// are expressed as times in reports, and a continuous model is discretised at it; 0
  /// when the spec gives none.
  double dt = 0;
  /// Output matrices (spec plant.C, plant.D): \f$y = C x + D u + v\f$. State feedback
  /// ignores them; the `estimator` section filters \f$y\f$. Empty when absent.
  Matrix C, D;
  /// Measurement noise covariance (spec plant.V, p x p symmetric positive definite;
  /// default I when C is given). Empty without C.
  Matrix V;
  /// The continuous-time model the spec gave (plant.continuous = true), before its
  /// zero-order-hold discretisation at dt into A, B, W. Empty otherwise.
  Matrix A_continuous, B_continuous, W_continuous;
  bool continuous() const { return A_continuous.size() > 0; }
  int n() const { return static_cast<int>(A.rows()); }
  int m() const { return static_cast<int>(B.cols()); }
  bool scalar() const { return n() == 1 && m() == 1; }
};

/// How the gain is obtained. The spec only describes it; design/ resolves LQR gains
/// (core knows nothing of the analysis, docs/theory.md §3).
struct GainSpec {
  enum class Source { kGiven, kLqr };
  Source source = Source::kLqr;
  Matrix L;              ///< m x n, when source == kGiven
  Matrix Q;              ///< n x n, when source == kLqr
  Matrix R;              ///< m x m, when source == kLqr
  bool defaulted = false;  ///< true when the spec had no "gain" (LQR with Q = I, R = I)
};
std::string_view to_string(GainSpec::Source source);  ///< "given" | "lqr"

/// The name of a loss model (spec `loss.model`, `network.<link>.loss.model`). Its
/// parameters live in LossSpec (covop/core/network.hpp), the chain it stands for in
/// SwitchProcess:
/// - `bernoulli`: i.i.d. losses, \f$P(\mathrm{lost}) = p\f$ (one state);
/// - `markov`: the paper's two-state chain
///   \f$T = \left[\begin{array}{cc} 1-p & p \\ q & 1-q \end{array}\right]\f$ over (ON, OFF),
///   lost iff OFF;
/// - `gilbert-elliott`: the same chain over (good, bad), lost with probability loss_good /
///   loss_bad in the current state;
/// - `chain`: any finite chain: transition matrix, per-state loss probabilities,
///   initial distribution.
enum class LossModel { kBernoulli, kMarkov, kGilbertElliott, kChain };
/// "bernoulli" | "markov" | "gilbert-elliott" | "chain"
std::string_view to_string(LossModel model);
/// The model named `name`, among `allowed` (InputError naming `field` and listing the
/// allowed names otherwise).
LossModel loss_model_from_string(std::string_view name, const std::string& field,
                                 std::initializer_list<LossModel> allowed = {LossModel::kBernoulli, LossModel::kMarkov,
                                                                             LossModel::kGilbertElliott,
                                                                             LossModel::kChain});

/// The spec's `estimator` section: how the controller's side estimates x from y over the
/// sensor link. kKalman: the time-varying Kalman filter with intermittent observations
/// (covop/design/estimation.hpp), whose loop covop bounds. kFixedGain: the predictor /
/// corrector with a fixed gain K (covop/core/network.hpp, OutputFeedback), whose loop is
/// a jump system and analysed exactly; K given (n x p), or `kalman_gain` for the
/// steady-state Kalman gain of (A, C, W, V) without losses (resolved by design/).
struct EstimatorSpec {
  enum class Type { kKalman, kFixedGain };
  Type type = Type::kKalman;
  Matrix K;                  ///< kFixedGain with a given gain
  bool kalman_gain = false;  ///< kFixedGain with "K": "kalman"
};

/// Stage cost \f$x^{\mathsf T} Q x + u^{\mathsf T} R u\f$ of a loop (spec `cost`), \f$Q\f$ and
/// \f$R\f$ PSD.
struct CostWeights {
  Matrix Q, R;
};

struct Channel {
  double capacity_bits = std::numeric_limits<double>::infinity();
  double epsilon = kChannelEpsilon;  ///< the paper's small constant in the step-size recursion
  bool finite() const { return capacity_bits < std::numeric_limits<double>::infinity(); }
};

enum class QuantizerKind { kIdeal, kFinite, kZoom };
std::string_view to_string(QuantizerKind kind);
/// Throws InputError(field, ...) for an unknown name.
QuantizerKind quantizer_from_string(std::string_view name, const std::string& field);

struct SimulationOptions {
  std::int64_t steps = 1000;
  std::int64_t trajectories = 10000;
  std::uint64_t seed = 1;
  QuantizerKind quantizer = QuantizerKind::kIdeal;
};

}  // namespace covop
