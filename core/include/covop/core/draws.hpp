#pragma once
/** \file
 * \brief Counter-based random draws for the simulator: the reproducibility contract, the
 * vectorized block kernels and their scalar references.
 *
 * For trajectory \f$t\f$ and step \f$k\f$, the noise normals \f$z_{t,k,0}, \dots, z_{t,k,n-1}\f$ and
 * the switch uniform \f$u_{t,k}\f$ are pure functions of \f$(\mathrm{seed}, t, k)\f$: the same bits
 * for any thread count, any lane blocking, any order of evaluation (docs/theory.md §4).
 *
 * **Reproducibility contract** (changing any line below changes every simulation result):
 * - Generator: Random123 Philox4x32-10 (`r123::Philox4x32`), one call per pair of normals.
 * - Key = `{seed & 0xffffffff, seed >> 32}`.
 * - Counter = `{t & 0xffffffff, t >> 32, k & 0xffffffff, (k >> 32) | (j << 16)}` for the
 *   \f$j\f$-th call of step \f$k\f$ (\f$j = 0, \dots, \lceil n/2 \rceil - 1\f$, at least one call);
 *   hence \f$k < 2^{48}\f$ and \f$n \le 2^{17} - 2\f$ (checked; `j = 0xFFFF` is reserved for the
 *   pair layout below).
 * - Call \f$j\f$ returns words \f$(w_0, w_1, w_2, w_3)\f$. Box-Muller on the radius uniform
 *   \f$v = (m + 1/2)\,2^{-52}\f$, \f$m\f$ = `(w0 << 20) | (w3 >> 12)` (52 bits), and the angle
 *   \f$\theta = 2\pi\,(w_1 + 1/2)\,2^{-32}\f$:
 *   \f[ r = \sqrt{-2 \log v}, \qquad z_{2j} = r \cos\theta, \qquad
 *       z_{2j+1} = r \sin\theta \quad (\mbox{if } 2j+1 < n). \f]
 * - The switch uniform is \f$u = (w_2 + 1/2)\,2^{-32}\f$ from call \f$j = 0\f$ (word 2 of later
 *   calls is unused). \f$u\f$ lies in \f$[2^{-33}, 1 - 2^{-33}]\f$, strictly inside \f$(0, 1)\f$.
 * - \f$\log\f$, \f$\sin\f$ and \f$\cos\f$ are this library's own routines (`internal::draw_log`,
 *   `internal::draw_sincos_turn` below: the fdlibm/FreeBSD msun kernels, < 1 ulp), not the
 *   platform libm, so the bits do not depend on the C library either.
 *
 * Tail: \f$v \ge 2^{-53}\f$, so \f$|z| \le r \le \sqrt{106 \ln 2} = 8.572\f$; the mass of
 * \f$\mathcal{N}(0,1)\f$ lost beyond that is \f$P(R > 8.572) = 2^{-53} \approx 1.1 \cdot 10^{-16}\f$
 * per pair — invisible at any feasible sample size. (The pair layout below uses a 32-bit
 * radius uniform and cuts at 6.764 instead.)
 *
 * **Pair layout** (draw_pair_block / reference_pair_draws; the scalar simulator's stream, one
 * normal and one uniform per step): one Philox call gives steps \f$k = 2p\f$ and \f$2p + 1\f$ of
 * trajectory \f$t\f$.
 * - Key as above. Counter = `{t & 0xffffffff, t >> 32, p & 0xffffffff, (p >> 32) | 0xFFFF0000}`
 *   for pair \f$p < 2^{47}\f$ (checked). Word 3's high half `0xFFFF` is a value the per-step
 *   layout never uses (there `j <= 0xFFFE`), so the two layouts never share a counter.
 * - Words \f$(w_0, w_1, w_2, w_3)\f$: radius uniform \f$v = (w_0 + 1/2)\,2^{-32}\f$ (32 bits), angle
 *   \f$\theta = 2\pi\,(w_1 + 1/2)\,2^{-32}\f$, \f$r = \sqrt{-2 \log v}\f$;
 *   \f[ z_{t,2p} = r \cos\theta, \quad z_{t,2p+1} = r \sin\theta, \quad
 *       u_{t,2p} = (w_2 + 1/2)\,2^{-32}, \quad u_{t,2p+1} = (w_3 + 1/2)\,2^{-32}. \f]
 * - Same own \f$\log\f$/sincos routines as above.
 * - Tail: \f$v \ge 2^{-33}\f$, so \f$|z| \le r \le \sqrt{66 \ln 2} = 6.764\f$; the
 *   \f$\mathcal{N}(0,1)\f$ pair mass lost beyond is
 *   \f$P(R > 6.764) = \exp(-6.764^2 / 2) = 2^{-33} \approx 1.2 \cdot 10^{-10}\f$ per pair: far
 *   below any Monte Carlo error the simulator reports (\f$10^7\f$ trajectory-steps would see
 *   \f$\approx 6 \cdot 10^{-4}\f$ such pairs); the hidden-overflow mass the simulator measures
 *   lies at \f$4.13\,\sigma\f$.
 * - \f$z_{t,2p}\f$ and \f$z_{t,2p+1}\f$ share one radius: they are independent
 *   \f$\mathcal{N}(0,1)\f$ (Box-Muller's pair), as are the two uniforms; nothing is reused
 *   across pairs.
 *
 * The kernel fills whole lane blocks (consecutive trajectories in lockstep) so that the
 * Philox rounds and the Box-Muller transform vectorize (AVX-512, AVX2 or SSE2, chosen at
 * run time); it is the only translation unit that uses hand-written vector math, it is
 * compiled with `-ffp-contract=off` (no FMA contraction, so every path rounds alike), and
 * its output is tested to be bit-identical to the scalar reference `reference_step_draws`
 * on every path the CPU offers.
 */
#include <cstdint>

namespace covop {

/// One step's draws for `lanes` consecutive trajectories first_trajectory, +1, ...:
/// `normals[j * lanes + lane]` (j < normals_per_step) \f$\sim \mathcal{N}(0, 1)\f$ and
/// `uniforms[lane]` in \f$(0, 1)\f$.
/// Throws InputError if lanes < 1, normals_per_step outside \f$[0, 2^{17} - 2]\f$,
/// step \f$\ge 2^{48}\f$, or a needed pointer is null (normals may be null when
/// normals_per_step == 0).
/// Cost per lane and normal pair (tools/bench_draws, one AMD Zen 5 core): 3.9 ns on the
/// AVX-512 path, 12 ns AVX2, 22 ns SSE2; lanes are done in chunks of 32/16/8, so lane counts
/// that are multiples of 32 waste nothing. No allocation.
void draw_step_block(std::uint64_t seed, std::uint64_t first_trajectory, int lanes,
                     std::uint64_t step, int normals_per_step, double* normals, double* uniforms);

/// Pair layout (see the file description): both steps \f$2\,\mathrm{pair}\f$ and
/// \f$2\,\mathrm{pair} + 1\f$ of `lanes` consecutive trajectories from one Philox call each:
/// `normals[h * lanes + lane]` \f$= z_{t,\,2\,\mathrm{pair} + h}\f$,
/// `uniforms[h * lanes + lane]` \f$= u_{t,\,2\,\mathrm{pair} + h}\f$ (\f$h = 0, 1\f$; 2 lanes
/// entries each). Half the
/// Philox calls and Box-Muller transforms of draw_step_block per step (tools/bench_draws, one
/// AMD Zen 5 core: 1.9 ns per lane-step on AVX-512, 6.1 AVX2, 11 SSE2). Throws InputError if
/// lanes < 1, pair \f$\ge 2^{47}\f$ or a pointer is null. No allocation.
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
