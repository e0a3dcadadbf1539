#pragma once
// Shared fixtures: the reference loops with public reference values, with their provenance.
#include "covop/core/types.hpp"

namespace covop::testing {

/// paper-bernoulli-scalar.json: alpha = 3.3, b = 1, l = 2.9, so alpha - b l = 0.4.
struct PaperScalar {
  Matrix A = Matrix::Constant(1, 1, 3.3);
  Matrix G = Matrix::Constant(1, 1, 0.4);
};

/// pendulum-2x2.json with the LQR gain (Q = I, R = 1) quoted to 12 digits:
/// L = [0.669990468761, 1.497029855453].
struct Pendulum {
  Matrix A{{1.2, 1.0}, {0.0, 1.1}};
  Matrix B{{0.0}, {1.0}};
  Matrix L{{0.669990468761, 1.497029855453}};
  Matrix G = A - B * L;
};

}  // namespace covop::testing
