#pragma once
// Exact second moments of the networked loop as a Markov jump system (core/network.hpp):
//     Q_j(k+1) = sum_i P_ij (F_i Q_i(k) F_i^T + pi_i(k) E W E^T),   Q_j = E[z z^T 1{theta = j}].
// Mean-square stable iff rho(J) < 1 for J(Q)_j = sum_i P_ij F_i Q_i F_i^T (Costa, Fragoso &
// Marques 2005, Thm 3.9). The paper's loop (sensor link, zero input, Bernoulli or two-state
// losses) is the special case that BernoulliOperator / MarkovOperator handle with their
// fast paths; this operator serves every network.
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

/// J(Q)_j = sum_i P_ij F_i Q_i F_i^T on one N x N block per mode.
class JumpOperator final : public SecondMomentOperator {
 public:
  explicit JumpOperator(JumpSystem system);
  int n() const override { return system_.N(); }
  int blocks() const override { return system_.modes(); }
  void apply(const std::vector<Matrix>& in, std::vector<Matrix>& out) const override;
  /// Block (j, i) = P_ij congruence_svec(F_i).
  Matrix to_dense_svec() const override;
  const JumpSystem& system() const { return system_; }

 private:
  JumpSystem system_;
};

/// The modes' distribution when they are i.i.d.: every row of the transition matrix is the
/// same distribution pi (to 1e-15; both links Bernoulli, for instance). nullopt otherwise.
std::optional<Vector> iid_mode_distribution(const JumpSystem& system);

/// The collapsed operator of a jump system with i.i.d. modes (distribution pi):
///     L(X) = sum_i pi_i F_i X F_i^T   on one N x N block.
/// Then J(Q)_j = pi_j sum_i F_i Q_i F_i^T, so the nonzero eigenvalues of J are those of L
/// (an eigenvector X of L gives Q_j = pi_j X), rho(J) = rho(L), and the steady state is
/// Q_j = pi_j X with X = L(X) + E W E^T. Stored around the mean Fm = sum_i pi_i F_i: with
/// D_i = F_i - Fm = U_i V_i^T (rank r_i, from an SVD; sum_i pi_i D_i = 0 cancels the cross
/// terms)
///     L(X) = Fm X Fm^T + sum_i pi_i U_i (V_i^T X V_i) U_i^T,
/// one dense congruence and low-rank terms per application; and X - L(X) = C is solved
/// exactly by one Stein solve of Fm plus a Woodbury system of low_rank() unknowns
/// (lyapunov/src/jump_iid.cpp).
class IidJumpOperator final : public SecondMomentOperator {
 public:
  /// F: the mode matrices (N x N each), pi: their distribution (normalised here); modes of
  /// probability 0 are dropped. std::invalid_argument on mismatched sizes or a pi that is
  /// not a distribution.
  IidJumpOperator(const std::vector<Matrix>& F, const Vector& pi);
  int n() const override { return static_cast<int>(mean_.rows()); }
  int blocks() const override { return 1; }
  void apply(const std::vector<Matrix>& in, std::vector<Matrix>& out) const override;
  /// L(X) for one symmetric X.
  Matrix apply(const Matrix& X) const;
  Matrix to_dense_svec() const override;
  const Matrix& mean() const { return mean_; }
  /// Unknowns of the Woodbury system: sum_i r_i (r_i + 1) / 2.
  int low_rank() const;

  struct Term {
    double weight;  ///< pi_i
    Matrix U, V;    ///< D_i = U V^T
  };
  const std::vector<Term>& terms() const { return terms_; }

 private:
  Matrix mean_;
  std::vector<Term> terms_;
};

/// rho of the jump system's operator: on the collapsed operator when the modes are i.i.d.
/// (the same value, one block instead of modes()), on JumpOperator otherwise.
SpectralRadius jump_spectral_radius(const JumpSystem& system, const SpectralRadiusOptions& options = {});

/// Largest IidJumpOperator::low_rank() the steady state and the critical values solve by
/// Woodbury (each unknown costs one Stein solve up front); above it the generic paths run.
inline constexpr int kIidMaxLowRank = 120;
/// Largest svec dimension N(N+1)/2 of an i.i.d. family's collapsed pencil solved by dense
/// QZ (N <= 27); above it the collapsed pencil runs matrix-free.
inline constexpr int kIidDensePencilMaxDimension = 400;

struct JumpSteadyState {
  std::vector<Matrix> modes;  ///< lim Q_j for the stationary chain (N x N each)
  Matrix augmented;           ///< sum_j Q_j: lim E[z z^T]
  Matrix state;               ///< its n x n plant block: lim E[x x^T]
  /// rho of the jump system's operator, decided first (the steady state exists iff < 1);
  /// callers that report rho take it from here instead of computing it again.
  SpectralRadius spectral_radius;
  /// method_used "iid-woodbury" for i.i.d. modes (iid_mode_distribution) whose collapsed
  /// operator has low_rank() <= kIidMaxLowRank (rho and the solve on the collapsed operator;
  /// stein_solves counts the Stein solves); else "kronecker" (the dense svec system, LU with
  /// partial pivoting and two refinement steps) up to kJumpDenseMaxDimension unknowns,
  /// "gmres" above (restarted
  /// GMRES(60) on (I - J) x = pi W, matrix-free, at most kJumpGmresMaxIterations
  /// operator applications); relative_residual = ||Q - J(Q) - pi W||_F / ||Q||_F over the
  /// blocks, converged when <= 1e-12. kNoSolution when rho >= 1.
  Summary summary;
};

/// Largest number of svec unknowns (modes x N(N+1)/2) the dense steady-state solve takes.
inline constexpr int kJumpDenseMaxDimension = 2500;
/// Operator applications the matrix-free steady-state solve may spend.
inline constexpr int kJumpGmresMaxIterations = 20000;

JumpSteadyState jump_steady_state(const JumpSystem& system, const SpectralRadiusOptions& options = {});

/// E[x_k x_k^T] for k = 0..steps (exact recursion): x_0 ~ (0, P0), the held values of an
/// augmented state start at 0, theta_0 ~ system.initial.
std::vector<Matrix> jump_transient(const JumpSystem& system, const Matrix& P0, int steps);
/// E||x_k||^2 = tr E[x_k x_k^T] for k = 0..steps: the same recursion as jump_transient,
/// keeping only the traces (memory O(steps), not O(steps n^2)).
std::vector<double> jump_transient_trace(const JumpSystem& system, const Matrix& P0, int steps);

/// Plain Monte Carlo of the jump system (counter-based: trajectory t uses Philox stream t
/// of `seed`): the sample mean of ||x_k||^2 for k = 0..steps over `trajectories` paths, with
/// x_0 ~ N(0, P0), w_k ~ N(0, W), theta_0 ~ initial and theta_{k+1} ~ transition(theta_k, .),
/// and the standard error of each mean. The paths are summed in fixed blocks of
/// kJumpMonteCarloBlock, and the blocks in order, so the result is the same bits for any
/// `threads`. `diverged`: some path left the double range (its values are then inf/NaN).
struct JumpMonteCarlo {
  std::vector<double> mean, standard_error;
  bool diverged = false;
};
inline constexpr int kJumpMonteCarloBlock = 1024;
/// `record` (optional, increasing steps in 0..steps) with `per_path`: per_path[r][t] receives
/// ||x_k||^2 of path t at step record[r] (for medians, quantiles and tail indices).
JumpMonteCarlo simulate_jump(const JumpSystem& system, const Matrix& W, const Matrix& P0, int steps,
                             int trajectories, std::uint64_t seed, int threads = 1,
                             const std::vector<int>* record = nullptr,
                             std::vector<std::vector<double>>* per_path = nullptr);

/// One sample path of the jump system: path `trajectory` of simulate_jump with the same seed
/// (the same draws, bit for bit). x: n x (steps + 1), x_0..x_steps; u: m x steps, the
/// applied inputs u_k = K_theta z_k (with output feedback its noise-free part: the
/// measurement noise is drawn inside the mode's noise, not separately); modes:
/// theta_0..theta_{steps-1} (system.labels).
struct JumpPath {
  Matrix x, u;
  std::vector<int> modes;
};
JumpPath jump_sample_path(const JumpSystem& system, const Matrix& W, const Matrix& P0, int steps, std::uint64_t seed,
                          std::uint64_t trajectory);

/// Whether E||z_k||^4 stays bounded: the spectral radius of the mode-coupled operator of
/// z (x) z, J4(Q)_j = sum_i P_ij (F_i (x) F_i) Q_i (F_i (x) F_i)^T (the second moments of
/// the vector z (x) z, whose entries are the products z_a z_b); the noise adds only lower
/// moments. Below 1: "finite"; above: "infinite" (E||z||^4 grows, so the sample variance of
/// ||x||^2 does not estimate its error); within 1e-9 of 1, or for an augmented state beyond
/// kJumpFourthMomentMaxDimension, "undetermined". Conservative where some directions of z
/// (x) z are never reached (the operator then may see growth the paths never show).
inline constexpr int kJumpFourthMomentMaxDimension = 12;
FourthMomentGrowth jump_fourth_moment_growth(const JumpSystem& system);

/// lim E[x^T Q x + u^T R u] with the applied input u_k = K_theta z_k:
/// sum_j tr((E^T Q E + K_j^T R K_j) Q_j). nullopt when the steady state is not available.
std::optional<double> jump_lq_cost(const JumpSystem& system, const JumpSteadyState& steady, const Matrix& Q,
                                   const Matrix& R);

/// The right and left Perron eigenvectors of the jump operator, for derivatives:
///     J(V) = rho V,   J*(U) = rho U,   J*(U)_i = F_i^T (sum_j P_ij U_j) F_i
/// (J* the adjoint under <U, Q> = sum_j tr(U_j Q_j)); then for a simple Perron root
///     d rho = <U, dJ(V)> / <U, V>,   <U, dJ(V)> = sum_ij dP_ij <U_j, F_i V_i F_i^T>
///                                                + 2 sum_i <dF_i, (sum_j P_ij U_j) F_i V_i>.
/// i.i.d. modes: from the collapsed operator L and its adjoint L*(Y) = sum_i pi_i F_i^T Y F_i
/// (V_j = pi_j V_L, U_j = F_j^T U_L F_j / rho): dense up to kJumpPerronDenseDimension svec
/// unknowns, Arnoldi above. Otherwise the dense svec form of J (and its transpose, the
/// adjoint: svec is an isometry) up to kJumpDenseMaxDimension unknowns; `converged` false
/// above, with `message` saying so, and when the top eigenvalue is not real.
struct JumpPerronPair {
  bool converged = false;
  double rho = 0;
  std::vector<Matrix> right, left;  ///< V_j and U_j per mode, PSD up to rounding, positive traces
  double inner = 0;                 ///< <U, V> = sum_j tr(U_j V_j)
  std::string method, message;
};
inline constexpr int kJumpPerronDenseDimension = 300;
JumpPerronPair jump_perron_pair(const JumpSystem& system);

/// The value tilt of the jump system's importance estimator (core switch_estimators.hpp):
/// Z_i = sum_j P_ij U_j with U the left Perron vector of the jump operator (then
/// sum_j P_ij F_j^T Z_j F_j = rho Z_i: the estimator's weighted value telescopes),
/// normalised to sum_i tr Z_i = modes x N and given a floor of 1e-6 I, so that every
/// direction keeps a positive proposal mass (the estimator is unbiased whatever Z is; the
/// floor only bounds the weights), plus kJumpTiltEstimandWeight times the estimand's own
/// functional tr(x-block) on the plant block: where the Perron vector lives mostly in the
/// augmented coordinates (a prediction error, a held input), the ratio tr_x(Y) / <Z, Y> of
/// a segment's value to its proposal weight is then bounded by 1 / kJumpTiltEstimandWeight
/// (20 000 paths, k = 200: on the UDP-predict loop of the CLI tests the per-path Hill index
/// went from 1.8, a degenerate run, to 20; on the actuator-hold pendulum the standard error
/// fell from 0.059 to 0.035). The first mode is drawn in proportion to pi_i <Z_i, E W
/// E^T> (pi the stationary law), mixed half and half with the uniform law. Without a Perron
/// pair (jump_perron_pair's limits) Z_i = I, still unbiased, with `description` saying so.
inline constexpr double kJumpTiltEstimandWeight = 1.0;
struct JumpTilt {
  JumpValueTilt tilt;
  std::string description;
};
JumpTilt jump_value_tilt(const JumpSystem& system);

/// The adjoint steady-state equation Y = J*(Y) + C (one N x N block per mode): with X the
/// steady state and a cost <C, X>, the cost's derivative along a change of the mode
/// matrices is <dC, X> + <Y, dJ(X)> (gradients of the LQ cost). i.i.d. modes: the collapsed
/// adjoint's Woodbury solve (Y_i = F_i^T Ybar F_i + C_i, Ybar = L*(Ybar) + sum_i pi_i C_i);
/// otherwise the dense svec system up to kJumpDenseMaxDimension unknowns. nullopt where
/// neither applies or the solve is not finite (rho >= 1 has no solution).
std::optional<std::vector<Matrix>> jump_adjoint_solve(const JumpSystem& system, const std::vector<Matrix>& C);
/// Whether jump_adjoint_solve has a method for this system's structure (the modes' chain and
/// sizes; not whether rho < 1): i.i.d. modes within the Woodbury or dense limits, else at
/// most kJumpDenseMaxDimension svec unknowns.
bool jump_adjoint_available(const JumpSystem& system);

/// sum_j P_ij Y_j for every mode i: what the adjoint J*(Y)_i = F_i^T (sum_j P_ij Y_j) F_i and
/// the derivative formulas above pull back through F_i.
std::vector<Matrix> mix_by_transition(const JumpSystem& system, const std::vector<Matrix>& Y);

/// The critical value of a scalar loss parameter t in [0, 1] of which the jump system is
/// an affine function (a loss probability of one link, a transition probability, ...):
///     t* = sup{t' : rho(J(t)) < 1 for every t in [0, t')},
/// from the roots of the dense pencil (I - J(0)) v = t (J(1) - J(0)) v (every t where 1 is
/// an eigenvalue), checked and polished on rho (as markov_critical_probability). `family`
/// must build the system with keep_all_deliveries = true, so that the mode set does not
/// depend on t. Candidates: when the modes are i.i.d. along the family (at t = 0 and t = 1,
/// with the same mode matrices), the collapsed pencil (I - L(0)) X = t (L(1) - L(0)) X —
/// dense QZ up to kIidDensePencilMaxDimension unknowns ("pencil"), else, with the collapsed
/// operators' low_rank() <= kIidMaxLowRank, Arnoldi on (I - L(0))^{-1} (L(1) - L(0))
/// (largest real parts, widened until every eigenvalue mu > 1 is in the list; t = 1/mu;
/// "pencil-krylov"); otherwise the dense pencil of all the modes' blocks up to
/// kJumpDenseMaxDimension unknowns ("pencil"), and above it a grid scan of rho with the
/// root search on each sign change ("bisection": every end is a root, but a stretch
/// narrower than the grid can be missed, so it is never `certified`). rho is evaluated on
/// the collapsed operator where the modes are i.i.d.
struct JumpCritical {
  double critical = 0;
  std::vector<double> candidates;
  /// The whole admissible set {t in [0, 1] : rho(J(t)) < 1} as disjoint intervals: the
  /// pencil's roots split [0, 1] into pieces of constant sign of rho - 1 (one evaluation
  /// at each piece's midpoint decides), each inner end polished on rho. Empty when the
  /// pencil could not run.
  std::vector<LossInterval> admissible;
  bool certified = false;  ///< |rho(t*) - 1| <= 1e-10 shown, or t* in {0, 1} by rho at the ends
  /// method_used "pencil", "pencil-krylov" or "bisection"; relative_residual |rho(t*) - 1| (-1 at the
  /// ends); iterations: rho evaluations; operator_applications: applications of the
  /// collapsed pencil's product (pencil-krylov).
  Summary summary;
};
/// Steps of the grid scan that replaces the pencil for families above kJumpDenseMaxDimension
/// svec unknowns whose modes are not i.i.d. (method "bisection", never certified).
inline constexpr int kJumpScanPoints = 32;
JumpCritical jump_critical_parameter(const std::function<JumpSystem(double)>& family,
                                     const SpectralRadiusOptions& options = {});

}  // namespace covop::lyapunov
