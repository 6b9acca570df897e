# The EXR reader against hostile files (tests/test_image_io.cpp), with the fuzzer's findings.
add_executable(test_image_io ${CMAKE_CURRENT_LIST_DIR}/test_image_io.cpp)
target_compile_options(test_image_io PRIVATE ${NUMACOMP_CXX_FLAGS})
target_compile_definitions(test_image_io PRIVATE
                           NUMACOMP_FUZZ_CORPUS="${CMAKE_CURRENT_LIST_DIR}/fuzz/corpus")
target_link_libraries(test_image_io PRIVATE numacomp_io GTest::gtest_main)
numacomp_add_test(image_io test_image_io)
