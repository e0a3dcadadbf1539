#include "covop/design/riccati.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>
#include <string>
#include <variant>

#include "covop/core/option_error.hpp"
#include "covop/core/linalg.hpp"
#include "covop/lyapunov/markov.hpp"
#include "covop/lyapunov/operator.hpp"
#include "covop/lyapunov/stability.hpp"

#include "covop/design/tolerances.hpp"
#include "design_internal.hpp"

namespace covop::design {
namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

using internal::format_short;

using internal::shape;

void check_problem(const char* function, const Matrix& A, const Matrix& B, const Matrix& Q,
                   const Matrix& R, const Matrix& W) {
  const auto fail = [&](const std::string& rule) {
    throw std::invalid_argument(std::string(function) + ": " + rule);
  };
  if (A.rows() == 0 || A.rows() != A.cols()) fail("A must be square and non-empty, got " + shape(A));
  const Eigen::Index n = A.rows();
  if (n > kMaxDesignStates)
    fail("gain design supports n <= " + std::to_string(kMaxDesignStates) + " states, got " +
         std::to_string(n));
  if (B.rows() != n || B.cols() == 0) fail("B must be n x m with m >= 1, got " + shape(B));
  if (Q.rows() != n || Q.cols() != n) fail("Q must be n x n, got " + shape(Q));
  if (R.rows() != B.cols() || R.cols() != B.cols()) fail("R must be m x m, got " + shape(R));
  if (W.rows() != n || W.cols() != n) fail("W must be n x n, got " + shape(W));
  for (const auto& [name, M] : {std::pair{"A", &A}, {"B", &B}, {"Q", &Q}, {"R", &R}, {"W", &W}})
    if (!all_finite(*M)) fail(std::string(name) + " must be finite");
  if (!is_positive_definite(R)) fail("R must be symmetric positive definite");
  if (!is_positive_semidefinite(Q)) fail("Q must be symmetric positive semidefinite");
  if (!is_positive_semidefinite(W)) fail("W must be symmetric positive semidefinite");
}

struct Modes {
  Matrix closed, open;  // S_ON, S_OFF
};

/// The chain's two transition probabilities: p = P(ON -> OFF), q = P(OFF -> ON);
/// Bernoulli losses are the chain with q = 1 - p.
struct OnOff {
  double p, q;
};
OnOff on_off(const LossSpec& loss) {
  return {loss.p, loss.model == LossModel::kBernoulli ? 1 - loss.p : loss.q};
}

/// E_ON = (1-p) S_ON + p S_OFF, E_OFF = q S_ON + (1-q) S_OFF (the header's expectations
/// of the next step's cost-to-go given the current mode).
Matrix expected_next_closed(const Modes& S, const LossSpec& loss) {
  const double p = on_off(loss).p;
  return (1 - p) * S.closed + p * S.open;
}
Matrix expected_next_open(const Modes& S, const LossSpec& loss) {
  const double q = on_off(loss).q;
  return q * S.closed + (1 - q) * S.open;
}

/// (R + B^T E B)^{-1} B^T E A; empty when the Cholesky factorization fails.
Matrix riccati_gain(const Matrix& A, const Matrix& B, const Matrix& R, const Matrix& E) {
  const Matrix BtE = B.transpose() * E;
  const Eigen::LLT<Matrix> llt(symmetrize(R + BtE * B));
  if (llt.info() != Eigen::Success) return {};
  return llt.solve(BtE * A);
}

/// One value-iteration step: the right-hand sides of the coupled Riccati equations.
Modes riccati_map(const Matrix& A, const Matrix& B, const Matrix& Q, const Matrix& R,
                  const LossSpec& loss, const Modes& S, Matrix& gain) {
  const Matrix E_on = expected_next_closed(S, loss);
  const Matrix E_off = expected_next_open(S, loss);
  gain = riccati_gain(A, B, R, E_on);
  Modes next;
  const Matrix AtE = A.transpose() * E_on;
  next.closed = symmetrize(Q + AtE * A - (AtE * B) * gain);
  next.open = symmetrize(Q + A.transpose() * E_off * A);
  return next;
}

double coupled_residual(const Matrix& A, const Matrix& B, const Matrix& Q, const Matrix& R,
                        const LossSpec& loss, const Modes& S) {
  Matrix gain;
  const Modes image = riccati_map(A, B, Q, R, loss, S, gain);
  const double residual = std::hypot((S.closed - image.closed).norm(), (S.open - image.open).norm());
  const double scale = std::hypot(S.closed.norm(), S.open.norm());
  return scale > 0 ? residual / scale : residual;
}

bool all_finite_modes(const Modes& S) { return all_finite(S.closed) && all_finite(S.open); }

}  // namespace

void validate_two_state_loss(const LossSpec& loss) {
  if (!loss.paper_model())
    throw std::invalid_argument("the coupled Riccati equations take bernoulli or markov losses, got " +
                                std::string(to_string(loss.model)));
  const OnOff chain = on_off(loss);
  if (!(chain.p >= 0 && chain.p <= 1)) throw std::invalid_argument("loss: p must be in [0, 1], got " + format_short(chain.p));
  if (!(chain.q >= 0 && chain.q <= 1)) throw std::invalid_argument("loss: q must be in [0, 1], got " + format_short(chain.q));
  if (!(chain.p + chain.q > 0))
    throw std::invalid_argument("loss: p + q must be > 0 (a chain that never moves has no average cost)");
}

void IntermittentLqOptions::validate() const {
  if (max_iterations < 1) throw option_error("IntermittentLqOptions.max_iterations", "must be >= 1", max_iterations);
  if (max_newton_steps < 1)
    throw option_error("IntermittentLqOptions.max_newton_steps", "must be >= 1", max_newton_steps);
  if (!(tolerance > 0 && tolerance < 1)) throw option_error("IntermittentLqOptions.tolerance", "must be in (0, 1)", tolerance);
  if (!(divergence_factor > 1))
    throw option_error("IntermittentLqOptions.divergence_factor", "must be > 1", divergence_factor);
}

LqEvaluation evaluate_lq(const Matrix& A, const Matrix& B, const Matrix& Q, const Matrix& R,
                         const Matrix& W, const LossSpec& loss, const Matrix& L,
                         bool with_gradient) {
  check_problem("evaluate_lq", A, B, Q, R, W);
  validate_two_state_loss(loss);
  if (L.rows() != B.cols() || L.cols() != A.rows())
    throw std::invalid_argument("evaluate_lq: L must be m x n, got " + shape(L));
  if (!all_finite(L)) throw std::invalid_argument("evaluate_lq: L must be finite");
  return internal::evaluate_lq_unchecked(A, B, Q, R, W, loss, L, with_gradient);
}

LqEvaluation internal::evaluate_lq_unchecked(const Matrix& A, const Matrix& B, const Matrix& Q,
                                             const Matrix& R, const Matrix& W, const LossSpec& loss,
                                             const Matrix& L, bool with_gradient) {
  const int n = static_cast<int>(A.rows());
  const int d = lyapunov::svec_size(n);
  const Matrix G = A - B * L;
  LqEvaluation out;
  // Bernoulli losses are the chain with q = 1 - p; the mode-coupled operator then has
  // the spectrum of T_p plus zeros, so one code path serves both.
  const OnOff chain = on_off(loss);
  const lyapunov::MarkovOperator op(A, G, chain.p, chain.q);
  const Matrix M = op.to_dense_svec();
  // The dense M is needed for the solves anyway: its eigenvalues give rho directly where
  // lyapunov::spectral_radius would itself go dense (n <= 12); Arnoldi above.
  out.rho = n <= lyapunov::SpectralRadiusOptions{}.dense_max_n ? spectral_radius(M) : lyapunov::spectral_radius(op).value;
  out.mean_square_stable = out.rho < 1;
  if (!out.mean_square_stable) return out;

  const Eigen::PartialPivLU<Matrix> lu(Matrix::Identity(2 * d, 2 * d) - M);
  const double pi_off = chain.p / (chain.p + chain.q);
  Vector noise(2 * d), weights(2 * d);
  noise << (1 - pi_off) * lyapunov::svec(W), pi_off * lyapunov::svec(W);
  weights << lyapunov::svec(Q + L.transpose() * R * L), lyapunov::svec(Q);
  const Vector x = lu.solve(noise);
  const Vector s = lu.transpose().solve(weights);  // the adjoint: S = C + M^T(S)
  out.X_closed = lyapunov::smat(Vector(x.head(d)), n);
  out.X_open = lyapunov::smat(Vector(x.tail(d)), n);
  out.S_closed = lyapunov::smat(Vector(s.head(d)), n);
  out.S_open = lyapunov::smat(Vector(s.tail(d)), n);
  const double cost = weights.dot(x);  // <C, X> = sum_j pi_j tr(S_j W)
  if (!std::isfinite(cost)) {
    out.mean_square_stable = false;
    return out;
  }
  out.cost = cost;
  if (with_gradient) {
    const Matrix E_on = expected_next_closed({out.S_closed, out.S_open}, loss);
    const Matrix BtE = B.transpose() * E_on;
    out.gradient = 2 * ((R + BtE * B) * L - BtE * A) * out.X_closed;
  }
  return out;
}

IntermittentLqResult intermittent_lqr(const Matrix& A, const Matrix& B, const Matrix& Q,
                                      const Matrix& R, const Matrix& W, const LossSpec& loss,
                                      const IntermittentLqOptions& options) {
  check_problem("intermittent_lqr", A, B, Q, R, W);
  validate_two_state_loss(loss);
  options.validate();
  const auto start = Clock::now();
  IntermittentLqResult out;
  out.summary.method_requested = (loss.model == LossModel::kBernoulli) ? "modified Riccati" : "coupled Riccati";
  out.summary.method_used = "value iteration";
  const auto finish = [&](Termination termination, std::string message, int iterations) {
    out.summary.termination = termination;
    out.summary.message = std::move(message);
    out.summary.iterations = iterations;
    out.summary.seconds = seconds_since(start);
    return out;
  };

  // Exact certificates of non-existence: the OFF mode on its own diverges in mean square.
  const double rho_A = spectral_radius(A);
  const double stay_off = 1 - on_off(loss).q;
  if (stay_off * rho_A * rho_A >= 1) {
    return finish(Termination::kNoSolution,
                  std::string("no stabilizing solution: ") +
                      ((loss.model == LossModel::kBernoulli) ? "p rho(A)^2 = " : "(1 - q) rho(A)^2 = ") +
                      format_short(stay_off * rho_A * rho_A) +
                      " >= 1 (runs of losses alone diverge in mean square)",
                  0);
  }

  const int n = static_cast<int>(A.rows());
  Modes S{Matrix::Zero(n, n), Matrix::Zero(n, n)};
  Matrix gain;
  double first_trace = 0;
  int iteration = 0;
  int next_check = 1;
  Matrix stabilizing;
  for (iteration = 1; iteration <= options.max_iterations; ++iteration) {
    Modes next = riccati_map(A, B, Q, R, loss, S, gain);
    if (gain.size() == 0 || !all_finite_modes(next))
      return finish(Termination::kNumericalFailure, "value iteration produced non-finite values", iteration);
    const double change = std::hypot((next.closed - S.closed).norm(), (next.open - S.open).norm());
    const double size = std::hypot(next.closed.norm(), next.open.norm());
    const double trace = next.closed.trace() + next.open.trace();
    S = std::move(next);
    if (iteration == 1) first_trace = std::max(trace, std::numeric_limits<double>::min());
    if (change <= options.tolerance * size) break;  // converged by value iteration alone
    if (trace > options.divergence_factor * first_trace) {
      return finish(Termination::kNoSolution,
                    "no stabilizing solution: the value iteration diverged (tr S grew by " +
                        format_short(trace / first_trace) + " in " + std::to_string(iteration) +
                        " steps; for Bernoulli losses this means p >= p_c)",
                    iteration);
    }
    if (iteration == next_check) {
      // Geometric schedule: test the gain often early, then every ~1/16 of the steps so far.
      next_check = iteration + std::max(1, iteration / 16);
      if (internal::evaluate_lq_unchecked(A, B, Q, R, W, loss, gain).mean_square_stable) {
        stabilizing = gain;
        break;
      }
    }
  }
  if (iteration > options.max_iterations) {
    return finish(Termination::kMaxIterations,
                  "undecided after " + std::to_string(options.max_iterations) +
                      " value-iteration steps (close to the critical loss probability?)",
                  options.max_iterations);
  }

  int newton = 0;
  if (stabilizing.size() > 0) {
    // Policy iteration (Hewer 1971 for one mode; Costa et al. 2005, sec. 4.4, coupled):
    // each evaluated gain is stabilizing and S decreases monotonically to the solution.
    out.summary.method_used = "value iteration + policy iteration";
    Matrix L = stabilizing;
    Modes previous = S;
    bool converged = false;
    for (newton = 1; newton <= options.max_newton_steps; ++newton) {
      const LqEvaluation ev = internal::evaluate_lq_unchecked(A, B, Q, R, W, loss, L);
      if (!ev.mean_square_stable) break;  // lost stability to round-off: keep the last S
      S = Modes{ev.S_closed, ev.S_open};
      const double change = std::hypot((S.closed - previous.closed).norm(), (S.open - previous.open).norm());
      const double size = std::hypot(S.closed.norm(), S.open.norm());
      previous = S;
      L = riccati_gain(A, B, R, expected_next_closed(S, loss));
      if (L.size() == 0) break;
      if (newton > 1 && change <= options.tolerance * size) {
        converged = true;
        break;
      }
    }
    if (!converged && newton > options.max_newton_steps) --newton;
  }
  gain = riccati_gain(A, B, R, expected_next_closed(S, loss));
  const LqEvaluation final_eval = internal::evaluate_lq_unchecked(A, B, Q, R, W, loss, gain);
  out.summary.relative_residual = coupled_residual(A, B, Q, R, loss, S);
  out.rho = final_eval.rho;
  if (!final_eval.mean_square_stable) {
    return finish(Termination::kNoSolution,
                  "the limit gain is not mean-square stabilizing (rho = " + format_short(final_eval.rho) +
                      "): no stabilizing solution",
                  iteration + newton);
  }
  out.L = gain;
  out.S_closed = S.closed;
  out.S_open = S.open;
  out.S = expected_next_closed(S, loss);
  out.cost = final_eval.cost;
  return finish(Termination::kConverged, "stabilizing solution found", iteration + newton);
}

RiccatiCriticalProbability riccati_critical_probability(const Matrix& A, const Matrix& B,
                                                        double relative_width,
                                                        const IntermittentLqOptions& options) {
  if (!(relative_width > 0 && relative_width < 1))
    throw std::invalid_argument("riccati_critical_probability: relative_width must be in (0, 1)");
  const auto start = Clock::now();
  const int n = static_cast<int>(A.rows());
  const Matrix I = Matrix::Identity(n, n);
  const Matrix Im = Matrix::Identity(B.cols(), B.cols());
  RiccatiCriticalProbability out;
  out.summary.method_requested = out.summary.method_used = "bisection on modified Riccati existence";
  const double rho_A = spectral_radius(A);
  out.upper = rho_A <= 1 ? 1.0 : std::min(1.0, 1 / (rho_A * rho_A));
  out.lower = 0;
  const IntermittentLqResult at_zero = modified_riccati(A, B, I, Im, I, 0, options);
  int steps = 0;
  const auto finish = [&](Termination termination, std::string message) {
    out.summary.termination = termination;
    out.summary.message = std::move(message);
    out.summary.iterations = steps;
    out.summary.relative_residual = (out.upper - out.lower) / std::max(out.upper, kTinyScale);
    out.summary.seconds = seconds_since(start);
    return out;
  };
  if (!at_zero.summary.converged()) return finish(Termination::kNoSolution, "no stabilizing gain even without losses");
  out.gain_at_lower = at_zero.L;
  if (rho_A < 1) {
    // A Schur: L = 0 is stable at every p, including p = 1.
    out.lower = 1;
    out.gain_at_lower = Matrix::Zero(B.cols(), n);
    return finish(Termination::kConverged, "A is Schur: every p is admissible");
  }
  while (out.upper - out.lower > relative_width * out.upper) {
    ++steps;
    // A probe at p_c itself (a round number, say) neither converges nor diverges within the
    // budget: the bracket's third points are tried before giving up.
    bool decided = false;
    std::string undecided;
    for (const double fraction : {0.5, 1.0 / 3.0, 2.0 / 3.0}) {
      const double mid = out.lower + fraction * (out.upper - out.lower);
      const IntermittentLqResult probe = modified_riccati(A, B, I, Im, I, mid, options);
      if (probe.summary.converged()) {
        out.lower = mid;
        out.gain_at_lower = probe.L;
      } else if (probe.summary.termination == Termination::kNoSolution) {
        out.upper = mid;
      } else {
        undecided += (undecided.empty() ? "" : "; ") + ("p = " + format_short(mid) + ": " + probe.summary.message);
        continue;
      }
      decided = true;
      break;
    }
    if (!decided) return finish(Termination::kMaxIterations, "undecided at " + undecided);
  }
  return finish(Termination::kConverged, "bracket narrowed to the requested width");
}

}  // namespace covop::design
