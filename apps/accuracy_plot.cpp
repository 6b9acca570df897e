#include "apps/accuracy_plot.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "runtime/error.hpp"

namespace numacomp::apps {

namespace {

// A 5x7 font: 7 rows per glyph, the low 5 bits of each row, bit 4 the leftmost pixel.
struct Glyph {
  char c;
  std::uint8_t rows[7];
};
constexpr Glyph kFont[] = {
    {' ', {0, 0, 0, 0, 0, 0, 0}},
    {'0', {0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E}},
    {'1', {0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E}},
    {'2', {0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F}},
    {'3', {0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E}},
    {'4', {0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02}},
    {'5', {0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E}},
    {'6', {0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E}},
    {'7', {0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08}},
    {'8', {0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E}},
    {'9', {0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C}},
    {'A', {0x0E, 0x11, 0x11, 0x11, 0x1F, 0x11, 0x11}},
    {'B', {0x1E, 0x11, 0x11, 0x1E, 0x11, 0x11, 0x1E}},
    {'C', {0x0E, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0E}},
    {'D', {0x1C, 0x12, 0x11, 0x11, 0x11, 0x12, 0x1C}},
    {'E', {0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x1F}},
    {'F', {0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x10}},
    {'G', {0x0E, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0F}},
    {'H', {0x11, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11}},
    {'I', {0x0E, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E}},
    {'J', {0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C}},
    {'K', {0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11}},
    {'L', {0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F}},
    {'M', {0x11, 0x1B, 0x15, 0x15, 0x11, 0x11, 0x11}},
    {'N', {0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11}},
    {'O', {0x0E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E}},
    {'P', {0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10, 0x10}},
    {'Q', {0x0E, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0D}},
    {'R', {0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11}},
    {'S', {0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E}},
    {'T', {0x1F, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04}},
    {'U', {0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E}},
    {'V', {0x11, 0x11, 0x11, 0x11, 0x11, 0x0A, 0x04}},
    {'W', {0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0A}},
    {'X', {0x11, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x11}},
    {'Y', {0x11, 0x11, 0x11, 0x0A, 0x04, 0x04, 0x04}},
    {'Z', {0x1F, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1F}},
    {'a', {0x00, 0x00, 0x0E, 0x01, 0x0F, 0x11, 0x0F}},
    {'b', {0x10, 0x10, 0x16, 0x19, 0x11, 0x11, 0x1E}},
    {'c', {0x00, 0x00, 0x0E, 0x10, 0x10, 0x11, 0x0E}},
    {'d', {0x01, 0x01, 0x0D, 0x13, 0x11, 0x11, 0x0F}},
    {'e', {0x00, 0x00, 0x0E, 0x11, 0x1F, 0x10, 0x0E}},
    {'f', {0x06, 0x09, 0x08, 0x1C, 0x08, 0x08, 0x08}},
    {'g', {0x00, 0x00, 0x0F, 0x11, 0x0F, 0x01, 0x0E}},
    {'h', {0x10, 0x10, 0x16, 0x19, 0x11, 0x11, 0x11}},
    {'i', {0x04, 0x00, 0x0C, 0x04, 0x04, 0x04, 0x0E}},
    {'j', {0x02, 0x00, 0x06, 0x02, 0x02, 0x12, 0x0C}},
    {'k', {0x10, 0x10, 0x12, 0x14, 0x18, 0x14, 0x12}},
    {'l', {0x0C, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E}},
    {'m', {0x00, 0x00, 0x1A, 0x15, 0x15, 0x11, 0x11}},
    {'n', {0x00, 0x00, 0x16, 0x19, 0x11, 0x11, 0x11}},
    {'o', {0x00, 0x00, 0x0E, 0x11, 0x11, 0x11, 0x0E}},
    {'p', {0x00, 0x00, 0x1E, 0x11, 0x1E, 0x10, 0x10}},
    {'q', {0x00, 0x00, 0x0D, 0x13, 0x0F, 0x01, 0x01}},
    {'r', {0x00, 0x00, 0x16, 0x19, 0x10, 0x10, 0x10}},
    {'s', {0x00, 0x00, 0x0E, 0x10, 0x0E, 0x01, 0x1E}},
    {'t', {0x08, 0x08, 0x1C, 0x08, 0x08, 0x09, 0x06}},
    {'u', {0x00, 0x00, 0x11, 0x11, 0x11, 0x13, 0x0D}},
    {'v', {0x00, 0x00, 0x11, 0x11, 0x11, 0x0A, 0x04}},
    {'w', {0x00, 0x00, 0x11, 0x11, 0x15, 0x15, 0x0A}},
    {'x', {0x00, 0x00, 0x11, 0x0A, 0x04, 0x0A, 0x11}},
    {'y', {0x00, 0x00, 0x11, 0x11, 0x0F, 0x01, 0x0E}},
    {'z', {0x00, 0x00, 0x1F, 0x02, 0x04, 0x08, 0x1F}},
    {'.', {0x00, 0x00, 0x00, 0x00, 0x00, 0x0C, 0x0C}},
    {',', {0x00, 0x00, 0x00, 0x00, 0x0C, 0x04, 0x08}},
    {'-', {0x00, 0x00, 0x00, 0x1F, 0x00, 0x00, 0x00}},
    {'+', {0x00, 0x04, 0x04, 0x1F, 0x04, 0x04, 0x00}},
    {':', {0x00, 0x0C, 0x0C, 0x00, 0x0C, 0x0C, 0x00}},
    {'/', {0x00, 0x01, 0x02, 0x04, 0x08, 0x10, 0x00}},
    {'(', {0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02}},
    {')', {0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08}},
    {'[', {0x0E, 0x08, 0x08, 0x08, 0x08, 0x08, 0x0E}},
    {']', {0x0E, 0x02, 0x02, 0x02, 0x02, 0x02, 0x0E}},
    {'=', {0x00, 0x00, 0x1F, 0x00, 0x1F, 0x00, 0x00}},
    {'%', {0x18, 0x19, 0x02, 0x04, 0x08, 0x13, 0x03}},
    {'_', {0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x1F}},
    {'*', {0x00, 0x04, 0x15, 0x0E, 0x15, 0x04, 0x00}},
    {'|', {0x04, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04}},
    {'<', {0x02, 0x04, 0x08, 0x10, 0x08, 0x04, 0x02}},
    {'>', {0x08, 0x04, 0x02, 0x01, 0x02, 0x04, 0x08}},
    {'\'', {0x04, 0x04, 0x08, 0x00, 0x00, 0x00, 0x00}},
};
constexpr std::uint8_t kBox[7] = {0x1F, 0x11, 0x11, 0x11, 0x11, 0x11, 0x1F};

const std::uint8_t* glyph(char c) {
  for (const Glyph& g : kFont)
    if (g.c == c) return g.rows;
  return kBox;
}

constexpr Rgba8 kWhite{255, 255, 255, 255}, kBlack{0, 0, 0, 255}, kGrid{225, 225, 225, 255},
    kAxis{90, 90, 90, 255};

class Canvas {
 public:
  explicit Canvas(const ImageView& v) : v_(v), w_(v.desc().width), h_(v.desc().height) {}
  void set(std::int64_t x, std::int64_t y, Rgba8 c) const {
    if (x >= 0 && y >= 0 && x < w_ && y < h_) v_.pixels<Rgba8>()[y * w_ + x] = c;
  }
  void fill(std::int64_t x0, std::int64_t y0, std::int64_t x1, std::int64_t y1, Rgba8 c) const {
    for (std::int64_t y = y0; y <= y1; ++y)
      for (std::int64_t x = x0; x <= x1; ++x) set(x, y, c);
  }
  void line(std::int64_t x0, std::int64_t y0, std::int64_t x1, std::int64_t y1, Rgba8 c) const {
    // Bresenham, all octants.
    const std::int64_t dx = std::abs(x1 - x0), dy = -std::abs(y1 - y0);
    const std::int64_t sx = x0 < x1 ? 1 : -1, sy = y0 < y1 ? 1 : -1;
    std::int64_t err = dx + dy;
    for (;;) {
      set(x0, y0, c);
      if (x0 == x1 && y0 == y1) return;
      const std::int64_t e2 = 2 * err;
      if (e2 >= dy) err += dy, x0 += sx;
      if (e2 <= dx) err += dx, y0 += sy;
    }
  }
  // A marker of radius r centred at (x, y): filled, or a 2-pixel outline when hollow.
  void marker(std::int64_t x, std::int64_t y, int shape, bool hollow, Rgba8 c) const {
    const int r = 5;
    for (int dy = -r; dy <= r; ++dy)
      for (int dx = -r; dx <= r; ++dx) {
        if (inside(shape, dx, dy, r) && !(hollow && inside(shape, dx, dy, r - 2)))
          set(x + dx, y + dy, c);
      }
  }

 private:
  static bool inside(int shape, int dx, int dy, int r) {
    if (r < 0) return false;
    switch (shape % 4) {
      case 0:  // square
        return std::abs(dx) <= r - 1 && std::abs(dy) <= r - 1;
      case 1:  // circle
        return dx * dx + dy * dy <= r * r;
      case 2:  // triangle, apex up: the half width grows linearly from the top row to the bottom
        return dy >= -r && dy <= r && 2 * std::abs(dx) <= (dy + r);
      default:  // diamond
        return std::abs(dx) + std::abs(dy) <= r;
    }
  }
  ImageView v_;
  std::int64_t w_, h_;
};

// A step of 1, 2 or 5 times a power of ten, about span / target.
double nice_step(double span, int target) {
  const double raw = span / target;
  const double p = std::pow(10.0, std::floor(std::log10(raw)));
  const double m = raw / p;
  return (m < 1.5 ? 1 : m < 3.5 ? 2 : m < 7.5 ? 5 : 10) * p;
}

std::string format_tick(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
}

}  // namespace

Rgba8 plot_palette(int i) {
  static const Rgba8 colors[] = {
      {214, 39, 40, 255},   {255, 127, 14, 255},  {31, 119, 180, 255},  {44, 160, 44, 255},
      {148, 103, 189, 255}, {140, 86, 75, 255},   {227, 119, 194, 255}, {23, 190, 207, 255},
      {188, 189, 34, 255},  {127, 127, 127, 255}, {0, 0, 128, 255},     {128, 0, 0, 255},
  };
  constexpr int n = sizeof colors / sizeof colors[0];
  return colors[((i % n) + n) % n];
}

std::int64_t draw_text(const ImageView& img, std::int64_t x, std::int64_t y, const std::string& s,
                       Rgba8 color, int scale) {
  const Canvas cv(img);
  for (char c : s) {
    const std::uint8_t* rows = glyph(c);
    for (int r = 0; r < 7; ++r)
      for (int b = 0; b < 5; ++b)
        if (rows[r] & (0x10 >> b))
          cv.fill(x + b * scale, y + r * scale, x + b * scale + scale - 1,
                  y + r * scale + scale - 1, color);
    x += 6 * scale;
  }
  return x;
}

Image draw_error_plot(const std::vector<PlotPoint>& points, const PlotText& text,
                      std::int64_t width, std::int64_t height) {
  if (width < 320 || height < 200)
    throw Error("draw_error_plot: " + std::to_string(width) + "x" + std::to_string(height) +
                " is too small (at least 320x200)");
  Image img(ImageDesc{width, height, ColorFormat::rgba8, false});
  const ImageView v = img.view();
  const Canvas cv(v);
  cv.fill(0, 0, width - 1, height - 1, kWhite);

  // Legend width from its longest label.
  std::size_t longest = text.note.size() / 2;
  for (const PlotPoint& p : points) longest = std::max(longest, p.label.size());
  const std::int64_t legend_w =
      std::min<std::int64_t>(width / 3, 40 + 6 * static_cast<std::int64_t>(longest));
  const std::int64_t x0 = 70, x1 = width - legend_w - 30, y0 = 56, y1 = height - 56;

  // Axes ranges. x: linear from 0; y: whole decades around the positive values.
  double xmax = 0, ymin = 0, ymax = 0;
  bool any_zero = false;
  for (const PlotPoint& p : points) {
    xmax = std::max(xmax, p.x);
    if (p.y > 0) {
      ymin = ymin == 0 ? p.y : std::min(ymin, p.y);
      ymax = std::max(ymax, p.y);
    } else {
      any_zero = true;
    }
  }
  if (xmax <= 0) xmax = 1;
  const double xstep = nice_step(xmax * 1.05, 5);
  xmax = std::ceil(xmax * 1.05 / xstep) * xstep;
  int lo = ymin > 0 ? static_cast<int>(std::floor(std::log10(ymin))) : -8;
  int hi = ymax > 0 ? static_cast<int>(std::ceil(std::log10(ymax))) : 0;
  if (any_zero) --lo;  // room for the "exact" floor below the smallest non-zero error
  if (hi <= lo) hi = lo + 1;
  auto px = [&](double x) {
    return x0 + static_cast<std::int64_t>(std::lround((x / xmax) * static_cast<double>(x1 - x0)));
  };
  auto py = [&](double y) {
    if (y <= 0) return y1;
    const double t = (std::log10(y) - lo) / (hi - lo);
    return y1 - static_cast<std::int64_t>(std::lround(t * static_cast<double>(y1 - y0)));
  };

  // Grid and tick labels.
  const int decade_skip = std::max(1, (hi - lo + 7) / 8);
  for (int d = lo; d <= hi; ++d) {
    const std::int64_t y = py(std::pow(10.0, d));
    if (d > lo && d < hi) cv.line(x0 + 1, y, x1, y, kGrid);
    cv.line(x0 - 4, y, x0, y, kAxis);
    if ((d - lo) % decade_skip == 0) {
      const std::string lab = (any_zero && d == lo) ? "0" : "1e" + std::to_string(d);
      draw_text(v, x0 - 8 - 6 * static_cast<std::int64_t>(lab.size()), y - 3, lab, kBlack);
    }
    if (d < hi)  // minor ticks at 2..9 times the decade
      for (int m = 2; m <= 9; ++m) {
        const std::int64_t ym = py(m * std::pow(10.0, d));
        cv.line(x0 - 2, ym, x0, ym, kAxis);
      }
  }
  for (double x = 0; x <= xmax * (1 + 1e-9); x += xstep) {
    const std::int64_t X = px(x);
    if (x > 0) cv.line(X, y0, X, y1 - 1, kGrid);
    cv.line(X, y1, X, y1 + 4, kAxis);
    const std::string lab = format_tick(x);
    draw_text(v, X - 3 * static_cast<std::int64_t>(lab.size()), y1 + 8, lab, kBlack);
  }
  cv.line(x0, y0, x0, y1, kAxis);
  cv.line(x0, y1, x1, y1, kAxis);
  cv.line(x0, y0, x1, y0, kAxis);
  cv.line(x1, y0, x1, y1, kAxis);

  // Labels and title.
  draw_text(v, 10, 10, text.title, kBlack, 2);
  draw_text(v, x0, y0 - 14, text.y_label, kBlack);
  draw_text(v, (x0 + x1) / 2 - 3 * static_cast<std::int64_t>(text.x_label.size()), y1 + 24,
            text.x_label, kBlack);
  if (any_zero)
    draw_text(v, x0 + 6, y1 - 12, "hollow markers on the floor: exact (error 0)", kAxis);

  // Markers, then the legend.
  for (const PlotPoint& p : points)
    cv.marker(px(p.x), py(p.y), p.shape, p.y <= 0, plot_palette(p.color));
  std::int64_t ly = y0 + 4;
  const std::int64_t lx = x1 + 20;
  for (const PlotPoint& p : points) {
    cv.marker(lx + 5, ly + 3, p.shape, p.y <= 0, plot_palette(p.color));
    draw_text(v, lx + 16, ly, p.label, kBlack);
    ly += 14;
  }
  if (!text.note.empty()) {
    // Wrap the note to the legend's width.
    const std::size_t per_line =
        static_cast<std::size_t>(std::max<std::int64_t>(8, (width - lx - 4) / 6));
    std::string rest = text.note;
    ly += 8;
    while (!rest.empty()) {
      std::size_t cut = rest.size() <= per_line ? rest.size() : rest.rfind(' ', per_line);
      if (cut == std::string::npos || cut == 0) cut = std::min(per_line, rest.size());
      draw_text(v, lx, ly, rest.substr(0, cut), kAxis);
      rest = rest.substr(std::min(rest.size(), cut + (cut < rest.size() && rest[cut] == ' ')));
      ly += 11;
    }
  }
  return img;
}

}  // namespace numacomp::apps
