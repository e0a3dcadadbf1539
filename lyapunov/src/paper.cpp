#include "covop/lyapunov/paper.hpp"

#include <cmath>
#include <limits>
#include <numbers>

#include "covop/core/linalg.hpp"
#include "covop/lyapunov/markov.hpp"
#include "covop/lyapunov/tolerances.hpp"
#include "roots.hpp"

namespace covop::lyapunov {
namespace {

/// sup{p in [0, 1] : f0 + p (f1 - f0) < 1 for all s <= p} for an affine f with
/// f(0) = f0, f(1) = f1: the shape shared by every scalar closed form here.
double affine_critical_p(double f0, double f1) {
  if (f0 >= 1.0) return 0.0;
  if (f1 < 1.0) return 1.0;
  return (1.0 - f0) / (f1 - f0);
}

}  // namespace

namespace paper {

double eta(double capacity_bits) {
  if (std::isinf(capacity_bits)) return 0.0;
  return 2.0 * std::numbers::pi * std::numbers::e / std::exp2(2.0 * capacity_bits);
}

double quant_weight(double b, double l) { return b * b * l * l / 12.0; }

Theorem7 theorem7(const Matrix& A, const Matrix& closed_loop) {
  Theorem7 t;
  t.A_spectral_norm = spectral_norm(A);
  t.closed_loop_spectral_norm = spectral_norm(closed_loop);
  t.applies = t.closed_loop_spectral_norm < 1.0;
  if (t.applies)
    t.bound = affine_critical_p(t.closed_loop_spectral_norm * t.closed_loop_spectral_norm,
                                t.A_spectral_norm * t.A_spectral_norm);
  return t;
}

double theorem4_floor_bits(double alpha) {
  return 0.5 * std::log2(std::numbers::pi * std::numbers::e * alpha * alpha / 6.0);
}

double theorem4_critical_p(double alpha, double b, double l, double capacity_bits) {
  const double c = alpha - b * l;
  if (std::isinf(capacity_bits)) return affine_critical_p(c * c, alpha * alpha);
  if (capacity_bits <= theorem4_floor_bits(alpha)) return 0.0;  // part 3
  const double eta_g = eta(capacity_bits) * quant_weight(b, l);
  // omega^2 + eta G (1 - p) = (c^2 + eta G) + p (alpha^2 - c^2 - eta G).
  return affine_critical_p(c * c + eta_g, alpha * alpha);
}

std::optional<double> theorem4_variance(double alpha, double b, double l, double p,
                                        double capacity_bits, double epsilon,
                                        double noise_variance) {
  const double c = alpha - b * l;
  const double omega2 = alpha * alpha * p + c * c * (1.0 - p);
  if (std::isinf(capacity_bits)) {
    if (omega2 >= 1.0) return std::nullopt;
    return noise_variance / (1.0 - omega2);
  }
  if (capacity_bits <= theorem4_floor_bits(alpha)) return std::nullopt;
  const double G = quant_weight(b, l);
  const double rate = omega2 + eta(capacity_bits) * G * (1.0 - p);
  if (rate >= 1.0) return std::nullopt;
  return (noise_variance + G * (1.0 - p) * epsilon) / (1.0 - rate);
}

std::optional<double> theorem4_best_gain_critical_p(double alpha, double capacity_bits) {
  const double e = eta(capacity_bits);
  const double w0 = alpha * alpha * e / (12.0 + e);
  if (w0 >= 1.0) return std::nullopt;
  if (alpha * alpha <= 1.0) return 1.0;
  return (1.0 - w0) / (alpha * alpha - w0);
}

std::string_view to_string(PaperVerdict verdict) {
  switch (verdict) {
    case PaperVerdict::kStable: return "stable";
    case PaperVerdict::kUnstable: return "unstable";
    case PaperVerdict::kNone: return "none";
  }
  return "none";
}

Verdict verdict(const Matrix& A, const Matrix& B, const Matrix& L, double p, std::optional<double> q,
                double capacity_bits) {
  Verdict out;
  const Matrix G = A - B * L;
  const bool scalar = A.rows() == 1 && B.cols() == 1;
  const bool finite = std::isfinite(capacity_bits);
  if (!q) {
    if (scalar && finite) {
      out.rule = "Theorem 4: p < (1 - c^2 - eta G)/(alpha^2 - c^2 - eta G)";
      out.bound = theorem4_critical_p(A(0, 0), B(0, 0), L(0, 0), capacity_bits);
    } else {
      out.rule = "Theorem 7: p < (1 - ||A-BL||^2)/(||A||^2 - ||A-BL||^2), needs ||A-BL||_2 < 1";
      const Theorem7 t7 = theorem7(A, G);
      if (t7.applies) out.bound = t7.bound;
    }
    if (out.bound) out.verdict = p < *out.bound ? PaperVerdict::kStable : PaperVerdict::kUnstable;
  } else {
    if (scalar && finite) {
      out.rule = "Theorem 13: p/q < ratio bound at capacity C";
      out.bound = theorem13_ratio_bound(A(0, 0), B(0, 0), L(0, 0), capacity_bits);
    } else {
      out.rule = "Theorems 13/16: p/q < (1 - ||A-BL||^2)/(||A||^2 - 1), needs ||A-BL||_2 < 1";
      const MarkovRatioTest test = markov_ratio_test(A, G, p, *q);
      if (test.applies) out.bound = test.ratio_bound;
    }
    const double ratio = *q > 0 ? p / *q : std::numeric_limits<double>::infinity();
    if (out.bound) out.verdict = ratio < *out.bound ? PaperVerdict::kStable : PaperVerdict::kUnstable;
  }
  return out;
}

}  // namespace paper

namespace scalar_exact {

double critical_p(double alpha, double c) { return affine_critical_p(c * c, alpha * alpha); }

double almost_sure_critical_p(double alpha, double c) {
  if (c == 0.0) return 1.0;  // log|c| = -inf: every p < 1 is almost surely stable
  const double la = std::log2(std::abs(alpha)), lc = std::log2(std::abs(c));
  // p la + (1-p) lc < 0  <=>  affine in p from lc to la, compared with 0: shift by 1.
  return affine_critical_p(1.0 + lc, 1.0 + la);
}

std::optional<double> tail_index(double alpha, double c, double p) {
  const double a = std::abs(alpha), g = std::abs(c);
  if (a <= 1.0 || p <= 0.0) return std::nullopt;  // no heavy tail
  if (p >= almost_sure_critical_p(alpha, c)) return std::nullopt;
  // phi(k) = p a^k + (1-p) g^k - 1 is convex, phi(0) = 0, phi'(0) < 0 (p below the
  // almost-sure critical value), phi(inf) = inf: one positive root, bisected to round-off.
  // Tail indices past 1e6 are reported as none (no heavy tail worth the name).
  const auto phi = [&](double k) -> std::optional<double> {
    return p * std::pow(a, k) + (1.0 - p) * std::pow(g, k) - 1.0;
  };
  return internal::kesten_exponent(phi, 0.0, 1e6, internal::kScalarTailIndexWidth);
}

double erasure_critical_p(double alpha, double capacity_bits) {
  const double a2 = alpha * alpha;
  const double r = std::isinf(capacity_bits) ? 0.0 : std::exp2(-2.0 * capacity_bits);
  // (p + (1-p) r) a^2 = r a^2 + p (1 - r) a^2.
  return affine_critical_p(r * a2, a2);
}

}  // namespace scalar_exact

}  // namespace covop::lyapunov
