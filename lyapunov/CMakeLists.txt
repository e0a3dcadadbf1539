covop_add_library(lyapunov
  SOURCES src/stein.cpp src/operator.cpp src/generalized.cpp src/stability.cpp src/schur_pair.cpp src/paper.cpp src/markov.cpp src/markov_critical.cpp src/region.cpp src/tilt.cpp
  PUBLIC_DEPS covop::core)
if(COVOP_WITH_SPECTRA)
  target_link_libraries(covop_lyapunov PRIVATE Spectra::Spectra)
  target_compile_definitions(covop_lyapunov PRIVATE COVOP_WITH_SPECTRA=1)
endif()
find_package(Threads REQUIRED)
target_link_libraries(covop_lyapunov PUBLIC Threads::Threads)
