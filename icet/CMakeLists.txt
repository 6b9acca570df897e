# numacomp's IceT 2.x compatible C API: the headers IceT.h and IceTMPI.h and the library
# numacomp::icet, so an IceT code rebuilds against numacomp unchanged. A thin layer: every frame is
# composited by numacomp's Compositor (collectives/compositor.hpp).
add_library(numacomp_icet
  context.cpp
  communicator.cpp
  image.cpp
  draw.cpp
)
add_library(numacomp::icet ALIAS numacomp_icet)
# Exported as numacomp::icet (the export namespace is numacomp::).
set_target_properties(numacomp_icet PROPERTIES EXPORT_NAME icet)
target_compile_options(numacomp_icet PRIVATE ${NUMACOMP_CXX_FLAGS})
# Installed headers go to include/numacomp/icet, not include/, so they never shadow (or get
# shadowed by) a Kitware IceT installed in the same prefix; the pkg-config file agrees.
target_include_directories(numacomp_icet PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/numacomp/icet>)
# IceTMPI.h includes mpi.h, so MPI is part of the interface. MPI::MPI_CXX (what the package config
# looks up) carries the same headers and libraries a C program needs.
target_link_libraries(numacomp_icet PUBLIC MPI::MPI_CXX PRIVATE numacomp)
add_subdirectory(bench)

set(NUMACOMP_ICET_HEADERS
  include/IceT.h
  include/IceTMPI.h
  include/IceTConfig.h
  include/IceTDevState.h
)

install(TARGETS numacomp_icet EXPORT numacompTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(FILES ${NUMACOMP_ICET_HEADERS} DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/numacomp/icet)

# --- pkg-config: numacomp-icet ------------------------------------------------------------------
# Static libraries (the default), so the file lists what numacomp itself links: hwloc, Highway,
# Imath when the build used its library, and the MPI C++ libraries (numacomp is C++ built with
# MPI::MPI_CXX).
set(NUMACOMP_ICET_PC_REQUIRES hwloc libhwy)
if(Imath_FOUND)
  list(APPEND NUMACOMP_ICET_PC_REQUIRES Imath)
endif()
set(NUMACOMP_ICET_PC_MPI "")
foreach(candidate ompi-cxx mpich mpi-cxx)
  pkg_check_modules(NUMACOMP_ICET_PC_${candidate} QUIET ${candidate})
  if(NUMACOMP_ICET_PC_${candidate}_FOUND)
    set(NUMACOMP_ICET_PC_MPI ${candidate})
    break()
  endif()
endforeach()
if(NUMACOMP_ICET_PC_MPI)
  list(APPEND NUMACOMP_ICET_PC_REQUIRES ${NUMACOMP_ICET_PC_MPI})
else()
  message(STATUS "numacomp: no MPI pkg-config module; numacomp-icet.pc expects the mpicc wrapper")
endif()
list(JOIN NUMACOMP_ICET_PC_REQUIRES " " NUMACOMP_ICET_PC_REQUIRES)
# The CUDA runtime, when numacomp was built with its GPU paths (cmake/cuda.cmake links it).
# OpenMP's runtime, which numacomp's threads use (the compiler's flag links it).
set(NUMACOMP_ICET_PC_LIBS "${OpenMP_CXX_FLAGS}")
if(NUMACOMP_HAVE_CUDA)
  string(APPEND NUMACOMP_ICET_PC_LIBS
         " -L${CUDAToolkit_LIBRARY_DIR} -Wl,-rpath,${CUDAToolkit_LIBRARY_DIR} -lcudart")
endif()
# Relocatable: the prefix is found from the .pc file's own directory, so an installation moved
# or installed with `cmake --install --prefix` elsewhere still works.
if(IS_ABSOLUTE "${CMAKE_INSTALL_LIBDIR}")
  set(NUMACOMP_ICET_PC_PREFIX "${CMAKE_INSTALL_PREFIX}")
  set(NUMACOMP_ICET_PC_LIBDIR "${CMAKE_INSTALL_LIBDIR}")
else()
  set(NUMACOMP_ICET_PC_PREFIX "\${pcfiledir}")
  string(REGEX REPLACE "[^/]+" ".." up "${CMAKE_INSTALL_LIBDIR}/pkgconfig")
  string(APPEND NUMACOMP_ICET_PC_PREFIX "/${up}")
  set(NUMACOMP_ICET_PC_LIBDIR "\${prefix}/${CMAKE_INSTALL_LIBDIR}")
endif()
if(IS_ABSOLUTE "${CMAKE_INSTALL_INCLUDEDIR}")
  set(NUMACOMP_ICET_PC_INCLUDEDIR "${CMAKE_INSTALL_INCLUDEDIR}")
else()
  set(NUMACOMP_ICET_PC_INCLUDEDIR "\${prefix}/${CMAKE_INSTALL_INCLUDEDIR}")
endif()
configure_file(numacomp-icet.pc.in ${CMAKE_CURRENT_BINARY_DIR}/numacomp-icet.pc @ONLY)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/numacomp-icet.pc
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
