covop_add_library(design
  SOURCES src/dare.cpp src/gain.cpp
  PUBLIC_DEPS covop::lyapunov)
