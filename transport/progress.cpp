#include "transport/progress.hpp"

#include <sched.h>

#include <atomic>
#include <chrono>
#include <string>

#include "runtime/error.hpp"
#include "transport/transport.hpp"

namespace numacomp {

ProgressFlags::ProgressFlags(MPI_Comm host, double timeout_s) : timeout_s_(timeout_s) {
  constexpr MPI_Aint kLine = 64;
  int n = 1;
  MPI_Comm_rank(host, &me_);
  MPI_Comm_size(host, &n);
  // Each rank's line separately, so first touch places it on that rank's NUMA node.
  MPI_Info info;
  MPI_Info_create(&info);
  MPI_Info_set(info, "alloc_shared_noncontig", "true");
  void* mine = nullptr;
  MPI_Win_allocate_shared(kLine, kLine, info, host, &mine, &win_);
  MPI_Info_free(&info);
  for (std::byte* p : shared_segments(win_, n))
    flags_.push_back(reinterpret_cast<std::uint64_t*>(p));
  std::atomic_ref<std::uint64_t>(*static_cast<std::uint64_t*>(mine))
      .store(0, std::memory_order_release);
  MPI_Barrier(host);  // counters are zero before anybody reads one
}

ProgressFlags::~ProgressFlags() {
  if (win_ != MPI_WIN_NULL) MPI_Win_free(&win_);
}

void ProgressFlags::publish(std::uint64_t stage) {
  std::atomic_ref<std::uint64_t>(*flags_[static_cast<std::size_t>(me_)])
      .store(stage, std::memory_order_release);
}

namespace {
constexpr std::uint64_t kFailed = ~std::uint64_t{0};
}  // namespace

void ProgressFlags::fail() {
  publish(kFailed);
}

void ProgressFlags::await(int host_rank, std::uint64_t stage, MPI_Comm progress, int who,
                          int peer) const {
  std::atomic_ref<std::uint64_t> flag(*flags_.at(static_cast<std::size_t>(host_rank)));
  // True when the peer reached the stage; throws when it gave up on the frame.
  auto reached = [&] {
    const std::uint64_t v = flag.load(std::memory_order_acquire);
    if (v == kFailed)
      throw PeerFailed("rank " + std::to_string(who) + " stopped waiting for rank " +
                       std::to_string(peer) + ", which failed in this frame");
    return v >= stage;
  };
  if (reached()) return;
  const auto start = std::chrono::steady_clock::now();
  for (unsigned spins = 1;; ++spins) {
    if (reached()) return;
    sched_yield();
    if ((spins & 1023u) == 0) {
      int pending = 0;
      MPI_Iprobe(MPI_ANY_SOURCE, MPI_ANY_TAG, progress, &pending, MPI_STATUS_IGNORE);
      if (std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() >
          timeout_s_)
        throw Error("rank " + std::to_string(who) + " waited more than " +
                    std::to_string(timeout_s_) + " s for rank " + std::to_string(peer) +
                    " to reach stage " + std::to_string(stage) + " (it is at " +
                    std::to_string(flag.load()) + ")");
    }
  }
}

}  // namespace numacomp
