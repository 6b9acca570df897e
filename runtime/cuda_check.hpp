// CUDA error checking for numacomp's device code (internal header: needs the CUDA runtime API).
// Every CUDA runtime call goes through NUMACOMP_CUDA_CHECK, which throws numacomp::Error carrying
// the call, the place and cudaGetErrorString's text, so a CUDA failure reaches callers the same
// way as every other numacomp error. In runtime/ because the transports check CUDA calls too.
#pragma once

#include <cuda_runtime_api.h>

namespace numacomp::cuda_detail {

// Throws numacomp::Error("CUDA error in <what> at <file>:<line>: <cudaGetErrorString(e)>").
// Also clears the thread's last-error state so a later unrelated check does not see it again.
[[noreturn]] void throw_cuda_error(cudaError_t e, const char* what, const char* file, int line);

inline void check(cudaError_t e, const char* what, const char* file, int line) {
  if (e != cudaSuccess) throw_cuda_error(e, what, file, line);
}

}  // namespace numacomp::cuda_detail

#define NUMACOMP_CUDA_CHECK(call) ::numacomp::cuda_detail::check((call), #call, __FILE__, __LINE__)
