// The transport interface the engine executes plans over (STYLE.md lesson 6: transports are small).
// A transport moves bytes between ranks of one communicator with non-blocking point-to-point
// operations. Buffers handed to it must stay valid until the matching wait returns; the engine
// allocates them once per compositor and reuses them for every frame.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string_view>

#include <mpi.h>

namespace numacomp {

class Transport {
 public:
  using Request = int;

  virtual ~Transport() = default;
  virtual std::string_view name() const = 0;
  virtual MPI_Comm comm() const = 0;
  int rank() const;
  int size() const;

  // Post a non-blocking send or receive. Messages between one pair with one tag arrive in order.
  virtual Request post_send(int peer, int tag, std::span<const std::byte> data) = 0;
  virtual Request post_recv(int peer, int tag, std::span<std::byte> data) = 0;
  // Wait for one request, or for every request posted so far; both may throw Error.
  virtual void wait(Request r) = 0;
  virtual void wait_all() = 0;

  // Bytes this rank has posted for sending since construction (payload only).
  std::uint64_t bytes_sent() const { return bytes_sent_; }

 protected:
  std::uint64_t bytes_sent_ = 0;
};

// MPI point-to-point (MPI_Isend / MPI_Irecv). Works between any ranks, on one host or several.
std::unique_ptr<Transport> make_mpi_transport(MPI_Comm comm);

}  // namespace numacomp
