covop_add_library(lyapunov
  SOURCES src/stein.cpp src/operator.cpp src/generalized.cpp src/stability.cpp src/schur_pair.cpp src/paper.cpp src/markov.cpp src/markov_critical.cpp src/region.cpp src/tilt.cpp src/simd_gemm.cpp src/jump.cpp src/jump_iid.cpp src/switch_run.cpp
  PUBLIC_DEPS covop::core)
if(COVOP_WITH_SPECTRA)
  target_link_libraries(covop_lyapunov PRIVATE Spectra::Spectra)
  target_compile_definitions(covop_lyapunov PRIVATE COVOP_WITH_SPECTRA=1)
endif()
find_package(Threads REQUIRED)
target_link_libraries(covop_lyapunov PUBLIC Threads::Threads)
# The congruence kernels (src/simd_gemm.hpp): AVX2 + FMA in their own translation unit,
# chosen at run time, so the library still runs on any x86-64 (and elsewhere without them).
include(CheckCXXCompilerFlag)
check_cxx_compiler_flag("-mavx2 -mfma" COVOP_HAVE_AVX2_FLAGS)
if(COVOP_HAVE_AVX2_FLAGS AND CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64|amd64)$")
  set_source_files_properties(src/simd_gemm.cpp PROPERTIES COMPILE_OPTIONS "-mavx2;-mfma")
  target_compile_definitions(covop_lyapunov PRIVATE COVOP_SIMD_GEMM=1)
endif()
