covop_add_library(design
  SOURCES src/dare.cpp src/gain.cpp src/riccati.cpp src/nlopt_driver.cpp src/gain_design.cpp src/network_design.cpp src/loop.cpp src/estimation.cpp src/usable_search.cpp src/identify.cpp src/subspace.cpp src/lqg.cpp src/output_feedback_design.cpp
          src/growth_fit.cpp
  PUBLIC_DEPS covop::lyapunov
  PRIVATE_DEPS NLopt::nlopt Ceres::ceres)
