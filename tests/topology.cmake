# Tests of topology discovery, locality scheduling and the link-traffic simulator.
# Included by tests/CMakeLists.txt.
set(NUMACOMP_TOPOLOGIES_DIR ${CMAKE_CURRENT_LIST_DIR}/topologies)

add_executable(test_topology test_topology.cpp)
target_compile_options(test_topology PRIVATE ${NUMACOMP_CXX_FLAGS})
target_compile_definitions(test_topology PRIVATE NUMACOMP_TOPOLOGIES_DIR="${NUMACOMP_TOPOLOGIES_DIR}")
target_link_libraries(test_topology PRIVATE numacomp test_util GTest::gtest_main)
numacomp_add_test(topology test_topology)
# The XML tests again through hwloc's own XML reader, numacomp's where libxml2 is not installed
# (hwloc picks its reader once a process, so a process of its own).
numacomp_add_test(topology.own_reader test_topology ARGS --gtest_filter=TopologyXml.*
                  ENVIRONMENT HWLOC_LIBXML_IMPORT=0)

add_executable(test_topology_mpi test_topology_mpi.cpp)
target_compile_options(test_topology_mpi PRIVATE ${NUMACOMP_CXX_FLAGS})
target_compile_definitions(test_topology_mpi PRIVATE
                           NUMACOMP_TOPOLOGIES_DIR="${NUMACOMP_TOPOLOGIES_DIR}")
target_link_libraries(test_topology_mpi PRIVATE numacomp numacomp_test_main)
numacomp_add_mpi_test(topology_discovery test_topology_mpi RANKS 1 4)

# `numacomp topo` end to end: the paper's UD9 plans binary swap bottom-up; under mpirun with two
# virtual hosts the path-class matrix shows NET pairs (ranks 0 and 1 within a NUMA node, or on one
# GPU where the machine has one); --json is JSON; a malformed XML fails cleanly (exit 1, one
# message: hwloc's libxml2 reader refuses the file when it is opened, its own reader, which the
# sanitizer runs use, when it is loaded).
set(_topo_env ${NUMACOMP_MPI_TEST_ENV})
add_test(NAME topo.cli.ud9
         COMMAND numacomp_cli topo --topology ${NUMACOMP_TOPOLOGIES_DIR}/ud9.xml --ranks 4
                 --width 64 --height 64)
set_tests_properties(topo.cli.ud9 PROPERTIES LABELS "cli" TIMEOUT 60 ENVIRONMENT "${_topo_env}"
  PASS_REGULAR_EXPRESSION "k = \\[2,2\\].*round 1 \\(k=2, worst PIX\\).*round 2 \\(k=2, worst PHB\\)")
add_test(NAME topo.cli.json
         COMMAND numacomp_cli topo --topology ${NUMACOMP_TOPOLOGIES_DIR}/esc4000.xml --ranks 8 --json)
set_tests_properties(topo.cli.json PROPERTIES LABELS "cli" TIMEOUT 60 ENVIRONMENT "${_topo_env}"
  PASS_REGULAR_EXPRESSION "\"hostbridge_bytes\": 20971520\\.0")
add_test(NAME topo.cli.bad_xml
         COMMAND numacomp_cli topo --topology ${CMAKE_CURRENT_LIST_DIR}/test_topology.cpp)
set_tests_properties(topo.cli.bad_xml PROPERTIES LABELS "cli" TIMEOUT 60 ENVIRONMENT "${_topo_env}"
  PASS_REGULAR_EXPRESSION "numacomp: error: .*not a valid hwloc XML (file|topology)")
# --save writes the placed topology as text; --topology replays it exactly.
add_test(NAME topo.cli.save
         COMMAND numacomp_cli topo --topology ${NUMACOMP_TOPOLOGIES_DIR}/two-socket-8gpu.xml
                 --ranks 6 --virtual-hosts 2 --save ${CMAKE_CURRENT_BINARY_DIR}/topo-saved.txt)
set_tests_properties(topo.cli.save PROPERTIES LABELS "cli" TIMEOUT 60 ENVIRONMENT "${_topo_env}"
                     FIXTURES_SETUP topo_saved)
add_test(NAME topo.cli.replay
         COMMAND numacomp_cli topo --topology ${CMAKE_CURRENT_BINARY_DIR}/topo-saved.txt)
set_tests_properties(topo.cli.replay PROPERTIES LABELS "cli" TIMEOUT 60 ENVIRONMENT "${_topo_env}"
  FIXTURES_REQUIRED topo_saved
  PASS_REGULAR_EXPRESSION "6 ranks on 2 hosts.*r0 +X +PIX +NODE +NET +NET +NET")
numacomp_add_mpi_test(topo.cli.virtual_hosts numacomp_cli ARGS topo RANKS 4
                      ENVIRONMENT NUMACOMP_VIRTUAL_HOSTS=2)
set_tests_properties(topo.cli.virtual_hosts.np4 PROPERTIES
                     PASS_REGULAR_EXPRESSION "on 2 hosts.*r0 +X +(NODE|X) +NET +NET")
