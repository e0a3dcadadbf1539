# `import covop`: the compiled module _covop (pybind11) on the same libraries as the CLI,
# and the pure-Python package python/covop/ around it. The build stages both in
# ${CMAKE_BINARY_DIR}/python/covop (PYTHONPATH=build/python imports it without
# installing); `cmake --install` puts the package under the install prefix at
# lib/python3.X/dist-packages/covop, which for the default prefix /usr/local is Debian
# python3's own site directory (COVOP_PYTHON_INSTALL_DIR overrides, relative to the prefix
# or absolute). Debian: python3-dev, pybind11-dev, python3-numpy.
set(covop_python_dir ${CMAKE_BINARY_DIR}/python/covop)
# The serial parallel layer: a Python process is one rank (threads still split the work).
pybind11_add_module(_covop MODULE NO_EXTRAS src/module.cpp ${PROJECT_SOURCE_DIR}/apps/covop/parallel_serial.cpp)
target_link_libraries(_covop PRIVATE covop_cli covop_warnings)
target_include_directories(_covop PRIVATE ${PROJECT_SOURCE_DIR}/apps/covop)
set_target_properties(_covop PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${covop_python_dir})

file(GLOB covop_python_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/covop/*.py)
set(covop_python_staged)
foreach(source IN LISTS covop_python_sources)
  get_filename_component(name ${source} NAME)
  add_custom_command(OUTPUT ${covop_python_dir}/${name}
                     COMMAND ${CMAKE_COMMAND} -E copy_if_different ${source} ${covop_python_dir}/${name}
                     DEPENDS ${source} VERBATIM)
  list(APPEND covop_python_staged ${covop_python_dir}/${name})
endforeach()
add_custom_target(covop_python ALL DEPENDS ${covop_python_staged} _covop)

set(COVOP_PYTHON_INSTALL_DIR "lib/python${Python3_VERSION_MAJOR}.${Python3_VERSION_MINOR}/dist-packages"
    CACHE STRING "Where cmake --install puts the covop Python package (relative to the prefix, or absolute)")
install(TARGETS _covop LIBRARY DESTINATION ${COVOP_PYTHON_INSTALL_DIR}/covop)
install(FILES ${covop_python_sources} DESTINATION ${COVOP_PYTHON_INSTALL_DIR}/covop)
