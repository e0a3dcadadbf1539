#pragma once
/** \file
 * \brief covop's error channels: InputError, Cancelled and the COVOP_DEMAND invariant check.
 *
 * covop's three error channels (after Drake):
 * - bad user input throws covop::InputError (a `std::invalid_argument`) that names the
 *   offending field (`"plant.B"`) and the rule it broke; the CLI maps it to exit code 2;
 * - broken internal invariants abort through COVOP_DEMAND (a bug, never user error);
 * - non-convergence of a solver is a status in its Summary, not an exception;
 * - a long run stopped on request (a cancel flag its caller set) throws covop::Cancelled.
 */
#include <stdexcept>
#include <string>

namespace covop {

/// A run stopped because its caller asked (SimulationConfig::cancel, SwitchSampling::cancel);
/// its partial results are discarded.
class Cancelled : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class InputError : public std::invalid_argument {
 public:
  /// `field` is the dotted path of the offending input ("plant.B", "loss.p", "DesignOptions.delta"; a front end may use its own names, the CLI its flags);
  /// `rule` says what was expected and what was found.
  InputError(std::string field, const std::string& rule);
  const std::string& field() const noexcept { return field_; }
  /// The rule alone, without the "field: " prefix that what() carries.
  const std::string& rule() const noexcept { return rule_; }

 private:
  std::string field_;
  std::string rule_;
};

namespace internal {
[[noreturn]] void demand_failed(const char* condition, const char* file, int line,
                                const char* function);
}  // namespace internal

}  // namespace covop

/// Checks an internal invariant; on failure prints where and aborts (exit via SIGABRT).
#define COVOP_DEMAND(condition)                                                        \
  do {                                                                                 \
    if (!(condition)) ::covop::internal::demand_failed(#condition, __FILE__, __LINE__, \
                                                       __func__);                      \
  } while (0)
