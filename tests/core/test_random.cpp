// Tests of core/random: Philox2x64-10 counter-based streams. Bits are
// pinned to Random123's published known-answer vectors; uniforms and normals are checked
// for range and, loosely, for their first two moments.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <set>

#include "covop/core/random.hpp"

namespace covop {
namespace {

using Bits = std::array<std::uint64_t, 2>;

// ---- determinism and known answers -------------------------------------------------------

// Known-answer vectors of Random123 (kat_vectors, lines "philox2x64 10 ..."): counter
// (c0, c1), key k -> (r0, r1). PhiloxStream(seed, stream).bits(index) encrypts the counter
// (stream, index) under the key (seed), see core/src/random.cpp.
TEST(PhiloxStream, MatchesRandom123KnownAnswers) {
  EXPECT_EQ(PhiloxStream(0, 0).bits(0), (Bits{0xca00a0459843d731ULL, 0x66c24222c9a845b5ULL}));
  constexpr std::uint64_t kAllOnes = ~std::uint64_t{0};
  EXPECT_EQ(PhiloxStream(kAllOnes, kAllOnes).bits(kAllOnes),
            (Bits{0x65b021d60cd8310fULL, 0x4d02f3222f86df20ULL}));
  // The digits of pi: counter (243f6a8885a308d3, 13198a2e03707344), key a4093822299f31d0.
  EXPECT_EQ(PhiloxStream(0xa4093822299f31d0ULL, 0x243f6a8885a308d3ULL).bits(0x13198a2e03707344ULL),
            (Bits{0x0a5e742c2997341cULL, 0xb0f883d38000de5dULL}));
}

TEST(PhiloxStream, SameSeedStreamIndexGivesSameBits) {
  const PhiloxStream a(42, 7);
  const PhiloxStream b(42, 7);
  EXPECT_EQ(a.seed(), 42u);
  EXPECT_EQ(a.stream(), 7u);
  for (std::uint64_t i = 0; i < 100; ++i) {
    EXPECT_EQ(a.bits(i), b.bits(i)) << "index " << i;
    // Bit-identical, not merely close: a draw can be replayed from (seed, stream, index).
    EXPECT_EQ(a.uniform(i), b.uniform(i)) << "index " << i;
    EXPECT_EQ(a.normal_pair(i), b.normal_pair(i)) << "index " << i;
  }
  // Counter-based: the order of the calls does not matter.
  const Bits late = a.bits(1000);
  (void)a.bits(3);
  EXPECT_EQ(a.bits(1000), late);
}

TEST(PhiloxStream, DifferentStreamsSeedsAndIndicesDiffer) {
  // 128-bit outputs of a good PRF collide with probability ~2^-128: any equality is a bug
  // (e.g. the stream or the seed being ignored).
  std::set<Bits> seen;
  int draws = 0;
  for (std::uint64_t seed : {0ULL, 1ULL, 2ULL}) {
    for (std::uint64_t stream : {0ULL, 1ULL, 2ULL}) {
      for (std::uint64_t index : {0ULL, 1ULL, 2ULL, 1ULL << 40}) {
        seen.insert(PhiloxStream(seed, stream).bits(index));
        ++draws;
      }
    }
  }
  EXPECT_EQ(static_cast<int>(seen.size()), draws);
  // Swapping stream and index must not give the same counter either.
  EXPECT_NE(PhiloxStream(5, 1).bits(2), PhiloxStream(5, 2).bits(1));
}

// ---- uniforms ----------------------------------------------------------------------------

TEST(PhiloxStream, UniformIsInOpenUnitInterval) {
  const PhiloxStream rng(3, 11);
  constexpr int kDraws = 100000;
  double sum = 0;
  for (int i = 0; i < kDraws; ++i) {
    const double u = rng.uniform(static_cast<std::uint64_t>(i));
    ASSERT_GT(u, 0.0) << "index " << i;
    ASSERT_LT(u, 1.0) << "index " << i;
    sum += u;
  }
  // U(0, 1) has variance 1/12: the mean of N draws has standard error sqrt(1/(12 N)).
  // 5 standard errors: a false alarm has probability ~6e-7 for a correct generator.
  const double standard_error = std::sqrt(1.0 / (12.0 * kDraws));
  EXPECT_NEAR(sum / kDraws, 0.5, 5 * standard_error);
}

// ---- normals -----------------------------------------------------------------------------

TEST(PhiloxStream, NormalsHaveMeanZeroAndUnitVariance) {
  // 100000 counters -> 200000 standard normals (both Box-Muller outputs).
  const PhiloxStream rng(1, 0);
  constexpr int kPairs = 100000;
  constexpr double kDraws = 2.0 * kPairs;
  double sum = 0, sum_squares = 0, sum_products = 0;
  for (int i = 0; i < kPairs; ++i) {
    const auto [x, y] = rng.normal_pair(static_cast<std::uint64_t>(i));
    ASSERT_TRUE(std::isfinite(x) && std::isfinite(y)) << "index " << i;
    sum += x + y;
    sum_squares += x * x + y * y;
    sum_products += x * y;
  }
  const double mean = sum / kDraws;
  const double variance = (sum_squares - kDraws * mean * mean) / (kDraws - 1);
  // Standard errors for N i.i.d. N(0, 1) draws:
  //   sample mean:      Var = 1/N                     -> SE = 1/sqrt(N)      ~ 2.24e-3;
  //   sample variance:  Var = 2/(N-1) (chi-square/(N-1) with N-1 degrees of freedom)
  //                                                   -> SE = sqrt(2/(N-1)) ~ 3.16e-3;
  //   mean of x*y over the M = N/2 pairs (independent outputs): Var(xy) = 1 -> SE = 1/sqrt(M).
  // 5 standard errors each: a correct generator fails with probability ~6e-7 per check;
  // a wrong scale (e.g. variance 1/2 or 2) or a shifted mean fails by a wide margin.
  constexpr double kStandardErrors = 5;
  EXPECT_NEAR(mean, 0.0, kStandardErrors / std::sqrt(kDraws));
  EXPECT_NEAR(variance, 1.0, kStandardErrors * std::sqrt(2.0 / (kDraws - 1)));
  EXPECT_NEAR(sum_products / kPairs, 0.0, kStandardErrors / std::sqrt(double{kPairs}));
}

// ---- standard_normal_matrix --------------------------------------------------------------

/// Entry k of the column-major storage must be element k % 2 of normal_pair(k / 2),
/// compared bit for bit.
void ExpectPairsPerCounter(int rows, int cols, std::uint64_t seed, std::uint64_t stream) {
  const Matrix M = standard_normal_matrix(rows, cols, seed, stream);
  ASSERT_EQ(M.rows(), rows);
  ASSERT_EQ(M.cols(), cols);
  const PhiloxStream rng(seed, stream);
  for (int j = 0; j < cols; ++j) {
    for (int i = 0; i < rows; ++i) {
      const int k = i + rows * j;  // column-major linear index
      const auto pair = rng.normal_pair(static_cast<std::uint64_t>(k / 2));
      const double expected = k % 2 == 0 ? pair.first : pair.second;
      EXPECT_EQ(M(i, j), expected) << rows << "x" << cols << " entry (" << i << ", " << j << ")";
    }
  }
}

TEST(RandomNormalMatrix, FillsColumnMajorWithPairsPerCounter) {
  ExpectPairsPerCounter(4, 3, 9, 2);  // even size: 6 counters, both outputs used
  ExpectPairsPerCounter(3, 3, 9, 2);  // odd size: the last counter's second output unused
  ExpectPairsPerCounter(5, 1, 1, 1);  // a column, as the bench's B = randn(n, 1)
  ExpectPairsPerCounter(1, 7, 1, 0);  // a row: column-major equals row order here
  ExpectPairsPerCounter(1, 1, 4, 4);  // 1x1: one counter, first output
}

TEST(RandomNormalMatrix, IsDeterministicAndStreamsDiffer) {
  const Matrix a = standard_normal_matrix(5, 5, 1, 0);
  EXPECT_EQ(a, standard_normal_matrix(5, 5, 1, 0));  // bit-identical replay
  EXPECT_NE(a, standard_normal_matrix(5, 5, 1, 1));  // another stream
  EXPECT_NE(a, standard_normal_matrix(5, 5, 2, 0));  // another seed
  // A smaller matrix from the same stream is a prefix of the storage order.
  const Matrix column = standard_normal_matrix(5, 1, 1, 0);
  EXPECT_EQ(column, a.col(0));
}

TEST(RandomNormalMatrix, EmptyShapesAreEmpty) {
  EXPECT_EQ(standard_normal_matrix(0, 3, 1, 0).size(), 0);
  EXPECT_EQ(standard_normal_matrix(3, 0, 1, 0).size(), 0);
}

}  // namespace
}  // namespace covop
