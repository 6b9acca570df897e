// GPU availability, device selection and images in device memory. This header needs no CUDA
// headers, so application code can use it whenever numacomp was built with CUDA
// (NUMACOMP_HAVE_CUDA=1); without a usable GPU at run time, cuda_usable() is false and callers fall
// back to the CPU quietly.
#pragma once

#include <mpi.h>

#include <string>

#include "runtime/image.hpp"

namespace numacomp {

// True when the CUDA runtime finds a device and a probe kernel runs on the current device and gives
// the right answer. Checked once per process and cached; never throws. On multi-GPU hosts call
// select_device() first, so the probe runs on the device this rank will use.
bool cuda_usable();
// Why cuda_usable() is false (the CUDA runtime's message), or "" when it is true.
std::string cuda_unusable_reason();

// Collective over comm: makes device (rank among the ranks of this host) % (visible devices) this
// process's current device, the usual one-GPU-per-rank binding (ranks beyond the device count
// share GPUs). The host is the real one, split_host(comm, 1): virtual hosts do not change which
// GPU a rank gets. Returns the device ordinal, or -1 (and changes nothing) when no device is
// visible. Every rank must call it; it never throws.
int select_device(MPI_Comm comm);

// Where a pointer's memory lives as the CUDA runtime sees it: device (or managed) memory that
// kernels on the current device can use, or host memory (pageable, pinned, or unknown to CUDA).
enum class MemorySpace { host, device };
MemorySpace memory_space(const void* p);

// An owning image in device memory of the current device. New images are empty (alpha 0, depth
// +infinity). view() gives device pointers, usable as DeviceEngine input or output.
class DeviceImage {
 public:
  DeviceImage() = default;
  explicit DeviceImage(const ImageDesc& desc);
  ~DeviceImage();
  DeviceImage(DeviceImage&& o) noexcept;
  DeviceImage& operator=(DeviceImage&& o) noexcept;
  DeviceImage(const DeviceImage&) = delete;
  DeviceImage& operator=(const DeviceImage&) = delete;

  const ImageDesc& desc() const { return desc_; }
  ImageView view() { return ImageView(desc_, color_, depth_); }
  ConstImageView view() const { return ConstImageView(desc_, color_, depth_); }
  operator ConstImageView() const { return view(); }

  // All three return when they are done: a kernel on any stream may read the cleared or uploaded
  // image, and the host may read the downloaded one. (A plain cudaMemcpy from pageable host memory
  // may return before the data has reached the device; upload waits for it.)
  void clear();                                // every pixel empty
  void upload(const ConstImageView& host);     // host image of the same description
  void download(const ImageView& host) const;  // into a host image of the same description

 private:
  void release() noexcept;
  ImageDesc desc_{};
  void* color_ = nullptr;
  float* depth_ = nullptr;
};

}  // namespace numacomp
