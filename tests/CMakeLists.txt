include(GoogleTest)
# covop_add_test(NAME SOURCES... LIBS ...): one GoogleTest executable, tests discovered
# individually so ctest reports each.
function(covop_add_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest_main)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(${name} PRIVATE
    COVOP_EXAMPLES_DIR="${PROJECT_SOURCE_DIR}/examples"
    COVOP_BINARY="$<TARGET_FILE:covop>")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120)
endfunction()

covop_add_test(test_core SOURCES core/test_linalg.cpp core/test_json_io.cpp core/test_spec.cpp core/test_random.cpp core/test_draws.cpp core/test_simulator.cpp core/test_statistics.cpp LIBS covop::core)
covop_add_test(test_lyapunov SOURCES lyapunov/test_stein.cpp lyapunov/test_generalized.cpp lyapunov/test_stability.cpp lyapunov/test_paper.cpp lyapunov/test_markov.cpp lyapunov/test_switch_estimators.cpp lyapunov/test_region.cpp LIBS covop::lyapunov)
covop_add_test(test_design SOURCES design/test_dare.cpp design/test_gain.cpp design/test_riccati.cpp design/test_gain_design.cpp design/test_identify.cpp LIBS covop::design)
covop_add_test(test_cli SOURCES apps/test_cli.cpp apps/test_cli_region.cpp apps/test_cli_simulate.cpp apps/test_cli_design.cpp apps/test_cli_identify.cpp LIBS covop::core)
add_dependencies(test_cli covop)
