// Uses the installed headers and libraries as a user would: the pendulum's LQR gain
// (Q = I, R = 1) and its exact critical loss probability, 0.413218139362 (the public
// reference value, examples/pendulum-2x2.json).
#include <cmath>
#include <cstdio>

#include "covop/design/dare.hpp"
#include "covop/lyapunov/stability.hpp"

int main() {
  covop::Matrix A(2, 2), B(2, 1);
  A << 1.2, 1.0, 0.0, 1.1;
  B << 0.0, 1.0;
  const auto lqr = covop::design::dlqr(A, B, covop::Matrix::Identity(2, 2), covop::Matrix::Identity(1, 1));
  const double p_star = covop::lyapunov::critical_loss_probability(A, A - B * lqr.L).critical_p;
  std::printf("p* = %.12f\n", p_star);
  return std::abs(p_star - 0.413218139362) < 5e-12 ? 0 : 1;
}
