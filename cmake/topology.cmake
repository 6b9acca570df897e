# Topology discovery (hwloc), locality scheduling and the link-traffic simulator (issue 3).
# Included by the root CMakeLists.txt after the numacomp and numacomp_cli targets exist.
target_sources(numacomp PRIVATE
  ${CMAKE_CURRENT_LIST_DIR}/../runtime/topology.cpp
  ${CMAKE_CURRENT_LIST_DIR}/../runtime/topology_hwloc.cpp
  ${CMAKE_CURRENT_LIST_DIR}/../runtime/topology_discover.cpp
  ${CMAKE_CURRENT_LIST_DIR}/../collectives/schedule.cpp)
target_sources(numacomp_cli PRIVATE ${CMAKE_CURRENT_LIST_DIR}/../apps/topo.cpp)

# GPU ranks find their GPU's PCI bus id through the CUDA runtime (cudaDeviceGetPCIBusId) when the
# build has CUDA; Debian's hwloc has no CUDA/NVML plugin to do it for us.
if(NUMACOMP_HAVE_CUDA)
  set_property(SOURCE ${CMAKE_CURRENT_LIST_DIR}/../runtime/topology_discover.cpp
               APPEND PROPERTY COMPILE_DEFINITIONS NUMACOMP_HAVE_CUDA=1)
  target_link_libraries(numacomp PRIVATE CUDA::cudart)
endif()
