#include "runtime/error.hpp"

#include <vector>

namespace numacomp {

void agree_on_error(MPI_Comm comm, const std::string& local_error) {
  int rank = 0, size = 1;
  MPI_Comm_rank(comm, &rank);
  MPI_Comm_size(comm, &size);
  // [lowest failing rank, number of failing ranks]; MPI_MINLOC is overkill, two reductions in one.
  int mine[2] = {local_error.empty() ? size : rank, local_error.empty() ? 0 : 1};
  int first = size, count = 0;
  MPI_Allreduce(&mine[0], &first, 1, MPI_INT, MPI_MIN, comm);
  if (first == size) return;
  MPI_Allreduce(&mine[1], &count, 1, MPI_INT, MPI_SUM, comm);
  int len = rank == first ? static_cast<int>(local_error.size()) : 0;
  MPI_Bcast(&len, 1, MPI_INT, first, comm);
  std::vector<char> text(local_error.begin(), local_error.end());
  text.resize(static_cast<size_t>(len));
  MPI_Bcast(text.data(), len, MPI_CHAR, first, comm);
  std::string msg = "rank " + std::to_string(first) + ": " + std::string(text.begin(), text.end());
  if (count > 1) msg += " (and " + std::to_string(count - 1) + " other rank(s) failed)";
  throw CollectiveError(msg);
}

}  // namespace numacomp
