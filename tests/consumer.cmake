# Installs numacomp into the build tree and builds tests/consumer_cpp/project (README.md's C++ API
# example) against it with find_package(numacomp), at the compiler's default C++ standard; runs it.
numacomp_add_install_test(consumer_cpp_install ${CMAKE_CURRENT_LIST_DIR}/consumer_cpp/project
                          ${CMAKE_CURRENT_LIST_DIR}/consumer_cpp/install_test.cmake install
                          -DCXX=${CMAKE_CXX_COMPILER})
