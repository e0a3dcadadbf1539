#include "covop/core/summary.hpp"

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
  }
  return "unknown";
}

std::string Summary::brief() const {
  char buffer[256];
  std::snprintf(buffer, sizeof buffer, "%s: %s after %d iteration%s, relative residual %.3g, %.3g s",
                method_used.empty() ? "(none)" : method_used.c_str(),
                std::string(to_string(termination)).c_str(), iterations,
                iterations == 1 ? "" : "s", relative_residual, seconds);
  std::string line = buffer;
  if (!converged() && !message.empty()) line += " (" + message + ")";
  return line;
}

std::string Summary::full() const {
  std::ostringstream out;
  out << "  method requested   " << (method_requested.empty() ? "-" : method_requested) << "\n"
      << "  method used        " << (method_used.empty() ? "-" : method_used) << "\n"
      << "  termination        " << to_string(termination) << "\n"
      << "  iterations         " << iterations << "\n";
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, "%.3e", relative_residual);
  out << "  relative residual  " << buffer << "\n";
  std::snprintf(buffer, sizeof buffer, "%.6f", seconds);
  out << "  seconds            " << buffer << "\n";
  if (!message.empty()) out << "  message            " << message << "\n";
  return out.str();
}

}  // namespace covop
