// The memory traffic a frame cannot avoid, as a pure function of the plan (no MPI), and the time
// that traffic takes at a measured copy bandwidth: the bound `numacomp bench` reports every
// variant against.
//
// The model. Every byte is read where it already lies (a memory peer's piece straight from its
// exposed memory, never through a copy), and every pass reads and writes each pixel once:
//  - load: a rank reads its whole input once (which pixels are active is only known by reading
//    them; in z and depth mode the depth says so, and background colour need not be read unless
//    it is a float format, whose every value is checked for NaN and infinity) and
//    writes its working image, the exposed memory its peers read. The caller's buffer is neither
//    exposed nor to be modified, so this write is part of the data flow; sparse, only the active
//    pixels need storing (a valid mask names the rest). A lent framebuffer (the input drawn into
//    the working image itself) is read where it lies and not written.
//  - fold and each round: the rank reads its accumulator (its kept piece of the working image, at
//    the working precision) and every incoming piece at wire size, and writes the kept piece once.
//    Sparse, only active pixels are read and written; the result's active pixels are those of any
//    operand.
//  - gather: the root reads every rank's result once at the result's wire size (its own
//    included; only active pixels when sparse) and writes every output pixel (empty ones too).
//    Without a gather each rank reads its result and writes its own pixels of the output.
// Reads of a peer's memory are charged to the reader, who does them; a sender only exposes.
//
// Assumptions, stated because the real frame may differ from them:
//  - Active pixels lie evenly over each rank's image and independently between ranks: a piece of
//    m pixels of a rank with active fraction a holds m a active pixels, and blending operands with
//    fractions a and b gives a + b - a b. Clustered pixels change how many land in each piece, so
//    a rank may touch more or fewer bytes than the model says.
//  - Run words (4 bytes a run of up to 65535 pixels) and piece headers (32 bytes) are not
//    counted: their number depends on how pixels cluster and is tiny for large runs.
//  - A blend writes every pixel of its result, although in z mode an incoming fragment that loses
//    the depth test leaves the accumulator as it was: what is skipped depends on the data.
//  - Narrowing to a wire format other than the working one is a pass over the sent pieces that is
//    not counted (with the default options the wire is the working format).
// Every byte counted must therefore move at least once in any implementation of this data flow,
// and the time the bytes take at the machine's copy bandwidth is a lower bound on the frame.
//
// Which bandwidth. Ranks on separate cores each stream their own bytes, so the slowest rank's
// bytes over one core's bandwidth bound the frame; ranks that share cores or a memory bus share
// its bandwidth, so all ranks' bytes over the bandwidth measured with every rank copying at once
// bound it too. The bound is the larger of the two times (frame_bound).
#pragma once

#include <cstdint>
#include <vector>

#include "collectives/plan.hpp"
#include "collectives/sparse.hpp"
#include "runtime/image.hpp"

namespace numacomp {

// One rank's bytes in one frame, by pass.
struct RankTraffic {
  std::uint64_t input_read = 0, load_written = 0;     // load
  std::uint64_t blend_read = 0, blend_written = 0;    // fold and rounds
  std::uint64_t gather_read = 0, gather_written = 0;  // gather (the root) or write of the result

  std::uint64_t read() const { return input_read + blend_read + gather_read; }
  std::uint64_t written() const { return load_written + blend_written + gather_written; }
  std::uint64_t touched() const { return read() + written(); }
};

struct FrameTraffic {
  std::vector<RankTraffic> rank;  // indexed by actual rank

  std::uint64_t total() const;     // touched bytes summed over ranks
  std::uint64_t max_rank() const;  // touched bytes of the busiest rank
};

// What the frame reads and writes besides the plan.
struct TrafficOptions {
  WireFormat wire;  // the rounds' wire format (Compositor::wire())
  Encoding encoding = Encoding::dense;
  ColorFormat input_color = ColorFormat::rgba32f;  // the caller's input image
  bool input_depth = true;
  ColorFormat output_color = ColorFormat::rgba32f;  // the output image
  bool output_depth = true;
  bool gather = true;  // false: the result stays distributed (each rank writes its own pixels)
  int root = 0;
  bool lent = false;  // the input is Compositor::framebuffer(): the load writes nothing
  // The output is the root's lent result (CompositeOptions::lend_result) and every rank maps the
  // root: each holder reads and writes its own part of the gather, none of it falls on the root.
  bool lent_result = false;
};

// Per rank, the bytes the model above counts. `active` holds each rank's fraction of active
// pixels (used when sparse; dense counts every pixel). Throws Error when `active` does not have
// one fraction in [0, 1] per rank, or the root is not a rank.
FrameTraffic frame_traffic(const Plan& plan, const std::vector<double>& active,
                           const TrafficOptions& opts);

// Copy bandwidth, in bytes touched (read plus written) per second: a memcpy of B bytes counts 2 B.
struct Bandwidth {
  double single = 0;     // one rank copying alone
  double aggregate = 0;  // every rank copying at once, summed over ranks
  int threads = 1;       // threads each rank copied with (the root's, as printed)
};

struct Bound {
  double single_ms = 0;     // the busiest rank's bytes at one rank's bandwidth
  double aggregate_ms = 0;  // all ranks' bytes at the bandwidth they share
  double ms() const { return single_ms > aggregate_ms ? single_ms : aggregate_ms; }
};

// The time the traffic takes at least; a bandwidth of 0 (unmeasured) gives 0 for its term.
Bound frame_bound(const FrameTraffic& traffic, const Bandwidth& bw);

}  // namespace numacomp
