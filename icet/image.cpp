// IceTImage accessors. An image is a view of buffers the context owns (the result of the last
// frame, or the buffer a draw callback renders into); the null image has no buffers and size 0.
#include <cstring>

#include "icet/context.hpp"

namespace numacomp::icet {

std::size_t color_pixel_bytes(IceTEnum f) {
  switch (f) {
    case ICET_IMAGE_COLOR_RGBA_UBYTE:
      return 4;
    case ICET_IMAGE_COLOR_RGBA_FLOAT:
      return 4 * sizeof(IceTFloat);
    case ICET_IMAGE_COLOR_RGB_FLOAT:
      return 3 * sizeof(IceTFloat);
    default:
      return 0;
  }
}

IceTImage make_image(ImageRecord* record) {
  IceTImage image;
  image.opaque_internals = record;
  return image;
}

namespace {

// nullptr for the null image; throws for anything that is not an image of this layer.
const ImageRecord* record_of(const IceTImage image) {
  if (image.opaque_internals == nullptr) return nullptr;
  const auto* r = static_cast<const ImageRecord*>(image.opaque_internals);
  if (r->magic != ImageRecord::kMagic) fail(ICET_SANITY_CHECK_FAIL, "detected an invalid image");
  return r;
}

IceTSizeType pixels(const ImageRecord* r) {
  return r ? r->width * r->height : 0;
}

const std::byte* color_of(const IceTImage image, IceTEnum wanted, const char* what) {
  const ImageRecord* r = record_of(image);
  const IceTEnum f = r ? r->color_format : ICET_IMAGE_COLOR_NONE;
  const bool ok = wanted == ICET_IMAGE_COLOR_RGBA_FLOAT
                      ? (f == ICET_IMAGE_COLOR_RGBA_FLOAT || f == ICET_IMAGE_COLOR_RGB_FLOAT)
                      : f == wanted;
  if (!ok) fail(ICET_INVALID_OPERATION, std::string("color format is not of type ") + what);
  return r->color;
}

// The colour buffer as T (IceT's typed accessors), or nullptr with an error when the image's format
// is not `wanted`.
template <class T>
const T* color_as(const IceTImage image, IceTEnum wanted, const char* what) {
  return guarded<const T*>(
      nullptr, [&] { return reinterpret_cast<const T*>(color_of(image, wanted, what)); });
}

const float* depth_of(const IceTImage image) {
  const ImageRecord* r = record_of(image);
  if (r == nullptr || r->depth_format != ICET_IMAGE_DEPTH_FLOAT)
    fail(ICET_INVALID_OPERATION, "depth format is not of type float");
  return r->depth;
}

}  // namespace

}  // namespace numacomp::icet

using namespace numacomp::icet;

extern "C" {

IceTImage icetImageNull(void) {
  return make_image(nullptr);
}

IceTBoolean icetImageIsNull(const IceTImage image) {
  return image.opaque_internals == nullptr ? ICET_TRUE : ICET_FALSE;
}

IceTEnum icetImageGetColorFormat(const IceTImage image) {
  return guarded<IceTEnum>(ICET_IMAGE_COLOR_NONE, [&] {
    const ImageRecord* r = record_of(image);
    return r ? r->color_format : ICET_IMAGE_COLOR_NONE;
  });
}

IceTEnum icetImageGetDepthFormat(const IceTImage image) {
  return guarded<IceTEnum>(ICET_IMAGE_DEPTH_NONE, [&] {
    const ImageRecord* r = record_of(image);
    return r ? r->depth_format : ICET_IMAGE_DEPTH_NONE;
  });
}

IceTSizeType icetImageGetWidth(const IceTImage image) {
  return guarded<IceTSizeType>(0, [&] {
    const ImageRecord* r = record_of(image);
    return r ? r->width : 0;
  });
}

IceTSizeType icetImageGetHeight(const IceTImage image) {
  return guarded<IceTSizeType>(0, [&] {
    const ImageRecord* r = record_of(image);
    return r ? r->height : 0;
  });
}

IceTSizeType icetImageGetNumPixels(const IceTImage image) {
  return guarded<IceTSizeType>(0, [&] { return pixels(record_of(image)); });
}

const IceTUByte* icetImageGetColorcub(const IceTImage image) {
  return color_as<IceTUByte>(image, ICET_IMAGE_COLOR_RGBA_UBYTE, "ubyte");
}

IceTUByte* icetImageGetColorub(IceTImage image) {
  return const_cast<IceTUByte*>(icetImageGetColorcub(image));
}

const IceTUInt* icetImageGetColorcui(const IceTImage image) {
  return color_as<IceTUInt>(image, ICET_IMAGE_COLOR_RGBA_UBYTE, "ubyte");
}

IceTUInt* icetImageGetColorui(IceTImage image) {
  return const_cast<IceTUInt*>(icetImageGetColorcui(image));
}

const IceTFloat* icetImageGetColorcf(const IceTImage image) {
  return color_as<IceTFloat>(image, ICET_IMAGE_COLOR_RGBA_FLOAT, "float");
}

IceTFloat* icetImageGetColorf(IceTImage image) {
  return const_cast<IceTFloat*>(icetImageGetColorcf(image));
}

const IceTFloat* icetImageGetDepthcf(const IceTImage image) {
  return guarded<const IceTFloat*>(nullptr, [&] { return depth_of(image); });
}

IceTFloat* icetImageGetDepthf(IceTImage image) {
  return const_cast<IceTFloat*>(icetImageGetDepthcf(image));
}

void icetImageCopyColorub(const IceTImage image, IceTUByte* color_buffer, IceTEnum color_format) {
  guarded_void([&] {
    if (color_format != ICET_IMAGE_COLOR_RGBA_UBYTE)
      fail(ICET_INVALID_ENUM,
           "icetImageCopyColorub: the output format must be "
           "ICET_IMAGE_COLOR_RGBA_UBYTE");
    const ImageRecord* r = record_of(image);
    if (r == nullptr || r->color_format == ICET_IMAGE_COLOR_NONE)
      fail(ICET_INVALID_OPERATION, "input image has no color data");
    if (color_buffer == nullptr) fail(ICET_INVALID_VALUE, "icetImageCopyColorub: null buffer");
    const std::size_t n = static_cast<std::size_t>(pixels(r));
    if (r->color_format == ICET_IMAGE_COLOR_RGBA_UBYTE) {
      std::memcpy(color_buffer, r->color, n * 4);
      return;
    }
    // Float to ubyte as IceT converts: (IceTUByte)(255 * v), truncating. RGB_FLOAT has no alpha
    // and reads as opaque.
    const auto* in = reinterpret_cast<const float*>(r->color);
    const int channels = r->color_format == ICET_IMAGE_COLOR_RGB_FLOAT ? 3 : 4;
    auto to8 = [](float v) -> IceTUByte {
      if (!(v > 0.0f)) return 0;
      return v >= 1.0f ? 255 : static_cast<IceTUByte>(255.0f * v);
    };
    for (std::size_t i = 0; i < n; ++i) {
      for (int ch = 0; ch < channels; ++ch) color_buffer[4 * i + ch] = to8(in[channels * i + ch]);
      if (channels == 3) color_buffer[4 * i + 3] = 255;
    }
  });
}

void icetImageCopyColorf(const IceTImage image, IceTFloat* color_buffer, IceTEnum color_format) {
  guarded_void([&] {
    if (color_format != ICET_IMAGE_COLOR_RGBA_FLOAT && color_format != ICET_IMAGE_COLOR_RGB_FLOAT)
      fail(ICET_INVALID_ENUM,
           "icetImageCopyColorf: the output format must be "
           "ICET_IMAGE_COLOR_RGBA_FLOAT or ICET_IMAGE_COLOR_RGB_FLOAT");
    const ImageRecord* r = record_of(image);
    if (r == nullptr || r->color_format == ICET_IMAGE_COLOR_NONE)
      fail(ICET_INVALID_OPERATION, "input image has no color data");
    if (color_buffer == nullptr) fail(ICET_INVALID_VALUE, "icetImageCopyColorf: null buffer");
    const std::size_t n = static_cast<std::size_t>(pixels(r));
    const int out_ch = color_format == ICET_IMAGE_COLOR_RGB_FLOAT ? 3 : 4;
    for (std::size_t i = 0; i < n; ++i) {
      float px[4];
      if (r->color_format == ICET_IMAGE_COLOR_RGBA_UBYTE) {
        for (int ch = 0; ch < 4; ++ch)
          px[ch] = static_cast<float>(static_cast<unsigned char>(r->color[4 * i + ch])) / 255.0f;
      } else if (r->color_format == ICET_IMAGE_COLOR_RGB_FLOAT) {
        std::memcpy(px, r->color + 12 * i, 12);
        px[3] = 1.0f;
      } else {
        std::memcpy(px, r->color + 16 * i, 16);
      }
      std::memcpy(color_buffer + out_ch * i, px, sizeof(float) * static_cast<std::size_t>(out_ch));
    }
  });
}

void icetImageCopyDepthf(const IceTImage image, IceTFloat* depth_buffer, IceTEnum depth_format) {
  guarded_void([&] {
    if (depth_format != ICET_IMAGE_DEPTH_FLOAT)
      fail(ICET_INVALID_ENUM,
           "icetImageCopyDepthf: the output format must be "
           "ICET_IMAGE_DEPTH_FLOAT");
    const ImageRecord* r = record_of(image);
    if (r == nullptr || r->depth_format == ICET_IMAGE_DEPTH_NONE)
      fail(ICET_INVALID_OPERATION, "input image has no depth data");
    if (depth_buffer == nullptr) fail(ICET_INVALID_VALUE, "icetImageCopyDepthf: null buffer");
    std::memcpy(depth_buffer, r->depth, static_cast<std::size_t>(pixels(r)) * sizeof(float));
  });
}

}  // extern "C"
