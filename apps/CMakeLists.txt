add_executable(covop covop/main.cpp)
target_link_libraries(covop PRIVATE covop::design CLI11::CLI11)
install(TARGETS covop EXPORT covopTargets RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
