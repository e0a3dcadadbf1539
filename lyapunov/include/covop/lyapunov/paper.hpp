#pragma once
/** \file
 * \brief The paper's closed forms (Theorems 4 and 7, its verdict), labelled as the paper's,
 * and exact scalar results beside them.
 *
 * The paper's closed forms (Karmakar & Layek, "Recursive Quantization for \f$L_2\f$
 * Stabilization ..."), labelled as the paper's, and exact scalar results beside them.
 *
 * Everything in namespace `paper` is the paper's bound or approximation: Theorem 7 is
 * only sufficient (the paper says "necessary and sufficient"), Theorem 4's finite
 * capacity part rests on the paper's quantization-noise model. Everything in
 * namespace `scalar_exact` is exact for the scalar loop \f$x^+ = \alpha x + b u + w\f$.
 * Logarithms are base 2 (the paper's convention).
 */
#include <optional>
#include <string>
#include <string_view>

#include "covop/core/types.hpp"

namespace covop::lyapunov {

namespace paper {

/// \f$\eta = 2\pi e / 2^{2C}\f$, the quantizer gain (Lemma 3). 0 at infinite capacity.
double eta(double capacity_bits);
/// The paper's scalar quantization weight \f$G = b^2 l^2 / 12\f$ (Lemma 3; `quant_weight`).
double quant_weight(double b, double l);

/// Theorem 7: \f$p < (1 - \|G\|_2^2) / (\|A\|_2^2 - \|G\|_2^2)\f$, \f$G = A - BL\f$.
struct Theorem7 {
  double A_spectral_norm = 0;
  double closed_loop_spectral_norm = 0;
  bool applies = false;            ///< requires \f$\|A - BL\|_2 < 1\f$
  std::optional<double> bound;     ///< in \f$[0, 1]\f$; 1 when \f$\|A\|_2 \le \|A - BL\|_2 < 1\f$
};
Theorem7 theorem7(const Matrix& A, const Matrix& closed_loop);

/// Theorem 4 for the scalar loop \f$x^+ = \alpha x - b l \hat x + w\f$, closed loop
/// \f$c = \alpha - b l\f$.
/// - Part 1 (\f$C\f$ infinite): \f$p < (1 - c^2) / (\alpha^2 - c^2)\f$;
///   \f$P_\infty = \sigma_w^2 / (1 - \omega^2)\f$, \f$\omega^2 = \alpha^2 p + c^2 (1 - p)\f$
///   (eqs. scal_bern_iff_inf, scal_bern_iff_inf_var).
/// - Part 2 (floor \f$< C < \infty\f$): \f$p < (1 - c^2 - \eta G) / (\alpha^2 - c^2 - \eta G)\f$;
///   \f$\sigma_\infty^2 = (\sigma_w^2 + G (1-p)\, \epsilon) / (1 - \omega^2 - \eta G (1-p))\f$
///   (eqs. scal_bern_iff_fin, scal_bern_iff_fin_var).
/// - Part 3: \f$C \le \mathrm{floor} = \frac{1}{2} \log_2(\pi e \alpha^2 / 6)\f$ is "always
///   unstable".
///
/// Each \f$p\f$ bound is the supremum of the stable \f$p\f$ starting from 0 under the formula's
/// own condition (\f$\omega^2\ [+\, \eta G (1-p)] < 1\f$): 0 when none, 1 when every \f$p\f$
/// qualifies.
double theorem4_critical_p(double alpha, double b, double l, double capacity_bits);
/// Part 1 / part 2 variance at \f$p\f$, or nullopt when the paper's condition fails.
std::optional<double> theorem4_variance(double alpha, double b, double l, double p,
                                        double capacity_bits, double epsilon, double noise_variance);
/// Part 3's floor, \f$\frac{1}{2} \log_2(\pi e \alpha^2 / 6)\f$ bits.
double theorem4_floor_bits(double alpha);
/// \f$\sup p\f$ of Theorem 4's model with the best scalar gain at capacity \f$C\f$: minimising
/// \f$(\alpha - u)^2 + \eta u^2 / 12\f$ over \f$u = b l\f$ gives \f$u^* = \alpha / (1 + \eta / 12)\f$
/// and \f$\omega_0^2 = \alpha^2 \eta / (12 + \eta)\f$; stable for
/// \f$p < (1 - w_0) / (\alpha^2 - w_0)\f$ (1 when \f$\alpha^2 \le 1\f$), nullopt when
/// \f$w_0 \ge 1\f$ (no gain works at this capacity). The capacity where \f$w_0 = 1\f$ is the
/// floor \f$\frac{1}{2} \log_2(\pi e (\alpha^2 - 1) / 6)\f$.
std::optional<double> theorem4_best_gain_critical_p(double alpha, double capacity_bits);

/// What the paper's theorem says of the loop: mean-square stable, unstable, or nothing
/// (kNone: the theorem's premise fails, so it gives no bound).
enum class PaperVerdict { kStable, kUnstable, kNone };
std::string_view to_string(PaperVerdict verdict);  ///< "stable" | "unstable" | "none"

/// The paper's verdict on its own loop (sensor link, zero input) with Bernoulli losses \f$p\f$
/// (\f$q\f$ empty) or its two-state chain \f$(p, q)\f$ at capacity \f$C\f$ (\f$+\infty\f$: none):
/// the theorem that applies, its bound and what it says at \f$p\f$: Theorem 4 (scalar plant,
/// finite \f$C\f$: \f$p\f$ below the part-2 bound), Theorem 7 (otherwise, Bernoulli: needs
/// \f$\|A - BL\|_2 < 1\f$), Theorem 13 (scalar plant, finite \f$C\f$, Markov: \f$p/q\f$ below the
/// ratio bound), Theorems 13/16 (otherwise, Markov: needs \f$\|A - BL\|_2 < 1\f$). `verdict`
/// "stable" | "unstable", or "none" where the theorem's premise fails (no bound).
struct Verdict {
  PaperVerdict verdict = PaperVerdict::kNone;
  std::string rule;
  std::optional<double> bound;
};
Verdict verdict(const Matrix& A, const Matrix& B, const Matrix& L, double p, std::optional<double> q,
                double capacity_bits);

}  // namespace paper

namespace scalar_exact {

/// Exact \f$p^*\f$ of the scalar Bernoulli loop (it equals Theorem 4 part 1: in the scalar
/// case the paper's bound is exact): \f$\sup\{p : \alpha^2 s + c^2 (1-s) < 1 \mbox{ for }
/// s \le p\}\f$.
double critical_p(double alpha, double c);
/// Almost-sure (sample-path) stability: \f$p \log|\alpha| + (1-p) \log|c| < 0\f$ (top Lyapunov
/// exponent of the random product; docs/theory.md §2.1). Returns the sup of such \f$p\f$ from
/// 0.
double almost_sure_critical_p(double alpha, double c);
/// Kesten tail index \f$\kappa > 0\f$ with \f$p\, |\alpha|^\kappa + (1-p)\, |c|^\kappa = 1\f$: the
/// stationary \f$P(|x| > t) \sim t^{-\kappa}\f$ (docs/theory.md §2.5). nullopt when the loop is
/// not almost surely stable (no stationary law) or when \f$|\alpha| \le 1\f$ (no heavy tail).
std::optional<double> tail_index(double alpha, double c, double p);
/// Data-rate theorem for erasure channels (Minero, Franceschetti, Dey & Nair 2009):
/// second-moment stabilizable by some coder iff \f$(p + (1-p)\, 2^{-2C})\, \alpha^2 < 1\f$.
/// Returns the sup of such \f$p\f$ (0 when none, 1 when all).
double erasure_critical_p(double alpha, double capacity_bits);

}  // namespace scalar_exact

}  // namespace covop::lyapunov
