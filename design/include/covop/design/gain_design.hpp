#pragma once
// Gain design (docs/theory.md §2.6): loss-tolerant, spectral-norm-feasible and
// intermittence-aware LQ gains, with the theoretical limits beside them.
//
// Objectives (u = -L x, G = A - B L):
//  * lqr: the optimal LQ gain under the spec's losses (modified Riccati for Bernoulli,
//    coupled Riccati for Markov; the plain DARE gain without losses). riccati.hpp.
//  * min-norm: min_L ||A - B L||_2 = ||(I - B B^+) A||_2 at L = B^+ A (closed form:
//    the columns of B^+ A remove the range of B from A's image, and no L can touch
//    (I - B B^+) A). A gain with ||G||_2 < 1 (the paper's Theorem 7 premise) exists iff
//    this minimum is < 1.
//  * norm-constrained-lqr: the paper's open problem: min J(L) s.t. ||G||_2 <= 1 - delta.
//    NLopt SLSQP with analytic gradients: dJ/dL by the Lyapunov adjoint (riccati.hpp),
//    d sigma_max(G)/dL = -B^T u_1 v_1^T (top singular pair, simple sigma_max).
//  * max-loss-tolerance: maximise the exact critical probability p*(L) (Bernoulli) or the
//    exact Markov region's area (Markov) over the usable gains
//        rho(A - B L) <= 1 - margin   and   J(L) <= cost_factor * J_ref,
//    J the average LQ cost per step at the spec's losses and J_ref that of the optimal
//    intermittent LQ gain L_ref (the nominal LQR gain and its loss-free cost when the
//    spec's losses leave no finite LQ cost). Unconstrained, the supremum is approached by
//    gains that are nearly marginal with astronomical cost (a cart-pole at 100 Hz:
//    rho(A - BL) = 1 - 2e-9, cost 1e21). Default margin: 1 - sqrt(rho(A - B L_ref)), i.e.
//    a recovery time constant at most twice L_ref's, so L_ref itself is always usable;
//    default cost_factor 10. From several starting gains: NLopt Subplex on the objective
//    with an extreme barrier (constraint violations score > 0, usable gains -p* <= 0),
//    then COBYLA with the two constraints explicit, then (Bernoulli) a gradient polish
//    under the same constraints: p*(L) is the root of rho(T_p(L)) = 1, so by
//    the implicit function theorem and the Perron eigenpair (V right, U left) at p*,
//        d rho/dp = <U, A V A^T - G V G^T>/<U,V>, d rho/dL = -2 (1-p) B^T U G V/<U,V>,
//        dp*/dL = -(d rho/dL)/(d rho/dp)
//    (valid where the Perron root is simple; p*(L) is not smooth everywhere).
//  * min-cost-at-loss: min J(L) s.t. p*(L) >= p_required (Markov: the exact boundary at
//    the spec's q, p_bar(q; L) >= p_required).
// Limits: sup_L p*(L) = 1/prod|lambda_u(A)|^2 for one input (Elia, Syst. Control Lett.
// 54, 2005); 1/rho(A)^2 bounds it for any number of inputs; p_c of the modified Riccati
// equation (bisection, riccati.hpp) is the exact supremum, bracketed.
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "covop/core/summary.hpp"
#include "covop/core/types.hpp"
#include "covop/design/riccati.hpp"

namespace covop::design {

enum class DesignObjective { kLqr, kMinNorm, kNormConstrainedLqr, kMaxLossTolerance, kMinCostAtLoss, kOutputFeedback };
/// "lqr" | "min-norm" | "norm-constrained-lqr" | "max-loss-tolerance" | "min-cost-at-loss" | "output-feedback"
/// (the last designs a fixed-gain (L, K) pair: design/output_feedback_design.hpp).
std::string_view to_string(DesignObjective objective);
/// Throws InputError(field, ...) for unknown names.
DesignObjective design_objective_from_string(std::string_view name, const std::string& field);

struct MinNormGain {
  Matrix L;                  ///< B^+ A
  double spectral_norm = 0;  ///< ||(I - B B^+) A||_2 = min_L ||A - B L||_2
  bool feasible = false;     ///< spectral_norm < 1: some gain has ||A - B L||_2 < 1
};
MinNormGain min_norm_gain(const Matrix& A, const Matrix& B);

/// sigma_max(A - B L), and into `gradient` (when non-null) d sigma_max/dL = -B^T u_1 v_1^T
/// (u_1, v_1 the top singular vectors; valid where sigma_max is simple).
double spectral_norm_with_gradient(const Matrix& A, const Matrix& B, const Matrix& L, Matrix* gradient);

/// rho(A - B L), and into `gradient` (when non-null) d rho/dL = Re(conj(lambda) d lambda/dL)/|lambda|
/// with d lambda/dL = -(B^T w) v^T / (w^T v) for the top eigenvalue lambda (v right, w left
/// eigenvector; valid where lambda is simple).
double spectral_radius_with_gradient(const Matrix& A, const Matrix& B, const Matrix& L, Matrix* gradient);

/// p*(L) with its gradient dp*/dL (m x n; empty where it does not exist: p* in {0, 1}
/// or a Perron root that is not simple).
struct CriticalProbabilityGradient {
  double critical_p = 0;
  Matrix gradient;
};
CriticalProbabilityGradient critical_p_with_gradient(const Matrix& A, const Matrix& B, const Matrix& L);

/// Markov: p_bar(q) = sup{p : rho(A_markov(s, q)) < 1 for all s <= p} for one q in
/// [0, 1] (exact: lyapunov::markov_critical_probability, the pencil of the affine family
/// p -> A_markov(p, q), dense for small n and matrix-free Krylov above), and the region's area int_0^1 p_bar(q) dq by adaptive Simpson
/// quadrature to absolute `tolerance` on [q0, 1], q0 = 1 - 1/rho(A)^2 (p_bar = 0 below:
/// the OFF mode alone diverges). p_bar typically rises from 0 to 1 over a narrow band of
/// q with kinks at both ends, which a fixed rule steps over; the adaptive rule refines
/// there.
double markov_critical_p(const Matrix& A, const Matrix& closed_loop, double q);
double markov_region_area(const Matrix& A, const Matrix& closed_loop, double tolerance = 1e-7);

struct DesignLimits {
  double critical_p_upper_bound = 1;                 ///< min(1, 1/rho(A)^2)
  std::optional<double> critical_p_single_input;     ///< 1/prod|lambda_u|^2, one input only
  std::optional<RiccatiCriticalProbability> critical_p_riccati;  ///< bracket, when computed
  MinNormGain min_norm;                              ///< the spectral-norm verdict
};
/// `riccati_bracket`: also bracket p_c by bisection (costly near p_c for several inputs).
DesignLimits design_limits(const Matrix& A, const Matrix& B, bool riccati_bracket);

struct DesignProblem {
  Matrix A, B, W;
  Matrix Q, R;                 ///< LQ weights (the spec's gain.lqr, else identities)
  LossSpec loss;               ///< the spec's losses, bernoulli or markov (Bernoulli p = 0 without any)
  std::optional<Matrix> spec_gain;  ///< the spec's own gain (a starting point)
};

struct DesignOptions {
  DesignObjective objective = DesignObjective::kLqr;
  double delta = 0.01;                   ///< norm-constrained-lqr: ||G||_2 <= 1 - delta
  std::optional<double> p_required;      ///< min-cost-at-loss (required there)
  int max_evaluations = 4000;            ///< per NLopt run
  double max_seconds = 60;               ///< per NLopt run
  double xtol_rel = 1e-10;
  /// Bracket the modified Riccati p_c by bisection for several inputs (slow near p_c).
  bool riccati_bracket = true;
  /// max-loss-tolerance: rho(A - BL) <= 1 - margin; unset: 1 - sqrt(rho(A - B L_ref))
  /// (at most twice the reference gain's recovery time constant). In [0, 1).
  std::optional<double> margin;
  /// max-loss-tolerance: J(L) <= cost_factor * J_ref; >= 1 (1 keeps only L_ref's cost).
  double cost_factor = 10;
  /// Called with the fraction of the run done, in [0, 1] (for progress bars); may be empty.
  std::function<void(double)> progress;
  void validate() const;  ///< InputError naming the flag ("--delta", "--p-required", "--margin", "--cost-factor")
};

/// The usable-gain constraints of max-loss-tolerance, as applied.
struct UsableGainConstraints {
  double margin = 0;             ///< rho(A - BL) <= 1 - margin
  bool margin_defaulted = false; ///< margin = 1 - sqrt(rho(A - B L_ref))
  double cost_factor = 0;        ///< J(L) <= cost_factor * reference_cost
  double reference_cost = 0;     ///< J_ref
  std::string reference;         ///< "intermittent-lqr" | "lqr (loss-free cost)"
  double reference_spectral_radius = 0;  ///< rho(A - B L_ref)
  bool margin_active = false;    ///< the winner sits on rho = 1 - margin (to 1e-6 relative)
  bool cost_active = false;      ///< the winner sits on J = cost_factor J_ref (to 1e-6 relative)
};

/// One starting gain and what the optimiser made of it.
struct DesignStart {
  std::string name;            ///< "lqr", "modified-riccati near p_c", "deadbeat", ...
  Matrix initial_gain;
  double initial_value = 0;    ///< objective at the start (p*, area, or cost; inf = undefined)
  Matrix final_gain;
  double final_value = 0;
  bool feasible = false;
  std::string result;          ///< NLopt's result(s), or "closed form"
  int evaluations = 0;
};

struct DesignSummary {
  std::string algorithm;       ///< e.g. "NLopt LN_SBPLX + LD_SLSQP"
  std::string result;          ///< the winner's NLopt result, or "closed form"
  int evaluations = 0;         ///< over all starts
  double seconds = 0;
  std::vector<DesignStart> starts;
  std::string winner;          ///< name of the winning start
  Termination termination = Termination::kNotRun;  ///< kConverged, kNoSolution (infeasible), ...
  std::string message;
};

/// The designed gain re-verified by the exact analysis of lyapunov/.
struct DesignResult {
  DesignObjective objective = DesignObjective::kLqr;
  bool found = false;                      ///< a gain is returned
  Matrix L;
  std::optional<double> critical_p_exact;  ///< Bernoulli p*(L); Markov p_bar(q_spec; L)
  std::optional<double> markov_region_area;///< Markov specs
  double closed_loop_spectral_norm = 0;
  double closed_loop_spectral_radius = 0;  ///< rho(A - BL): near 1, recovery after losses is slow
  double rho = 0;                          ///< of the covariance operator at the spec's losses
  std::optional<double> lq_cost;           ///< average cost per step; nullopt when infinite
  /// max-loss-tolerance only: the constraints that define a usable gain.
  std::optional<UsableGainConstraints> constraints;
  /// The value no gain can exceed for this objective (Bernoulli: Elia's supremum for one
  /// input, the modified Riccati bracket's upper end, else 1/rho(A)^2), reported as a
  /// limit: it is approached, and attained only in special cases.
  std::optional<double> supremum;
  std::string supremum_source;             ///< how `supremum` was obtained
  /// critical_p_exact / supremum (Bernoulli max-loss-tolerance).
  std::optional<double> supremum_fraction;
  /// Set when a computed p* exceeded a printed limit by round-off and was clamped to it
  /// (the message says by how much).
  std::optional<std::string> clamp_note;
  DesignLimits limits;
  DesignSummary summary;
};

/// Shapes/finiteness/PSD are checked (std::invalid_argument); R PD, Q PSD.
DesignResult design_gain(const DesignProblem& problem, const DesignOptions& options);

}  // namespace covop::design
