# libFuzzer targets for covop's input parsers (specs and verify batches). A separate small
# project: it needs clang (-fsanitize=fuzzer) and compiles only the parser sources, with
# AddressSanitizer and UndefinedBehaviorSanitizer. Driven by tests/fuzz/run-fuzzers.
#   CXX=clang++ cmake -S tests/fuzz -B build-fuzz && cmake --build build-fuzz
cmake_minimum_required(VERSION 3.25)
project(covop_fuzz LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "covop fuzzers need clang++ (libFuzzer): configure with CXX=clang++")
endif()
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.10 REQUIRED)

set(ROOT ${CMAKE_CURRENT_SOURCE_DIR}/../..)
set(SAN -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
set(PARSER_SOURCES ${ROOT}/core/src/errors.cpp ${ROOT}/core/src/text.cpp ${ROOT}/core/src/linalg.cpp
    ${ROOT}/core/src/json_io.cpp ${ROOT}/core/src/spec.cpp ${ROOT}/core/src/network.cpp)

# The parsers once, shared by both targets (-fsanitize=fuzzer-no-link: coverage without main).
add_library(covop_parsers OBJECT ${PARSER_SOURCES} ${ROOT}/apps/covop/batch.cpp)
# (lyapunov's headers for the verdict types verify.hpp declares with; no lyapunov source is compiled.)
target_include_directories(covop_parsers PUBLIC ${ROOT}/core/include ${ROOT}/lyapunov/include ${ROOT}/apps/covop)
target_link_libraries(covop_parsers PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json)
target_compile_options(covop_parsers PUBLIC -O1 -gline-tables-only -fsanitize=fuzzer-no-link,address,undefined
                       -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
foreach(target fuzz_spec fuzz_batch)
  add_executable(${target} ${target}.cpp)
  target_link_libraries(${target} PRIVATE covop_parsers)
  target_compile_options(${target} PRIVATE ${SAN})
  target_link_options(${target} PRIVATE ${SAN})
endforeach()
