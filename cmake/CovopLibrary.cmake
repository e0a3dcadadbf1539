# covop_add_library(NAME SOURCES... DEPS ...): one library per top-level folder,
# exported as covop::NAME, public headers under <folder>/include/covop/<folder>/.
function(covop_add_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
  add_library(covop_${name} ${ARG_SOURCES})
  add_library(covop::${name} ALIAS covop_${name})
  set_target_properties(covop_${name} PROPERTIES OUTPUT_NAME covop_${name} EXPORT_NAME ${name})
  target_include_directories(covop_${name} PUBLIC
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_link_libraries(covop_${name} PUBLIC ${ARG_PUBLIC_DEPS} PRIVATE ${ARG_PRIVATE_DEPS}
                        $<BUILD_INTERFACE:covop_warnings>)
  # The public headers use C++20 (std::span, designated initializers): consumers need it too.
  target_compile_features(covop_${name} PUBLIC cxx_std_20)
  install(TARGETS covop_${name} EXPORT covopTargets
    ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
  install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
endfunction()
