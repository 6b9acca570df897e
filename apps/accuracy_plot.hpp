// The picture of `numacomp bench --accuracy`: error against time, one marker per variant, a log
// error axis and a small legend, drawn into an rgba8 image (written as PNG through libpng by
// runtime/image_io). Text uses a 5x7 bitmap font embedded here, so the plot needs no font files.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "runtime/image.hpp"

namespace numacomp::apps {

struct PlotPoint {
  std::string label;  // legend text, e.g. "volume rgba8"
  double x = 0;       // time, ms (linear axis from 0)
  double y = 0;       // error (log axis); 0 (exact) is drawn on the axis floor, hollow
  int color = 0;      // palette index: one per precision (and wire format)
  int shape = 0;      // 0 square, 1 circle, 2 triangle, 3 diamond: one per scene
};

struct PlotText {
  std::string title, x_label, y_label, note;  // note: one line under the legend
};

// Draws the plot; width and height in pixels (at least 320x200).
Image draw_error_plot(const std::vector<PlotPoint>& points, const PlotText& text,
                      std::int64_t width = 960, std::int64_t height = 600);

// Pixel colour of palette index i (the same colours the markers use), opaque.
Rgba8 plot_palette(int i);

// Draws `s` with the embedded font, top-left corner at (x, y), each font pixel `scale` pixels.
// Characters without a glyph draw as a box. Returns the x just past the text.
std::int64_t draw_text(const ImageView& img, std::int64_t x, std::int64_t y, const std::string& s,
                       Rgba8 color, int scale = 1);

}  // namespace numacomp::apps
