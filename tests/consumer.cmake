# Installs numacomp into the build tree and builds tests/consumer_cpp/project (README.md's C++ API
# example) against it with find_package(numacomp), at the compiler's default C++ standard; runs it.
# Not in sanitizer builds: the consumer is an ordinary program, which cannot link libraries built
# with a sanitizer's instrumentation (the install is what it tests, and the plain build tests it).
if(NOT NUMACOMP_SANITIZE STREQUAL "")
  return()
endif()
add_test(NAME consumer_cpp_install
         COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${CMAKE_BINARY_DIR}
                 -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/consumer_cpp_install
                 -DSOURCE_DIR=${CMAKE_CURRENT_LIST_DIR}/consumer_cpp/project
                 -DMPIEXEC=${MPIEXEC_EXECUTABLE} -DCXX=${CMAKE_CXX_COMPILER}
                 -P ${CMAKE_CURRENT_LIST_DIR}/consumer_cpp/install_test.cmake)
set_tests_properties(consumer_cpp_install PROPERTIES LABELS "install"
                     TIMEOUT ${NUMACOMP_TEST_TIMEOUT} ENVIRONMENT "${NUMACOMP_MPI_TEST_ENV}"
                     PROCESSORS 2)
