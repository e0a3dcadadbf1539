#pragma once
// What covop's Ceres solves share (identify.cpp, subspace.cpp): Ceres' termination as a
// Summary's. Internal to the design library.
#include <ceres/ceres.h>

#include "covop/core/summary.hpp"

namespace covop::design::internal {

/// CONVERGENCE, USER_SUCCESS -> converged; NO_CONVERGENCE -> max_iterations; FAILURE,
/// USER_FAILURE -> numerical_failure.
inline Termination termination_from_ceres(ceres::TerminationType type) {
  switch (type) {
    case ceres::CONVERGENCE:
    case ceres::USER_SUCCESS: return Termination::kConverged;
    case ceres::NO_CONVERGENCE: return Termination::kMaxIterations;
    case ceres::FAILURE:
    case ceres::USER_FAILURE: return Termination::kNumericalFailure;
  }
  return Termination::kNumericalFailure;
}

}  // namespace covop::design::internal
