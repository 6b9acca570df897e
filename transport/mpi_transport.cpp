#include <memory>
#include <string>
#include <vector>

#include "runtime/error.hpp"
#include "runtime/watchdog.hpp"
#include "transport/transport.hpp"

namespace numacomp {

int Transport::rank() const {
  int r = 0;
  MPI_Comm_rank(comm(), &r);
  return r;
}

int Transport::size() const {
  int s = 1;
  MPI_Comm_size(comm(), &s);
  return s;
}

bool Transport::maps_any_memory() const {
  const int me = rank(), n = size();
  for (int p = 0; p < n; ++p)
    if (p != me && maps_memory(p)) return true;
  return false;
}

bool Transport::maps_all_memory() const {
  const int me = rank(), n = size();
  for (int p = 0; p < n; ++p)
    if (p != me && !maps_memory(p)) return false;
  return true;
}

std::byte* Transport::expose(std::size_t bytes) {
  plain_.assign(bytes + 64, std::byte{0});
  void* p = plain_.data();
  std::size_t space = plain_.size();
  return static_cast<std::byte*>(std::align(64, bytes, p, space));
}

const std::byte* Transport::peer_memory(int peer) const {
  throw Error("transport " + std::string(name()) + " cannot map the memory of rank " +
              std::to_string(peer));
}

namespace {

// Large images exceed INT_MAX bytes; such messages travel as MPI_Type_contiguous chunks of 1 MiB
// plus a byte remainder message, so counts always fit in an int.
constexpr std::size_t kChunk = std::size_t{1} << 20;

class MpiTransport final : public Transport {
 public:
  explicit MpiTransport(MPI_Comm comm) : comm_(comm) {
    MPI_Type_contiguous(static_cast<int>(kChunk), MPI_BYTE, &chunk_type_);
    MPI_Type_commit(&chunk_type_);
  }
  ~MpiTransport() override {
    // Requests still pending here belong to an aborted frame; cancel-free cleanup is to wait.
    if (!requests_.empty()) wait_all_nothrow();
    MPI_Type_free(&chunk_type_);
  }

  std::string_view name() const override { return "mpi"; }
  MPI_Comm comm() const override { return comm_; }

  Request post_send(int peer, int tag, std::span<const std::byte> data) override {
    bytes_sent_ += data.size();
    return post(peer, tag, const_cast<std::byte*>(data.data()), data.size(), true);
  }
  Request post_recv(int peer, int tag, std::span<std::byte> data) override {
    return post(peer, tag, data.data(), data.size(), false);
  }

  void wait(Request r) override {
    const Slot& s = slots_.at(static_cast<std::size_t>(r));
    const watchdog::Step step("waiting for a message from a peer", s.peer);
    for (int i = s.first; i < s.first + s.count; ++i)
      check(MPI_Wait(&requests_[i], MPI_STATUS_IGNORE));
  }

  void wait_all() override {
    const watchdog::Step step("waiting for this round's messages to complete");
    if (!requests_.empty())
      check(MPI_Waitall(static_cast<int>(requests_.size()), requests_.data(), MPI_STATUSES_IGNORE));
    requests_.clear();
    slots_.clear();
  }

 private:
  struct Slot {
    int first, count, peer;
  };

  Request post(int peer, int tag, std::byte* p, std::size_t n, bool send) {
    Slot s{static_cast<int>(requests_.size()), 0, peer};
    const std::size_t chunks = n / kChunk, rest = n % kChunk;
    auto issue = [&](void* buf, int count, MPI_Datatype t) {
      MPI_Request req;
      if (send)
        check(MPI_Isend(buf, count, t, peer, tag, comm_, &req));
      else
        check(MPI_Irecv(buf, count, t, peer, tag, comm_, &req));
      requests_.push_back(req);
      ++s.count;
    };
    if (chunks > 0) issue(p, static_cast<int>(chunks), chunk_type_);
    if (rest > 0 || n == 0) issue(p + chunks * kChunk, static_cast<int>(rest), MPI_BYTE);
    slots_.push_back(s);
    return static_cast<Request>(slots_.size() - 1);
  }

  void check(int rc) const {
    if (rc == MPI_SUCCESS) return;
    char text[MPI_MAX_ERROR_STRING];
    int len = 0;
    MPI_Error_string(rc, text, &len);
    throw Error("mpi transport: " + std::string(text, static_cast<std::size_t>(len)));
  }

  void wait_all_nothrow() noexcept {
    const watchdog::Step step("completing the messages of an abandoned frame");
    MPI_Waitall(static_cast<int>(requests_.size()), requests_.data(), MPI_STATUSES_IGNORE);
    requests_.clear();
    slots_.clear();
  }

  MPI_Comm comm_;
  MPI_Datatype chunk_type_;
  std::vector<MPI_Request> requests_;  // MPI_Wait sets completed ones to MPI_REQUEST_NULL
  std::vector<Slot> slots_;
};

}  // namespace

std::unique_ptr<Transport> make_mpi_transport(MPI_Comm comm) {
  return std::make_unique<MpiTransport>(comm);
}

}  // namespace numacomp
