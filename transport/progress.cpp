#include "transport/progress.hpp"

#include <sched.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <string>

#include "runtime/error.hpp"
#include "runtime/hosts.hpp"
#include "transport/transport.hpp"

namespace numacomp {

namespace {

constexpr std::size_t kLine = 64;

// HostMax's buffer of `capacity` values, in whole lines.
std::size_t buffer_bytes(std::size_t capacity) {
  return (capacity * sizeof(int) + kLine - 1) / kLine * kLine;
}

// A window of `bytes` a rank over `comm` (each rank's segment separately, so first touch places
// it on that rank's NUMA node) whose first 64-bit word, a counter, is zero on every rank before
// any rank returns. `segments`: every rank's segment as mapped here, by rank.
MPI_Win allocate_counted(MPI_Comm comm, std::size_t bytes, std::vector<std::byte*>& segments) {
  int n = 1;
  MPI_Comm_size(comm, &n);
  MPI_Info info;
  MPI_Info_create(&info);
  MPI_Info_set(info, "alloc_shared_noncontig", "true");
  void* mine = nullptr;
  MPI_Win win = MPI_WIN_NULL;
  MPI_Win_allocate_shared(static_cast<MPI_Aint>(bytes), 1, info, comm, &mine, &win);
  MPI_Info_free(&info);
  segments = shared_segments(win, n);
  std::atomic_ref<std::uint64_t>(*static_cast<std::uint64_t*>(mine))
      .store(0, std::memory_order_release);
  MPI_Barrier(comm);  // counters are zero before anybody reads one
  return win;
}

}  // namespace

ProgressFlags::ProgressFlags(MPI_Comm host, double timeout_s) : timeout_s_(timeout_s) {
  MPI_Comm_rank(host, &me_);
  std::vector<std::byte*> segments;
  win_ = allocate_counted(host, kLine, segments);
  for (std::byte* p : segments) flags_.push_back(reinterpret_cast<std::uint64_t*>(p));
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

std::unique_ptr<HostMax> HostMax::create(MPI_Comm comm, int virtual_hosts, std::size_t capacity) {
  int size = 1;
  MPI_Comm_size(comm, &size);
  if (!on_one_host(comm, virtual_hosts) || size < 2) return nullptr;
  return std::unique_ptr<HostMax>(new HostMax(comm, capacity));
}

HostMax::HostMax(MPI_Comm comm, std::size_t capacity) : capacity_(capacity) {
  MPI_Comm_rank(comm, &me_);
  win_ = allocate_counted(comm, kLine + 2 * buffer_bytes(capacity), segments_);
}

HostMax::~HostMax() {
  if (win_ != MPI_WIN_NULL) MPI_Win_free(&win_);
}

void HostMax::max(std::span<int> values) {
  if (values.size() > capacity_)
    throw Error("internal: a host reduction of " + std::to_string(values.size()) +
                " values exceeds its capacity of " + std::to_string(capacity_));
  const std::uint64_t seq = ++seq_;
  const std::size_t at = kLine + (seq & 1u) * buffer_bytes(capacity_);
  std::copy(values.begin(), values.end(),
            reinterpret_cast<int*>(segments_[static_cast<std::size_t>(me_)] + at));
  std::atomic_ref<std::uint64_t>(
      *reinterpret_cast<std::uint64_t*>(segments_[static_cast<std::size_t>(me_)]))
      .store(seq, std::memory_order_release);
  for (std::size_t r = 0; r < segments_.size(); ++r) {
    if (static_cast<int>(r) == me_) continue;
    std::atomic_ref<std::uint64_t> flag(*reinterpret_cast<std::uint64_t*>(segments_[r]));
    while (flag.load(std::memory_order_acquire) < seq) sched_yield();
    const int* v = reinterpret_cast<const int*>(segments_[r] + at);
    for (std::size_t i = 0; i < values.size(); ++i) values[i] = std::max(values[i], v[i]);
  }
}

}  // namespace numacomp
