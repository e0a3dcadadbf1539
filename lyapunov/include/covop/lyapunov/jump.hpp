#pragma once
/** \file
 * \brief Exact second moments of the networked loop as a Markov jump system: its operator,
 * spectral radius, steady state, transients, Monte Carlo, Perron pairs, tilts and critical
 * loss parameters.
 *
 * Exact second moments of the networked loop as a Markov jump system (core/network.hpp):
 * \f[ Q_j(k+1) = \sum_i P_{ij} \left(F_i Q_i(k) F_i^{\mathsf T} + \pi_i(k)\, E W E^{\mathsf T}\right),
 *     \qquad Q_j = \mathrm{E}[z z^{\mathsf T} \mathbf{1}\{\theta = j\}]. \f]
 * Mean-square stable iff \f$\rho(\mathcal{J}) < 1\f$ for
 * \f$\mathcal{J}(Q)_j = \sum_i P_{ij} F_i Q_i F_i^{\mathsf T}\f$ (Costa, Fragoso & Marques 2005,
 * Thm 3.9). The paper's loop (sensor link, zero input, Bernoulli or two-state losses) is the
 * special case that BernoulliOperator / MarkovOperator handle with their fast paths; this
 * operator serves every network.
 */
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "covop/core/network.hpp"
#include "covop/core/summary.hpp"
#include "covop/core/switch_estimators.hpp"
#include "covop/core/types.hpp"
#include "covop/lyapunov/operator.hpp"
#include "covop/lyapunov/stability.hpp"
#include "covop/lyapunov/tilt.hpp"

namespace covop::lyapunov {

/// \f$\mathcal{J}(Q)_j = \sum_i P_{ij} F_i Q_i F_i^{\mathsf T}\f$ on one N x N block per mode.
class JumpOperator final : public SecondMomentOperator {
 public:
  explicit JumpOperator(JumpSystem system);
  int n() const override { return system_.N(); }
  int blocks() const override { return system_.modes(); }
  void apply(const std::vector<Matrix>& in, std::vector<Matrix>& out) const override;
  /// Block \f$(j, i) = P_{ij}\f$ congruence_svec(\f$F_i\f$).
  Matrix to_dense_svec() const override;
  const JumpSystem& system() const { return system_; }

 private:
  JumpSystem system_;
};

/// The modes' distribution when they are i.i.d.: every row of the transition matrix is the
/// same distribution \f$\pi\f$ (to \f$10^{-15}\f$; both links Bernoulli, for instance). nullopt
/// otherwise.
std::optional<Vector> iid_mode_distribution(const JumpSystem& system);

/// The collapsed operator of a jump system with i.i.d. modes (distribution \f$\pi\f$):
/// \f[ \mathcal{L}(X) = \sum_i \pi_i F_i X F_i^{\mathsf T} \quad \mbox{on one } N \times N
///     \mbox{ block.} \f]
/// Then \f$\mathcal{J}(Q)_j = \pi_j \sum_i F_i Q_i F_i^{\mathsf T}\f$, so the nonzero eigenvalues
/// of \f$\mathcal{J}\f$ are those of \f$\mathcal{L}\f$ (an eigenvector \f$X\f$ of \f$\mathcal{L}\f$
/// gives \f$Q_j = \pi_j X\f$), \f$\rho(\mathcal{J}) = \rho(\mathcal{L})\f$, and the steady state is
/// \f$Q_j = \pi_j X\f$ with \f$X = \mathcal{L}(X) + E W E^{\mathsf T}\f$. Stored around the mean
/// \f$F_m = \sum_i \pi_i F_i\f$: with \f$D_i = F_i - F_m = U_i V_i^{\mathsf T}\f$ (rank \f$r_i\f$,
/// from an SVD; \f$\sum_i \pi_i D_i = 0\f$ cancels the cross terms)
/// \f[ \mathcal{L}(X) = F_m X F_m^{\mathsf T} + \sum_i \pi_i\, U_i (V_i^{\mathsf T} X V_i)
///     U_i^{\mathsf T}, \f]
/// one dense congruence and low-rank terms per application; and \f$X - \mathcal{L}(X) = C\f$ is
/// solved exactly by one Stein solve of \f$F_m\f$ plus a Woodbury system of low_rank() unknowns
/// (lyapunov/src/jump_iid.cpp).
class IidJumpOperator final : public SecondMomentOperator {
 public:
  /// F: the mode matrices (N x N each), pi: their distribution (normalised here); modes of
  /// probability 0 are dropped. std::invalid_argument on mismatched sizes or a \f$\pi\f$ that is
  /// not a distribution.
  IidJumpOperator(const std::vector<Matrix>& F, const Vector& pi);
  int n() const override { return static_cast<int>(mean_.rows()); }
  int blocks() const override { return 1; }
  void apply(const std::vector<Matrix>& in, std::vector<Matrix>& out) const override;
  /// \f$\mathcal{L}(X)\f$ for one symmetric \f$X\f$.
  Matrix apply(const Matrix& X) const;
  Matrix to_dense_svec() const override;
  const Matrix& mean() const { return mean_; }
  /// Unknowns of the Woodbury system: \f$\sum_i r_i (r_i + 1) / 2\f$.
  int low_rank() const;

  struct Term {
    double weight;  ///< \f$\pi_i\f$
    Matrix U, V;    ///< \f$D_i = U V^{\mathsf T}\f$
  };
  const std::vector<Term>& terms() const { return terms_; }

 private:
  Matrix mean_;
  std::vector<Term> terms_;
};

/// \f$\rho\f$ of the jump system's operator: on the collapsed operator when the modes are i.i.d.
/// (the same value, one block instead of modes()), on JumpOperator otherwise.
SpectralRadius jump_spectral_radius(const JumpSystem& system, const SpectralRadiusOptions& options = {});

/// Largest IidJumpOperator::low_rank() the steady state and the critical values solve by
/// Woodbury (each unknown costs one Stein solve up front); above it the generic paths run.
inline constexpr int kIidMaxLowRank = 120;
/// Largest svec dimension \f$N(N+1)/2\f$ of an i.i.d. family's collapsed pencil solved by
/// dense QZ (\f$N \le 27\f$); above it the collapsed pencil runs matrix-free.
inline constexpr int kIidDensePencilMaxDimension = 400;

struct JumpSteadyState {
  std::vector<Matrix> modes;  ///< \f$\lim Q_j\f$ for the stationary chain (N x N each)
  Matrix augmented;           ///< \f$\sum_j Q_j\f$: \f$\lim \mathrm{E}[z z^{\mathsf T}]\f$
  Matrix state;               ///< its n x n plant block: \f$\lim \mathrm{E}[x x^{\mathsf T}]\f$
  /// \f$\rho\f$ of the jump system's operator, decided first (the steady state exists iff
  /// \f$< 1\f$); callers that report \f$\rho\f$ take it from here instead of computing it again.
  SpectralRadius spectral_radius;
  /// method_used "iid-woodbury" for i.i.d. modes (iid_mode_distribution) whose collapsed
  /// operator has low_rank() \f$\le\f$ kIidMaxLowRank (\f$\rho\f$ and the solve on the collapsed
  /// operator; stein_solves counts the Stein solves); else "kronecker" (the dense svec system,
  /// LU with partial pivoting and two refinement steps) up to kJumpDenseMaxDimension unknowns,
  /// "gmres" above (restarted
  /// GMRES(60) on \f$(I - \mathcal{J})\, x = \pi W\f$, matrix-free, at most
  /// kJumpGmresMaxIterations operator applications); relative_residual
  /// \f$= \|Q - \mathcal{J}(Q) - \pi W\|_F / \|Q\|_F\f$ over the blocks, converged when
  /// \f$\le 10^{-12}\f$. kNoSolution when \f$\rho \ge 1\f$.
  Summary summary;
};

/// Largest number of svec unknowns (modes \f$\times\ N(N+1)/2\f$) the dense steady-state solve
/// takes.
inline constexpr int kJumpDenseMaxDimension = 2500;
/// Operator applications the matrix-free steady-state solve may spend.
inline constexpr int kJumpGmresMaxIterations = 20000;

JumpSteadyState jump_steady_state(const JumpSystem& system, const SpectralRadiusOptions& options = {});

/// \f$\mathrm{E}[x_k x_k^{\mathsf T}]\f$ for \f$k = 0, \dots, \mathrm{steps}\f$ (exact recursion):
/// \f$x_0 \sim (0, P_0)\f$, the held values of an augmented state start at 0,
/// \f$\theta_0 \sim\f$ system.initial.
std::vector<Matrix> jump_transient(const JumpSystem& system, const Matrix& P0, int steps);
/// \f$\mathrm{E}\|x_k\|^2 = \mathrm{tr}\, \mathrm{E}[x_k x_k^{\mathsf T}]\f$ for
/// \f$k = 0, \dots, \mathrm{steps}\f$: the same recursion as jump_transient, keeping only the
/// traces (memory \f$O(\mathrm{steps})\f$, not \f$O(\mathrm{steps}\, n^2)\f$).
std::vector<double> jump_transient_trace(const JumpSystem& system, const Matrix& P0, int steps);

/// Plain Monte Carlo of the jump system (counter-based: trajectory t uses Philox stream t
/// of `seed`): the sample mean of \f$\|x_k\|^2\f$ for \f$k = 0, \dots, \mathrm{steps}\f$ over
/// `trajectories` paths, with \f$x_0 \sim \mathcal{N}(0, P_0)\f$, \f$w_k \sim \mathcal{N}(0, W)\f$,
/// \f$\theta_0 \sim\f$ initial and \f$\theta_{k+1} \sim\f$ `transition(theta_k, .)`,
/// and the standard error of each mean. The paths are summed in fixed blocks of
/// kJumpMonteCarloBlock, and the blocks in order, so the result is the same bits for any
/// `threads`. `diverged`: some path left the double range (its values are then inf/NaN).
struct JumpMonteCarlo {
  std::vector<double> mean, standard_error;
  bool diverged = false;
};
inline constexpr int kJumpMonteCarloBlock = 1024;
/// `record` (optional, increasing steps in 0..steps) with `per_path`: per_path[r][t] receives
/// \f$\|x_k\|^2\f$ of path t at step record[r] (for medians, quantiles and tail indices).
JumpMonteCarlo simulate_jump(const JumpSystem& system, const Matrix& W, const Matrix& P0, int steps,
                             int trajectories, std::uint64_t seed, int threads = 1,
                             const std::vector<int>* record = nullptr,
                             std::vector<std::vector<double>>* per_path = nullptr);

/// One sample path of the jump system: path `trajectory` of simulate_jump with the same seed
/// (the same draws, bit for bit). x: n x (steps + 1), \f$x_0, \dots, x_{\mathrm{steps}}\f$; u:
/// m x steps, the applied inputs \f$u_k = K_{\theta_k} z_k\f$ (with output feedback its
/// noise-free part: the measurement noise is drawn inside the mode's noise, not separately);
/// modes: \f$\theta_0, \dots, \theta_{\mathrm{steps}-1}\f$ (system.labels).
struct JumpPath {
  Matrix x, u;
  std::vector<int> modes;
};
JumpPath jump_sample_path(const JumpSystem& system, const Matrix& W, const Matrix& P0, int steps, std::uint64_t seed,
                          std::uint64_t trajectory);

/// Whether \f$\mathrm{E}\|z_k\|^4\f$ stays bounded: the spectral radius of the mode-coupled
/// operator of \f$z \otimes z\f$,
/// \f[ \mathcal{J}_4(Q)_j = \sum_i P_{ij} (F_i \otimes F_i)\, Q_i\, (F_i \otimes F_i)^{\mathsf T} \f]
/// (the second moments of the vector \f$z \otimes z\f$, whose entries are the products
/// \f$z_a z_b\f$); the noise adds only lower moments. Below 1: "finite"; above: "infinite"
/// (\f$\mathrm{E}\|z\|^4\f$ grows, so the sample variance of \f$\|x\|^2\f$ does not estimate its
/// error); within \f$10^{-9}\f$ of 1, or for an augmented state beyond
/// kJumpFourthMomentMaxDimension, "undetermined". Conservative where some directions of
/// \f$z \otimes z\f$ are never reached (the operator then may see growth the paths never
/// show).
inline constexpr int kJumpFourthMomentMaxDimension = 12;
FourthMomentGrowth jump_fourth_moment_growth(const JumpSystem& system);

/// \f$\lim \mathrm{E}[x^{\mathsf T} Q x + u^{\mathsf T} R u]\f$ with the applied input
/// \f$u_k = K_{\theta_k} z_k\f$:
/// \f$\sum_j \mathrm{tr}\left((E^{\mathsf T} Q E + K_j^{\mathsf T} R K_j)\, Q_j\right)\f$. nullopt
/// when the steady state is not available.
std::optional<double> jump_lq_cost(const JumpSystem& system, const JumpSteadyState& steady, const Matrix& Q,
                                   const Matrix& R);

/// The right and left Perron eigenvectors of the jump operator, for derivatives:
/// \f[ \mathcal{J}(V) = \rho V, \qquad \mathcal{J}^*(U) = \rho U, \qquad
///     \mathcal{J}^*(U)_i = F_i^{\mathsf T} \Big(\sum_j P_{ij} U_j\Big) F_i \f]
/// (\f$\mathcal{J}^*\f$ the adjoint under \f$\langle U, Q \rangle = \sum_j \mathrm{tr}(U_j Q_j)\f$);
/// then for a simple Perron root
/// \f[ d\rho = \frac{\langle U, d\mathcal{J}(V) \rangle}{\langle U, V \rangle}, \qquad
///     \langle U, d\mathcal{J}(V) \rangle = \sum_{ij} dP_{ij} \langle U_j, F_i V_i F_i^{\mathsf T}
///     \rangle + 2 \sum_i \Big\langle dF_i, \Big(\sum_j P_{ij} U_j\Big) F_i V_i \Big\rangle. \f]
/// i.i.d. modes: from the collapsed operator \f$\mathcal{L}\f$ and its adjoint
/// \f$\mathcal{L}^*(Y) = \sum_i \pi_i F_i^{\mathsf T} Y F_i\f$ (\f$V_j = \pi_j V_{\mathcal{L}}\f$,
/// \f$U_j = F_j^{\mathsf T} U_{\mathcal{L}} F_j / \rho\f$): dense up to kJumpPerronDenseDimension
/// svec unknowns, Arnoldi above. Otherwise the dense svec form of \f$\mathcal{J}\f$ (and its
/// transpose, the adjoint: svec is an isometry) up to kJumpDenseMaxDimension unknowns;
/// `converged` false above, with `message` saying so, and when the top eigenvalue is not
/// real.
struct JumpPerronPair {
  bool converged = false;
  double rho = 0;
  std::vector<Matrix> right, left;  ///< \f$V_j\f$ and \f$U_j\f$ per mode, PSD up to rounding,
                                    ///< positive traces
  double inner = 0;                 ///< \f$\langle U, V \rangle = \sum_j \mathrm{tr}(U_j V_j)\f$
  std::string method, message;
};
inline constexpr int kJumpPerronDenseDimension = 300;
JumpPerronPair jump_perron_pair(const JumpSystem& system);

/// The value tilt of the jump system's importance estimator (core switch_estimators.hpp):
/// \f$Z_i = \sum_j P_{ij} U_j\f$ with \f$U\f$ the left Perron vector of the jump operator (then
/// \f$\sum_j P_{ij} F_j^{\mathsf T} Z_j F_j = \rho Z_i\f$: the estimator's weighted value
/// telescopes), normalised to \f$\sum_i \mathrm{tr}\, Z_i = \mathrm{modes} \times N\f$ and given a
/// floor of \f$10^{-6} I\f$, so that every direction keeps a positive proposal mass (the
/// estimator is unbiased whatever \f$Z\f$ is; the floor only bounds the weights), plus
/// kJumpTiltEstimandWeight times the estimand's own functional \f$\mathrm{tr}\f$(x-block) on
/// the plant block: where the Perron vector lives mostly in the augmented coordinates (a
/// prediction error, a held input), the ratio \f$\mathrm{tr}_x(Y) / \langle Z, Y \rangle\f$ of
/// a segment's value to its proposal weight is then bounded by 1 / kJumpTiltEstimandWeight
/// (20 000 paths, k = 200: on the UDP-predict loop of the CLI tests the per-path Hill index
/// went from 1.8, a degenerate run, to 20; on the actuator-hold pendulum the standard error
/// fell from 0.059 to 0.035). The first mode is drawn in proportion to
/// \f$\pi_i \langle Z_i, E W E^{\mathsf T} \rangle\f$ (\f$\pi\f$ the stationary law), mixed half
/// and half with the uniform law. Without a Perron pair (jump_perron_pair's limits)
/// \f$Z_i = I\f$, still unbiased, with `description` saying so.
inline constexpr double kJumpTiltEstimandWeight = 1.0;
struct JumpTilt {
  JumpValueTilt tilt;
  std::string description;
};
JumpTilt jump_value_tilt(const JumpSystem& system);

/// The adjoint steady-state equation \f$Y = \mathcal{J}^*(Y) + C\f$ (one N x N block per
/// mode): with \f$X\f$ the steady state and a cost \f$\langle C, X \rangle\f$, the cost's
/// derivative along a change of the mode matrices is
/// \f$\langle dC, X \rangle + \langle Y, d\mathcal{J}(X) \rangle\f$ (gradients of the LQ cost).
/// i.i.d. modes: the collapsed adjoint's Woodbury solve
/// (\f$Y_i = F_i^{\mathsf T} \bar Y F_i + C_i\f$,
/// \f$\bar Y = \mathcal{L}^*(\bar Y) + \sum_i \pi_i C_i\f$);
/// otherwise the dense svec system up to kJumpDenseMaxDimension unknowns. nullopt where
/// neither applies or the solve is not finite (\f$\rho \ge 1\f$ has no solution).
std::optional<std::vector<Matrix>> jump_adjoint_solve(const JumpSystem& system, const std::vector<Matrix>& C);
/// Whether jump_adjoint_solve has a method for this system's structure (the modes' chain and
/// sizes; not whether \f$\rho < 1\f$): i.i.d. modes within the Woodbury or dense limits, else at
/// most kJumpDenseMaxDimension svec unknowns.
bool jump_adjoint_available(const JumpSystem& system);

/// \f$\sum_j P_{ij} Y_j\f$ for every mode \f$i\f$: what the adjoint
/// \f$\mathcal{J}^*(Y)_i = F_i^{\mathsf T} (\sum_j P_{ij} Y_j) F_i\f$ and the derivative formulas
/// above pull back through \f$F_i\f$.
std::vector<Matrix> mix_by_transition(const JumpSystem& system, const std::vector<Matrix>& Y);

/// The critical value of a scalar loss parameter \f$t \in [0, 1]\f$ of which the jump system
/// is an affine function (a loss probability of one link, a transition probability, ...):
/// \f[ t^* = \sup\{t' : \rho(\mathcal{J}(t)) < 1 \mbox{ for every } t \in [0, t')\}, \f]
/// from the roots of the dense pencil \f$(I - \mathcal{J}(0))\, v = t\, (\mathcal{J}(1) -
/// \mathcal{J}(0))\, v\f$ (every \f$t\f$ where 1 is an eigenvalue), checked and polished on
/// \f$\rho\f$ (as markov_critical_probability). `family` must build the system with
/// keep_all_deliveries = true, so that the mode set does not depend on \f$t\f$. Candidates:
/// when the modes are i.i.d. along the family (at \f$t = 0\f$ and \f$t = 1\f$, with the same
/// mode matrices), the collapsed pencil
/// \f$(I - \mathcal{L}(0))\, X = t\, (\mathcal{L}(1) - \mathcal{L}(0))\, X\f$ —
/// dense QZ up to kIidDensePencilMaxDimension unknowns ("pencil"), else, with the collapsed
/// operators' low_rank() \f$\le\f$ kIidMaxLowRank, Arnoldi on
/// \f$(I - \mathcal{L}(0))^{-1} (\mathcal{L}(1) - \mathcal{L}(0))\f$ (largest real parts,
/// widened until every eigenvalue \f$\mu > 1\f$ is in the list; \f$t = 1/\mu\f$;
/// "pencil-krylov"); otherwise the dense pencil of all the modes' blocks up to
/// kJumpDenseMaxDimension unknowns ("pencil"), and above it a grid scan of \f$\rho\f$ with the
/// root search on each sign change ("bisection": every end is a root, but a stretch
/// narrower than the grid can be missed, so it is never `certified`). \f$\rho\f$ is evaluated
/// on the collapsed operator where the modes are i.i.d.
struct JumpCritical {
  double critical = 0;
  std::vector<double> candidates;
  /// The whole admissible set \f$\{t \in [0, 1] : \rho(\mathcal{J}(t)) < 1\}\f$ as disjoint
  /// intervals: the pencil's roots split \f$[0, 1]\f$ into pieces of constant sign of
  /// \f$\rho - 1\f$ (one evaluation at each piece's midpoint decides), each inner end polished
  /// on \f$\rho\f$. Empty when the pencil could not run.
  std::vector<LossInterval> admissible;
  bool certified = false;  ///< \f$|\rho(t^*) - 1| \le 10^{-10}\f$ shown, or
                           ///< \f$t^* \in \{0, 1\}\f$ by \f$\rho\f$ at the ends
  /// method_used "pencil", "pencil-krylov" or "bisection"; relative_residual
  /// \f$|\rho(t^*) - 1|\f$ (-1 at the ends); iterations: \f$\rho\f$ evaluations;
  /// operator_applications: applications of the
  /// collapsed pencil's product (pencil-krylov).
  Summary summary;
};
/// Steps of the grid scan that replaces the pencil for families above kJumpDenseMaxDimension
/// svec unknowns whose modes are not i.i.d. (method "bisection", never certified).
inline constexpr int kJumpScanPoints = 32;
JumpCritical jump_critical_parameter(const std::function<JumpSystem(double)>& family,
                                     const SpectralRadiusOptions& options = {});

}  // namespace covop::lyapunov
