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
  const std::string first = bcast_string(comm, value, 0);
  int differing = value == first ? size : rank;
  MPI_Allreduce(MPI_IN_PLACE, &differing, 1, MPI_INT, MPI_MIN, comm);
  if (differing == size) return;
  const std::string other = bcast_string(comm, value, differing);
  throw CollectiveError("ranks disagree on " + what + ": rank 0 has '" + first + "', rank " +
                        std::to_string(differing) + " has '" + other + "'");
}

}  // namespace numacomp
