// The valid region of a partial image: the rectangle its geometry covers. A sort-last renderer
// knows it for free (the screen-space bounds of its data); pixels outside it are empty and the
// compositor neither reads, sends nor blends them (docs/SPARSE.md).
#pragma once

#include <algorithm>
#include <cstdint>
#include <string>

namespace numacomp {

struct Rect {
  std::int64_t x = 0, y = 0;  // top-left corner; rows count from the top, like images
  std::int64_t w = 0, h = 0;  // zero width or height: nothing is valid

  static Rect full(std::int64_t width, std::int64_t height) { return {0, 0, width, height}; }
  bool empty() const { return w <= 0 || h <= 0; }
  std::int64_t pixels() const { return empty() ? 0 : w * h; }
  bool inside(std::int64_t width, std::int64_t height) const {
    return x >= 0 && y >= 0 && w >= 0 && h >= 0 && x + w <= width && y + h <= height;
  }
  // Smallest rectangle holding both (an empty operand contributes nothing).
  Rect hull(const Rect& o) const {
    if (empty()) return o;
    if (o.empty()) return *this;
    const std::int64_t x0 = std::min(x, o.x), y0 = std::min(y, o.y);
    return {x0, y0, std::max(x + w, o.x + o.w) - x0, std::max(y + h, o.y + o.h) - y0};
  }
  bool operator==(const Rect&) const = default;
  std::string to_string() const {
    return std::to_string(w) + "x" + std::to_string(h) + "+" + std::to_string(x) + "+" +
           std::to_string(y);
  }
};

}  // namespace numacomp
