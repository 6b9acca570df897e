// MPI shared-memory transport. Ranks of one host allocate their exposed memory with
// MPI_Win_allocate_shared once; peers read it in place. Messages (and peers on other hosts) go
// over the MPI point-to-point transport this one wraps.
//
// Memory ordering: the progress counters of transport/progress.hpp (a release store after this
// rank's writes, an acquire load before a peer's reads). Readers never write a peer's memory
// (except the root's lent result, which each writer fills with its own range and then publishes),
// and the engine never writes a range a peer may still read in the same stage (see
// collectives/compositor.cpp); it ends each frame with a barrier so no rank overwrites its memory
// while a peer still reads it.

#include <cstdio>
#include <string>
#include <vector>

#include "runtime/error.hpp"
#include "runtime/hosts.hpp"
#include "transport/progress.hpp"
#include "transport/transport.hpp"

namespace numacomp {

namespace {

constexpr std::size_t kLine = 64;

MPI_Info noncontig_info() {
  // Each rank's segment separately, so first touch places it on that rank's NUMA node.
  MPI_Info info;
  MPI_Info_create(&info);
  MPI_Info_set(info, "alloc_shared_noncontig", "true");
  return info;
}

class ShmTransport final : public Transport {
 public:
  ShmTransport(MPI_Comm comm, int virtual_hosts, double timeout_s)
      : comm_(comm), mpi_(make_mpi_transport(comm)), timeout_s_(timeout_s) {
    host_ = split_host(comm, virtual_hosts);
    // Map every communicator rank to its rank on this host (or MPI_UNDEFINED).
    const int n = size();
    std::vector<int> all(static_cast<std::size_t>(n));
    for (int i = 0; i < n; ++i) all[static_cast<std::size_t>(i)] = i;
    host_rank_.resize(static_cast<std::size_t>(n));
    MPI_Group g_comm, g_host;
    MPI_Comm_group(comm, &g_comm);
    MPI_Comm_group(host_, &g_host);
    MPI_Group_translate_ranks(g_comm, n, all.data(), g_host, host_rank_.data());
    MPI_Group_free(&g_comm);
    MPI_Group_free(&g_host);
    MPI_Comm_size(host_, &host_size_);

    flags_ = std::make_unique<ProgressFlags>(host_, timeout_s_);
  }

  ~ShmTransport() override {
    if (data_win_ != MPI_WIN_NULL) MPI_Win_free(&data_win_);
    flags_.reset();
    MPI_Comm_free(&host_);
  }

  std::string_view name() const override { return "shm"; }
  MPI_Comm comm() const override { return comm_; }

  Request post_send(int peer, int tag, std::span<const std::byte> data) override {
    bytes_sent_ += data.size();
    return mpi_->post_send(peer, tag, data);
  }
  Request post_recv(int peer, int tag, std::span<std::byte> data) override {
    return mpi_->post_recv(peer, tag, data);
  }
  void wait(Request r) override { mpi_->wait(r); }
  void wait_all() override { mpi_->wait_all(); }

  bool maps_memory(int peer) const override {
    return peer >= 0 && peer < static_cast<int>(host_rank_.size()) &&
           host_rank_[static_cast<std::size_t>(peer)] != MPI_UNDEFINED;
  }

  std::byte* expose(std::size_t bytes) override {
    if (data_win_ != MPI_WIN_NULL) throw Error("shm transport: expose() may be called only once");
    MPI_Info info = noncontig_info();
    void* mine = nullptr;
    // Round up to whole cache lines so segments never share a line.
    const MPI_Aint size = static_cast<MPI_Aint>((bytes + kLine - 1) / kLine * kLine);
    const int rc = MPI_Win_allocate_shared(size, 1, info, host_, &mine, &data_win_);
    MPI_Info_free(&info);
    if (rc != MPI_SUCCESS)
      throw Error("shm transport: MPI_Win_allocate_shared of " + std::to_string(size) +
                  " bytes failed");
    const std::vector<std::byte*> segments = shared_segments(data_win_, host_size_);
    peers_.assign(segments.begin(), segments.end());
    return static_cast<std::byte*>(mine);
  }

  const std::byte* peer_memory(int peer) const override {
    if (!maps_memory(peer) || peers_.empty())
      throw Error("shm transport: rank " + std::to_string(peer) + " is not mapped");
    return peers_[static_cast<std::size_t>(host_rank_[static_cast<std::size_t>(peer)])];
  }

  void publish(std::uint64_t stage) override { flags_->publish(stage); }
  void fail() override {
    if (flags_) flags_->fail();
  }

  void await(int peer, std::uint64_t stage) override {
    flags_->await(host_rank_[static_cast<std::size_t>(peer)], stage, comm_, rank(), peer);
  }

 private:
  MPI_Comm comm_;
  std::unique_ptr<Transport> mpi_;
  double timeout_s_;
  MPI_Comm host_ = MPI_COMM_NULL;
  int host_size_ = 1;
  std::vector<int> host_rank_;  // communicator rank -> rank on this host, or MPI_UNDEFINED
  MPI_Win data_win_ = MPI_WIN_NULL;
  std::unique_ptr<ProgressFlags> flags_;
  std::vector<const std::byte*> peers_;
};

}  // namespace

std::vector<std::byte*> shared_segments(MPI_Win win, int ranks) {
  std::vector<std::byte*> out(static_cast<std::size_t>(ranks));
  for (int h = 0; h < ranks; ++h) {
    MPI_Aint size;
    int disp_unit;
    void* p;
    MPI_Win_shared_query(win, h, &size, &disp_unit, &p);
    out[static_cast<std::size_t>(h)] = static_cast<std::byte*>(p);
  }
  return out;
}

std::unique_ptr<Transport> make_shm_transport(MPI_Comm comm, int virtual_hosts, double timeout_s) {
  return std::make_unique<ShmTransport>(comm, virtual_hosts, timeout_s);
}

std::unique_ptr<Transport> make_transport(MPI_Comm comm, const std::string& kind, int virtual_hosts,
                                          double timeout_s, bool log) {
  if (kind != "auto" && kind != "mpi" && kind != "shm")
    throw Error("unknown transport '" + kind + "' (expected auto, mpi or shm" +
                std::string(kind == "cuda" ? "; cuda applies to GPU images (--device gpu)" : "") +
                ")");
  std::unique_ptr<Transport> t;
  if (kind == "mpi") {
    t = make_mpi_transport(comm);
  } else {
    t = make_shm_transport(comm, virtual_hosts, timeout_s);
    if (kind == "auto") {
      // Keep shm only if some rank shares memory with a peer; every rank must decide alike.
      int any = t->maps_any_memory() ? 1 : 0;
      MPI_Allreduce(MPI_IN_PLACE, &any, 1, MPI_INT, MPI_MAX, comm);
      if (!any) t = make_mpi_transport(comm);
    }
  }
  if (log) {
    const int n = t->size(), me = t->rank();
    std::vector<int> row(static_cast<std::size_t>(n)),
        all(static_cast<std::size_t>(n) * static_cast<std::size_t>(n));
    for (int p = 0; p < n; ++p) row[static_cast<std::size_t>(p)] = t->maps_memory(p) ? 1 : 0;
    MPI_Gather(row.data(), n, MPI_INT, all.data(), n, MPI_INT, 0, comm);
    if (me == 0)
      for (int a = 0; a < n; ++a)
        for (int b = 0; b < n; ++b)
          if (a != b)
            std::fprintf(stderr, "numacomp: transport rank %d -> rank %d: %s\n", a, b,
                         all[static_cast<std::size_t>(a * n + b)] ? "shm (mapped memory)"
                                                                  : "mpi (messages)");
  }
  return t;
}

}  // namespace numacomp
