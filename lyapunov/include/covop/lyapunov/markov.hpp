#pragma once
/** \file
 * \brief Markov-jump second moments of the paper's loop under two-state (Markov) losses:
 * the mode-coupled operator, steady state, transients, the exact critical probability,
 * scalar tests, and the paper's Markov results beside them.
 *
 * Markov-jump second moments (docs/theory.md §2.2). The switch is a two-state chain over
 * (ON = closed loop, OFF = open loop) with
 * \f$T = \left[\begin{array}{cc} 1-p & p \\ q & 1-q \end{array}\right]\f$:
 * \f$p = P(\mathrm{ON} \to \mathrm{OFF})\f$, \f$q = P(\mathrm{OFF} \to \mathrm{ON})\f$, stationary
 * \f$P(\mathrm{OFF}) = p / (p + q)\f$. Modes \f$F_{\mathrm{ON}} = G = A - BL\f$,
 * \f$F_{\mathrm{OFF}} = A\f$. Mode-conditioned second moments
 * \f[ Q_j(k) = \mathrm{E}[x_k x_k^{\mathsf T} \mathbf{1}\{\gamma_k = j\}], \qquad
 *     Q_j(k+1) = \sum_i T_{ij} F_i Q_i(k) F_i^{\mathsf T} + \pi_j(k+1)\, W, \qquad
 *     P_k = Q_{\mathrm{ON}}(k) + Q_{\mathrm{OFF}}(k). \f]
 * Exact mean-square stability \f$\iff \rho(\mathcal{A}_{\mathrm{markov}}) < 1\f$,
 * \f[ \mathcal{A}_{\mathrm{markov}} = (T^{\mathsf T} \otimes I)\,
 *     \mathrm{blockdiag}(F_i \otimes F_i) \f]
 * (Costa, Fragoso & Marques, Discrete-Time Markov Jump Linear Systems, 2005, Thm 3.9).
 *
 * The paper's Lemma 15 / Theorems 13 and 16 use only the marginal \f$\pi_k\f$ and ignore the
 * correlation between \f$\gamma_k\f$ and \f$x_k\f$: they are exact only when \f$p + q = 1\f$
 * (i.i.d.) and otherwise neither necessary nor sufficient. They live in namespace `paper`
 * below.
 */
#include <optional>
#include <vector>

#include "covop/core/summary.hpp"
#include "covop/core/types.hpp"
#include "covop/lyapunov/operator.hpp"
#include "covop/lyapunov/stability.hpp"

namespace covop::lyapunov {

/// Block 0 = ON (closed loop), block 1 = OFF (open loop).
class MarkovOperator final : public SecondMomentOperator {
 public:
  /// \f$p, q \in [0, 1]\f$ (std::invalid_argument otherwise); A, closed_loop n x n.
  MarkovOperator(Matrix A, Matrix closed_loop, double p, double q);

  int n() const override { return static_cast<int>(A_.rows()); }
  int blocks() const override { return 2; }
  void apply(const std::vector<Matrix>& in, std::vector<Matrix>& out) const override;
  Matrix to_dense_svec() const override;

  double p() const { return p_; }
  double q() const { return q_; }
  const Matrix& A() const { return A_; }
  const Matrix& closed_loop() const { return G_; }
  MarkovOperator with_pq(double p, double q) const { return MarkovOperator(A_, G_, p, q); }

 private:
  Matrix A_, G_;
  double p_, q_;
};

struct MarkovSteadyState {
  Matrix total;     ///< \f$\lim \mathrm{E}\, x x^{\mathsf T} = Q_{\mathrm{ON}} + Q_{\mathrm{OFF}}\f$
  Matrix closed;    ///< \f$\lim \mathrm{E}[x x^{\mathsf T} \mathbf{1}\{\mathrm{ON}\}]\f$
  Matrix open;      ///< \f$\lim \mathrm{E}[x x^{\mathsf T} \mathbf{1}\{\mathrm{OFF}\}]\f$
  /// relative_residual \f$= \|Q - \mathcal{A}_{\mathrm{markov}}(Q) - \pi W\|_F / \|Q\|_F\f$ over
  /// both blocks.
  Summary summary;
};

/// Steady state for the stationary chain (requires \f$p + q > 0\f$ and \f$\rho < 1\f$;
/// otherwise Termination::kNoSolution with the reason). Dense svec solve (LU with full
/// pivoting, iterative refinement) up to \f$n = 12\f$, block Gauss-Seidel splitting in the
/// Schur bases of the modes above (stopped at \f$10^{-14}\f$ relative residual, or when the
/// residual has set no new minimum for 20 sweeps: its round-off floor); a dense solve with
/// reciprocal condition below \f$10^{-8}\f$ or a poor
/// residual is cross-checked by the splitting and the better answer kept (the message
/// says so). The accuracy contract is generalized.hpp's: converged means backward error
/// \f[ \frac{\|R\|_F}{\left\| \left(|Q_j| + \sum_i T_{ij} |F_i||Q_i||F_i|^{\mathsf T}
///     + \pi_j |W|\right)_j \right\|_F} \le 10^{-12}, \f]
/// a finite answer above it is Termination::kInaccurate (an estimate), and the total is
/// checked PSD within its own error level (one more solve, only when its smallest
/// eigenvalue is below \f$-\mathtt{kPsdTolerance}\,\|P\|_2\f$); since \f$\rho < 1\f$ is
/// established first, a violation is a failed solve (kNumericalFailure), never
/// "\f$\rho \ge 1\f$".
MarkovSteadyState markov_steady_state(const MarkovOperator& op, const Matrix& W);

/// \f$\mathrm{E}[x_k x_k^{\mathsf T}]\f$ for \f$k = 0, \dots, \mathrm{steps}\f$ from \f$P_0\f$ and
/// \f$\pi_0 = P(\gamma_0 = \mathrm{OFF})\f$ (exact recursion).
std::vector<Matrix> markov_transient(const MarkovOperator& op, const Matrix& W, const Matrix& P0,
                                     double pi0, int steps);

/// The exact Markov boundary along \f$p\f$ at a fixed recovery probability \f$q\f$:
/// \f[ \bar p(q) = \sup\{p' \in [0, 1] : \rho(\mathcal{A}_{\mathrm{markov}}(p, q)) < 1
///     \mbox{ for every } p \in [0, p')\}, \f]
/// 0 when \f$p = 0\f$ is already unstable (\f$\rho(G) \ge 1\f$ or \f$(1 - q)\,\rho(A)^2 \ge 1\f$: at
/// \f$p = 0\f$ the map is block triangular with
/// \f$\rho = \max(\rho(G)^2, (1 - q)\,\rho(A)^2)\f$), 1 when no \f$p < 1\f$ is unstable.
///
/// Method. Eliminating \f$Q_{\mathrm{OFF}} = p\, S_A\, (G \otimes G)\, Q_{\mathrm{ON}}\f$,
/// \f$S_A = (I - (1-q)\, A \otimes A)^{-1}\f$, from the eigenvalue-1 equations of the Markov
/// operator leaves the pencil
/// \f[ (I - G \otimes G)\, Q_{\mathrm{ON}} = p\, (q\, (A \otimes A)\, S_A - I)\, (G \otimes G)\,
///     Q_{\mathrm{ON}}, \f]
/// so 1 is an eigenvalue of \f$\mathcal{A}_{\mathrm{markov}}(p, q)\f$ iff \f$1/p\f$ is an
/// eigenvalue of
/// \f$K = (I - G \otimes G)^{-1} (q\, (A \otimes A)\, S_A - I)\, (G \otimes G)\f$ on
/// \f$n(n+1)/2\f$ unknowns. Every \f$p\f$ with \f$\rho(\mathcal{A}_{\mathrm{markov}}(p, q)) = 1\f$ is
/// such a root (the Perron root is an eigenvalue), and \f$\rho \ge 1\f$ at every root, so
/// \f$\bar p\f$ is the smallest root in \f$(0, 1)\f$ where \f$\rho\f$ is 1 (the first unstable
/// stretch starts there). "pencil" (\f$n \le\f$ dense_max_n): the dense \f$2\, n(n+1)/2\f$
/// generalized eigenproblem by QZ, the small-\f$n\f$ reference. "pencil-krylov" (above):
/// Arnoldi on \f$K\f$, applied matrix-free in the Schur bases of \f$G\f$ and \f$A\f$ (two Stein
/// solves and four congruences, \f$O(n^3)\f$), for its eigenvalues of largest real part,
/// widened until the largest real one is found or every real part left is below 1. The
/// smallest root is accepted outright when the cone bracket of its eigenvector pair
/// \f$(Q_{\mathrm{ON}}, Q_{\mathrm{OFF}})\f$ puts \f$\rho\f$ within \f$10^{-10}\f$ of 1; otherwise
/// candidates are checked in order by \f$\rho\f$ between them and the answer polished on
/// \f$\rho\f$ (Illinois regula falsi). "bisection" (the fallback, or asked for): a scan of
/// \f$\rho\f$ on scan_points + 1 points and Illinois on the first sign change (a narrow
/// unstable stretch between grid points can be missed; the message says so).
struct MarkovCriticalProbability {
  double critical_p = 0;
  /// Roots \f$p \in (0, 1)\f$ of the pencil that were resolved (the Krylov run stops at the
  /// first accepted one), sorted.
  std::vector<double> candidates;
  /// \f$|\rho(\mathcal{A}_{\mathrm{markov}}(\bar p, q)) - 1| \le 10^{-10}\f$ shown (cone bracket
  /// or a \f$\rho\f$ evaluation); true as well for \f$\bar p = 0\f$ or 1 decided by the closed
  /// forms at the ends.
  bool certified = false;
  /// method_used: "closed-form" | "pencil" | "pencil-krylov" | "bisection";
  /// relative_residual: \f$|\rho(\bar p) - 1|\f$ where it was evaluated inside \f$(0, 1)\f$ (0
  /// when the cone bracket certified it; -1 at the ends); iterations: \f$\rho\f$ evaluations;
  /// operator_applications and stein_solves: the pencil's Krylov run.
  Summary summary;
};
MarkovCriticalProbability markov_critical_probability(const Matrix& A, const Matrix& closed_loop, double q,
                                                      const CriticalProbabilityOptions& options = {});

/// Lemmas 5 and 14 (exact): the covariance conditioned on a realised switch sequence,
/// \f$P_{k+1|\gamma} = \Lambda_k P_{k|\gamma} \Lambda_k^{\mathsf T} + W\f$ with \f$\Lambda_k = A\f$
/// when \f$\gamma_k = 1\f$ (OFF) and \f$A - BL\f$ when \f$\gamma_k = 0\f$ (ON). Returns
/// \f$P_{0..K|\gamma}\f$, \f$K\f$ = gammas.size().
std::vector<Matrix> conditional_covariance(const Matrix& A, const Matrix& closed_loop,
                                           const Matrix& W, const Matrix& P0,
                                           const std::vector<int>& gammas);

/// Exact scalar test (docs/theory.md §2.2), \f$c = \alpha - b l\f$:
/// \f$(1-p)\, c^2 < 1\f$, \f$(1-q)\, \alpha^2 < 1\f$ and
/// \f$(1 - (1-p)\, c^2)(1 - (1-q)\, \alpha^2) > p\, q\, c^2 \alpha^2\f$.
bool markov_scalar_mean_square_stable(double alpha, double c, double p, double q);
/// \f$\rho\f$ of the 2x2 matrix
/// \f$\left[\begin{array}{cc} (1-p)\, c^2 & q\, \alpha^2 \\ p\, c^2 & (1-q)\, \alpha^2
/// \end{array}\right]\f$ (closed form).
double markov_scalar_spectral_radius(double alpha, double c, double p, double q);

namespace paper {

/// Theorems 13 (part 1) and 16: \f$p/q < (1 - \|G\|_2^2) / (\|A\|_2^2 - 1)\f$.
struct MarkovRatioTest {
  bool applies = false;                ///< needs \f$\|A - BL\|_2 < 1\f$
  std::optional<double> ratio_bound;   ///< null when it does not apply; \f$+\infty\f$ when
                                       ///< \f$\|A\|_2 \le 1\f$
  bool mean_square_stable = false;     ///< false when it does not apply: nothing is certified
};
MarkovRatioTest markov_ratio_test(const Matrix& A, const Matrix& closed_loop, double p, double q);

/// The paper's steady-state covariance (Lemma 15 at the stationary \f$\pi = p/(p+q)\f$):
/// \f$P = \pi A P A^{\mathsf T} + (1 - \pi)\, G P G^{\mathsf T} + W\f$; nullopt when that operator
/// is unstable.
std::optional<Matrix> markov_steady_state_paper(const Matrix& A, const Matrix& closed_loop,
                                                double p, double q, const Matrix& W);

/// Lemma 15 (Lemma 10 for \f$n = 1\f$): the paper's covariance recursion with the marginal
/// \f$\pi_k = P(\gamma_k = \mathrm{OFF})\f$,
/// \f$P_{k+1} = \pi_k A P_k A^{\mathsf T} + (1 - \pi_k)\, G P_k G^{\mathsf T} + W\f$, for
/// \f$k = 0, \dots, \mathrm{steps}\f$ from \f$P_0\f$ and \f$\pi_0\f$. An approximation: it drops
/// the correlation of \f$\gamma_k\f$ and \f$x_k\f$ (exact only when \f$p + q = 1\f$).
std::vector<Matrix> markov_transient_paper(const Matrix& A, const Matrix& closed_loop, double p,
                                           double q, const Matrix& W, const Matrix& P0, double pi0,
                                           int steps);

/// Lemmas 11-12 combined as in the proof of Theorem 13 (scalar, finite capacity): with
/// \f$\Delta_k^2 = \eta\, \sigma_k^2 + \epsilon\f$,
/// \f[ \sigma_{k+1}^2 = [\omega_k^2 + \eta G (1 - \pi_k)]\, \sigma_k^2 + \sigma_w^2
///     + G (1 - \pi_k)\, \epsilon, \qquad \omega_k^2 = \alpha^2 \pi_k + c^2 (1 - \pi_k). \f]
/// At infinite capacity this is Lemma 10. Returns \f$\sigma_k^2\f$ for
/// \f$k = 0, \dots, \mathrm{steps}\f$.
std::vector<double> markov_variance_transient_paper(double alpha, double b, double l, double p,
                                                    double q, double pi0, double sigma0_squared,
                                                    double noise_variance, double capacity_bits,
                                                    double epsilon, int steps);

/// Theorem 13 part 2 (scalar, finite capacity):
/// \f$p/q < (1 - c^2 - \eta G) / (\alpha^2 - 1)\f$, floor
/// \f$\frac{1}{2} \log_2(\pi e \alpha^2 / 6)\f$ — the proof's version; the theorem prints
/// \f$\frac{1}{2} \log_2(\alpha^2 / (6 \pi e))\f$, a slip. Returns nullopt at or below the floor.
std::optional<double> theorem13_ratio_bound(double alpha, double b, double l, double capacity_bits);
/// Theorem 13 part 3's floor as its proof derives it (\f$\eta G < 1\f$ at \f$b l = \alpha\f$):
/// \f$\frac{1}{2} \log_2(\pi e \alpha^2 / 6)\f$, the same as Theorem 4's.
double theorem13_floor_bits(double alpha);
/// The floor as Theorem 13 prints it, \f$\frac{1}{2} \log_2(\alpha^2 / (6 \pi e))\f$: a slip,
/// kept only so that reports can show the difference.
double theorem13_floor_bits_as_printed(double alpha);

/// Theorem 13 part 2 variance:
/// \f$\displaystyle \frac{\sigma_w^2 (1 + p/q) + \epsilon G}{(1 + p/q) - [\alpha^2 p/q + c^2
/// + \eta G]}\f$; nullopt outside its condition.
std::optional<double> theorem13_variance(double alpha, double b, double l, double p, double q,
                                         double capacity_bits, double epsilon, double noise_variance);

}  // namespace paper

}  // namespace covop::lyapunov
