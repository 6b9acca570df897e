# libFuzzer targets (docs/RELIABILITY.md): each reads untrusted bytes the way numacomp does and
# must end in a result or a numacomp::Error, never a crash, under AddressSanitizer and
# UndefinedBehaviorSanitizer. Built when NUMACOMP_FUZZ=ON (clang); scripts/fuzz builds them in
# build-fuzz and runs each on its seed corpus in tests/fuzz/corpus/<target>.
set(NUMACOMP_FUZZ_FLAGS -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all)

function(numacomp_add_fuzzer name)
  add_executable(${name} ${name}.cpp)
  target_compile_options(${name} PRIVATE ${NUMACOMP_CXX_FLAGS} ${NUMACOMP_FUZZ_FLAGS})
  target_link_options(${name} PRIVATE ${NUMACOMP_FUZZ_FLAGS})
  target_link_libraries(${name} PRIVATE ${ARGN})
  set_property(GLOBAL APPEND PROPERTY NUMACOMP_FUZZERS ${name})
endfunction()

numacomp_add_fuzzer(fuzz_plan numacomp)
numacomp_add_fuzzer(fuzz_topology_text numacomp)
numacomp_add_fuzzer(fuzz_topology_xml numacomp)
numacomp_add_fuzzer(fuzz_piece numacomp)
if(OpenEXR_FOUND)
  numacomp_add_fuzzer(fuzz_exr numacomp_io)
endif()
if(TARGET numacomp_icet)
  numacomp_add_fuzzer(fuzz_icet_state numacomp::icet)
endif()

get_property(_fuzzers GLOBAL PROPERTY NUMACOMP_FUZZERS)
add_custom_target(fuzzers DEPENDS ${_fuzzers})
# The list scripts/fuzz runs, one target a line.
string(REPLACE ";" "\n" _fuzz_list "${_fuzzers}")
file(WRITE ${CMAKE_BINARY_DIR}/fuzzers.txt "${_fuzz_list}\n")
