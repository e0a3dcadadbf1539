#pragma once
// Small matrix builders shared by the tests.
#include <initializer_list>

#include <Eigen/Dense>

namespace covop::testing {

/// rows x cols from values listed row by row.
inline Eigen::MatrixXd make(int rows, int cols, std::initializer_list<double> values) {
  Eigen::MatrixXd M(rows, cols);
  auto it = values.begin();
  for (int i = 0; i < rows; ++i)
    for (int j = 0; j < cols; ++j) M(i, j) = *it++;
  return M;
}

inline Eigen::MatrixXd scalar(double value) { return Eigen::MatrixXd::Constant(1, 1, value); }

/// The 100 Hz cart-pole (M = 1 kg, m = 0.1 kg, l = 0.5 m, g = 9.81) linearised upright,
/// state [x, x', theta, theta'], input the force: x'' = (u - m g theta)/M,
/// theta'' = ((M + m) g theta - u)/(M l). Discretised by zero-order hold at dt = 0.01 s: the
/// matrix exponential of [[Ac, Bc], [0, 0]] dt, by its Taylor series (the norm of the
/// argument is < 0.25, so 30 terms reach round-off), as tools/cartpole_zoh.py does for
/// examples/cartpole-100hz.json. Returns [[A, B], [0, 1]] (5 x 5): A is the top-left 4 x 4
/// block, B the top-right column.
inline Eigen::MatrixXd cartpole_100hz_zoh() {
  const double M = 1, m = 0.1, l = 0.5, g = 9.81, dt = 0.01;
  Eigen::MatrixXd Z = Eigen::MatrixXd::Zero(5, 5);
  Z(0, 1) = 1;
  Z(1, 2) = -m * g / M;
  Z(2, 3) = 1;
  Z(3, 2) = (M + m) * g / (M * l);
  Z(1, 4) = 1 / M;
  Z(3, 4) = -1 / (M * l);
  Z *= dt;
  Eigen::MatrixXd E = Eigen::MatrixXd::Identity(5, 5), term = Eigen::MatrixXd::Identity(5, 5);
  for (int k = 1; k <= 30; ++k) {
    term = term * Z / k;
    E += term;
  }
  return E;
}

}  // namespace covop::testing
