# The programs' command lines: bad arguments get the documented exit status and a message naming
# the problem, before any work (in the fuzz build, under ASan + UBSan too).
add_test(NAME cli.bad_arguments
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/bad_arguments.sh ${PROJECT_BINARY_DIR})
set_tests_properties(cli.bad_arguments PROPERTIES LABELS integration TIMEOUT 300)
