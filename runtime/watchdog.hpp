// Stalled peers end the job instead of hanging it. A rank whose peer stops (SIGSTOP, a hung GPU,
// far too slow) waits in an MPI call that has no timeout of its own: a collective, or a message
// that never comes. The compositor marks each step in which it may block (a frame, a wait for a
// message, an agreement of every rank); when no step starts or ends for the timeout, a background
// thread prints what this rank was waiting for, on stderr, and ends the process with exit status 1
// (no core dump), after which mpirun ends the job. Shared-memory progress flags time out by
// themselves (an Error naming the peer and stage); the error agreement that follows is a watched
// step, so a stopped peer is reported within about twice the timeout either way.
#pragma once

#include <cstdint>

namespace numacomp::watchdog {

// Seconds without progress inside a watched step before the process gives up; 0 or less turns the
// watchdog off. Until set, Config's timeout_s (NUMACOMP_TIMEOUT, 120 by default).
void set_timeout(double seconds);
double timeout();

// While alive, the calling thread is inside a watched step: `what` is what it waits for (a string
// literal), with the peer rank it waits for (-1: none or all) and a stage (0: none). Starting and
// ending a step count as progress. Steps nest; the innermost is the one reported.
class Step {
 public:
  explicit Step(const char* what, int peer = -1, std::uint64_t stage = 0);
  ~Step();
  Step(const Step&) = delete;
  Step& operator=(const Step&) = delete;

 private:
  const char* what_;
  int peer_;
  std::uint64_t stage_;
  Step* outer_;
};

}  // namespace numacomp::watchdog
