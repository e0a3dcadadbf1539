#pragma once
// The paper's closed forms (Karmakar & Layek, "Recursive Quantization for L2
// Stabilization ..."), labelled as the paper's, and exact scalar results beside them.
//
// Everything in namespace `paper` is the paper's bound or approximation: Theorem 7 is
// only sufficient (the paper says "necessary and sufficient"), Theorem 4's finite
// capacity part rests on the paper's quantization-noise model. Everything in
// namespace `scalar_exact` is exact for the scalar loop x+ = alpha x + b u + w.
// Logarithms are base 2 (the paper's convention).
#include <optional>
#include <string>

#include "covop/core/types.hpp"

namespace covop::lyapunov {

namespace paper {

/// eta = 2 pi e / 2^(2C), the quantizer gain (Lemma 3). 0 at infinite capacity.
double eta(double capacity_bits);
/// The paper's scalar quantization weight G = b^2 l^2 / 12 (Lemma 3; `quant_weight`).
double quant_weight(double b, double l);

/// Theorem 7: p < (1 - ||G||_2^2) / (||A||_2^2 - ||G||_2^2), G = A - BL.
struct Theorem7 {
  double A_spectral_norm = 0;
  double closed_loop_spectral_norm = 0;
  bool applies = false;            ///< requires ||A - BL||_2 < 1
  std::optional<double> bound;     ///< in [0, 1]; 1 when ||A||_2 <= ||A - BL||_2 < 1
};
Theorem7 theorem7(const Matrix& A, const Matrix& closed_loop);

/// Theorem 4 for the scalar loop x+ = alpha x - b l x_hat + w, closed loop c = alpha - b l.
/// Part 1 (C infinite): p < (1 - c^2) / (alpha^2 - c^2); P_inf = sigma_w^2 / (1 - omega^2),
///   omega^2 = alpha^2 p + c^2 (1 - p)  (eqs. scal_bern_iff_inf, scal_bern_iff_inf_var).
/// Part 2 (floor < C < inf): p < (1 - c^2 - eta G) / (alpha^2 - c^2 - eta G);
///   sigma_inf^2 = (sigma_w^2 + G (1-p) eps) / (1 - omega^2 - eta G (1-p))
///   (eqs. scal_bern_iff_fin, scal_bern_iff_fin_var).
/// Part 3: C <= floor = (1/2) log2(pi e alpha^2 / 6) is "always unstable".
/// Each p bound is the supremum of the stable p starting from 0 under the formula's own
/// condition (omega^2 [+ eta G (1-p)] < 1): 0 when none, 1 when every p qualifies.
double theorem4_critical_p(double alpha, double b, double l, double capacity_bits);
/// Part 1 / part 2 variance at p, or nullopt when the paper's condition fails.
std::optional<double> theorem4_variance(double alpha, double b, double l, double p,
                                        double capacity_bits, double epsilon, double noise_variance);
/// Part 3's floor, (1/2) log2(pi e alpha^2 / 6) bits.
double theorem4_floor_bits(double alpha);
/// sup p of Theorem 4's model with the best scalar gain at capacity C: minimising
/// (alpha - u)^2 + eta u^2 / 12 over u = b l gives u* = alpha / (1 + eta / 12) and
/// omega_0^2 = alpha^2 eta / (12 + eta); stable for p < (1 - w0) / (alpha^2 - w0) (1 when
/// alpha^2 <= 1), nullopt when w0 >= 1 (no gain works at this capacity). The capacity
/// where w0 = 1 is the floor (1/2) log2(pi e (alpha^2 - 1) / 6).
std::optional<double> theorem4_best_gain_critical_p(double alpha, double capacity_bits);

/// The paper's verdict on its own loop (sensor link, zero input) with Bernoulli losses p
/// (q empty) or its two-state chain (p, q) at capacity C (+inf: none): the theorem that
/// applies, its bound and what it says at p: Theorem 4 (scalar plant, finite C: p below
/// the part-2 bound), Theorem 7 (otherwise, Bernoulli: needs ||A - BL||_2 < 1), Theorem 13
/// (scalar plant, finite C, Markov: p/q below the ratio bound), Theorems 13/16 (otherwise,
/// Markov: needs ||A - BL||_2 < 1). `verdict` "stable" | "unstable", or "none" where the
/// theorem's premise fails (no bound).
struct Verdict {
  std::string verdict = "none";
  std::string rule;
  std::optional<double> bound;
};
Verdict verdict(const Matrix& A, const Matrix& B, const Matrix& L, double p, std::optional<double> q,
                double capacity_bits);

}  // namespace paper

namespace scalar_exact {

/// Exact p* of the scalar Bernoulli loop (it equals Theorem 4 part 1: in the scalar
/// case the paper's bound is exact): sup{p : alpha^2 s + c^2 (1-s) < 1 for s <= p}.
double critical_p(double alpha, double c);
/// Almost-sure (sample-path) stability: p log|alpha| + (1-p) log|c| < 0 (top Lyapunov
/// exponent of the random product; docs/theory.md §2.1). Returns the sup of such p from 0.
double almost_sure_critical_p(double alpha, double c);
/// Kesten tail index kappa > 0 with p |alpha|^kappa + (1-p) |c|^kappa = 1: the
/// stationary P(|x| > t) ~ t^-kappa (docs/theory.md §2.5). nullopt when the loop is not
/// almost surely stable (no stationary law) or when |alpha| <= 1 (no heavy tail).
std::optional<double> tail_index(double alpha, double c, double p);
/// Data-rate theorem for erasure channels (Minero, Franceschetti, Dey & Nair 2009):
/// second-moment stabilizable by some coder iff (p + (1-p) 2^(-2C)) alpha^2 < 1.
/// Returns the sup of such p (0 when none, 1 when all).
double erasure_critical_p(double alpha, double capacity_bits);

}  // namespace scalar_exact

}  // namespace covop::lyapunov
