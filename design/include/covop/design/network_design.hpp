#pragma once
/** \file
 * \brief Gain design for any networked loop: the LQ cost and the critical loss parameter
 * of a gain, with their gradients, evaluated on the exact Markov jump system.
 *
 * Gain design for any networked loop (core/network.hpp): the gain \f$u = -L x\f$ still acts
 * on the plant state (the controller's command is \f$c_k = -L x_k\f$, or \f$-L \hat x_k\f$ when
 * predicting), and the objectives are those of gain_design.hpp, evaluated on the exact
 * Markov jump system of the loop (lyapunov/jump.hpp) instead of the paper's loop:
 * - \f$J(L)\f$: the average LQ cost \f$\lim \mathrm{E}[x^{\mathsf T} Q x + u^{\mathsf T} R u]\f$ with
 *   the applied input, exact; its gradient by the adjoint of the steady state: with \f$X\f$ the
 *   stationary second moments, \f$C_j = E^{\mathsf T} Q E + K_j^{\mathsf T} R K_j\f$ and
 *   \f$Y = \mathcal{J}^*(Y) + C\f$,
 *   \f[ dJ = 2 \sum_j \langle dK_j, R K_j X_j \rangle + 2 \sum_i \Big\langle dF_i,
 *       \Big(\sum_j P_{ij} Y_j\Big) F_i X_i \Big\rangle, \f]
 *   where \f$F_i\f$ and \f$K_i\f$ are affine in \f$L\f$ (\f$dF_i\f$, \f$dK_i\f$: the jump system of the
 *   unit gain \f$E_{ab}\f$ minus that of the zero gain, built by build_jump_system itself, so
 *   every policy is covered).
 * - \f$t^*(L)\f$: the critical value along one loss parameter path
 *   (`network.<link>.loss.<name>`), exact (lyapunov::jump_critical_parameter); where
 *   \f$\rho(\mathcal{J}(t^*, L)) = 1\f$ with a simple Perron root, by the implicit function
 *   theorem and the Perron pair (\f$V\f$ right, \f$U\f$ left)
 *   \f[ \frac{dt^*}{dL} = -\frac{d\rho/dL}{d\rho/dt}, \qquad
 *       \frac{d\rho}{dL_{ab}} = \frac{2 \sum_i \langle dF_i, (\sum_j P_{ij} U_j) F_i V_i
 *       \rangle}{\langle U, V \rangle}, \qquad
 *       \frac{d\rho}{dt} = \frac{\sum_{ij} P'_{ij} \langle U_j, F_i V_i F_i^{\mathsf T} \rangle}
 *       {\langle U, V \rangle} \quad (P' = dP/dt). \f]
 *
 * **Limits**: along the loss probability \f$p\f$ of a Bernoulli link,
 * \f$\sup_L t^* \le 1/\rho(A)^2\f$ (in the modes where that link's packet is lost the plant
 * block evolves as \f$x^+ = A x\f$ plus terms that do not feed back into \f$x\f$, so those modes
 * alone grow like \f$\rho(A)^2\f$ whatever \f$L\f$ is); the sensor's `predict` policy with
 * acknowledgements and a lossless actuator attains it for every stabilising \f$L\f$
 * (separation). Other parameters have no known gain-free limit.
 */
#include <optional>
#include <string>

#include "covop/core/network.hpp"
#include "covop/core/types.hpp"
#include "covop/design/gain_design.hpp"

namespace covop::design {

struct NetworkDesignProblem {
  Matrix A, B, W;
  Matrix Q, R;                 ///< LQ weights
  NetworkSpec network;
  /// The loss parameter path \f$t^*\f$ is taken along (max-loss-tolerance, min-cost-at-loss);
  /// one of network.parameter_paths().
  std::string along;
  std::optional<Matrix> spec_gain;  ///< the spec's own gain (a starting point)
};

/// \f$J(L)\f$ and, when asked, \f$dJ/dL\f$ (m x n; empty where the adjoint solve is not
/// available).
struct NetworkCost {
  double rho = 0;               ///< of the loop's jump operator
  std::optional<double> cost;   ///< nullopt when \f$\rho \ge 1\f$
  Matrix gradient;
};
NetworkCost network_lq_cost(const NetworkDesignProblem& problem, const Matrix& L, bool with_gradient = false);

/// \f$t^*(L)\f$ along problem.along and, when asked, \f$dt^*/dL\f$ (empty where it does not
/// exist: \f$t^* \in \{0, 1\}\f$, an uncertified root, a Perron root that is not simple, or no
/// Perron pair).
struct NetworkCritical {
  double critical = 0;
  bool certified = false;
  Matrix gradient;
};
NetworkCritical network_critical_with_gradient(const NetworkDesignProblem& problem, const Matrix& L,
                                               bool with_gradient = false);

/// The gain-free upper bound of \f$t^*\f$ along `path` (\f$1/\rho(A)^2\f$ for a Bernoulli link's
/// \f$p\f$, see the header comment), nullopt for other paths.
std::optional<double> network_critical_upper_bound(const NetworkDesignProblem& problem);

/// design_gain for a network: the same objectives and options, with DesignResult's
/// critical_p_exact the critical value along problem.along, rho the jump operator's at the
/// spec's losses and lq_cost the network's. lqr: \f$\min J(L)\f$ by SLSQP on the adjoint
/// gradient (no closed form for a network), from the nominal LQR gain and the spec's gain.
/// max-loss-tolerance: \f$\max t^*(L)\f$ with \f$\rho(A - BL) \le 1 - \mathrm{margin}\f$ and
/// \f$J(L) \le \mathrm{cost\_factor} \cdot J_{\mathrm{ref}}\f$, \f$J_{\mathrm{ref}}\f$ the lqr
/// objective's optimum. min-cost-at-loss: \f$\min J(L)\f$ with
/// \f$t^*(L) \ge p_{\mathrm{required}}\f$. min-norm, norm-constrained-lqr: as for the paper's
/// loop, verified on the
/// network.
DesignResult design_network_gain(const NetworkDesignProblem& problem, const DesignOptions& options);

}  // namespace covop::design
