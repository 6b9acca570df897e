// Image files. EXR (OpenEXR, optional at build time) for inputs and results, PNG (libpng) for
// pictures a person looks at. Writers produce the whole file or nothing: they write a temporary
// file beside the target and rename it into place.
#pragma once

#include <functional>
#include <string>

#include "runtime/image.hpp"

namespace numacomp {

// Runs write(tmp) for a temporary name beside `path`, then renames it to `path`: readers see the
// whole file or none. On any failure removes the temporary and throws Error naming `path`.
void write_file_atomically(const std::string& path,
                           const std::function<void(const std::string& tmp)>& write);

bool have_exr();  // false when built without OpenEXR; the functions below then throw Error
bool have_png();  // false when built without libpng; write_png then throws Error

struct ExrFile {
  Image image;  // the full display window, rgba32f, depth when the file has Z; empty outside data
  std::int64_t data_x = 0, data_y = 0, data_width = 0, data_height = 0;  // data window, relative to
                                                                         // the display window
  std::int64_t display_x = 0, display_y = 0;  // display window origin as stored in the file
  bool has_depth = false;
};

// Reads channels R, G, B, A (half or float, premultiplied) and optional Z (float). Missing A means
// opaque where the data window covers; missing colour channels are 0. Throws Error naming the file.
ExrFile read_exr(const std::string& path);

// Writes R, G, B, A as half (half_color) or float, and Z (float) when the image has depth.
void write_exr(const std::string& path, const ConstImageView& image, bool half_color);

// Writes an 8-bit RGBA PNG, un-premultiplied, composited over `background` (opaque) when
// `opaque_background` is set. Throws Error when built without libpng.
void write_png(const std::string& path, const ConstImageView& image, bool opaque_background = true,
               Rgba32f background = {0, 0, 0, 1});

}  // namespace numacomp
