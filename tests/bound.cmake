# The memory-traffic model behind `numacomp bench`'s bound (collectives/bound.hpp), in one process.
add_executable(test_bound ${CMAKE_CURRENT_LIST_DIR}/test_bound.cpp)
target_compile_options(test_bound PRIVATE ${NUMACOMP_CXX_FLAGS})
target_link_libraries(test_bound PRIVATE numacomp test_util GTest::gtest_main)
numacomp_add_test(bound test_bound)
