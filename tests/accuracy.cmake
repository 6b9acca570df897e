# Accuracy and numerical stability (docs/ACCURACY.md), included by tests/CMakeLists.txt:
#  - accuracy.units: sanitising checks, mergeable error metrics, the bench's scenes, variants and
#    plot, and the operators at the extremes, in one process;
#  - accuracy.extremes.npP: the engine at the extremes (alpha/colour 0 and 1, HDR, denormals,
#    out-of-range premultiplied colour, infinite and NaN depth, ties, 1x1 / 1xN / Nx1) on every
#    strategy, against the float64 reference with derived bounds, and determinism across
#    strategies, transports and rank counts;
#  - accuracy.layers.np64: 64 oversubscribed ranks of thin layers (alpha 1/255 and 1e-4), the
#    accumulated opacity within the derived bound per format, and 8-bit drift;
#  - accuracy.bench.npP: `numacomp bench --accuracy` end to end (table, JSON, PNG plot);
#  - accuracy.nan.npP: NaN / infinite colour is an error on every rank, or sanitised on request

add_executable(test_accuracy_units test_accuracy_units.cpp)
target_compile_options(test_accuracy_units PRIVATE ${NUMACOMP_CXX_FLAGS})
target_link_libraries(test_accuracy_units PRIVATE numacomp_accuracy test_util GTest::gtest_main)
numacomp_add_test(accuracy.units test_accuracy_units LABELS accuracy)

add_executable(test_accuracy_extremes test_accuracy_extremes.cpp)
target_compile_options(test_accuracy_extremes PRIVATE ${NUMACOMP_CXX_FLAGS})
target_link_libraries(test_accuracy_extremes PRIVATE numacomp test_util numacomp_test_main)
numacomp_add_mpi_test(accuracy.extremes test_accuracy_extremes RANKS 1 2 3 4 5 8 LABELS accuracy)

# 64 ranks on this 2-core machine: shared-memory BTL only (no TCP setup between 64 processes).
add_executable(test_accuracy_layers test_accuracy_layers.cpp)
target_compile_options(test_accuracy_layers PRIVATE ${NUMACOMP_CXX_FLAGS})
target_link_libraries(test_accuracy_layers PRIVATE numacomp test_util numacomp_test_main)
numacomp_add_mpi_test(accuracy.layers test_accuracy_layers RANKS 64 LABELS accuracy
                      ENVIRONMENT OMPI_MCA_btl=self,vader)

add_executable(test_accuracy_bench test_accuracy_bench.cpp)
target_compile_options(test_accuracy_bench PRIVATE ${NUMACOMP_CXX_FLAGS})
target_link_libraries(test_accuracy_bench PRIVATE numacomp_accuracy test_util numacomp_test_main)
numacomp_add_mpi_test(accuracy.bench test_accuracy_bench RANKS 1 3 4 LABELS accuracy)

add_executable(test_accuracy_nan test_accuracy_nan.cpp)
target_compile_options(test_accuracy_nan PRIVATE ${NUMACOMP_CXX_FLAGS})
target_link_libraries(test_accuracy_nan PRIVATE numacomp test_util numacomp_test_main)
numacomp_add_mpi_test(accuracy.nan test_accuracy_nan RANKS 1 2 3 4 LABELS accuracy)
