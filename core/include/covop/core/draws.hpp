#pragma once
// Counter-based random draws for the simulator. For trajectory t and step k,
// the noise normals z_{t,k,0..n-1} and the switch uniform u_{t,k} are pure functions of
// (seed, t, k): the same bits for any thread count, any lane blocking, any order of
// evaluation (docs/theory.md §4).
//
// Reproducibility contract (changing any line below changes every simulation result):
//  * Generator: Random123 Philox4x32-10 (r123::Philox4x32), one call per pair of normals.
//  * Key     = {seed & 0xffffffff, seed >> 32}.
//  * Counter = {t & 0xffffffff, t >> 32, k & 0xffffffff, (k >> 32) | (j << 16)} for the
//    j-th call of step k (j = 0 .. ceil(n/2) - 1, at least one call); hence k < 2^48 and
//    n <= 2^17 - 2 (checked; j = 0xFFFF is reserved for the pair layout below).
//  * Call j returns words (w0, w1, w2, w3). Box-Muller on
//      radius uniform  v = (m + 1/2) 2^-52,  m = (w0 << 20) | (w3 >> 12)  (52 bits),
//      angle           theta = 2 pi (w1 + 1/2) 2^-32,
//      r = sqrt(-2 log v),  z_{2j} = r cos(theta),  z_{2j+1} = r sin(theta) (if 2j+1 < n).
//  * The switch uniform is u = (w2 + 1/2) 2^-32 from call j = 0 (word 2 of later calls
//    is unused). u lies in [2^-33, 1 - 2^-33], strictly inside (0, 1).
//  * log, sin and cos are this library's own routines (internal::draw_log,
//    internal::draw_sincos_turn below: the fdlibm/FreeBSD msun kernels, < 1 ulp), not the
//    platform libm, so the bits do not depend on the C library either.
//
// Tail: v >= 2^-53, so |z| <= r <= sqrt(106 ln 2) = 8.572; the mass of N(0,1) lost beyond
// that is P(R > 8.572) = 2^-53 ~ 1.1e-16 per pair — invisible at any feasible sample size.
// (The pair layout below uses a 32-bit radius uniform and cuts at 6.764 instead.)
//
// Pair layout (draw_pair_block / reference_pair_draws; the scalar simulator's stream, one
// normal and one uniform per step): one Philox call gives steps k = 2p and 2p + 1 of
// trajectory t.
//  * Key as above. Counter = {t & 0xffffffff, t >> 32, p & 0xffffffff, (p >> 32) | 0xFFFF0000}
//    for pair p < 2^47 (checked). Word 3's high half 0xFFFF is a value the per-step
//    layout never uses (there j <= 0xFFFE), so the two layouts never share a counter.
//  * Words (w0, w1, w2, w3): radius uniform v = (w0 + 1/2) 2^-32 (32 bits), angle
//    theta = 2 pi (w1 + 1/2) 2^-32, r = sqrt(-2 log v);
//      z_{t,2p} = r cos(theta),   z_{t,2p+1} = r sin(theta),
//      u_{t,2p} = (w2 + 1/2) 2^-32,  u_{t,2p+1} = (w3 + 1/2) 2^-32.
//  * Same own log/sincos routines as above.
//  * Tail: v >= 2^-33, so |z| <= r <= sqrt(66 ln 2) = 6.764; the N(0,1) pair mass lost
//    beyond is P(R > 6.764) = exp(-6.764^2 / 2) = 2^-33 ~ 1.2e-10 per pair: far below any
//    Monte Carlo error the simulator reports (10^7 trajectory-steps would see ~6e-4 such
//    pairs); the hidden-overflow mass the simulator measures lies at 4.13 sigma.
//  * z_{t,2p} and z_{t,2p+1} share one radius: they are independent N(0,1) (Box-Muller's
//    pair), as are the two uniforms; nothing is reused across pairs.
//
// The kernel fills whole lane blocks (consecutive trajectories in lockstep) so that the
// Philox rounds and the Box-Muller transform vectorize (AVX-512, AVX2 or SSE2, chosen at
// run time); it is the only translation unit that uses hand-written vector math, it is
// compiled with -ffp-contract=off (no FMA contraction, so every path rounds alike), and
// its output is tested to be bit-identical to the scalar reference `reference_step_draws`
// on every path the CPU offers.
#include <cstdint>

namespace covop {

/// One step's draws for `lanes` consecutive trajectories first_trajectory, +1, ...:
/// normals[j * lanes + lane] (j < normals_per_step) ~ N(0, 1) and uniforms[lane] in (0, 1).
/// Throws InputError if lanes < 1, normals_per_step outside [0, 2^17 - 2], step >= 2^48, or a
/// needed pointer is null (normals may be null when normals_per_step == 0).
/// Cost per lane and normal pair (tools/bench_draws, one AMD Zen 5 core): 3.9 ns on the
/// AVX-512 path, 12 ns AVX2, 22 ns SSE2; lanes are done in chunks of 32/16/8, so lane counts
/// that are multiples of 32 waste nothing. No allocation.
void draw_step_block(std::uint64_t seed, std::uint64_t first_trajectory, int lanes,
                     std::uint64_t step, int normals_per_step, double* normals, double* uniforms);

/// Pair layout (see above): both steps 2 pair and 2 pair + 1 of `lanes` consecutive
/// trajectories from one Philox call each: normals[h * lanes + lane] = z_{t, 2 pair + h},
/// uniforms[h * lanes + lane] = u_{t, 2 pair + h} (h = 0, 1; 2 lanes entries each). Half the
/// Philox calls and Box-Muller transforms of draw_step_block per step (tools/bench_draws, one
/// AMD Zen 5 core: 1.9 ns per lane-step on AVX-512, 6.1 AVX2, 11 SSE2). Throws InputError if
/// lanes < 1, pair >= 2^47 or a pointer is null. No allocation.
void draw_pair_block(std::uint64_t seed, std::uint64_t first_trajectory, int lanes,
                     std::uint64_t pair, double* normals, double* uniforms);

/// The scalar reference of draw_pair_block for one trajectory: normals[0..1], uniforms[0..1].
void reference_pair_draws(std::uint64_t seed, std::uint64_t trajectory, std::uint64_t pair,
                          double* normals, double* uniforms);

/// The scalar reference of draw_step_block for one trajectory (tests compare them); this is
/// the definition of the draws, written straight from the contract above.
void reference_step_draws(std::uint64_t seed, std::uint64_t trajectory, std::uint64_t step,
                          int normals_per_step, double* normals, double* uniform);

namespace internal {

/// Natural log for positive normal finite x (fdlibm e_log.c without its special-case
/// branches; error < 1 ulp). Used for the Box-Muller radius; exposed for accuracy tests.
double draw_log(double x);

/// sin and cos of 2 pi (w + 1/2) 2^-32, reduced exactly to [-pi/4, pi/4] on the integer w
/// and evaluated with the FreeBSD msun k_sin/k_cos kernels; absolute error < 3e-16.
void draw_sincos_turn(std::uint32_t w, double* sine, double* cosine);

/// The instruction-set paths of the block kernel. All give identical bits.
enum class DrawKernelPath { baseline, avx2, avx512 };
const char* to_string(DrawKernelPath path);
bool draw_kernel_path_supported(DrawKernelPath path);
/// The path draw_step_block uses on this CPU (the widest supported).
DrawKernelPath draw_kernel_path_selected();
/// draw_step_block on a given path (tests and benchmarks); the path must be supported.
void draw_step_block_on(DrawKernelPath path, std::uint64_t seed, std::uint64_t first_trajectory,
                        int lanes, std::uint64_t step, int normals_per_step, double* normals,
                        double* uniforms);

/// draw_pair_block on a given path (tests and benchmarks); the path must be supported.
void draw_pair_block_on(DrawKernelPath path, std::uint64_t seed, std::uint64_t first_trajectory,
                        int lanes, std::uint64_t pair, double* normals, double* uniforms);

}  // namespace internal

}  // namespace covop
