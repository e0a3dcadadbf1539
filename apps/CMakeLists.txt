add_executable(covop
  covop/main.cpp covop/cli_common.cpp covop/analyze.cpp covop/analyze_command.cpp
  covop/lyapunov_command.cpp covop/bench_command.cpp covop/plot.cpp covop/region_command.cpp covop/curves_command.cpp covop/simulate_command.cpp
  covop/design_command.cpp covop/identify_command.cpp)
target_link_libraries(covop PRIVATE covop::design CLI11::CLI11)
install(TARGETS covop EXPORT covopTargets RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
