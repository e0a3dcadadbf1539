#pragma once
// Named test tolerances: multiples of machine epsilon with the reason.
#include <limits>

namespace covop::testing {

inline constexpr double kEps = std::numeric_limits<double>::epsilon();
/// Backward-stable dense solves of size n <= 80: residual ~ n * eps * cond-free scale.
inline constexpr double kSolverResidual = 1e3 * kEps;
/// Comparing two independently computed solutions of a well-conditioned equation.
inline constexpr double kAgreement = 1e-10;
/// A dense nonsymmetric eigensolve of a small matrix: ~1e2 eps relative.
inline constexpr double kSmallEigenvalue = 1e2 * kEps;
/// Reference values quoted with 12 significant digits (the examples' public references).
inline constexpr double kQuoted12Digits = 5e-12;
/// Reference values quoted with 4 significant digits.
inline constexpr double kQuoted4Digits = 5e-5;

// ---- Round-off: closed forms against the library's few-flop evaluations -----------------
/// A closed form of O(1) numbers against the library's own few-flop evaluation: a few roundings, ~4.5 eps.
inline constexpr double kFewRoundings = 1e-15;
/// A probability vector or a transition-matrix row summed: a few roundings of numbers in [0, 1].
inline constexpr double kDistributionSum = 1e-15;
/// A matrix the library rebuilds from the same operands (A - BL, A itself): a rounding per entry, relative.
inline constexpr double kRebuiltMatrix = 1e-15;
/// A discretized double integrator against its closed form (exp of a nilpotent matrix is a finite sum).
inline constexpr double kDiscretizedClosedForm = 1e-15;
/// A closed form or a second small dense eigen/SVD solve against the library's small dense solve: ~45 eps.
inline constexpr double kSmallSolveClosedForm = 1e-14;
/// A structured pair (triangular Jordan blocks, A = 0) whose spectral radius has a closed form at any n.
inline constexpr double kStructuredClosedForm = 1e-14;
/// SIMD congruence kernels against the portable loop and the closed form: the same sums reordered, ~45 eps.
inline constexpr double kReorderedSums = 1e-14;
/// A closed form near 2 whose denominator is a difference of computed norms (1 - 0.56): ~450 eps.
inline constexpr double kCancellingClosedForm = 1e-13;
/// A low-rank (Woodbury) factorization multiplied out against the dense weighted sum: ~450 eps relative.
inline constexpr double kLowRankRebuild = 1e-13;
/// Every loss path's conditional covariance averaged against the mode-coupled recursion: ~450 eps relative.
inline constexpr double kPathEnumeration = 1e-13;
/// A growth rate near 3.4 in closed form or from a 2x2 eigensolve: ~100 eps relative.
inline constexpr double kGrowthRateClosedForm = 1e-13;

// ---- Two computations of the same quantity -----------------------------------------------
/// One loop as two models (a jump system and the operator it reduces to), solved by different code: ~5e3 eps.
inline constexpr double kEquivalentModels = 1e-12;
/// A number recomputed from a written result (17-digit JSON round trip) by the same functions: ~5e3 eps.
inline constexpr double kRecomputed = 1e-12;
/// Two exact recursions, or an exact enumeration, for the same moment sequence: ~5e3 eps relative.
inline constexpr double kTwoRecursions = 1e-12;
/// Two algorithms (pencil-Krylov, bisection) for the same p* of a well-conditioned 2x2 loop, each polished.
inline constexpr double kTwoCriticalAlgorithms = 1e-12;
/// A scalar loop's spectral radius, moment or gain in closed form against the general solver: ~5e3 eps.
inline constexpr double kScalarClosedForm = 1e-12;
/// A p* or interval end (a polished root of rho = 1) against its closed form: ~5e3 eps.
inline constexpr double kCriticalClosedForm = 1e-12;
/// The cart-pole's 4x4 eigenvalues (a double eigenvalue 1 among them) against their closed form.
inline constexpr double kCartPoleEigenvalues = 1e-12;
/// A Jordan-block loop's spectral radius 0.99^2 (a defective eigenvalue, but J is already triangular).
inline constexpr double kJordanClosedForm = 1e-12;
/// The i.i.d. modes collapsed into one operator (Woodbury, Arnoldi) against the dense solve, random loop.
inline constexpr double kCollapsedOperator = 1e-11;
/// Two solvers of the same LQ cost (Riccati iteration, jump or Markov steady state): their stopping error.
inline constexpr double kCostAcrossSolvers = 1e-9;
/// The same modes on the same augmented state, two builds: rho and E[z z^T] agree to the estimator's size.
inline constexpr double kAugmentedStateAgreement = 1e-9;
/// Sandwich standard errors with an identity correlation against the independent ones: the same fit.
inline constexpr double kSandwichIdentity = 1e-9;

// ---- Reference values quoted in the docs and examples ------------------------------------
/// Reference values quoted to 12 significant digits, through the CLI's JSON or an iterative solver: 2x the quote.
inline constexpr double kQuoted12DigitsSlack = 1e-11;
/// Reference values quoted to 12 significant digits, from an iterative solver or Arnoldi: 20x the quote.
inline constexpr double kQuotedIterative = 1e-10;
/// A value near 3.3 quoted to 11 decimals: half a unit in the last quoted place.
inline constexpr double kQuoted11Decimals = 5e-11;
/// The pendulum's LQ cost 10.504579508143 (12 decimals) from an iterative steady state, absolute.
inline constexpr double kQuotedLqCostAbsolute = 1e-10;
/// The pendulum's LQ cost 10.504579508143 (14 significant digits) from the optimiser, relative.
inline constexpr double kQuotedLqCostRelative = 1e-11;
/// A steady E x^2 ~ 95 quoted to 12 significant digits (10 decimals), from an iterative solve.
inline constexpr double kQuotedSteadyState = 1e-8;
/// A value quoted to 5 decimals in the docs: one unit in the last place.
inline constexpr double kQuoted5Decimals = 1e-5;
/// A value printed with 4 decimals (verify's CSV) against a 4-decimal quote: one unit in the last place.
inline constexpr double kQuoted4Decimals = 1e-4;
/// A value quoted to 3 decimals (0.969): half a unit in the last quoted place.
inline constexpr double kQuoted3Decimals = 5e-4;

// ---- Residuals and roots -----------------------------------------------------------------
/// A reported p* is polished on rho until |rho(T_p*) - 1| <= 1e-10 (the library's root residual).
inline constexpr double kCriticalRootResidual = 1e-10;
/// A reported crossing, polished to |rho - 1| <= 1e-10, re-measured by another eigensolver: 1e-9.
inline constexpr double kCrossingRoot = 1e-9;
/// Krylov's crossings against the dense pencil's generalized eigenvalues (an ill-conditioned pencil).
inline constexpr double kPencilRoots = 1e-9;
/// A p* and interval ends constructed to be 0.2 and 0.8, found by the pencil-Krylov polish.
inline constexpr double kConstructedCritical = 1e-10;
/// A random matrix built with a given spectral radius, re-measured by a dense nonsymmetric eigensolve.
inline constexpr double kConstructedRadius = 1e-10;
/// p* of A = diag(1e8, 1e-8) is 1 / rho(A)^2 up to the other Kronecker terms: ~1e-6 relative.
inline constexpr double kTinyCriticalRelative = 1e-6;
/// A jump p* against a 60-step bisection of the dense radius (bracket ~1e-18): the jump polish's error.
inline constexpr double kBisectionReference = 1e-9;
/// The bracket a bisection reports contains the exact threshold, up to rounding of its 1 - x ends.
inline constexpr double kBisectionBracket = 1e-12;
/// A MARE bisection's end: probes within ~1e-5 of the threshold stay undecided within their budget.
inline constexpr double kUndecidedProbes = 1e-5;
/// A controller bracket whose probes within ~1e-4 of p_c stay undecided (slow value iteration).
inline constexpr double kUndecidedProbesSlow = 1e-3;
/// The relative width a Riccati critical-probability bisection is asked for.
inline constexpr double kRequestedBracketWidth = 1e-3;
/// The MARE iteration at a bracket's converging end stops at a fixed point: relative residual <= 1e-10.
inline constexpr double kMareFixedPointResidual = 1e-10;
/// The splitting iteration stops at a 1e-14 residual: 1e-12 covers its iteration error, relative.
inline constexpr double kSplittingIteration = 1e-12;
/// The i.i.d. (Woodbury) jump steady state's relative residual: a direct solve, ~5e3 eps.
inline constexpr double kWoodburyResidual = 1e-12;
/// The Arnoldi bounds enclose the dense spectral radius, up to ~5e3 eps relative round-off in either.
inline constexpr double kArnoldiEnclosure = 1e-12;
/// A Perron pair's eigen-equation residual ||J V - rho V|| on unit-norm eigenvectors: an iterative solve's level.
inline constexpr double kPerronResidual = 1e-10;
/// A Perron eigenvector is PSD up to the eigensolver's error: smallest eigenvalue >= -1e-10.
inline constexpr double kPerronPsd = 1e-10;
/// An adjoint jump solve's residual, relative to the solution's norm.
inline constexpr double kAdjointSolveResidual = 1e-10;
/// The scalar tilt's eigen-equation at its 2x2 Perron root: ~5e3 eps on entries near 10.
inline constexpr double kTiltEigenResidual = 1e-12;
/// The tail-index equation p a^k + (1 - p) c^k = 1 evaluated at the root found: a few thousand eps.
inline constexpr double kRootEquationResidual = 1e-12;
/// The tail index at p* (quoted to 14 digits) is 2: the root finder's tolerance in kappa.
inline constexpr double kTailIndexAtCritical = 1e-9;
/// An ill-conditioned steady state converges to a relative residual of 1e-8, or says it did not.
inline constexpr double kIllConditionedResidual = 1e-8;
/// An entry of an ill-conditioned generalized Lyapunov solve that solves a decoupled scalar equation.
inline constexpr double kIllConditionedEntry = 1e-9;
/// A Schur-based solve of a system of reciprocal condition ~1e-19: measured 1.3e-8 relative error.
inline constexpr double kIllConditionedSchur = 1e-6;
/// A rank-deficient non-normal steady state: measured errors 9e-9 (dense), below 1e-12 (Schur).
inline constexpr double kNonNormalRankDeficient = 1e-7;
/// A Markov steady state of reciprocal condition ~1e-19 judged by its backward error: measured 5.5e-7.
inline constexpr double kIllConditionedMarkov = 1e-5;
/// A Stein solve near resonance: its forward error bound cond * eps ~ 1.1e-6, with headroom.
inline constexpr double kNearResonance = 1e-5;

// ---- Iterations, transients and Monte Carlo floors ---------------------------------------
/// The theory's final value after a finite horizon against the steady state: geometric decay and solves.
inline constexpr double kTransientConverged = 1e-9;
/// The exact jump transient after 400 steps against the jump steady state, relative.
inline constexpr double kJumpTransientConverged = 1e-8;
/// A scalar (modified) Riccati quantity against the closed-form root of its quadratic: iteration error.
inline constexpr double kScalarRiccatiClosedForm = 1e-9;
/// Scalar LQG cost bounds, combining several iterated quantities, against their closed forms.
inline constexpr double kLqgCostBoundsClosedForm = 1e-8;
/// A floor under a Monte Carlo band for estimators whose standard error can be 0: round-off, relative.
inline constexpr double kExactEstimatorFloor = 1e-12;
/// The simulator's u_k against -L x_k recomputed here: the same dot product on states of order 1-100.
inline constexpr double kRecomputedControl = 1e-12;
/// A fourth-moment growth rate from its iterative solver against a closed form or the scalar path.
inline constexpr double kFourthMomentIterative = 1e-9;
/// A fourth-moment growth rate against the dense eigensolve of the symmetric fourth-power operator.
inline constexpr double kFourthMomentDense = 1e-8;
/// The value tilt's power-iterated rho against the Markov operator's spectral radius, relative.
inline constexpr double kValueTilt = 1e-9;
/// The tilt's floor 1e-6 (trace / n) I perturbs its eigen-equation by about that much: 1e-5 relative.
inline constexpr double kTiltFloorPerturbation = 1e-5;
/// Time constants -1 / ln(rho) in steps, from a rho read back from JSON: absolute.
inline constexpr double kTimeConstantSteps = 1e-9;
/// The same time constants in seconds at dt = 0.01 s.
inline constexpr double kTimeConstantSeconds = 1e-11;
/// A time constant 1 / (1 - rho) of ~5e8 steps whose 2e-9 gap is known to ~1e-7 (0.999999998 rounded).
inline constexpr double kNearlyMarginalTimeConstant = 1e-6;
/// A closed-loop spectral radius below 1 - 1e-3: a margin, not the nearly marginal 1 - 2e-9.
inline constexpr double kNotNearlyMarginal = 1e-3;

// ---- Design and optimisation -------------------------------------------------------------
/// A designed gain meets its constraint (radius margin, p* floor, norm bound) to the optimiser's slack.
inline constexpr double kConstraintSlack = 1e-9;
/// A designed gain meets its LQ cost bound to the optimiser's constraint slack, relative.
inline constexpr double kCostBoundSlack = 1e-8;
/// A network design meets its LQ cost bound to the optimiser's constraint slack, relative.
inline constexpr double kNetworkCostBoundSlack = 1e-9;
/// No other feasible gain beats the optimiser's cost by more than its stopping tolerance, relative.
inline constexpr double kOptimalityMargin = 1e-9;
/// An optimiser's converged objective (relative x tolerance 1e-10) against the optimum it should reach.
inline constexpr double kOptimizerConvergence = 1e-9;
/// A gain at the optimum: the cost is flat there, so the gain is known far less well than the cost.
inline constexpr double kOptimalGain = 1e-6;
/// The deadbeat gain to 1e-6: p*(l) is flat at its maximum (an error e in l costs ~e^2 in p*).
inline constexpr double kDeadbeatGain = 1e-6;
/// p* at an active constraint p* >= 0.5: the optimiser stops a little short (p*(L) is not smooth there).
inline constexpr double kActiveConstraint = 1e-6;
/// Unit-norm eigenvectors of a simple root agree to their conditioning (gap ~1e-3 at tolerance 1e-12).
inline constexpr double kEigenvectorAgreement = 1e-6;
/// A gradient at the optimum is zero up to the optimiser's stopping, relative to the cost.
inline constexpr double kStationaryGradient = 1e-8;
/// The cart-pole's LQ cost from JSON against a dense Kronecker solve here, relative (costs above 1).
inline constexpr double kDenseCostCheck = 1e-7;
/// The output-feedback optimiser's relative cost tolerance (it stops within 1e-7 of a local optimum).
inline constexpr double kOutputFeedbackCost = 1e-7;
/// The output-feedback design's improvement over the separated design is zero up to the optimiser.
inline constexpr double kNoImprovement = 1e-6;
/// Gains at an output-feedback optimum, determined only to ~sqrt of the cost tolerance: 1e-3 relative.
inline constexpr double kOutputFeedbackGain = 1e-3;
/// The expensive-control limit: poles within ~Q / R = 1e-12 times their sensitivity (measured 1.5e-10).
inline constexpr double kExpensiveControlLimit = 1e-9;
/// The best value so far never decreases: allows round-off in its recomputation.
inline constexpr double kMonotoneProgress = 1e-12;
/// A 20001-point grid over the gain reaches the closed-form optimum to ~1e-6 relative (p* is flat there).
inline constexpr double kGridResolution = 1e-6;
/// A grid maximum cannot exceed the closed-form optimum beyond round-off: ~5e3 eps relative.
inline constexpr double kGridBelowOptimum = 1e-12;
/// Central differences of a spectral norm against its analytic gradient, relative.
inline constexpr double kFiniteDifferenceNorm = 1e-7;
/// Central differences of an LQ cost (h = 1e-6) against its analytic gradient, relative.
inline constexpr double kFiniteDifferenceCost = 1e-6;
/// Central differences of p*(L) (h = 1e-6) against its analytic gradient: p*'s own error over h, relative.
inline constexpr double kFiniteDifferenceCritical = 1e-5;

// ---- Checks of one suite, with the reasons they were written with ----

/// Closed forms evaluated in double in the test vs the CLI's dense solves of 1x1 or
/// 3x3 systems: a few roundings each side, 64 eps is ample.
inline constexpr double kClosedForm = 64 * kEps;
/// P from each backend vs the reference covariance: the LQR gain is solved to ~1e-15 and
/// the covariance's conditioning is mild (rho(T_p) = 0.457), so 1e-9 is generous.
inline constexpr double kCovarianceAgreement = 1e-9;
/// The required bound on the generalized solvers' relative residual (450 eps ~ 1e-13).
inline constexpr double kSolveResidual = 450 * kEps;
/// The bench's random n = 6 problem: the bench asks <= 1e-13 at n = 80; 4500 eps ~ 1e-12
/// leaves headroom for the splitting iteration's stopping rule.
inline constexpr double kBenchResidual = 4500 * kEps;
/// The same library computation on the same gain, once inside `design` and once inside
/// `analyze` after the gain's round trip through JSON (17 significant digits: exact).
inline constexpr double kSameComputation = 64 * kEps;
/// The max-loss-tolerance optimiser reaches Elia's limit to 1e-6 in p* (p*(L)
/// is not smooth at the optimum for a vector plant, so the optimiser stops a little short).
inline constexpr double kEliaLimitReached = 1e-6;
/// On the scalar loop max-loss-tolerance reaches p* to 1e-9 (and the gain to kDeadbeatGain).
inline constexpr double kScalarOptimum = 1e-9;
/// The constraint p*(L) >= p_required holds up to the optimiser's 1e-9 slack.
inline constexpr double kConstraintSlackP = 1e-9;
/// A point just below p_required, far outside kConstraintSlackP: rho < 1 there even when
/// the constraint is active at the optimum.
inline constexpr double kBelowRequired = 1e-6;
/// ||A - BL||_2 <= 1 - delta holds up to SLSQP's 1e-8 constraint slack.
inline constexpr double kConstraintSlackNorm = 1e-8;
/// The LQ cost from covop's coupled Lyapunov solve vs the dense Kronecker solve here: both
/// backward stable, the systems are well conditioned at these losses; 1e-9 is generous.
inline constexpr double kKroneckerCost = 1e-9;
/// The spectral norm of the returned gain's closed loop, recomputed here by a 2x2 SVD.
inline constexpr double kSvd = 64 * kEps;
/// rho of the 4x4 Kronecker matrix at p* by Eigen's nonsymmetric eigensolver vs 1: p*
/// is printed to 17 digits and drho/dp = O(1), so rho(p*) = 1 to ~1e2 eps.
inline constexpr double kRhoAtCritical = 1e-10;
/// identify's L against analyze's LQR L on a log of an exact state feedback (infinite
/// capacity): u_k = -L x_k is logged with 17 significant digits, so the refit agrees to
/// about cond(X) 1e-17 relative; 1e-10 leaves headroom for cond(X) up to ~1e6.
inline constexpr double kExactGainRefit = 1e-10;
/// The CSV files print 15 significant digits: half a unit in the 15th place is 5e-15
/// relative; 1e-14 also covers the closed form's own rounding.
inline constexpr double kCsvDigits = 1e-14;
/// The brief's bar for the CLI's covariance vs the dense Kronecker solve done here: both
/// are backward-stable solves of a well-conditioned system (rho <= 0.86), 1e-9 is generous.
inline constexpr double kKronecker = 1e-9;
/// Region boundary points satisfy |rho - 1| <= 1e-9.
inline constexpr double kBoundaryRho = 1e-9;
/// The boundary is traced to 1e-10 in p.
inline constexpr double kBoundaryP = 1e-10;
/// Eigenvalue of the 2n^2 x 2n^2 Kronecker matrix (n <= 3) by Eigen's dense nonsymmetric
/// solver vs the CLI's: the Perron root is simple, ~1e2 eps relative each.
inline constexpr double kDenseEigen = 1e3 * kEps;
/// Area fractions are counts / N^2: summing four rounds at most 4 times.
inline constexpr double kAreaSum = 4 * kEps;
/// Finding a grid row by its printed coordinates (15 digits of k/N or k/10): a lookup
/// key, far below the grid spacing and far above the printing's rounding.
inline constexpr double kLookup = 1e-9;
/// Dense eigen/singular-value solves of 2x2 and 3x3 matrices with O(1) entries are backward
/// stable: errors are a few eps times the norm; 100 eps leaves ample headroom.
inline constexpr double kSmallSolveTolerance = 100 * kEps;
/// Recomputing one step of the loop in the test: the same operations in the same order,
/// up to the last bit or two (no FMA on the baseline target, but allow for it).
inline constexpr double kOneStep = 4 * kEps;
/// Acklam + one Halley step against AS241 values: a few ulps of the quantile.
inline constexpr double kInverseNormalTolerance = 8 * kEps;
/// Sums of a handful of exactly representable values, divided once.
inline constexpr double kSmallSum = 4 * kEps;
/// Scalar DARE: S and L are a few flops from the data and the closed form is evaluated in
/// double too; measured within 1.3 eps of a long-double closed form, 16 eps is headroom.
inline constexpr double kScalarTolerance = 16 * kEps;
/// The reference gain below is printed to 12 significant digits.
inline constexpr double kReferenceTolerance = 1e-10;
/// Relative DARE residual after the Newton step: the random systems below (n <= 30)
/// measure at most 2e-14 (= 90 eps); 1e4 eps leaves headroom without hiding a bug.
inline constexpr double kResidualTolerance = 1e4 * kEps;
/// Eigenvectors of the 2n x 2n symplectic matrix are less accurate than the doubling
/// (non-normal, and A^{-1} appears): measured at most 3e-11 relative for n <= 10.
inline constexpr double kSymplecticTolerance = 1e-9;
/// PSD check: eigenvalues of S may dip below 0 by round-off of order n eps ||S||.
inline constexpr double kPsdSlack = 1e3 * kEps;
/// Scaling Q and R by one c > 0 scales the DARE's S by c and leaves L unchanged (divide
/// the equation by c). Doubling and Newton see the same problem in other units, so the
/// gains agree to round-off: measured within 3.1e-16 relative (S within 6e-16) on the
/// pendulum for c from 1e-13 to 1e12, and 2.3e-15 between Q = 1e-12 I, R = 1 and
/// Q = I, R = 1e12; 1e-9 leaves room for other platforms' round-off while any
/// scale-dependent treatment (a refused input, a different gain) is far above it.
inline constexpr double kScaledGainTolerance = 1e-9;
/// The bar for max-loss-tolerance on the pendulum: p* to 6 decimals of the published value.
inline constexpr double kPendulumCriticalTolerance = 1e-6;
/// Ceres against Householder QR on the same least-squares problem: both are backward
/// stable, so they agree to about cond(Z) eps |Theta| (cond(Z) ~ 10 here); Ceres' first
/// step is Gauss-Newton up to its damping 1e-16. Measured: <= 2.6e-15 (12 eps) over
/// seeds 11-13; 100 eps leaves headroom without hiding a wrong solution (those differ by
/// ~SE ~ 1e-2), or a stop at Ceres' default tolerances (~1e-8 here).
inline constexpr double kCeresVsClosedForm = 100 * kEps;
/// Quantities both sides compute from the same residuals in a few flops per entry
/// (W_hat, the standard errors): round-off of K-term sums, ~sqrt(K) eps relative.
inline constexpr double kSameFormula = 1e3 * kEps;
/// Scalar closed forms against the iteration: the policy iteration ends at round-off
/// (relative change <= 1e3 eps); the closed form itself is exact to a few eps.
inline constexpr double kScalarPolicyIteration = 1e4 * kEps;
/// Central differences with h = 1e-6: truncation O(h^2 f''') and cancellation
/// O(eps f / h) ~ 1e-10 relative; 1e-6 relative is a clear pass/fail line.
inline constexpr double kFiniteDifferenceRiccati = 1e-6;
/// region.cpp stops the shift-invert iteration at eigen-residual 1e-14 * max(1, ||M||_inf).
inline constexpr double kPerronStopRule = 1e-14;
/// The closed form itself (a square root of a 2x2 discriminant): a few roundings.
inline constexpr double kClosedFormRounding = 64 * kEps;
/// The brief's bar for warm-started Perron vs the dense eigensolve (~4500 eps): the
/// pendulum's and random system's operators are mildly non-normal, so the first-order
/// error kappa * 1e-14 * ||M|| stays well under it.
inline constexpr double kPerronVsDense = 4500 * kEps;
/// The dense eigensolve of a 2n^2 x 2n^2 nonnegative matrix, n <= 3, at the boundary:
/// the Perron root is simple, so ~1e2 eps relative; the region's residual bar is 1e-9.
inline constexpr double kDenseEigenSmall = 1e2 * kEps;
/// Matrix-free values (Arnoldi at tolerance 1e-13 in the Schur basis) against the dense
/// eigensolve of the 2 n(n+1)/2 form: the large-n paths' correctness bar, 1e-10 relative.
inline constexpr double kArnoldiVsDense = 1e-10;

}  // namespace covop::testing
