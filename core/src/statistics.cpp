#include "covop/core/statistics.hpp"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <numbers>

#include "covop/core/errors.hpp"

namespace covop {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

/// Type-7 quantile of data[0..n) when data[lo..n) is the part not yet ordered and
/// every element before lo is <= every element from lo on (nth_element invariant).
double type7_from_partition(std::vector<double>& data, std::size_t& lo, double prob) {
  const std::size_t n = data.size();
  const double h = static_cast<double>(n - 1) * prob;
  const double floor_h = std::floor(h);
  const auto index = static_cast<std::size_t>(floor_h);
  const double fraction = h - floor_h;
  // Order statistic `index` (index >= lo because probs are ascending).
  std::nth_element(data.begin() + static_cast<std::ptrdiff_t>(lo),
                   data.begin() + static_cast<std::ptrdiff_t>(index), data.end());
  lo = index;
  const double below = data[index];
  if (fraction == 0 || index + 1 >= n) return below;
  const double above = *std::min_element(data.begin() + static_cast<std::ptrdiff_t>(index + 1), data.end());
  return below + fraction * (above - below);
}

void check_prob(double prob, const char* function) {
  if (!(prob >= 0 && prob <= 1))
    throw InputError(function, "probability must lie in [0, 1], got " + std::to_string(prob));
}

/// Acklam's approximation of Phi^{-1}(p) for 0 < p <= 1/2 (the lower half; the upper
/// half follows by symmetry, which keeps 1 - p exact). Coefficients from P. J. Acklam,
/// "An algorithm for computing the inverse normal cumulative distribution function" (2003).
double acklam_lower(double p) {
  static constexpr double a[] = {-3.969683028665376e+01, 2.209460984245205e+02, -2.759285104469687e+02,
                                 1.383577518672690e+02,  -3.066479806614716e+01, 2.506628277459239e+00};
  static constexpr double b[] = {-5.447609879822406e+01, 1.615858368580409e+02, -1.556989798598866e+02,
                                 6.680131188771972e+01,  -1.328068155288572e+01};
  static constexpr double c[] = {-7.784894002430293e-03, -3.223964580411365e-01, -2.400758277161838e+00,
                                 -2.549732539343734e+00, 4.374664141464968e+00,  2.938163982698783e+00};
  static constexpr double d[] = {7.784695709041462e-03, 3.224671290700398e-01, 2.445134137142996e+00,
                                 3.754408661907416e+00};
  constexpr double kLowBreak = 0.02425;
  if (p < kLowBreak) {
    const double q = std::sqrt(-2 * std::log(p));
    return (((((c[0] * q + c[1]) * q + c[2]) * q + c[3]) * q + c[4]) * q + c[5]) /
           ((((d[0] * q + d[1]) * q + d[2]) * q + d[3]) * q + 1);
  }
  const double q = p - 0.5;
  const double r = q * q;
  return (((((a[0] * r + a[1]) * r + a[2]) * r + a[3]) * r + a[4]) * r + a[5]) * q /
         (((((b[0] * r + b[1]) * r + b[2]) * r + b[3]) * r + b[4]) * r + 1);
}

}  // namespace

double sample_mean(std::span<const double> values) {
  COVOP_DEMAND(!values.empty());
  double sum = 0;
  for (const double v : values) sum += v;
  return sum / static_cast<double>(values.size());
}

double standard_error(std::span<const double> values) {
  const std::size_t n = values.size();
  if (n < 2) return kInf;
  const double mean = sample_mean(values);
  if (!std::isfinite(mean)) return kInf;
  double sum_squares = 0;
  for (const double v : values) {
    const double d = v - mean;
    sum_squares += d * d;
  }
  if (!std::isfinite(sum_squares)) return kInf;
  return std::sqrt(sum_squares / static_cast<double>(n - 1) / static_cast<double>(n));
}

double quantile(std::span<const double> values, double prob) {
  const double probs[] = {prob};
  return quantiles(values, probs).front();
}

std::vector<double> quantiles(std::span<const double> values, std::span<const double> probs) {
  if (values.empty()) throw InputError("quantiles", "needs at least one value");
  for (std::size_t i = 0; i < probs.size(); ++i) {
    check_prob(probs[i], "quantiles");
    if (i > 0 && probs[i] < probs[i - 1]) throw InputError("quantiles", "probabilities must be sorted ascending");
  }
  std::vector<double> data(values.begin(), values.end());
  std::vector<double> out;
  out.reserve(probs.size());
  std::size_t lo = 0;
  for (const double prob : probs) out.push_back(type7_from_partition(data, lo, prob));
  return out;
}

double median(std::span<const double> values) { return quantile(values, 0.5); }

std::optional<double> hill_tail_index(std::span<const double> values, std::int64_t k_top) {
  const auto n = static_cast<std::int64_t>(values.size());
  if (k_top < 1 || k_top >= n) return std::nullopt;
  std::vector<double> magnitudes(values.size());
  for (std::size_t i = 0; i < values.size(); ++i) magnitudes[i] = std::fabs(values[i]);
  // Descending: positions 0..k_top-1 hold the k largest, position k_top holds X_(k+1).
  const auto threshold_it = magnitudes.begin() + k_top;
  std::nth_element(magnitudes.begin(), threshold_it, magnitudes.end(), std::greater<>());
  const double threshold = *threshold_it;
  if (!(threshold > 0) || !std::isfinite(threshold)) return std::nullopt;
  // Sum in a fixed order (sorted) so the result does not depend on nth_element's layout.
  std::sort(magnitudes.begin(), threshold_it, std::greater<>());
  double sum = 0;
  for (auto it = magnitudes.begin(); it != threshold_it; ++it) {
    if (!std::isfinite(*it)) return std::nullopt;
    sum += std::log(*it / threshold);
  }
  if (!(sum > 0)) return std::nullopt;
  return static_cast<double>(k_top) / sum;
}

std::int64_t default_hill_top(std::int64_t count) {
  if (count < 1) return 1;
  auto k = static_cast<std::int64_t>(std::floor(std::sqrt(static_cast<double>(count))));
  // Guard the floating sqrt against round-off for perfect squares.
  while ((k + 1) * (k + 1) <= count) ++k;
  while (k * k > count) --k;
  return std::max<std::int64_t>(1, k);
}

double normal_cdf(double x) { return 0.5 * std::erfc(-x / std::numbers::sqrt2); }

double inverse_normal_cdf(double prob) {
  if (!(prob >= 0 && prob <= 1))
    throw InputError("inverse_normal_cdf", "probability must lie in [0, 1], got " + std::to_string(prob));
  if (prob == 0) return -kInf;
  if (prob == 1) return kInf;
  if (prob > 0.5) return -inverse_normal_cdf(1 - prob);  // 1 - prob is exact here (Sterbenz)
  double x = acklam_lower(prob);
  // One Halley step on f(x) = Phi(x) - prob (Acklam's note): f' = phi(x), f'' = -x phi(x).
  // erfc(-x/sqrt 2) is accurate for x <= 0, where it is evaluated here.
  const double error = normal_cdf(x) - prob;
  const double scaled = error * std::sqrt(2 * std::numbers::pi) * std::exp(0.5 * x * x);
  if (std::isfinite(scaled)) x -= scaled / (1 + 0.5 * x * scaled);
  return x;
}

double bonferroni_z(std::int64_t m, double family_level) {
  if (m < 1) throw InputError("bonferroni_z", "needs at least one interval");
  if (!(family_level > 0 && family_level < 1))
    throw InputError("bonferroni_z", "family level must lie in (0, 1), got " + std::to_string(family_level));
  return inverse_normal_cdf(1 - (1 - family_level) / (2 * static_cast<double>(m)));
}

std::vector<std::pair<double, double>> bonferroni_normal_intervals(std::span<const double> means,
                                                                   std::span<const double> standard_errors,
                                                                   double family_level) {
  if (means.size() != standard_errors.size())
    throw InputError("bonferroni_normal_intervals", "means and standard errors differ in length");
  std::vector<std::pair<double, double>> out;
  if (means.empty()) return out;
  const double z = bonferroni_z(static_cast<std::int64_t>(means.size()), family_level);
  out.reserve(means.size());
  for (std::size_t i = 0; i < means.size(); ++i) {
    const double mean = means[i];
    const double se = standard_errors[i];
    if (!std::isfinite(mean)) {
      out.emplace_back(mean, mean);
    } else if (!std::isfinite(se)) {
      out.emplace_back(-kInf, kInf);
    } else {
      out.emplace_back(mean - z * se, mean + z * se);
    }
  }
  return out;
}

}  // namespace covop
