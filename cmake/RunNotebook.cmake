# ctest helper: runs one notebook in CI's small mode and checks that it wrote its files
# (at least one CSV, PNG, SVG and markdown report).
#   cmake -DNOTEBOOK=<program> -DOUT=<dir> -P RunNotebook.cmake
file(REMOVE_RECURSE ${OUT})
execute_process(COMMAND ${NOTEBOOK} --small --out ${OUT} RESULT_VARIABLE result)
if(NOT result EQUAL 0)
  message(FATAL_ERROR "${NOTEBOOK} exited with ${result}")
endif()
foreach(ext csv png svg md)
  file(GLOB found ${OUT}/*.${ext})
  if(NOT found)
    message(FATAL_ERROR "${NOTEBOOK} wrote no .${ext} file in ${OUT}")
  endif()
endforeach()
