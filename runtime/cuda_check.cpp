#include "runtime/cuda_check.hpp"

#include <string>

#include "runtime/error.hpp"

namespace numacomp::cuda_detail {

void throw_cuda_error(cudaError_t e, const char* what, const char* file, int line) {
  cudaGetLastError();  // clear a non-sticky error so later checks do not report it again
  throw Error("CUDA error in " + std::string(what) + " (" + file + ":" + std::to_string(line) +
              "): " + cudaGetErrorString(e));
}

}  // namespace numacomp::cuda_detail
