// Tests for design::dare (DARE S = A^T S A - A^T S B (R + B^T S B)^{-1} B^T S A + Q,
// L = (R + B^T S B)^{-1} B^T S A, u = -L x).
#include <gtest/gtest.h>

#include "support/matrices.hpp"
#include "support/tolerances.hpp"

#include <algorithm>
#include <cmath>
#include <complex>
#include <limits>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "covop/design/dare.hpp"

using covop::testing::kPsdSlack;
using covop::testing::kReferenceTolerance;
using covop::testing::kResidualTolerance;
using covop::testing::kScalarTolerance;
using covop::testing::kScaledGainTolerance;
using covop::testing::kSymplecticTolerance;

namespace covop::design {
namespace {

using covop::testing::kExpensiveControlLimit;

constexpr double kEps = std::numeric_limits<double>::epsilon();
// S against the dense Kronecker Stein solve is a forward error: both solves are
// backward stable, so it is bounded by a modest multiple of eps * cond(I - F^T (x) F^T).
// Measured at most 0.72 eps * cond (1-norm estimate) on the systems below.
constexpr double kForwardErrorHeadroom = 1e2;

using covop::testing::make;
using covop::testing::scalar;

double spectral_radius_of(const Matrix& M) { return M.eigenvalues().cwiseAbs().maxCoeff(); }

/// Residual ||S - (A^T S A - A^T S B (R + B^T S B)^{-1} B^T S A + Q)||_F / ||S||_F,
/// computed here from the definition (explicit inverse is fine at test sizes).
double dare_residual(const Matrix& A, const Matrix& B, const Matrix& Q, const Matrix& R,
                     const Matrix& S) {
  const Matrix inner = (R + B.transpose() * S * B).inverse();
  const Matrix rhs =
      A.transpose() * S * A - A.transpose() * S * B * inner * B.transpose() * S * A + Q;
  return (S - rhs).norm() / S.norm();
}

struct KroneckerStein {
  Matrix X;
  double condition;  ///< 1-norm condition estimate of I - F^T (x) F^T (LAPACK-style rcond)
};

/// Stein solution X = F^T X F + C by the dense Kronecker system
/// (I - F^T (x) F^T) vec(X) = vec(C); independent of lyapunov::solve_stein.
KroneckerStein kronecker_stein(const Matrix& F, const Matrix& C) {
  const Eigen::Index n = F.rows();
  Matrix K = Matrix::Identity(n * n, n * n);
  const Matrix Ft = F.transpose();
  for (Eigen::Index i = 0; i < n; ++i)
    for (Eigen::Index j = 0; j < n; ++j) K.block(i * n, j * n, n, n) -= Ft(i, j) * Ft;
  const Eigen::PartialPivLU<Matrix> lu(K);
  const Vector x = lu.solve(C.reshaped());
  return {x.reshaped(n, n), 1 / lu.rcond()};
}

/// S is the cost of its own gain: S = F^T S F + Q + L^T R L with F = A - B L (Hewer's
/// fixed point), checked against the independent Kronecker solve.
void expect_stein_fixed_point(const Matrix& A, const Matrix& B, const Matrix& Q, const Matrix& R,
                              const DareResult& result) {
  const Matrix closed_loop = A - B * result.L;
  const KroneckerStein stein =
      kronecker_stein(closed_loop, Q + result.L.transpose() * R * result.L);
  EXPECT_LE((result.S - stein.X).norm(),
            kForwardErrorHeadroom * kEps * stein.condition * result.S.norm())
      << "condition estimate " << stein.condition;
}

/// Stabilizing solution from the stable invariant subspace of the symplectic matrix
/// Z = [[A + G A^{-T} Q, -G A^{-T}], [-A^{-T} Q, A^{-T}]], G = B R^{-1} B^T (A invertible):
/// Z [I; S] = [I; S] (A - B L), so S = X2 X1^{-1} for the n eigenvectors with |lambda| < 1.
Matrix symplectic_solution(const Matrix& A, const Matrix& B, const Matrix& Q, const Matrix& R) {
  const Eigen::Index n = A.rows();
  const Matrix G = B * R.inverse() * B.transpose();
  const Matrix AinvT = A.transpose().inverse();
  Matrix Z(2 * n, 2 * n);
  Z << A + G * AinvT * Q, -G * AinvT, -AinvT * Q, AinvT;
  const Eigen::ComplexEigenSolver<Matrix> eig(Z);
  ComplexMatrix X(2 * n, n);
  Eigen::Index found = 0;
  for (Eigen::Index k = 0; k < 2 * n; ++k) {
    if (std::abs(eig.eigenvalues()(k)) < 1 && found < n) X.col(found++) = eig.eigenvectors().col(k);
  }
  EXPECT_EQ(found, n) << "the symplectic matrix must have n stable eigenvalues";
  const ComplexMatrix S = X.bottomRows(n) * X.topRows(n).inverse();
  return S.real();
}

/// The invariants every DARE result must satisfy (after Drake's SolveDAREandVerify).
void verify_dare(const Matrix& A, const Matrix& B, const Matrix& Q, const Matrix& R,
                 const DareResult& result, double tolerance) {
  ASSERT_TRUE(result.summary.converged()) << result.summary.full();
  const Matrix& S = result.S;
  const Matrix& L = result.L;
  ASSERT_EQ(S.rows(), A.rows());
  ASSERT_EQ(L.rows(), B.cols());
  ASSERT_EQ(L.cols(), A.rows());
  EXPECT_LE(dare_residual(A, B, Q, R, S), tolerance);
  EXPECT_LE(result.summary.relative_residual, tolerance);
  EXPECT_LE((S - S.transpose()).norm(), tolerance * S.norm()) << "S must be symmetric";
  EXPECT_GE(Eigen::SelfAdjointEigenSolver<Matrix>(S).eigenvalues().minCoeff(),
            -kPsdSlack * S.norm())
      << "S must be PSD";
  // Optimality: L is the minimiser of the one-step cost for S.
  const Matrix gain = (R + B.transpose() * S * B).ldlt().solve(B.transpose() * S * A);
  EXPECT_LE((L - gain).norm(), tolerance * std::max(1.0, gain.norm()));
  // Stabilizing, and the reported eigenvalues are those of A - B L.
  const Matrix closed_loop = A - B * L;
  EXPECT_LT(spectral_radius_of(closed_loop), 1);
  ASSERT_EQ(result.closed_loop_eigenvalues.size(), static_cast<size_t>(A.rows()));
  for (const auto& lambda : result.closed_loop_eigenvalues) EXPECT_LT(std::abs(lambda), 1);
}

/// Positive root of b^2 s^2 + (r (1 - a^2) - q b^2) s - q r = 0, the scalar DARE
/// s = a^2 s - a^2 b^2 s^2 / (r + b^2 s) + q multiplied by (r + b^2 s). The product of
/// the roots is -q r / b^2 < 0, so exactly one is positive; the branch avoids cancellation.
double scalar_dare_closed_form(double a, double b, double q, double r) {
  const double p2 = b * b;
  const double p1 = r * (1 - a * a) - q * b * b;
  const double p0 = -q * r;
  const double root = std::sqrt(p1 * p1 - 4 * p2 * p0);
  return p1 <= 0 ? (-p1 + root) / (2 * p2) : (2 * -p0) / (p1 + root);
}

TEST(DareScalar, MatchesClosedForm) {
  struct Case {
    double a, b, q, r;
  };
  // Unstable (the paper's alpha = 3.3), stable, negative, and on the unit circle.
  for (const Case c : {Case{3.3, 1, 1, 1}, Case{0.5, 2, 3, 0.1}, Case{-1.7, 0.4, 2, 5},
                       Case{1, 1, 1, 1}, Case{12, 0.01, 1e-3, 10}}) {
    SCOPED_TRACE("a = " + std::to_string(c.a) + ", b = " + std::to_string(c.b));
    const DareResult result = dare(scalar(c.a), scalar(c.b), scalar(c.q), scalar(c.r));
    ASSERT_TRUE(result.summary.converged()) << result.summary.full();
    const double s = scalar_dare_closed_form(c.a, c.b, c.q, c.r);
    const double l = c.a * c.b * s / (c.r + c.b * c.b * s);
    EXPECT_NEAR(result.S(0, 0), s, kScalarTolerance * s);
    EXPECT_NEAR(result.L(0, 0), l, kScalarTolerance * std::abs(l));
    // a - b l = a r / (r + b^2 s), and the DARE gives r + b^2 s = a^2 r + q (r + b^2 s) / s
    // > a^2 r for q > 0: the closed loop keeps a's sign and |a - b l| < 1/|a|
    // (docs/theory.md §2.3: alpha - b l in (0, 1/alpha) for alpha > 0).
    const double closed_loop = c.a - c.b * result.L(0, 0);
    EXPECT_GT(c.a * closed_loop, 0);
    EXPECT_LT(c.a * closed_loop, 1);
  }
}

TEST(DareScalar, GoldenRatioOnTheUnitCircle) {
  // a = b = q = r = 1: s^2 - s - 1 = 0, s = (1 + sqrt 5)/2, l = s / (1 + s) = 1/s.
  const double golden = (1 + std::sqrt(5.0)) / 2;
  const DareResult result = dare(scalar(1), scalar(1), scalar(1), scalar(1));
  EXPECT_NEAR(result.S(0, 0), golden, kScalarTolerance * golden);
  EXPECT_NEAR(result.L(0, 0), 1 / golden, kScalarTolerance);
}

TEST(DareReference, PendulumExampleGain) {
  // Public reference value of examples/pendulum-2x2.json (A = [[1.2, 1], [0, 1.1]],
  // B = [0; 1], Q = I, R = 1), printed to 12 digits.
  const Matrix A = make(2, 2, {1.2, 1.0, 0.0, 1.1});
  const Matrix B = make(2, 1, {0.0, 1.0});
  const Matrix Q = Matrix::Identity(2, 2);
  const Matrix R = scalar(1);
  const DareResult result = dare(A, B, Q, R);
  verify_dare(A, B, Q, R, result, kResidualTolerance);
  EXPECT_NEAR(result.L(0, 0), 0.669990468761, kReferenceTolerance);
  EXPECT_NEAR(result.L(0, 1), 1.497029855453, kReferenceTolerance);
}

TEST(DareReference, DecoupledUnobservableStableMode) {
  // A = diag(0.5, 2), B = [0; 1], Q = diag(0, 1), R = 1: the first state is uncontrolled,
  // stable and unweighted, so S = diag(0, s) with s the scalar root for a = 2:
  // s^2 - 4 s - 1 = 0, s = 2 + sqrt 5; L = [0, 2 s / (1 + s)].
  const Matrix A = make(2, 2, {0.5, 0, 0, 2});
  const Matrix B = make(2, 1, {0, 1});
  const Matrix Q = make(2, 2, {0, 0, 0, 1});
  const Matrix R = scalar(1);
  const DareResult result = dare(A, B, Q, R);
  verify_dare(A, B, Q, R, result, kResidualTolerance);
  const double s = 2 + std::sqrt(5.0);
  EXPECT_NEAR(result.S(1, 1), s, kScalarTolerance * s);
  EXPECT_NEAR(result.S(0, 0), 0, kScalarTolerance * s);
  EXPECT_NEAR(result.S(0, 1), 0, kScalarTolerance * s);
  EXPECT_NEAR(result.L(0, 0), 0, kScalarTolerance);
  EXPECT_NEAR(result.L(0, 1), 2 * s / (1 + s), kScalarTolerance);
}

TEST(DareUnitCircle, DoubleIntegratorConverges) {
  // Both eigenvalues of A at 1, controllable: the closed loop is still strictly Schur.
  const Matrix A = make(2, 2, {1, 1, 0, 1});
  const Matrix B = make(2, 1, {0, 1});
  const Matrix Q = Matrix::Identity(2, 2);
  const Matrix R = scalar(1);
  const DareResult result = dare(A, B, Q, R);
  verify_dare(A, B, Q, R, result, kResidualTolerance);
  expect_stein_fixed_point(A, B, Q, R, result);
}

TEST(DareUnitCircle, RotationConverges) {
  // Eigenvalues exp(+-i 0.7) on the unit circle, controllable through the second state.
  const double theta = 0.7;
  const Matrix A =
      make(2, 2, {std::cos(theta), -std::sin(theta), std::sin(theta), std::cos(theta)});
  const Matrix B = make(2, 1, {0, 1});
  const Matrix Q = Matrix::Identity(2, 2);
  const Matrix R = scalar(2);
  verify_dare(A, B, Q, R, dare(A, B, Q, R), kResidualTolerance);
}

struct RandomSystem {
  Matrix A, B, Q, R;
};

/// Gaussian A scaled to spectral radius 1.2 (unstable), Gaussian B, Q = C^T C with C of
/// rank n or n/2 (PSD, generically detectable), R = N N^T + I.
RandomSystem random_system(std::mt19937_64& rng, int n, int m, bool full_rank_q) {
  std::normal_distribution<double> normal;
  auto gaussian = [&](int rows, int cols) {
    return Matrix(Matrix::NullaryExpr(rows, cols, [&] { return normal(rng); }));
  };
  RandomSystem sys;
  sys.A = gaussian(n, n);
  sys.A *= 1.2 / spectral_radius_of(sys.A);
  sys.B = gaussian(n, m);
  const Matrix C = gaussian(full_rank_q ? n : std::max(1, n / 2), n);
  sys.Q = C.transpose() * C;
  const Matrix N = gaussian(m, m);
  sys.R = N * N.transpose() + Matrix::Identity(m, m);
  return sys;
}

TEST(DareRandom, ResidualInvariantsAndStein) {
  std::mt19937_64 rng(20240517);  // fixed seed: the systems are reproducible
  for (int n = 2; n <= 30; n += 4) {
    for (int m = 1; m <= 3; ++m) {
      for (const bool full_rank_q : {true, false}) {
        SCOPED_TRACE("n = " + std::to_string(n) + ", m = " + std::to_string(m) +
                     (full_rank_q ? ", Q full rank" : ", Q rank n/2"));
        const RandomSystem sys = random_system(rng, n, m, full_rank_q);
        const DareResult result = dare(sys.A, sys.B, sys.Q, sys.R);
        verify_dare(sys.A, sys.B, sys.Q, sys.R, result, kResidualTolerance);
        expect_stein_fixed_point(sys.A, sys.B, sys.Q, sys.R, result);
      }
    }
  }
}

TEST(DareRandom, AgreesWithSymplecticEigenvectors) {
  std::mt19937_64 rng(7);  // fixed seed
  for (int n = 2; n <= 10; n += 2) {
    for (int m = 1; m <= 3; ++m) {
      SCOPED_TRACE("n = " + std::to_string(n) + ", m = " + std::to_string(m));
      const RandomSystem sys = random_system(rng, n, m, true);
      const DareResult result = dare(sys.A, sys.B, sys.Q, sys.R);
      ASSERT_TRUE(result.summary.converged());
      const Matrix S_symplectic = symplectic_solution(sys.A, sys.B, sys.Q, sys.R);
      EXPECT_LE((result.S - S_symplectic).norm(), kSymplecticTolerance * result.S.norm());
    }
  }
}

TEST(DareSummary, ReportsMethodAndWork) {
  std::mt19937_64 rng(11);  // fixed seed
  const RandomSystem sys = random_system(rng, 6, 2, true);
  const DareResult refined = dare(sys.A, sys.B, sys.Q, sys.R);
  EXPECT_EQ(refined.summary.method_requested, "sda+newton");
  EXPECT_TRUE(refined.summary.method_used == "sda+newton" || refined.summary.method_used == "sda");
  EXPECT_GE(refined.summary.iterations, 2);  // at least one doubling plus the Newton step
  EXPECT_GE(refined.summary.seconds, 0);

  DareOptions plain;
  plain.newton_refinement = false;
  const DareResult sda_only = dare(sys.A, sys.B, sys.Q, sys.R, plain);
  EXPECT_EQ(sda_only.summary.method_requested, "sda");
  EXPECT_EQ(sda_only.summary.method_used, "sda");
  verify_dare(sys.A, sys.B, sys.Q, sys.R, sda_only, kResidualTolerance);
  // The Newton step adds exactly one iteration to the same doubling (a well-conditioned
  // system reaches the 1e3 eps Newton target in one step).
  EXPECT_EQ(refined.summary.iterations, sda_only.summary.iterations + 1);
}

TEST(DareSummary, DoublingBudgetIsAStatusNotAnException) {
  // alpha = 3.3: one doubling gives the 2-step Riccati iterate, far from S.
  DareOptions options;
  options.max_doublings = 1;
  const DareResult result = dare(scalar(3.3), scalar(1), scalar(1), scalar(1), options);
  EXPECT_EQ(result.summary.termination, Termination::kMaxIterations);
  EXPECT_EQ(result.summary.iterations, 1);
  EXPECT_NE(result.summary.message.find("max_doublings"), std::string::npos);
  EXPECT_GT(result.summary.relative_residual, kResidualTolerance);
}

TEST(DareSummary, ZeroWeightOnStablePlantGivesZero) {
  // Q = 0 and A Schur: S = 0 and L = 0 exactly (no cost to pay, no control needed).
  const Matrix A = make(2, 2, {0.5, 0.2, 0, -0.3});
  const Matrix B = make(2, 1, {1, 1});
  const DareResult result = dare(A, B, Matrix::Zero(2, 2), scalar(1));
  ASSERT_TRUE(result.summary.converged()) << result.summary.full();
  EXPECT_EQ(result.S.norm(), 0);
  EXPECT_EQ(result.L.norm(), 0);
  EXPECT_EQ(result.summary.relative_residual, 0);
}

class DareScale : public ::testing::Test {
 protected:
  // The pendulum example (examples/pendulum-2x2.json): A = [[1.2, 1], [0, 1.1]], B = [0; 1].
  Matrix A = make(2, 2, {1.2, 1.0, 0.0, 1.1});
  Matrix B = make(2, 1, {0.0, 1.0});
};

TEST_F(DareScale, WeightsScaledTogetherGiveTheSameGain) {
  const Matrix Q = Matrix::Identity(2, 2);
  const Matrix R = scalar(1);
  const DareResult unscaled = dare(A, B, Q, R);
  verify_dare(A, B, Q, R, unscaled, kResidualTolerance);
  for (const double c : {1e-13, 1e-12, 1e-6, 1e6, 1e12}) {
    SCOPED_TRACE("scale " + std::to_string(c));
    const DareResult scaled = dare(A, B, c * Q, c * R);  // formerly refused below c ~ 1e-11
    verify_dare(A, B, c * Q, c * R, scaled, kResidualTolerance);
    EXPECT_LE((scaled.L - unscaled.L).norm(), kScaledGainTolerance * unscaled.L.norm());
    EXPECT_LE((scaled.S - c * unscaled.S).norm(), kScaledGainTolerance * c * unscaled.S.norm());
  }
}

TEST(DareScaleScalar, TinyInputWeightMatchesClosedForm) {
  // r = 1e-13 (formerly refused as "not positive definite"): the scalar closed form above;
  // as r -> 0 the gain tends to the deadbeat a / b.
  for (const double r : {1e-13, 1e-30}) {
    const DareResult result = dare(scalar(3.3), scalar(1), scalar(1), scalar(r));
    ASSERT_TRUE(result.summary.converged()) << result.summary.full();
    const double s = scalar_dare_closed_form(3.3, 1, 1, r);
    const double l = 3.3 * s / (r + s);
    EXPECT_NEAR(result.S(0, 0), s, kScalarTolerance * s);
    EXPECT_NEAR(result.L(0, 0), l, kScalarTolerance * l);
  }
}

TEST_F(DareScale, TinyStateWeightIsDetectable) {
  // Q = 1e-12 I, R = 1 (formerly refused: "(Q, A) not detectable: mode 1.2 unobservable").
  // It is the problem Q = I, R = 1e12 in other units, so L is that problem's gain; and as
  // Q / R -> 0 the closed-loop poles tend to the stable roots of
  // det(zI - A) det(z^{-1} I - A) = 0 (the symmetric root locus of Chang and Letov: the
  // poles are the stable roots of that product plus a term of order Q / R), i.e. the
  // unstable eigenvalues reflected into the disc: eig(A - B L) -> {1 / 1.2, 1 / 1.1}.
  const Matrix Q = 1e-12 * Matrix::Identity(2, 2);
  const Matrix R = scalar(1);
  const DareResult tiny = dare(A, B, Q, R);
  verify_dare(A, B, Q, R, tiny, kResidualTolerance);
  const DareResult rescaled = dare(A, B, Matrix::Identity(2, 2), scalar(1e12));
  EXPECT_LE((tiny.L - rescaled.L).norm(), kScaledGainTolerance * rescaled.L.norm());
  std::vector<double> moduli;
  for (const auto& lambda : tiny.closed_loop_eigenvalues) moduli.push_back(std::abs(lambda));
  std::sort(moduli.begin(), moduli.end());
  // The distance to the limit is of order Q / R = 1e-12 times the poles' sensitivity:
  // measured 1.5e-10 and 7.1e-11; 1e-9 holds that, while the gain of Q = I, R = 1
  // (poles of modulus ~0.33 and ~0.46) is far outside it.
  EXPECT_NEAR(moduli[0], 1 / 1.2, kExpensiveControlLimit);
  EXPECT_NEAR(moduli[1], 1 / 1.1, kExpensiveControlLimit);
}

TEST_F(DareScale, IllConditionedInputWeightIsAccepted) {
  // Two inputs, R positive definite with condition numbers 1e13 and ~1.8e13 (above the
  // former limit of 4.5e12): diag(1e6, 1e-7), and [[1, 1], [1, 1 + 2^-42]] whose
  // eigenvalues are (2 + d -+ sqrt(4 + d^2)) / 2, d = 2^-42.
  const Matrix B2 = Matrix::Identity(2, 2);
  const Matrix Q = Matrix::Identity(2, 2);
  const double d = std::ldexp(1.0, -42);
  for (const Matrix& R : {make(2, 2, {1e6, 0, 0, 1e-7}), make(2, 2, {1, 1, 1, 1 + d})}) {
    const DareResult result = dare(A, B2, Q, R);
    verify_dare(A, B2, Q, R, result, kResidualTolerance);
    expect_stein_fixed_point(A, B2, Q, R, result);
  }
}

/// Runs f, expects std::invalid_argument whose message starts with "dare: " and
/// contains `needle`.
template <class F>
void expect_dare_throw(F&& f, const std::string& needle) {
  try {
    f();
    ADD_FAILURE() << "expected std::invalid_argument containing '" << needle << "'";
  } catch (const std::invalid_argument& error) {
    const std::string message = error.what();
    EXPECT_EQ(message.rfind("dare: ", 0), 0u) << message;
    EXPECT_NE(message.find(needle), std::string::npos) << message;
  }
}

class DareThrows : public ::testing::Test {
 protected:
  Matrix A = make(2, 2, {1.2, 1.0, 0.0, 1.1});
  Matrix B = make(2, 1, {0.0, 1.0});
  Matrix Q = Matrix::Identity(2, 2);
  Matrix R = scalar(1);
};

TEST_F(DareThrows, NonSquareA) {
  expect_dare_throw([&] { dare(Matrix::Ones(2, 3), B, Q, R); }, "A must be square");
}
TEST_F(DareThrows, BRowsMismatch) {
  expect_dare_throw([&] { dare(A, Matrix::Ones(3, 1), Q, R); }, "B must be 2 x m");
}
TEST_F(DareThrows, QWrongShape) {
  expect_dare_throw([&] { dare(A, B, Matrix::Identity(3, 3), R); }, "Q must be 2 x 2");
}
TEST_F(DareThrows, RWrongShape) {
  expect_dare_throw([&] { dare(A, B, Q, Matrix::Identity(2, 2)); }, "R must be 1 x 1");
}
TEST_F(DareThrows, NonFiniteA) {
  A(0, 1) = std::numeric_limits<double>::quiet_NaN();
  expect_dare_throw([&] { dare(A, B, Q, R); }, "A must be finite");
}
TEST_F(DareThrows, NonFiniteQ) {
  Q(1, 1) = std::numeric_limits<double>::infinity();
  expect_dare_throw([&] { dare(A, B, Q, R); }, "Q must be finite");
}
TEST_F(DareThrows, RNotPositiveDefinite) {
  expect_dare_throw([&] { dare(A, B, Q, scalar(0)); }, "R must be symmetric positive definite");
  expect_dare_throw([&] { dare(A, B, Q, scalar(-1)); }, "smallest eigenvalue -1");
}
TEST_F(DareThrows, RSingularAtAnyScale) {
  // [[1, 1], [1, 1]] has eigenvalues {0, 2}: singular, whatever the units.
  const Matrix B2 = Matrix::Identity(2, 2);
  for (const double c : {1e-13, 1.0, 1e13}) {
    expect_dare_throw([&] { dare(A, B2, Q, c * make(2, 2, {1, 1, 1, 1})); },
                      "R must be symmetric positive definite");
  }
}
TEST_F(DareThrows, RNotSymmetric) {
  const Matrix B2 = Matrix::Identity(2, 2);
  expect_dare_throw([&] { dare(A, B2, Q, make(2, 2, {1, 0.5, 0, 1})); }, "not symmetric");
}
TEST_F(DareThrows, QNotPositiveSemidefinite) {
  expect_dare_throw(
      [&] {
        dare(A, B, make(2, 2, {1, 0, 0, -0.5}), R);
      },
      "Q must be symmetric positive semidefinite");
}
TEST_F(DareThrows, NotStabilizable) {
  // Mode 2 of diag(2, 0.5) is not reached by B = [0; 1].
  expect_dare_throw(
      [&] {
        dare(make(2, 2, {2, 0, 0, 0.5}), B, Q, R);
      },
      "(A, B) must be stabilizable: mode lambda = 2 is uncontrollable");
}
TEST_F(DareThrows, NotDetectable) {
  // Mode 2 of diag(0.5, 2) is invisible to Q = c diag(1, 0) (and controllable by B),
  // at any scale c of the weights.
  for (const double c : {1e-12, 1.0, 1e12}) {
    expect_dare_throw(
        [&] {
          dare(make(2, 2, {0.5, 0, 0, 2}), B, c * make(2, 2, {1, 0, 0, 0}), c * R);
        },
        "(Q, A) must be detectable: mode lambda = 2 is unobservable");
  }
}
TEST(DareOptionsValidate, RejectsBadValues) {
  DareOptions options;
  options.max_doublings = 0;
  EXPECT_THROW(options.validate(), std::invalid_argument);
  options = {};
  options.tolerance = -1;
  EXPECT_THROW(options.validate(), std::invalid_argument);
  options.tolerance = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(options.validate(), std::invalid_argument);
  EXPECT_NO_THROW(DareOptions{}.validate());
}

}  // namespace
}  // namespace covop::design
