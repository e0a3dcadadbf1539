#include "covop/core/summary.hpp"

#include <cmath>
#include <cstdio>
#include <sstream>

namespace covop {

std::string_view to_string(Termination termination) {
  switch (termination) {
    case Termination::kNotRun: return "not_run";
    case Termination::kConverged: return "converged";
    case Termination::kMaxIterations: return "max_iterations";
    case Termination::kDiverged: return "diverged";
    case Termination::kNoSolution: return "no_solution";
    case Termination::kNumericalFailure: return "numerical_failure";
    case Termination::kInaccurate: return "inaccurate";
  }
  return "unknown";
}

namespace {

/// A sentinel (-1: not computed) or a non-finite value is never printed as a number.
std::string residual_text(double value, const char* format) {
  if (!(value >= 0) || !std::isfinite(value)) return "n/a (not computed)";
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, format, value);
  return buffer;
}

}  // namespace

std::string Summary::brief() const {
  std::string line = (method_used.empty() ? std::string("(none)") : method_used) + ": " +
                     std::string(to_string(termination));
  if (iterations >= 0)
    line += " after " + std::to_string(iterations) + " iteration" + (iterations == 1 ? "" : "s");
  line += ", relative residual " + residual_text(relative_residual, "%.3g");
  if (seconds >= 0 && std::isfinite(seconds)) line += ", " + residual_text(seconds, "%.3g") + " s";
  if (!converged() && !message.empty()) line += " (" + message + ")";
  return line;
}

std::string Summary::full() const {
  std::ostringstream out;
  out << "  method requested   " << (method_requested.empty() ? "-" : method_requested) << "\n"
      << "  method used        " << (method_used.empty() ? "-" : method_used) << "\n"
      << "  termination        " << to_string(termination) << "\n"
      << "  iterations         " << (iterations >= 0 ? std::to_string(iterations) : std::string("n/a (not run)")) << "\n";
  out << "  relative residual  " << residual_text(relative_residual, "%.3e") << "\n";
  out << "  seconds            " << residual_text(seconds, "%.6f") << "\n";
  if (operator_applications >= 0)
    out << "  operator products  " << operator_applications << "\n";
  if (stein_solves >= 0) out << "  Stein solves       " << stein_solves << "\n";
  if (!message.empty()) out << "  message            " << message << "\n";
  return out.str();
}

}  // namespace covop
