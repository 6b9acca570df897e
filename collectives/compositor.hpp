// The engine: executes a Plan over a Transport. One Compositor per (communicator, image
// description, options); it builds the plan and allocates every buffer once, then composites any
// number of frames without allocating.
#pragma once

#include <mpi.h>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "collectives/plan.hpp"
#include "runtime/image.hpp"
#include "runtime/operators.hpp"
#include "transport/transport.hpp"

namespace numacomp {

struct CompositeOptions {
  Mode mode = Mode::z;
  ColorFormat precision = ColorFormat::rgba32f;  // format composited and sent
  Strategy strategy{};
  std::vector<int> order;  // visibility order, front to back; empty = 0, 1, ..., P-1
  int root = 0;
  bool gather = true;  // false: leave the result distributed, each rank holding owned()
  // auto | mpi | shm; empty means Config::environment().transport (NUMACOMP_TRANSPORT).
  std::string transport;
};

struct FrameStats {
  double composite_ms = 0;  // fold plus radix-k rounds, this rank
  double gather_ms = 0;     // collecting the result on the root, this rank
  std::uint64_t bytes_sent = 0;
};

class Compositor {
 public:
  // Collective over comm. Every rank must pass the same options and image size; a mismatch or
  // invalid option throws the same Error on every rank. The communicator is duplicated.
  Compositor(MPI_Comm comm, std::int64_t width, std::int64_t height, const CompositeOptions& opts);
  ~Compositor();
  Compositor(const Compositor&) = delete;
  Compositor& operator=(const Compositor&) = delete;

  // Collective. `input` is this rank's partial image in any colour format, with depth in z mode
  // (depth NaN counts as empty). It is never modified. `output`: with gather, a full-size image
  // (any colour format) on the root, ignored elsewhere (pass an empty view); without gather, a
  // full-size image on every rank of which only owned() is written. The output is written only
  // after every rank has validated its arguments.
  FrameStats composite(const ConstImageView& input, const ImageView& output);

  const Plan& plan() const { return plan_; }
  const CompositeOptions& options() const { return opts_; }
  ImageDesc working_desc() const { return work_.desc(); }
  std::string_view transport_name() const { return transport_->name(); }
  Range owned() const;  // the range this rank holds after composite() (empty if folded away)
  MPI_Comm comm() const { return comm_; }

 private:
  void validate_frame(const ConstImageView& input, const ImageView& output) const;
  void load_input(const ConstImageView& input);
  void run_fold();
  void run_round(int r);
  void gather(const ImageView& output);
  void write_owned(const ImageView& output);
  // Progress stages published to memory peers, unique per frame (see compositor.cpp).
  std::uint64_t stage_loaded() const { return frame_ * (plan_.k.size() + 3) + 1; }
  std::uint64_t stage_ready() const { return stage_loaded() + 1; }
  std::uint64_t stage_round(int r) const {
    return stage_ready() + 1 + static_cast<std::uint64_t>(r);
  }
  std::uint64_t stage_done() const {
    return plan_.k.empty() ? stage_ready() : stage_round(plan_.rounds() - 1);
  }
  // A peer's exposed working image (colour plane, depth plane), same layout as ours.
  const std::byte* peer_color(int peer) const { return transport_->peer_memory(peer); }
  const float* peer_depth(int peer) const {
    return reinterpret_cast<const float*>(transport_->peer_memory(peer) + depth_offset_);
  }

  MPI_Comm comm_ = MPI_COMM_NULL;
  int rank_ = 0, size_ = 1;
  std::int64_t width_ = 0, height_ = 0;
  CompositeOptions opts_;
  Plan plan_;
  std::unique_ptr<Transport> transport_;
  ImageView
      work_;  // this rank's image in the working format, inside the transport's exposed memory
  std::size_t depth_offset_ = 0;  // byte offset of the depth plane in the exposed memory
  bool mapped_ = false;           // some peer reads our memory in place
  std::uint64_t frame_ = 0;
  std::vector<std::vector<std::byte>> color_in_;  // receive buffers, one per group member
  std::vector<std::vector<float>> depth_in_;
};

// Maximum over ranks of the timing fields and sum of bytes_sent (collective).
FrameStats reduce_stats(MPI_Comm comm, const FrameStats& local);

}  // namespace numacomp
