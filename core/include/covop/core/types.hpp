#pragma once
/** \file
 * \brief Basic numeric types shared by every covop library (Eigen's dynamic matrices and
 * vectors).
 */
#include <Eigen/Dense>

namespace covop {

using Matrix = Eigen::MatrixXd;
using Vector = Eigen::VectorXd;
using ComplexMatrix = Eigen::MatrixXcd;
using ComplexVector = Eigen::VectorXcd;

}  // namespace covop
