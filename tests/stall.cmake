# A stopped or killed rank ends the job within a bound instead of hanging it, over MPI messages and
# over shared memory, at 3 and 4 ranks (tests/stall/stalled_rank.sh). Each takes about 10 s.
foreach(ranks 3 4)
  foreach(transport mpi shm)
    foreach(sig STOP KILL)
      set(name stall.${sig}.${transport}.np${ranks})
      add_test(NAME ${name}
               COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/stall/stalled_rank.sh ${MPIEXEC_EXECUTABLE}
                       $<TARGET_FILE:numacomp_cli> ${ranks} ${transport} ${sig}
                       ${CMAKE_CURRENT_BINARY_DIR}/stall/${name})
      set_tests_properties(${name} PROPERTIES LABELS "mpi;cli" TIMEOUT 90
                           PASS_REGULAR_EXPRESSION "PASS" FAIL_REGULAR_EXPRESSION "FAIL:"
                           ENVIRONMENT "${NUMACOMP_MPI_TEST_ENV}" RUN_SERIAL TRUE)
    endforeach()
  endforeach()
endforeach()
