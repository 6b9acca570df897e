#include "collectives/sparse.hpp"

#include <algorithm>
#include <atomic>
#include <bit>
#include <cmath>
#include <cstring>
#include <stdexcept>
#include <type_traits>

#include "runtime/error.hpp"
#include "runtime/half.hpp"
#include "runtime/kernels.hpp"
#include "runtime/names.hpp"
#include "runtime/sanitize.hpp"

namespace numacomp {

NUMACOMP_ENUM_NAMES(Encoding, parse_encoding, "encoding", "dense", "sparse")
NUMACOMP_ENUM_NAMES(DepthWire, parse_depth_wire, "wire depth format", "f32", "u16", "u24")

namespace {

std::size_t channel_bytes(ColorFormat f) {
  return bytes_per_pixel(f) / 4;
}

}  // namespace

std::size_t WireFormat::color_bytes() const {
  if (!has_color) return 0;
  return channel_bytes(color) * (alpha ? 4 : 3);
}

std::size_t WireFormat::depth_bytes() const {
  if (!has_depth) return 0;
  switch (depth) {
    case DepthWire::f32:
      return 4;
    case DepthWire::u16:
      return 2;
    case DepthWire::u24:
      return 3;
  }
  return 4;
}

std::size_t encoded_bound(const WireFormat& w, std::int64_t pixels) {
  return static_cast<std::size_t>(pixels) * w.pixel_bytes() + sizeof(PieceHeader);
}

bool valid_header(const PieceHeader& h, Range x, const WireFormat& w) {
  if (x.size() < 0) return false;
  const auto n = static_cast<std::uint64_t>(x.size());
  // Each term is at most n times a small constant once the first tests pass, so nothing wraps.
  // A dense piece has no run words: BufferLayout and the payload's size count h.runs whatever
  // h.dense says, so words in a dense header would push the payload past the buffer's end.
  return h.pixels == n && h.active <= n && h.runs <= n && h.dense <= 1 &&
         (h.dense ? h.runs == 0
                  : h.run_bytes() + h.active * w.pixel_bytes() <= n * w.pixel_bytes());
}

bool valid_runs(const PieceHeader& h, const RunWord* runs, Range x) {
  if (h.dense) return true;
  std::uint64_t pos = 0, active = 0;
  const auto n = static_cast<std::uint64_t>(x.size());
  for (std::uint64_t i = 0; i < h.runs; ++i) {
    RunWord run;
    std::memcpy(&run, runs + i, sizeof run);
    pos += std::uint64_t{run.skip} + run.count;
    active += run.count;
    if (pos > n) return false;
  }
  return active == h.active;
}

BufferLayout BufferLayout::of(const PieceHeader& h, const WireFormat& w) {
  auto up = [](std::size_t x) { return (x + 63) / 64 * 64; };
  BufferLayout l;
  l.runs = 0;
  l.color = up(h.run_bytes());
  l.depth = up(l.color + h.color_bytes(w));
  l.end = l.depth + h.depth_bytes(w);
  return l;
}

// --- validity --------------------------------------------------------------------------------

void ValidMask::reset(std::int64_t pixels, bool track_active, bool lending, bool concurrent) {
  const auto words = static_cast<std::size_t>((pixels + 63) / 64);
  bits_.assign(words, 0);
  track_ = track_active;
  concurrent_ = concurrent;
  if (track_)
    active_.assign(words, 0);
  else
    active_.clear();
  lent_any_ = lending;
  if (lending)
    lent_.assign(words, 0);
  else
    lent_.clear();
}

namespace {

// ORs v into a mask word: atomically when `concurrent` (a thread loading or blending a
// neighbouring range may be setting other bits of it at the same time).
void or_word(std::uint64_t& w, std::uint64_t v, bool concurrent) {
  if (concurrent)
    std::atomic_ref<std::uint64_t>(w).fetch_or(v, std::memory_order_relaxed);
  else
    w |= v;
}

// ORs the bits of [b, e) into a mask. Whole words are stored plainly (no other thread works on
// a range that shares them); words shared with a neighbouring range are ORed (or_word).
void set_range(std::vector<std::uint64_t>& bits, std::int64_t b, std::int64_t e, bool concurrent) {
  for (std::int64_t i = b; i < e;) {
    const std::int64_t word = i >> 6, bit = i & 63, n = std::min<std::int64_t>(64 - bit, e - i);
    std::uint64_t& w = bits[static_cast<std::size_t>(word)];
    if (n == 64)
      w = ~std::uint64_t{0};
    else
      or_word(w, ((std::uint64_t{1} << n) - 1) << bit, concurrent);
    i += n;
  }
}

// Clears the bits of [b, e) of a mask, as set_range sets them.
void clear_range(std::vector<std::uint64_t>& bits, std::int64_t b, std::int64_t e,
                 bool concurrent) {
  for (std::int64_t i = b; i < e;) {
    const std::int64_t word = i >> 6, bit = i & 63, n = std::min<std::int64_t>(64 - bit, e - i);
    std::uint64_t& w = bits[static_cast<std::size_t>(word)];
    if (n == 64)
      w = 0;
    else if (const std::uint64_t keep = ~(((std::uint64_t{1} << n) - 1) << bit); concurrent)
      std::atomic_ref<std::uint64_t>(w).fetch_and(keep, std::memory_order_relaxed);
    else
      w &= keep;
    i += n;
  }
}

}  // namespace

void ValidMask::set(std::int64_t b, std::int64_t e) {
  set_range(bits_, b, e, concurrent_);
}

void ValidMask::set_active(std::int64_t b, std::int64_t e) {
  set_range(bits_, b, e, concurrent_);
  if (track_) set_range(active_, b, e, concurrent_);
}

void ValidMask::lend(std::int64_t b, std::int64_t e) {
  set_range(lent_, b, e, concurrent_);
}

void ValidMask::settle(const WireFormat& w, const Lender& from, const Planes& p, Range r) const {
  if (!lent_any_) return;
  const std::size_t bpp = bytes_per_pixel(w.work);
  for_stretches(lent_, r, [&](std::int64_t b, std::int64_t e) {
    for (std::int64_t i = b; i < e;) {  // row by row: contiguous in the input
      const std::int64_t end = std::min(e, from.row_end(i));
      const auto at = static_cast<std::size_t>(i), src = static_cast<std::size_t>(from.at(i));
      const auto n = static_cast<std::size_t>(end - i);
      if (w.has_color && p.color)
        std::memcpy(p.color + at * bpp, from.planes.color + src * bpp, n * bpp);
      if (w.has_depth && p.depth)
        std::memcpy(p.depth + at, from.planes.depth + src, n * sizeof(float));
      i = end;
    }
  });
}

void ValidMask::end_lending() {
  lent_any_ = false;
}

void ValidMask::add_active(std::int64_t at, const std::uint64_t* bits, std::int64_t m) {
  if (!track_) return;
  // Source word j lands at bit offset `at + 64 j`: split over two mask words when unaligned.
  const int shift = static_cast<int>(at & 63);
  const std::int64_t base = at >> 6;
  for (std::int64_t j = 0; j < (m + 63) / 64; ++j) {
    std::uint64_t v = bits[j];
    if (64 * j + 64 > m) v &= (std::uint64_t{1} << (m - 64 * j)) - 1;  // bits past m
    if (v == 0) continue;
    or_word(active_[static_cast<std::size_t>(base + j)], v << shift, concurrent_);
    if (shift != 0 && (v >> (64 - shift)) != 0)
      or_word(active_[static_cast<std::size_t>(base + j + 1)], v >> (64 - shift), concurrent_);
  }
}

std::int64_t ValidMask::find_in(const std::vector<std::uint64_t>& bits, std::int64_t i,
                                std::int64_t end, bool value) {
  while (i < end) {
    const std::uint64_t w = std::atomic_ref<std::uint64_t>(
                                const_cast<std::uint64_t&>(bits[static_cast<std::size_t>(i >> 6)]))
                                .load(std::memory_order_relaxed);
    const std::uint64_t m = (value ? w : ~w) >> (i & 63);
    if (m) return std::min(end, i + std::countr_zero(m));
    i = (i | 63) + 1;  // the rest of this word has no such bit
  }
  return end;
}

void clear_pixels(const WireFormat& w, const Planes& p, std::int64_t b, std::int64_t e) {
  if (e <= b) return;
  const std::size_t bpp = bytes_per_pixel(w.work);
  if (w.has_color && p.color)
    std::memset(p.color + static_cast<std::size_t>(b) * bpp, 0,
                static_cast<std::size_t>(e - b) * bpp);
  if (p.depth) std::fill(p.depth + b, p.depth + e, kEmptyDepth);
}

void ValidMask::make_valid(const WireFormat& w, const Planes& p, Range r) {
  for_stale(r, [&](std::int64_t b, std::int64_t e) { clear_pixels(w, p, b, e); });
  set(r.begin, r.end);
}

// --- pixel helpers ------------------------------------------------------------------------------

namespace {

constexpr std::int64_t kChunk = 256;  // pixels converted at a time through a stack buffer

ConstImageView cview(ColorFormat f, const void* c, std::int64_t n) {
  return ConstImageView(ImageDesc{n, 1, f, false}, c, nullptr);
}

}  // namespace

// The rules of runtime/image.cpp's convert() (runtime/pixel_rules.hpp; test_sparse_codec checks
// them bit for bit), in bulk: the hot loops here convert every pixel that travels in a narrower
// wire format.
void convert_colors(ColorFormat from, const void* src, ColorFormat to, void* dst, std::int64_t n) {
  convert_pixels(from, src, to, dst, n);
}

namespace {

// The bits of alpha = 1 in each format, and of channel 3 of pixel i.
std::uint32_t one_bits(ColorFormat f) {
  switch (f) {
    case ColorFormat::rgba8:
      return 255;
    case ColorFormat::rgba16f:
      return 0x3c00;  // half 1.0
    case ColorFormat::rgba32f:
      return std::bit_cast<std::uint32_t>(1.0f);
  }
  return 0;
}

std::uint32_t alpha_bits(ColorFormat f, const std::byte* px) {
  std::uint32_t v = 0;
  const std::size_t cb = channel_bytes(f);
  std::memcpy(&v, px + 3 * cb, cb);
  return v;
}

// Over mode's activity test on canonical colour: any bit set.
bool color_nonzero(ColorFormat f, const std::byte* px) {
  std::uint64_t a = 0, b = 0;
  switch (f) {
    case ColorFormat::rgba8: {
      std::uint32_t v;
      std::memcpy(&v, px, 4);
      return v != 0;
    }
    case ColorFormat::rgba16f:
      std::memcpy(&a, px, 8);
      return a != 0;
    case ColorFormat::rgba32f:
      std::memcpy(&a, px, 8);
      std::memcpy(&b, px + 8, 8);
      return (a | b) != 0;
  }
  return false;
}

// -0 -> +0 in every channel (float formats); returns whether any channel is non-zero.
bool canonicalise_color(ColorFormat f, std::byte* px) {
  switch (f) {
    case ColorFormat::rgba8:
      return color_nonzero(f, px);
    case ColorFormat::rgba16f: {
      std::uint16_t c[4];
      std::memcpy(c, px, 8);
      bool neg = false;  // stored only when a channel changes: a lent framebuffer stays clean
      for (auto& v : c)
        if (v == 0x8000u) v = 0, neg = true;
      if (neg) std::memcpy(px, c, 8);
      return (c[0] | c[1] | c[2] | c[3]) != 0;
    }
    case ColorFormat::rgba32f: {
      std::uint32_t c[4];
      std::memcpy(c, px, 16);
      bool neg = false;
      for (auto& v : c)
        if (v == 0x80000000u) v = 0, neg = true;
      if (neg) std::memcpy(px, c, 16);
      return (c[0] | c[1] | c[2] | c[3]) != 0;
    }
  }
  return false;
}

// canonicalise_color over n pixels, the format chosen once: returns how many are active and sets
// on[i] to 1 where pixel i is, else 0. A pixel is stored only when a channel changes (rare: a
// sign bit set), so a lent framebuffer stays clean and the loop stays a read.
std::int64_t canonicalise_colors(ColorFormat f, std::byte* px, std::int64_t n, std::uint8_t* on) {
  std::int64_t active = 0;
  switch (f) {
    case ColorFormat::rgba8:
      for (std::int64_t i = 0; i < n; ++i) {
        std::uint32_t v;
        std::memcpy(&v, px + 4 * i, 4);
        on[i] = v != 0;
        active += on[i];
      }
      return active;
    case ColorFormat::rgba16f:
      for (std::int64_t i = 0; i < n; ++i) {
        std::uint64_t v;
        std::memcpy(&v, px + 8 * i, 8);
        on[i] = (v & 0x7fff7fff7fff7fffull) != 0;
        active += on[i];
        if (v & 0x8000800080008000ull) canonicalise_color(f, px + 8 * i);
      }
      return active;
    case ColorFormat::rgba32f:
      for (std::int64_t i = 0; i < n; ++i) {
        std::uint64_t a, b;
        std::memcpy(&a, px + 16 * i, 8);
        std::memcpy(&b, px + 16 * i + 8, 8);
        on[i] = ((a | b) & 0x7fffffff7fffffffull) != 0;
        active += on[i];
        if ((a | b) & 0x8000000080000000ull) canonicalise_color(f, px + 16 * i);
      }
      return active;
  }
  return active;
}

// Activity of 64 working pixels at a time: bit j of the result says whether pixel i + j is active
// (j < m <= 64). Building a word branch-free and walking its runs with bit scans keeps the
// encoder fast on long runs and on noisy images alike.
using ActiveBits = std::uint64_t (*)(const Planes& p, std::int64_t i, std::int64_t m);

std::uint64_t depth_bits(const Planes& p, std::int64_t i, std::int64_t m) {
  const float* z = p.depth + i;
  // Counting first vectorises and settles the common uniform words (all empty, all covered)
  // without building the mask bit by bit.
  int count = 0;
  for (std::int64_t j = 0; j < m; ++j) count += z[j] < kEmptyDepth;
  if (count == 0) return 0;
  if (count == m) return m == 64 ? ~std::uint64_t{0} : (std::uint64_t{1} << m) - 1;
  std::uint64_t bits = 0;
  for (std::int64_t j = 0; j < m; ++j) bits |= static_cast<std::uint64_t>(z[j] < kEmptyDepth) << j;
  return bits;
}

template <class P>
std::uint64_t color_bits(const Planes& p, std::int64_t i, std::int64_t m) {
  // Any bit set in the pixel's channels; the words of P in turn, ORed.
  constexpr std::size_t words = sizeof(P) < 8 ? 1 : sizeof(P) / 8;
  using Word = std::conditional_t<(sizeof(P) < 8), std::uint32_t, std::uint64_t>;
  const std::byte* c = p.color + static_cast<std::size_t>(i) * sizeof(P);
  auto on = [&](std::int64_t j) {
    Word w[words];
    std::memcpy(w, c + static_cast<std::size_t>(j) * sizeof(P), sizeof(P));
    Word o = 0;
    for (std::size_t k = 0; k < words; ++k) o |= w[k];
    return o != 0;
  };
  int count = 0;
  for (std::int64_t j = 0; j < m; ++j) count += on(j);
  if (count == 0) return 0;
  if (count == m) return m == 64 ? ~std::uint64_t{0} : (std::uint64_t{1} << m) - 1;
  std::uint64_t bits = 0;
  for (std::int64_t j = 0; j < m; ++j) bits |= static_cast<std::uint64_t>(on(j)) << j;
  return bits;
}

ActiveBits active_bits_for(const WireFormat& w) {
  if (w.mode != Mode::over) return depth_bits;
  switch (w.work) {
    case ColorFormat::rgba8:
      return color_bits<Rgba8>;
    case ColorFormat::rgba16f:
      return color_bits<Rgba16f>;
    case ColorFormat::rgba32f:
      return color_bits<Rgba32f>;
  }
  return depth_bits;
}

// Depth codes on the wire: f32 as is; u16/u24 the integer code (little-endian low bytes), the top
// code (every bit set) for +infinity. Codes are whole numbers below 2^24, exact in a float.

// n codes -> wire slots at dst, in chunks read whole before any byte of them is written, so dst may
// overlap the codes as the in-place compaction does (dst not after them; a slot is never wider
// than a code). Each loop has one shape per wire, which the compiler vectorises.
void put_depths(DepthWire d, const float* code, std::byte* dst, std::int64_t n) {
  if (d == DepthWire::f32) {
    std::memmove(dst, code, static_cast<std::size_t>(n) * sizeof(float));
    return;
  }
  const std::uint32_t top = d == DepthWire::u16 ? 0xffffu : 0xffffffu;
  for (std::int64_t k = 0; k < n; k += kChunk) {
    const std::int64_t m = std::min(kChunk, n - k);
    const float* c = code + k;
    if (d == DepthWire::u16) {
      std::uint16_t v[kChunk];
      for (std::int64_t i = 0; i < m; ++i)
        v[i] = static_cast<std::uint16_t>(c[i] == kEmptyDepth ? top
                                                              : static_cast<std::uint32_t>(c[i]));
      std::memcpy(dst + static_cast<std::size_t>(k) * 2, v, static_cast<std::size_t>(m) * 2);
    } else {
      // Four bytes a slot, each overwriting the spare byte of the one before; +1 byte of slack.
      std::byte v[kChunk * 3 + 1];
      for (std::int64_t i = 0; i < m; ++i) {
        const std::uint32_t x = c[i] == kEmptyDepth ? top : static_cast<std::uint32_t>(c[i]);
        std::memcpy(v + 3 * i, &x, 4);
      }
      std::memcpy(dst + static_cast<std::size_t>(k) * 3, v, static_cast<std::size_t>(m) * 3);
    }
  }
}

// n wire slots at src -> codes (+infinity for the top code). No overlap.
void get_depths(DepthWire d, const std::byte* src, float* code, std::int64_t n) {
  if (d == DepthWire::f32) {
    std::memcpy(code, src, static_cast<std::size_t>(n) * sizeof(float));
    return;
  }
  if (d == DepthWire::u16) {
    for (std::int64_t i = 0; i < n; ++i) {
      std::uint16_t v;
      std::memcpy(&v, src + 2 * i, 2);
      code[i] = v == 0xffffu ? kEmptyDepth : static_cast<float>(v);
    }
    return;
  }
  // u24: four bytes read a slot but the last (whose fourth byte may lie past the buffer).
  auto at = [&](std::int64_t i, std::uint32_t v) {
    v &= 0xffffffu;
    code[i] = v == 0xffffffu ? kEmptyDepth : static_cast<float>(v);
  };
  for (std::int64_t i = 0; i + 1 < n; ++i) {
    std::uint32_t v;
    std::memcpy(&v, src + 3 * i, 4);
    at(i, v);
  }
  if (n > 0) {
    std::uint32_t v = 0;
    std::memcpy(&v, src + 3 * (n - 1), 3);
    at(n - 1, v);
  }
}

// Opaque wire colour (three channels of T a pixel) <-> rgba pixels of T, in loops of one shape
// per channel size. Widening sets alpha to `one` where z holds a fragment, else 0. Narrowing may
// run in place (dst not after src).
template <class T>
void widen_opaque(const std::byte* src, const float* z, std::uint32_t one, std::byte* dst,
                  std::int64_t n) {
  const T a = static_cast<T>(one);
  for (std::int64_t i = 0; i < n; ++i) {
    T px[4];
    std::memcpy(px, src + static_cast<std::size_t>(i) * 3 * sizeof(T), 3 * sizeof(T));
    px[3] = z[i] < kEmptyDepth ? a : T{0};
    std::memcpy(dst + static_cast<std::size_t>(i) * 4 * sizeof(T), px, sizeof px);
  }
}
template <class T>
void drop_alpha(const std::byte* src, std::byte* dst, std::int64_t n) {
  for (std::int64_t i = 0; i < n; ++i) {
    T px[3];
    std::memcpy(px, src + static_cast<std::size_t>(i) * 4 * sizeof(T), sizeof px);
    std::memcpy(dst + static_cast<std::size_t>(i) * 3 * sizeof(T), px, sizeof px);
  }
}
// Calls fn with a value of the unsigned type of one channel of format f (its bits).
template <class F>
decltype(auto) with_channel_word(ColorFormat f, F&& fn) {
  switch (channel_bytes(f)) {
    case 1:
      return fn(std::uint8_t{});
    case 2:
      return fn(std::uint16_t{});
    default:
      return fn(std::uint32_t{});
  }
}
void widen_opaque(ColorFormat f, const std::byte* src, const float* z, std::byte* dst,
                  std::int64_t n) {
  with_channel_word(f, [&](auto t) { widen_opaque<decltype(t)>(src, z, one_bits(f), dst, n); });
}
void drop_alpha(ColorFormat f, const std::byte* src, std::byte* dst, std::int64_t n) {
  with_channel_word(f, [&](auto t) { drop_alpha<decltype(t)>(src, dst, n); });
}

// The slots of working pixel i in the wire planes of p (a wire format that is not the identity):
// colour and depth, null where the format carries none.
struct WireSlots {
  std::byte* color = nullptr;
  std::byte* depth = nullptr;
};
WireSlots wire_slots(const WireFormat& w, const Planes& p, std::int64_t i) {
  const auto at = static_cast<std::size_t>(i);
  return {w.has_color ? p.wire_color + at * w.color_bytes() : nullptr,
          w.has_depth ? p.wire_depth + at * w.depth_bytes() : nullptr};
}

// Working pixels [s, s + n) -> wire slots starting at cdst / ddst (a null one is left out). The
// destination may overlap the source as long as it does not start after it (the in-place
// compaction): each chunk is read into a stack buffer before its bytes are written, and a wire
// pixel is never wider than a working one.
void pack(const WireFormat& w, const Planes& p, std::int64_t s, std::byte* cdst, std::byte* ddst,
          std::int64_t n) {
  if (n <= 0) return;
  const std::size_t bpp = bytes_per_pixel(w.work);
  if (w.has_color && cdst) {
    const std::byte* src = p.color + static_cast<std::size_t>(s) * bpp;
    if (w.color == w.work && w.alpha) {
      std::memmove(cdst, src, static_cast<std::size_t>(n) * bpp);
    } else if (w.alpha) {
      // Narrowing in place: the destination starts at or before the source and is narrower,
      // which convert_colors allows, so no staging copy.
      convert_colors(w.work, src, w.color, cdst, n);
    } else {
      alignas(16) std::byte tmp[kChunk * sizeof(Rgba32f)];
      const std::size_t cb = w.color_bytes();
      for (std::int64_t k = 0; k < n; k += kChunk) {
        const std::int64_t m = std::min(kChunk, n - k);
        convert_colors(w.work, src + static_cast<std::size_t>(k) * bpp, w.color, tmp, m);
        drop_alpha(w.color, tmp, cdst + static_cast<std::size_t>(k) * cb, m);
      }
    }
  }
  if (w.has_depth && ddst) {
    put_depths(w.depth, p.depth + s, ddst, n);
  }
}

// n empty pixels (colour 0, depth +infinity) in the wire format, at wire slots cdst / ddst
// (either may be null).
void pack_empty(const WireFormat& w, std::byte* cdst, std::byte* ddst, std::int64_t n) {
  if (n <= 0) return;
  if (w.has_color && cdst) std::memset(cdst, 0, static_cast<std::size_t>(n) * w.color_bytes());
  if (w.has_depth && ddst) {
    if (w.depth == DepthWire::f32)
      for (std::int64_t i = 0; i < n; ++i) std::memcpy(ddst + 4 * i, &kEmptyDepth, 4);
    else  // the top code, every bit set
      std::memset(ddst, 0xff, static_cast<std::size_t>(n) * w.depth_bytes());
  }
}

// Wire pixels k..k+n of `in` -> colour in format `to` (rgba, alpha restored) and float depth codes.
// Either output may be null when not wanted.
void unpack(const WireFormat& w, const PieceView& in, std::int64_t k, std::int64_t n,
            ColorFormat to, std::byte* cout, float* zout) {
  float ztmp[kChunk];
  const std::size_t db = w.depth_bytes();
  if (w.has_depth && (zout || !w.alpha)) {
    float* z = zout ? zout : ztmp;
    get_depths(w.depth, in.depth + static_cast<std::size_t>(k) * db, z, n);
    if (!zout) zout = ztmp;
  }
  if (!w.has_color || !cout) return;
  const std::byte* src = in.color + static_cast<std::size_t>(k) * w.color_bytes();
  if (w.alpha) return convert_colors(w.color, src, to, cout, n);
  // Opaque: alpha is 1 where there is a fragment, 0 where the pixel is empty (dense pieces).
  if (w.color == to) return widen_opaque(w.color, src, zout, cout, n);
  alignas(16) std::byte tmp[kChunk * sizeof(Rgba32f)];
  widen_opaque(w.color, src, zout, tmp, n);
  convert_colors(w.color, tmp, to, cout, n);
}

// Blends n pixels (working format colour c, depth z) with n accumulator pixels read at fc, fz and
// written at ac, az (the same place, or the caller's input read where pixels are borrowed).
void blend_span(const WireFormat& w, const std::byte* c, const float* z, const std::byte* fc,
                const float* fz, std::byte* ac, float* az, std::int64_t n, bool incoming_front) {
  switch (w.mode) {
    case Mode::z:
      if (incoming_front)
        blend_z(w.work, c, z, fc, fz, ac, az, n);
      else
        blend_z(w.work, fc, fz, c, z, ac, az, n);
      return;
    case Mode::over:
      if (incoming_front)
        blend_over(w.work, c, fc, ac, n);
      else
        blend_over(w.work, fc, c, ac, n);
      return;
    case Mode::depth:
      if (incoming_front)
        blend_depth(z, fz, az, n);
      else
        blend_depth(fz, z, az, n);
      return;
  }
}

// Blends wire pixels k..k+n of `in` with the accumulator at working index at: read from `from`
// at index from_at (the accumulator itself at `at`, or the caller's input where pixels are
// borrowed), written into `acc`, or with `to_wire` (not the identity) into acc's wire planes.
void blend_wire(const WireFormat& w, const PieceView& in, std::int64_t k, const Planes& from,
                std::int64_t from_at, const Planes& acc, std::int64_t at, std::int64_t n,
                bool incoming_front, bool to_wire) {
  const std::size_t bpp = bytes_per_pixel(w.work);
  auto fc = [&](std::int64_t i) {
    return from.color ? from.color + static_cast<std::size_t>(from_at + i) * bpp : nullptr;
  };
  auto fz = [&](std::int64_t i) { return from.depth ? from.depth + from_at + i : nullptr; };
  auto ac = [&](std::int64_t i) {
    return acc.color ? acc.color + static_cast<std::size_t>(at + i) * bpp : nullptr;
  };
  auto az = [&](std::int64_t i) { return acc.depth ? acc.depth + at + i : nullptr; };
  if (w.identity()) {
    const std::byte* c = w.has_color ? in.color + static_cast<std::size_t>(k) * bpp : nullptr;
    const float* z =
        w.has_depth ? reinterpret_cast<const float*>(in.depth) + k : nullptr;  // 4-aligned
    blend_span(w, c, z, fc(0), fz(0), ac(0), az(0), n, incoming_front);
    return;
  }
  alignas(16) std::byte ctmp[kChunk * sizeof(Rgba32f)];
  float ztmp[kChunk];
  alignas(16) std::byte otmp[kChunk * sizeof(Rgba32f)];
  float oztmp[kChunk];
  for (std::int64_t j = 0; j < n; j += kChunk) {
    const std::int64_t m = std::min(kChunk, n - j);
    unpack(w, in, k + j, m, w.work, w.has_color ? ctmp : nullptr, w.has_depth ? ztmp : nullptr);
    if (!to_wire) {
      blend_span(w, ctmp, ztmp, fc(j), fz(j), ac(j), az(j), m, incoming_front);
      continue;
    }
    blend_span(w, ctmp, ztmp, fc(j), fz(j), acc.color ? otmp : nullptr, acc.depth ? oztmp : nullptr,
               m, incoming_front);
    const WireSlots to = wire_slots(w, acc, at + j);
    pack(w, Planes{otmp, oztmp}, 0, to.color, to.depth, m);
  }
}

// Writes wire pixels k..k+n of `in` into the accumulator at working index at, as they are, or
// with `to_wire` (not the identity) into acc's wire planes.
void place_wire(const WireFormat& w, const PieceView& in, std::int64_t k, const Planes& acc,
                std::int64_t at, std::int64_t n, bool to_wire) {
  if (to_wire) {
    const std::size_t cb = w.color_bytes(), db = w.depth_bytes();
    const auto i = static_cast<std::size_t>(k), len = static_cast<std::size_t>(n);
    const WireSlots to = wire_slots(w, acc, at);
    if (to.color) std::memcpy(to.color, in.color + i * cb, len * cb);
    if (to.depth) std::memcpy(to.depth, in.depth + i * db, len * db);
    return;
  }
  const std::size_t bpp = bytes_per_pixel(w.work);
  std::byte* ac =
      w.has_color && acc.color ? acc.color + static_cast<std::size_t>(at) * bpp : nullptr;
  float* az = w.has_depth && acc.depth ? acc.depth + at : nullptr;
  if (w.identity()) {
    if (ac)
      std::memcpy(ac, in.color + static_cast<std::size_t>(k) * bpp,
                  static_cast<std::size_t>(n) * bpp);
    if (az)
      std::memcpy(az, in.depth + static_cast<std::size_t>(k) * sizeof(float),
                  static_cast<std::size_t>(n) * sizeof(float));
    return;
  }
  for (std::int64_t j = 0; j < n; j += kChunk) {
    const std::int64_t m = std::min(kChunk, n - j);
    unpack(w, in, k + j, m, w.work, ac ? ac + static_cast<std::size_t>(j) * bpp : nullptr,
           az ? az + j : nullptr);
  }
}

// Calls f(pos, len, k) for every active stretch of an encoded piece covering range r (k: index
// of its first pixel among the carried ones, or in the piece when in place) and g(pos, len) for
// every inactive stretch, in order.
template <class F, class G>
void walk(const PieceView& in, Range r, F&& f, G&& g) {
  if (in.h.dense) {
    if (!r.empty()) f(r.begin, r.size(), std::int64_t{0});
    return;
  }
  // The run words come from a peer: a word that would leave the range, or (compacted) name more
  // pixels than the piece carries, is cut there and ends the walk, so no access leaves the
  // piece's buffers or the range whatever the words say (valid_runs tells such pieces apart).
  std::int64_t pos = r.begin, k = 0;
  const auto carried = static_cast<std::int64_t>(std::min<std::uint64_t>(
      in.h.active, static_cast<std::uint64_t>(std::max<std::int64_t>(r.size(), 0))));
  for (std::uint64_t i = 0; i < in.h.runs; ++i) {
    RunWord run;
    std::memcpy(&run, in.runs + i, sizeof run);
    const std::int64_t skip = std::min<std::int64_t>(run.skip, r.end - pos);
    if (skip) g(pos, skip);
    pos += skip;
    std::int64_t count = std::min<std::int64_t>(run.count, r.end - pos);
    if (!in.in_place) count = std::min(count, carried - k);
    if (count) f(pos, count, in.in_place ? pos - r.begin : k);
    pos += count;
    k += count;
    if (skip != run.skip || count != run.count) break;
  }
  if (pos < r.end) g(pos, r.end - pos);
}

}  // namespace

// --- load -------------------------------------------------------------------------------------

namespace {

// Zeroes the colour of the pixels of a chunk whose depth code is +infinity, as channel words and
// without branches (a select per word vectorises; noisy chunks make branches mispredict).
template <class W, int N>
void clear_words(std::byte* c, const float* code, std::int64_t m) {
  for (std::int64_t i = 0; i < m; ++i) {
    const W keep = code[i] < kEmptyDepth ? ~W{0} : W{0};
    for (int j = 0; j < N; ++j) {
      W v;
      std::memcpy(&v, c + (static_cast<std::size_t>(i) * N + j) * sizeof(W), sizeof v);
      v &= keep;
      std::memcpy(c + (static_cast<std::size_t>(i) * N + j) * sizeof(W), &v, sizeof v);
    }
  }
}
void clear_background(std::byte* c, std::size_t bpp, const float* code, std::int64_t m) {
  switch (bpp) {
    case 4:
      return clear_words<std::uint32_t, 1>(c, code, m);
    case 8:
      return clear_words<std::uint64_t, 1>(c, code, m);
    case 16:
      return clear_words<std::uint64_t, 2>(c, code, m);
  }
  for (std::int64_t i = 0; i < m; ++i)
    if (!(code[i] < kEmptyDepth)) std::memset(c + static_cast<std::size_t>(i) * bpp, 0, bpp);
}

// The first of n pixels of format f at px whose alpha bits are not those of 1, among those whose
// depth code is a fragment (all of them without codes); n if none. A loop without branches looks
// first, so the common case (every fragment opaque) vectorises.
template <class T>
std::int64_t first_not_opaque(const std::byte* px, const float* code, std::uint32_t one_bits,
                              std::int64_t n) {
  const T one = static_cast<T>(one_bits);
  auto alpha = [&](std::int64_t i) {
    T a;
    std::memcpy(&a, px + (static_cast<std::size_t>(i) * 4 + 3) * sizeof(T), sizeof a);
    return a;
  };
  unsigned bad = 0;
  if (code)
    for (std::int64_t i = 0; i < n; ++i)
      bad |= static_cast<unsigned>(alpha(i) != one) & static_cast<unsigned>(code[i] < kEmptyDepth);
  else
    for (std::int64_t i = 0; i < n; ++i) bad |= static_cast<unsigned>(alpha(i) != one);
  if (bad == 0) return n;
  for (std::int64_t i = 0; i < n; ++i)
    if (alpha(i) != one && (!code || code[i] < kEmptyDepth)) return i;
  return n;
}
std::int64_t first_not_opaque(ColorFormat f, const std::byte* px, const float* code,
                              std::int64_t n) {
  return with_channel_word(
      f, [&](auto t) { return first_not_opaque<decltype(t)>(px, code, one_bits(f), n); });
}

// m pixels of float (half) colour at `in` to rgba8 at `out`, returning whether some channel is
// NaN or infinite. Halves not aligned as their type go through float in a buffer of its own frame
// (not inlined into the load, whose other paths measured slower with the larger stack frame).
bool floats_to_unorm8_checked(const std::byte* in, void* out, std::int64_t m) {
  return simd::floats_to_unorm8_checked(
      reinterpret_cast<const float*>(in), static_cast<std::uint8_t*>(out),
      4 * static_cast<std::size_t>(m),
      std::bit_cast<std::uint32_t>(std::numeric_limits<float>::infinity()));
}
[[gnu::noinline]] bool halves_to_unorm8_checked(const std::byte* in, void* out, std::int64_t m) {
  if (reinterpret_cast<std::uintptr_t>(in) % alignof(std::uint16_t) == 0)
    return simd::halves_to_unorm8_checked(reinterpret_cast<const std::uint16_t*>(in),
                                          static_cast<std::uint8_t*>(out),
                                          4 * static_cast<std::size_t>(m), 0x7c00);
  alignas(64) float wide[kChunk * 4];
  convert_colors(ColorFormat::rgba16f, in, ColorFormat::rgba32f, wide, m);
  return floats_to_unorm8_checked(reinterpret_cast<const std::byte*>(wide), out, m);
}

// Calls f(b, e) for each maximal stretch [b, e) of set bits among the first m of `bits`.
template <class F>
void for_runs(const std::uint64_t* bits, std::int64_t m, F&& f) {
  auto next = [&](std::int64_t i, bool value) {
    while (i < m) {
      const std::uint64_t w = (value ? bits[i >> 6] : ~bits[i >> 6]) >> (i & 63);
      if (w) return std::min(m, i + std::countr_zero(w));
      i = (i | 63) + 1;
    }
    return m;
  };
  for (std::int64_t i = next(0, true); i < m; i = next(i, true)) {
    const std::int64_t e = next(i, false);
    f(i, e);
    i = e;
  }
}

// One implementation of load_pixels (valid == nullptr: every pixel written canonical) and
// load_active (valid given: background stretches skipped).
LoadStats load_impl(const WireFormat& w, const DepthCodec& codec, bool opaque,
                    const ConstImageView& src, std::int64_t s, const Planes& p, std::int64_t d,
                    std::int64_t n, ValidMask* valid, bool check_finite, float far, Range lend,
                    std::optional<Range> keep, bool ahead = false) {
  const std::size_t bpp = bytes_per_pixel(w.work);
  const ColorFormat sf = src.desc().color;
  const std::size_t sbpp = bytes_per_pixel(sf);
  const std::uint32_t one = one_bits(w.work);
  // A lent framebuffer: the input is the working image. Colour in the working format that the
  // wire does not narrow is then already where it belongs.
  const bool same_color = w.has_color && sf == w.work && w.color == w.work &&
                          src.color() + static_cast<std::size_t>(s) * sbpp ==
                              p.color + static_cast<std::size_t>(d) * bpp;
  const bool same_depth = src.depth() && p.depth && src.depth() + s == p.depth + d;
  // Pixels outside `keep` go to the wire planes. A chunk of them is converted straight into the
  // wire colour format there and looked at in it (one conversion; activity, -0 and, for a float
  // wire, non-finite values are the same there as widened), or, when the wire leaves alpha out,
  // loaded into stack buffers as into the working planes and packed from there.
  const bool packing = valid && keep && !w.identity();
  alignas(16) std::byte packed_color[kChunk * sizeof(Rgba32f)];
  float packed_depth[kChunk];
  // The chunk being loaded: where its colour and depth go, in which colour format, and whether
  // they are already there.
  std::byte* cdst = nullptr;
  float* zdst = nullptr;
  ColorFormat cf = w.work;
  std::size_t cbpp = bpp;
  bool same_c = same_color, same_z = same_depth, packed_chunk = false;
  const bool check = check_finite && w.has_color && sf != ColorFormat::rgba8;
  // Over mode with the input in the working format: each chunk is scanned before it is loaded
  // (for colour, and for non-finite values, so no second check is needed).
  const bool over_scan = w.mode == Mode::over && valid && sf == w.work && w.color == w.work;
  // Chunks of `lend` may stay in the input when loading them is a copy: colour in the working
  // format, not narrowed, depth not quantised, and the input is not the working image itself.
  // (Rounding a chunk through a narrower wire format twice, to look at it here and where it is
  // read, measured slower than writing it once.)
  const bool may_lend =
      valid && valid->lends() && !lend.empty() && !same_color && !same_depth &&
      (w.mode == Mode::over ? over_scan
                            : src.depth() && !codec.quantised() &&
                                  (!w.has_color || (sf == w.work && w.color == w.work)));
  auto lendable = [&](std::int64_t k, std::int64_t m) {
    return may_lend && !packed_chunk && lend.begin <= d + k && d + k + m <= lend.end;
  };
  alignas(16) std::byte tmp[kChunk * sizeof(Rgba32f)];
  float code[kChunk];
  constexpr std::int64_t kWords = kChunk / 64;
  std::uint64_t frag[kWords];  // bit i: pixel i of the chunk is a fragment (active)
  std::uint8_t on[kChunk];     // the same as flags, in over mode
  // Stretches of active pixels (an active pixel after an inactive one) among the first m bits of
  // frag (those past m clear).
  auto stretches_of = [&](std::int64_t m) {
    std::int64_t n = 0;
    std::uint64_t carry = 0;  // the last bit of the previous word
    for (std::int64_t w = 0; w < (m + 63) / 64; ++w) {
      n += std::popcount(frag[w] & ~((frag[w] << 1) | carry));
      carry = frag[w] >> 63;
    }
    return n;
  };
  LoadStats st;
  // Float colour into an rgba8 wire (or working format) in over mode, where a chunk's colour is
  // converted whole: the conversion's one read of the input also finds non-finite values, which
  // rgba8 cannot carry (instead of a scan of their own before it). Half colour goes through float
  // on its way (a half is NaN or infinite exactly where its float is).
  const bool convert_checks =
      check && w.mode == Mode::over && sf != ColorFormat::rgba8 && w.color == ColorFormat::rgba8;
  // Input colour at `in` into the wire format at `out` (m pixels, at most a chunk).
  auto to_wire = [&](const std::byte* in, void* out, std::int64_t m) {
    if (!convert_checks) return convert_colors(sf, in, w.color, out, m);
    if (sf == ColorFormat::rgba16f ? halves_to_unorm8_checked(in, out, m)
                                   : floats_to_unorm8_checked(in, out, m))
      st.nonfinite = true;
  };
  // Colour of pixels [i, i + m) of the chunk at k: converted (through the wire format) into the
  // working planes, or left where it is.
  auto colour = [&](std::int64_t k, std::int64_t i, std::int64_t m) {
    if (same_c || m <= 0) return;
    std::byte* c = cdst + static_cast<std::size_t>(i) * cbpp;
    const std::byte* in = src.color() + static_cast<std::size_t>(s + k + i) * sbpp;
    if (cf == w.color) {  // the wire format (or the working format, not narrowed)
      to_wire(in, c, m);
    } else {  // round to the wire precision once, then widen (exact) to the working format
      to_wire(in, tmp, m);
      convert_colors(w.color, tmp, w.work, c, m);
    }
  };
  auto check_opaque_at = [&](const std::byte* px, std::int64_t k, std::int64_t i) {
    if (opaque && alpha_bits(w.work, px) != one)
      throw Error("the scene was declared opaque, but input pixel " + std::to_string(s + k + i) +
                  " has a fragment with alpha " +
                  std::to_string(load_pixel(cview(w.work, px, 1), 0).a) + " (it must be 1)");
  };
  // The opaque promise for pixels [i, e) of the chunk at k, at px (those whose code is a fragment,
  // with codes): the error names the first that breaks it.
  auto check_opaque_in = [&](const std::byte* px, const float* codes, std::int64_t k,
                             std::int64_t i, std::int64_t e) {
    const std::int64_t j = first_not_opaque(w.work, px, codes, e - i);
    if (j < e - i) check_opaque_at(px + static_cast<std::size_t>(j) * bpp, k, i + j);
  };
  // Over mode's other inputs are looked at after conversion through the wire format: a float
  // wire format holds a NaN or infinity exactly where the input is not finite at its precision
  // (sanitize.cpp's overflow limit is the rounding's), so that look checks them too; an rgba8 wire
  // has neither, and the input is scanned for them first.
  const bool codes_check =
      w.mode == Mode::over && valid && !over_scan && w.color != ColorFormat::rgba8;
  // Loads chunk [k, k + m) into cdst / zdst; returns whether it wrote them (false: the chunk
  // is stale, or borrowed).
  auto load_chunk = [&](std::int64_t k, std::int64_t m) -> bool {
    if (check && !st.nonfinite && !over_scan && !codes_check && !convert_checks)
      st.nonfinite = any_nonfinite(src, w.color, s + k, s + k + m);
    std::byte* c = cdst;
    if (w.mode == Mode::over) {
      if (!valid) {
        colour(k, 0, m);
        st.active += canonicalise_colors(w.work, c, m, on);
        return true;
      }
      // A chunk without colour is background and is skipped. Otherwise it loads whole,
      // canonical, as above. Read in the working format, the input's activity bits (and whether
      // a channel is -0 or not finite) come from one vectorised look before the copy; the copy
      // then needs a pass of its own only where a -0 must become +0. Other inputs are copied
      // (converted) first and counted in the working image.
      std::int64_t count = 0;
      if (over_scan) {
        ColourScan scan;
        count =
            colour_codes(sf, src.color() + static_cast<std::size_t>(s + k) * sbpp, frag, m, scan);
        if (check && scan.nonfinite) st.nonfinite = true;
        if (count == 0) return false;
        st.active += count;
        // All active, or one or two stretches of active pixels (a rectangle's row cut by the
        // chunk), canonical: only they are loaded, or left in the input where the chunk may be
        // lent; the background around them stays stale.
        if (!scan.negative_zero && (count == m || stretches_of(m) <= 2)) {
          const bool lent = lendable(k, m);
          for_runs(frag, m, [&](std::int64_t i, std::int64_t e) {
            if (!lent) colour(k, i, e - i);
            valid->set_active(d + k + i, d + k + e);
            if (lent) valid->lend(d + k + i, d + k + e);
          });
          return !lent;
        }
        colour(k, 0, m);
        if (scan.negative_zero) canonicalise_colors(w.work, c, m, on);
      } else {
        // Converted (or rounded through the wire format) first, then looked at once in the
        // working format (or the wire's, packed), where the chunk is still in cache.
        colour(k, 0, m);
        ColourScan scan;
        count = colour_codes(cf, c, frag, m, scan);
        if (check && codes_check && scan.nonfinite) st.nonfinite = true;
        if (scan.negative_zero) canonicalise_colors(cf, c, m, on);
        st.active += count;
      }
      if (count == m) {
        valid->set_active(d + k, d + k + m);
      } else {
        valid->set(d + k, d + k + m);
        if (count > 0 && valid->tracks_active()) valid->add_active(d + k, frag, m);
      }
      return true;
    }
    // z and depth mode: the depth codes first, which say where the fragments are, with a bit per
    // pixel that is a fragment.
    const float* zin = src.depth() ? src.depth() + s + k : nullptr;
    std::int64_t active = 0;
    if (!zin) {
      std::fill_n(code, m, kEmptyDepth);
      std::fill_n(frag, kWords, 0);
    } else if (!codec.quantised()) {
      active = depth_codes(zin, far, code, frag, m);  // NaN, or at the far plane: no fragment
    } else {
      // The fragments as above, then their range checked and their codes computed in bulk.
      active = depth_codes(zin, far, code, frag, m);
      if (active > 0) {
        if (const std::int64_t i = codec.first_outside(code, m); i < m)
          throw Error("input pixel " + std::to_string(s + k + i) + " has depth " +
                      std::to_string(code[i]) + ", outside the stated depth range [" +
                      std::to_string(codec.near) + ", " + std::to_string(codec.far) + "] that " +
                      std::string(to_string(codec.wire)) + " wire depth quantises");
        codec.encode(code, m);
      }
    }
    // A chunk all background or all fragments (most, in rendered images) needs no count.
    const std::int64_t stretches = active > 0 && active < m ? stretches_of(m) : active > 0;
    st.active += active;
    float* z = zdst;
    // (A packed chunk with fragments is loaded whole: its wire slots are written in one pack.)
    if (valid && (active == 0 || (stretches <= 2 && !packed_chunk))) {
      // Few stretches: only the fragments are loaded; the background stays stale.
      auto fragments = [&](std::int64_t i, std::int64_t e) {
        if (lendable(k + i, e - i)) {  // left in the input: its depth codes are its depths
          if (c && opaque)
            check_opaque_in(src.color() + static_cast<std::size_t>(s + k + i) * sbpp, nullptr, k, i,
                            e);
          valid->set_active(d + k + i, d + k + e);
          valid->lend(d + k + i, d + k + e);
          return;
        }
        if (same_z) {
          // A fragment's code is its depth unless the codec quantises: nothing to write then.
          if (codec.quantised())
            for (std::int64_t j = i; j < e; ++j)
              if (std::bit_cast<std::uint32_t>(z[j]) != std::bit_cast<std::uint32_t>(code[j]))
                z[j] = code[j];
        } else {
          std::memcpy(z + i, code + i, static_cast<std::size_t>(e - i) * sizeof(float));
        }
        if (c) {
          colour(k, i, e - i);
          if (opaque) check_opaque_in(cdst + static_cast<std::size_t>(i) * cbpp, nullptr, k, i, e);
        }
        valid->set_active(d + k + i, d + k + e);
      };
      // The uniform chunks (most of a rendered image) without a walk over their pixels.
      if (active == m) fragments(0, m);
      if (active == 0) return false;
      if (active < m) for_runs(frag, m, fragments);
      return true;
    }
    // Every pixel of the chunk, canonical: the colour of a pixel without a fragment is zero.
    std::memcpy(z, code, static_cast<std::size_t>(m) * sizeof(float));
    if (c) {
      colour(k, 0, m);
      clear_background(c, cbpp, code, m);
      if (opaque) check_opaque_in(cdst, code, k, 0, m);
    }
    if (valid) {
      valid->set(d + k, d + k + m);
      valid->add_active(d + k, frag, m);
    }
    return true;
  };
  static_assert(kLoadAhead % kChunk == 0);
  if (ahead) prefetch_pixels(src, s, std::min(kLoadAhead, n));
  // Chunks start where the plane the chunk is first read from (colour in over mode, else depth)
  // is aligned to 64 bytes, the first one shorter: a caller's buffer is rarely aligned so, and
  // the scan's vectors would each straddle two cache lines (the colour codes of a buffer 16 bytes
  // off took 1.5x the time of an aligned one).
  const std::int64_t phase = [&]() -> std::int64_t {
    constexpr std::uintptr_t kLine = 64;
    const bool by_colour = w.mode == Mode::over || !src.depth();
    if (by_colour && !src.color()) return 0;
    const std::size_t size = by_colour ? sbpp : sizeof(float);
    const auto at =
        by_colour
            ? reinterpret_cast<std::uintptr_t>(src.color() + static_cast<std::size_t>(s) * sbpp)
            : reinterpret_cast<std::uintptr_t>(src.depth() + s);
    if (at % size != 0 || kLine % size != 0) return 0;
    return static_cast<std::int64_t>((kLine - at % kLine) % kLine / size);
  }();
  for (std::int64_t k = 0; k < n;) {
    // Up to the next chunk boundary (k = phase modulo kChunk).
    std::int64_t m = std::min(kChunk - ((k - phase) % kChunk + kChunk) % kChunk, n - k);
    if (ahead && k + kLoadAhead < n)
      prefetch_pixels(src, s + k + kLoadAhead, std::min(m, n - k - kLoadAhead));
    packed_chunk = false;
    if (packing) {  // chunks end where `keep` begins and ends
      const std::int64_t at = d + k;
      if (at < keep->begin) {
        m = std::min(m, keep->begin - at);
        packed_chunk = true;
      } else if (at >= keep->end) {
        packed_chunk = true;
      } else {
        m = std::min(m, keep->end - at);
      }
    }
    same_c = same_color && !packed_chunk;
    same_z = same_depth && !packed_chunk;
    const bool direct = packed_chunk && w.has_color && w.alpha;
    cf = direct ? w.color : w.work;
    cbpp = bytes_per_pixel(cf);
    const WireSlots to = packed_chunk ? wire_slots(w, p, d + k) : WireSlots{};
    if (packed_chunk) {
      cdst = direct ? to.color : w.has_color ? packed_color : nullptr;
      zdst = p.depth ? packed_depth : nullptr;
    } else {
      cdst = w.has_color ? p.color + static_cast<std::size_t>(d + k) * bpp : nullptr;
      zdst = p.depth ? p.depth + d + k : nullptr;
    }
    if (load_chunk(k, m) && packed_chunk)
      pack(w, Planes{packed_color, packed_depth}, 0, direct ? nullptr : to.color, to.depth, m);
    k += m;
  }
  return st;
}

}  // namespace

std::int64_t load_pixels(const WireFormat& w, const DepthCodec& codec, bool opaque,
                         const ConstImageView& src, std::int64_t s, const Planes& p, std::int64_t d,
                         std::int64_t n) {
  return load_impl(w, codec, opaque, src, s, p, d, n, nullptr, false, kEmptyDepth, {}, {}).active;
}

LoadStats load_active(const WireFormat& w, const DepthCodec& codec, bool opaque,
                      const ConstImageView& src, std::int64_t s, const Planes& p, std::int64_t d,
                      std::int64_t n, ValidMask& valid, bool check_finite, float far, Range lend,
                      std::optional<Range> keep, bool ahead) {
  return load_impl(w, codec, opaque, src, s, p, d, n, &valid, check_finite, far, lend, keep, ahead);
}

void prefetch_pixels(const ConstImageView& src, std::int64_t at, std::int64_t n) {
  constexpr std::size_t kLine = 64;
  if (n <= 0) return;
  auto lines = [&](const void* base, std::size_t bytes) {
    const auto* p = static_cast<const std::byte*>(base);
    for (std::size_t o = 0; o < bytes; o += kLine) __builtin_prefetch(p + o);
  };
  const std::size_t bpp = bytes_per_pixel(src.desc().color);
  if (src.color())
    lines(src.color() + static_cast<std::size_t>(at) * bpp, static_cast<std::size_t>(n) * bpp);
  if (src.depth()) lines(src.depth() + at, static_cast<std::size_t>(n) * sizeof(float));
}

// --- encode -----------------------------------------------------------------------------------

bool sparse_pays(std::uint64_t runs, std::uint64_t active, std::uint64_t pixels,
                 std::size_t pixel_bytes) {
  // Every run costs as much work as kRunCost dense pixels wherever it is walked (packing,
  // blending, decoding), beyond its word on the wire; dense pieces have no such cost.
  const std::uint64_t P = pixel_bytes;
  return runs * (sizeof(RunWord) + kRunCost * P) + active * P < pixels * P;
}

PieceHeader encode_piece(const WireFormat& w, const Planes& p, ValidMask& valid, Range r,
                         RunWord* runs, Encoding e, bool in_place, bool packed) {
  const bool narrow = !w.identity();
  packed = packed && narrow;
  const std::size_t bpp = bytes_per_pixel(w.work), cb = w.color_bytes(), db = w.depth_bytes();
  // The piece's home: its range of the working planes, or of the wire planes.
  std::byte* cbase = nullptr;
  std::byte* dbase = nullptr;
  if (narrow) {
    const WireSlots home = wire_slots(w, p, r.begin);
    cbase = home.color;
    dbase = home.depth;
  } else {
    if (w.has_color) cbase = p.color + static_cast<std::size_t>(r.begin) * bpp;
    if (w.has_depth) dbase = reinterpret_cast<std::byte*>(p.depth + r.begin);
  }
  PieceHeader h = PieceHeader::dense_of(r.size());
  if (e == Encoding::sparse && !r.empty()) {
    // Pass 1: run words and the active count, reading only the valid parts of r. It stops as
    // soon as the runs so far cost more than the dense piece (noise), since they only add up.
    const ActiveBits bits_of = active_bits_for(w);
    const std::uint64_t n = static_cast<std::uint64_t>(r.size());
    const std::size_t P = w.pixel_bytes();
    std::uint64_t nruns = 0, active = 0;
    bool dense = false;                     // runs cannot pay any more
    std::int64_t cursor = r.begin;          // pixels before it are described by words
    std::int64_t run_at = -1, run_len = 0;  // the active run being collected
    auto flush = [&] {
      if (run_len == 0) return;
      std::int64_t skip = run_at - cursor, len = run_len;
      for (; skip > kMaxRun; skip -= kMaxRun)
        runs[nruns++] = {static_cast<std::uint16_t>(kMaxRun), 0};
      for (; len > kMaxRun; len -= kMaxRun, skip = 0)
        runs[nruns++] = {static_cast<std::uint16_t>(skip), static_cast<std::uint16_t>(kMaxRun)};
      runs[nruns++] = {static_cast<std::uint16_t>(skip), static_cast<std::uint16_t>(len)};
      cursor = run_at + run_len;
      active += static_cast<std::uint64_t>(run_len);
      run_len = 0;
      dense = !sparse_pays(nruns, active, n, P);
    };
    if (valid.tracks_active()) {
      // The runs are the active stretches the mask knows: no pixel is read.
      valid.for_active(r, [&](std::int64_t b, std::int64_t end) {
        run_at = b;
        run_len = end - b;
        flush();
        return !dense;
      });
    } else {
      if (packed) throw std::logic_error("a packed sparse piece needs the activity of its mask");
      valid.for_valid(r, [&](std::int64_t b, std::int64_t end) {
        for (std::int64_t i = b; i < end && !dense; i += 64) {
          std::uint64_t bits = bits_of(p, i, std::min<std::int64_t>(64, end - i));
          while (bits) {
            const int at = std::countr_zero(bits), len = std::countr_one(bits >> at);
            if (run_len > 0 && run_at + run_len == i + at) {
              run_len += len;  // continues across a word or valid-range boundary
            } else {
              flush();
              run_at = i + at;
              run_len = len;
            }
            if (at + len >= 64) break;
            bits &= ~std::uint64_t{0} << (at + len);
          }
        }
        return !dense;
      });
    }
    if (!dense) flush();
    if (!dense && sparse_pays(nruns, active, n, P)) {
      h = PieceHeader{n, active, nruns, 0};
      if (in_place && !narrow) return h;  // the reader takes the runs where they lie
      // Pass 2: compact the active pixels to the start of the piece, in wire format: from the
      // working planes, or within the wire planes when packed (each run moves towards the start).
      std::int64_t pos = r.begin, k = 0;
      for (std::uint64_t i = 0; i < nruns; ++i) {
        pos += runs[i].skip;
        const std::int64_t m = runs[i].count;
        std::byte* cd = cbase ? cbase + static_cast<std::size_t>(k) * cb : nullptr;
        std::byte* dd = dbase ? dbase + static_cast<std::size_t>(k) * db : nullptr;
        if (packed) {
          const auto off = static_cast<std::size_t>(pos - r.begin),
                     len = static_cast<std::size_t>(m);
          if (cd) std::memmove(cd, cbase + off * cb, len * cb);
          if (dd) std::memmove(dd, dbase + off * db, len * db);
        } else {
          pack(w, p, pos, cd, dd, m);
        }
        pos += m;
        k += m;
      }
      return h;
    }
  }
  if (packed) {
    // Only the stale pixels are not in the wire planes yet: written there empty.
    valid.for_stale(r, [&](std::int64_t b, std::int64_t end) {
      pack_empty(w, cbase ? cbase + static_cast<std::size_t>(b - r.begin) * cb : nullptr,
                 dbase ? dbase + static_cast<std::size_t>(b - r.begin) * db : nullptr, end - b);
    });
    valid.set(r.begin, r.end);
    return h;
  }
  valid.make_valid(w, p, r);
  if (narrow) pack(w, p, r.begin, cbase, dbase, r.size());
  return h;
}

PieceView piece_at(const WireFormat& w, const PieceHeader& h, const Planes& p, Range r,
                   const RunWord* runs, bool in_place) {
  PieceView v;
  v.h = h;
  v.runs = runs;
  if (w.identity()) {
    v.in_place = in_place;
    v.tiles = p.tiles;
    if (w.has_color)
      v.color = p.color + static_cast<std::size_t>(r.begin) * bytes_per_pixel(w.work);
    if (w.has_depth) v.depth = reinterpret_cast<const std::byte*>(p.depth + r.begin);
  } else {
    const WireSlots home = wire_slots(w, p, r.begin);
    v.color = home.color;
    v.depth = home.depth;
  }
  return v;
}

// --- blend ------------------------------------------------------------------------------------

namespace {

// Loads m (at most kChunk) unread own pixels (OwnCheck) from `own` into `to` as load_active loads
// them: through the wire's colour format when it is narrower (rounded once, widened exactly), -0
// made +0, their activity in frag (m bits), non-finite colour noted as the load notes it (an rgba8
// wire by its checked conversion of the input, a float wire in the wire's precision). Returns how
// many are active.
std::int64_t load_unread(const WireFormat& w, const std::byte* own, std::byte* to, std::int64_t m,
                         std::uint64_t* frag, bool& nonfinite) {
  if (w.color == w.work) {
    std::memcpy(to, own, static_cast<std::size_t>(m) * sizeof(Rgba32f));
  } else {
    alignas(16) std::byte narrow[kChunk * sizeof(Rgba16f)];
    if (w.color == ColorFormat::rgba8) {
      if (floats_to_unorm8_checked(own, narrow, m)) nonfinite = true;
    } else {
      convert_colors(w.work, own, w.color, narrow, m);
    }
    convert_colors(w.color, narrow, w.work, to, m);
  }
  ColourScan scan;
  const std::int64_t active = colour_codes(w.work, to, frag, m, scan);
  if (scan.nonfinite && w.color != ColorFormat::rgba8) nonfinite = true;
  if (scan.negative_zero) {
    std::uint8_t on[kChunk];
    canonicalise_colors(w.work, to, m, on);
  }
  return active;
}

}  // namespace

void ValidMask::settle_checking(const WireFormat& w, const Lender& from, const Planes& p, Range r,
                                OwnCheck& check) {
  if (!lent_any_) return;
  constexpr std::size_t bpp = sizeof(Rgba32f);
  std::int64_t active = 0;
  bool nonfinite = false;
  for_stretches(lent_, r, [&](std::int64_t b, std::int64_t e) {
    for (std::int64_t i = b; i < e;) {  // row by row: contiguous in the input
      const std::int64_t end = std::min(e, from.row_end(i));
      for (std::int64_t j = i; j < end; j += kChunk) {
        const std::int64_t m = std::min(kChunk, end - j);
        std::uint64_t frag[kChunk / 64];
        active += load_unread(w, from.planes.color + static_cast<std::size_t>(from.at(j)) * bpp,
                              p.color + static_cast<std::size_t>(j) * bpp, m, frag, nonfinite);
        add_active(j, frag, m);
      }
      i = end;
    }
    clear_range(lent_, b, e, concurrent_);
  });
  check.active.fetch_add(active, std::memory_order_relaxed);
  if (nonfinite) check.failed.store(true, std::memory_order_relaxed);
}

// Calls f(planes, index, b, e) for the accumulator's valid pixels [b0, e0), in order: borrowed
// stretches where `from` says the input holds them (row by row, contiguous there), the others in
// acc at their own index.
template <class F>
void for_own_pixels(const ValidMask& valid, const Lender* from, const Planes& acc, std::int64_t b0,
                    std::int64_t e0, F&& f) {
  if (!from) return f(acc, b0, b0, e0);
  for (std::int64_t j = b0; j < e0;) {
    const std::int64_t b = valid.find_borrowed(j, e0, true);
    if (b > j) f(acc, j, j, b);
    if (b == e0) break;
    const std::int64_t nb = valid.find_borrowed(b, std::min(e0, from->row_end(b)), false);
    f(from->planes, from->at(b), b, nb);
    j = nb;
  }
}

// blend_wire of n incoming pixels onto unread own pixels at `own`, each chunk loaded as the load
// would (load_unread) into a buffer in cache and blended from there. Returns how many of them are
// active; notes non-finite colour.
std::int64_t blend_own_loaded(const WireFormat& w, const PieceView& in, std::int64_t k,
                              const std::byte* own, const Planes& acc, std::int64_t at,
                              std::int64_t n, bool incoming_front, bool to_wire, bool& nonfinite) {
  std::int64_t active = 0;
  for (std::int64_t j = 0; j < n; j += kChunk) {
    const std::int64_t m = std::min(kChunk, n - j);
    alignas(16) std::byte loaded[kChunk * sizeof(Rgba32f)];
    std::uint64_t frag[kChunk / 64];
    active += load_unread(w, own + static_cast<std::size_t>(j) * sizeof(Rgba32f), loaded, m, frag,
                          nonfinite);
    blend_wire(w, in, k + j, Planes{loaded, nullptr}, 0, acc, at + j, m, incoming_front, to_wire);
  }
  return active;
}

// blend_wire of n incoming pixels onto own pixels borrowed from the input, which the load left
// unchecked: looked at as they are blended (OwnCheck).
void blend_own_checked(const WireFormat& w, const PieceView& in, std::int64_t k, const Planes& from,
                       std::int64_t from_at, const Planes& acc, std::int64_t at, std::int64_t n,
                       bool incoming_front, bool to_wire, OwnCheck& check) {
  constexpr std::size_t bpp = sizeof(Rgba32f);
  const std::byte* own = from.color + static_cast<std::size_t>(from_at) * bpp;
  if (!w.identity()) {  // a narrower wire: loaded through its format, in cache
    bool nonfinite = false;
    const std::int64_t active =
        blend_own_loaded(w, in, k, own, acc, at, n, incoming_front, to_wire, nonfinite);
    check.active.fetch_add(active, std::memory_order_relaxed);
    if (nonfinite) check.failed.store(true, std::memory_order_relaxed);
    return;
  }
  ColourScan scan;
  const std::int64_t active =
      over_own_rgba32f(reinterpret_cast<const float*>(own),
                       reinterpret_cast<const float*>(in.color + static_cast<std::size_t>(k) * bpp),
                       reinterpret_cast<float*>(acc.color + static_cast<std::size_t>(at) * bpp), n,
                       !incoming_front, scan);
  check.active.fetch_add(active, std::memory_order_relaxed);
  if (scan.nonfinite) check.failed.store(true, std::memory_order_relaxed);
  if (scan.negative_zero) {
    // Loading stores -0 as +0, which over can tell apart (a -0 in front of a +0 behind an alpha
    // above 1): the stretch is blended again from its pixels loaded as loading would (what that
    // finds was counted above).
    bool found = false;
    blend_own_loaded(w, in, k, own, acc, at, n, incoming_front, false, found);
  }
}

std::int64_t blend_piece(const WireFormat& w, const PieceView& in, const Planes& acc,
                         ValidMask& valid, Range r, bool incoming_front, const Lender* from,
                         std::optional<Range> keep, OwnCheck* check) {
  if (!from || !valid.lends()) from = nullptr;
  if (!from) check = nullptr;
  // Calls f(b, e, to_wire) for the parts of [b, e) inside keep (to_wire false) and outside it.
  const bool packing = keep && !w.identity();
  auto parts = [&](std::int64_t b, std::int64_t e, auto&& f) {
    if (!packing) return f(b, e, false);
    const std::int64_t kb = std::clamp(keep->begin, b, e), ke = std::clamp(keep->end, b, e);
    if (b < kb) f(b, kb, true);
    if (kb < ke) f(kb, ke, false);
    if (ke < e) f(ke, e, true);
  };
  // Pixels of [b, e) that no incoming pixel reaches: borrowed ones settled, and outside keep the
  // valid ones narrowed from the accumulator into the wire planes.
  auto untouched = [&](std::int64_t b, std::int64_t e) {
    if (check)
      valid.settle_checking(w, *from, acc, {b, e}, *check);
    else if (from)
      valid.settle(w, *from, acc, {b, e});
    parts(b, e, [&](std::int64_t pb, std::int64_t pe, bool to_wire) {
      if (!to_wire) return;
      valid.for_valid({pb, pe}, [&](std::int64_t vb, std::int64_t ve) {
        const WireSlots to = wire_slots(w, acc, vb);
        pack(w, acc, vb, to.color, to.depth, ve - vb);
      });
    });
  };
  if (in.h.carried() == 0) {
    untouched(r.begin, r.end);
    return 0;
  }
  // Blending onto an empty pixel gives the incoming pixel, bit for bit, in z and depth mode (a
  // selection) and in over mode when the wire does not narrow colour (0 + c * 1 is c for every c
  // a working image holds: loads canonicalise -0, and over never makes one). There the incoming
  // pixels are placed into stale stretches of the accumulator instead of clearing and blending.
  const bool place = w.mode != Mode::over || w.color == w.work;
  // Valid pixels [i, e) of the accumulator, incoming wire pixels from kk on: borrowed stretches
  // are read from the input, the others from the accumulator itself.
  auto blend_valid = [&](std::int64_t kk, std::int64_t i, std::int64_t e, bool to_wire) {
    for_own_pixels(valid, from, acc, i, e,
                   [&](const Planes& src, std::int64_t s, std::int64_t b, std::int64_t nb) {
                     if (check && src.color != acc.color)  // borrowed
                       blend_own_checked(w, in, kk + (b - i), src, s, acc, b, nb - b,
                                         incoming_front, to_wire, *check);
                     else
                       blend_wire(w, in, kk + (b - i), src, s, acc, b, nb - b, incoming_front,
                                  to_wire);
                   });
  };
  std::int64_t blended = 0;
  walk(
      in, r,
      [&](std::int64_t pos, std::int64_t len, std::int64_t k) {
        const std::int64_t end = pos + len;
        parts(pos, end, [&](std::int64_t b, std::int64_t e, bool to_wire) {
          const std::int64_t kb = k + (b - pos);
          if (!place) {
            valid.make_valid(w, acc, {b, e});
            blend_valid(kb, b, e, to_wire);
            return;
          }
          for (std::int64_t i = b; i < e;) {
            const std::int64_t stale = valid.find(i, e, false);
            if (stale > i) blend_valid(kb + (i - b), i, stale, to_wire);
            if (stale == e) break;
            const std::int64_t next = valid.find(stale, e, true);
            place_wire(w, in, kb + (stale - b), acc, stale, next - stale, to_wire);
            i = next;
          }
        });
        // The run is valid now (set_active marks it so), and active: every pixel of a run of a
        // sparse piece (an active pixel in front of or behind anything is active), and, not read
        // back, every pixel of a dense piece (a piece sent dense is mostly active or noise, which
        // travels dense again; an empty pixel taken for active only travels, blending it changes
        // nothing).
        valid.set_active(pos, end);
        blended += len;
      },
      [&](std::int64_t pos, std::int64_t len) { untouched(pos, pos + len); });
  return blended;
}

BlendOut blend_piece_out(const WireFormat& w, const PieceView& in, const Planes& acc,
                         const ValidMask& valid, Range r, bool incoming_front, const Lender* from,
                         const Planes& out, std::int64_t width,
                         const std::vector<std::int64_t>& rows) {
  if (!w.identity()) throw std::logic_error("blend_piece_out needs the identity wire format");
  if (!from || !valid.lends()) from = nullptr;
  const std::size_t bpp = bytes_per_pixel(w.work);
  // Calls f(b, e, to) for the parts of [b, e) within one output row (all of it without a row
  // map), `to` the output planes at working pixel b.
  auto mapped = [&](std::int64_t b, std::int64_t e, auto&& f) {
    auto at = [&](std::int64_t i) {
      const auto o = static_cast<std::size_t>(
          rows.empty() ? i : rows[static_cast<std::size_t>(i / width)] * width + i % width);
      return Planes{out.color ? out.color + o * bpp : nullptr, out.depth ? out.depth + o : nullptr};
    };
    if (rows.empty()) return f(b, e, at(b));
    for (std::int64_t i = b; i < e;) {
      const std::int64_t end = std::min(e, (i / width + 1) * width);
      f(i, end, at(i));
      i = end;
    }
  };
  // Calls f(src, s, to, at, n) for this rank's valid pixels [b, e) in pieces of n contiguous both
  // where they lie (src at index s) and in the output (to, at working pixel at).
  auto own_to_out = [&](std::int64_t b, std::int64_t e, auto&& f) {
    for_own_pixels(valid, from, acc, b, e,
                   [&](const Planes& src, std::int64_t s, std::int64_t ob, std::int64_t oe) {
                     mapped(ob, oe, [&](std::int64_t mb, std::int64_t me, const Planes& to) {
                       f(src, s + (mb - ob), to, mb, me - mb);
                     });
                   });
  };
  BlendOut st;
  walk(
      in, r,
      [&](std::int64_t pos, std::int64_t len, std::int64_t k) {
        // Incoming pixels: blended onto this rank's, or placed where it has none (the same bits
        // with the identity wire, see blend_piece).
        const Range x{pos, pos + len};
        valid.for_valid(x, [&](std::int64_t b, std::int64_t e) {
          own_to_out(b, e,
                     [&](const Planes& src, std::int64_t s, const Planes& to, std::int64_t at,
                         std::int64_t n) {
                       blend_wire(w, in, k + (at - pos), src, s, to, 0, n, incoming_front, false);
                     });
        });
        valid.for_stale(x, [&](std::int64_t b, std::int64_t e) {
          mapped(b, e, [&](std::int64_t mb, std::int64_t me, const Planes& to) {
            place_wire(w, in, k + (mb - pos), to, 0, me - mb, false);
          });
        });
        st.blended += len;
        st.carried += len;
      },
      [&](std::int64_t pos, std::int64_t len) {
        // No incoming pixel: this rank's pixels carried over, empty ones written empty.
        const Range x{pos, pos + len};
        valid.for_valid(x, [&](std::int64_t b, std::int64_t e) {
          own_to_out(b, e,
                     [&](const Planes& src, std::int64_t s, const Planes& to, std::int64_t,
                         std::int64_t n) {
                       const auto m = static_cast<std::size_t>(n), at = static_cast<std::size_t>(s);
                       if (w.has_color && to.color)
                         std::memcpy(to.color, src.color + at * bpp, m * bpp);
                       if (w.has_depth && to.depth)
                         std::memcpy(to.depth, src.depth + at, m * sizeof(float));
                     });
          st.carried += e - b;
        });
        valid.for_stale(x, [&](std::int64_t b, std::int64_t e) {
          mapped(b, e, [&](std::int64_t mb, std::int64_t me, const Planes& to) {
            clear_pixels(w, to, 0, me - mb);
          });
        });
      });
  return st;
}

// --- decode to an output image -------------------------------------------------------------------

void decode_piece(const WireFormat& w, const DepthCodec& codec, const PieceView& in, Range r,
                  const ImageView& out, const std::vector<std::int64_t>& rows, bool with_depth) {
  const ColorFormat of = out.desc().color;
  const std::size_t obpp = bytes_per_pixel(of);
  const std::int64_t width = out.desc().width;
  const bool colour = w.has_color && w.mode != Mode::depth;
  const bool depth_out = out.depth() != nullptr;
  const bool real_depth = with_depth && w.has_depth && w.mode != Mode::over;
  // Visits the output positions of working stretch [pos, pos + len): f(out_index, n, offset).
  auto mapped = [&](std::int64_t pos, std::int64_t len, auto&& f) {
    if (rows.empty()) {
      f(pos, len, std::int64_t{0});
      return;
    }
    for (std::int64_t off = 0; off < len;) {
      const std::int64_t at = pos + off, row = at / width, col = at % width;
      const std::int64_t m = std::min(len - off, width - col);
      f(rows[static_cast<std::size_t>(row)] * width + col, m, off);
      off += m;
    }
  };
  auto empty = [&](std::int64_t o, std::int64_t m) {
    if (out.color())
      std::memset(out.color() + static_cast<std::size_t>(o) * obpp, 0,
                  static_cast<std::size_t>(m) * obpp);
    if (depth_out) std::fill_n(out.depth() + o, m, kEmptyDepth);
  };
  // Pieces in the working format (the common case) are copied or converted run by run; every
  // other format is unpacked chunk by chunk. Either way each run of the piece (each row piece of
  // it, where rows are interleaved) goes straight into the output.
  const bool as_stored = w.identity() && !codec.quantised() && w.mode != Mode::depth;
  const std::size_t bpp = bytes_per_pixel(w.work);
  auto stored = [&](std::int64_t k0, std::int64_t o, std::int64_t cnt) {
    const auto k = static_cast<std::size_t>(k0);
    if (out.color())
      convert_colors(w.work, in.color + k * bpp, of,
                     out.color() + static_cast<std::size_t>(o) * obpp, cnt);
    if (!depth_out) return;
    if (real_depth)
      std::memcpy(out.depth() + o, in.depth + k * sizeof(float),
                  static_cast<std::size_t>(cnt) * sizeof(float));
    else
      std::fill_n(out.depth() + o, cnt, kEmptyDepth);
  };
  auto unpacked = [&](std::int64_t k0, std::int64_t o0, std::int64_t cnt) {
    for (std::int64_t j = 0; j < cnt; j += kChunk) {
      const std::int64_t m = std::min(kChunk, cnt - j), o = o0 + j;
      std::byte* oc = out.color() ? out.color() + static_cast<std::size_t>(o) * obpp : nullptr;
      float* oz = depth_out ? out.depth() + o : nullptr;
      unpack(w, in, k0 + j, m, of, colour ? oc : nullptr, real_depth ? oz : nullptr);
      if (oc && !colour) std::memset(oc, 0, static_cast<std::size_t>(m) * obpp);
      if (!oz) continue;
      if (!real_depth)
        std::fill_n(oz, m, kEmptyDepth);
      else
        codec.decode(oz, m);
    }
  };
  walk(
      in, r,
      [&](std::int64_t pos, std::int64_t len, std::int64_t k0) {
        mapped(pos, len, [&](std::int64_t o, std::int64_t cnt, std::int64_t off) {
          if (as_stored)
            stored(k0 + off, o, cnt);
          else
            unpacked(k0 + off, o, cnt);
        });
      },
      [&](std::int64_t pos, std::int64_t len) {
        mapped(pos, len, [&](std::int64_t o, std::int64_t cnt, std::int64_t) { empty(o, cnt); });
      });
}

std::int64_t decode_own(const WireFormat& w, const DepthCodec& codec, const Planes& p,
                        const ValidMask& valid, Range r, const ImageView& out,
                        const std::vector<std::int64_t>& rows, bool with_depth) {
  // Stale pixels: a sparse piece without runs decodes as empty pixels over its range.
  auto empty = [&](std::int64_t b, std::int64_t e) {
    if (e <= b) return;
    PieceView none;
    none.h = PieceHeader{static_cast<std::uint64_t>(e - b), 0, 0, 0};
    decode_piece(w, codec, none, Range{b, e}, out, rows, with_depth);
  };
  // Valid pixels: in place when they travel as stored, else packed block by block.
  constexpr std::int64_t kBlock = 4 * kChunk;
  alignas(64) std::byte ctmp[kBlock * sizeof(Rgba32f)];
  alignas(64) std::byte ztmp[kBlock * sizeof(float)];
  auto data = [&](std::int64_t b, std::int64_t e) {
    if (w.identity()) {
      const Range x{b, e};
      decode_piece(w, codec, piece_at(w, PieceHeader::dense_of(e - b), p, x, nullptr), x, out, rows,
                   with_depth);
      return;
    }
    PieceView v;
    for (std::int64_t k = b; k < e; k += kBlock) {
      const std::int64_t m = std::min(kBlock, e - k);
      pack(w, p, k, w.has_color ? ctmp : nullptr, w.has_depth ? ztmp : nullptr, m);
      v.h = PieceHeader::dense_of(m);
      v.color = w.has_color ? ctmp : nullptr;
      v.depth = w.has_depth ? ztmp : nullptr;
      decode_piece(w, codec, v, Range{k, k + m}, out, rows, with_depth);
    }
  };
  std::int64_t pos = r.begin, carried = 0;
  valid.for_valid(r, [&](std::int64_t b, std::int64_t e) {
    empty(pos, b);
    data(b, e);
    carried += e - b;
    pos = e;
  });
  empty(pos, r.end);
  return carried;
}

std::vector<std::int64_t> interleaved_rows(std::int64_t height, int parts, std::int64_t block) {
  std::vector<std::int64_t> rows;
  rows.reserve(static_cast<std::size_t>(height));
  const std::int64_t k = std::max(parts, 1), b = std::max<std::int64_t>(block, 1);
  for (std::int64_t c = 0; c < k; ++c)
    for (std::int64_t y0 = c * b; y0 < height; y0 += k * b)
      for (std::int64_t y = y0; y < std::min(height, y0 + b); ++y) rows.push_back(y);
  return rows;
}

std::int64_t interleave_block(std::int64_t width, std::int64_t height, int parts) {
  const std::int64_t want = (kInterleaveBlockPixels + width - 1) / std::max<std::int64_t>(width, 1);
  const std::int64_t most = height / (kInterleaveBlocks * std::max(parts, 1));
  return std::max<std::int64_t>(1, std::min(want, most));
}

}  // namespace numacomp
