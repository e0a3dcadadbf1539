#pragma once
// Internal to the design library: the pieces gain_design.cpp (the paper's loop) and
// network_design.cpp (any network) share: gains as NLopt vectors, starting gains, and one
// optimiser stage on a start.
#include <string>

#include <Eigen/LU>

#include "covop/core/types.hpp"
#include "covop/design/gain_design.hpp"
#include "covop/design/nlopt_driver.hpp"

namespace covop::design::internal {

/// A gain as NLopt's vector (column-major) and back.
inline Vector to_vector(const Matrix& L) { return Eigen::Map<const Vector>(L.data(), L.size()); }
inline Matrix to_gain(const Vector& x, Eigen::Index m, Eigen::Index n) { return Eigen::Map<const Matrix>(x.data(), m, n); }

/// Ackermann's formula for one input: the gain placing every eigenvalue of A - B L at 0,
/// L = e_n^T C^{-1} A^n with C the controllability matrix. Empty when C is singular.
inline Matrix deadbeat_gain(const Matrix& A, const Matrix& B) {
  const Eigen::Index n = A.rows();
  if (B.cols() != 1) return {};
  Matrix C(n, n);
  Matrix column = B;
  for (Eigen::Index i = 0; i < n; ++i) {
    C.col(i) = column;
    column = A * column;
  }
  const Eigen::FullPivLU<Matrix> lu(C);
  if (!lu.isInvertible()) return {};
  Matrix power = Matrix::Identity(n, n);
  for (Eigen::Index i = 0; i < n; ++i) power = power * A;
  const Matrix last_row = lu.solve(Matrix::Identity(n, n)).row(n - 1);
  return last_row * power;
}

inline void add_start(DesignSummary& summary, std::string name, const Matrix& L, double value) {
  DesignStart start;
  start.name = std::move(name);
  start.initial_gain = L;
  start.initial_value = value;
  start.final_gain = L;
  start.final_value = value;
  summary.starts.push_back(std::move(start));
}

/// Runs one NLopt stage on a start, keeping the better of the start and the result.
inline void optimise_start(DesignStart& start, const OptimizationProblem& problem, const OptimizationOptions& options,
                           Eigen::Index m, Eigen::Index n) {
  const OptimizationResult r = minimize(problem, to_vector(start.final_gain), options);
  start.evaluations += r.evaluations;
  start.result += (start.result.empty() ? "" : " + ") + options.algorithm + ": " + r.nlopt_result;
  const bool improves = r.feasible && (!start.feasible || r.value < start.final_value);
  if (improves) {
    start.final_gain = to_gain(r.x, m, n);
    start.final_value = r.value;
    start.feasible = true;
  }
}

}  // namespace covop::design::internal
