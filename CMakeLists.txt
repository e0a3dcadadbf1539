cmake_minimum_required(VERSION 3.25)
project(covop VERSION 0.1.0
        DESCRIPTION "Mean-square stability, gain design and verification for loops with intermittent observations and finite-capacity channels"
        LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# Tests by default only when covop is the top-level project (not when a parent project
# includes it with add_subdirectory or FetchContent).
option(COVOP_BUILD_TESTS "Build covop's tests" ${PROJECT_IS_TOP_LEVEL})
option(COVOP_WITH_SPECTRA "Use Spectra (Arnoldi) for spectral radii of large operators" ON)
option(COVOP_WITH_MPI "covop verify splits batches across MPI ranks (Open MPI) when MPI is found" ON)
# Opt-in: code tuned to this machine's CPU. The large-n operator products are dense matrix
# products, 2-3x faster with AVX2/FMA than with the x86-64 baseline (SSE2). Off by default:
# Eigen's object layout depends on the vector width, so every program that links covop's
# libraries must then be compiled with the same flag (a mismatch crashes), and FMA changes
# the rounding that some bit-for-bit tests pin down.
option(COVOP_NATIVE "Compile for this machine's CPU (-march=native)" OFF)

# All dependencies come from Debian packages (scripts/install-deps); nothing is downloaded.
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(CLI11 2.1 REQUIRED)
# design/: NLopt (gain optimisation, C API through nlopt.hpp) and Ceres (least squares).
find_package(NLopt 2.6 CONFIG REQUIRED)
find_package(Ceres 2.0 REQUIRED)
if(COVOP_WITH_SPECTRA)
  find_package(spectra 1.0 QUIET)
  if(NOT spectra_FOUND)
    message(STATUS "covop: Spectra not found; large operators use the built-in Arnoldi iteration")
    set(COVOP_WITH_SPECTRA OFF)
  endif()
endif()

if(COVOP_WITH_MPI)
  find_package(MPI COMPONENTS CXX QUIET)
  if(NOT MPI_CXX_FOUND)
    message(STATUS "covop: MPI not found; covop verify runs in one process (threads only)")
    set(COVOP_WITH_MPI OFF)
  else()
    message(STATUS "covop: covop verify uses MPI ${MPI_CXX_VERSION}")
  endif()
endif()

# Warnings for covop's own targets (not for projects that include covop): an interface
# target each of them links privately. COVOP_WERROR turns them into errors (scripts/test
# does, so CI guards the warning-free build).
option(COVOP_WERROR "Treat warnings in covop's own code as errors" OFF)
add_library(covop_warnings INTERFACE)
target_compile_options(covop_warnings INTERFACE -Wall -Wextra -Wpedantic $<$<BOOL:${COVOP_WERROR}>:-Werror>)
# g++ 12's -Wmaybe-uninitialized fires inside Eigen's inlined packet loads (a known false
# positive whose sites move with inlining): reported, never fatal.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  target_compile_options(covop_warnings INTERFACE $<$<BOOL:${COVOP_WERROR}>:-Wno-error=maybe-uninitialized>)
endif()
# g++ 12 reports false positives inside Eigen's aligned allocator and std::string (PR 105329).
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  target_compile_options(covop_warnings INTERFACE -Wno-use-after-free -Wno-restrict)
endif()
if(COVOP_NATIVE)
  include(CheckCXXCompilerFlag)
  check_cxx_compiler_flag(-march=native COVOP_HAS_MARCH_NATIVE)
  if(COVOP_HAS_MARCH_NATIVE)
    # Global on purpose: Eigen's object layout depends on the vector width, so everything
    # in the build must agree.
    add_compile_options(-march=native)
    # g++ 12 warns about AVX-512 intrinsics inside Eigen's kernels (a false positive).
    if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
      target_compile_options(covop_warnings INTERFACE -Wno-maybe-uninitialized)
    endif()
  else()
    message(STATUS "covop: the compiler does not accept -march=native; building for its default target")
  endif()
endif()

include(GNUInstallDirs)
include(cmake/CovopLibrary.cmake)
add_subdirectory(core)
add_subdirectory(lyapunov)
add_subdirectory(design)
add_subdirectory(apps)

# The Python package (pybind11), on when pybind11 and the interpreter's headers are found.
# Debian's interpreter first: its numpy and pytest are what scripts/install-deps installs.
if(NOT DEFINED Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python3_EXECUTABLE /usr/bin/python3)
endif()
find_package(Python3 COMPONENTS Interpreter Development.Module QUIET)
find_package(pybind11 CONFIG QUIET)
set(covop_python_default OFF)
if(Python3_FOUND AND pybind11_FOUND)
  set(covop_python_default ON)
endif()
option(COVOP_PYTHON "Build the Python package (pybind11)" ${covop_python_default})
if(COVOP_PYTHON)
  if(NOT (Python3_FOUND AND pybind11_FOUND))
    message(FATAL_ERROR "covop: COVOP_PYTHON needs python3-dev and pybind11-dev (scripts/install-deps)")
  endif()
  message(STATUS "covop: Python package for ${Python3_EXECUTABLE} (${Python3_VERSION})")
  add_subdirectory(python)
endif()

install(EXPORT covopTargets NAMESPACE covop:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/covop)
include(CMakePackageConfigHelpers)
configure_package_config_file(cmake/covopConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/covopConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/covop)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/covopConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/covopConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/covopConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/covop)

# `make docs`: the API reference from the public headers (Doxygen, Debian `doxygen`),
# into build/docs/html; the README is its main page.
find_package(Doxygen QUIET)
if(DOXYGEN_FOUND)
  set(DOXYGEN_PROJECT_NAME "covop")
  set(DOXYGEN_PROJECT_BRIEF "Exact mean-square stability, gain design and verification for loops with losses")
  set(DOXYGEN_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/docs)
  set(DOXYGEN_USE_MDFILE_AS_MAINPAGE ${PROJECT_SOURCE_DIR}/README.md)
  set(DOXYGEN_EXTRACT_ALL YES)
  set(DOXYGEN_WARN_IF_UNDOCUMENTED NO)
  set(DOXYGEN_GENERATE_LATEX NO)
  set(DOXYGEN_STRIP_FROM_INC_PATH ${PROJECT_SOURCE_DIR}/core/include ${PROJECT_SOURCE_DIR}/lyapunov/include
      ${PROJECT_SOURCE_DIR}/design/include)
  set(DOXYGEN_EXCLUDE_SYMBOLS "covop::internal")
  # Formulas (\f$ ... \f$ in the headers) go to the HTML as LaTeX for MathJax, so no LaTeX
  # installation is needed to build the docs. A local MathJax (Debian libjs-mathjax) is used
  # when present, else the browser loads it from MathJax's CDN.
  set(DOXYGEN_USE_MATHJAX YES)
  if(EXISTS /usr/share/javascript/mathjax/MathJax.js)
    set(DOXYGEN_MATHJAX_RELPATH file:///usr/share/javascript/mathjax)
  endif()
  # A warning (an unknown command, a broken reference, unbalanced markup) fails the build
  # where covop's own warnings are errors; the docs.render test always runs it this way.
  if(COVOP_WERROR)
    set(DOXYGEN_WARN_AS_ERROR FAIL_ON_WARNINGS)
  endif()
  doxygen_add_docs(docs ${PROJECT_SOURCE_DIR}/core/include ${PROJECT_SOURCE_DIR}/lyapunov/include
                   ${PROJECT_SOURCE_DIR}/design/include ${PROJECT_SOURCE_DIR}/README.md ${PROJECT_SOURCE_DIR}/docs
                   COMMENT "covop API reference (Doxygen) in ${CMAKE_BINARY_DIR}/docs/html")
  set(COVOP_DOXYFILE ${CMAKE_BINARY_DIR}/Doxyfile.docs)
endif()

# The tests come last: they use the docs target's Doxyfile (COVOP_DOXYFILE).
if(COVOP_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
