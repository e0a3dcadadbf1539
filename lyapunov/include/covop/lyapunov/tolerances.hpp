#pragma once
/** \file
 * \brief The lyapunov library's tolerances, floors and thresholds, each named with its reason.
 *
 * Every tolerance the lyapunov code compares against lives here, with what it guards and why
 * it has its size: the defaults of the public options, the public kSteinTolerance, and in
 * `internal` those only the library's own solvers use. Epsilon-based ones are counted in
 * covop::kEpsilon (core's tolerances.hpp). Values are part of the results: changing one
 * changes answers.
 */
#include "covop/core/tolerances.hpp"

namespace covop::lyapunov {

/// solve_stein() calls a solve converged only if relative_residual <= this. 1e-12 =
/// 4500 eps: backward-stable solves land at ~1e-16..1e-14 for n <= 100; a residual
/// above it means resonance or non-normality the first solve did not absorb.
inline constexpr double kSteinTolerance = 1e-12;

/// Default stopping tolerance of the splitting and Krylov steady-state solves on the relative
/// residual, 1e-14 (~45 eps): the residual of an exactly rounded P is itself about
/// sqrt(n) eps ||A||_2^2, so much tighter targets are not reliably reachable.
inline constexpr double kIterativeSolveTolerance = 1e-14;

/// Default Arnoldi convergence tolerance (Spectra's relative Ritz residual), 1e-12: it gives
/// rho to ~1e-12 relative for a well-separated Perron root.
inline constexpr double kArnoldiTolerance = 1e-12;

/// Spectra's relative Ritz tolerance for a pencil's eigenvalues, 1e-10: every candidate is
/// polished on rho itself afterwards (to |rho - 1| <= 1e-10), so it only has to separate the
/// eigenvalues, not resolve them to round-off.
inline constexpr double kPencilRitzTolerance = 1e-10;

/// Default bracket width in p at which the critical root refinement stops, 1e-14: about a
/// hundred rounding units of a p of order 1, near the round-off of p itself.
inline constexpr double kRootBracketWidth = 1e-14;

/// Default bracket width in p (or q) at which the Markov region's root search stops, 1e-12:
/// two decades below the 1e-10 to which the boundary is asked.
inline constexpr double kRegionBoundaryWidth = 1e-12;
/// Default certification level of a Markov region boundary point, |rho - 1| <= 1e-9 proved by
/// a Collatz-Wielandt bracket: one the matrix-free runs' brackets reach (their Arnoldi
/// tolerances are chosen for it), a decade above the 1e-10 the boundary is asked to.
inline constexpr double kRegionCertifyResidual = 1e-9;

namespace internal {

/// A converged steady-state solve (Bernoulli or Markov) whose backward error is above this is
/// an estimate (Termination::kInaccurate): 1e-12 = 4500 eps, far above the round-off of a
/// backward-stable solve, far below any error worth reporting as an answer.
inline constexpr double kConvergedBackwardError = 1e-12;
/// Candidate solves whose componentwise backward errors are both below this are tied on it
/// (1e-12 = 4500 eps, the normwise bar too); ties go to the Schur-based solvers.
inline constexpr double kComponentwiseTie = kConvergedBackwardError;
/// Below this reciprocal condition estimate (1e-8) a dense solve's forward error may exceed
/// eps / rcond ~ 1e-8 relative even where its residual is tiny (the residual does not see the
/// error along nearly singular directions), so the steady-state solvers prefer, or cross-check
/// it with, their Schur-based methods.
inline constexpr double kDenseReliableRcond = 1e-8;
/// An iterative solve whose residual stops falling (at its round-off floor, far from normal G)
/// is handed to the caller's backward-error judgement when the residual is within 1e-8 of the
/// answer's scale; above it, it is a failure.
inline constexpr double kFloorAcceptance = 1e-8;

/// A jump-system steady state whose relative residual ||Q - J(Q) - forcing|| / ||Q|| is above
/// 1e-12 (4500 eps) is an estimate: far above the round-off of a dense or GMRES solve, the
/// level of the Bernoulli solvers' kConvergedBackwardError.
inline constexpr double kSteadyStateResidual = 1e-12;
/// Restarted GMRES on the jump system's (I - J) x = b stops at relative residual 1e-13, a
/// decade below the kSteadyStateResidual its answer is then judged by.
inline constexpr double kJumpGmresTolerance = 1e-13;
/// A fourth-moment growth rate rho within 1e-9 of 1 is "undetermined": there the eigensolve
/// does not decide the sign of rho - 1.
inline constexpr double kFourthMomentUndecided = 1e-9;
/// A mode chain is i.i.d. when its transition rows differ by at most 1e-15 (about 4.5 eps):
/// equal rows up to the rounding of probabilities of order 1.
inline constexpr double kIidTransitionTolerance = 1e-15;
/// The value tilt's matrices get 1e-6 of their mean diagonal added on the diagonal: positive
/// definite, so no mode's proposal weight vanishes, while the tilt changes by a part in 10^6.
inline constexpr double kTiltValueFloor = 1e-6;
/// The value tilt's power iteration stops once the mean change of its normalized Z between
/// sweeps is below 1e-12 (4500 eps): Z to about twelve digits, more than a tilt needs.
inline constexpr double kTiltPowerTolerance = 1e-12;
/// markov_tail_index probes f(kappa) at kappa = 1e-6 to tell whether f decreases at 0 (f(0) is
/// exactly 0, so a probe that close samples the slope's sign); also the bracket's lower end.
inline constexpr double kMarkovTailIndexKappa = 1e-6;
/// The Markov tail index is bisected to a relative bracket width of 1e-13 (about 450 eps).
inline constexpr double kMarkovTailIndexWidth = 1e-13;
/// The scalar loop's exact tail index, the root of the convex phi(k), is bisected to a
/// relative bracket width of 1e-15 (about 4.5 eps): round-off of the root itself.
inline constexpr double kScalarTailIndexWidth = 1e-15;

/// An Arnoldi eigenpair counts as accurate when ||T v - lambda v|| <= 1e-8 |lambda| ||v||:
/// four decades above the requested kArnoldiTolerance, so only a run gone wrong fails it.
inline constexpr double kEigenpairResidual = 1e-8;
/// Ritz values within 1e-10 (relative) of the top modulus count as of top modulus: a complex
/// pair of the Perron root's modulus, to rounding, may be listed before the real root.
inline constexpr double kTopModulusTie = 1e-10;
/// The top eigenvalue counts as the real Perron root (whose real eigenvector certifies a
/// bracket or gives derivatives) when |Im lambda| <= 1e-10 |lambda|.
inline constexpr double kRealPerronRoot = 1e-10;
/// The power-bracket fallback stops once its Collatz-Wielandt bracket's relative width is
/// 1e-13 (about 450 eps) or less.
inline constexpr double kPowerBracketWidth = 1e-13;
/// A power bracket of relative width below 1e-8 is a converged answer (else the run reports
/// max_iterations): rho known to eight digits, the accuracy kEigenpairResidual asks of Arnoldi.
inline constexpr double kPowerBracketConverged = 1e-8;

/// A root c counts as a boundary point when |rho(c) - 1| is at most this (rho itself is
/// computed to ~1e-14 on well-scaled problems; 1e-10 leaves room for operators whose
/// entries span many orders of magnitude).
inline constexpr double kRootResidual = 1e-10;
/// Root polishing stops once |rho - 1| <= kRootResidual * 1e-3 (1e-13), well below
/// kRootResidual: |rho - 1| <= 1e-10 alone leaves p uncertain by 1e-10 / |d rho / dp|,
/// about 1e-9 relative for a slope of 0.1.
inline constexpr double kRootPolishResidual = kRootResidual * 1e-3;
/// Candidate roots in [0, 1] within 1e-14 of the previous point are that point (about a
/// hundred rounding units of 1): no stretch between them to judge.
inline constexpr double kRootSeparation = 1e-14;
/// Sorted candidate roots within 1e-13 of each other are one root (a double root is listed
/// twice, split by rounding).
inline constexpr double kDuplicateRoot = 1e-13;
/// A pencil or Ritz eigenvalue counts as real when its imaginary part is below 1e-7
/// relative to its modulus (QZ and Arnoldi split a real double root's two copies about
/// sqrt(eps) ~ 1.5e-8 apart in the complex plane).
inline constexpr double kRealRoot = 1e-7;
/// An eigenvalue alpha / beta of an affine family's QZ pencil counts as real when
/// |Im alpha| <= 1e-9 max(1, |alpha|), tested on alpha before the division by beta.
inline constexpr double kRealAffineRoot = 1e-9;
/// A pencil eigenvector X (a symmetric matrix) counts as indefinite when lambda_min(X) <
/// -1e-6 max |lambda(X)| (sign chosen by the trace): far beyond a Ritz vector's error for
/// a PSD Perron vector. At a root t of the pencil 1 is an eigenvalue of the positive map
/// L(t); when rho(L(t)) = 1 its eigenvector is the Perron vector, which is PSD, so a root
/// with an isolated, clearly indefinite eigenvector is no crossing of rho = 1.
inline constexpr double kIndefinite = 1e-6;
/// An eigenvalue counts as isolated (simple) when no other is within 1e-6 relative distance:
/// only an isolated eigenvalue's vector is judged or differentiated (a multiple one's are
/// arbitrary combinations).
inline constexpr double kIsolatedEigenvalue = 1e-6;

/// A Stein equation is singular when some |1 - s lambda_i lambda_j| <= 1e3 eps
/// max(1, s |lambda_i lambda_j|): within the eigenvalues' round-off of resonance (the 1e3 eps
/// headroom of kPsdTolerance).
inline constexpr double kSteinSingularMargin = 1e3 * kEpsilon;
/// Pivots of a Stein block-pair system spanning more than this ratio (1e-8) mark it as near
/// resonance (s lambda_i lambda_j within ~1e-8 of 1 relative to its other entries): its
/// solves get one step of iterative refinement.
inline constexpr double kRefinePivotRatio = 1e-8;

/// Arnoldi tolerance of the Markov region's matrix-free grid and bisection runs, 1e-13: the
/// certification bracket's width is about the eigen-residual over the smallest eigenvalue of
/// the Perron blocks, and certification needs it below 2e-9.
inline constexpr double kWarmArnoldiTolerance = 1e-13;
/// Arnoldi tolerance of the Markov region's reference and certification runs, 1e-14, a decade
/// below kWarmArnoldiTolerance for the same reason.
inline constexpr double kReferenceArnoldiTolerance = 1e-14;
/// Shift-and-invert on the Markov region's dense matrices shifts 1e-3 (relative) above the
/// neighbour's Perron root: above it, so the Perron root is the nearest eigenvalue, and close,
/// so the iteration converges in a few steps.
inline constexpr double kInverseIterationShift = 1e-3;
/// That iteration stops when both eigen-residuals are at round-off relative to ||M||_inf:
/// 1e-14, about 45 eps, for these small dense matrices.
inline constexpr double kInverseIterationResidual = 1e-14;
/// Unit left and right vectors with |u^T v| at or below 1e-12 are nearly orthogonal: the
/// two-sided Rayleigh quotient divides by it and is no longer meaningful.
inline constexpr double kTwoSidedOverlap = 1e-12;

}  // namespace internal

}  // namespace covop::lyapunov
