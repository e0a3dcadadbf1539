#pragma once
// Named test tolerances: multiples of machine epsilon with the reason.
#include <limits>

namespace covop::testing {

inline constexpr double kEps = std::numeric_limits<double>::epsilon();
/// Backward-stable dense solves of size n <= 80: residual ~ n * eps * cond-free scale.
inline constexpr double kSolverResidual = 1e3 * kEps;
/// Comparing two independently computed solutions of a well-conditioned equation.
inline constexpr double kAgreement = 1e-10;
/// A dense nonsymmetric eigensolve of a small matrix: ~1e2 eps relative.
inline constexpr double kSmallEigenvalue = 1e2 * kEps;
/// Reference values quoted with 12 significant digits in the issues.
inline constexpr double kQuoted12Digits = 5e-12;
/// Reference values quoted with 4 significant digits.
inline constexpr double kQuoted4Digits = 5e-5;

}  // namespace covop::testing
