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
#include <fstream>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "runtime/error.hpp"

#if NUMACOMP_HAVE_OPENEXR
#include <Imath/half.h>
#include <OpenEXR/ImfChannelList.h>
#include <OpenEXR/ImfCompression.h>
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

#if NUMACOMP_HAVE_OPENEXR

constexpr std::int64_t kMaxExrPixels = std::int64_t{1} << 30;
// A display window this large (8K UHD, 7680 x 4320, fits) is read from any file: the display
// window is only a size, which a partial image of a small data window has to state too.
constexpr std::int64_t kFreeDisplayPixels = std::int64_t{1} << 25;

// The most a file's pixel data can shrink under its compression, bytes of pixels per byte of
// file: none 1; RLE 64 (two bytes code a run of at most 128); ZIP and ZIPS 1032 (deflate's
// limit); PXR24 1376 (deflate after narrowing 32-bit floats to 24 bits); B44 and B44A 11 (a
// uniform 4x4 block of halves in 3 bytes). PIZ and DWA can do better on a uniform picture:
// numacomp reads those up to 4096:1.
// `c` is the header's byte as it is, which need not name a compression OpenEXR knows.
std::uint64_t max_compression_ratio(int c) {
  switch (c) {
    case Imf::NO_COMPRESSION:
      return 1;
    case Imf::RLE_COMPRESSION:
      return 64;
    case Imf::ZIPS_COMPRESSION:
    case Imf::ZIP_COMPRESSION:
      return 1032;
    case Imf::PXR24_COMPRESSION:
      return 1376;
    case Imf::B44_COMPRESSION:
    case Imf::B44A_COMPRESSION:
      return 11;
    default:
      return 4096;
  }
}

// The scan lines OpenEXR compresses together, and allocates buffers for, under a compression.
std::int64_t lines_per_block(int c) {
  switch (c) {
    case Imf::ZIP_COMPRESSION:
    case Imf::PXR24_COMPRESSION:
      return 16;
    case Imf::PIZ_COMPRESSION:
    case Imf::B44_COMPRESSION:
    case Imf::B44A_COMPRESSION:
    case Imf::DWAA_COMPRESSION:
      return 32;
    case Imf::DWAB_COMPRESSION:
      return 256;
    default:
      return 1;
  }
}

// Refuses an EXR whose windows ask for more memory than a file of `file_bytes` can justify, before
// anything of that size is allocated: the data window's pixels as the file stores them
// (`pixel_bytes`, the bytes of its full-resolution channels, at least 1 per pixel) must fit in the
// file's size times its compression's largest ratio, and so must one compressed block of the data
// window's width (which OpenEXR's decompressor allocates whatever the window's height), and the
// display window must be no larger than that either, or than kFreeDisplayPixels.
void check_exr_size(int compression, std::uint64_t pixel_bytes, std::uint64_t file_bytes,
                    std::int64_t display, std::int64_t data, std::int64_t data_width) {
  pixel_bytes = std::max<std::uint64_t>(pixel_bytes, 1);
  const std::uint64_t justified = file_bytes * max_compression_ratio(compression) / pixel_bytes;
  if (static_cast<std::uint64_t>(data) > justified)
    throw Error("the data window (" + std::to_string(data) + " pixels) is larger than a " +
                std::to_string(file_bytes) + "-byte file can hold");
  // data_width is at most 2^32 (window_pixels), so the product cannot wrap.
  const std::int64_t block = data_width * lines_per_block(compression);
  if (static_cast<std::uint64_t>(block) > justified)
    throw Error("a compressed block of the data window (" + std::to_string(block) +
                " pixels) is larger than a " + std::to_string(file_bytes) +
                "-byte file can justify");
  if (display > kFreeDisplayPixels && static_cast<std::uint64_t>(display) > justified)
    throw Error("the display window (" + std::to_string(display) + " pixels) is larger than a " +
                std::to_string(file_bytes) + "-byte file can justify");
}

// A window's sides as 64-bit numbers, refused when either side or the area is not in
// (0, kMaxExrPixels]. Each side first: a side spans up to 2^32 pixels, so the product of two could
// wrap.
std::int64_t window_pixels(const char* what, std::int64_t min_x, std::int64_t min_y,
                           std::int64_t max_x, std::int64_t max_y) {
  const std::int64_t w = max_x - min_x + 1, h = max_y - min_y + 1;
  if (w <= 0 || h <= 0 || w > kMaxExrPixels || h > kMaxExrPixels || w * h > kMaxExrPixels)
    throw Error(std::string("unsupported ") + what + " window " + std::to_string(w) + "x" +
                std::to_string(h));
  return w * h;
}

// The bytes OpenEXR reads for an attribute of a fixed-size type, whatever size the attribute
// declares (it reads the type's value and goes on from there); 0 for the types whose declared
// size it follows (string, stringvector, floatvector, unknown types) or that it reads its own way
// (chlist, preview).
int fixed_size(const std::string& type) {
  static const std::pair<const char*, int> sizes[] = {{"box2i", 16},
                                                      {"box2f", 16},
                                                      {"compression", 1},
                                                      {"envmap", 1},
                                                      {"lineOrder", 1},
                                                      {"deepImageState", 1},
                                                      {"chromaticities", 32},
                                                      {"double", 8},
                                                      {"float", 4},
                                                      {"int", 4},
                                                      {"keycode", 28},
                                                      {"m33f", 36},
                                                      {"m33d", 72},
                                                      {"m44f", 64},
                                                      {"m44d", 128},
                                                      {"rational", 8},
                                                      {"tiledesc", 9},
                                                      {"timecode", 8},
                                                      {"v2i", 8},
                                                      {"v2f", 8},
                                                      {"v2d", 16},
                                                      {"v3i", 12},
                                                      {"v3f", 12},
                                                      {"v3d", 24}};
  for (const auto& [name, n] : sizes)
    if (type == name) return n;
  return 0;
}

// Reads the header of an EXR file before OpenEXR does, which allocates what the header asks for
// (an attribute of any declared size, tables as long as the data window is high) before the caller
// can look at it. Refuses an attribute that declares more bytes than the file has left, and
// windows, compression and channels that fail check_exr_size. A file that is not EXR at all is
// left to OpenEXR, which says so.
void prescan_exr(const std::string& path, std::uint64_t file_bytes) {
  std::ifstream in(path, std::ios::binary);
  auto get = [&](void* p, std::size_t n) {
    if (!in.read(static_cast<char*>(p), static_cast<std::streamsize>(n)))
      throw Error("the header is cut short");
  };
  auto u32 = [&] {
    unsigned char b[4];
    get(b, 4);
    return std::uint32_t{b[0]} | std::uint32_t{b[1]} << 8 | std::uint32_t{b[2]} << 16 |
           std::uint32_t{b[3]} << 24;
  };
  auto i32 = [&] { return static_cast<std::int32_t>(u32()); };
  auto str = [&] {
    std::string s;
    for (char c; in.get(c) && c != '\0';)
      if (s.size() < 256) s += c;
    if (!in) throw Error("the header is cut short");
    return s;
  };
  unsigned char magic[4];
  if (!in.read(reinterpret_cast<char*>(magic), 4) || magic[0] != 0x76 || magic[1] != 0x2f ||
      magic[2] != 0x31 || magic[3] != 0x01)
    return;
  const std::uint32_t version = u32();
  const bool multipart = version & 0x1000;
  bool have_display = false, have_data = false, have_compression = false;
  std::int64_t display[4] = {}, data[4] = {};
  int compression = Imf::NO_COMPRESSION;
  std::uint64_t pixel_bytes = 0;
  for (int part = 0;; ++part) {
    for (;;) {
      const std::string name = str();
      if (name.empty()) break;
      const std::string type = str();
      const std::int32_t size = i32();
      const auto at = static_cast<std::uint64_t>(in.tellg());
      if (size < 0 || static_cast<std::uint64_t>(size) > file_bytes - std::min(at, file_bytes))
        throw Error("attribute " + name + " declares " + std::to_string(size) +
                    " bytes, more than the file holds");
      if (part == 0 && type == "box2i" && (name == "displayWindow" || name == "dataWindow")) {
        std::int64_t* box = name == "dataWindow" ? data : display;
        for (int i = 0; i < 4; ++i) box[i] = i32();
        (name == "dataWindow" ? have_data : have_display) = true;
      } else if (part == 0 && type == "compression" && name == "compression") {
        compression = in.get();
        have_compression = true;
      } else if (type == "chlist") {
        // OpenEXR reads a channel list to its empty name, whatever the attribute's size says, so
        // the next attribute starts there: name, then pixel type, pLinear + 3 reserved bytes, x
        // and y sampling.
        for (;;) {
          if (str().empty()) break;
          const std::int32_t t = i32();
          u32();
          const std::int32_t xs = i32(), ys = i32();
          if (part == 0 && xs == 1 && ys == 1) pixel_bytes += t == 1 ? 2 : 4;  // 1 is HALF
        }
      } else if (type == "preview") {
        // OpenEXR allocates width x height RGBA8 pixels for a preview before reading them.
        const std::uint64_t w = u32(), h = u32();
        if (w != 0 && h > file_bytes / 4 / w)
          throw Error("the preview image is larger than the file");
        in.seekg(static_cast<std::streamoff>(w * h * 4), std::ios::cur);
      } else if (const int n = fixed_size(type); n > 0) {
        in.seekg(n, std::ios::cur);
      } else {
        in.seekg(size, std::ios::cur);
      }
      if (!in) throw Error("the header is cut short");
    }
    if (!multipart) break;
    if (in.peek() == 0) break;  // an empty header ends a multi-part file's list
    if (!in) throw Error("the header is cut short");
  }
  // Without an attribute OpenEXR reads with its default header's value: 64x64 windows at the
  // origin, ZIP compression.
  if (!have_display) display[0] = display[1] = 0, display[2] = display[3] = 63;
  if (!have_data) data[0] = data[1] = 0, data[2] = data[3] = 63;
  if (!have_compression) compression = Imf::ZIP_COMPRESSION;
  const std::int64_t display_px =
      window_pixels("display", display[0], display[1], display[2], display[3]);
  const std::int64_t data_px = window_pixels("data", data[0], data[1], data[2], data[3]);
  check_exr_size(compression, pixel_bytes, file_bytes, display_px, data_px,
                 std::int64_t{data[2]} - data[0] + 1);
}

#endif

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
    prescan_exr(path, static_cast<std::uint64_t>(fs::file_size(path)));
    Imf::InputFile file(path.c_str());
    const Imf::Header& header = file.header();
    const Imath::Box2i display = header.displayWindow();
    const Imath::Box2i data = header.dataWindow();
    const std::int64_t width = std::int64_t{display.max.x} - display.min.x + 1;
    const std::int64_t height = std::int64_t{display.max.y} - display.min.y + 1;
    const std::int64_t dw = std::int64_t{data.max.x} - data.min.x + 1;
    const std::int64_t dh = std::int64_t{data.max.y} - data.min.y + 1;
    // OpenEXR accepts any window; bound both so a corrupt header cannot ask for terabytes (the
    // same checks as prescan_exr's, on what OpenEXR read).
    window_pixels("display", display.min.x, display.min.y, display.max.x, display.max.y);
    window_pixels("data", data.min.x, data.min.y, data.max.x, data.max.y);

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
