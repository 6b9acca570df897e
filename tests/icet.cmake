# Tests of numacomp's IceT 2.x compatible API (icet/): example programs written in C the
# way IceT applications are, compiled as C against IceT.h and linked with numacomp::icet, each
# checking the composited tile on the display rank against a serial double reference.
if(NOT TARGET numacomp_icet)
  return()
endif()
enable_language(C)

add_library(icet_test_util STATIC ${CMAKE_CURRENT_LIST_DIR}/icet/icet_test.c)
target_link_libraries(icet_test_util PUBLIC numacomp::icet)
set_target_properties(icet_test_util PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON)
target_compile_options(icet_test_util PRIVATE -Wall -Wextra)

foreach(example zbuffer_ubyte zbuffer_float blend_float features errors state tiles)
  add_executable(icet_${example} ${CMAKE_CURRENT_LIST_DIR}/icet/${example}.c)
  set_target_properties(icet_${example} PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON)
  target_compile_options(icet_${example} PRIVATE -Wall -Wextra)
  target_link_libraries(icet_${example} PRIVATE icet_test_util numacomp::icet m)
endforeach()

numacomp_add_mpi_test(icet_zbuffer_ubyte icet_zbuffer_ubyte LABELS icet)
numacomp_add_mpi_test(icet_zbuffer_float icet_zbuffer_float LABELS icet)
numacomp_add_mpi_test(icet_blend_float_ordered icet_blend_float ARGS ordered LABELS icet)
numacomp_add_mpi_test(icet_blend_float_unordered icet_blend_float ARGS unordered LABELS icet)
numacomp_add_mpi_test(icet_features icet_features RANKS 1 3 4 8 LABELS icet)
numacomp_add_mpi_test(icet_errors icet_errors RANKS 1 3 LABELS icet)
# ICET_MAGIC_K and ICET_MAX_IMAGE_SPLIT: any value through icetStateSetInteger; through the
# environment, invalid values (below 2, below 1, not a number) raise an error and keep the default,
# valid ones are taken.
numacomp_add_mpi_test(icet_state icet_state RANKS 1 2 3 4 5 LABELS icet)
numacomp_add_mpi_test(icet_state_env_invalid icet_state RANKS 1 3 LABELS icet
                      ENVIRONMENT ICET_MAGIC_K=1 ICET_MAX_IMAGE_SPLIT=none)
numacomp_add_mpi_test(icet_state_env_valid icet_state RANKS 2 LABELS icet
                      ENVIRONMENT ICET_MAGIC_K=3 ICET_MAX_IMAGE_SPLIT=4)
# Tiled displays (1x1, 2x1, 2x2, 3x1 and overlapping tiles of 64x48): icetCompositeImage and
# icetDrawFrame with floating viewports, every tile checked on its display rank.
numacomp_add_mpi_test(icet_tiles icet_tiles RANKS 1 2 3 4 5 6 7 8 LABELS icet)
# The benchmark (icet/bench) at a toy size: both modes, sparse patterns, its own result check.
numacomp_add_mpi_test(icet_bench_smoke icet_bench RANKS 3 LABELS icet
                      ARGS --width 64 --height 48 --frames 2 --warmup 1 --mode z,blend
                           --pattern rects,random)
# Through icetDrawFrame, the callback drawing into the render image numacomp lends without
# interlacing (its Compositor's working image) and into IceT's own render buffer with it.
numacomp_add_mpi_test(icet_bench_draw icet_bench RANKS 3 LABELS icet
                      ARGS --width 64 --height 48 --frames 2 --warmup 1 --mode z,blend
                           --pattern rects,dense --draw 1 --interlace 0)
numacomp_add_mpi_test(icet_bench_draw_interlaced icet_bench RANKS 2 LABELS icet
                      ARGS --width 63 --height 47 --frames 2 --warmup 1 --mode z,blend
                           --pattern random --draw 1)
# icetDrawFrame on a 2x2 grid of tiles of one size: the tiles drawn into one framebuffer and
# composited in one collective, tile 0 checked.
numacomp_add_mpi_test(icet_bench_draw_tiles icet_bench RANKS 4 LABELS icet
                      ARGS --width 64 --height 48 --frames 2 --warmup 1 --mode z,blend
                           --pattern rects,dense --tiles 2x2 --draw 1 --interlace 0)
# The same on a 2x2 grid of tiles of an odd-sized display, with every multi-tile strategy: each
# tile composited and displayed on its own rank, tile 0 checked.
numacomp_add_mpi_test(icet_bench_tiles icet_bench RANKS 4 5 LABELS icet
                      ARGS --width 65 --height 49 --frames 2 --warmup 1 --mode z,blend
                           --pattern rects --tiles 2x2
                           --strategy sequential,reduce,direct,split,vtree)

# Installs numacomp into the build tree and builds tests/icet/consumer/hello_icet.c against it,
# with CMake (find_package(numacomp), numacomp::icet) and with pkg-config (numacomp-icet), as
# docs/ICET.md describes; runs both.
get_filename_component(_icet_mpi_bin ${MPIEXEC_EXECUTABLE} DIRECTORY)
find_program(NUMACOMP_MPICC NAMES mpicc HINTS ${_icet_mpi_bin})
numacomp_add_install_test(icet_install ${CMAKE_CURRENT_LIST_DIR}/icet/consumer
                          ${CMAKE_CURRENT_LIST_DIR}/icet/install_test.cmake "icet;install"
                          -DMPICC=${NUMACOMP_MPICC})
