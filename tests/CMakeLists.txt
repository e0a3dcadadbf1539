include(GoogleTest)
# covop_add_test(NAME SOURCES... LIBS ...): one GoogleTest executable, tests discovered
# individually so ctest reports each.
function(covop_add_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest_main covop_warnings)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(${name} PRIVATE
    COVOP_EXAMPLES_DIR="${PROJECT_SOURCE_DIR}/examples"
    COVOP_BINARY="$<TARGET_FILE:covop>")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120)
endfunction()

covop_add_test(test_core SOURCES core/test_linalg.cpp core/test_json_io.cpp core/test_spec.cpp core/test_text.cpp core/test_random.cpp core/test_draws.cpp core/test_simulator.cpp core/test_statistics.cpp LIBS covop::core)
covop_add_test(test_lyapunov SOURCES lyapunov/test_stein.cpp lyapunov/test_generalized.cpp lyapunov/test_stability.cpp lyapunov/test_paper.cpp lyapunov/test_markov.cpp lyapunov/test_switch_estimators.cpp lyapunov/test_region.cpp lyapunov/test_pencil_krylov.cpp lyapunov/test_markov_critical.cpp lyapunov/test_simd_congruence.cpp lyapunov/test_jump.cpp lyapunov/test_output_feedback.cpp LIBS covop::lyapunov covop::design)
covop_add_test(test_design SOURCES design/test_dare.cpp design/test_gain.cpp design/test_riccati.cpp design/test_gain_design.cpp design/test_identify.cpp design/test_growth_fit.cpp design/test_switch_coverage.cpp design/test_network_design.cpp design/test_loop.cpp design/test_estimation.cpp design/test_subspace.cpp design/test_lqg.cpp design/test_output_feedback_design.cpp LIBS covop::design)
covop_add_test(test_cli SOURCES apps/test_cli.cpp apps/test_cli_region.cpp apps/test_cli_simulate.cpp apps/test_cli_design.cpp apps/test_cli_identify.cpp apps/test_cli_verify.cpp apps/test_cli_hostile.cpp apps/test_cli_walk.cpp apps/test_cli_hard.cpp LIBS covop::core)
add_dependencies(test_cli covop)
# verify's MPI tests: mpirun and the same program built without MPI (apps/CMakeLists.txt).
if(COVOP_WITH_MPI AND MPIEXEC_EXECUTABLE)
  add_dependencies(test_cli covop-nompi)
  target_compile_definitions(test_cli PRIVATE COVOP_MPIEXEC="${MPIEXEC_EXECUTABLE}"
                             COVOP_NOMPI_BINARY="$<TARGET_FILE:covop-nompi>")
endif()

# Install test: install covop into a prefix in the build tree, then build a tiny
# outside project and the notebooks against it with find_package(covop), as a user would.
set(COVOP_TEST_PREFIX ${CMAKE_BINARY_DIR}/test-install)
add_test(NAME install.covop
         COMMAND ${CMAKE_COMMAND} --install ${CMAKE_BINARY_DIR} --prefix ${COVOP_TEST_PREFIX})
set_tests_properties(install.covop PROPERTIES FIXTURES_SETUP covop_installed LABELS install)
add_test(NAME install.outside_project
         COMMAND ${CMAKE_CTEST_COMMAND} --build-and-test ${CMAKE_CURRENT_SOURCE_DIR}/install/outside
                 ${CMAKE_BINARY_DIR}/outside-build --build-generator ${CMAKE_GENERATOR}
                 --build-options -DCMAKE_PREFIX_PATH=${COVOP_TEST_PREFIX} -DCMAKE_BUILD_TYPE=Release
                 --test-command outside_check)
set_tests_properties(install.outside_project PROPERTIES FIXTURES_REQUIRED covop_installed
                     LABELS install TIMEOUT 600)

# Notebooks: built once against the installed package, then each run in CI's small mode.
file(GLOB COVOP_NOTEBOOK_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/notebooks_cpp/*.cpp)
if(COVOP_NOTEBOOK_SOURCES)
  add_test(NAME notebooks.build
           COMMAND ${CMAKE_CTEST_COMMAND} --build-and-test ${PROJECT_SOURCE_DIR}/notebooks_cpp
                   ${CMAKE_BINARY_DIR}/notebooks-build --build-generator ${CMAKE_GENERATOR}
                   --build-makeprogram ${CMAKE_MAKE_PROGRAM}
                   --build-options -DCMAKE_PREFIX_PATH=${COVOP_TEST_PREFIX} -DCMAKE_BUILD_TYPE=Release)
  set_tests_properties(notebooks.build PROPERTIES FIXTURES_REQUIRED covop_installed
                       FIXTURES_SETUP notebooks_built LABELS notebooks TIMEOUT 900)
  foreach(source IN LISTS COVOP_NOTEBOOK_SOURCES)
    get_filename_component(notebook ${source} NAME_WE)
    add_test(NAME notebooks.${notebook}
             COMMAND ${CMAKE_COMMAND} -DNOTEBOOK=${CMAKE_BINARY_DIR}/notebooks-build/${notebook}
                     -DOUT=${CMAKE_BINARY_DIR}/notebooks-out/${notebook}
                     -P ${PROJECT_SOURCE_DIR}/cmake/RunNotebook.cmake)
    set_tests_properties(notebooks.${notebook} PROPERTIES FIXTURES_REQUIRED notebooks_built
                         LABELS notebooks TIMEOUT 300)
  endforeach()
endif()

# Every command's JSON output validates against its schema in schemas/.
add_subdirectory(schemas)

# The code base stands on its own: no file cites a document outside the repository.
find_program(COVOP_PYTHON3 python3)
if(COVOP_PYTHON3)
  add_test(NAME repo.self_contained COMMAND ${COVOP_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/check_self_contained.py
                                            ${PROJECT_SOURCE_DIR})
  # Tolerances have names: no bare 1e-N literal in library code outside tolerances.hpp, nor in a
  # test assertion (EXPECT_*/ASSERT_*) outside tests/support/tolerances.hpp.
  add_test(NAME repo.named_tolerances COMMAND ${COVOP_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/check_named_tolerances.py
                                              ${PROJECT_SOURCE_DIR})
  # Library messages name options by struct and member, never a CLI flag or command.
  add_test(NAME repo.library_messages COMMAND ${COVOP_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/check_library_messages.py
                                              ${PROJECT_SOURCE_DIR})
  # The API reference builds without a Doxygen warning and shows the headers' formulas.
  if(COVOP_DOXYFILE)
    add_test(NAME docs.render COMMAND ${COVOP_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/check_docs.py
                                      ${DOXYGEN_EXECUTABLE} ${COVOP_DOXYFILE} ${CMAKE_CURRENT_BINARY_DIR}/docs-render
                                      ${PROJECT_SOURCE_DIR})
  endif()
endif()

# The Python package: pytest on the staged package (build/python), against the CLI built here.
if(COVOP_PYTHON)
  add_test(NAME python.pytest
           COMMAND ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/python)
  set_tests_properties(python.pytest PROPERTIES
    ENVIRONMENT "PYTHONPATH=${CMAKE_BINARY_DIR}/python;COVOP_CLI=$<TARGET_FILE:covop>;COVOP_EXAMPLES=${PROJECT_SOURCE_DIR}/examples;COVOP_REPO=${PROJECT_SOURCE_DIR}"
    TIMEOUT 600 LABELS python)
endif()
