# The notebooks, built as an outside project against the installed covop package:
#   cmake -S notebooks_cpp -B build-notebooks -DCMAKE_PREFIX_PATH=<covop prefix>
#   cmake --build build-notebooks && build-notebooks/<name> [--small] [--out DIR]
cmake_minimum_required(VERSION 3.25)
project(covop_notebooks LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(covop 0.1 REQUIRED)

# One program per figure; each links what it uses (covop::design brings the rest).
set(COVOP_NOTEBOOKS
  paper_bounds paper_variance paper_trajectories markov_region
  theorem7_conservatism heavy_tails finite_quantizer loss_tolerant_gain kalman_bounds lqg_cost)
foreach(notebook IN LISTS COVOP_NOTEBOOKS)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${notebook}.cpp)
    add_executable(${notebook} ${notebook}.cpp)
    target_include_directories(${notebook} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/common)
    target_link_libraries(${notebook} PRIVATE covop::design)
  endif()
endforeach()
