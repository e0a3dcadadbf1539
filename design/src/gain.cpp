#include "covop/design/gain.hpp"

#include <cstdio>
#include <stdexcept>
#include <string>

#include "covop/core/errors.hpp"
#include "covop/core/linalg.hpp"
#include "covop/core/spec.hpp"
#include "design_internal.hpp"

namespace covop::design {
namespace {

std::string shape(Eigen::Index rows, Eigen::Index cols) {
  return std::to_string(rows) + " x " + std::to_string(cols);
}

using internal::format_short;

/// Throws InputError(field, rule) unless M is rows x cols and finite.
void check_matrix(const Matrix& M, Eigen::Index rows, Eigen::Index cols, const std::string& field,
                  const std::string& prefix) {
  if (M.rows() != rows || M.cols() != cols) {
    throw InputError(field, prefix + "must be " + shape(rows, cols) + " for this plant, got " +
                                shape(M.rows(), M.cols()));
  }
  if (!all_finite(M))
    throw InputError(field, prefix + "must be finite (it has NaN or Inf entries)");
}

/// "(smallest eigenvalue -0.5)" or "(it is not symmetric)".
std::string definiteness_detail(const Matrix& M) {
  if (!is_symmetric(M)) return "(it is not symmetric)";
  return "(smallest eigenvalue " + format_short(min_symmetric_eigenvalue(M)) + ")";
}

/// The checks dare() makes, restated as InputErrors that name the spec's fields.
void check_lqr_inputs(const Plant& plant, const Matrix& Q, const Matrix& R,
                      const std::string& prefix) {
  check_matrix(R, plant.m(), plant.m(), "gain.lqr.R", prefix);
  check_matrix(Q, plant.n(), plant.n(), "gain.lqr.Q", prefix);
  if (!is_positive_definite(R)) {
    throw InputError("gain.lqr.R",
                     prefix + "must be symmetric positive definite " + definiteness_detail(R));
  }
  if (!is_positive_semidefinite(Q)) {
    throw InputError("gain.lqr.Q",
                     prefix + "must be symmetric positive semidefinite " + definiteness_detail(Q));
  }
  if (!is_detectable(Q, plant.A)) {
    const auto mode = internal::least_controllable_unstable_mode(plant.A.transpose(), Q);
    throw InputError("gain.lqr.Q", prefix + "(Q, A) must be detectable for an LQR gain: " +
                                       (mode ? "mode lambda = " + internal::format_eigenvalue(*mode)
                                             : std::string("a mode with |lambda| >= 1")) +
                                       " of A is unobservable through Q");
  }
  if (!is_stabilizable(plant.A, plant.B)) {
    const auto mode = internal::least_controllable_unstable_mode(plant.A, plant.B);
    throw InputError("plant", prefix + "(A, B) must be stabilizable for an LQR gain: " +
                                  (mode ? "mode lambda = " + internal::format_eigenvalue(*mode)
                                        : std::string("a mode with |lambda| >= 1")) +
                                  " is uncontrollable");
  }
}

}  // namespace

ResolvedGain resolve_gain(const Plant& plant, const GainSpec& gain) {
  if (plant.A.rows() != plant.A.cols() || plant.B.rows() != plant.A.rows()) {
    throw InputError("plant", "A must be n x n and B n x m, got A " +
                                  shape(plant.A.rows(), plant.A.cols()) + " and B " +
                                  shape(plant.B.rows(), plant.B.cols()));
  }
  switch (gain.source) {
    case GainSpec::Source::kGiven:
      check_matrix(gain.L, plant.m(), plant.n(), "gain.L", "");
      check_magnitudes(plant, gain.L);
      return {gain.L, gain.source, std::nullopt};
    case GainSpec::Source::kLqr: {
      const std::string prefix = gain.defaulted ? "default LQR gain (Q = I, R = I): " : "";
      // A defaulted gain may come without its identity weights filled in.
      const Matrix Q =
          gain.defaulted && gain.Q.size() == 0 ? Matrix::Identity(plant.n(), plant.n()) : gain.Q;
      const Matrix R =
          gain.defaulted && gain.R.size() == 0 ? Matrix::Identity(plant.m(), plant.m()) : gain.R;
      check_lqr_inputs(plant, Q, R, prefix);
      DareResult solution = dare(plant.A, plant.B, Q, R);
      if (!solution.summary.converged()) {
        // The inputs pass every check for which a stabilizing solution exists, so what is
        // left is conditioning: say so rather than fail as if covop were broken.
        const Summary& summary = solution.summary;
        std::string why = summary.method_used + ": " + std::string(to_string(summary.termination)) +
                          " after " + std::to_string(summary.iterations) + " iterations";
        if (summary.relative_residual >= 0) {
          why += ", relative residual " + format_short(summary.relative_residual);
        }
        if (!summary.message.empty()) why += "; " + summary.message;
        throw InputError(gain.defaulted ? "gain" : "gain.lqr",
                         prefix + "the Riccati equation for the LQR gain could not be solved "
                                  "to tolerance (" + why +
                                  "): the problem is too ill-conditioned for an LQR design; "
                                  "rescale the plant or give gain.L");
      }
      Matrix L = solution.L;
      check_magnitudes(plant, L);
      return {std::move(L), gain.source, std::move(solution)};
    }
  }
  throw std::logic_error("resolve_gain: unknown gain source");
}

}  // namespace covop::design
