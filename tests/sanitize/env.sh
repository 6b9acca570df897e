# The environment of numacomp's sanitizer runs (scripts/test --sanitize address|thread), sourced
# with the sanitizer's name. mpiexec hands it on to every rank.
dir="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
case "$1" in
  address)
    # detect_odr_violation=0: Open MPI's components, loaded with dlopen, define some globals
    # twice (the same object file linked into libmpi and a component), which is Open MPI's and
    # harmless. abort_on_error=0 and the exit code 1 keep an ASan report a test failure rather
    # than a core dump.
    # fast_unwind_on_malloc=0: Open MPI and libgomp have no frame pointers, and the suppressions
    # below need whole stacks to see that an allocation was made inside them.
    export ASAN_OPTIONS="detect_odr_violation=0:detect_leaks=1:abort_on_error=0:exitcode=1:fast_unwind_on_malloc=0"
    # Open MPI unloads its components at MPI_Finalize; LeakSanitizer could then name no frame of
    # theirs and no suppression could match. Kept loaded, they are named (mca_*).
    export OMPI_MCA_mca_base_component_disable_dlclose=1
    export LSAN_OPTIONS="suppressions=$dir/lsan.supp:print_suppressions=0"
    export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
    # hwloc reads XML through a plugin built on libxml2 and unloads it when done, after which
    # LeakSanitizer can name neither of them in a report, so libxml2's allocations that live as
    # long as the process cannot be suppressed by name. hwloc's own XML reader reads the same
    # documents and leaves nothing behind.
    export HWLOC_LIBXML_IMPORT=0
    ;;
  thread)
    export TSAN_OPTIONS="suppressions=$dir/tsan.supp:halt_on_error=1:second_deadlock_stack=1"
    # GCC's OpenMP runtime (libgomp) is not built with ThreadSanitizer, so TSan does not see its
    # barriers and would report every parallel loop as a race. One OpenMP thread per rank keeps
    # those false reports out; numacomp's own threads (transport progress, the frame loop) are
    # still checked.
    export OMP_NUM_THREADS=1
    ;;
esac
unset dir
