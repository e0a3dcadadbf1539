#pragma once
/** \file
 * \brief Importance-sampling tilts (exponential, value, jump), fourth-moment growth, Kesten
 * tail indices and the exact mean of the per-mode models.
 *
 * Importance-sampling tilts and the exact mean of the per-mode models. These
 * need the analysis, so they live above core and are handed to core's estimators.
 */
#include <array>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "covop/core/network.hpp"
#include "covop/core/switch_estimators.hpp"
#include "covop/core/switching.hpp"

namespace covop::lyapunov {

/// Exponential tilt for the product \f$\prod_j a_{\gamma_j}\f$ (docs/theory.md §2.5):
/// \f$\tilde T_{ij} = a_i T_{ij} v_j / (\rho\, v_i)\f$ with \f$v\f$ the right Perron vector of
/// \f$\mathrm{diag}(a)\, T\f$ and \f$\rho\f$ its eigenvalue; the tilted chain starts in each state
/// with probability 1/2. \f$a_i \ge 0\f$; with a mode factor \f$a_i = 0\f$ (deadbeat at infinite
/// capacity) \f$v_i = 0\f$ and the tilted chain never enters that mode (every product through
/// it is 0, so the estimator stays unbiased).
struct TiltedChain {
  SwitchChain chain;
  double rho = 0;
  std::array<double, 2> v{};
};
TiltedChain exponential_tilt(const SwitchChain& chain, const std::array<double, 2>& a);

/// \f$\rho(\mathrm{diag}(a)\, T)\f$: the growth rate of \f$\mathrm{E}[\prod_j a_{\gamma_j}]\f$, i.e.
/// the spectral radius of the two-mode scalar recursion \f$s^+ = a_i s + b_i\f$
/// (\f$\mathrm{E}[s_{k+1} \mathbf{1}\{j\}] = \sum_i T_{ij}\, a_i\,
/// \mathrm{E}[s_k \mathbf{1}\{i\}]\f$).
double product_growth(const SwitchChain& chain, const std::array<double, 2>& a);

/// \f$\rho(\mathrm{diag}(a^2)\, T)\f$: the growth rate of \f$\mathrm{E}[\prod a_{\gamma_j}^2]\f$ —
/// the stationary second moment of the Kesten recursion \f$s^+ = a s + b\f$ (i.e.
/// \f$\mathrm{E}\, \sigma^4\f$, and \f$\mathrm{E}\, x^4 = 3\, \mathrm{E}\, \sigma^4\f$ for the
/// Gaussian loop) is finite iff it is \f$< 1\f$. When it is \f$\ge 1\f$ a plain mean of \f$x^2\f$
/// or of \f$\sigma^2_{k|\gamma}\f$ has no finite variance and its confidence interval is void.
double fourth_moment_growth(const SwitchChain& chain, const std::array<double, 2>& a);

/// The value tilt of the vector importance estimator (core ValueTilt):
/// \f$Z = (Z_{\mathrm{ON}}, Z_{\mathrm{OFF}})\f$, the Perron eigenvector of the adjoint of the exact
/// mode-coupled second-moment operator in the estimator's time order,
/// \f[ \mathcal{A}^*(Z)_i = \sum_j T_{ij} F_j^{\mathsf T} Z_j F_j = \rho Z_i \f]
/// (the same spectrum as the operator \f$Q_j \leftarrow \sum_i T_{ij} F_i Q_i F_i^{\mathsf T}\f$ of
/// the exact recursion), found by power iteration shifted by the current eigenvalue estimate
/// (the shift makes the Perron root the unique eigenvalue of largest modulus, so complex
/// peripheral pairs of the closed loop cannot make it oscillate), from \f$Z = (I, I)\f$,
/// stopped at a relative change below \f$10^{-12}\f$ or after 20000 sweeps. \f$Z\f$ is then
/// normalised to \f$\mathrm{tr}(Z_{\mathrm{ON}} + Z_{\mathrm{OFF}}) = 2n\f$ and given a floor of
/// \f$10^{-6}\, (\mathrm{trace} / n)\, I\f$, so that every direction of \f$P\f$ keeps a positive
/// proposal mass (the estimator stays unbiased whatever \f$Z\f$ is; the floor only bounds the
/// weights). The first mode is drawn in proportion to \f$\pi(s) \langle Z_s, W \rangle\f$
/// (\f$\pi\f$ the loss chain's stationary law), mixed half and half with the uniform law. Only
/// the covariance part (\f$F_i\f$) enters; at finite capacity the quantization noise is left to
/// the exact likelihood ratio.
ValueTilt value_tilt(const SwitchChain& chain, const VectorModeModel& model);

/// Whether a fourth moment (\f$\mathrm{E}\|x\|^4\f$, \f$\mathrm{E}\|z\|^4\f$) stays bounded, as
/// decided exactly from its growth rate: only kInfinite is stated as a fact.
enum class FourthMomentVerdict { kFinite, kInfinite, kUndetermined };
std::string_view to_string(FourthMomentVerdict verdict);  ///< "finite" | "infinite" | "undetermined"

/// Exact growth rate of the fourth moment of the vector loop, decided from the mode-coupled
/// fourth-moment operator on symmetric 4-tensors (dimension \f$C(n+3, 4)\f$ per mode),
/// \f[ X_j \leftarrow \sum_i T_{ij} (F_i \otimes F_i \otimes F_i \otimes F_i)\, X_i. \f]
/// The operator maps symmetric tensors to symmetric tensors; in the coordinates of the
/// entries at sorted indices \f$a \le b \le c \le d\f$ its \f$2\, C(n+3, 4)\f$ square matrix is
/// built column by column, each column \f$F\f$ applied matrix-free along the four indices
/// (\f$O(n^5)\f$), and its spectral radius is found by a dense eigensolve
/// (\f$O((2\, C(n+3,4))^3)\f$: \f$n = 4\f$: 70, \f$n = 8\f$: 660).
/// \f$\mathrm{E}\|x\|^4\f$ (and the second moment of the conditional covariance) stays bounded
/// iff \f$\rho < 1\f$.
struct FourthMomentGrowth {
  double rho = 0;            ///< the spectral radius (0 when not computed)
  bool converged = false;    ///< the eigensolve succeeded
  /// "finite" (\f$\rho < 1\f$), "infinite" (\f$\rho > 1\f$), or "undetermined"
  /// (\f$|\rho - 1| \le 10^{-9}\f$, the
  /// eigensolve failed, or the state is too large: n > kMaxFourthMomentDimension).
  FourthMomentVerdict verdict = FourthMomentVerdict::kUndetermined;
  std::string method;        ///< what was computed, for the report
};
constexpr int kMaxFourthMomentDimension = 8;  ///< \f$2\, C(11, 4) = 660\f$ unknowns
FourthMomentGrowth fourth_moment_growth_exact(const SwitchChain& chain, const std::array<Matrix, 2>& F);

/// Kesten tail index \f$\kappa\f$ of the scalar loop under a switch chain: the positive root of
/// \f$\rho(\mathrm{diag}(a_i^{\kappa/2})\, T) = 1\f$, \f$a_i = \xi_i^2\f$ the modes' one-step
/// second-moment factors (for i.i.d. switches this is
/// \f$p\, |\alpha|^\kappa + (1-p)\, |c|^\kappa = 1\f$). nullopt when the loop is not almost surely
/// stable (no root) or no mode expands (no heavy tail).
std::optional<double> markov_tail_index(const SwitchChain& chain, const std::array<double, 2>& a);

/// The scalar loop's per-mode model: ON \f$a = (\alpha - b l)^2 + \eta G\f$,
/// \f$b = \sigma_w^2 + G \epsilon\f$; OFF \f$a = \alpha^2\f$, \f$b = \sigma_w^2\f$
/// (\f$\eta = 2\pi e / 2^{2C}\f$, \f$G = b^2 l^2 / 12\f$; at infinite capacity \f$\eta = G = 0\f$,
/// exact). The paper's Lemmas 2-3 / 11-12 model otherwise.
ScalarModeModel scalar_mode_model(double alpha, double b, double l, double noise_variance,
                                  double initial_variance, double capacity_bits, double epsilon);
/// \f$F_{\mathrm{ON}} = A - BL\f$, \f$F_{\mathrm{OFF}} = A\f$, \f$W\f$, \f$P_0\f$; at finite capacity
/// also the paper's Algorithm 2 step recursion and the quantization noise
/// \f$B L (\Delta^2 / 12) L^{\mathsf T} B^{\mathsf T}\f$ (the paper's model); at infinite capacity
/// exact.
VectorModeModel vector_mode_model(const Matrix& A, const Matrix& B, const Matrix& L,
                                  const Matrix& W, const Matrix& P0, double capacity_bits,
                                  double epsilon);

/// \f$\mathrm{E}\, s_k\f$ of the scalar model for \f$k = 0, \dots, \mathrm{steps}\f$ (mode-coupled
/// recursion; exact for the model).
std::vector<double> scalar_model_second_moment(const ScalarModeModel& model,
                                               const SwitchChain& chain, std::int64_t steps);
/// \f$\mathrm{E}\, \mathrm{tr}\, P_k\f$ of the vector model for \f$k = 0, \dots, \mathrm{steps}\f$:
/// the mode-coupled recursion of
/// \f$(\mathrm{E}[P\, \mathbf{1}\{\gamma = j\}], \mathrm{E}[\Delta^2 \mathbf{1}\{\gamma = j\}])\f$ —
/// exact for the model.
std::vector<double> vector_model_second_moment(const VectorModeModel& model,
                                               const SwitchChain& chain, std::int64_t steps);

/// The loop a switch estimator samples: the paper's scalar or vector mode model over its
/// two-state loss chain, or a network's jump system (core/network.hpp) from
/// \f$x_0 \sim (0, P_0)\f$.
/// Exactly one of scalar, vector, jump is set.
struct SwitchModel {
  const SwitchChain* chain = nullptr;  ///< the paper's loop
  const ScalarModeModel* scalar = nullptr;
  const VectorModeModel* vector = nullptr;
  const JumpSystem* jump = nullptr;     ///< a network
  const Matrix* P0 = nullptr;           ///< with jump
};

/// A switch estimator's run and the proposal it used.
struct SwitchRun {
  SwitchEstimate estimate;
  std::string tilt_kind;  ///< "exponential" (scalar), "value" (vector, jump); empty for conditional
  std::string tilt_description;
  double tilt_rho = 0;
  std::optional<SwitchChain> tilted_chain;  ///< the exponential tilt's chain
  std::optional<double> initial_off;        ///< the vector value tilt's first-mode OFF probability
  std::vector<double> initial;              ///< the jump value tilt's first-mode law, one entry per mode
};

/// `estimator`: kConditional or kImportance (std::invalid_argument otherwise). The
/// importance proposal: the exponential tilt with the modes' factors a (scalar), the value
/// tilt of the mode-coupled operator (vector), the jump value tilt (jump_value_tilt).
SwitchRun run_switch_estimator(MonteCarloEstimator estimator, const SwitchModel& model, const SwitchSampling& sampling);

}  // namespace covop::lyapunov
