// GoogleTest main for MPI test programs: see mpi_test_runner.hpp.
#include "mpi_test_runner.hpp"

int main(int argc, char** argv) {
  return numacomp::test::run_mpi_tests(argc, argv);
}
