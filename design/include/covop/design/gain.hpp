#pragma once
/** \file
 * \brief Resolving a spec's gain: given gains checked, LQR gains computed from the DARE.
 *
 * Resolving a spec's gain (docs/theory.md §3: core describes it, design/ computes LQR gains).
 */
#include <optional>

#include "covop/core/model.hpp"
#include "covop/design/dare.hpp"

namespace covop::design {

struct ResolvedGain {
  Matrix L;                       ///< m x n, \f$u = -L x\f$
  GainSpec::Source source;        ///< given | lqr
  std::optional<DareResult> lqr;  ///< the DARE solution when source == lqr
};

/// Given gains are shape-checked against the plant (InputError on "gain.L").
/// LQR gains check, with InputError naming the field: gain.lqr.R symmetric positive
/// definite; gain.lqr.Q symmetric PSD and \f$(Q, A)\f$ detectable; \f$(A, B)\f$ stabilizable
/// (field "plant"). A DARE that fails to converge throws std::runtime_error (internal).
ResolvedGain resolve_gain(const Plant& plant, const GainSpec& gain);

}  // namespace covop::design
