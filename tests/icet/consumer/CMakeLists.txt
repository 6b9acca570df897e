# An application outside numacomp's build that uses an installed numacomp's IceT API.
cmake_minimum_required(VERSION 3.20)
# numacomp is C++: enabling CXX lets CMake link the C program with the C++ runtime (and is what
# numacomp's package configuration needs to find MPI's C++ part).
project(hello_icet C CXX)
find_package(numacomp REQUIRED)
add_executable(hello_icet hello_icet.c)
target_link_libraries(hello_icet PRIVATE numacomp::icet)
