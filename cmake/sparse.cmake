# Active-pixel encoding, wire formats, valid regions and row interleaving (docs/SPARSE.md).
# Included by the root CMakeLists.txt after the numacomp target exists.
target_sources(numacomp PRIVATE ${CMAKE_CURRENT_LIST_DIR}/../collectives/sparse.cpp)
