// The fuzz input read as a stream of big-endian numbers: take(k) consumes the next k bytes (zeros
// once the input is used up), so every input of any length decodes to something.
#pragma once

#include <cstddef>
#include <cstdint>

struct FuzzBytes {
  const std::uint8_t* p;
  std::size_t n;
  std::uint64_t take(int bytes) {
    std::uint64_t v = 0;
    for (int i = 0; i < bytes; ++i) {
      v = v << 8;
      if (n) {
        v |= *p++;
        --n;
      }
    }
    return v;
  }
};
