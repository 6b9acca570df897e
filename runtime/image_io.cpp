// EXR and PNG files. Both writers produce the whole file or nothing: they write a temporary file in
// the target's directory (so the final rename stays on one file system and is atomic) and rename it
// into place; a failure removes the temporary file and leaves an existing target untouched.
#include "runtime/image_io.hpp"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <climits>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "runtime/error.hpp"

#if NUMACOMP_HAVE_OPENEXR
#include <Imath/half.h>
#include <OpenEXR/ImfChannelList.h>
#include <OpenEXR/ImfFrameBuffer.h>
#include <OpenEXR/ImfHeader.h>
#include <OpenEXR/ImfInputFile.h>
#include <OpenEXR/ImfOutputFile.h>
#endif

#if NUMACOMP_HAVE_PNG
#include <png.h>
#endif

namespace numacomp {

namespace {

namespace fs = std::filesystem;

// A name beside `path` that no other writer of this process or another uses at the same time.
std::string temp_name(const std::string& path) {
  static std::atomic<unsigned> counter{0};
  const fs::path p(path);
  // Appended piecewise: GCC 12 warns (-Wrestrict, a false positive) on "." + std::string.
  std::string name(1, '.');
  name += p.filename().string();
  name += ".tmp.";
  name += std::to_string(::getpid());
  name += '.';
  name += std::to_string(counter++);
  return (p.parent_path() / name).string();
}

void check_writable_image(const std::string& path, const ConstImageView& image) {
  const ImageDesc& d = image.desc();
  if (d.width <= 0 || d.height <= 0)
    throw Error("cannot write " + path + ": the image is empty (" + d.to_string() + ")");
  if (d.width > INT_MAX || d.height > INT_MAX)
    throw Error("cannot write " + path + ": the image is too large (" + d.to_string() + ")");
  if (image.color() == nullptr || (d.depth && image.depth() == nullptr))
    throw Error("cannot write " + path + ": the image view has no pixel memory");
}

}  // namespace

void write_file_atomically(const std::string& path,
                           const std::function<void(const std::string& tmp)>& write) {
  if (path.empty()) throw Error("cannot write an image: empty file name");
  const fs::path parent = fs::path(path).parent_path();
  std::error_code ec;
  if (!parent.empty() && !fs::is_directory(parent, ec))
    throw Error("cannot write " + path + ": directory " + parent.string() + " does not exist");
  const std::string tmp = temp_name(path);
  try {
    write(tmp);
    fs::rename(tmp, path);
  } catch (const std::exception& e) {
    fs::remove(tmp, ec);
    throw Error("cannot write " + path + ": " + e.what());
  }
}

#if NUMACOMP_HAVE_OPENEXR

bool have_exr() {
  return true;
}

ExrFile read_exr(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw Error("cannot read " + path + ": no such file");
  try {
    Imf::InputFile file(path.c_str());
    const Imf::Header& header = file.header();
    const Imath::Box2i display = header.displayWindow();
    const Imath::Box2i data = header.dataWindow();
    const std::int64_t width = std::int64_t{display.max.x} - display.min.x + 1;
    const std::int64_t height = std::int64_t{display.max.y} - display.min.y + 1;
    const std::int64_t dw = std::int64_t{data.max.x} - data.min.x + 1;
    const std::int64_t dh = std::int64_t{data.max.y} - data.min.y + 1;
    // OpenEXR accepts any window; bound both so a corrupt header cannot ask for terabytes.
    constexpr std::int64_t kMaxPixels = std::int64_t{1} << 30;
    if (width <= 0 || height <= 0 || width * height > kMaxPixels)
      throw Error("unsupported display window " + std::to_string(width) + "x" +
                  std::to_string(height));
    if (dw <= 0 || dh <= 0 || dw * dh > kMaxPixels)
      throw Error("unsupported data window " + std::to_string(dw) + "x" + std::to_string(dh));

    const Imf::ChannelList& channels = header.channels();
    for (auto it = channels.begin(); it != channels.end(); ++it) {
      const std::string name = it.name();
      if ((name == "R" || name == "G" || name == "B" || name == "A" || name == "Z") &&
          (it.channel().xSampling != 1 || it.channel().ySampling != 1))
        throw Error("channel " + name + " is subsampled, which numacomp does not support");
    }
    const bool has_alpha = channels.findChannel("A") != nullptr;
    const bool has_depth = channels.findChannel("Z") != nullptr;

    // Read the data window as float planes; OpenEXR converts half (and uint) to float, and fills
    // absent channels: colour 0, alpha 1 (a file without alpha is opaque where it has data).
    const auto n = static_cast<std::size_t>(dw * dh);
    std::vector<float> plane[5];
    const char* names[5] = {"R", "G", "B", "A", "Z"};
    Imf::FrameBuffer fb;
    for (int c = 0; c < 5; ++c) {
      if (c == 4 && !has_depth) break;
      plane[c].assign(n, 0.0f);
      const double fill = (c == 3 && !has_alpha) ? 1.0 : 0.0;
      fb.insert(names[c],
                Imf::Slice::Make(Imf::FLOAT, plane[c].data(), data, sizeof(float),
                                 sizeof(float) * static_cast<std::size_t>(dw), 1, 1, fill));
    }
    file.setFrameBuffer(fb);
    file.readPixels(data.min.y, data.max.y);

    ExrFile out;
    out.display_x = display.min.x;
    out.display_y = display.min.y;
    out.data_x = std::int64_t{data.min.x} - display.min.x;
    out.data_y = std::int64_t{data.min.y} - display.min.y;
    out.data_width = dw;
    out.data_height = dh;
    out.has_depth = has_depth;
    out.image = Image(ImageDesc{width, height, ColorFormat::rgba32f, has_depth});  // all empty

    // Copy the part of the data window that lies inside the display window; the rest of the data
    // window is not part of the picture, and display pixels without data stay empty.
    const std::int64_t x0 = std::max<std::int64_t>(0, out.data_x);
    const std::int64_t y0 = std::max<std::int64_t>(0, out.data_y);
    const std::int64_t x1 = std::min<std::int64_t>(width, out.data_x + dw);
    const std::int64_t y1 = std::min<std::int64_t>(height, out.data_y + dh);
    ImageView view = out.image.view();
    Rgba32f* color = view.pixels<Rgba32f>();
    float* depth = view.depth();
    for (std::int64_t y = y0; y < y1; ++y) {
      for (std::int64_t x = x0; x < x1; ++x) {
        const auto src = static_cast<std::size_t>((y - out.data_y) * dw + (x - out.data_x));
        const auto dst = static_cast<std::size_t>(y * width + x);
        color[dst] = {plane[0][src], plane[1][src], plane[2][src], plane[3][src]};
        if (has_depth) depth[dst] = plane[4][src];
      }
    }
    return out;
  } catch (const std::exception& e) {
    throw Error("cannot read " + path + ": " + e.what());
  }
}

void write_exr(const std::string& path, const ConstImageView& image, bool half_color) {
  check_writable_image(path, image);
  const ImageDesc& d = image.desc();
  const auto n = static_cast<std::size_t>(d.pixels());

  // Planar copies in the file's types. Half is rounded to nearest even from float, which is exact
  // when the image already holds half values (rgba16f, or rgba8 that went through float).
  std::vector<float> f32[4];
  std::vector<Imath::half> f16[4];
  for (int c = 0; c < 4; ++c) {
    if (half_color)
      f16[c].resize(n);
    else
      f32[c].resize(n);
  }
  for (std::size_t i = 0; i < n; ++i) {
    const Rgba32f p = load_pixel(image, static_cast<std::int64_t>(i));
    const float v[4] = {p.r, p.g, p.b, p.a};
    for (int c = 0; c < 4; ++c) {
      if (half_color)
        f16[c][i] = Imath::half(v[c]);
      else
        f32[c][i] = v[c];
    }
  }

  write_file_atomically(path, [&](const std::string& tmp) {
    Imf::Header header(static_cast<int>(d.width), static_cast<int>(d.height));
    header.compression() = Imf::ZIP_COMPRESSION;
    const char* names[4] = {"R", "G", "B", "A"};
    const Imf::PixelType type = half_color ? Imf::HALF : Imf::FLOAT;
    const std::size_t size = half_color ? sizeof(Imath::half) : sizeof(float);
    Imf::FrameBuffer fb;
    for (int c = 0; c < 4; ++c) {
      header.channels().insert(names[c], Imf::Channel(type));
      char* base = half_color ? reinterpret_cast<char*>(f16[c].data())
                              : reinterpret_cast<char*>(f32[c].data());
      fb.insert(names[c], Imf::Slice(type, base, size, size * static_cast<std::size_t>(d.width)));
    }
    if (d.depth) {
      header.channels().insert("Z", Imf::Channel(Imf::FLOAT));
      // OpenEXR's Slice takes a non-const pointer but only reads from it when writing.
      fb.insert("Z",
                Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(const_cast<float*>(image.depth())),
                           sizeof(float), sizeof(float) * static_cast<std::size_t>(d.width)));
    }
    Imf::OutputFile file(tmp.c_str(), header);
    file.setFrameBuffer(fb);
    file.writePixels(static_cast<int>(d.height));
  });
}

#else  // !NUMACOMP_HAVE_OPENEXR

bool have_exr() {
  return false;
}

ExrFile read_exr(const std::string& path) {
  throw Error("cannot read " + path + ": numacomp was built without OpenEXR");
}

void write_exr(const std::string& path, const ConstImageView&, bool) {
  throw Error("cannot write " + path + ": numacomp was built without OpenEXR");
}

#endif

#if NUMACOMP_HAVE_PNG

bool have_png() {
  return true;
}

void write_png(const std::string& path, const ConstImageView& image, bool opaque_background,
               Rgba32f background) {
  check_writable_image(path, image);
  const ImageDesc& d = image.desc();
  const auto n = static_cast<std::size_t>(d.pixels());

  // Values are quantised as they are (no transfer function): the picture is for a person to look
  // at, and numacomp's images carry whatever encoding the renderer chose.
  auto to8 = [](float v) -> png_byte {
    if (!(v > 0.0f)) return 0;  // also NaN
    if (v >= 1.0f) return 255;
    return static_cast<png_byte>(std::floor(v * 255.0f + 0.5f));
  };
  std::vector<png_byte> rgba(n * 4);
  for (std::size_t i = 0; i < n; ++i) {
    const Rgba32f p = load_pixel(image, static_cast<std::int64_t>(i));
    float r, g, b, a;
    if (opaque_background) {
      // Premultiplied colour over the background (which is opaque, so the result is too).
      const float t = 1.0f - std::clamp(p.a, 0.0f, 1.0f);
      r = p.r + t * background.r;
      g = p.g + t * background.g;
      b = p.b + t * background.b;
      a = 1.0f;
    } else if (p.a > 0.0f) {
      r = p.r / p.a;
      g = p.g / p.a;
      b = p.b / p.a;
      a = p.a;
    } else {
      r = g = b = a = 0.0f;
    }
    rgba[4 * i + 0] = to8(r);
    rgba[4 * i + 1] = to8(g);
    rgba[4 * i + 2] = to8(b);
    rgba[4 * i + 3] = to8(a);
  }

  write_file_atomically(path, [&](const std::string& tmp) {
    png_image png{};
    png.version = PNG_IMAGE_VERSION;
    png.width = static_cast<png_uint_32>(d.width);
    png.height = static_cast<png_uint_32>(d.height);
    png.format = PNG_FORMAT_RGBA;
    if (!png_image_write_to_file(&png, tmp.c_str(), 0, rgba.data(),
                                 static_cast<png_int_32>(d.width * 4), nullptr)) {
      const std::string msg = png.message;
      png_image_free(&png);
      throw Error("libpng: " + msg);
    }
  });
}

#else  // !NUMACOMP_HAVE_PNG

bool have_png() {
  return false;
}

void write_png(const std::string& path, const ConstImageView&, bool, Rgba32f) {
  throw Error("cannot write " + path + ": numacomp was built without libpng");
}

#endif

}  // namespace numacomp
