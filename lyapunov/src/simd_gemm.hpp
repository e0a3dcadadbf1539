#pragma once
// Internal to the lyapunov library: AVX2/FMA matrix products for the congruences of the
// matrix-free second-moment operators (schur_pair.cpp), chosen at run time.
//
// The portable build targets baseline x86-64 (SSE2), where Eigen's products run at about
// a third of what the same core does with 256-bit fused multiply-adds. These kernels are
// compiled for AVX2 + FMA in a translation unit of their own (simd_gemm.cpp) that uses
// raw pointers only, so that no inline function of Eigen or the standard library is
// compiled twice with different instruction sets; they run only when the processor
// reports both features (and COVOP_NO_SIMD is not set in the environment).
//
// Layout: square N x N column-major matrices with leading dimension N, N a multiple of 8
// (callers zero-pad to that size; the padding stays zero through the products).

namespace covop::lyapunov::internal::simd {

/// Whether the AVX2/FMA kernels run (processor support, not disabled by COVOP_NO_SIMD).
bool enabled();
/// For tests: force the portable path (false) or the kernels (true, only where supported).
/// Returns the previous setting.
bool set_enabled(bool on);

/// Padded size: n rounded up to a multiple of 8.
inline int padded(int n) { return (n + 7) / 8 * 8; }

/// C = A B (N x N, C distinct from A and B). `quasi_upper`: A is quasi-upper-triangular
/// (A(i, k) = 0 for k < i - 1, a real Schur form), and those zeros are skipped.
void gemm_nn(int N, const double* A, const double* B, double* C, bool quasi_upper = false);
/// The lower block triangle of C = alpha W F^T (accumulate = false) or C += alpha W F^T:
/// every 8 x 4 tile (rows i..i+7, columns j..j+3) with i + 7 >= j, which covers the lower
/// triangle (tiles wholly above the diagonal are left untouched).
/// `quasi_upper`: F is quasi-upper-triangular, and its zeros are skipped.
void gemm_nt_lower(int N, double alpha, const double* W, const double* F, double* C, bool accumulate,
                   bool quasi_upper = false);

}  // namespace covop::lyapunov::internal::simd
