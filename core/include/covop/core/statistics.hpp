#pragma once
// Deterministic summary statistics for Monte Carlo ensembles (docs/theory.md §2.5).
// Every function is a pure function of its input values in the order given: sums are
// plain left-to-right sums, so the same values in the same order give the same bits.
// Non-finite values are not errors here: a mean over values containing +inf is +inf and
// its standard error +inf (a diverged ensemble), never NaN, as long as no NaN is given.
#include <cstdint>
#include <optional>
#include <span>
#include <utility>
#include <vector>

namespace covop {

/// Left-to-right sum divided by the count. Requires a non-empty span.
double sample_mean(std::span<const double> values);

/// Standard error of the mean, s / sqrt(N) with the unbiased s^2 = sum (x - mean)^2 / (N - 1).
/// +inf when N < 2 or when the mean or the sum of squares is not finite (never NaN).
double standard_error(std::span<const double> values);

/// Quantile of type 7 (Hyndman & Fan 1996; R's default, numpy's "linear"): with the
/// order statistics x_(0) <= ... <= x_(N-1) and h = (N - 1) prob,
///   Q(prob) = x_(floor h) + (h - floor h) (x_(floor h + 1) - x_(floor h)).
/// prob in [0, 1], non-empty values. O(N) per call (std::nth_element on a copy).
double quantile(std::span<const double> values, double prob);

/// Several type-7 quantiles from one copy of the values: probs sorted ascending, each in
/// [0, 1]. O(N * probs.size()) worst case, one allocation.
std::vector<double> quantiles(std::span<const double> values, std::span<const double> probs);

/// Median = type-7 quantile at 1/2 (the mean of the two middle values for even N).
double median(std::span<const double> values);

/// The Hill (1975) estimator of the tail index alpha of |X| (P(|X| > t) ~ t^-alpha):
/// with the order statistics of |x| descending, X_(1) >= X_(2) >= ...,
///   1/alpha = (1/k) sum_{i=1}^{k} log(X_(i) / X_(k+1)),   k = k_top.
/// nullopt when k_top < 1, k_top >= N, X_(k+1) <= 0, a used value is not finite, or the
/// sum is 0 (all top values equal).
std::optional<double> hill_tail_index(std::span<const double> values, std::int64_t k_top);

/// The default number of top order statistics for the Hill estimator: floor(sqrt(N)),
/// at least 1 (a common bias/variance compromise for Pareto-like tails; with N = 10^4 it
/// uses the top 1%).
std::int64_t default_hill_top(std::int64_t count);

/// Inverse of the standard normal CDF, Phi^{-1}(prob), prob in (0, 1); -inf at 0, +inf
/// at 1. Acklam's rational approximation (relative error < 1.15e-9) refined by one
/// Halley step on Phi(x) - prob computed with std::erfc, which brings it to a few
/// ulps in the range 1e-300 < prob < 1 - 1e-16 (tested against Wichura's AS241).
double inverse_normal_cdf(double prob);

/// Standard normal CDF, Phi(x) = erfc(-x / sqrt 2) / 2.
double normal_cdf(double x);

/// Simultaneous normal-approximation confidence intervals (Bonferroni): for m estimates
/// with standard errors, each interval is mean_i +- z se_i with
/// z = Phi^{-1}(1 - (1 - family_level) / (2 m)), so that all m cover their targets with
/// probability >= family_level (when each mean is approximately normal).
/// A non-finite mean gives the interval [mean, mean]; a finite mean with an infinite
/// standard error gives (-inf, +inf). family_level in (0, 1).
std::vector<std::pair<double, double>> bonferroni_normal_intervals(std::span<const double> means,
                                                                   std::span<const double> standard_errors,
                                                                   double family_level);

/// The Bonferroni z above for m intervals at family_level.
double bonferroni_z(std::int64_t m, double family_level);

}  // namespace covop
