# Sparse compositing tests (docs/SPARSE.md): the encoding in one process, and every
# collective check repeated with sparse images, valid regions, wire formats and interleaving
# under mpirun, compared bit for bit with dense compositing.
add_executable(test_sparse_codec ${CMAKE_CURRENT_LIST_DIR}/test_sparse_codec.cpp)
target_compile_options(test_sparse_codec PRIVATE ${NUMACOMP_CXX_FLAGS})
target_link_libraries(test_sparse_codec PRIVATE numacomp test_util GTest::gtest_main)
numacomp_add_test(sparse_codec test_sparse_codec)

if(EXISTS ${CMAKE_CURRENT_LIST_DIR}/test_sparse.cpp)
  add_executable(test_sparse ${CMAKE_CURRENT_LIST_DIR}/test_sparse.cpp)
  target_compile_options(test_sparse PRIVATE ${NUMACOMP_CXX_FLAGS})
  target_link_libraries(test_sparse PRIVATE numacomp test_util numacomp_test_main)
  numacomp_add_mpi_test(sparse test_sparse RANKS 1 2 3 4 5 8)
  # Two pretend hosts: mapped memory inside each, messages between them, in one plan.
  numacomp_add_mpi_test(sparse.vhosts2 test_sparse RANKS 3 4 8 ENVIRONMENT NUMACOMP_VIRTUAL_HOSTS=2)
endif()

# The measurements behind the choice of encoding (docs/SPARSE.md); not a test:
#   build/tests/sparse_measure            (one process: sizes, speed, load balance)
#   mpirun -n 4 build/tests/sparse_measure --mpi   (dense against sparse compositing)
if(EXISTS ${CMAKE_CURRENT_LIST_DIR}/sparse_measure.cpp)
  add_executable(sparse_measure ${CMAKE_CURRENT_LIST_DIR}/sparse_measure.cpp)
  target_compile_options(sparse_measure PRIVATE ${NUMACOMP_CXX_FLAGS})
  target_link_libraries(sparse_measure PRIVATE numacomp test_util)
endif()
