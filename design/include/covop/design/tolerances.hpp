#pragma once
/** \file
 * \brief The design library's tolerances, floors and thresholds, each named with its reason.
 *
 * Every tolerance the design code compares against lives here, with what it guards and why
 * it has its size: the defaults of the public options and arguments, the public constants
 * of identification, the NLopt and Ceres stopping tolerances the designs and fits set, and
 * in `internal` those only the library's own code uses. Epsilon-based ones are counted in
 * covop::kEpsilon (core's tolerances.hpp). Values are part of the results: changing one
 * changes answers.
 */
#include "covop/core/tolerances.hpp"

namespace covop::design {

/// Default DareOptions::tolerance on ||H_{k+1} - H_k||_F / ||H_{k+1}||_F, 1e2 eps: doubling
/// converges quadratically, so the last step lands at round-off level.
inline constexpr double kDareTolerance = 1e2 * kEpsilon;
/// Default IntermittentLqOptions::tolerance on ||S_{k+1} - S_k||_F / ||S_{k+1}||_F, 1e3 eps:
/// policy iteration converges quadratically, so the last step lands near round-off.
inline constexpr double kRiccatiTolerance = 1e3 * kEpsilon;
/// Default relative width of the modified Riccati p_c bisection, 1e-4: probes near p_c need
/// many value-iteration steps (the iteration slows like 1 / (p_c - p)).
inline constexpr double kRiccatiBracketWidth = 1e-4;
/// Default relative width of the estimator's critical arrival (MARE) bracket, 1e-6.
inline constexpr double kArrivalBracketWidth = 1e-6;
/// Default absolute tolerance of markov_region_area's adaptive Simpson quadrature, 1e-7 (the
/// area lies in [0, 1]): the reported area; optimisers use a coarser one.
inline constexpr double kRegionAreaTolerance = 1e-7;

/// Default NLopt relative step tolerance (OptimizationOptions and DesignOptions), 1e-10:
/// gains to about ten digits, far below any difference a design reports.
inline constexpr double kNloptXtolRel = 1e-10;
/// Default NLopt relative objective tolerance, 1e-14 (~45 eps): in effect off, so the step
/// tolerance or the budget ends a run.
inline constexpr double kNloptFtolRel = 1e-14;
/// Default NLopt constraint tolerance, also the feasibility re-check's: c_i(x) <= 1e-10.
inline constexpr double kNloptConstraintTolerance = 1e-10;
/// Default step of finite_difference_gradient, relative to max(1, |x_i|): 1e-6, near
/// eps^(1/3) ~ 6e-6, balancing the O(h^2) truncation and O(eps / h) rounding of central
/// differences.
inline constexpr double kFiniteDifferenceStep = 1e-6;

/// A column-pivoted R_jj at or below this fraction of R_00 (unit-norm columns) means Z is
/// rank deficient: 1e6 eps leaves room for the rounding of a 17-digit log and of K-fold
/// sums while still catching an exact u = -L x on every row (which lands near 1e-16).
inline constexpr double kRankTolerance = 1e6 * kEpsilon;
/// Central-difference step of the delta method, relative to max(|theta_j|, SE_j), 1e-5:
/// ~ eps^{1/3}, balancing the O(step^2) truncation and O(eps / step) rounding.
inline constexpr double kDeltaStep = 1e-5;
/// Weight of the ALS ridge (see subspace.hpp), 1e-6: small enough to move the fit of the
/// autocovariances by ~1e-6 of their size.
inline constexpr double kAlsRidge = 1e-6;
/// Ceres' ALS solve that stops at max_iterations counts as converged when its relative
/// misfit is within 1e-6 (relative and absolute) of the unconstrained least-squares
/// misfit, a lower bound: Levenberg-Marquardt on Cholesky factors approaches a
/// rank-deficient W only linearly, while the fit itself is then already optimal.
inline constexpr double kAlsBoundTolerance = 1e-6;
/// Smallest eigenvalue of the identified V, relative to ||Chat_0||_F (see subspace.hpp):
/// 1e-9, positive definite while far below any identified noise level.
inline constexpr double kAlsVFloor = 1e-9;
/// A singular value of the ALS map at or below this fraction (1e-8) of the largest is zero.
inline constexpr double kAlsRankTolerance = 1e-8;

namespace internal {

/// Newton refinement of a DARE continues past its first step only while the relative
/// residual is above 1e3 eps: random systems up to n = 30 land at most at 2e-14 after one
/// step, so they take exactly one; 1e3 eps is still far below any tolerance a caller checks.
inline constexpr double kNewtonTarget = 1e3 * kEpsilon;

/// Unstable eigenvalues whose moduli agree to 1e-9 (relative) form one equiblock: equal up
/// to the eigensolver's rounding, distinct beyond it.
inline constexpr double kEquiblockTolerance = 1e-9;
/// An equiblock's C V_I has full column rank when its smallest singular value exceeds
/// 1e-10 max(1, largest): rank deficient up to rounding below that.
inline constexpr double kEquiblockRankTolerance = 1e-10;
/// markov_region_area's tolerance inside the optimiser, 1e-5: coarser than the reported
/// kRegionAreaTolerance (the winner's area is recomputed), ~4x fewer p_bar evaluations.
inline constexpr double kOptimisationAreaTolerance = 1e-5;

/// Unit-norm left and right Perron vectors with |U . V| at or below 1e-10: a (nearly)
/// defective Perron root, where the derivative of rho does not exist.
inline constexpr double kDefectiveOverlap = 1e-10;
/// The Perron pair at a certified critical t must have |rho - 1| <= 1e-6, else it is not the
/// crossing's pair and gives no gradient.
inline constexpr double kPerronAtCritical = 1e-6;
/// |d rho / dt| at or below 1e-12: rho flat in t at the crossing, so d t* / dL does not exist.
inline constexpr double kFlatCriticalDerivative = 1e-12;

/// Growth-fit standard errors are floored at 1e-12 |m_k| (an exact estimator reports 0):
/// finite weights, far below any Monte Carlo error.
inline constexpr double kStandardErrorFloor = 1e-12;
/// The growth fit's 2 x 2 profile system is singular when |det| <= 1e-14 a11 a22 (~45 eps
/// of cancellation): then only the asymptote is fitted.
inline constexpr double kSingularProfile = 1e-14;
/// Golden-section search of the growth profile stops at a bracket of 1e-13 in log rho: near
/// its round-off, Ceres polishes from there.
inline constexpr double kGoldenSectionWidth = 1e-13;
/// Ceres' function tolerance of the growth fit, 1e-14: tight, so that Levenberg-Marquardt
/// follows the long, narrow valley to its floor instead of stopping short.
inline constexpr double kGrowthFunctionTolerance = 1e-14;
/// Ceres' parameter tolerance of the growth fit, 1e-14, for the same reason.
inline constexpr double kGrowthParameterTolerance = 1e-14;
/// Ceres' gradient tolerance of the growth fit, 1e-16: below round-off, in effect off.
inline constexpr double kGrowthGradientTolerance = 1e-16;
/// The growth fit restarts Ceres while a restart still lowers the cost by more than 1e-12
/// relative (4500 eps): beyond that the change is rounding.
inline constexpr double kRestartImprovement = 1e-12;
/// A direction of the scaled growth-fit Jacobian with singular value at or below 1e-10 of
/// the largest is not identified.
inline constexpr double kIdentifiedSingularValue = 1e-10;
/// A growth-fit parameter with weight above 1e-6 on an unidentified direction gets an
/// infinite standard error.
inline constexpr double kUnidentifiedWeight = 1e-6;

/// Log rows are equally spaced in time when each time is within 1e-6 spacings of
/// t0 + r spacing: room for the rounding of printed times, far below a missing row.
inline constexpr double kTimeSpacingTolerance = 1e-6;
/// Ceres' function tolerance of identify's transition fit (Theta), 1e-13: the step after the
/// Gauss-Newton one changes the cost by ~1e-15 relative, and 1e-13 stops there (identify.cpp).
inline constexpr double kIdentifyFunctionTolerance = 1e-13;
/// Ceres' gradient tolerance of the transition fit, 1e-15: at round-off, so the function
/// tolerance decides the stop.
inline constexpr double kIdentifyGradientTolerance = 1e-15;
/// Ceres' parameter tolerance of the transition fit, 1e-15, for the same reason.
inline constexpr double kIdentifyParameterTolerance = 1e-15;
/// An exact state feedback leaves a residual sum of squares at round-off, 1e-20 ||U||^2
/// (1e-10 relative in norm): it carries no evidence about a gain lag.
inline constexpr double kExactFeedbackResidual = 1e-20;

/// Relative width of the separated LQG's critical brackets (actuator and estimator): the
/// estimator's default, kArrivalBracketWidth (1e-6).
inline constexpr double kLqgCriticalWidth = kArrivalBracketWidth;

/// NLopt's relative step tolerance of the output-feedback design, 1e-8: Subplex and COBYLA
/// on the cost, whose evaluations are costly; eight digits of (L, K) suffice.
inline constexpr double kOutputFeedbackXtolRel = 1e-8;
/// NLopt's relative cost tolerance of the output-feedback design, 1e-12.
inline constexpr double kOutputFeedbackFtolRel = 1e-12;
/// COBYLA's tolerance on t*(L, K) >= p_required, 1e-9; a pair meets the requirement to the
/// same tolerance.
inline constexpr double kOutputFeedbackConstraintTolerance = 1e-9;
/// NLopt's relative tolerance on rho while moving a start to a mean-square stable pair,
/// 1e-8: only a stable start is wanted, not the minimum of rho.
inline constexpr double kStabiliseFtolRel = 1e-8;

/// The identified predictor's residuals are used after a burn-in where Abar^k has decayed to
/// 1e-8: the start-up transient is then below the noise.
inline constexpr double kBurnInDecay = 1e-8;
/// First ALS start: W's negative eigenvalues clipped to ~0, i.e. to 1e-6 of
/// max(||W_0||, ||Chat_0||_F / ||C||^2), so that its Cholesky factor exists.
inline constexpr double kAlsStartWFloor = 1e-6;
/// ALS starts: V's eigenvalues clipped to 1e-3 ||Chat_0||_F, well inside the PD cone.
inline constexpr double kAlsStartVFloor = 1e-3;
/// Ceres' function tolerance of the ALS fit, 1e-10.
inline constexpr double kAlsFunctionTolerance = 1e-10;
/// Ceres' gradient tolerance of the ALS fit, 1e-14.
inline constexpr double kAlsGradientTolerance = 1e-14;
/// Ceres' parameter tolerance of the ALS fit, 1e-12.
inline constexpr double kAlsParameterTolerance = 1e-12;

/// A gain is usable when rho(A - BL) exceeds 1 - margin by at most 1e-10 (the rounding of a
/// computed rho, the size of kNloptConstraintTolerance) ...
inline constexpr double kUsableRhoViolation = 1e-10;
/// ... and J(L) exceeds the cost bound by at most 1e-9 of it (the cost comes from a Stein
/// solve, a decade less accurate than rho).
inline constexpr double kUsableCostViolation = 1e-9;
/// The barrier divides the rho violation by max(margin, 1e-12): a zero margin stays finite.
inline constexpr double kMarginFloor = 1e-12;
/// A start has reached the tolerance limit when its value is within 1e-10 (relative) of it:
/// no start can do better beyond rounding, so the remaining starts are not run.
inline constexpr double kLimitReachedSlack = 1e-10;
/// Two starts' final values within 1e-12 max(1, |best|) (4500 eps) are tied up to rounding;
/// the one that moved least from its start wins.
inline constexpr double kObjectiveTie = 1e-12;
/// A constraint (margin or cost bound) is reported active at the winner when within 1e-6
/// (relative) of its bound: the accuracy of an NLopt stop, not of the rounding.
inline constexpr double kActiveConstraint = 1e-6;

}  // namespace internal

}  // namespace covop::design
