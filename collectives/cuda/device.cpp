#include "collectives/cuda/device.hpp"

#include <cuda_runtime_api.h>

#include <cmath>
#include <mutex>
#include <utility>

#include "collectives/cuda/blend_kernels.hpp"
#include "runtime/cuda_check.hpp"
#include "runtime/error.hpp"
#include "runtime/hosts.hpp"

namespace numacomp {

namespace {

struct Probe {
  bool usable = false;
  std::string reason;
};

Probe run_probe() {
  Probe p;
  int count = 0;
  const cudaError_t e = cudaGetDeviceCount(&count);
  if (e != cudaSuccess) {
    cudaGetLastError();
    p.reason = std::string("no usable CUDA device: ") + cudaGetErrorString(e);
    return p;
  }
  if (count == 0) {
    p.reason = "no CUDA device is visible";
    return p;
  }
  // A device can be listed and still unable to run this build's kernels (no matching machine code
  // or PTX, a broken driver): run one kernel and check its result.
  float* d = nullptr;
  try {
    NUMACOMP_CUDA_CHECK(cudaMalloc(reinterpret_cast<void**>(&d), 4 * sizeof(float)));
    cuda_fill_depth(d, 2.5f, 4, nullptr);
    float h[4] = {0, 0, 0, 0};
    NUMACOMP_CUDA_CHECK(cudaMemcpy(h, d, sizeof h, cudaMemcpyDeviceToHost));
    for (float v : h)
      if (v != 2.5f) throw Error("the probe kernel returned a wrong value");
    NUMACOMP_CUDA_CHECK(cudaFree(d));
    p.usable = true;
  } catch (const std::exception& ex) {
    if (d) cudaFree(d);
    cudaGetLastError();
    p.reason = std::string("CUDA device present but unusable: ") + ex.what();
  }
  return p;
}

const Probe& probe() {
  static const Probe p = run_probe();
  return p;
}

}  // namespace

bool cuda_usable() {
  return probe().usable;
}

std::string cuda_unusable_reason() {
  return probe().reason;
}

int select_device(MPI_Comm comm) {
  // The real host, not a virtual one: GPUs are physical, and ranks on different virtual hosts of
  // one machine still share its devices.
  MPI_Comm host = split_host(comm, 1);
  int local = 0;
  MPI_Comm_rank(host, &local);
  MPI_Comm_free(&host);
  int count = 0;
  if (cudaGetDeviceCount(&count) != cudaSuccess || count == 0) {
    cudaGetLastError();
    return -1;
  }
  const int dev = local % count;
  if (cudaSetDevice(dev) != cudaSuccess) {
    cudaGetLastError();
    return -1;
  }
  return dev;
}

MemorySpace memory_space(const void* p) {
  if (p == nullptr) return MemorySpace::host;
  cudaPointerAttributes a{};
  if (cudaPointerGetAttributes(&a, p) != cudaSuccess) {
    cudaGetLastError();  // older runtimes report plain host memory as an error
    return MemorySpace::host;
  }
  return a.type == cudaMemoryTypeDevice || a.type == cudaMemoryTypeManaged ? MemorySpace::device
                                                                           : MemorySpace::host;
}

DeviceImage::DeviceImage(const ImageDesc& desc) : desc_(desc) {
  if (desc.width < 0 || desc.height < 0)
    throw Error("image size must not be negative: " + desc.to_string());
  try {
    if (desc.color_bytes() > 0) NUMACOMP_CUDA_CHECK(cudaMalloc(&color_, desc.color_bytes()));
    if (desc.depth_bytes() > 0)
      NUMACOMP_CUDA_CHECK(cudaMalloc(reinterpret_cast<void**>(&depth_), desc.depth_bytes()));
    clear();
  } catch (...) {
    release();
    throw;
  }
}

DeviceImage::~DeviceImage() {
  release();
}

DeviceImage::DeviceImage(DeviceImage&& o) noexcept
    : desc_(o.desc_),
      color_(std::exchange(o.color_, nullptr)),
      depth_(std::exchange(o.depth_, nullptr)) {}

DeviceImage& DeviceImage::operator=(DeviceImage&& o) noexcept {
  if (this != &o) {
    release();
    desc_ = o.desc_;
    color_ = std::exchange(o.color_, nullptr);
    depth_ = std::exchange(o.depth_, nullptr);
  }
  return *this;
}

void DeviceImage::release() noexcept {
  if (color_) cudaFree(color_);
  if (depth_) cudaFree(depth_);
  color_ = nullptr;
  depth_ = nullptr;
}

void DeviceImage::clear() {
  if (color_) NUMACOMP_CUDA_CHECK(cudaMemset(color_, 0, desc_.color_bytes()));
  if (depth_) cuda_fill_depth(depth_, kEmptyDepth, desc_.pixels(), nullptr);
  // cudaMemset of device memory and the fill both run asynchronously on the default stream.
  NUMACOMP_CUDA_CHECK(cudaStreamSynchronize(cudaStreamLegacy));
}

void DeviceImage::upload(const ConstImageView& host) {
  if (!(host.desc() == desc_))
    throw Error("DeviceImage::upload: host image is " + host.desc().to_string() +
                " but the device image is " + desc_.to_string());
  if (color_)
    NUMACOMP_CUDA_CHECK(cudaMemcpy(color_, host.color(), desc_.color_bytes(), cudaMemcpyDefault));
  if (depth_)
    NUMACOMP_CUDA_CHECK(cudaMemcpy(depth_, host.depth(), desc_.depth_bytes(), cudaMemcpyDefault));
  // From pageable memory cudaMemcpy returns once the data is staged, before the DMA into device
  // memory has finished; work on a non-blocking stream (the caller's) is not ordered after it.
  NUMACOMP_CUDA_CHECK(cudaStreamSynchronize(cudaStreamLegacy));
}

void DeviceImage::download(const ImageView& host) const {
  if (!(host.desc() == desc_))
    throw Error("DeviceImage::download: host image is " + host.desc().to_string() +
                " but the device image is " + desc_.to_string());
  if (color_)
    NUMACOMP_CUDA_CHECK(cudaMemcpy(host.color(), color_, desc_.color_bytes(), cudaMemcpyDefault));
  if (depth_)
    NUMACOMP_CUDA_CHECK(cudaMemcpy(host.depth(), depth_, desc_.depth_bytes(), cudaMemcpyDefault));
}

}  // namespace numacomp
