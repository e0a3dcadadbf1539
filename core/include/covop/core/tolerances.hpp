#pragma once
/** \file
 * \brief The core library's tolerances, floors and thresholds, each named with its reason.
 *
 * Every tolerance the core code compares against lives here, with what it guards and why it
 * has its size; machine epsilon is kEpsilon (`std::numeric_limits<double>::epsilon()`), also
 * used by the lyapunov and design libraries' tolerances.hpp. Values are part of the results:
 * changing one changes answers.
 */
#include <limits>

namespace covop {

/// Machine epsilon of double, 2^-52 (about 2.22e-16): the unit of every eps-based tolerance.
inline constexpr double kEpsilon = std::numeric_limits<double>::epsilon();

/// Headroom for eigenvalue round-off in PSD tests (and the symmetry test), \f$10^3 \epsilon\f$:
/// a symmetric eigensolve is backward stable with error of order \f$n\,\epsilon\,\|M\|_2\f$, and
/// \f$10^3 \epsilon\f$ covers \f$n\f$ up to \f$\approx 1000\f$, so a computed eigenvalue above
/// \f$-\mathtt{kPsdTolerance}\,\|M\|_2\f$ may well be an exact 0 (a rank-deficient covariance)
/// and is accepted.
inline constexpr double kPsdTolerance = 1e3 * kEpsilon;
/// PD test per dimension, \f$10 \epsilon\f$: every eigenvalue of a symmetric \f$M\f$ is computed
/// to within about \f$n\,\epsilon\,\|M\|_2\f$, so a computed smallest eigenvalue above
/// \f$10\,n\,\epsilon\,\|M\|_2\f$ is positive in \f$M\f$ itself, not a round-off artifact of a
/// singular \f$M\f$. It accepts condition numbers up to \f$1 / (10\,n\,\epsilon)\f$
/// (\f$2.2 \cdot 10^{14}\f$ for \f$n = 2\f$; SLICOT's Riccati solvers refuse \f$R\f$ only below
/// reciprocal condition \f$\epsilon\f$), where kPsdTolerance would stop at \f$4.5 \cdot 10^{12}\f$.
inline constexpr double kDefiniteTolerancePerDimension = 10 * kEpsilon;

/// Lower clamp of the simulator's Delta^2 (1e-200), where the scalar recursion would go below
/// 0 (a large Channel::epsilon): positive, and far below any meaningful step.
inline constexpr double kDeltaSquaredFloor = 1e-200;

/// Smallest positive scale divided by, or floored at, as a zero guard (1e-300): far above the
/// subnormals (from 4.9e-324) so its reciprocal stays finite, far below any real quantity.
inline constexpr double kTinyScale = 1e-300;

/// Relative slack (1e-12, about 4500 eps) for comparing a computed value against a computed
/// bound: within it the two are equal up to the round-off of computing either.
inline constexpr double kBoundRelativeSlack = 1e-12;

/// Default Channel::epsilon (1e-6): the paper's small constant in the step-size recursion,
/// which keeps Delta^2 away from 0 while adding next to nothing to it.
inline constexpr double kChannelEpsilon = 1e-6;

namespace internal {

/// Rank threshold of the PBH test, relative to max(1, ||[A, B / ||B||_2]||_2): 1e4 eps. The
/// SVD errs by about n eps ||M|| and an eigenvalue error delta lowers sigma_min by about
/// delta; 1e4 eps leaves headroom for both at the sizes covop handles. B is normalized first,
/// so A's scale is meaningful (it places the eigenvalues relative to the unit circle), B's not.
inline constexpr double kPbhRankTolerance = 1e4 * kEpsilon;
/// Eigenvalues with |lambda| >= 1 - kMarginalMargin (1e-10) are the ones the PBH tests check:
/// a computed |lambda| = 1 - 1e-12 may well be an exact 1.
inline constexpr double kMarginalMargin = 1e-10;

/// A loss chain's transition rows and initial law (and a tilt's start law) sum to 1 within
/// 1e-12: the rounding of a spec's decimal entries, far below any intended deviation.
inline constexpr double kProbabilitySumTolerance = 1e-12;
/// A chain's marginals count as stationary (constant in time) within 1e-12 relative of the
/// largest: a bias far below any Monte Carlo error.
inline constexpr double kStationaryMarginalTolerance = 1e-12;
/// A weighted estimate is degenerate when its effective sample size is below this fraction
/// (1e-3) of its paths: a handful of paths in a thousand then carry the estimate.
inline constexpr double kDegenerateSampleFraction = 1e-3;

}  // namespace internal

}  // namespace covop
