#pragma once
/** \file
 * \brief Gain design for the paper's loop: LQR, min-norm, norm-constrained LQR,
 * max-loss-tolerance and min-cost-at-loss objectives, with the theoretical limits beside
 * them.
 *
 * Gain design (docs/theory.md §2.6): loss-tolerant, spectral-norm-feasible and
 * intermittence-aware LQ gains, with the theoretical limits beside them.
 *
 * **Objectives** (\f$u = -L x\f$, \f$G = A - B L\f$):
 * - lqr: the optimal LQ gain under the spec's losses (modified Riccati for Bernoulli,
 *   coupled Riccati for Markov; the plain DARE gain without losses). riccati.hpp.
 * - min-norm: \f$\min_L \|A - B L\|_2 = \|(I - B B^+) A\|_2\f$ at \f$L = B^+ A\f$ (closed form:
 *   the columns of \f$B^+ A\f$ remove the range of \f$B\f$ from \f$A\f$'s image, and no \f$L\f$ can
 *   touch \f$(I - B B^+) A\f$). A gain with \f$\|G\|_2 < 1\f$ (the paper's Theorem 7 premise)
 *   exists iff this minimum is \f$< 1\f$.
 * - norm-constrained-lqr: the paper's open problem: \f$\min J(L)\f$ s.t.
 *   \f$\|G\|_2 \le 1 - \delta\f$. NLopt SLSQP with analytic gradients: \f$dJ/dL\f$ by the
 *   Lyapunov adjoint (riccati.hpp),
 *   \f$d\sigma_{\max}(G)/dL = -B^{\mathsf T} u_1 v_1^{\mathsf T}\f$ (top singular pair, simple
 *   \f$\sigma_{\max}\f$).
 * - max-loss-tolerance: maximise the exact critical probability \f$p^*(L)\f$ (Bernoulli) or the
 *   exact Markov region's area (Markov) over the usable gains
 *   \f[ \rho(A - B L) \le 1 - \mathrm{margin} \quad \mbox{and} \quad
 *       J(L) \le \mathrm{cost\_factor} \cdot J_{\mathrm{ref}}, \f]
 *   \f$J\f$ the average LQ cost per step at the spec's losses and \f$J_{\mathrm{ref}}\f$ that of
 *   the optimal intermittent LQ gain \f$L_{\mathrm{ref}}\f$ (the nominal LQR gain and its
 *   loss-free cost when the spec's losses leave no finite LQ cost). Unconstrained, the
 *   supremum is approached by gains that are nearly marginal with astronomical cost (a
 *   cart-pole at 100 Hz: \f$\rho(A - BL) = 1 - 2 \cdot 10^{-9}\f$, cost \f$10^{21}\f$). Default
 *   margin: \f$1 - \sqrt{\rho(A - B L_{\mathrm{ref}})}\f$, i.e. a recovery time constant at most
 *   twice \f$L_{\mathrm{ref}}\f$'s, so \f$L_{\mathrm{ref}}\f$ itself is always usable; default
 *   cost_factor 10. From several starting gains: NLopt Subplex on the objective with an
 *   extreme barrier (constraint violations score \f$> 0\f$, usable gains \f$-p^* \le 0\f$), then
 *   COBYLA with the two constraints explicit, then (Bernoulli) a gradient polish under the
 *   same constraints: \f$p^*(L)\f$ is the root of \f$\rho(T_p(L)) = 1\f$, so by the implicit
 *   function theorem and the Perron eigenpair (\f$V\f$ right, \f$U\f$ left) at \f$p^*\f$,
 *   \f[ \frac{d\rho}{dp} = \frac{\langle U, A V A^{\mathsf T} - G V G^{\mathsf T} \rangle}
 *       {\langle U, V \rangle}, \qquad
 *       \frac{d\rho}{dL} = \frac{-2 (1-p)\, B^{\mathsf T} U G V}{\langle U, V \rangle}, \qquad
 *       \frac{dp^*}{dL} = -\frac{d\rho/dL}{d\rho/dp} \f]
 *   (valid where the Perron root is simple; \f$p^*(L)\f$ is not smooth everywhere).
 * - min-cost-at-loss: \f$\min J(L)\f$ s.t. \f$p^*(L) \ge p_{\mathrm{required}}\f$ (Markov: the
 *   exact boundary at the spec's \f$q\f$, \f$\bar p(q; L) \ge p_{\mathrm{required}}\f$).
 *
 * **Limits**: \f$\sup_L p^*(L) = 1/\prod|\lambda_u(A)|^2\f$ for one input (Elia, Syst. Control
 * Lett. 54, 2005); \f$1/\rho(A)^2\f$ bounds it for any number of inputs; \f$p_c\f$ of the
 * modified Riccati equation (bisection, riccati.hpp) is the exact supremum, bracketed.
 */
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "covop/core/summary.hpp"
#include "covop/core/types.hpp"
#include "covop/design/tolerances.hpp"
#include "covop/design/riccati.hpp"

namespace covop::design {

enum class DesignObjective { kLqr, kMinNorm, kNormConstrainedLqr, kMaxLossTolerance, kMinCostAtLoss, kOutputFeedback };
/// "lqr" | "min-norm" | "norm-constrained-lqr" | "max-loss-tolerance" | "min-cost-at-loss" | "output-feedback"
/// (the last designs a fixed-gain \f$(L, K)\f$ pair: design/output_feedback_design.hpp).
std::string_view to_string(DesignObjective objective);
/// Throws InputError(field, ...) for unknown names.
DesignObjective design_objective_from_string(std::string_view name, const std::string& field);

struct MinNormGain {
  Matrix L;                  ///< \f$B^+ A\f$
  double spectral_norm = 0;  ///< \f$\|(I - B B^+) A\|_2 = \min_L \|A - B L\|_2\f$
  bool feasible = false;     ///< spectral_norm < 1: some gain has \f$\|A - B L\|_2 < 1\f$
};
MinNormGain min_norm_gain(const Matrix& A, const Matrix& B);

/// \f$\sigma_{\max}(A - B L)\f$, and into `gradient` (when non-null)
/// \f$d\sigma_{\max}/dL = -B^{\mathsf T} u_1 v_1^{\mathsf T}\f$ (\f$u_1, v_1\f$ the top singular
/// vectors; valid where \f$\sigma_{\max}\f$ is simple).
double spectral_norm_with_gradient(const Matrix& A, const Matrix& B, const Matrix& L, Matrix* gradient);

/// \f$\rho(A - B L)\f$, and into `gradient` (when non-null)
/// \f$d\rho/dL = \mathrm{Re}(\bar\lambda\, d\lambda/dL) / |\lambda|\f$ with
/// \f$d\lambda/dL = -(B^{\mathsf T} w)\, v^{\mathsf T} / (w^{\mathsf T} v)\f$ for the top eigenvalue
/// \f$\lambda\f$ (\f$v\f$ right, \f$w\f$ left eigenvector; valid where \f$\lambda\f$ is simple).
double spectral_radius_with_gradient(const Matrix& A, const Matrix& B, const Matrix& L, Matrix* gradient);

/// \f$p^*(L)\f$ with its gradient \f$dp^*/dL\f$ (m x n; empty where it does not exist:
/// \f$p^* \in \{0, 1\}\f$ or a Perron root that is not simple).
struct CriticalProbabilityGradient {
  double critical_p = 0;
  Matrix gradient;
};
CriticalProbabilityGradient critical_p_with_gradient(const Matrix& A, const Matrix& B, const Matrix& L);

/// Markov: \f$\bar p(q) = \sup\{p : \rho(\mathcal{A}_{\mathrm{markov}}(s, q)) < 1 \mbox{ for all }
/// s \le p\}\f$ for one \f$q \in [0, 1]\f$ (exact: lyapunov::markov_critical_probability, the
/// pencil of the affine family \f$p \mapsto \mathcal{A}_{\mathrm{markov}}(p, q)\f$, dense for small
/// \f$n\f$ and matrix-free Krylov above), and the region's area
/// \f$\int_0^1 \bar p(q)\, dq\f$ by adaptive Simpson quadrature to absolute `tolerance` on
/// \f$[q_0, 1]\f$, \f$q_0 = 1 - 1/\rho(A)^2\f$ (\f$\bar p = 0\f$ below: the OFF mode alone
/// diverges). \f$\bar p\f$ typically rises from 0 to 1 over a narrow band of \f$q\f$ with kinks
/// at both ends, which a fixed rule steps over; the adaptive rule refines there.
double markov_critical_p(const Matrix& A, const Matrix& closed_loop, double q);
double markov_region_area(const Matrix& A, const Matrix& closed_loop,
                          double tolerance = kRegionAreaTolerance);

struct DesignLimits {
  double critical_p_upper_bound = 1;                 ///< \f$\min(1, 1/\rho(A)^2)\f$
  std::optional<double> critical_p_single_input;     ///< \f$1/\prod|\lambda_u|^2\f$, one input only
  std::optional<RiccatiCriticalProbability> critical_p_riccati;  ///< bracket, when computed
  MinNormGain min_norm;                              ///< the spectral-norm verdict
};
/// `riccati_bracket`: also bracket \f$p_c\f$ by bisection (costly near \f$p_c\f$ for several
/// inputs).
DesignLimits design_limits(const Matrix& A, const Matrix& B, bool riccati_bracket);

struct DesignProblem {
  Matrix A, B, W;
  Matrix Q, R;                 ///< LQ weights (the spec's gain.lqr, else identities)
  LossSpec loss;               ///< the spec's losses, bernoulli or markov (Bernoulli
                               ///< \f$p = 0\f$ without any)
  std::optional<Matrix> spec_gain;  ///< the spec's own gain (a starting point)
};

struct DesignOptions {
  DesignObjective objective = DesignObjective::kLqr;
  double delta = 0.01;                   ///< norm-constrained-lqr: \f$\|G\|_2 \le 1 - \delta\f$
  std::optional<double> p_required;      ///< min-cost-at-loss (required there)
  int max_evaluations = 4000;            ///< per NLopt run
  double max_seconds = 60;               ///< per NLopt run
  double xtol_rel = kNloptXtolRel;
  /// Bracket the modified Riccati \f$p_c\f$ by bisection for several inputs (slow near \f$p_c\f$).
  bool riccati_bracket = true;
  /// max-loss-tolerance: \f$\rho(A - BL) \le 1 - \mathrm{margin}\f$; unset:
  /// \f$1 - \sqrt{\rho(A - B L_{\mathrm{ref}})}\f$ (at most twice the reference gain's recovery
  /// time constant). In \f$[0, 1)\f$.
  std::optional<double> margin;
  /// max-loss-tolerance: \f$J(L) \le \mathrm{cost\_factor} \cdot J_{\mathrm{ref}}\f$; \f$\ge 1\f$ (1
  /// keeps only \f$L_{\mathrm{ref}}\f$'s cost).
  double cost_factor = 10;
  /// Called with the fraction of the run done, in \f$[0, 1]\f$ (for progress bars); may be empty.
  std::function<void(double)> progress;
  void validate() const;  ///< InputError naming the option ("DesignOptions.delta", ...; covop::option_error)
};

/// The usable-gain constraints of max-loss-tolerance, as applied.
struct UsableGainConstraints {
  double margin = 0;             ///< \f$\rho(A - BL) \le 1 - \mathrm{margin}\f$
  bool margin_defaulted = false; ///< \f$\mathrm{margin} = 1 - \sqrt{\rho(A - B L_{\mathrm{ref}})}\f$
  double cost_factor = 0;        ///< \f$J(L) \le\f$ cost_factor \f$\cdot\f$ reference_cost
  double reference_cost = 0;     ///< \f$J_{\mathrm{ref}}\f$
  std::string reference;         ///< "intermittent-lqr" | "lqr (loss-free cost)"
  double reference_spectral_radius = 0;  ///< \f$\rho(A - B L_{\mathrm{ref}})\f$
  bool margin_active = false;    ///< the winner sits on \f$\rho = 1 - \mathrm{margin}\f$
                                 ///< (to \f$10^{-6}\f$ relative)
  bool cost_active = false;      ///< the winner sits on
                                 ///< \f$J = \mathrm{cost\_factor}\, J_{\mathrm{ref}}\f$
                                 ///< (to \f$10^{-6}\f$ relative)
};

/// One starting gain and what the optimiser made of it.
struct DesignStart {
  std::string name;            ///< "lqr", "modified-riccati near p_c", "deadbeat", ...
  Matrix initial_gain;
  double initial_value = 0;    ///< objective at the start (\f$p^*\f$, area, or cost; inf = undefined)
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
  std::optional<double> critical_p_exact;  ///< Bernoulli \f$p^*(L)\f$; Markov
                                           ///< \f$\bar p(q_{\mathrm{spec}}; L)\f$
  std::optional<double> markov_region_area;///< Markov specs
  double closed_loop_spectral_norm = 0;
  double closed_loop_spectral_radius = 0;  ///< \f$\rho(A - BL)\f$: near 1, recovery after
                                           ///< losses is slow
  double rho = 0;                          ///< of the covariance operator at the spec's losses
  std::optional<double> lq_cost;           ///< average cost per step; nullopt when infinite
  /// max-loss-tolerance only: the constraints that define a usable gain.
  std::optional<UsableGainConstraints> constraints;
  /// The value no gain can exceed for this objective (Bernoulli: Elia's supremum for one
  /// input, the modified Riccati bracket's upper end, else \f$1/\rho(A)^2\f$), reported as a
  /// limit: it is approached, and attained only in special cases.
  std::optional<double> supremum;
  std::string supremum_source;             ///< how `supremum` was obtained
  /// critical_p_exact / supremum (Bernoulli max-loss-tolerance).
  std::optional<double> supremum_fraction;
  /// Set when a computed \f$p^*\f$ exceeded a printed limit by round-off and was clamped to it
  /// (the message says by how much).
  std::optional<std::string> clamp_note;
  DesignLimits limits;
  DesignSummary summary;
};

/// Shapes/finiteness/PSD are checked (std::invalid_argument); \f$R\f$ PD, \f$Q\f$ PSD.
DesignResult design_gain(const DesignProblem& problem, const DesignOptions& options);

}  // namespace covop::design
