#pragma once
// Seeded random test systems (std::mt19937_64: the same seed gives the same system on
// every platform with the same standard library; the tests only need determinism).
#include <random>

#include <Eigen/Dense>
#include <Eigen/Eigenvalues>

namespace covop::testing {

inline Eigen::MatrixXd random_matrix(int rows, int cols, std::mt19937_64& rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  Eigen::MatrixXd M(rows, cols);
  for (int j = 0; j < cols; ++j)
    for (int i = 0; i < rows; ++i) M(i, j) = normal(rng);
  return M;
}

/// randn(n, n) scaled so that its spectral radius equals `radius`.
inline Eigen::MatrixXd random_with_spectral_radius(int n, double radius, std::mt19937_64& rng) {
  Eigen::MatrixXd M = random_matrix(n, n, rng);
  const double rho = M.eigenvalues().cwiseAbs().maxCoeff();
  return M * (radius / rho);
}

/// X X^T + I: symmetric positive definite.
inline Eigen::MatrixXd random_spd(int n, std::mt19937_64& rng) {
  const Eigen::MatrixXd X = random_matrix(n, n, rng);
  return X * X.transpose() + Eigen::MatrixXd::Identity(n, n);
}

}  // namespace covop::testing
