// The bulk half conversions (runtime/half.hpp) against Imath::half, one value at a time: every one
// of the 65536 half bit patterns to float, and every one of the 2^32 float bit patterns to half,
// NaNs included, payload and all. On a CPU with F16C this checks the hardware path against Imath's
// software one, elsewhere the fallback against itself.
#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cstdint>
#include <cstring>
#include <vector>

#include "runtime/half.hpp"

namespace numacomp {
namespace {

TEST(Half, EveryHalfWidensLikeImath) {
  std::vector<std::uint16_t> h(65536);
  for (std::size_t i = 0; i < h.size(); ++i) h[i] = static_cast<std::uint16_t>(i);
  std::vector<float> f(h.size());
  halves_to_floats(h.data(), f.data(), h.size());
  int bad = 0;
  for (std::size_t i = 0; i < h.size() && bad < 10; ++i) {
    const std::uint32_t got = std::bit_cast<std::uint32_t>(f[i]),
                        want = std::bit_cast<std::uint32_t>(half_to_float(h[i]));
    if (got != want) {
      ++bad;
      ADD_FAILURE() << "half 0x" << std::hex << i << ": got 0x" << got << ", Imath 0x" << want;
    }
  }
  RecordProperty("f16c", half_hardware() ? "yes" : "no");
}

TEST(Half, EveryFloatNarrowsLikeImath) {
  // In blocks, with an odd block size so the vector loop's tail is exercised too.
  constexpr std::size_t kBlock = (1 << 16) + 5;
  std::vector<float> f(kBlock);
  std::vector<std::uint16_t> h(kBlock);
  int bad = 0;
  for (std::uint64_t start = 0; start < (std::uint64_t{1} << 32) && bad < 10; start += kBlock) {
    const std::size_t n =
        static_cast<std::size_t>(std::min<std::uint64_t>(kBlock, (std::uint64_t{1} << 32) - start));
    for (std::size_t i = 0; i < n; ++i)
      f[i] = std::bit_cast<float>(static_cast<std::uint32_t>(start + i));
    floats_to_halves(f.data(), h.data(), n);
    for (std::size_t i = 0; i < n; ++i) {
      const std::uint16_t want = float_to_half(f[i]);
      if (h[i] != want && bad++ < 10)
        ADD_FAILURE() << "float bits 0x" << std::hex << (start + i) << ": got half 0x" << h[i]
                      << ", Imath 0x" << want;
    }
  }
}

}  // namespace
}  // namespace numacomp
