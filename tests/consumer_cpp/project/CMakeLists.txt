# An application outside numacomp's build that uses an installed numacomp's C++ API. It sets no
# C++ standard: the compiler's default must do, since numacomp::numacomp carries its own (C++20).
cmake_minimum_required(VERSION 3.20)
project(hello_numacomp CXX)
find_package(numacomp REQUIRED)
add_executable(hello_numacomp main.cpp)
target_link_libraries(hello_numacomp PRIVATE numacomp::numacomp)
