// The wire codec's receiving side (collectives/sparse.hpp). A peer's header, run words and pixels
// are untrusted: the bytes give a wire format, a range of a working image, a header and the
// payload. A header that valid_header (the receiver's rule) refuses is dropped, as a receiver
// drops it; any other piece is laid out in a receive buffer of exactly the size a receiver
// allocates (encoded_bound + 128) and blended into, and decoded out of, planes of exactly the
// image's size, in place and compacted, with and without row interleaving. Under AddressSanitizer
// no access may leave those buffers, whatever the run words say.
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <vector>

#include "collectives/sparse.hpp"
#include "runtime/image.hpp"

#include "fuzz_bytes.hpp"

using namespace numacomp;

namespace {

using Bytes = FuzzBytes;

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  Bytes in{data, size};
  const auto mode = static_cast<Mode>(in.take(1) % 3);
  const auto work = static_cast<ColorFormat>(in.take(1) % 3);
  // The wire colour is never wider than the working one (rgba8 < rgba16f < rgba32f).
  const auto color = static_cast<ColorFormat>(in.take(1) % (static_cast<int>(work) + 1));
  const std::uint64_t flags = in.take(1);
  // Opaque colour (no alpha on the wire) is z mode only, as CompositeOptions requires.
  const bool alpha = mode != Mode::z || (flags & 1), in_place = flags & 2, front = flags & 4,
             interleave = flags & 8, with_depth = flags & 16;
  const auto depth = static_cast<DepthWire>((flags >> 5) % 3);
  const WireFormat w = WireFormat::of(mode, work, color, alpha, depth);
  DepthCodec codec;
  codec.wire = depth;
  codec.near = 0;
  codec.far = 1;

  // An image of width x height working pixels, and the piece's range inside it.
  const std::int64_t width = 1 + static_cast<std::int64_t>(in.take(1) % 32);
  const std::int64_t height = 1 + static_cast<std::int64_t>(in.take(1) % 32);
  const std::int64_t total = width * height;
  const std::int64_t b = static_cast<std::int64_t>(in.take(2)) % (total + 1);
  const std::int64_t e = b + static_cast<std::int64_t>(in.take(2)) % (total - b + 1);
  const Range r{b, e};

  // The header as a peer sent it: mostly near the range's size, sometimes any 64-bit value.
  PieceHeader h;
  auto field = [&](std::uint64_t near) {
    const std::uint64_t sel = in.take(1);
    const std::uint64_t v = in.take(sel & 0x80 ? 8 : 2);
    return sel & 0x40 ? v : (sel & 0x20 ? near - v % (near + 1) : v % (near + 2));
  };
  const auto n = static_cast<std::uint64_t>(r.size());
  h.pixels = in.take(1) & 1 ? field(n) : n;
  h.active = field(n);
  h.runs = field(n);
  h.dense = in.take(1) % 3;
  if (!valid_header(h, r, w)) return 0;

  // The payload in a receive buffer of the size a receiver allocates for this range.
  std::vector<std::byte> buf(encoded_bound(w, r.size()) + 128);
  const BufferLayout l = BufferLayout::of(h, w);
  if (l.end > buf.size()) std::abort();  // valid_header promises the layout fits
  std::memcpy(buf.data(), in.p, std::min(in.n, buf.size()));
  PieceView v{h, reinterpret_cast<const RunWord*>(buf.data() + l.runs), buf.data() + l.color,
              buf.data() + l.depth};
  (void)valid_runs(h, v.runs, r);

  // Working planes of exactly `total` pixels (colour in the working format, depth as floats).
  std::vector<std::byte> color_plane(
      w.has_color ? static_cast<std::size_t>(total) * bytes_per_pixel(work) : 0);
  std::vector<float> depth_plane(w.has_depth ? static_cast<std::size_t>(total) : 0);
  Planes acc{w.has_color ? color_plane.data() : nullptr,
             w.has_depth ? depth_plane.data() : nullptr};
  std::vector<RunWord> runs_plane(static_cast<std::size_t>(total));
  ValidMask valid;
  valid.reset(total);
  if (in_place && w.identity()) {
    // A memory peer's piece read where it lies: the runs plane at r.begin, pixels in place.
    // valid_header bounds the run words by the range, whose runs plane has room for r.size().
    std::memcpy(runs_plane.data() + r.begin, buf.data(), h.run_bytes());
    {
      std::vector<std::byte> peer_color(color_plane.size());
      std::vector<float> peer_depth(depth_plane.size(), kEmptyDepth);
      const Planes peer{w.has_color ? peer_color.data() : nullptr,
                        w.has_depth ? peer_depth.data() : nullptr};
      const PieceView pv = piece_at(w, h, peer, r, runs_plane.data() + r.begin, true);
      blend_piece(w, pv, acc, valid, r, front);
    }
  }
  blend_piece(w, v, acc, valid, r, front);

  // Decoded into an output image of the whole working image's size.
  for (const ColorFormat of : {ColorFormat::rgba8, ColorFormat::rgba32f}) {
    Image out(ImageDesc{width, height, of, with_depth});
    const std::vector<std::int64_t> rows =
        interleave ? interleaved_rows(height, 1 + static_cast<int>(flags >> 7) + 1)
                   : std::vector<std::int64_t>{};
    decode_piece(w, codec, v, r, out.view(), rows, with_depth);
  }
  return 0;
}
