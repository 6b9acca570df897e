// The main of the one-process CUDA test programs (test_cuda_kernels, test_cuda_render): runs the
// selected tests and, when every one of them skipped (no usable GPU), says so and exits with 77,
// which CTest reports as skipped (SKIP_RETURN_CODE in tests/cuda.cmake).
#pragma once

#include <gtest/gtest.h>

#include <cstdio>

#include "collectives/cuda/device.hpp"

namespace numacomp::test {

inline constexpr int kCudaSkipCode = 77;

inline int run_cuda_tests(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  const int rc = RUN_ALL_TESTS();
  const testing::UnitTest& u = *testing::UnitTest::GetInstance();
  if (rc == 0 && u.test_to_run_count() > 0 && u.skipped_test_count() == u.test_to_run_count()) {
    std::printf("SKIPPED: no usable GPU (%s); every selected test needs one\n",
                cuda_unusable_reason().c_str());
    return kCudaSkipCode;
  }
  return rc;
}

}  // namespace numacomp::test
