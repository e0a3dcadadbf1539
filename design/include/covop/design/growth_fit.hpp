#pragma once
/** \file
 * \brief Fits of Monte Carlo second-moment curves: growth rate, asymptote and amplitude of
 * \f$m_k = \mathrm{E}\|x_k\|^2\f$ with standard errors.
 *
 * Fits of Monte Carlo second-moment curves: the growth rate and asymptote of
 * \f$m_k = \mathrm{E}\|x_k\|^2\f$, estimated with standard errors, to compare with the exact
 * spectral radius \f$\rho(T)\f$ and steady state.
 *
 * **Model** (the second moment obeys a linear recursion \f$m_{k+1} = T(m_k) + W\f$, so past the
 * transient of the subdominant modes)
 * \f[ m_k = s + c\, \rho^{k - r} \qquad (k \in [k_{\mathrm{first}}, K],\ K \mbox{ the last step}), \f]
 * with the reference \f$r = K\f$ for growth and \f$r = k_{\mathrm{first}}\f$ for decay, so that
 * \f$c\f$ stays \f$O(m)\f$ even for \f$\rho^K \approx 10^{30}\f$. Start: variable projection (for
 * fixed \f$\rho\f$ the model is linear in \f$(c, s)\f$): a scan of \f$\log \rho\f$ over
 * \f$[\log 0.02, \log 3]\f$ and golden-section refinement of the profile cost; then Ceres
 * polishes all three parameters. Weighted nonlinear least squares (Ceres, dense QR,
 * Levenberg-Marquardt) with residuals \f$(\hat m_k - m_k) / \mathrm{se}_k\f$, \f$\mathrm{se}_k\f$
 * the Monte Carlo standard error at step \f$k\f$ (floored at \f$10^{-12} |\hat m_k|\f$).
 * Parameter standard errors: \f$(J^{\mathsf T} J)^{-1}\f$ of the whitened problem
 * (column-scaled, truncated SVD: unidentified parameters get \f$+\infty\f$), scaled by the
 * reduced chi-square when it exceeds 1. The estimates at different \f$k\f$ come from the same
 * paths and are correlated: when the caller passes their correlation matrix (from the
 * per-path values), the parameter covariance is the sandwich (Huber-White) estimator
 * \f[ \mathrm{Cov} = (J^{\mathsf T} J)^+ J^{\mathsf T} C J\, (J^{\mathsf T} J)^+ \qquad
 *     (J \mbox{ whitened by se, } C \mbox{ the correlation}), \f]
 * which is what the weighted fit's estimate varies by when the steps are not
 * independent (not inflated by the reduced chi-square: a misfit is for the caller to judge
 * from reduced_chi_square); without it the steps are treated as independent and the
 * result says so.
 *
 * The goodness of fit is the reduced chi-square with the weights \f$1/\mathrm{se}_k^2\f$ over
 * degrees_of_freedom = points - 3: far above 1 the single exponential does not describe
 * the data (several modes decaying together, a transient still running).
 */
#include <optional>
#include <vector>

#include <string>

#include "covop/core/summary.hpp"
#include "covop/core/types.hpp"

namespace covop::design {

struct GrowthFitOptions {
  /// Fit from this fraction of the horizon on (skips the fastest transients; small, so
  /// that the transient of a fast-converging stable loop is still in the window).
  double start_fraction = 0.05;
  int max_iterations = 200;
  /// Correlation matrix of the estimates (size = number of estimates, unit diagonal), or
  /// empty: the estimates are then treated as independent.
  Matrix correlation;
  void validate() const;  ///< InputError "Struct.member: rule, got value" (covop::option_error)
};

struct GrowthFit {
  double rho = 0, rho_se = 0;            ///< growth rate per step and its standard error
  double asymptote = 0, asymptote_se = 0;///< \f$s\f$ (meaningful when \f$\rho < 1\f$)
  double amplitude = 0, amplitude_se = 0;///< \f$c\f$, the transient's size at the reference step
  double reduced_chi_square = 0;
  int points = 0;
  int degrees_of_freedom = 0;  ///< points - 3
  /// "sandwich (correlation between steps of the same paths)" or "independent steps".
  std::string standard_errors = "independent steps";
  /// method_used: "ceres levenberg-marquardt dense_qr"; iterations; relative_residual:
  /// the final cost / initial cost. rho_se is \f$+\infty\f$ as well when the fitted
  /// transient is not significant (\f$|c| \le 3\, \mathrm{se}(c)\f$): a flat curve does not
  /// identify \f$\rho\f$.
  Summary summary;
};

/// steps[i], estimates[i], standard_errors[i] (same lengths, >= 4 points after
/// start_fraction, steps increasing, estimates finite and >= 0, errors >= 0).
GrowthFit fit_growth(const std::vector<double>& steps, const std::vector<double>& estimates,
                     const std::vector<double>& standard_errors, const GrowthFitOptions& options = {});

}  // namespace covop::design
