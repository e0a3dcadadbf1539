// Counter-based draws for the simulator; the contract (key, counter layout, word use,
// tail) is in covop/core/draws.hpp.
//
// Why this file is written the way it is:
//  * Bit-identity between the block kernel and the scalar reference rests on using only
//    correctly rounded IEEE operations (+, -, *, /, sqrt) and integer bit manipulation, in
//    the same order, in both. That is why log/sin/cos are our own (a vector libm would
//    round differently from the scalar libm) and why this file is compiled with
//    -ffp-contract=off (an FMA on one path and not the other changes the last bit).
//    No -ffast-math: reassociation would break exactly this.
//  * The kernel works on chunks of N lanes held in GCC vector types (N = 32 / 16 / 8 for
//    AVX-512 / AVX2 / SSE2); every operation is branch-free lane-wise (selects are blends,
//    Philox's 32x32->64 products are 64-bit lane multiplies of zero-extended words). The same body is compiled three times,
//    for x86-64 baseline (SSE2), AVX2 and AVX-512, and picked at run time by
//    __builtin_cpu_supports, so the library still runs on a CPU without AVX2.
#include "covop/core/draws.hpp"

#include <Random123/philox.h>

#include <bit>
#include <cstdint>
#include <cstring>
#include <string>

#include "covop/core/errors.hpp"

namespace covop {
namespace {

#if defined(__GNUC__)
#define COVOP_DRAWS_INLINE inline __attribute__((always_inline))
#else
#define COVOP_DRAWS_INLINE inline
#endif

constexpr std::uint64_t kMaxStep = std::uint64_t{1} << 48;  // 16 bits of counter word 3
constexpr int kMaxNormalsPerStep = (1 << 17) - 2;             // j <= 0xFFFE (0xFFFF: pair layout)
constexpr std::uint64_t kMaxPair = std::uint64_t{1} << 47;     // pair index p = k / 2, k < 2^48
constexpr std::uint32_t kPairTag = 0xFFFF0000u;                // counter word 3 high half

// Philox4x32-10 constants (Random123 philox.h: PHILOX_M4x32_0/1, PHILOX_W32_0/1).
constexpr std::uint32_t kPhiloxM0 = 0xD2511F53u;
constexpr std::uint32_t kPhiloxM1 = 0xCD9E8D57u;
constexpr std::uint32_t kPhiloxW0 = 0x9E3779B9u;
constexpr std::uint32_t kPhiloxW1 = 0xBB67AE85u;
constexpr int kPhiloxRounds = 10;

constexpr std::uint64_t kExponentOne = 0x3FF0000000000000ull;  // bits of 1.0
constexpr std::uint64_t kExponent2p52 = 0x4330000000000000ull;  // bits of 2^52
constexpr double k2p52 = 4503599627370496.0;
constexpr std::uint64_t kLow32 = 0xffffffffull;

// ---- scalar and vector lanes, one code ---------------------------------------------------
// Every numeric routine below is a template over a lane type: `double` (with uint64/int64
// integers) for the scalar reference, or a GCC vector of kChunk doubles for the kernel.
// The same expression tree is evaluated in both, element by element with correctly
// rounded IEEE operations, so the bits agree by construction (and by test).

// Lane vectors of N doubles / 64-bit integers (N = 8, 16 or 32 lanes, chosen per path).
template <int N> struct Vec {
  typedef double D __attribute__((vector_size(8 * N)));
  typedef std::uint64_t U __attribute__((vector_size(8 * N)));
  typedef std::int64_t I __attribute__((vector_size(8 * N)));
};

template <class D> struct LaneTypes;
template <> struct LaneTypes<double> {
  using U = std::uint64_t;
  using I = std::int64_t;
  static COVOP_DRAWS_INLINE double to_double(U bits) { return std::bit_cast<double>(bits); }
  static COVOP_DRAWS_INLINE U to_bits(double x) { return std::bit_cast<U>(x); }
  static COVOP_DRAWS_INLINE double sqrt(double x) { return __builtin_sqrt(x); }
};
template <int N> struct LaneTypesVec {
  using D = typename Vec<N>::D;
  using U = typename Vec<N>::U;
  using I = typename Vec<N>::I;
  static COVOP_DRAWS_INLINE D to_double(U bits) { return reinterpret_cast<D>(bits); }
  static COVOP_DRAWS_INLINE U to_bits(D x) { return reinterpret_cast<U>(x); }
  static COVOP_DRAWS_INLINE D sqrt(D x) {
    D r;  // element-wise; g++ turns it into sqrtpd / vsqrtpd (-fno-math-errno)
    for (int i = 0; i < N; ++i) r[i] = __builtin_sqrt(x[i]);
    return r;
  }
};
template <> struct LaneTypes<Vec<8>::D> : LaneTypesVec<8> {};
template <> struct LaneTypes<Vec<16>::D> : LaneTypesVec<16> {};
template <> struct LaneTypes<Vec<32>::D> : LaneTypesVec<32> {};

// Same-width integer <-> integer reinterpretation for scalars and GCC vectors alike.
template <class To, class From>
COVOP_DRAWS_INLINE To lane_cast(From x) {
  return (To)x;  // NOLINT: a C cast is the only spelling GCC vectors accept
}

// Word-to-double without an integer convert: for 0 <= n < 2^52, the double with bits
// (bits of 2^52) | n is 2^52 + n exactly (int64 -> double converts vectorize only on
// AVX-512DQ).
template <class D>
COVOP_DRAWS_INLINE D exact_small_integer(typename LaneTypes<D>::U n) {
  return LaneTypes<D>::to_double(n | kExponent2p52) - k2p52;
}

// ---- the three word -> number maps of the contract ------------------------------------

// v = (m + 1/2) 2^-52 with m = (w0 << 20) | (w3 >> 12). Built as (1 + m 2^-52) - 1, exact
// (Sterbenz), plus 2^-53: (2m + 1) 2^-53 has 53 significant bits, also exact.
template <class D>
COVOP_DRAWS_INLINE D radius_uniform(typename LaneTypes<D>::U w0, typename LaneTypes<D>::U w3) {
  const auto m = (w0 << 20) | (w3 >> 12);
  return (LaneTypes<D>::to_double(m | kExponentOne) - 1.0) + 0x1p-53;
}

// (w + 1/2) 2^-32, exact: w exactly, + 1/2 exactly, times a power of two.
template <class D>
COVOP_DRAWS_INLINE D word_uniform(typename LaneTypes<D>::U w) {
  return (exact_small_integer<D>(w) + 0.5) * 0x1p-32;
}

// ---- log: fdlibm e_log.c (Sun Microsystems 1993), general path ------------------------
// x = 2^k (1 + f) with sqrt(2)/2 < 1 + f < sqrt(2); s = f / (2 + f);
// log(1 + f) = f - hfsq + s (hfsq + R(s^2)), |R error| < 2^-58.45 (e_log.c comments).
// The special branches of e_log.c (x <= 0, Inf/NaN, subnormals, |f| < 2^-20) are dropped:
// the first three cannot occur here (x >= 2^-53), and the last is only a shortcut — the
// general path is as accurate there (tested in DrawsSpecialFunctions).
constexpr double kLn2Hi = 6.93147180369123816490e-01;  // 3fe62e42 fee00000
constexpr double kLn2Lo = 1.90821492927058770002e-10;  // 3dea39ef 35793c76
constexpr double kLg1 = 6.666666666666735130e-01;      // 3FE55555 55555593
constexpr double kLg2 = 3.999999999940941908e-01;      // 3FD99999 9997FA04
constexpr double kLg3 = 2.857142874366239149e-01;      // 3FD24924 94229359
constexpr double kLg4 = 2.222219843214978396e-01;      // 3FCC71C5 1D8E78AF
constexpr double kLg5 = 1.818357216161805012e-01;      // 3FC74664 96CB03DE
constexpr double kLg6 = 1.531383769920937332e-01;      // 3FC39A09 D078C69F
constexpr double kLg7 = 1.479819860511658591e-01;      // 3FC2F112 DF3E5244

template <class D>
COVOP_DRAWS_INLINE D log_kernel(D x) {
  using L = LaneTypes<D>;
  using U = typename L::U;
  using I = typename L::I;
  const U bits = L::to_bits(x);
  const I high = lane_cast<I>(bits >> 32);
  const U low = bits & kLow32;
  const I hx = high & 0x000fffff;
  const I i = (hx + 0x95f64) & 0x100000;  // 0x100000 iff the mantissa is >= sqrt(2)
  const I k = (high >> 20) - 1023 + (i >> 20);
  // Normalise x into [sqrt(2)/2, sqrt(2)).
  const D xn = L::to_double((lane_cast<U>(hx | (i ^ 0x3ff00000)) << 32) | low);
  const D f = xn - 1.0;
  const D dk = exact_small_integer<D>(lane_cast<U>(k + 1024)) - 1024.0;  // double(k)
  const D s = f / (2.0 + f);
  const D z = s * s;
  const D w = z * z;
  const D t1 = w * (kLg2 + w * (kLg4 + w * kLg6));
  const D t2 = z * (kLg1 + w * (kLg3 + w * (kLg5 + w * kLg7)));
  const D r = t2 + t1;
  const D hfsq = 0.5 * f * f;
  const I branch = (hx - 0x6147a) | (0x6b851 - hx);  // > 0: |f| large enough for hfsq form
  const D with_hfsq = dk * kLn2Hi - ((hfsq - (s * (hfsq + r) + dk * kLn2Lo)) - f);
  const D without = dk * kLn2Hi - ((s * (f - r) - dk * kLn2Lo) - f);
  return branch > 0 ? with_hfsq : without;
}

// ---- sin, cos on [-pi/4, pi/4]: FreeBSD msun k_sin.c / k_cos.c (y = 0 tails) -----------
constexpr double kS1 = -1.66666666666666324348e-01;  // 0xBFC55555, 0x55555549
constexpr double kS2 = 8.33333333332248946124e-03;   // 0x3F811111, 0x1110F8A6
constexpr double kS3 = -1.98412698298579493134e-04;  // 0xBF2A01A0, 0x19C161D5
constexpr double kS4 = 2.75573137070700676789e-06;   // 0x3EC71DE3, 0x57B1FE7D
constexpr double kS5 = -2.50507602534068634195e-08;  // 0xBE5AE5E6, 0x8A2B9CEB
constexpr double kS6 = 1.58969099521155010221e-10;   // 0x3DE5D93A, 0x5ACFD57C
constexpr double kC1 = 4.16666666666666019037e-02;   // 0x3FA55555, 0x5555554C
constexpr double kC2 = -1.38888888888741095749e-03;  // 0xBF56C16C, 0x16C15177
constexpr double kC3 = 2.48015872894767294178e-05;   // 0x3EFA01A0, 0x19CB1590
constexpr double kC4 = -2.75573143513906633035e-07;  // 0xBE927E4F, 0x809C52AD
constexpr double kC5 = 2.08757232129817482790e-09;   // 0x3E21EE9E, 0xBDB4B1C4
constexpr double kC6 = -1.13596475577881948265e-11;  // 0xBDA8FAE9, 0xBE8838D4
constexpr double kTwoPi = 6.28318530717958647692;

template <class D>
COVOP_DRAWS_INLINE D sin_kernel(D x) {
  const D z = x * x;
  const D w = z * z;
  const D r = kS2 + z * (kS3 + z * kS4) + z * w * (kS5 + z * kS6);
  const D v = z * x;
  return x + v * (kS1 + z * r);
}

template <class D>
COVOP_DRAWS_INLINE D cos_kernel(D x) {
  const D z = x * x;
  const D w = z * z;
  const D r = z * (kC1 + z * (kC2 + z * kC3)) + w * w * (kC4 + z * (kC5 + z * kC6));
  const D hz = 0.5 * z;
  const D one_minus_hz = 1.0 - hz;
  return one_minus_hz + (((1.0 - one_minus_hz) - hz) + z * r);
}

// theta = 2 pi v, v = (w + 1/2) 2^-32, is written q pi/2 + y with n = round(4 v) and
// q = n mod 4: v - n/4 is a multiple of 2^-33 below 1/8 in size, so exact, and only the
// product y = 2 pi (v - n/4) rounds. sin/cos of theta are then (+-)sin/cos of y.
template <class D>
COVOP_DRAWS_INLINE void sincos_turn(typename LaneTypes<D>::U w, D& sine, D& cosine) {
  using L = LaneTypes<D>;
  using U = typename L::U;
  const U n = (w + 0x20000000u) >> 30;  // 0 .. 4
  const D y = (word_uniform<D>(w) - 0.25 * exact_small_integer<D>(n)) * kTwoPi;
  const U q = n & 3u;
  const U s = L::to_bits(sin_kernel(y));
  const U c = L::to_bits(cos_kernel(y));
  // q = 0: (s, c); 1: (c, -s); 2: (-s, -c); 3: (-c, s) as (sin, cos). Branch-free.
  const U swap = U{} - (q & 1u);
  const U sin_sign = (q >> 1) << 63;
  const U cos_sign = (((q + 1u) >> 1) & 1u) << 63;
  sine = L::to_double(((c & swap) | (s & ~swap)) ^ sin_sign);
  cosine = L::to_double(((s & swap) | (c & ~swap)) ^ cos_sign);
}

// Box-Muller from one Philox4x32 output: the pair (r cos theta, r sin theta), and the
// switch uniform from word 2.
template <class D>
COVOP_DRAWS_INLINE void box_muller(typename LaneTypes<D>::U w0, typename LaneTypes<D>::U w1,
                                   typename LaneTypes<D>::U w2, typename LaneTypes<D>::U w3,
                                   D& z_cos, D& z_sin, D& uniform) {
  const D r = LaneTypes<D>::sqrt(-2.0 * log_kernel(radius_uniform<D>(w0, w3)));
  D s, c;
  sincos_turn<D>(w1, s, c);
  z_cos = r * c;
  z_sin = r * s;
  uniform = word_uniform<D>(w2);
}

// Pair layout: 32-bit radius uniform from word 0, angle from word 1, the two switch
// uniforms from words 2 and 3.
template <class D>
COVOP_DRAWS_INLINE void pair_box_muller(typename LaneTypes<D>::U w0, typename LaneTypes<D>::U w1,
                                        typename LaneTypes<D>::U w2, typename LaneTypes<D>::U w3,
                                        D& z_even, D& z_odd, D& u_even, D& u_odd) {
  const D r = LaneTypes<D>::sqrt(-2.0 * log_kernel(word_uniform<D>(w0)));
  D s, c;
  sincos_turn<D>(w1, s, c);
  z_even = r * c;
  z_odd = r * s;
  u_even = word_uniform<D>(w2);
  u_odd = word_uniform<D>(w3);
}

std::uint32_t pair_counter_word3(std::uint64_t pair) {
  return static_cast<std::uint32_t>(pair >> 32) | kPairTag;
}

void check_pair_arguments(const char* function, int lanes, std::uint64_t pair,
                          const double* normals, const double* uniforms) {
  const auto field = [function](const char* name) { return std::string(function) + ": " + name; };
  if (lanes < 1) throw InputError(field("lanes"), "must be >= 1, got " + std::to_string(lanes));
  if (pair >= kMaxPair)
    throw InputError(field("pair"),
                     "must be < 2^47 (counter layout), got " + std::to_string(pair));
  if (normals == nullptr) throw InputError(field("normals"), "must not be null");
  if (uniforms == nullptr) throw InputError(field("uniforms"), "must not be null");
}

std::uint32_t counter_word3(std::uint64_t step, int pair) {
  return static_cast<std::uint32_t>(step >> 32) | (static_cast<std::uint32_t>(pair) << 16);
}

// Strings are built only on failure: the good path is a few compares, no allocation.
void check_arguments(const char* function, int lanes, std::uint64_t step, int normals_per_step,
                     const double* normals, const double* uniforms) {
  const auto field = [function](const char* name) { return std::string(function) + ": " + name; };
  if (lanes < 1) throw InputError(field("lanes"), "must be >= 1, got " + std::to_string(lanes));
  if (normals_per_step < 0 || normals_per_step > kMaxNormalsPerStep)
    throw InputError(field("normals_per_step"),
                     "must be in [0, 2^17 - 2], got " + std::to_string(normals_per_step));
  if (step >= kMaxStep)
    throw InputError(field("step"),
                     "must be < 2^48 (counter layout), got " + std::to_string(step));
  if (normals_per_step > 0 && normals == nullptr)
    throw InputError(field("normals"), "must not be null when normals_per_step > 0");
  if (uniforms == nullptr) throw InputError(field("uniforms"), "must not be null");
}

// ---- the block kernel ------------------------------------------------------------------

template <int N> struct ChunkDraws {
  typename Vec<N>::D z_cos, z_sin, uniform;
};

// Philox4x32-10 on N lanes of 64-bit integers holding 32-bit words (so the 32x32 -> 64
// products need no unpacking): counters (t0 + i, ctr2, ctr3) for i < N, words in c0..c3.
template <int N>
COVOP_DRAWS_INLINE void philox_lanes(std::uint32_t key0, std::uint32_t key1, std::uint64_t t0,
                                     std::uint32_t ctr2, std::uint32_t ctr3,
                                     typename Vec<N>::U& c0, typename Vec<N>::U& c1,
                                     typename Vec<N>::U& c2, typename Vec<N>::U& c3) {
  using U = typename Vec<N>::U;
  U t;
  for (int i = 0; i < N; ++i) t[i] = static_cast<std::uint64_t>(i);  // folds to a constant
  t += t0;
  c0 = t & kLow32;
  c1 = t >> 32;
  c2 = U{} + ctr2;
  c3 = U{} + ctr3;
  std::uint64_t k0 = key0, k1 = key1;
  for (int round = 0; round < kPhiloxRounds; ++round) {
    const U p0 = c0 * std::uint64_t{kPhiloxM0};
    const U p1 = c2 * std::uint64_t{kPhiloxM1};
    c0 = (p1 >> 32) ^ c1 ^ k0;
    c1 = p1 & kLow32;
    c2 = (p0 >> 32) ^ c3 ^ k1;
    c3 = p0 & kLow32;
    k0 = (k0 + kPhiloxW0) & kLow32;
    k1 = (k1 + kPhiloxW1) & kLow32;
  }
}

// Call j of trajectories t0 .. t0 + N - 1 at one step: Philox, then Box-Muller. N is the
// path's chunk width: wide enough for independent dependency chains, narrow enough to stay
// in registers.
template <int N>
COVOP_DRAWS_INLINE void chunk_kernel(std::uint32_t key0, std::uint32_t key1, std::uint64_t t0,
                                     std::uint32_t ctr2, std::uint32_t ctr3, ChunkDraws<N>& out) {
  typename Vec<N>::U c0, c1, c2, c3;
  philox_lanes<N>(key0, key1, t0, ctr2, ctr3, c0, c1, c2, c3);
  box_muller<typename Vec<N>::D>(c0, c1, c2, c3, out.z_cos, out.z_sin, out.uniform);
}

// Pair layout: one call gives both steps of pair p (see draws.hpp).
template <int N> struct PairChunkDraws {
  typename Vec<N>::D z_even, z_odd, u_even, u_odd;
};

template <int N>
COVOP_DRAWS_INLINE void pair_chunk_kernel(std::uint32_t key0, std::uint32_t key1, std::uint64_t t0,
                                          std::uint32_t ctr2, std::uint32_t ctr3,
                                          PairChunkDraws<N>& out) {
  typename Vec<N>::U c0, c1, c2, c3;
  philox_lanes<N>(key0, key1, t0, ctr2, ctr3, c0, c1, c2, c3);
  pair_box_muller<typename Vec<N>::D>(c0, c1, c2, c3, out.z_even, out.z_odd, out.u_even, out.u_odd);
}

// Copies the first `count` lanes of a chunk vector to dst (a fixed-size copy, i.e. plain
// unaligned vector stores, when the chunk is full).
template <int N>
COVOP_DRAWS_INLINE void store_lanes(double* dst, const typename Vec<N>::D& v, int count) {
  if (count == N)
    std::memcpy(dst, &v, sizeof(v));
  else
    std::memcpy(dst, &v, sizeof(double) * static_cast<std::size_t>(count));
}

template <int N>
COVOP_DRAWS_INLINE void block_body(std::uint64_t seed, std::uint64_t first, int lanes,
                                   std::uint64_t step, int normals_per_step, double* normals,
                                   double* uniforms) {
  const auto key0 = static_cast<std::uint32_t>(seed);
  const auto key1 = static_cast<std::uint32_t>(seed >> 32);
  const auto ctr2 = static_cast<std::uint32_t>(step);
  const int pairs = normals_per_step == 0 ? 1 : (normals_per_step + 1) / 2;
  ChunkDraws<N> draws;
  for (int base = 0; base < lanes; base += N) {
    const int count = lanes - base < N ? lanes - base : N;
    const auto t0 = first + static_cast<std::uint64_t>(base);
    for (int j = 0; j < pairs; ++j) {
      chunk_kernel<N>(key0, key1, t0, ctr2, counter_word3(step, j), draws);
      if (j == 0) store_lanes<N>(uniforms + base, draws.uniform, count);
      if (2 * j < normals_per_step)
        store_lanes<N>(normals + std::size_t(2 * j) * lanes + base, draws.z_cos, count);
      if (2 * j + 1 < normals_per_step)
        store_lanes<N>(normals + std::size_t(2 * j + 1) * lanes + base, draws.z_sin, count);
    }
  }
}

template <int N>
COVOP_DRAWS_INLINE void pair_block_body(std::uint64_t seed, std::uint64_t first, int lanes,
                                        std::uint64_t pair, double* normals, double* uniforms) {
  const auto key0 = static_cast<std::uint32_t>(seed);
  const auto key1 = static_cast<std::uint32_t>(seed >> 32);
  const auto ctr2 = static_cast<std::uint32_t>(pair);
  const auto ctr3 = pair_counter_word3(pair);
  PairChunkDraws<N> draws;
  for (int base = 0; base < lanes; base += N) {
    const int count = lanes - base < N ? lanes - base : N;
    pair_chunk_kernel<N>(key0, key1, first + static_cast<std::uint64_t>(base), ctr2, ctr3, draws);
    store_lanes<N>(normals + base, draws.z_even, count);
    store_lanes<N>(normals + lanes + base, draws.z_odd, count);
    store_lanes<N>(uniforms + base, draws.u_even, count);
    store_lanes<N>(uniforms + lanes + base, draws.u_odd, count);
  }
}

// Chunk widths per path, measured with tools/bench_draws on an AMD Zen 5 (2 cores):
// AVX-512 32 lanes (4 zmm per variable), AVX2 16, SSE2 8.
void block_baseline(std::uint64_t seed, std::uint64_t first, int lanes, std::uint64_t step,
                    int normals_per_step, double* normals, double* uniforms) {
  block_body<8>(seed, first, lanes, step, normals_per_step, normals, uniforms);
}
void pair_baseline(std::uint64_t seed, std::uint64_t first, int lanes, std::uint64_t pair,
                   double* normals, double* uniforms) {
  pair_block_body<8>(seed, first, lanes, pair, normals, uniforms);
}

#if defined(__x86_64__) && defined(__GNUC__)
#define COVOP_DRAWS_X86 1
__attribute__((target("avx2"))) void block_avx2(std::uint64_t seed, std::uint64_t first,
                                                int lanes, std::uint64_t step,
                                                int normals_per_step, double* normals,
                                                double* uniforms) {
  block_body<16>(seed, first, lanes, step, normals_per_step, normals, uniforms);
}
__attribute__((target("avx2"))) void pair_avx2(std::uint64_t seed, std::uint64_t first, int lanes,
                                               std::uint64_t pair, double* normals,
                                               double* uniforms) {
  pair_block_body<16>(seed, first, lanes, pair, normals, uniforms);
}

__attribute__((target("avx512f,avx512vl,avx512dq,avx512bw,prefer-vector-width=512"))) void
block_avx512(std::uint64_t seed, std::uint64_t first, int lanes, std::uint64_t step,
             int normals_per_step, double* normals, double* uniforms) {
  block_body<32>(seed, first, lanes, step, normals_per_step, normals, uniforms);
}
__attribute__((target("avx512f,avx512vl,avx512dq,avx512bw,prefer-vector-width=512"))) void
pair_avx512(std::uint64_t seed, std::uint64_t first, int lanes, std::uint64_t pair,
            double* normals, double* uniforms) {
  pair_block_body<32>(seed, first, lanes, pair, normals, uniforms);
}
#else
#define COVOP_DRAWS_X86 0
#endif

using BlockFunction = void (*)(std::uint64_t, std::uint64_t, int, std::uint64_t, int, double*,
                               double*);

BlockFunction block_function(internal::DrawKernelPath path) {
  switch (path) {
#if COVOP_DRAWS_X86
    case internal::DrawKernelPath::avx512: return block_avx512;
    case internal::DrawKernelPath::avx2: return block_avx2;
#endif
    default: return block_baseline;
  }
}

using PairFunction = void (*)(std::uint64_t, std::uint64_t, int, std::uint64_t, double*, double*);

PairFunction pair_function(internal::DrawKernelPath path) {
  switch (path) {
#if COVOP_DRAWS_X86
    case internal::DrawKernelPath::avx512: return pair_avx512;
    case internal::DrawKernelPath::avx2: return pair_avx2;
#endif
    default: return pair_baseline;
  }
}

internal::DrawKernelPath select_path() {
#if COVOP_DRAWS_X86
  __builtin_cpu_init();
  if (internal::draw_kernel_path_supported(internal::DrawKernelPath::avx512))
    return internal::DrawKernelPath::avx512;
  if (internal::draw_kernel_path_supported(internal::DrawKernelPath::avx2))
    return internal::DrawKernelPath::avx2;
#endif
  return internal::DrawKernelPath::baseline;
}

}  // namespace

// ---- public functions --------------------------------------------------------------------

void reference_step_draws(std::uint64_t seed, std::uint64_t trajectory, std::uint64_t step,
                          int normals_per_step, double* normals, double* uniform) {
  check_arguments("reference_step_draws", 1, step, normals_per_step, normals, uniform);
  const r123::Philox4x32 philox;
  const r123::Philox4x32::key_type key = {
      {static_cast<std::uint32_t>(seed), static_cast<std::uint32_t>(seed >> 32)}};
  const int pairs = normals_per_step == 0 ? 1 : (normals_per_step + 1) / 2;
  for (int j = 0; j < pairs; ++j) {
    const r123::Philox4x32::ctr_type counter = {
        {static_cast<std::uint32_t>(trajectory), static_cast<std::uint32_t>(trajectory >> 32),
         static_cast<std::uint32_t>(step), counter_word3(step, j)}};
    const r123::Philox4x32::ctr_type word = philox(counter, key);
    double z_cos, z_sin, u;
    box_muller<double>(word[0], word[1], word[2], word[3], z_cos, z_sin, u);
    if (j == 0) *uniform = u;
    if (2 * j < normals_per_step) normals[2 * j] = z_cos;
    if (2 * j + 1 < normals_per_step) normals[2 * j + 1] = z_sin;
  }
}

void draw_step_block(std::uint64_t seed, std::uint64_t first_trajectory, int lanes,
                     std::uint64_t step, int normals_per_step, double* normals, double* uniforms) {
  static const BlockFunction selected = block_function(select_path());
  check_arguments("draw_step_block", lanes, step, normals_per_step, normals, uniforms);
  selected(seed, first_trajectory, lanes, step, normals_per_step, normals, uniforms);
}

void reference_pair_draws(std::uint64_t seed, std::uint64_t trajectory, std::uint64_t pair,
                          double* normals, double* uniforms) {
  check_pair_arguments("reference_pair_draws", 1, pair, normals, uniforms);
  const r123::Philox4x32 philox;
  const r123::Philox4x32::key_type key = {
      {static_cast<std::uint32_t>(seed), static_cast<std::uint32_t>(seed >> 32)}};
  const r123::Philox4x32::ctr_type counter = {
      {static_cast<std::uint32_t>(trajectory), static_cast<std::uint32_t>(trajectory >> 32),
       static_cast<std::uint32_t>(pair), pair_counter_word3(pair)}};
  const r123::Philox4x32::ctr_type word = philox(counter, key);
  pair_box_muller<double>(word[0], word[1], word[2], word[3], normals[0], normals[1], uniforms[0],
                          uniforms[1]);
}

void draw_pair_block(std::uint64_t seed, std::uint64_t first_trajectory, int lanes,
                     std::uint64_t pair, double* normals, double* uniforms) {
  static const PairFunction selected = pair_function(select_path());
  check_pair_arguments("draw_pair_block", lanes, pair, normals, uniforms);
  selected(seed, first_trajectory, lanes, pair, normals, uniforms);
}

namespace internal {

double draw_log(double x) { return log_kernel<double>(x); }

void draw_sincos_turn(std::uint32_t w, double* sine, double* cosine) {
  sincos_turn<double>(w, *sine, *cosine);
}

const char* to_string(DrawKernelPath path) {
  switch (path) {
    case DrawKernelPath::baseline: return "baseline";
    case DrawKernelPath::avx2: return "avx2";
    case DrawKernelPath::avx512: return "avx512";
  }
  return "unknown";
}

bool draw_kernel_path_supported(DrawKernelPath path) {
  switch (path) {
    case DrawKernelPath::baseline: return true;
#if COVOP_DRAWS_X86
    case DrawKernelPath::avx2: return __builtin_cpu_supports("avx2");
    case DrawKernelPath::avx512:
      return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vl") &&
             __builtin_cpu_supports("avx512dq") && __builtin_cpu_supports("avx512bw");
#endif
    default: return false;
  }
}

DrawKernelPath draw_kernel_path_selected() {
  static const DrawKernelPath path = select_path();
  return path;
}

void draw_step_block_on(DrawKernelPath path, std::uint64_t seed, std::uint64_t first_trajectory,
                        int lanes, std::uint64_t step, int normals_per_step, double* normals,
                        double* uniforms) {
  check_arguments("draw_step_block_on", lanes, step, normals_per_step, normals, uniforms);
  if (!draw_kernel_path_supported(path))
    throw InputError("draw_step_block_on: path",
                     std::string(to_string(path)) + " is not supported by this CPU");
  block_function(path)(seed, first_trajectory, lanes, step, normals_per_step, normals, uniforms);
}

void draw_pair_block_on(DrawKernelPath path, std::uint64_t seed, std::uint64_t first_trajectory,
                        int lanes, std::uint64_t pair, double* normals, double* uniforms) {
  check_pair_arguments("draw_pair_block_on", lanes, pair, normals, uniforms);
  if (!draw_kernel_path_supported(path))
    throw InputError("draw_pair_block_on: path",
                     std::string(to_string(path)) + " is not supported by this CPU");
  pair_function(path)(seed, first_trajectory, lanes, pair, normals, uniforms);
}

}  // namespace internal
}  // namespace covop
