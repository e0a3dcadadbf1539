#pragma once
/** \file
 * \brief Deterministic summary statistics for Monte Carlo ensembles: means, standard errors,
 * quantiles, Hill tail indices, normal quantiles and Bonferroni intervals.
 *
 * Deterministic summary statistics for Monte Carlo ensembles (docs/theory.md §2.5).
 * Every function is a pure function of its input values in the order given: sums are
 * plain left-to-right sums, so the same values in the same order give the same bits.
 * Non-finite values are not errors here: a mean over values containing \f$+\infty\f$ is
 * \f$+\infty\f$ and its standard error \f$+\infty\f$ (a diverged ensemble), never NaN, as long
 * as no NaN is given.
 */
#include <cstdint>
#include <optional>
#include <span>
#include <utility>
#include <vector>

namespace covop {

/// Left-to-right sum divided by the count. Requires a non-empty span.
double sample_mean(std::span<const double> values);

/// Standard error of the mean, \f$s / \sqrt{N}\f$ with the unbiased
/// \f$s^2 = \sum (x - \bar x)^2 / (N - 1)\f$.
/// \f$+\infty\f$ when \f$N < 2\f$ or when the mean or the sum of squares is not finite (never
/// NaN).
double standard_error(std::span<const double> values);

/// Quantile of type 7 (Hyndman & Fan 1996; R's default, numpy's "linear"): with the
/// order statistics \f$x_{(0)} \le \dots \le x_{(N-1)}\f$ and \f$h = (N - 1)\,\mathrm{prob}\f$,
/// \f[ Q(\mathrm{prob}) = x_{(\lfloor h \rfloor)} + (h - \lfloor h \rfloor)
///     \left(x_{(\lfloor h \rfloor + 1)} - x_{(\lfloor h \rfloor)}\right). \f]
/// prob in \f$[0, 1]\f$, non-empty values. \f$O(N)\f$ per call (`std::nth_element` on a copy).
double quantile(std::span<const double> values, double prob);

/// Several type-7 quantiles from one copy of the values: probs sorted ascending, each in
/// \f$[0, 1]\f$. \f$O(N \cdot \mathrm{probs.size()})\f$ worst case, one allocation.
std::vector<double> quantiles(std::span<const double> values, std::span<const double> probs);

/// Median = type-7 quantile at 1/2 (the mean of the two middle values for even \f$N\f$).
double median(std::span<const double> values);

/// The Hill (1975) estimator of the tail index \f$\alpha\f$ of \f$|X|\f$
/// (\f$P(|X| > t) \sim t^{-\alpha}\f$): with the order statistics of \f$|x|\f$ descending,
/// \f$X_{(1)} \ge X_{(2)} \ge \dots\f$,
/// \f[ \frac{1}{\alpha} = \frac{1}{k} \sum_{i=1}^{k} \log \frac{X_{(i)}}{X_{(k+1)}}, \qquad
///     k = k_{\mathrm{top}}. \f]
/// nullopt when \f$k_{\mathrm{top}} < 1\f$, \f$k_{\mathrm{top}} \ge N\f$, \f$X_{(k+1)} \le 0\f$, a used
/// value is not finite, or the sum is 0 (all top values equal).
std::optional<double> hill_tail_index(std::span<const double> values, std::int64_t k_top);

/// The default number of top order statistics for the Hill estimator:
/// \f$\lfloor \sqrt{N} \rfloor\f$, at least 1 (a common bias/variance compromise for
/// Pareto-like tails; with \f$N = 10^4\f$ it uses the top 1%).
std::int64_t default_hill_top(std::int64_t count);

/// Inverse of the standard normal CDF, \f$\Phi^{-1}(\mathrm{prob})\f$, prob in \f$(0, 1)\f$;
/// \f$-\infty\f$ at 0, \f$+\infty\f$ at 1. Acklam's rational approximation (relative error
/// \f$< 1.15 \cdot 10^{-9}\f$) refined by one Halley step on \f$\Phi(x) - \mathrm{prob}\f$ computed
/// with `std::erfc`, which brings it to a few ulps in the range
/// \f$10^{-300} < \mathrm{prob} < 1 - 10^{-16}\f$ (tested against Wichura's AS241).
double inverse_normal_cdf(double prob);

/// Standard normal CDF, \f$\Phi(x) = \mathrm{erfc}(-x / \sqrt{2}) / 2\f$.
double normal_cdf(double x);

/// Simultaneous normal-approximation confidence intervals (Bonferroni): for \f$m\f$
/// estimates with standard errors, each interval is \f$\mathrm{mean}_i \pm z\,\mathrm{se}_i\f$
/// with
/// \f[ z = \Phi^{-1}\left(1 - \frac{1 - \mathrm{family\_level}}{2 m}\right), \f]
/// so that all \f$m\f$ cover their targets with probability \f$\ge\f$ family_level (when each
/// mean is approximately normal).
/// A non-finite mean gives the interval [mean, mean]; a finite mean with an infinite
/// standard error gives \f$(-\infty, +\infty)\f$. family_level in \f$(0, 1)\f$.
std::vector<std::pair<double, double>> bonferroni_normal_intervals(std::span<const double> means,
                                                                   std::span<const double> standard_errors,
                                                                   double family_level);

/// The Bonferroni \f$z\f$ above for \f$m\f$ intervals at family_level.
double bonferroni_z(std::int64_t m, double family_level);

}  // namespace covop
