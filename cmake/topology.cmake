# Topology discovery (hwloc), locality scheduling and the link-traffic simulator.
# Included by the root CMakeLists.txt after the numacomp and numacomp_cli targets exist.
#
# GPU ranks find their GPU's PCI bus id through the CUDA runtime (cudaDeviceGetPCIBusId), since
# Debian's hwloc has no CUDA/NVML plugin. That code is compiled when NUMACOMP_HAVE_CUDA=1, which
# cmake/cuda.cmake defines (PUBLIC, with CUDA::cudart) for CUDA builds.
target_sources(numacomp PRIVATE
  ${CMAKE_CURRENT_LIST_DIR}/../runtime/topology.cpp
  ${CMAKE_CURRENT_LIST_DIR}/../runtime/topology_hwloc.cpp
  ${CMAKE_CURRENT_LIST_DIR}/../runtime/topology_discover.cpp
  ${CMAKE_CURRENT_LIST_DIR}/../collectives/schedule.cpp)
target_sources(numacomp_cli PRIVATE ${CMAKE_CURRENT_LIST_DIR}/../apps/topo.cpp)
