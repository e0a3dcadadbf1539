#pragma once
// Internal to the lyapunov library: the root searches shared by the critical
// probabilities (stability.cpp, markov_critical.cpp, jump.cpp). `Rho` is any callable
// double(double): the spectral radius along the parameter.
#include <algorithm>
#include <cmath>
#include <complex>
#include <cstdio>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Eigenvalues>

#include "covop/core/types.hpp"
#include "covop/lyapunov/tolerances.hpp"

namespace covop::lyapunov::internal {

// kRootResidual, kRealRoot, kIndefinite and kIsolatedEigenvalue: tolerances.hpp.

/// Whether a symmetric X is definite up to kIndefinite (either sign, chosen by the trace).
inline bool nearly_semidefinite(const Matrix& X) {
  const Vector lambda = Eigen::SelfAdjointEigenSolver<Matrix>(X, Eigen::EigenvaluesOnly).eigenvalues();
  if (lambda.size() == 0) return false;
  const double sign = X.trace() >= 0 ? 1.0 : -1.0;
  const double smallest = sign > 0 ? lambda(0) : -lambda(lambda.size() - 1);
  return smallest >= -kIndefinite * lambda.cwiseAbs().maxCoeff();
}

/// One Illinois (modified regula falsi) update of a bracket [lo, hi] of a sign change of f,
/// given f(mid) = f_mid: the end on f_mid's side moves to mid, and when the same end moves
/// twice running the other end's value is halved, so the next secant point is pulled
/// towards it (superlinear where f is smooth, never stuck on one side). `side` remembers
/// which end moved last (-1: lo, 1: hi, 0: none yet).
inline void illinois_update(double mid, double f_mid, double& lo, double& f_lo, double& hi, double& f_hi,
                            int& side) {
  if ((f_mid < 0.0) == (f_lo < 0.0)) {
    lo = mid;
    f_lo = f_mid;
    if (side == -1) f_hi *= 0.5;
    side = -1;
  } else {
    hi = mid;
    f_hi = f_mid;
    if (side == 1) f_lo *= 0.5;
    side = 1;
  }
}

struct RootOutcome {
  double p = 0;
  double residual = -1;  ///< |rho(p) - 1| where evaluated inside (0, 1)
  bool certified = false;
  std::string message;
};

/// Closes the root of rho - 1 next to a candidate `root` in [stable, unstable] (rho < 1 at
/// `stable`, >= 1 at `unstable`): the candidate itself when |rho - 1| <= kRootResidual
/// there, else Illinois regula falsi with a bisection step every fourth step.
template <class Rho>
RootOutcome polish(Rho& rho, double root, double stable, double unstable) {
  RootOutcome out;
  const double f_root = rho(root) - 1;
  if (root > 0 && std::abs(f_root) <= kRootResidual) return RootOutcome{root, std::abs(f_root), true, ""};
  double lo = stable, hi = unstable;
  if (root > stable && root < unstable) (f_root < 0 ? lo : hi) = root;
  double f_lo = lo == root ? f_root : rho(lo) - 1, f_hi = hi == root ? f_root : rho(hi) - 1;
  if (!(f_lo < 0 && f_hi >= 0)) {
    // No sign change to close (rho touches 1 at the candidate): keep it, unverified.
    out.p = root;
    out.residual = root > 0 ? std::abs(f_root) : -1;
    out.message = "rho - 1 has no sign change beside the candidate root (a tangency): kept unverified";
    return out;
  }
  int side = 0;
  for (int step = 0; step < 200 && hi - lo > 4 * std::numeric_limits<double>::epsilon() * hi; ++step) {
    double mid = (lo * f_hi - hi * f_lo) / (f_hi - f_lo);
    if (!(mid > lo && mid < hi) || step % 4 == 3) mid = 0.5 * (lo + hi);  // a bisection step now and then
    const double f_mid = rho(mid) - 1;
    if (std::abs(f_mid) <= kRootPolishResidual || f_mid == 0.0) {
      lo = hi = mid;
      f_lo = f_hi = f_mid;
      break;
    }
    internal::illinois_update(mid, f_mid, lo, f_lo, hi, f_hi, side);
  }
  const bool pick_lo = std::abs(f_lo) <= std::abs(f_hi);
  out.p = pick_lo ? lo : hi;
  out.residual = std::abs(pick_lo ? f_lo : f_hi);
  out.certified = out.residual <= kRootResidual;
  if (!out.certified) {
    char buffer[160];
    std::snprintf(buffer, sizeof buffer, "the root search ended at |rho - 1| = %.2e", out.residual);
    out.message = buffer;
  }
  return out;
}

/// The first unstable stretch from sorted candidate roots: between consecutive roots the
/// sign of rho - 1 is constant, so one evaluation at each midpoint decides, and the root
/// before the first unstable midpoint is polished on rho. A stretch that turns out
/// unstable with no candidate at its start (a root the candidate list missed) is closed
/// by the same root search, between the last stable point and the unstable one.
template <class Rho>
RootOutcome first_unstable(Rho& rho, const std::vector<double>& candidates) {
  double lower = 0, below = 0;
  for (const double c : candidates) {
    if (c - lower < kRootSeparation) continue;
    const double mid = 0.5 * (lower + c);
    if (rho(mid) >= 1) return polish(rho, lower, below, mid);
    below = mid;
    lower = c;
  }
  const double mid = 0.5 * (lower + 1);
  if (rho(mid) >= 1) return polish(rho, lower, below, mid);
  if (rho(1) < 1) return RootOutcome{1.0, -1, true, ""};
  return polish(rho, 1.0, mid, 1.0);
}

/// The bisection fallback: rho on a grid, then the root search on the first sign change.
template <class Rho>
RootOutcome scan(Rho& rho, int points) {
  double previous = 0;
  for (int i = 1; i <= points; ++i) {
    const double p = double(i) / points;
    if (rho(p) >= 1) {
      RootOutcome out = polish(rho, previous, previous, p);
      out.message += std::string(out.message.empty() ? "" : "; ") + "grid scan of " +
                     std::to_string(points) + " steps (a narrow unstable stretch between grid points is missed)";
      return out;
    }
    previous = p;
  }
  return RootOutcome{1.0, -1, true, "grid scan of " + std::to_string(points) + " steps found no unstable p"};
}

/// The roots c in (0, 1) of the affine family M0 + c M1 reaching the eigenvalue 1:
/// the real finite eigenvalues of the pencil (I - M0) v = c M1 v, by QZ (ok = false when
/// QZ fails). Sorted.
inline std::vector<double> affine_pencil_roots(const Matrix& M0, const Matrix& M1, bool& ok) {
  const Eigen::GeneralizedEigenSolver<Matrix> pencil(Matrix::Identity(M0.rows(), M0.cols()) - M0, M1, false);
  ok = pencil.info() == Eigen::Success;
  std::vector<double> candidates;
  if (!ok) return candidates;
  for (Eigen::Index i = 0; i < pencil.alphas().size(); ++i) {
    const std::complex<double> alpha = pencil.alphas()(i);
    const double beta = pencil.betas()(i);
    if (std::abs(beta) < kTinyScale ||
        std::abs(alpha.imag()) > kRealAffineRoot * std::max(1.0, std::abs(alpha)))
      continue;
    const double c = alpha.real() / beta;
    if (c > 0 && c < 1) candidates.push_back(c);
  }
  std::sort(candidates.begin(), candidates.end());
  return candidates;
}

/// A Kesten exponent: the positive root kappa of a convex f with f(0) = 0 that decreases
/// at 0 (f(lo) < 0, checked by the caller) and grows without bound, such as
/// p |a|^k + (1 - p) |c|^k - 1 (the scalar loop) or log rho of a tilted chain (Markov).
/// `f` returns std::nullopt where it cannot be evaluated (a power overflows). The bracket
/// [lo, hi] grows by doubling hi from 1 while f(hi) < 0; no root (nullopt) once hi passes
/// `cap` or f is undefined there. Then bisection to a relative width `width` (at most 200
/// halvings; an undefined f inside counts as positive); returns the bracket's midpoint.
/// The one root finder for both tail indices (paper.cpp, tilt.cpp).
template <class F>
std::optional<double> kesten_exponent(F&& f, double lo, double cap, double width) {
  double hi = 1.0;
  for (std::optional<double> at_hi = f(hi); !at_hi || *at_hi < 0.0; at_hi = f(hi)) {
    if (!at_hi) return std::nullopt;
    lo = hi;
    hi *= 2.0;
    if (hi > cap) return std::nullopt;
  }
  for (int i = 0; i < 200 && hi - lo > width * hi; ++i) {
    const double mid = 0.5 * (lo + hi);
    const std::optional<double> at_mid = f(mid);
    (at_mid && *at_mid < 0.0 ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

}  // namespace covop::lyapunov::internal
