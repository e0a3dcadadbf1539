// Tests of core/draws: the simulator's counter-based normals and switch uniforms.
//  * the scalar reference follows the documented contract (Philox4x32-10 words, counter
//    layout, Box-Muller word use), checked against r123 and libm independently;
//  * the block kernel is bit-identical to the reference on every instruction-set path this
//    CPU offers, for lane counts 1..67 and unaligned starts;
//  * the draws look like N(0, 1) and U(0, 1) to within 5 standard errors;
//  * the own log/sin/cos are within an ulp or two of long double references.
#include <gtest/gtest.h>

#include <Random123/philox.h>

#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <set>
#include <vector>

#include "covop/core/draws.hpp"
#include "covop/core/errors.hpp"

namespace covop {
namespace {

using internal::DrawKernelPath;

constexpr double kEps = std::numeric_limits<double>::epsilon();

std::vector<DrawKernelPath> supported_paths() {
  std::vector<DrawKernelPath> paths;
  for (auto path : {DrawKernelPath::baseline, DrawKernelPath::avx2, DrawKernelPath::avx512})
    if (internal::draw_kernel_path_supported(path)) paths.push_back(path);
  return paths;
}

// ---- the generator and the contract ------------------------------------------------------

// Random123 known-answer vectors (kat_vectors, lines "philox4x32 10 ..."): the reference
// is built on r123::Philox4x32, so pin that it is the published Philox4x32-10.
TEST(DrawsContract, Random123PhiloxMatchesKnownAnswers) {
  const r123::Philox4x32 philox;
  using Ctr = r123::Philox4x32::ctr_type;
  using Key = r123::Philox4x32::key_type;
  const auto expect = [&](Ctr c, Key k, std::array<std::uint32_t, 4> want) {
    const Ctr out = philox(c, k);
    for (int i = 0; i < 4; ++i) EXPECT_EQ(out[i], want[i]) << "word " << i;
  };
  expect(Ctr{{0, 0, 0, 0}}, Key{{0, 0}}, {0x6627e8d5u, 0xe169c58du, 0xbc57ac4cu, 0x9b00dbd8u});
  expect(Ctr{{~0u, ~0u, ~0u, ~0u}}, Key{{~0u, ~0u}},
         {0x408f276du, 0x41c83b0eu, 0xa20bc7c6u, 0x6d5451fdu});
  expect(Ctr{{0x243f6a88u, 0x85a308d3u, 0x13198a2eu, 0x03707344u}},
         Key{{0xa4093822u, 0x299f31d0u}}, {0xd16cfe09u, 0x94fdccebu, 0x5001e420u, 0x24126ea1u});
}

// The reference written again from the header's contract with libm's log/sqrt/cos/sin:
// the two must agree to within the libm-vs-own-routines difference. Tolerance: |z| <= 8.6,
// each of log, cos, sin and the angle product differ by <= ~1 ulp, so |dz| <= a few eps*|z|;
// 16 eps absolute leaves headroom.
TEST(DrawsContract, ReferenceFollowsDocumentedLayoutAndWordUse) {
  constexpr double kContractTolerance = 16 * kEps;
  const r123::Philox4x32 philox;
  const std::uint64_t seeds[] = {0, 1, 0x0123456789abcdefULL, ~0ULL};
  const std::uint64_t trajectories[] = {0, 7, 0xffffffffULL, 0x100000000ULL, 0xfedcba9876543210ULL};
  const std::uint64_t steps[] = {0, 1, 499, 0xffffffffULL, (1ULL << 48) - 1};
  for (auto seed : seeds)
    for (auto t : trajectories)
      for (auto k : steps) {
        double z[5], u;
        reference_step_draws(seed, t, k, 5, z, &u);
        const r123::Philox4x32::key_type key = {
            {static_cast<std::uint32_t>(seed), static_cast<std::uint32_t>(seed >> 32)}};
        for (int j = 0; j < 3; ++j) {
          const r123::Philox4x32::ctr_type ctr = {
              {static_cast<std::uint32_t>(t), static_cast<std::uint32_t>(t >> 32),
               static_cast<std::uint32_t>(k),
               static_cast<std::uint32_t>(k >> 32) | (static_cast<std::uint32_t>(j) << 16)}};
          const auto w = philox(ctr, key);
          if (j == 0) {
            EXPECT_EQ(u, (w[2] + 0.5) * 0x1p-32);  // exact by construction
          }
          const std::uint64_t m = (std::uint64_t{w[0]} << 20) | (w[3] >> 12);
          const double v = (static_cast<double>(m) + 0.5) * 0x1p-52;
          const double r = std::sqrt(-2.0 * std::log(v));
          const double theta = 2.0 * M_PI * ((w[1] + 0.5) * 0x1p-32);
          EXPECT_NEAR(z[2 * j], r * std::cos(theta), kContractTolerance);
          if (2 * j + 1 < 5) {
            EXPECT_NEAR(z[2 * j + 1], r * std::sin(theta), kContractTolerance);
          }
        }
      }
}

TEST(DrawsContract, NormalsPerStepOnlyTruncatesTheSequence) {
  // Asking for fewer normals gives a prefix of the longer draw, and the same uniform.
  double z7[7], u7;
  reference_step_draws(5, 11, 13, 7, z7, &u7);
  for (int n = 0; n < 7; ++n) {
    double z[7], u;
    reference_step_draws(5, 11, 13, n, n ? z : nullptr, &u);
    EXPECT_EQ(u, u7);
    for (int i = 0; i < n; ++i) EXPECT_EQ(z[i], z7[i]) << "n " << n << " i " << i;
  }
}

// ---- bit-identity of the block kernel ---------------------------------------------------

void expect_block_matches_reference(DrawKernelPath path, std::uint64_t seed, std::uint64_t first,
                                    int lanes, std::uint64_t step, int normals_per_step,
                                    int offset) {
  // `offset` shifts the output arrays off their natural alignment.
  std::vector<double> normals(static_cast<std::size_t>(normals_per_step * lanes + offset + 1));
  std::vector<double> uniforms(static_cast<std::size_t>(lanes + offset + 1));
  internal::draw_step_block_on(path, seed, first, lanes, step, normals_per_step,
                               normals.data() + offset, uniforms.data() + offset);
  for (int lane = 0; lane < lanes; ++lane) {
    double z[8], u;
    reference_step_draws(seed, first + static_cast<std::uint64_t>(lane), step, normals_per_step, z,
                         &u);
    ASSERT_EQ(uniforms[offset + lane], u)
        << to_string(path) << " seed " << seed << " first " << first << " lanes " << lanes
        << " lane " << lane << " step " << step;
    for (int j = 0; j < normals_per_step; ++j)
      ASSERT_EQ(normals[offset + j * lanes + lane], z[j])
          << to_string(path) << " seed " << seed << " first " << first << " lanes " << lanes
          << " lane " << lane << " step " << step << " j " << j;
  }
}

TEST(DrawsBlock, BitIdenticalToReferenceOnEveryPath) {
  const std::uint64_t starts[] = {0, 1, 13, 1000003, 0xfffffff0ULL /* crosses 2^32 */,
                                  0x123456789abULL};
  for (auto path : supported_paths()) {
    SCOPED_TRACE(to_string(path));
    for (int lanes = 1; lanes <= 67; ++lanes)
      for (int n : {0, 1, 2, 3, 5})
        expect_block_matches_reference(path, 0x9e3779b97f4a7c15ULL * lanes, starts[lanes % 6],
                                       lanes, static_cast<std::uint64_t>(lanes) * 977, n,
                                       lanes % 3);
    for (std::uint64_t seed : {0ULL, 42ULL, ~0ULL})
      for (std::uint64_t step : {0ULL, 1ULL, 0xffffffffULL, 0x100000000ULL, (1ULL << 48) - 1})
        expect_block_matches_reference(path, seed, 0xfffffff0ULL, 40, step, 8, 1);
  }
}

TEST(DrawsBlock, PublicEntryUsesASupportedPathAndMatches) {
  EXPECT_TRUE(internal::draw_kernel_path_supported(internal::draw_kernel_path_selected()));
  constexpr int kLanes = 37;
  double normals[2 * kLanes], uniforms[kLanes];
  draw_step_block(3, 100, kLanes, 9, 2, normals, uniforms);
  for (int lane = 0; lane < kLanes; ++lane) {
    double z[2], u;
    reference_step_draws(3, 100 + lane, 9, 2, z, &u);
    EXPECT_EQ(uniforms[lane], u);
    EXPECT_EQ(normals[lane], z[0]);
    EXPECT_EQ(normals[kLanes + lane], z[1]);
  }
}

TEST(DrawsBlock, IndependentOfLaneBlocking) {
  // One block of 64 lanes vs blocks of 5, 27 and 32: the per-trajectory draws are the same.
  constexpr int kLanes = 64;
  std::vector<double> whole(kLanes), uniform_whole(kLanes);
  draw_step_block(77, 1000, kLanes, 3, 1, whole.data(), uniform_whole.data());
  std::vector<double> parts(kLanes), uniform_parts(kLanes);
  int base = 0;
  for (int size : {5, 27, 32}) {
    draw_step_block(77, 1000 + base, size, 3, 1, parts.data() + base, uniform_parts.data() + base);
    base += size;
  }
  EXPECT_EQ(whole, parts);
  EXPECT_EQ(uniform_whole, uniform_parts);
}

// ---- determinism and independence -------------------------------------------------------

TEST(DrawsDeterminism, SameArgumentsGiveSameBits) {
  double a[3], b[3], ua, ub;
  reference_step_draws(123, 456, 789, 3, a, &ua);
  reference_step_draws(123, 456, 789, 3, b, &ub);
  EXPECT_EQ(ua, ub);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(a[i], b[i]);
}

TEST(DrawsIndependence, SeedTrajectoryStepAndIndexGiveDifferentDraws) {
  // Every (seed, t, k, j) in a small grid gives a different normal and every (seed, t, k) a
  // different uniform: a mix-up of counter words would make some of them collide.
  std::set<double> normals, uniforms;
  int draws = 0;
  for (std::uint64_t seed : {0ULL, 1ULL, 1ULL << 32})
    for (std::uint64_t t : {0ULL, 1ULL, 1ULL << 32, (1ULL << 32) + 1})
      for (std::uint64_t k : {0ULL, 1ULL, 1ULL << 32, 1ULL << 40}) {
        double z[4], u;
        reference_step_draws(seed, t, k, 4, z, &u);
        normals.insert(z, z + 4);
        uniforms.insert(u);
        ++draws;
      }
  EXPECT_EQ(normals.size(), static_cast<std::size_t>(4 * draws));
  EXPECT_EQ(uniforms.size(), static_cast<std::size_t>(draws));
}

// ---- distribution -----------------------------------------------------------------------

// 10^6 normals (500 trajectories x 1000 steps x 2 per step) and 5 * 10^5 uniforms. Each
// statistic is compared with its expectation within 5 standard errors (a false alarm with
// probability ~6e-7 per check for these fixed seeds — i.e. deterministic, but a genuine
// bias of a few SE would show):
//   mean of z:          SE = 1/sqrt(N)                 (Var z = 1)
//   mean of z^2:        SE = sqrt(2/N)                 (Var z^2 = E z^4 - 1 = 2)
//   mean of z0*z1 and z_k*z_{k+1} (independent pairs): SE = 1/sqrt(N_pairs) (Var = 1)
//   P(|z| > 3) = 2 (1 - Phi(3)) = 2.6998e-3:  SE = sqrt(p (1 - p) / N)
//   mean of u:          SE = sqrt(1/12 / N_u)
//   P(u < 0.05):        SE = sqrt(0.05 * 0.95 / N_u)
TEST(DrawsDistribution, MomentsTailAndCorrelationsWithinFiveStandardErrors) {
  constexpr double kStandardErrors = 5.0;
  constexpr int kLanes = 500;
  constexpr int kSteps = 1000;
  constexpr double kTailMass3Sigma = 2.6998e-3;  // 2 * (1 - Phi(3)), erfc(3 / sqrt(2))
  std::vector<double> normals(2 * kLanes), uniforms(kLanes), previous(kLanes, 0.0);
  double sum = 0, sum_sq = 0, sum_pair = 0, sum_lag = 0, tail = 0, sum_u = 0, below = 0;
  double max_abs = 0;
  long lag_count = 0;
  for (int k = 0; k < kSteps; ++k) {
    draw_step_block(2024, 0, kLanes, static_cast<std::uint64_t>(k), 2, normals.data(),
                    uniforms.data());
    for (int lane = 0; lane < kLanes; ++lane) {
      const double z0 = normals[lane], z1 = normals[kLanes + lane];
      for (double z : {z0, z1}) {
        sum += z;
        sum_sq += z * z;
        tail += std::abs(z) > 3.0;
        max_abs = std::max(max_abs, std::abs(z));
      }
      sum_pair += z0 * z1;
      if (k > 0) {
        sum_lag += z0 * previous[lane];
        ++lag_count;
      }
      previous[lane] = z0;
      sum_u += uniforms[lane];
      below += uniforms[lane] < 0.05;
      ASSERT_GT(uniforms[lane], 0.0);
      ASSERT_LT(uniforms[lane], 1.0);
    }
  }
  const double n = 2.0 * kLanes * kSteps;
  const double n_pairs = n / 2;
  const double n_u = static_cast<double>(kLanes) * kSteps;
  EXPECT_NEAR(sum / n, 0.0, kStandardErrors / std::sqrt(n));
  EXPECT_NEAR(sum_sq / n, 1.0, kStandardErrors * std::sqrt(2.0 / n));
  EXPECT_NEAR(sum_pair / n_pairs, 0.0, kStandardErrors / std::sqrt(n_pairs));
  EXPECT_NEAR(sum_lag / lag_count, 0.0, kStandardErrors / std::sqrt(double(lag_count)));
  EXPECT_NEAR(tail / n, kTailMass3Sigma,
              kStandardErrors * std::sqrt(kTailMass3Sigma * (1 - kTailMass3Sigma) / n));
  EXPECT_NEAR(sum_u / n_u, 0.5, kStandardErrors * std::sqrt(1.0 / 12.0 / n_u));
  EXPECT_NEAR(below / n_u, 0.05, kStandardErrors * std::sqrt(0.05 * 0.95 / n_u));
  // The documented hard bound |z| <= sqrt(106 ln 2) (radius uniform >= 2^-53).
  EXPECT_LE(max_abs, std::sqrt(106.0 * std::log(2.0)));
}

// ---- the pair layout (draw_pair_block, reference_pair_draws) ------------------------------

// The reference against the documented pair layout, with r123 and libm (tolerance as in
// ReferenceFollowsDocumentedLayoutAndWordUse; |z| <= 6.8 here).
TEST(DrawsPairContract, ReferenceFollowsDocumentedLayoutAndWordUse) {
  constexpr double kContractTolerance = 16 * kEps;
  const r123::Philox4x32 philox;
  const std::uint64_t seeds[] = {0, 1, 0x0123456789abcdefULL, ~0ULL};
  const std::uint64_t trajectories[] = {0, 7, 0xffffffffULL, 0x100000000ULL, 0xfedcba9876543210ULL};
  const std::uint64_t pairs[] = {0, 1, 249, 0xffffffffULL, (1ULL << 47) - 1};
  for (auto seed : seeds)
    for (auto t : trajectories)
      for (auto p : pairs) {
        double z[2], u[2];
        reference_pair_draws(seed, t, p, z, u);
        const r123::Philox4x32::key_type key = {
            {static_cast<std::uint32_t>(seed), static_cast<std::uint32_t>(seed >> 32)}};
        const r123::Philox4x32::ctr_type ctr = {
            {static_cast<std::uint32_t>(t), static_cast<std::uint32_t>(t >> 32),
             static_cast<std::uint32_t>(p), static_cast<std::uint32_t>(p >> 32) | 0xFFFF0000u}};
        const auto w = philox(ctr, key);
        EXPECT_EQ(u[0], (w[2] + 0.5) * 0x1p-32);  // exact by construction
        EXPECT_EQ(u[1], (w[3] + 0.5) * 0x1p-32);
        const double v = (w[0] + 0.5) * 0x1p-32;
        const double r = std::sqrt(-2.0 * std::log(v));
        const double theta = 2.0 * M_PI * ((w[1] + 0.5) * 0x1p-32);
        EXPECT_NEAR(z[0], r * std::cos(theta), kContractTolerance);
        EXPECT_NEAR(z[1], r * std::sin(theta), kContractTolerance);
      }
}

TEST(DrawsPairBlock, BitIdenticalToReferenceOnEveryPath) {
  const std::uint64_t starts[] = {0, 1, 13, 1000003, 0xfffffff0ULL /* crosses 2^32 */,
                                  0x123456789abULL};
  auto check = [](DrawKernelPath path, std::uint64_t seed, std::uint64_t first, int lanes,
                  std::uint64_t pair, int offset) {
    std::vector<double> normals(static_cast<std::size_t>(2 * lanes + offset + 1));
    std::vector<double> uniforms(static_cast<std::size_t>(2 * lanes + offset + 1));
    internal::draw_pair_block_on(path, seed, first, lanes, pair, normals.data() + offset,
                                 uniforms.data() + offset);
    for (int lane = 0; lane < lanes; ++lane) {
      double z[2], u[2];
      reference_pair_draws(seed, first + static_cast<std::uint64_t>(lane), pair, z, u);
      for (int h = 0; h < 2; ++h) {
        ASSERT_EQ(normals[offset + h * lanes + lane], z[h])
            << to_string(path) << " lanes " << lanes << " lane " << lane << " pair " << pair << " h " << h;
        ASSERT_EQ(uniforms[offset + h * lanes + lane], u[h])
            << to_string(path) << " lanes " << lanes << " lane " << lane << " pair " << pair << " h " << h;
      }
    }
  };
  for (auto path : supported_paths()) {
    SCOPED_TRACE(to_string(path));
    for (int lanes = 1; lanes <= 67; ++lanes)
      check(path, 0x9e3779b97f4a7c15ULL * lanes, starts[lanes % 6], lanes,
            static_cast<std::uint64_t>(lanes) * 977, lanes % 3);
    for (std::uint64_t seed : {0ULL, 42ULL, ~0ULL})
      for (std::uint64_t pair : {0ULL, 1ULL, 0xffffffffULL, 0x100000000ULL, (1ULL << 47) - 1})
        check(path, seed, 0xfffffff0ULL, 40, pair, 1);
  }
  // The public entry uses the selected path.
  double normals[2 * 37], uniforms[2 * 37];
  draw_pair_block(3, 100, 37, 9, normals, uniforms);
  for (int lane = 0; lane < 37; ++lane) {
    double z[2], u[2];
    reference_pair_draws(3, 100 + lane, 9, z, u);
    EXPECT_EQ(normals[lane], z[0]);
    EXPECT_EQ(normals[37 + lane], z[1]);
    EXPECT_EQ(uniforms[lane], u[0]);
    EXPECT_EQ(uniforms[37 + lane], u[1]);
  }
}

TEST(DrawsPairIndependence, DistinctFromEachOtherAndFromThePerStepLayout) {
  // Every (seed, t, p) gives different normals and uniforms, none equal to a per-step draw of
  // the same (seed, t) at steps 2p, 2p + 1 (the 0xFFFF tag keeps the counters apart).
  std::set<double> normals, uniforms;
  int draws = 0;
  for (std::uint64_t seed : {0ULL, 1ULL, 1ULL << 32})
    for (std::uint64_t t : {0ULL, 1ULL, 1ULL << 32, (1ULL << 32) + 1})
      for (std::uint64_t p : {0ULL, 1ULL, 1ULL << 32, 1ULL << 39}) {
        double z[2], u[2];
        reference_pair_draws(seed, t, p, z, u);
        normals.insert(z, z + 2);
        uniforms.insert(u, u + 2);
        for (std::uint64_t k : {2 * p, 2 * p + 1}) {
          double zs[2], us;
          reference_step_draws(seed, t, k, 2, zs, &us);
          normals.insert(zs, zs + 2);
          uniforms.insert(us);
        }
        ++draws;
      }
  EXPECT_EQ(normals.size(), static_cast<std::size_t>(6 * draws));
  EXPECT_EQ(uniforms.size(), static_cast<std::size_t>(4 * draws));
}

// As MomentsTailAndCorrelationsWithinFiveStandardErrors, for the pair layout: 10^6 normals
// and 10^6 uniforms (500 trajectories x 1000 pairs); the within-pair correlations (the two
// normals share a radius, the two uniforms a call) and the lag between pairs.
TEST(DrawsPairDistribution, MomentsTailAndCorrelationsWithinFiveStandardErrors) {
  constexpr double kStandardErrors = 5.0;
  constexpr int kLanes = 500;
  constexpr int kPairs = 1000;
  constexpr double kTailMass3Sigma = 2.6998e-3;
  std::vector<double> normals(2 * kLanes), uniforms(2 * kLanes), previous(kLanes, 0.0);
  double sum = 0, sum_sq = 0, sum_pair = 0, sum_sq_pair = 0, sum_lag = 0, tail = 0;
  double sum_u = 0, below = 0, sum_u_pair = 0, max_abs = 0;
  long lag_count = 0;
  for (int p = 0; p < kPairs; ++p) {
    draw_pair_block(2024, 0, kLanes, static_cast<std::uint64_t>(p), normals.data(), uniforms.data());
    for (int lane = 0; lane < kLanes; ++lane) {
      const double z0 = normals[lane], z1 = normals[kLanes + lane];
      for (double z : {z0, z1}) {
        sum += z;
        sum_sq += z * z;
        tail += std::abs(z) > 3.0;
        max_abs = std::max(max_abs, std::abs(z));
      }
      sum_pair += z0 * z1;
      sum_sq_pair += (z0 * z0 - 1) * (z1 * z1 - 1);  // E = 0 for independent N(0,1); Var = 4
      if (p > 0) {
        sum_lag += z0 * previous[lane];
        ++lag_count;
      }
      previous[lane] = z1;
      const double u0 = uniforms[lane], u1 = uniforms[kLanes + lane];
      for (double u : {u0, u1}) {
        sum_u += u;
        below += u < 0.05;
        ASSERT_GT(u, 0.0);
        ASSERT_LT(u, 1.0);
      }
      sum_u_pair += (u0 - 0.5) * (u1 - 0.5);  // Var = 1/144
    }
  }
  const double n = 2.0 * kLanes * kPairs;
  const double n_pairs = n / 2;
  EXPECT_NEAR(sum / n, 0.0, kStandardErrors / std::sqrt(n));
  EXPECT_NEAR(sum_sq / n, 1.0, kStandardErrors * std::sqrt(2.0 / n));
  EXPECT_NEAR(sum_pair / n_pairs, 0.0, kStandardErrors / std::sqrt(n_pairs));
  EXPECT_NEAR(sum_sq_pair / n_pairs, 0.0, kStandardErrors * 2 / std::sqrt(n_pairs));
  EXPECT_NEAR(sum_lag / lag_count, 0.0, kStandardErrors / std::sqrt(double(lag_count)));
  EXPECT_NEAR(tail / n, kTailMass3Sigma,
              kStandardErrors * std::sqrt(kTailMass3Sigma * (1 - kTailMass3Sigma) / n));
  EXPECT_NEAR(sum_u / n, 0.5, kStandardErrors * std::sqrt(1.0 / 12.0 / n));
  EXPECT_NEAR(below / n, 0.05, kStandardErrors * std::sqrt(0.05 * 0.95 / n));
  EXPECT_NEAR(sum_u_pair / n_pairs, 0.0, kStandardErrors / 12 / std::sqrt(n_pairs));
  // The documented hard bound |z| <= sqrt(66 ln 2) = 6.764 (radius uniform >= 2^-33).
  EXPECT_LE(max_abs, std::sqrt(66.0 * std::log(2.0)));
}

TEST(DrawsPairInput, RejectsBadArguments) {
  double z[2], u[2];
  EXPECT_THROW(draw_pair_block(0, 0, 0, 0, z, u), InputError);
  EXPECT_THROW(draw_pair_block(0, 0, 1, 1ULL << 47, z, u), InputError);
  EXPECT_NO_THROW(draw_pair_block(0, 0, 1, (1ULL << 47) - 1, z, u));
  EXPECT_THROW(draw_pair_block(0, 0, 1, 0, nullptr, u), InputError);
  EXPECT_THROW(draw_pair_block(0, 0, 1, 0, z, nullptr), InputError);
  EXPECT_THROW(reference_pair_draws(0, 0, 1ULL << 47, z, u), InputError);
  for (auto path : {DrawKernelPath::avx2, DrawKernelPath::avx512}) {
    if (internal::draw_kernel_path_supported(path)) continue;
    EXPECT_THROW(internal::draw_pair_block_on(path, 0, 0, 1, 0, z, u), InputError);
  }
}

// ---- special functions ------------------------------------------------------------------

// log on (0, 1] (the Box-Muller range) and a little beyond, against long double logl
// (64-bit significand, itself accurate to < 1 ulp of long double = 2^-11 ulp of double).
// Tolerance: fdlibm's log is < 1 ulp, i.e. relative error < eps; glibc's log is < 1 ulp too,
// so own vs libm differs by < 2 eps = 4.4e-16 (the brief's 4e-16 bound, in eps).
TEST(DrawsSpecialFunctions, LogWithinOneUlpOfLongDouble) {
  constexpr double kLogVsExact = kEps;
  constexpr double kLogVsLibm = 2 * kEps;
  const r123::Philox4x32 philox;
  double worst_exact = 0, worst_libm = 0;
  auto check = [&](double x) {
    const double own = internal::draw_log(x);
    const long double exact = std::log(static_cast<long double>(x));
    if (exact == 0) {
      EXPECT_EQ(own, 0.0);
      return;
    }
    worst_exact = std::max(worst_exact, double(std::abs((own - exact) / exact)));
    worst_libm = std::max(worst_libm, std::abs((own - std::log(x)) / std::log(x)));
  };
  for (std::uint32_t i = 0; i < 400000; ++i) {
    const auto w = philox({{i, 1, 2, 3}}, {{4, 5}});
    const std::uint64_t m = (std::uint64_t{w[0]} << 20) | (w[3] >> 12);
    const double v = (static_cast<double>(m) + 0.5) * 0x1p-52;  // the radius uniform
    check(v);
    check(std::ldexp(v, -static_cast<int>(w[1] % 60)));  // spread over binades down to 2^-61
    check(1.0 - std::ldexp(v, -static_cast<int>(w[2] % 50)));  // close to 1, where f is tiny
    check(0.5 + v);                                              // (0.5, 1.5): both branches
  }
  for (int e = -60; e <= 4; ++e) check(std::ldexp(1.0, e));  // powers of two: f = 0
  check(1.0);
  check(0x1p-53);
  check(1.0 - 0x1p-53);
  EXPECT_LE(worst_exact, kLogVsExact);
  EXPECT_LE(worst_libm, kLogVsLibm);
  RecordProperty("log_worst_relative_error_in_eps", std::to_string(worst_exact / kEps));
}

// sin/cos of the angle 2 pi (w + 1/2) 2^-32 against long double sinl/cosl of the same angle.
// Tolerances: the k_sin/k_cos kernels are < 1 ulp (<= eps/2 absolute on [-1, 1] after
// rounding) and the reduced argument y = 2 pi * frac carries <= 1.1e-16 of rounding and
// 2 pi's own representation error (3.9e-17 relative), so 2 eps absolute is ample; libm's
// cos(2 pi v) additionally rounds the unreduced argument (|theta| < 2 pi: half an ulp of
// 6.28 = 4.4e-16), hence the brief's 1e-15 (4.5 eps) against std::cos/std::sin.
TEST(DrawsSpecialFunctions, SinCosWithinTwoEpsOfLongDouble) {
  constexpr double kTrigVsExact = 2 * kEps;
  constexpr double kTrigVsLibm = 1e-15;
  const long double two_pi = 6.283185307179586476925286766559005768L;
  double worst_exact = 0, worst_libm = 0;
  auto check = [&](std::uint32_t w) {
    double s, c;
    internal::draw_sincos_turn(w, &s, &c);
    const long double theta = two_pi * ((static_cast<long double>(w) + 0.5L) * 0x1p-32L);
    worst_exact = std::max({worst_exact, double(std::abs(s - std::sin(theta))),
                            double(std::abs(c - std::cos(theta)))});
    const double theta_d = 2.0 * M_PI * ((w + 0.5) * 0x1p-32);
    worst_libm = std::max({worst_libm, std::abs(s - std::sin(theta_d)),
                           std::abs(c - std::cos(theta_d))});
  };
  const r123::Philox4x32 philox;
  for (std::uint32_t i = 0; i < 250000; ++i) {
    const auto w = philox({{i, 9, 9, 9}}, {{1, 2}});
    for (int q = 0; q < 4; ++q) check(w[q]);
  }
  // Quadrant edges: the reduction switches quadrant at w = 2^29 + q 2^30.
  for (std::uint32_t edge : {0u, 1u << 29, 1u << 30, 3u << 29, 1u << 31, 5u << 29, 3u << 30,
                             7u << 29})
    for (std::uint32_t d = 0; d < 4; ++d) {
      check(edge + d);
      check(edge - 1 - d);
    }
  EXPECT_LE(worst_exact, kTrigVsExact);
  EXPECT_LE(worst_libm, kTrigVsLibm);
  RecordProperty("trig_worst_abs_error_in_eps", std::to_string(worst_exact / kEps));
}

// ---- input checks (one per documented throw) --------------------------------------------

TEST(DrawsInput, RejectsNonPositiveLanes) {
  double z[1], u[1];
  EXPECT_THROW(draw_step_block(0, 0, 0, 0, 1, z, u), InputError);
}

TEST(DrawsInput, RejectsNormalsPerStepOutOfRange) {
  double z[1], u[1];
  EXPECT_THROW(draw_step_block(0, 0, 1, 0, -1, z, u), InputError);
  EXPECT_THROW(reference_step_draws(0, 0, 0, (1 << 17) + 1, z, u), InputError);
  // j = 0xFFFF (normals 2^17 - 1, 2^17) is the pair layout's tag: rejected.
  EXPECT_THROW(reference_step_draws(0, 0, 0, (1 << 17) - 1, z, u), InputError);
}

TEST(DrawsInput, RejectsStepBeyondCounterLayout) {
  double z[1], u[1];
  EXPECT_THROW(draw_step_block(0, 0, 1, 1ULL << 48, 1, z, u), InputError);
  EXPECT_NO_THROW(draw_step_block(0, 0, 1, (1ULL << 48) - 1, 1, z, u));
}

TEST(DrawsInput, RejectsNullOutputs) {
  double z[1], u[1];
  EXPECT_THROW(draw_step_block(0, 0, 1, 0, 1, nullptr, u), InputError);
  EXPECT_THROW(draw_step_block(0, 0, 1, 0, 1, z, nullptr), InputError);
  EXPECT_NO_THROW(draw_step_block(0, 0, 1, 0, 0, nullptr, u));
}

TEST(DrawsInput, RejectsUnsupportedPath) {
  for (auto path : {DrawKernelPath::avx2, DrawKernelPath::avx512}) {
    if (internal::draw_kernel_path_supported(path)) continue;
    double z[1], u[1];
    EXPECT_THROW(internal::draw_step_block_on(path, 0, 0, 1, 0, 1, z, u), InputError);
  }
}

}  // namespace
}  // namespace covop
