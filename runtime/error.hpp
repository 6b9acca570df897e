// One error model for all of numacomp: C++ exceptions that carry the rank that saw
// the problem, and a collective agreement step so that every rank throws the same error before any
// of them blocks on a peer.
#pragma once

#include <mpi.h>

#include <span>
#include <stdexcept>
#include <string>

namespace numacomp {

class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& what) : std::runtime_error(what) {}
};

// Thrown by agree_on_error: every rank of the communicator throws it with the same message, so a
// program may report it once (rank 0) and exit normally instead of aborting the job.
class CollectiveError : public Error {
 public:
  explicit CollectiveError(const std::string& what) : Error(what) {}
};

// The reduction of an agreement without MPI_Allreduce, where a faster one exists (the ranks of
// one host, through shared memory: HostMax in transport/progress.hpp). Collective over the ranks
// of the communicator it was made for: each of `values` becomes its maximum over those ranks.
class MaxReducer {
 public:
  virtual ~MaxReducer() = default;
  virtual void max(std::span<int> values) = 0;
};

// Collective over `comm`: every rank passes its local error message (empty when it has none).
// If any rank has one, every rank throws the same CollectiveError, naming the lowest failing rank
// and how many ranks failed. Costs one MPI_Allreduce when nobody failed (one reduction of
// `reducer`, for the ranks of comm, when given).
void agree_on_error(MPI_Comm comm, const std::string& local_error);
// The same, and in the same reduction `max_values` becomes the maximum over ranks of each value
// (when no rank failed).
void agree_on_error(MPI_Comm comm, const std::string& local_error, std::span<int> max_values,
                    MaxReducer* reducer = nullptr);

// Collective over `comm`: every rank passes its own `value` of something all ranks must agree on
// (e.g. a description of their options). If any differs from rank 0's, every rank throws the same
// CollectiveError: "ranks disagree on <what>: rank 0 has '<v0>', rank R has '<vR>'" for the lowest
// such R. Costs one MPI_Bcast and one MPI_Allreduce when they agree.
void agree_on_value(MPI_Comm comm, const std::string& what, const std::string& value);

// What a rank reports of an exception in an agreement: its message, or for std::bad_alloc what
// could not be allocated.
std::string error_message(const std::exception& e);

// Runs `check` (which may throw numacomp::Error or std::exception) and agrees on the outcome;
// `max_values` and `reducer` as agree_on_error's.
template <class F>
void agree(MPI_Comm comm, F&& check, std::span<int> max_values = {},
           MaxReducer* reducer = nullptr) {
  std::string err;
  try {
    check();
  } catch (const std::exception& e) {
    err = error_message(e);
  }
  agree_on_error(comm, err, max_values, reducer);
}

}  // namespace numacomp
