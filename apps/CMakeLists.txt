# Everything but main() and the process-parallel layer, shared by covop and, in MPI
# builds with tests, by covop-nompi (the same program built without MPI, which the tests
# start under mpirun to check that it refuses).
add_library(covop_cli OBJECT
  covop/cli_common.cpp covop/analyze.cpp covop/analyze_command.cpp
  covop/lyapunov_command.cpp covop/bench_command.cpp covop/plot.cpp covop/output_files.cpp covop/region_command.cpp
  covop/curves_command.cpp covop/simulate_command.cpp covop/design_command.cpp
  covop/identify_command.cpp covop/batch.cpp covop/verify.cpp covop/verify_command.cpp)
target_link_libraries(covop_cli PUBLIC covop::design CLI11::CLI11 PRIVATE covop_warnings)
# An enum reaches an output only through its to_string (the words users' scripts read):
# nlohmann's silent enum-to-integer conversion is a compile error in the CLI and the binding.
target_compile_definitions(covop_cli PUBLIC JSON_DISABLE_ENUM_SERIALIZATION=1)

add_executable(covop covop/main.cpp)
target_link_libraries(covop PRIVATE covop_cli covop_warnings)
if(COVOP_WITH_MPI)
  target_sources(covop PRIVATE covop/parallel_mpi.cpp)
  target_link_libraries(covop PRIVATE MPI::MPI_CXX)
  if(COVOP_BUILD_TESTS)
    add_executable(covop-nompi covop/main.cpp covop/parallel_serial.cpp)
    target_link_libraries(covop-nompi PRIVATE covop_cli covop_warnings)
  endif()
else()
  target_sources(covop PRIVATE covop/parallel_serial.cpp)
endif()
install(TARGETS covop EXPORT covopTargets RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
