#pragma once
// The seeded loop of the large-n benchmarks (covop bench analyze): A = randn(n, n) scaled
// to rho(A) = 1.2, B = randn(n, m), the LQR gain for Q = I, R = I, G = A - B L. Needs the
// design library (design::dare).
#include <cstdint>
#include <random>

#include <gtest/gtest.h>

#include "covop/design/dare.hpp"
#include "support/random_systems.hpp"

namespace covop::testing {

struct RandomLoop {
  Eigen::MatrixXd A, G;
};

inline RandomLoop random_loop(int n, int m, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  RandomLoop loop;
  loop.A = random_with_spectral_radius(n, 1.2, rng);
  const Eigen::MatrixXd B = random_matrix(n, m, rng);
  const design::DareResult lqr =
      design::dare(loop.A, B, Eigen::MatrixXd::Identity(n, n), Eigen::MatrixXd::Identity(m, m));
  EXPECT_TRUE(lqr.summary.converged()) << lqr.summary.brief();
  loop.G = loop.A - B * lqr.L;
  return loop;
}

}  // namespace covop::testing
