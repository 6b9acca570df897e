# icet_bench: times icetCompositeImage through the IceT API alone (icet_bench.c), so the same
# source also builds against Kitware's IceT for a like-for-like comparison. Not a test; a smoke
# run of it is registered with the IceT tests (tests/icet.cmake).
enable_language(C)
add_executable(icet_bench icet_bench.c)
set_target_properties(icet_bench PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON)
target_compile_options(icet_bench PRIVATE -Wall -Wextra)
target_link_libraries(icet_bench PRIVATE numacomp::icet m)
