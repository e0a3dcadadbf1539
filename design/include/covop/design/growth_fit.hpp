#pragma once
// Fits of Monte Carlo second-moment curves: the growth rate and asymptote of
// m_k = E ||x_k||^2, estimated with standard errors, to compare with the exact spectral
// radius rho(T) and steady state.
//
// Model (the second moment obeys a linear recursion m_{k+1} = T(m_k) + W, so past the
// transient of the subdominant modes)
//     m_k = s + c rho^(k - r)            (k in [k_first, K], K the last step),
// with the reference r = K for growth and r = k_first for decay, so that c stays O(m)
// even for rho^K ~ 1e30. Start: variable projection (for fixed rho the model is linear in
// (c, s)): a scan of log rho over [log 0.02, log 3] and golden-section refinement of the
// profile cost; then Ceres polishes all three parameters. Weighted
// nonlinear least squares (Ceres, dense QR, Levenberg-Marquardt) with residuals
// (m_hat_k - m_k) / se_k, se_k the Monte Carlo standard error at step k (floored at
// 1e-12 |m_hat_k|). Parameter standard errors: (J^T J)^{-1} of the whitened problem
// (column-scaled, truncated SVD: unidentified parameters get +infinity), scaled by the
// reduced chi-square when it exceeds 1. The estimates at different k come from the same
// paths and are correlated: when the caller passes their correlation matrix (from the
// per-path values), the parameter covariance is the sandwich (Huber-White) estimator
//     Cov = (J^T J)^+ J^T C J (J^T J)^+     (J whitened by se, C the correlation),
// which is what the weighted fit's estimate varies by when the steps are not
// independent (not inflated by the reduced chi-square: a misfit is for the caller to judge
// from reduced_chi_square); without it the steps are treated as independent and the
// result says so.
// The goodness of fit is the reduced chi-square with the weights 1/se_k^2 over
// degrees_of_freedom = points - 3: far above 1 the single exponential does not describe
// the data (several modes decaying together, a transient still running).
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
  void validate() const;  ///< std::invalid_argument naming the field
};

struct GrowthFit {
  double rho = 0, rho_se = 0;            ///< growth rate per step and its standard error
  double asymptote = 0, asymptote_se = 0;///< s (meaningful when rho < 1)
  double amplitude = 0, amplitude_se = 0;///< c, the transient's size at the reference step
  double reduced_chi_square = 0;
  int points = 0;
  int degrees_of_freedom = 0;  ///< points - 3
  /// "sandwich (correlation between steps of the same paths)" or "independent steps".
  std::string standard_errors = "independent steps";
  /// method_used: "ceres levenberg-marquardt dense_qr"; iterations; relative_residual:
  /// the final cost / initial cost. rho_se is +infinity as well when the fitted
  /// transient is not significant (|c| <= 3 se(c)): a flat curve does not identify rho.
  Summary summary;
};

/// steps[i], estimates[i], standard_errors[i] (same lengths, >= 4 points after
/// start_fraction, steps increasing, estimates finite and >= 0, errors >= 0).
GrowthFit fit_growth(const std::vector<double>& steps, const std::vector<double>& estimates,
                     const std::vector<double>& standard_errors, const GrowthFitOptions& options = {});

}  // namespace covop::design
