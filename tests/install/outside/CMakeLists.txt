# A tiny outside project built against the installed covop package (the install
# test): find_package(covop), link covop::design, compute the pendulum's exact p*.
cmake_minimum_required(VERSION 3.25)
project(covop_outside LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
find_package(covop 0.1 REQUIRED)
add_executable(outside_check main.cpp)
target_link_libraries(outside_check PRIVATE covop::design)
