#pragma once
// Gain design for any networked loop (core/network.hpp): the gain u = -L x still acts on
// the plant state (the controller's command is c_k = -L x_k, or -L xh_k when predicting),
// and the objectives are those of gain_design.hpp, evaluated on the exact Markov jump
// system of the loop (lyapunov/jump.hpp) instead of the paper's loop:
//  * J(L): the average LQ cost lim E[x^T Q x + u^T R u] with the applied input, exact;
//    its gradient by the adjoint of the steady state: with X the stationary second
//    moments, C_j = E^T Q E + K_j^T R K_j and Y = J*(Y) + C,
//        dJ = 2 sum_j <dK_j, R K_j X_j> + 2 sum_i <dF_i, (sum_j P_ij Y_j) F_i X_i>,
//    where F_i and K_i are affine in L (dF_i, dK_i: the jump system of the unit gain
//    E_ab minus that of the zero gain, built by build_jump_system itself, so every policy
//    is covered).
//  * t*(L): the critical value along one loss parameter path (network.<link>.loss.<name>),
//    exact (lyapunov::jump_critical_parameter); where rho(J(t*, L)) = 1 with a simple
//    Perron root, by the implicit function theorem and the Perron pair (V right, U left)
//        dt*/dL = -(d rho/dL) / (d rho/dt),
//        d rho/dL_ab = 2 sum_i <dF_i, (sum_j P_ij U_j) F_i V_i> / <U, V>,
//        d rho/dt = sum_ij P'_ij <U_j, F_i V_i F_i^T> / <U, V>   (P' = dP/dt).
// Limits: along the loss probability p of a Bernoulli link, sup_L t* <= 1/rho(A)^2 (in the
// modes where that link's packet is lost the plant block evolves as x+ = A x plus terms
// that do not feed back into x, so those modes alone grow like rho(A)^2 whatever L is);
// the sensor's `predict` policy with acknowledgements and a lossless actuator attains it
// for every stabilising L (separation). Other parameters have no known gain-free limit.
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
  /// The loss parameter path t* is taken along (max-loss-tolerance, min-cost-at-loss);
  /// one of network.parameter_paths().
  std::string along;
  std::optional<Matrix> spec_gain;  ///< the spec's own gain (a starting point)
};

/// J(L) and, when asked, dJ/dL (m x n; empty where the adjoint solve is not available).
struct NetworkCost {
  double rho = 0;               ///< of the loop's jump operator
  std::optional<double> cost;   ///< nullopt when rho >= 1
  Matrix gradient;
};
NetworkCost network_lq_cost(const NetworkDesignProblem& problem, const Matrix& L, bool with_gradient = false);

/// t*(L) along problem.along and, when asked, dt*/dL (empty where it does not exist:
/// t* in {0, 1}, an uncertified root, a Perron root that is not simple, or no Perron pair).
struct NetworkCritical {
  double critical = 0;
  bool certified = false;
  Matrix gradient;
};
NetworkCritical network_critical_with_gradient(const NetworkDesignProblem& problem, const Matrix& L,
                                               bool with_gradient = false);

/// The gain-free upper bound of t* along `path` (1/rho(A)^2 for a Bernoulli link's p, see
/// the header comment), nullopt for other paths.
std::optional<double> network_critical_upper_bound(const NetworkDesignProblem& problem);

/// design_gain for a network: the same objectives and options, with DesignResult's
/// critical_p_exact the critical value along problem.along, rho the jump operator's at the
/// spec's losses and lq_cost the network's. lqr: min J(L) by SLSQP on the adjoint gradient
/// (no closed form for a network), from the nominal LQR gain and the spec's gain.
/// max-loss-tolerance: max t*(L) with rho(A - BL) <= 1 - margin and J(L) <= cost_factor *
/// J_ref, J_ref the lqr objective's optimum. min-cost-at-loss: min J(L) with t*(L) >=
/// p_required. min-norm, norm-constrained-lqr: as for the paper's loop, verified on the
/// network.
DesignResult design_network_gain(const NetworkDesignProblem& problem, const DesignOptions& options);

}  // namespace covop::design
