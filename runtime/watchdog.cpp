#include "runtime/watchdog.hpp"

#include <mpi.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <mutex>
#include <thread>

#include "runtime/config.hpp"

namespace numacomp::watchdog {

namespace {

using Clock = std::chrono::steady_clock;

std::int64_t now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch())
      .count();
}

// The state the watching thread reads: plain atomics, written by the compositing thread at every
// step boundary (a few stores, no lock).
struct State {
  std::atomic<double> timeout_s{-1};  // < 0: not set yet, take Config's
  std::atomic<int> depth{0};
  std::atomic<std::int64_t> last_progress{0};
  std::atomic<const char*> what{nullptr};
  std::atomic<int> peer{-1};
  std::atomic<std::uint64_t> stage{0};
  int rank = -1;
  std::once_flag started;
};

State& state() {
  static State s;
  return s;
}

[[noreturn]] void give_up(State& s, double waited) {
  const char* what = s.what.load();
  const int peer = s.peer.load();
  const std::uint64_t stage = s.stage.load();
  char who[96] = "";
  if (peer >= 0 && stage > 0)
    std::snprintf(who, sizeof who, " (rank %d, stage %llu)", peer,
                  static_cast<unsigned long long>(stage));
  else if (peer >= 0)
    std::snprintf(who, sizeof who, " (rank %d)", peer);
  std::fprintf(stderr,
               "numacomp: rank %d: no progress for %.0f s while %s%s: a peer has stopped or is "
               "far too slow; ending this rank (timeout %.0f s, NUMACOMP_TIMEOUT)\n",
               s.rank, waited, what ? what : "compositing", who, timeout());
  std::fflush(stderr);
  _exit(1);
}

void watch() {
  State& s = state();
  for (;;) {
    const double t = timeout();
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    if (t <= 0 || s.depth.load(std::memory_order_acquire) == 0) continue;
    const double waited = static_cast<double>(now_ns() - s.last_progress.load()) * 1e-9;
    if (waited > t && s.depth.load(std::memory_order_acquire) > 0) give_up(s, waited);
  }
}

thread_local Step* innermost = nullptr;

void progress(State& s, const char* what, int peer, std::uint64_t stage) {
  s.what.store(what, std::memory_order_relaxed);
  s.peer.store(peer, std::memory_order_relaxed);
  s.stage.store(stage, std::memory_order_relaxed);
  s.last_progress.store(now_ns(), std::memory_order_release);
}

}  // namespace

void set_timeout(double seconds) {
  state().timeout_s.store(seconds);
}

double timeout() {
  const double t = state().timeout_s.load();
  return t < 0 ? Config::environment().timeout_s : t;
}

Step::Step(const char* what, int peer, std::uint64_t stage)
    : what_(what), peer_(peer), stage_(stage), outer_(innermost) {
  State& s = state();
  std::call_once(s.started, [&s] {
    int initialized = 0;
    MPI_Initialized(&initialized);
    if (initialized) MPI_Comm_rank(MPI_COMM_WORLD, &s.rank);
    std::thread(watch).detach();
  });
  innermost = this;
  progress(s, what, peer, stage);
  s.depth.fetch_add(1, std::memory_order_acq_rel);
}

Step::~Step() {
  State& s = state();
  innermost = outer_;
  if (outer_)
    progress(s, outer_->what_, outer_->peer_, outer_->stage_);
  else
    s.last_progress.store(now_ns(), std::memory_order_release);
  s.depth.fetch_sub(1, std::memory_order_acq_rel);
}

}  // namespace numacomp::watchdog
