#include "covop/design/growth_fit.hpp"

#include <ceres/ceres.h>

#include <Eigen/Dense>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "ceres_support.hpp"
#include "covop/core/option_error.hpp"
#include "covop/design/tolerances.hpp"

namespace covop::design {
namespace {

constexpr double kInfinity = std::numeric_limits<double>::infinity();

/// (m_hat - (s + c exp(log_rho (k - K)))) / se; parameters {log_rho, c, s}.
struct CurveResidual {
  double offset, estimate, inverse_se;
  template <typename T>
  bool operator()(const T* const parameters, T* residual) const {
    const T model = parameters[2] + parameters[1] * exp(parameters[0] * offset);
    residual[0] = (T(estimate) - model) * inverse_se;
    return true;
  }
};

struct Attempt {
  double parameters[3];
  double reference = 0;  ///< the step where c is the transient's size
  ceres::Solver::Summary summary;
};

}  // namespace

void GrowthFitOptions::validate() const {
  if (!(start_fraction >= 0 && start_fraction < 1))
    throw option_error("GrowthFitOptions.start_fraction", "must be in [0, 1)", start_fraction);
  if (max_iterations < 1) throw option_error("GrowthFitOptions.max_iterations", "must be >= 1", max_iterations);
  if (correlation.size() > 0 && correlation.rows() != correlation.cols())
    throw option_error("GrowthFitOptions.correlation", "must be square, got " + std::to_string(correlation.rows()) +
                                                           " x " + std::to_string(correlation.cols()));
}

GrowthFit fit_growth(const std::vector<double>& steps, const std::vector<double>& estimates,
                     const std::vector<double>& standard_errors, const GrowthFitOptions& options) {
  options.validate();
  if (steps.size() != estimates.size() || steps.size() != standard_errors.size())
    throw std::invalid_argument("fit_growth: steps, estimates and standard_errors must have one length");
  if (options.correlation.size() > 0 && static_cast<std::size_t>(options.correlation.rows()) != steps.size())
    throw std::invalid_argument("fit_growth: the correlation matrix must have one row per estimate");
  const auto start = std::chrono::steady_clock::now();
  const double K = steps.empty() ? 0 : steps.back();
  const double first = steps.empty() ? 0 : steps.front() + options.start_fraction * (K - steps.front());
  std::vector<std::size_t> used;
  // Standard errors floored at 1e-12 |m_k| (an exact estimator reports 0).
  std::vector<double> se(steps.size());
  for (std::size_t i = 0; i < steps.size(); ++i) {
    if (i > 0 && !(steps[i] > steps[i - 1])) throw std::invalid_argument("fit_growth: steps must increase");
    if (!std::isfinite(estimates[i]) || estimates[i] < 0)
      throw std::invalid_argument("fit_growth: estimates must be finite and >= 0");
    if (!(standard_errors[i] >= 0) || !std::isfinite(standard_errors[i]))
      throw std::invalid_argument("fit_growth: standard errors must be finite and >= 0");
    se[i] = std::max(standard_errors[i], internal::kStandardErrorFloor * std::max(estimates[i], kTinyScale));
    if (steps[i] >= first) used.push_back(i);
  }
  if (used.size() < 4) throw std::invalid_argument("fit_growth: needs at least 4 points after start_fraction");

  GrowthFit out;
  out.points = static_cast<int>(used.size());
  out.summary.method_requested = out.summary.method_used = "ceres levenberg-marquardt dense_qr";
  // Variable projection for the start: for a fixed rho the model is linear in (c, s), so
  // the profile cost is a 2 x 2 weighted least-squares problem. Scan log rho, refine the
  // best bracket by golden section, then let Ceres polish all three parameters (the
  // valley is long and narrow: c and log rho are nearly collinear, and started far away
  // Levenberg-Marquardt stops short of the optimum).
  const auto reference_for = [&](double log_rho) { return log_rho > 0 ? K : steps[used.front()]; };
  const auto profile = [&](double log_rho, double* c_out, double* s_out) {
    const double r = reference_for(log_rho);
    double a11 = 0, a12 = 0, a22 = 0, b1 = 0, b2 = 0;
    for (const std::size_t i : used) {
      const double w = 1 / (se[i] * se[i]), g = std::exp(log_rho * (steps[i] - r));
      a11 += w * g * g; a12 += w * g; a22 += w; b1 += w * g * estimates[i]; b2 += w * estimates[i];
    }
    const double det = a11 * a22 - a12 * a12;
    double c = 0, s = b2 / a22;
    if (std::abs(det) > internal::kSingularProfile * a11 * a22) {
      c = (b1 * a22 - b2 * a12) / det;
      s = (a11 * b2 - a12 * b1) / det;
    }
    double cost = 0;
    for (const std::size_t i : used) {
      const double e = (estimates[i] - s - c * std::exp(log_rho * (steps[i] - r))) / se[i];
      cost += e * e;
    }
    if (c_out) *c_out = c;
    if (s_out) *s_out = s;
    return std::isfinite(cost) ? cost : kInfinity;
  };
  constexpr int kScan = 240;
  const double lo = std::log(0.02), hi = std::log(3.0);
  int best_index = 0;
  double best_cost = kInfinity;
  for (int j = 0; j <= kScan; ++j) {
    const double cost = profile(lo + (hi - lo) * j / kScan, nullptr, nullptr);
    if (cost < best_cost) { best_cost = cost; best_index = j; }
  }
  double a = lo + (hi - lo) * std::max(0, best_index - 1) / kScan, b = lo + (hi - lo) * std::min(kScan, best_index + 1) / kScan;
  const double golden = (std::sqrt(5.0) - 1) / 2;
  double x1 = b - golden * (b - a), x2 = a + golden * (b - a);
  double f1 = profile(x1, nullptr, nullptr), f2 = profile(x2, nullptr, nullptr);
  for (int it = 0; it < 200 && b - a > internal::kGoldenSectionWidth; ++it) {
    if (f1 < f2) { b = x2; x2 = x1; f2 = f1; x1 = b - golden * (b - a); f1 = profile(x1, nullptr, nullptr); }
    else { a = x1; x1 = x2; f1 = f2; x2 = a + golden * (b - a); f2 = profile(x2, nullptr, nullptr); }
  }

  internal::CeresSettings solver_settings;
  solver_settings.linear_solver = ceres::DENSE_QR;
  solver_settings.max_iterations = options.max_iterations;
  solver_settings.function_tolerance = internal::kGrowthFunctionTolerance;
  solver_settings.parameter_tolerance = internal::kGrowthParameterTolerance;
  solver_settings.gradient_tolerance = internal::kGrowthGradientTolerance;
  // The parameters live on very different scales (log rho ~ 0.1, c and s ~ m): a large
  // first trust region lets Levenberg-Marquardt take the Gauss-Newton step at once
  // instead of stopping on a tiny relative decrease.
  solver_settings.initial_trust_region_radius = 1e16;

  const auto build = [&](ceres::Problem& problem, double* parameters, double reference) {
    for (const std::size_t i : used) {
      problem.AddResidualBlock(new ceres::AutoDiffCostFunction<CurveResidual, 1, 3>(
                                   new CurveResidual{steps[i] - reference, estimates[i], 1 / se[i]}),
                               nullptr, parameters);
    }
  };
  // Growth is parameterised at the last step, decay at the first fitted one, so that c
  // stays O(m) (rho^(k - ref) never overflows where the model is evaluated).
  Attempt best;
  const double log_rho_start = 0.5 * (a + b);
  best.reference = reference_for(log_rho_start);
  best.parameters[0] = log_rho_start;
  profile(log_rho_start, &best.parameters[1], &best.parameters[2]);
  ceres::Problem problem;
  build(problem, best.parameters, best.reference);
  best.summary = internal::solve_least_squares(problem, solver_settings);
  int iterations = static_cast<int>(best.summary.iterations.size());
  // Restart from the result while that still lowers the cost (a stop on the relative
  // decrease can come early on this badly scaled problem).
  for (int restart = 0; restart < 5 && std::isfinite(best.summary.final_cost); ++restart) {
    const double before = best.summary.final_cost, initial = best.summary.initial_cost;
    const ceres::Solver::Summary again = internal::solve_least_squares(problem, solver_settings);
    iterations += static_cast<int>(again.iterations.size());
    best.summary = again;
    best.summary.initial_cost = initial;
    if (!(again.final_cost < before * (1 - internal::kRestartImprovement))) break;
  }
  out.summary.iterations = iterations;
  out.summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (!std::isfinite(best.summary.final_cost)) {
    out.summary.termination = Termination::kNumericalFailure;
    out.summary.message = "Ceres produced a non-finite cost";
    out.rho_se = out.asymptote_se = out.amplitude_se = kInfinity;
    return out;
  }
  out.rho = std::exp(best.parameters[0]);
  out.amplitude = best.parameters[1];
  out.asymptote = best.parameters[2];
  const int dof = std::max(1, out.points - 3);
  out.degrees_of_freedom = out.points - 3;
  out.reduced_chi_square = 2 * best.summary.final_cost / dof;
  out.summary.relative_residual =
      best.summary.initial_cost > 0 ? best.summary.final_cost / best.summary.initial_cost : 0;

  // Standard errors: (J^T J)^{-1} of the whitened problem at the optimum, with J's columns
  // scaled to unit norm first (c and s are in units of m, log rho is not: unscaled the
  // normal matrix can have condition 1e70) and a truncated SVD: a direction with a
  // singular value below 1e-10 of the largest is not identified, and every parameter
  // with a weight above 1e-6 on it gets an infinite standard error (e.g. the asymptote s
  // of a growing curve, or rho of a flat one).
  const double log_rho = best.parameters[0], c = best.parameters[1];
  Eigen::MatrixXd J(used.size(), 3);
  for (std::size_t r = 0; r < used.size(); ++r) {
    const std::size_t i = used[r];
    const double offset = steps[i] - best.reference, growth = std::exp(log_rho * offset);
    J(r, 0) = c * offset * growth / se[i];
    J(r, 1) = growth / se[i];
    J(r, 2) = 1 / se[i];
  }
  Eigen::Vector3d scale;
  for (int j = 0; j < 3; ++j) scale(j) = J.col(j).norm() > 0 ? 1 / J.col(j).norm() : 0.0;
  const Eigen::MatrixXd scaled = J * scale.asDiagonal();
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(scaled, Eigen::ComputeThinV);
  const Eigen::Vector3d sigma = svd.singularValues();
  const Eigen::Matrix3d V = svd.matrixV();
  Eigen::Vector3d variance = Eigen::Vector3d::Zero();
  Eigen::Vector3d identified = Eigen::Vector3d::Ones();
  Eigen::Matrix3d pseudo_inverse_root = Eigen::Matrix3d::Zero();  // V S^+ (columns kept)
  for (int k = 0; k < 3; ++k) {
    if (sigma(k) > internal::kIdentifiedSingularValue * sigma(0)) {
      variance += (V.col(k).array().square() / (sigma(k) * sigma(k))).matrix();
      pseudo_inverse_root.col(k) = V.col(k) / sigma(k);
    } else {
      for (int j = 0; j < 3; ++j)
        if (std::abs(V(j, k)) > internal::kUnidentifiedWeight) identified(j) = 0;
    }
  }
  if (options.correlation.size() > 0) {
    // Sandwich: (J^T J)^+ J^T C J (J^T J)^+ = V S^+ U^T C U S^+ V^T, with J = U S V^T.
    Eigen::MatrixXd C(used.size(), used.size());
    for (std::size_t r = 0; r < used.size(); ++r)
      for (std::size_t t = 0; t < used.size(); ++t) C(r, t) = options.correlation(used[r], used[t]);
    const Eigen::MatrixXd U = scaled * pseudo_inverse_root;  // = U S S^+ (zero where truncated)
    const Eigen::Matrix3d middle = U.transpose() * C * U;
    const Eigen::Matrix3d sandwich = pseudo_inverse_root * middle * pseudo_inverse_root.transpose();
    for (int j = 0; j < 3; ++j) variance(j) = std::max(0.0, sandwich(j, j));
    out.standard_errors = "sandwich (correlation between steps of the same paths)";
  }
  // Independent steps: inflate by the misfit when the reduced chi-square exceeds 1. The
  // sandwich already carries the estimates' own covariance (a misfit is judged by the
  // caller from reduced_chi_square), so it is not inflated again.
  const double chi = options.correlation.size() > 0 ? 1.0 : std::max(1.0, out.reduced_chi_square);
  const auto se_of = [&](int j) {
    return identified(j) > 0 && scale(j) > 0 ? std::sqrt(variance(j) * chi) * scale(j) : kInfinity;
  };
  out.rho_se = out.rho * se_of(0);  // delta method: d rho = rho d log_rho
  out.amplitude_se = se_of(1);
  out.asymptote_se = se_of(2);
  // Ceres' own termination (NO_CONVERGENCE is the iteration limit, not a converged fit).
  out.summary.termination = internal::termination_from_ceres(best.summary.termination_type);
  out.summary.message = best.summary.BriefReport();
  // Without a significant transient the growth rate is not identified, whatever the
  // covariance says.
  if (!(std::abs(out.amplitude) > 3 * out.amplitude_se)) {
    out.rho_se = kInfinity;
    out.summary.message += "; no significant transient (|c| <= 3 se): rho not identified";
  }
  return out;
}

}  // namespace covop::design
