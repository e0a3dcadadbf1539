find_path(RANDOM123_INCLUDE_DIR Random123/philox.h REQUIRED)
configure_file(include/covop/core/version.hpp.in ${CMAKE_CURRENT_BINARY_DIR}/generated/covop/core/version.hpp @ONLY)
covop_add_library(core
  SOURCES src/errors.cpp src/summary.cpp src/linalg.cpp src/json_io.cpp src/spec.cpp src/random.cpp src/switching.cpp src/switch_estimators.cpp
  PUBLIC_DEPS Eigen3::Eigen nlohmann_json::nlohmann_json)
target_include_directories(covop_core PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_BINARY_DIR}/generated>)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/generated/covop/core/version.hpp DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/covop/core)
target_include_directories(covop_core SYSTEM PRIVATE ${RANDOM123_INCLUDE_DIR})
