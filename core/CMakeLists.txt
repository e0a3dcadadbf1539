find_path(RANDOM123_INCLUDE_DIR Random123/philox.h REQUIRED)
configure_file(include/covop/core/version.hpp.in ${CMAKE_CURRENT_BINARY_DIR}/generated/covop/core/version.hpp @ONLY)
covop_add_library(core
  SOURCES src/errors.cpp src/text.cpp src/summary.cpp src/linalg.cpp src/json_io.cpp src/spec.cpp src/random.cpp src/switching.cpp src/switch_estimators.cpp src/draws.cpp src/simulator.cpp src/statistics.cpp src/network.cpp
  PUBLIC_DEPS Eigen3::Eigen nlohmann_json::nlohmann_json)
target_include_directories(covop_core PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_BINARY_DIR}/generated>)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/generated/covop/core/version.hpp DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/covop/core)
target_include_directories(covop_core SYSTEM PRIVATE ${RANDOM123_INCLUDE_DIR})
# The draw kernel: bit-identical across its SSE2/AVX2/AVX-512 paths and its scalar
# reference only without FMA contraction; -fno-math-errno lets sqrt vectorize (its argument
# is never negative); -Wno-psabi silences notes about the ABI of its internal vector types.
# Confined to this one file; no -ffast-math anywhere.
set_source_files_properties(src/draws.cpp PROPERTIES COMPILE_OPTIONS "-O3;-ffp-contract=off;-fno-math-errno;-Wno-psabi")
# The simulator's scalar lane kernel is compiled for baseline x86-64, AVX2 and AVX-512 and
# picked at run time; -ffp-contract=off keeps the wider targets from contracting a*b+c into
# FMAs (all paths must round alike, like the baseline that has no FMA); -fno-math-errno lets
# sqrt vectorize (errno is never read). Neither changes a value.
set_source_files_properties(src/simulator.cpp PROPERTIES COMPILE_OPTIONS "-ffp-contract=off;-fno-math-errno")
