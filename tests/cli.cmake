# End-to-end tests of the numacomp command (included by tests/CMakeLists.txt): generated per-rank
# EXR files composited by `mpirun -n P numacomp composite` and checked against reference_composite,
# bad inputs that must fail on every rank with one message and exit code 1 (never hang: each case
# has a timeout), `numacomp render` with its built-in check, and `numacomp bench`.
#
# Cases that read or write EXR files are registered without OpenEXR too, but DISABLED, so CTest
# lists them as not run instead of passing them silently.

add_executable(cli_tool cli/cli_tool.cpp)
target_compile_options(cli_tool PRIVATE ${NUMACOMP_CXX_FLAGS})
target_link_libraries(cli_tool PRIVATE numacomp numacomp_io)
if(OpenEXR_FOUND)
  target_link_libraries(cli_tool PRIVATE OpenEXR::OpenEXR)
endif()

set(CLI_WORK ${CMAKE_CURRENT_BINARY_DIR}/cli)
set(CLI_SCRIPT ${CMAKE_CURRENT_SOURCE_DIR}/cli/run_case.cmake)
set(CLI_TOOL $<TARGET_FILE:cli_tool>)
set(CLI_EXE $<TARGET_FILE:numacomp_cli>)

# cli_case(name [EXR] [NP p] CMD a b ... [other run_case.cmake variables as KEY value])
# List-valued keys (CMD CHECK EXISTS ABSENT JSON_EXPECT) take several values; no value may
# contain "[" or "]" (CMake list syntax) or ";".
function(cli_case name)
  cmake_parse_arguments(C "EXR" "NP;WORKDIR;EXPECT_RC;EXPECT_ONCE;EXPECT_OUT_ONCE;EXPECT_REGEX;JSON"
                        "CMD;CHECK;EXISTS;ABSENT;JSON_EXPECT;FIXTURES_SETUP;FIXTURES_REQUIRED"
                        ${ARGN})
  set(defs)
  foreach(key WORKDIR EXPECT_RC EXPECT_ONCE EXPECT_OUT_ONCE EXPECT_REGEX JSON)
    if(DEFINED C_${key})
      list(APPEND defs "-D${key}=${C_${key}}")
    endif()
  endforeach()
  foreach(key CMD CHECK EXISTS ABSENT JSON_EXPECT)
    if(DEFINED C_${key})
      list(JOIN C_${key} "|" joined)
      list(APPEND defs "-D${key}=${joined}")
    endif()
  endforeach()
  set(test cli.${name})
  add_test(NAME ${test} COMMAND ${CMAKE_COMMAND} ${defs} -P ${CLI_SCRIPT})
  set(np 1)
  if(C_NP)
    set(np ${C_NP})
  endif()
  set_tests_properties(${test} PROPERTIES LABELS "cli;mpi" TIMEOUT 180 PROCESSORS ${np}
                                          ENVIRONMENT "${NUMACOMP_MPI_TEST_ENV}")
  if(C_FIXTURES_SETUP)
    set_tests_properties(${test} PROPERTIES FIXTURES_SETUP "${C_FIXTURES_SETUP}")
  endif()
  if(C_FIXTURES_REQUIRED)
    set_tests_properties(${test} PROPERTIES FIXTURES_REQUIRED "${C_FIXTURES_REQUIRED}")
  endif()
  if(C_EXR AND NOT OpenEXR_FOUND)
    set_tests_properties(${test} PROPERTIES DISABLED TRUE)
  endif()
endfunction()

# The mpirun prefix for P ranks, as a list.
function(cli_mpirun out np)
  set(${out} ${MPIEXEC_EXECUTABLE} ${MPIEXEC_NUMPROC_FLAG} ${np} --oversubscribe --bind-to none
             ${MPIEXEC_PREFLAGS} ${CLI_EXE} PARENT_SCOPE)
endfunction()

# --- generated inputs: cli_parts(set ranks width height mode [gen flags]) -----------------------------
function(cli_parts set ranks width height mode)
  set(CLI_${set}_RANKS ${ranks} PARENT_SCOPE)
  set(CLI_${set}_SIZE ${width} ${height} PARENT_SCOPE)
  cli_case(gen.${set} EXR WORKDIR ${CLI_WORK}/${set}
           CMD ${CLI_TOOL} gen --dir ${CLI_WORK}/${set} --ranks ${ranks} --width ${width}
               --height ${height} --mode ${mode} --seed ${ranks}${width} ${ARGN}
           FIXTURES_SETUP cli_${set})
endfunction()

cli_parts(p1z 1 23 17 z)
cli_parts(p1o 1 23 17 over)
cli_parts(p3z 3 37 29 z)
cli_parts(p3o 3 37 29 over --with-z)  # over-mode parts that also carry Z: --mode over must ignore it
cli_parts(p4z 4 41 33 z)
cli_parts(p4o 4 41 33 over)
cli_parts(missing 3 16 12 z --missing 2)
cli_parts(baddisplay 3 16 12 z --bad-display 1)

# --- composite and check: cli_composite(name set mode precision [composite flags]) --------------------
# `mode` is what the result must be composited in (and what the checker uses); the flags decide how
# numacomp gets there (explicitly or from the inputs). Over mode's tolerance is 4 P units in the last
# place, the same pass mark as `numacomp render`'s check (apps/render.cpp explains it).
function(cli_composite name set mode precision)
  cmake_parse_arguments(X "" "ORDER" "" ${ARGN})
  set(np ${CLI_${set}_RANKS})
  list(GET CLI_${set}_SIZE 0 width)
  list(GET CLI_${set}_SIZE 1 height)
  set(dir ${CLI_WORK}/${set})
  set(work ${CLI_WORK}/out.${name})
  set(parts)
  math(EXPR last "${np} - 1")
  foreach(r RANGE ${last})
    list(APPEND parts ${dir}/part-${r}.exr)
  endforeach()
  set(order_args)
  set(check_order)
  if(X_ORDER)
    set(order_args --order ${X_ORDER})
    set(check_order --order ${X_ORDER})
  endif()
  math(EXPR tol "4 * ${np}")
  cli_mpirun(mpirun ${np})
  cli_case(composite.${name} EXR NP ${np} WORKDIR ${work}
           CMD ${mpirun} composite --input ${dir}/part-{rank}.exr --output ${work}/result.exr
               --stats ${work}/stats.json --frames 2 --precision ${precision} ${order_args}
               ${X_UNPARSED_ARGUMENTS}
           CHECK ${CLI_TOOL} check --result ${work}/result.exr --mode ${mode} --precision ${precision}
                 ${check_order} --tolerance-ulp ${tol} ${parts}
           JSON ${work}/stats.json
           JSON_EXPECT ranks=${np} width=${width} height=${height} mode=${mode}
                       precision=${precision} frames=2
           FIXTURES_REQUIRED cli_${set})
endfunction()

cli_composite(p1.z.auto p1z z rgba32f)
cli_composite(p1.over.auto p1o over rgba16f)
cli_composite(p3.z.bswap p3z z rgba32f --strategy bswap)
cli_composite(p3.z.direct.rgba16f p3z z rgba16f --strategy direct)
cli_composite(p3.z.radixk3.rgba8 p3z z rgba8 --strategy radixk:3)
cli_composite(p3.over.order p3o over rgba32f --mode over ORDER 2,0,1)
cli_composite(p3.over.direct.rgba8 p3o over rgba8 --mode over --strategy direct)
cli_composite(p4.z.auto p4z z rgba32f)
cli_composite(p4.z.radixk22.rgba8 p4z z rgba8 --strategy radixk:2,2)
cli_composite(p4.z.direct.root2 p4z z rgba16f --strategy direct --root 2)
# Depth mode: depth alone travels; the result has Z and empty colour, exact.
cli_composite(p3.depth p3z depth rgba32f --mode depth)
cli_composite(p4.depth.device_auto p4z depth rgba8 --mode depth --device auto --strategy direct)
cli_composite(p4.over.bswap.order p4o over rgba32f --strategy bswap ORDER 3,1,0,2)
cli_composite(p4.over.radixk4.rgba16f p4o over rgba16f --strategy radixk:4)

# --- bad input: one message from rank 0, exit code 1 on every rank, nothing written ----------------
function(cli_bad name set message)
  set(np ${CLI_${set}_RANKS})
  set(work ${CLI_WORK}/out.bad.${name})
  cli_mpirun(mpirun ${np})
  cli_case(bad.${name} EXR NP ${np} WORKDIR ${work}
           CMD ${mpirun} composite --input ${CLI_WORK}/${set}/part-{rank}.exr
               --output ${work}/result.exr --stats ${work}/stats.json ${ARGN}
           EXPECT_RC 1 EXPECT_ONCE "numacomp: error: ${message}"
           ABSENT ${work}/result.exr ${work}/stats.json
           FIXTURES_REQUIRED cli_${set})
endfunction()

cli_bad(missing missing "rank 2: cannot read ${CLI_WORK}/missing/part-2.exr: no such file")
cli_bad(display baddisplay "the inputs disagree on the display window: ${CLI_WORK}/baddisplay/part-0.exr has 16x12 at (3,-2), ${CLI_WORK}/baddisplay/part-1.exr has 17x12 at (3,-2)")
cli_bad(mode_z_without_z p4o "--mode z needs a Z channel in every input" --mode z)
cli_bad(root p3z "rank 0: --root 3 is not a rank of this job (0..2)" --root 3)
cli_bad(order p3z "rank 0: visibility order [0,1,1] names rank 1 twice" --order 0,1,1)
cli_bad(strategy p4z "rank 0: radix-k vector [3,2] multiplies to 6 but there are 4 ranks"
        --strategy radixk:3,2)

cli_mpirun(mpirun3 3)
if(NOT OpenEXR_FOUND)
  # What the disabled cases would need, said once on every rank's behalf.
  cli_case(composite.without_openexr NP 3
           CMD ${mpirun3} composite --input part-{rank}.exr --output result.exr
           EXPECT_RC 1 EXPECT_ONCE "numacomp was built without OpenEXR")
endif()
cli_case(bad.output_dir EXR NP 3 WORKDIR ${CLI_WORK}/out.bad.output_dir
         CMD ${mpirun3} composite --input ${CLI_WORK}/p3z/part-{rank}.exr
             --output ${CLI_WORK}/out.bad.output_dir/no/such/dir/result.exr
         EXPECT_RC 1 EXPECT_ONCE "does not exist"
         FIXTURES_REQUIRED cli_p3z)

# --- command-line errors and help: printed once, CLI11's exit code on every rank ----------------------
cli_case(usage.missing_output NP 3 CMD ${mpirun3} composite --input x.exr
         EXPECT_RC 106 EXPECT_ONCE "--output is required")
cli_case(usage.help NP 3 CMD ${mpirun3} --help EXPECT_OUT_ONCE "Subcommands:")

# --- --device: the GPU where every rank has a usable one, else the CPU ------------------------------
# z mode is bit-exact on either, so `--device gpu` must write the same file as `--device cpu`,
# whether it ran on the GPU or fell back (as it does without a GPU or without CUDA). The summary
# says which, and which one depends on the machine running the test, so its check accepts both:
# ", device gpu" or "gpu unavailable: <why>". (With a pass regex CTest ignores the exit code; the
# fail regex catches every failure of run_case.cmake, which all end in message(FATAL_ERROR).)
function(cli_device_tolerant test)
  set_tests_properties(${test} PROPERTIES PASS_REGULAR_EXPRESSION ", device gpu|gpu unavailable: "
                                          FAIL_REGULAR_EXPRESSION "CMake Error")
endfunction()
set(work ${CLI_WORK}/out.device)
cli_case(device.cpu EXR NP 3 WORKDIR ${work}/cpu
         CMD ${mpirun3} composite --input ${CLI_WORK}/p3z/part-{rank}.exr
             --output ${work}/cpu/result.exr --stats ${work}/cpu/stats.json --device cpu
         EXPECT_OUT_ONCE ", device cpu"
         JSON ${work}/cpu/stats.json JSON_EXPECT device=cpu encoding=sparse
         FIXTURES_SETUP cli_device_cpu FIXTURES_REQUIRED cli_p3z)
cli_case(device.gpu EXR NP 3 WORKDIR ${work}/gpu
         CMD ${mpirun3} composite --input ${CLI_WORK}/p3z/part-{rank}.exr
             --output ${work}/gpu/result.exr --device gpu --frames 2
         CHECK ${CMAKE_COMMAND} -E compare_files ${work}/cpu/result.exr ${work}/gpu/result.exr
         FIXTURES_REQUIRED cli_p3z cli_device_cpu)
cli_device_tolerant(cli.device.gpu)
# auto falls back silently, and a flag only the CPU honours selects the CPU.
cli_case(device.auto_interleave EXR NP 3 WORKDIR ${work}/auto
         CMD ${mpirun3} composite --input ${CLI_WORK}/p3z/part-{rank}.exr
             --output ${work}/auto/result.exr --stats ${work}/auto/stats.json --device auto
             --interleave
         EXPECT_OUT_ONCE ", device cpu"
         JSON ${work}/auto/stats.json JSON_EXPECT device=cpu encoding=sparse
         CHECK ${CMAKE_COMMAND} -E compare_files ${work}/cpu/result.exr ${work}/auto/result.exr
         FIXTURES_REQUIRED cli_p3z cli_device_cpu)
set_tests_properties(cli.device.auto_interleave PROPERTIES FAIL_REGULAR_EXPRESSION
                                                           "gpu unavailable")
# The GPU's sparse encoding (empty tiles not read) gives the CPU's bytes.
cli_case(device.gpu_sparse EXR NP 3 WORKDIR ${work}/gpu_sparse
         CMD ${mpirun3} composite --input ${CLI_WORK}/p3z/part-{rank}.exr
             --output ${work}/gpu_sparse/result.exr --device gpu --encoding sparse --frames 2
         CHECK ${CMAKE_COMMAND} -E compare_files ${work}/cpu/result.exr
             ${work}/gpu_sparse/result.exr
         FIXTURES_REQUIRED cli_p3z cli_device_cpu)
cli_device_tolerant(cli.device.gpu_sparse)
cli_composite(p4.over.device_auto p4o over rgba16f --device auto --strategy radixk:2,2)
cli_case(render.device_gpu NP 3 WORKDIR ${CLI_WORK}/out.render.device_gpu
         CMD ${mpirun3} render --width 64 --height 48 --out ${CLI_WORK}/out.render.device_gpu
             --device gpu --frames 2
         JSON ${CLI_WORK}/out.render.device_gpu/stats.json
         JSON_EXPECT ranks=3 mode=z check.passed=ON check.depth_mismatches=0)
cli_device_tolerant(cli.render.device_gpu)
# The renderer flags the framebuffer's empty tiles as it draws (--encoding sparse).
cli_case(render.device_gpu_sparse NP 3 WORKDIR ${CLI_WORK}/out.render.device_gpu_sparse
         CMD ${mpirun3} render --width 83 --height 45 --out ${CLI_WORK}/out.render.device_gpu_sparse
             --device gpu --encoding sparse --frames 2
         JSON ${CLI_WORK}/out.render.device_gpu_sparse/stats.json
         JSON_EXPECT ranks=3 mode=z check.passed=ON check.depth_mismatches=0)
cli_device_tolerant(cli.render.device_gpu_sparse)
# --one-pass: the rounds asked for (on the CPU they are what runs anyway); a bad value is one
# error.
cli_case(render.one_pass_off NP 3 WORKDIR ${CLI_WORK}/out.render.one_pass_off
         CMD ${mpirun3} render --width 33 --height 17 --out ${CLI_WORK}/out.render.one_pass_off
             --one-pass off --frames 2
         JSON ${CLI_WORK}/out.render.one_pass_off/stats.json
         JSON_EXPECT ranks=3 one_pass=OFF check.passed=ON)
cli_case(bad.one_pass NP 3 WORKDIR ${CLI_WORK}/out.bad.one_pass
         CMD ${mpirun3} render --width 16 --height 8 --one-pass maybe
         EXPECT_RC 105 EXPECT_ONCE "--one-pass: maybe not in {on,off}")
# On a GPU the renderer draws with a CUDA kernel into the framebuffer in the working format; the
# volume at rgba8, with its parts drawn once more and downloaded for the check and --parts.
cli_case(render.device_gpu_over EXR NP 3 WORKDIR ${CLI_WORK}/out.render.device_gpu_over
         CMD ${mpirun3} render --width 61 --height 37 --out ${CLI_WORK}/out.render.device_gpu_over
             --device gpu --mode over --precision rgba8 --parts --frames 2
         JSON ${CLI_WORK}/out.render.device_gpu_over/stats.json
         JSON_EXPECT ranks=3 mode=over check.passed=ON)
cli_device_tolerant(cli.render.device_gpu_over)
# What the GPU path cannot do, asked for with --device gpu, is one clear error on every rank.
cli_bad(device_gpu_opaque p3z
        "rank 0: --device gpu cannot honour --opaque: the device engine composites z, over or depth mode at the working precision, without --opaque, --interleave or --locality (use --device auto or cpu)"
        --device gpu --opaque)
cli_bad(transport_cuda_cpu p3z
        "rank 0: --transport cuda is for images in GPU memory: add --device gpu or auto"
        --transport cuda)
cli_bad(device_gpu_interleave p3z "rank 0: --device gpu cannot honour --interleave:" --device gpu
        --interleave)

# --- the renderer: its own reference check, and its parts through `numacomp composite` ----------------
cli_case(render.z NP 3 WORKDIR ${CLI_WORK}/out.render.z
         CMD ${mpirun3} render --width 96 --height 64 --out ${CLI_WORK}/out.render.z --frames 2
         EXISTS ${CLI_WORK}/out.render.z/result.png
         JSON ${CLI_WORK}/out.render.z/stats.json
         JSON_EXPECT ranks=3 width=96 height=64 mode=z check.passed=ON check.depth_mismatches=0
                     frames=2 device=cpu)
cli_mpirun(mpirun4 4)
cli_case(render.over NP 4 WORKDIR ${CLI_WORK}/out.render.over
         CMD ${mpirun4} render --width 80 --height 60 --out ${CLI_WORK}/out.render.over --mode over
             --order 3,1,0,2 --strategy radixk:2,2 --precision rgba16f
         EXISTS ${CLI_WORK}/out.render.over/result.png
         JSON ${CLI_WORK}/out.render.over/stats.json
         JSON_EXPECT ranks=4 mode=over precision=rgba16f check.passed=ON k.0=2 k.1=2 order.0=3)

foreach(mode z over)
  set(work ${CLI_WORK}/render_parts_${mode})
  set(order_args)
  if(mode STREQUAL "over")
    set(order_args --order 1,2,0)
  endif()
  cli_case(render.parts_only.${mode} EXR NP 3 WORKDIR ${work}
           CMD ${mpirun3} render --parts-only --width 50 --height 40 --out ${work} --mode ${mode}
               ${order_args}
           EXISTS ${work}/parts/part-0.exr ${work}/parts/part-2.exr
           ABSENT ${work}/result.png
           FIXTURES_SETUP cli_render_parts_${mode})
  cli_case(render.parts_composite.${mode} EXR NP 3 WORKDIR ${work}/composite
           CMD ${mpirun3} composite --input ${work}/parts/part-{rank}.exr
               --output ${work}/composite/result.exr ${order_args}
           CHECK ${CLI_TOOL} check --result ${work}/composite/result.exr --mode ${mode}
                 --precision rgba32f ${order_args} --tolerance-ulp 12
                 ${work}/parts/part-0.exr ${work}/parts/part-1.exr ${work}/parts/part-2.exr
           FIXTURES_REQUIRED cli_render_parts_${mode})
endforeach()

# --- the benchmark: every variant measured and reported ---------------------------------------------
cli_case(bench.z NP 4 WORKDIR ${CLI_WORK}/out.bench.z
         CMD ${mpirun4} bench --width 64 --height 48 --frames 3 --warmup 1
             --strategy bswap,direct,radixk:2,2 --precision rgba8,rgba32f --encoding dense
             --json ${CLI_WORK}/out.bench.z/bench.json
         EXPECT_OUT_ONCE "radixk:2,2 rgba8"
         JSON ${CLI_WORK}/out.bench.z/bench.json
         JSON_EXPECT ranks=4 "#variants=6" variants.0.strategy=bswap variants.0.precision=rgba8
                     variants.4.strategy=radixk:2,2 variants.4.k.1=2 variants.5.precision=rgba32f
                     variants.5.frames=3)
cli_case(bench.over.sparse NP 3 WORKDIR ${CLI_WORK}/out.bench.over
         CMD ${mpirun3} bench --width 40 --height 30 --frames 2 --warmup 0 --mode over
             --active 0.3,0.1,0.5 --strategy auto,direct --encoding sparse --output caller,lent
             --json ${CLI_WORK}/out.bench.over/bench.json
         EXPECT_OUT_ONCE "direct rgba32f lr"
         JSON ${CLI_WORK}/out.bench.over/bench.json
         JSON_EXPECT ranks=3 mode=over "#variants=4" variants.2.k.0=3 variants.0.encoding=sparse
                     variants.0.output=caller variants.3.output=lent)
# Depth mode: depth alone travels, 4 bytes a pixel whatever the colour precision. Direct send at 3
# ranks moves 2 of 3 pieces of 1200 pixels from every rank, and the gather 2 pieces: 3200 pixels.
cli_case(bench.depth NP 3 WORKDIR ${CLI_WORK}/out.bench.depth
         CMD ${mpirun3} bench --width 40 --height 30 --frames 2 --warmup 0 --mode depth
             --precision rgba8,rgba32f --strategy direct --encoding dense
             --json ${CLI_WORK}/out.bench.depth/bench.json
         JSON ${CLI_WORK}/out.bench.depth/bench.json
         JSON_EXPECT ranks=3 mode=depth "#variants=2" variants.0.bytes_sent=12800
                     variants.1.bytes_sent=12800)
# A long run leaves the processes as it found them after warm-up: resident memory within a few MiB,
# no descriptor or mapping more (every variant, shm and mpi, dense and sparse, over 1000 frames).
cli_case(bench.resources NP 3 WORKDIR ${CLI_WORK}/out.bench.resources
         CMD ${mpirun3} bench --width 40 --height 30 --frames 1000 --warmup 100 --precision rgba8
             --transport shm,mpi --copy-mib 0
             --json ${CLI_WORK}/out.bench.resources/bench.json
         EXPECT_OUT_ONCE "open descriptors 0, mappings 0: flat"
         JSON ${CLI_WORK}/out.bench.resources/bench.json
         JSON_EXPECT resources.flat=1 resources.descriptors_growth=0 resources.mappings_growth=0)
# Several modes in one run: each variant's label and JSON name its mode.
cli_case(bench.modes NP 3 WORKDIR ${CLI_WORK}/out.bench.modes
         CMD ${mpirun3} bench --width 40 --height 30 --frames 2 --warmup 0 --mode z,depth
             --precision rgba8 --strategy direct --encoding dense
             --json ${CLI_WORK}/out.bench.modes/bench.json
         EXPECT_OUT_ONCE "depth shm dense direct rgba8"
         JSON ${CLI_WORK}/out.bench.modes/bench.json
         JSON_EXPECT mode=z,depth "#variants=2" variants.0.mode=z variants.0.bytes_sent=25600
                     variants.1.mode=depth variants.1.bytes_sent=12800)
cli_case(bad.bench_gpu_modes NP 3 WORKDIR ${CLI_WORK}/out.bad.bench_gpu_modes
         CMD ${mpirun3} bench --width 16 --height 16 --mode z,depth --device gpu
         EXPECT_RC 1 EXPECT_ONCE "numacomp: error: rank 0: the GPU benchmark measures one mode (z, over or depth), not 2")
# The GPU benchmark lays out a fraction of active pixels at random or in rectangles only.
cli_case(bad.bench_gpu_rows NP 3 WORKDIR ${CLI_WORK}/out.bad.bench_gpu_rows
         CMD ${mpirun3} bench --width 16 --height 16 --device gpu --active 0.5
         EXPECT_RC 1 EXPECT_ONCE "numacomp: error: rank 0: --device gpu lays out --active's pixels with --pattern random or rects, not rows")
# `--transport cuda` is the GPU comparison and stands alone.
cli_case(bad.bench_cuda_mixed NP 3 WORKDIR ${CLI_WORK}/out.bad.bench_cuda
         CMD ${mpirun3} bench --width 16 --height 16 --transport cuda,shm
         EXPECT_RC 1 EXPECT_ONCE "numacomp: error: rank 0: --transport cuda runs alone")
# A count out of range names its bounds (not the largest double); an allocation that fails says
# that memory ran out, on every rank alike (2^48 pixels, 4 PiB of rgba32f: more than a process can
# map with x86-64's 47-bit user addresses, so it fails whatever the overcommit policy).
cli_case(bad.bench_frames NP 3 WORKDIR ${CLI_WORK}/out.bad.bench_frames
         CMD ${mpirun3} bench --width 16 --height 16 --frames -1
         EXPECT_RC 105 EXPECT_ONCE "--frames: Value -1 not in range 1 to 2147483647")
cli_case(bad.bench_memory NP 3 WORKDIR ${CLI_WORK}/out.bad.bench_memory
         CMD ${mpirun3} bench --width 16777216 --height 16777216 --frames 1 --copy-mib 0
         EXPECT_RC 1 EXPECT_ONCE "numacomp: error: rank 0: out of memory: this rank could not allocate")
# The seed paper's Scale-1 active ratios, dense against sparse: sparse must send fewer bytes.
cli_case(bench.scale1 NP 4 WORKDIR ${CLI_WORK}/out.bench.scale1
         CMD ${mpirun4} bench --width 64 --height 64 --frames 2 --warmup 0 --scene scale1
             --strategy bswap --json ${CLI_WORK}/out.bench.scale1/bench.json
         EXPECT_OUT_ONCE "active 0.10,0.15,0.17,0.24"
         JSON ${CLI_WORK}/out.bench.scale1/bench.json
         JSON_EXPECT "#variants=2" variants.0.encoding=dense variants.1.encoding=sparse)
# The bound: the copy bandwidth measured in the run heads the table, and every variant has the
# bytes its frame must touch (collectives/bound.hpp). 2 ranks, binary swap, 64x48 rgba8 with depth
# (8 bytes a pixel, 24576 bytes an image): rank 0 reads its input and writes its working image
# (2 x 24576), reads its half and its partner's (24576) and writes its half (12288), then reads
# both results and writes the output (2 x 24576); rank 1 the same without the gather. 221184 in
# all, 135168 the busiest rank.
cli_mpirun(mpirun2 2)
cli_case(bench.bound NP 2 WORKDIR ${CLI_WORK}/out.bench.bound
         CMD ${mpirun2} bench --width 64 --height 48 --frames 2 --warmup 0 --precision rgba8
             --strategy bswap --encoding dense --copy-mib 8
             --json ${CLI_WORK}/out.bench.bound/bench.json
         EXPECT_OUT_ONCE "copy bandwidth (memcpy of 8 MiB a rank by its 1 compositing thread, bytes read + written): 1 rank"
         JSON ${CLI_WORK}/out.bench.bound/bench.json
         JSON_EXPECT "#variants=1" bandwidth.copy_bytes=8388608 bandwidth.threads_per_rank=1
                     variants.0.touched_bytes=221184
                     variants.0.touched_max_rank_bytes=135168)
cli_case(bench.bound.sparse NP 4 WORKDIR ${CLI_WORK}/out.bench.bound.sparse
         CMD ${mpirun4} bench --width 64 --height 48 --frames 2 --warmup 0 --precision rgba8
             --strategy bswap,direct --encoding dense,sparse --active 0.5 --copy-mib 8
             --json ${CLI_WORK}/out.bench.bound.sparse/bench.json
         EXPECT_OUT_ONCE "sent/frame   ratio       touched  x bound"
         JSON ${CLI_WORK}/out.bench.bound.sparse/bench.json
         JSON_EXPECT "#variants=4" variants.3.encoding=sparse variants.3.strategy=direct
                     bandwidth.copy_bytes=8388608)
# The lent framebuffer beside the copied input: the same frame without the load's write of the
# working image (2 x 24576 bytes less than bench.bound's 221184). Rectangles of activity.
cli_case(bench.framebuffer NP 2 WORKDIR ${CLI_WORK}/out.bench.framebuffer
         CMD ${mpirun2} bench --width 64 --height 48 --frames 2 --warmup 0 --precision rgba8
             --strategy bswap --encoding dense --input copy,framebuffer --copy-mib 8
             --json ${CLI_WORK}/out.bench.framebuffer/bench.json
         EXPECT_OUT_ONCE "shm dense bswap rgba8 fb"
         JSON ${CLI_WORK}/out.bench.framebuffer/bench.json
         JSON_EXPECT "#variants=2" variants.0.input=copy variants.1.input=framebuffer
                     variants.0.touched_bytes=221184 variants.1.touched_bytes=172032)
cli_case(bench.pattern NP 3 WORKDIR ${CLI_WORK}/out.bench.pattern
         CMD ${mpirun3} bench --width 40 --height 30 --frames 1 --warmup 0 --active 0.25
             --pattern rects --encoding sparse --strategy bswap --copy-mib 0
             --json ${CLI_WORK}/out.bench.pattern/bench.json
         EXPECT_OUT_ONCE "(rects)"
         JSON ${CLI_WORK}/out.bench.pattern/bench.json
         JSON_EXPECT pattern=rects)
# Without the measurement there is no bound: the table says so, and the JSON has null.
cli_case(bench.no_bound NP 2 WORKDIR ${CLI_WORK}/out.bench.no_bound
         CMD ${mpirun2} bench --width 32 --height 32 --frames 1 --warmup 0 --strategy bswap
             --encoding dense --copy-mib 0 --json ${CLI_WORK}/out.bench.no_bound/bench.json
         EXPECT_OUT_ONCE "copy bandwidth not measured (--copy-mib 0): no bound"
         JSON ${CLI_WORK}/out.bench.no_bound/bench.json
         JSON_EXPECT variants.0.x_bound= variants.0.touched_bytes=184320)
