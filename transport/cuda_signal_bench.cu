// cuda_signal_bench: the cost of ordering one compositing stage after the peers' previous one,
// among ranks of one host that map each other's device memory over CUDA IPC. Two ways:
//
//   host    what the CUDA IPC transport does (transport/cuda_ipc.cpp): the rank waits for its
//           kernel (cudaStreamSynchronize), publishes its stage in a host counter of an
//           MPI_Win_allocate_shared window, and before its next kernel spins (yielding) until every
//           peer's counter shows that stage;
//   stream  stream-ordered signals: each rank's stream writes the stage into a word of every
//           peer's exposed device memory after its kernel (cuStreamWriteValue32, with its implied
//           memory fence) and waits on its own words before the next kernel
//           (cuStreamWaitValue32, GEQ); the host only enqueues, and waits once at the end.
//
// Each stage is one kernel that reads every peer's buffer (mapped in place) and updates the
// rank's own, as a round of direct send does. "none" runs the kernels with no ordering between
// ranks at all: the kernels' own time on the shared GPU. Prints microseconds a stage (the
// slowest rank's), per way, three times in turn.
//
//   mpirun -n P cuda_signal_bench [BYTES_PER_RANK [STAGES]]     (defaults: 4194304, 200)
//
// Not a test: it needs a GPU (ranks share device 0) and checks no results.
#include <cuda.h>
#include <cuda_runtime.h>
#include <mpi.h>
#include <sched.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

namespace {

void check(cudaError_t e, const char* what) {
  if (e == cudaSuccess) return;
  std::fprintf(stderr, "cuda_signal_bench: %s: %s\n", what, cudaGetErrorString(e));
  MPI_Abort(MPI_COMM_WORLD, 1);
}
void check(CUresult e, const char* what) {
  if (e == CUDA_SUCCESS) return;
  const char* s = nullptr;
  cuGetErrorString(e, &s);
  std::fprintf(stderr, "cuda_signal_bench: %s: %s\n", what, s ? s : "unknown error");
  MPI_Abort(MPI_COMM_WORLD, 1);
}

__global__ void blend(const uint4* const* peers, int npeers, uint4* own, std::size_t n) {
  for (std::size_t i = blockIdx.x * static_cast<std::size_t>(blockDim.x) + threadIdx.x; i < n;
       i += static_cast<std::size_t>(gridDim.x) * blockDim.x) {
    uint4 a = own[i];
    for (int p = 0; p < npeers; ++p) {
      const uint4 b = peers[p][i];
      a.x = min(a.x, b.x);
      a.y = min(a.y, b.y);
      a.z ^= b.z;
      a.w += b.w;
    }
    own[i] = a;
  }
}

}  // namespace

int main(int argc, char** argv) {
  MPI_Init(&argc, &argv);
  int me = 0, np = 1;
  MPI_Comm_rank(MPI_COMM_WORLD, &me);
  MPI_Comm_size(MPI_COMM_WORLD, &np);
  const std::size_t bytes = argc > 1 ? std::strtoull(argv[1], nullptr, 10) : (std::size_t{1} << 22);
  const int stages = argc > 2 ? std::atoi(argv[2]) : 200;
  if (bytes < 16 || stages < 1 || np > 64) {
    if (me == 0)
      std::fprintf(stderr, "usage: cuda_signal_bench [BYTES>=16 [STAGES>=1]], <=64 ranks\n");
    MPI_Finalize();
    return 2;
  }
  constexpr std::size_t kInbox = 256;  // one 32-bit word per rank, then the pixels
  check(cudaSetDevice(0), "cudaSetDevice");
  cudaStream_t st = nullptr;
  check(cudaStreamCreateWithFlags(&st, cudaStreamNonBlocking), "cudaStreamCreateWithFlags");
  CUdevice dev = 0;
  check(cuCtxGetDevice(&dev), "cuCtxGetDevice");
  int sms = 0;
  check(cudaDeviceGetAttribute(&sms, cudaDevAttrMultiProcessorCount, 0), "multiprocessor count");
  char* mine = nullptr;
  check(cudaMalloc(&mine, kInbox + bytes), "cudaMalloc");
  check(cudaMemset(mine, 0, kInbox + bytes), "cudaMemset");
  cudaIpcMemHandle_t handle{};
  check(cudaIpcGetMemHandle(&handle, mine), "cudaIpcGetMemHandle");
  std::vector<cudaIpcMemHandle_t> handles(static_cast<std::size_t>(np));
  MPI_Allgather(&handle, sizeof handle, MPI_BYTE, handles.data(), sizeof handle, MPI_BYTE,
                MPI_COMM_WORLD);
  std::vector<char*> base(static_cast<std::size_t>(np));
  std::vector<const uint4*> peers;
  for (int p = 0; p < np; ++p) {
    if (p == me) {
      base[static_cast<std::size_t>(p)] = mine;
      continue;
    }
    void* q = nullptr;
    check(cudaIpcOpenMemHandle(&q, handles[static_cast<std::size_t>(p)],
                               cudaIpcMemLazyEnablePeerAccess),
          "cudaIpcOpenMemHandle");
    base[static_cast<std::size_t>(p)] = static_cast<char*>(q);
    peers.push_back(reinterpret_cast<const uint4*>(static_cast<char*>(q) + kInbox));
  }
  const uint4** dpeers = nullptr;
  check(cudaMalloc(&dpeers, sizeof(void*) * std::max<std::size_t>(1, peers.size())), "cudaMalloc");
  check(cudaMemcpy(dpeers, peers.data(), sizeof(void*) * peers.size(), cudaMemcpyHostToDevice),
        "cudaMemcpy");
  uint4* own = reinterpret_cast<uint4*>(mine + kInbox);
  const std::size_t n = bytes / 16;
  const int npeers = np - 1;

  MPI_Comm host;
  MPI_Comm_split_type(MPI_COMM_WORLD, MPI_COMM_TYPE_SHARED, 0, MPI_INFO_NULL, &host);
  int host_size = 0;
  MPI_Comm_size(host, &host_size);
  if (host_size != np) {
    if (me == 0) std::fprintf(stderr, "cuda_signal_bench: every rank must share one host\n");
    MPI_Abort(MPI_COMM_WORLD, 2);
  }
  std::atomic<std::uint64_t>* my_counter = nullptr;
  MPI_Win win;
  MPI_Win_allocate_shared(64, 64, MPI_INFO_NULL, host, &my_counter, &win);
  std::vector<std::atomic<std::uint64_t>*> counter(static_cast<std::size_t>(np));
  for (int p = 0; p < np; ++p) {
    MPI_Aint size = 0;
    int unit = 0;
    void* q = nullptr;
    MPI_Win_shared_query(win, p, &size, &unit, &q);
    counter[static_cast<std::size_t>(p)] = static_cast<std::atomic<std::uint64_t>*>(q);
  }
  auto word = [&](int owner, int from) {
    return reinterpret_cast<CUdeviceptr>(base[static_cast<std::size_t>(owner)] + 4 * from);
  };
  if (me == 0)
    std::printf("cuda_signal_bench: %d ranks on one GPU, %zu bytes a rank, %d stages\n", np, bytes,
                stages);

  std::uint64_t epoch = 0;  // stages of earlier runs: counters and words only grow
  auto run = [&](const std::string& way) {
    check(cudaDeviceSynchronize(), "cudaDeviceSynchronize");
    MPI_Barrier(MPI_COMM_WORLD);
    const auto t0 = std::chrono::steady_clock::now();
    const std::uint64_t e = epoch;
    if (way == "host") {
      my_counter->store(e + 1, std::memory_order_release);
      for (int s = 1; s <= stages; ++s) {
        for (int p = 0; p < np; ++p)
          while (p != me && counter[static_cast<std::size_t>(p)]->load(std::memory_order_acquire) <
                                e + static_cast<std::uint64_t>(s))
            sched_yield();
        blend<<<sms * 4, 256, 0, st>>>(dpeers, npeers, own, n);
        check(cudaStreamSynchronize(st), "cudaStreamSynchronize");
        my_counter->store(e + static_cast<std::uint64_t>(s) + 1, std::memory_order_release);
      }
    } else if (way == "stream") {
      auto signal = [&](std::uint64_t v) {
        for (int p = 0; p < np; ++p)
          if (p != me)
            check(cuStreamWriteValue32(st, word(p, me), static_cast<cuuint32_t>(v), 0),
                  "cuStreamWriteValue32");
      };
      signal(e + 1);
      for (int s = 1; s <= stages; ++s) {
        for (int p = 0; p < np; ++p)
          if (p != me)
            check(cuStreamWaitValue32(st, word(me, p),
                                      static_cast<cuuint32_t>(e + static_cast<std::uint64_t>(s)),
                                      CU_STREAM_WAIT_VALUE_GEQ),
                  "cuStreamWaitValue32");
        blend<<<sms * 4, 256, 0, st>>>(dpeers, npeers, own, n);
        signal(e + static_cast<std::uint64_t>(s) + 1);
      }
      // The host waits once, polling (yielding) as a host with a deadline would.
      cudaEvent_t done = nullptr;
      check(cudaEventCreateWithFlags(&done, cudaEventDisableTiming), "cudaEventCreate");
      check(cudaEventRecord(done, st), "cudaEventRecord");
      cudaError_t q;
      while ((q = cudaEventQuery(done)) == cudaErrorNotReady) sched_yield();
      check(q, "cudaEventQuery");
      check(cudaEventDestroy(done), "cudaEventDestroy");
    } else {
      for (int s = 1; s <= stages; ++s) blend<<<sms * 4, 256, 0, st>>>(dpeers, npeers, own, n);
      check(cudaStreamSynchronize(st), "cudaStreamSynchronize");
    }
    check(cudaGetLastError(), "kernel launch");
    double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    double slowest = 0;
    MPI_Reduce(&ms, &slowest, 1, MPI_DOUBLE, MPI_MAX, 0, MPI_COMM_WORLD);
    epoch += static_cast<std::uint64_t>(stages) + 2;
    if (me == 0) std::printf("  %-7s %9.2f us a stage\n", way.c_str(), 1000 * slowest / stages);
  };
  for (int rep = 0; rep < 3; ++rep)
    for (const char* way : {"none", "host", "stream"}) run(way);

  MPI_Win_free(&win);
  MPI_Comm_free(&host);
  for (int p = 0; p < np; ++p)
    if (p != me) cudaIpcCloseMemHandle(base[static_cast<std::size_t>(p)]);
  MPI_Barrier(MPI_COMM_WORLD);  // every peer has closed its mapping of this rank's memory
  cudaFree(dpeers);
  cudaFree(mine);
  cudaStreamDestroy(st);
  MPI_Finalize();
  return 0;
}
