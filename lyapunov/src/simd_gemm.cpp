// AVX2/FMA products for schur_pair.cpp (see simd_gemm.hpp). This translation unit is
// compiled with -mavx2 -mfma and includes nothing but the intrinsics: no inline function
// shared with the rest of the program is instantiated here with the wider instruction set.
#include "simd_gemm.hpp"

#if defined(COVOP_SIMD_GEMM)
#include <immintrin.h>

namespace covop::lyapunov::internal::simd {

void gemm_nn(int N, const double* A, const double* B, double* C, bool quasi_upper) {
  for (int j = 0; j < N; j += 4) {
    const double* b0 = B + static_cast<long>(j) * N;
    const double* b1 = b0 + N;
    const double* b2 = b1 + N;
    const double* b3 = b2 + N;
    for (int i = 0; i < N; i += 8) {
      __m256d c00 = _mm256_setzero_pd(), c01 = c00, c02 = c00, c03 = c00;
      __m256d c10 = c00, c11 = c00, c12 = c00, c13 = c00;
      // Quasi-upper-triangular A: A(r, k) = 0 for k < r - 1, so rows i.. need k >= i - 1.
      const int k0 = quasi_upper && i > 0 ? i - 1 : 0;
      const double* a = A + i + static_cast<long>(k0) * N;
      for (int k = k0; k < N; ++k, a += N) {
        const __m256d a0 = _mm256_loadu_pd(a), a1 = _mm256_loadu_pd(a + 4);
        __m256d b = _mm256_broadcast_sd(b0 + k);
        c00 = _mm256_fmadd_pd(a0, b, c00);
        c10 = _mm256_fmadd_pd(a1, b, c10);
        b = _mm256_broadcast_sd(b1 + k);
        c01 = _mm256_fmadd_pd(a0, b, c01);
        c11 = _mm256_fmadd_pd(a1, b, c11);
        b = _mm256_broadcast_sd(b2 + k);
        c02 = _mm256_fmadd_pd(a0, b, c02);
        c12 = _mm256_fmadd_pd(a1, b, c12);
        b = _mm256_broadcast_sd(b3 + k);
        c03 = _mm256_fmadd_pd(a0, b, c03);
        c13 = _mm256_fmadd_pd(a1, b, c13);
      }
      double* c = C + static_cast<long>(j) * N + i;
      _mm256_storeu_pd(c, c00);
      _mm256_storeu_pd(c + 4, c10);
      _mm256_storeu_pd(c + N, c01);
      _mm256_storeu_pd(c + N + 4, c11);
      _mm256_storeu_pd(c + 2 * N, c02);
      _mm256_storeu_pd(c + 2 * N + 4, c12);
      _mm256_storeu_pd(c + 3 * N, c03);
      _mm256_storeu_pd(c + 3 * N + 4, c13);
    }
  }
}

void gemm_nt_lower(int N, double alpha, const double* W, const double* F, double* C, bool accumulate,
                   bool quasi_upper) {
  const __m256d scale = _mm256_set1_pd(alpha);
  for (int j = 0; j < N; j += 4) {
    for (int i = j / 8 * 8; i < N; i += 8) {
      __m256d c00 = _mm256_setzero_pd(), c01 = c00, c02 = c00, c03 = c00;
      __m256d c10 = c00, c11 = c00, c12 = c00, c13 = c00;
      // Quasi-upper-triangular F: F(j', k) = 0 for k < j' - 1, so columns j.. need k >= j - 1.
      const int k0 = quasi_upper && j > 0 ? j - 1 : 0;
      const double* w = W + i + static_cast<long>(k0) * N;
      const double* f = F + j + static_cast<long>(k0) * N;
      for (int k = k0; k < N; ++k, w += N, f += N) {
        const __m256d a0 = _mm256_loadu_pd(w), a1 = _mm256_loadu_pd(w + 4);
        __m256d b = _mm256_broadcast_sd(f);
        c00 = _mm256_fmadd_pd(a0, b, c00);
        c10 = _mm256_fmadd_pd(a1, b, c10);
        b = _mm256_broadcast_sd(f + 1);
        c01 = _mm256_fmadd_pd(a0, b, c01);
        c11 = _mm256_fmadd_pd(a1, b, c11);
        b = _mm256_broadcast_sd(f + 2);
        c02 = _mm256_fmadd_pd(a0, b, c02);
        c12 = _mm256_fmadd_pd(a1, b, c12);
        b = _mm256_broadcast_sd(f + 3);
        c03 = _mm256_fmadd_pd(a0, b, c03);
        c13 = _mm256_fmadd_pd(a1, b, c13);
      }
      double* c = C + static_cast<long>(j) * N + i;
      const __m256d r[8] = {c00, c10, c01, c11, c02, c12, c03, c13};
      for (int t = 0; t < 8; ++t) {
        double* out = c + (t / 2) * N + (t % 2) * 4;
        const __m256d v = _mm256_mul_pd(scale, r[t]);
        _mm256_storeu_pd(out, accumulate ? _mm256_add_pd(_mm256_loadu_pd(out), v) : v);
      }
    }
  }
}

}  // namespace covop::lyapunov::internal::simd

#else

namespace covop::lyapunov::internal::simd {

// Built without the kernels (not x86-64, or the compiler lacks -mavx2 -mfma): enabled()
// is false and these are never called; plain loops keep the contract all the same.
void gemm_nn(int N, const double* A, const double* B, double* C, bool) {
  for (int j = 0; j < N; ++j)
    for (int i = 0; i < N; ++i) {
      double sum = 0;
      for (int k = 0; k < N; ++k) sum += A[static_cast<long>(k) * N + i] * B[static_cast<long>(j) * N + k];
      C[static_cast<long>(j) * N + i] = sum;
    }
}

void gemm_nt_lower(int N, double alpha, const double* W, const double* F, double* C, bool accumulate, bool) {
  for (int j = 0; j < N; ++j)
    for (int i = j; i < N; ++i) {
      double sum = 0;
      for (int k = 0; k < N; ++k) sum += W[static_cast<long>(k) * N + i] * F[static_cast<long>(k) * N + j];
      double& c = C[static_cast<long>(j) * N + i];
      c = accumulate ? c + alpha * sum : alpha * sum;
    }
}

}  // namespace covop::lyapunov::internal::simd

#endif
