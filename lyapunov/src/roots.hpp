#pragma once
// Internal to the lyapunov library: the root-search step shared by the critical
// probabilities (stability.cpp, markov_critical.cpp).

namespace covop::lyapunov::internal {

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

}  // namespace covop::lyapunov::internal
