#include "runtime/error.hpp"

#include <algorithm>
#include <new>
#include <vector>

#include "runtime/watchdog.hpp"

namespace numacomp {

std::string error_message(const std::exception& e) {
  if (dynamic_cast<const std::bad_alloc*>(&e))
    return "out of memory: this rank could not allocate what the images and their buffers need";
  std::string m = e.what();
  return m.empty() ? "unknown error" : m;
}

void agree_on_error(MPI_Comm comm, const std::string& local_error) {
  agree_on_error(comm, local_error, std::span<int>{});
}

void agree_on_error(MPI_Comm comm, const std::string& local_error, std::span<int> max_values,
                    MaxReducer* reducer) {
  int rank = 0, size = 1;
  MPI_Comm_rank(comm, &rank);
  MPI_Comm_size(comm, &size);
  // [lowest failing rank, number of failing ranks]; MPI_MINLOC is overkill, two reductions in one.
  // The first travels as size minus it, so that one maximum carries it and the values.
  int mine[2] = {local_error.empty() ? size : rank, local_error.empty() ? 0 : 1};
  int first = size, count = 0;
  const watchdog::Step step("agreeing with every rank on errors (some rank has not arrived)");
  if (max_values.empty() && !reducer) {
    MPI_Allreduce(&mine[0], &first, 1, MPI_INT, MPI_MIN, comm);
  } else {
    // Grown once to the largest count (no allocation per frame after that).
    thread_local std::vector<int> buf;
    buf.resize(max_values.size() + 1);
    int* v = buf.data();
    v[0] = size - mine[0];
    std::copy(max_values.begin(), max_values.end(), v + 1);
    if (reducer)
      reducer->max(std::span<int>(v, max_values.size() + 1));
    else
      MPI_Allreduce(MPI_IN_PLACE, v, static_cast<int>(max_values.size()) + 1, MPI_INT, MPI_MAX,
                    comm);
    first = size - v[0];
    std::copy(v + 1, v + 1 + max_values.size(), max_values.begin());
  }
  if (first == size) return;
  MPI_Allreduce(&mine[1], &count, 1, MPI_INT, MPI_SUM, comm);
  int len = rank == first ? static_cast<int>(local_error.size()) : 0;
  MPI_Bcast(&len, 1, MPI_INT, first, comm);
  std::vector<char> text(local_error.begin(), local_error.end());
  text.resize(static_cast<size_t>(len));
  MPI_Bcast(text.data(), len, MPI_CHAR, first, comm);
  std::string msg = "rank ";
  msg += std::to_string(first);
  msg += ": ";
  msg.append(text.begin(), text.end());
  if (count > 1) {
    msg += " (and ";
    msg += std::to_string(count - 1);
    msg += " other rank(s) failed)";
  }
  throw CollectiveError(msg);
}

namespace {

std::string bcast_string(MPI_Comm comm, const std::string& s, int root) {
  int rank = 0;
  MPI_Comm_rank(comm, &rank);
  int len = rank == root ? static_cast<int>(s.size()) : 0;
  MPI_Bcast(&len, 1, MPI_INT, root, comm);
  std::string out = rank == root ? s : std::string(static_cast<std::size_t>(len), '\0');
  MPI_Bcast(out.data(), len, MPI_CHAR, root, comm);
  return out;
}

}  // namespace

void agree_on_value(MPI_Comm comm, const std::string& what, const std::string& value) {
  int rank = 0, size = 1;
  MPI_Comm_rank(comm, &rank);
  MPI_Comm_size(comm, &size);
  const watchdog::Step step("agreeing with every rank on a setting (some rank has not arrived)");
  const std::string first = bcast_string(comm, value, 0);
  int differing = value == first ? size : rank;
  MPI_Allreduce(MPI_IN_PLACE, &differing, 1, MPI_INT, MPI_MIN, comm);
  if (differing == size) return;
  const std::string other = bcast_string(comm, value, differing);
  std::string msg = "ranks disagree on ";
  msg += what;
  for (const std::string& piece :
       {std::string(": rank 0 has '"), first, std::string("', rank "), std::to_string(differing),
        std::string(" has '"), other, std::string("'")})
    msg += piece;
  throw CollectiveError(msg);
}

}  // namespace numacomp
