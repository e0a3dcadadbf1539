# schemas.validate: every command's --json output, the examples and some batch documents
# validate against the JSON Schemas in schemas/. Needs python3 with the jsonschema
# module (Debian: python3-jsonschema); without it the test is left out with a warning.
find_package(Python3 COMPONENTS Interpreter)

set(COVOP_SCHEMA_CHECK_OK FALSE)
if(Python3_Interpreter_FOUND)
  execute_process(
    COMMAND ${Python3_EXECUTABLE} -c "import jsonschema; jsonschema.Draft202012Validator"
    RESULT_VARIABLE COVOP_JSONSCHEMA_RESULT
    OUTPUT_QUIET ERROR_QUIET)
  if(COVOP_JSONSCHEMA_RESULT EQUAL 0)
    set(COVOP_SCHEMA_CHECK_OK TRUE)
  endif()
endif()

if(COVOP_SCHEMA_CHECK_OK)
  add_test(NAME schemas.validate
           COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/check_schemas.py
                   --covop $<TARGET_FILE:covop>
                   --examples ${PROJECT_SOURCE_DIR}/examples
                   --schemas ${PROJECT_SOURCE_DIR}/schemas
                   --scratch ${CMAKE_CURRENT_BINARY_DIR}/scratch)
  set_tests_properties(schemas.validate PROPERTIES LABELS schemas TIMEOUT 300)
else()
  if(Python3_Interpreter_FOUND)
    set(COVOP_SCHEMA_WHY "${Python3_EXECUTABLE} cannot import jsonschema (2020-12 support)")
  else()
    set(COVOP_SCHEMA_WHY "no python3 interpreter found")
  endif()
  message(WARNING "covop: the schemas.validate test is left out: ${COVOP_SCHEMA_WHY}. "
                  "scripts/install-deps installs python3-jsonschema (Debian).")
endif()
