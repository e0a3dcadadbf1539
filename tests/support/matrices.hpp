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

}  // namespace covop::testing
