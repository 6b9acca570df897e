# Documentation checks (included by tests/CMakeLists.txt).
#
# docs.cli_help: every long option of `numacomp composite|render|bench|topo --help` is mentioned in
# that subcommand's section of docs/CLI.md, and every option a section mentions exists
# (tests/docs/check_cli_help.py says how the sections are read).

find_package(Python3 COMPONENTS Interpreter QUIET)
add_test(NAME docs.cli_help
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_LIST_DIR}/docs/check_cli_help.py
                 $<TARGET_FILE:numacomp_cli> ${PROJECT_SOURCE_DIR}/docs/CLI.md
                 composite render bench topo)
set_tests_properties(docs.cli_help PROPERTIES LABELS "cli;docs" TIMEOUT 120
                                              ENVIRONMENT "${NUMACOMP_MPI_TEST_ENV}")
if(NOT Python3_Interpreter_FOUND)
  set_tests_properties(docs.cli_help PROPERTIES DISABLED TRUE)
endif()
