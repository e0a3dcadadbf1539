#pragma once
// The loop's description, as validated from a spec file (DESIGN.md 1):
//   plant    x+ = A x + B u + w,  w ~ N(0, W),  x0 ~ N(0, P0);
//   gain     u = -L x_hat (the paper's sign), given or LQR-designed;
//   switch   gamma_k = 1: OFF (nothing received, loop open); gamma_k = 0: ON;
//   channel  capacity_bits per use (infinite allowed), the step recursion's epsilon.
#include <cstdint>
#include <limits>
#include <optional>
#include <string>
#include <string_view>
#include <variant>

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
  /// Output matrices (spec plant.C, plant.D): validated, used by output feedback later;
  /// state feedback ignores them. Empty when absent.
  Matrix C, D;
  /// The continuous-time model the spec gave (plant.continuous = true), before its
  /// zero-order-hold discretisation at dt into A, B, W. Empty otherwise.
  Matrix A_continuous, B_continuous, W_continuous;
  bool continuous() const { return A_continuous.size() > 0; }
  int n() const { return static_cast<int>(A.rows()); }
  int m() const { return static_cast<int>(B.cols()); }
  bool scalar() const { return n() == 1 && m() == 1; }
};

/// How the gain is obtained. The spec only describes it; design/ resolves LQR gains
/// (core knows nothing of the analysis, DESIGN.md 3).
struct GainSpec {
  enum class Source { kGiven, kLqr };
  Source source = Source::kLqr;
  Matrix L;              ///< m x n, when source == kGiven
  Matrix Q;              ///< n x n, when source == kLqr
  Matrix R;              ///< m x m, when source == kLqr
  bool defaulted = false;  ///< true when the spec had no "gain" (LQR with Q = I, R = I)
};
std::string_view to_string(GainSpec::Source source);  ///< "given" | "lqr"

/// i.i.d. losses: P(gamma_k = 1) = p.
struct BernoulliLoss {
  double p = 0;
};

/// Two-state chain, T = [[1-p, p], [q, 1-q]] over (ON, OFF):
/// p = P(ON -> OFF), q = P(OFF -> ON); stationary P(OFF) = p / (p + q).
struct MarkovLoss {
  double p = 0;
  double q = 0;
  std::optional<double> pi0;  ///< P(switch starts OFF); default: stationary
  /// p / (p + q); requires p + q > 0.
  double stationary_off_probability() const;
  /// pi0 if given, else the stationary probability.
  double initial_off_probability() const;
};

using LossModel = std::variant<BernoulliLoss, MarkovLoss>;

/// Stage cost x^T Q x + u^T R u of a loop (spec `cost`), Q and R PSD.
struct CostWeights {
  Matrix Q, R;
};

struct Channel {
  double capacity_bits = std::numeric_limits<double>::infinity();
  double epsilon = 1e-6;  ///< the paper's small constant in the step-size recursion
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
