#pragma once
// Markov-jump second moments (docs/theory.md §2.2). The switch is a two-state chain over
// (ON = closed loop, OFF = open loop) with T = [[1-p, p], [q, 1-q]]:
// p = P(ON -> OFF), q = P(OFF -> ON), stationary P(OFF) = p / (p + q).
// Modes F_ON = G = A - BL, F_OFF = A. Mode-conditioned second moments
//     Q_j(k) = E[x_k x_k^T 1{gamma_k = j}],
//     Q_j(k+1) = sum_i T_ij F_i Q_i(k) F_i^T + pi_j(k+1) W,   P_k = Q_ON(k) + Q_OFF(k).
// Exact mean-square stability <=> rho(A_markov) < 1, A_markov = (T^T (x) I) blockdiag(F_i (x) F_i)
// (Costa, Fragoso & Marques, Discrete-Time Markov Jump Linear Systems, 2005, Thm 3.9).
//
// The paper's Lemma 15 / Theorems 13 and 16 use only the marginal pi_k and ignore the
// correlation between gamma_k and x_k: they are exact only when p + q = 1 (i.i.d.) and
// otherwise neither necessary nor sufficient. They live in namespace `paper` below.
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
  /// p, q in [0, 1] (std::invalid_argument otherwise); A, closed_loop n x n.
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
  Matrix total;     ///< lim E x x^T = Q_ON + Q_OFF
  Matrix closed;    ///< lim E[x x^T 1{ON}]
  Matrix open;      ///< lim E[x x^T 1{OFF}]
  /// relative_residual = ||Q - A_markov(Q) - pi W||_F / ||Q||_F over both blocks.
  Summary summary;
};

/// Steady state for the stationary chain (requires p + q > 0 and rho < 1; otherwise
/// Termination::kNoSolution with the reason). Dense svec solve (LU with full pivoting,
/// iterative refinement) up to n = 12, block Gauss-Seidel splitting in the Schur bases
/// of the modes above (stopped at 1e-14 relative residual, or when the residual has set
/// no new minimum for 20 sweeps: its round-off floor); a dense solve with reciprocal
/// condition below 1e-8 or a poor
/// residual is cross-checked by the splitting and the better answer kept (the message
/// says so). The accuracy contract is generalized.hpp's: converged means backward error
/// ||R||_F / || (|Q_j| + sum_i T_ij |F_i||Q_i||F_i|^T + pi_j |W|)_j ||_F <= 1e-12, a
/// finite answer above it is Termination::kInaccurate (an estimate), and the total is
/// checked PSD within its own error level (one more solve, only when its smallest
/// eigenvalue is below -kPsdTolerance ||P||_2); since rho < 1 is established first, a
/// violation is a failed solve (kNumericalFailure), never "rho >= 1".
MarkovSteadyState markov_steady_state(const MarkovOperator& op, const Matrix& W);

/// E[x_k x_k^T] for k = 0..steps from P0 and pi0 = P(gamma_0 = OFF) (exact recursion).
std::vector<Matrix> markov_transient(const MarkovOperator& op, const Matrix& W, const Matrix& P0,
                                     double pi0, int steps);

/// The exact Markov boundary along p at a fixed recovery probability q:
///     p_bar(q) = sup{p' in [0, 1] : rho(A_markov(p, q)) < 1 for every p in [0, p')},
/// 0 when p = 0 is already unstable (rho(G) >= 1 or (1 - q) rho(A)^2 >= 1: at p = 0 the
/// map is block triangular with rho = max(rho(G)^2, (1 - q) rho(A)^2)), 1 when no
/// p < 1 is unstable.
///
/// Method. Eliminating Q_OFF = p S_A G(x)G Q_ON, S_A = (I - (1-q) A(x)A)^{-1}, from the
/// eigenvalue-1 equations of the Markov operator leaves the pencil
///     (I - G(x)G) Q_ON = p (q A(x)A S_A - I) G(x)G Q_ON,
/// so 1 is an eigenvalue of A_markov(p, q) iff 1/p is an eigenvalue of
/// K = (I - G(x)G)^{-1} (q A(x)A S_A - I) G(x)G on n(n+1)/2 unknowns. Every p with
/// rho(A_markov(p, q)) = 1 is such a root (the Perron root is an eigenvalue), and rho >= 1
/// at every root, so p_bar is the smallest root in (0, 1) where rho is 1 (the first
/// unstable stretch starts there). "pencil" (n <= dense_max_n): the dense
/// 2 n(n+1)/2 generalized eigenproblem by QZ, the small-n reference. "pencil-krylov"
/// (above): Arnoldi on K, applied matrix-free in the Schur bases of G and A (two Stein
/// solves and four congruences, O(n^3)), for its eigenvalues of largest real part,
/// widened until the largest real one is found or every real part left is below 1. The
/// smallest root is accepted outright when the cone bracket of its eigenvector pair
/// (Q_ON, Q_OFF) puts rho within 1e-10 of 1; otherwise candidates are checked in order
/// by rho between them and the answer polished on rho (Illinois regula falsi).
/// "bisection" (the fallback, or asked for): a scan of rho on scan_points + 1 points and
/// Illinois on the first sign change (a narrow unstable stretch between grid points can
/// be missed; the message says so).
struct MarkovCriticalProbability {
  double critical_p = 0;
  /// Roots p in (0, 1) of the pencil that were resolved (the Krylov run stops at the
  /// first accepted one), sorted.
  std::vector<double> candidates;
  /// |rho(A_markov(p_bar, q)) - 1| <= 1e-10 shown (cone bracket or a rho evaluation);
  /// true as well for p_bar = 0 or 1 decided by the closed forms at the ends.
  bool certified = false;
  /// method_used: "closed-form" | "pencil" | "pencil-krylov" | "bisection";
  /// relative_residual: |rho(p_bar) - 1| where it was evaluated inside (0, 1) (0 when the
  /// cone bracket certified it; -1 at the ends); iterations: rho evaluations;
  /// operator_applications and stein_solves: the pencil's Krylov run.
  Summary summary;
};
MarkovCriticalProbability markov_critical_probability(const Matrix& A, const Matrix& closed_loop, double q,
                                                      const CriticalProbabilityOptions& options = {});

/// Exact scalar test (docs/theory.md §2.2), c = alpha - b l:
/// (1-p) c^2 < 1, (1-q) alpha^2 < 1 and (1 - (1-p) c^2)(1 - (1-q) alpha^2) > p q c^2 alpha^2.
/// Lemmas 5 and 14 (exact): the covariance conditioned on a realised switch sequence,
/// P_{k+1|gamma} = Lambda_k P_{k|gamma} Lambda_k^T + W with Lambda_k = A when gamma_k = 1
/// (OFF) and A - BL when gamma_k = 0 (ON). Returns P_{0..K|gamma}, K = gammas.size().
std::vector<Matrix> conditional_covariance(const Matrix& A, const Matrix& closed_loop,
                                           const Matrix& W, const Matrix& P0,
                                           const std::vector<int>& gammas);

bool markov_scalar_mean_square_stable(double alpha, double c, double p, double q);
/// rho of the 2x2 matrix [[(1-p) c^2, q alpha^2], [p c^2, (1-q) alpha^2]] (closed form).
double markov_scalar_spectral_radius(double alpha, double c, double p, double q);

namespace paper {

/// Theorems 13 (part 1) and 16: p/q < (1 - ||G||_2^2) / (||A||_2^2 - 1).
struct MarkovRatioTest {
  bool applies = false;                ///< needs ||A - BL||_2 < 1
  std::optional<double> ratio_bound;   ///< null when it does not apply; +inf when ||A||_2 <= 1
  bool mean_square_stable = false;     ///< false when it does not apply: nothing is certified
};
MarkovRatioTest markov_ratio_test(const Matrix& A, const Matrix& closed_loop, double p, double q);

/// The paper's steady-state covariance (Lemma 15 at the stationary pi = p/(p+q)):
/// P = pi A P A^T + (1 - pi) G P G^T + W; nullopt when that operator is unstable.
std::optional<Matrix> markov_steady_state_paper(const Matrix& A, const Matrix& closed_loop,
                                                double p, double q, const Matrix& W);

/// Lemma 15 (Lemma 10 for n = 1): the paper's covariance recursion with the marginal
/// pi_k = P(gamma_k = OFF), P_{k+1} = pi_k A P_k A^T + (1 - pi_k) G P_k G^T + W, for
/// k = 0..steps from P0 and pi0. An approximation: it drops the correlation of gamma_k
/// and x_k (exact only when p + q = 1).
std::vector<Matrix> markov_transient_paper(const Matrix& A, const Matrix& closed_loop, double p,
                                           double q, const Matrix& W, const Matrix& P0, double pi0,
                                           int steps);

/// Lemmas 11-12 combined as in the proof of Theorem 13 (scalar, finite capacity): with
/// Delta_k^2 = eta sigma_k^2 + eps, sigma_{k+1}^2 = [omega_k^2 + eta G (1 - pi_k)] sigma_k^2
/// + sigma_w^2 + G (1 - pi_k) eps, omega_k^2 = alpha^2 pi_k + c^2 (1 - pi_k). At infinite
/// capacity this is Lemma 10. Returns sigma_k^2 for k = 0..steps.
std::vector<double> markov_variance_transient_paper(double alpha, double b, double l, double p,
                                                    double q, double pi0, double sigma0_squared,
                                                    double noise_variance, double capacity_bits,
                                                    double epsilon, int steps);

/// Theorem 13 part 2 (scalar, finite capacity): p/q < (1 - c^2 - eta G) / (alpha^2 - 1),
/// floor (1/2) log2(pi e alpha^2 / 6) — the proof's version; the theorem prints
/// (1/2) log2(alpha^2 / (6 pi e)), a slip. Returns nullopt at or below the floor.
std::optional<double> theorem13_ratio_bound(double alpha, double b, double l, double capacity_bits);
/// Theorem 13 part 3's floor as its proof derives it (eta G < 1 at b l = alpha):
/// (1/2) log2(pi e alpha^2 / 6), the same as Theorem 4's.
double theorem13_floor_bits(double alpha);
/// The floor as Theorem 13 prints it, (1/2) log2(alpha^2 / (6 pi e)): a slip, kept only
/// so that reports can show the difference.
double theorem13_floor_bits_as_printed(double alpha);

/// Theorem 13 part 2 variance: (sigma_w^2 (1 + p/q) + eps G) /
/// ((1 + p/q) - [alpha^2 p/q + c^2 + eta G]); nullopt outside its condition.
std::optional<double> theorem13_variance(double alpha, double b, double l, double p, double q,
                                         double capacity_bits, double epsilon, double noise_variance);

}  // namespace paper

}  // namespace covop::lyapunov
