#include "test_util.hpp"
#include "runtime/names.hpp"

#include <Imath/half.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <numeric>
#include <sstream>

namespace numacomp::test {

std::string CaseBase::base_label() const {
  return std::to_string(width) + "x" + std::to_string(height) + " mode " +
         std::string(numacomp::to_string(mode)) + " precision " +
         std::string(numacomp::to_string(precision)) + " input " +
         std::string(numacomp::to_string(input)) + " output " +
         std::string(numacomp::to_string(output)) + (output_depth ? "+z" : "") + " strategy " +
         strategy.to_string() + " order " + (order.empty() ? "identity" : to_string(order)) +
         " root " + std::to_string(root) + (gather ? " gather" : " distributed") + " transport " +
         transport;
}

CompositeOptions CaseBase::base_options() const {
  CompositeOptions o;
  o.mode = mode;
  o.precision = precision;
  o.strategy = strategy;
  o.order = order;
  o.root = root;
  o.gather = gather;
  o.transport = transport;
  return o;
}

std::uint64_t mix64(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

std::uint64_t hash_of(std::uint64_t a, std::uint64_t b, std::uint64_t c) {
  return mix64(mix64(mix64(a) ^ b) ^ c);
}

std::uint64_t Rng::next() {
  state_ += 0x9e3779b97f4a7c15ull;
  std::uint64_t z = state_;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}

double Rng::uniform() {
  return static_cast<double>(next() >> 40) / static_cast<double>((1u << 24) - 1);
}

int Rng::below(int n) {
  return static_cast<int>(next() % static_cast<std::uint64_t>(n));
}

std::string_view to_string(Content c) {
  static constexpr std::string_view names[] = {"translucent", "opaque", "empty", "sparse", "ties"};
  return name_of(c, names);
}

std::string ImageSpec::to_string() const {
  std::ostringstream s;
  s << test::to_string(content) << "(seed " << seed;
  if (content == Content::sparse) s << ", active " << active;
  s << ")";
  return s.str();
}

namespace {

// One pixel before it is stored: alpha and colour as fractions of alpha in [0,1], depth.
struct Sample {
  bool active = false;
  double alpha = 0;
  double frac[3] = {0, 0, 0};
  float depth = kEmptyDepth;
};

// The shared depth set of Content::ties: the same 8 values on every rank, so ranks tie exactly,
// with +0/-0 (equal, different bits) and neighbours one ulp apart (must not tie).
float tie_depth(int i) {
  static const float values[8] = {0.0f,
                                  -0.0f,
                                  0.25f,
                                  0.5f,
                                  std::nextafter(0.5f, 1.0f),
                                  std::nextafter(0.5f, 0.0f),
                                  0.75f,
                                  std::numeric_limits<float>::denorm_min()};
  return values[i];
}

Sample sample(const ImageSpec& spec, int rank, std::int64_t i) {
  Rng rng(hash_of(spec.seed, static_cast<std::uint64_t>(rank) + 1, static_cast<std::uint64_t>(i)));
  Sample s;
  switch (spec.content) {
    case Content::empty:
      return s;
    case Content::sparse:
      if (rng.uniform() >= spec.active) {
        if (rng.below(4) == 0) s.depth = std::numeric_limits<float>::quiet_NaN();
        return s;
      }
      break;
    default:
      break;
  }
  s.active = true;
  s.alpha = spec.content == Content::opaque ? 1.0 : rng.uniform();
  for (double& f : s.frac) f = rng.uniform();
  s.depth =
      spec.content == Content::ties ? tie_depth(rng.below(8)) : static_cast<float>(rng.uniform());
  return s;
}

}  // namespace

namespace {

// Pixels first, first + 1, ... of rank's image into an image of description desc.
Image generate(const ImageDesc& desc, const ImageSpec& spec, int rank, std::int64_t first) {
  Image img(desc);
  ImageView v = img.view();
  for (std::int64_t i = 0; i < desc.pixels(); ++i) {
    const Sample s = sample(spec, rank, first + i);
    switch (desc.color) {
      case ColorFormat::rgba8: {
        // colour = round(alpha8 * frac) <= alpha8: valid premultiplied input.
        const auto a = static_cast<std::uint32_t>(std::lround(s.alpha * 255.0));
        std::uint8_t c[3];
        for (int k = 0; k < 3; ++k) c[k] = static_cast<std::uint8_t>(std::lround(a * s.frac[k]));
        v.pixels<Rgba8>()[i] = {c[0], c[1], c[2], static_cast<std::uint8_t>(a)};
        break;
      }
      case ColorFormat::rgba16f: {
        // Rounding to half is monotonic, so half(float(a) * frac) <= a.
        const Imath::half a(static_cast<float>(s.alpha));
        std::uint16_t c[3];
        for (int k = 0; k < 3; ++k)
          c[k] = Imath::half(static_cast<float>(a) * static_cast<float>(s.frac[k])).bits();
        v.pixels<Rgba16f>()[i] = {c[0], c[1], c[2], a.bits()};
        break;
      }
      case ColorFormat::rgba32f: {
        const auto a = static_cast<float>(s.alpha);
        float c[3];
        for (int k = 0; k < 3; ++k) c[k] = a * static_cast<float>(s.frac[k]);
        v.pixels<Rgba32f>()[i] = {c[0], c[1], c[2], a};
        break;
      }
    }
    if (desc.depth) v.depth()[i] = s.depth;
  }
  return img;
}

}  // namespace

Image make_image(const ImageDesc& desc, const ImageSpec& spec, int rank) {
  return generate(desc, spec, rank, 0);
}

Image make_image(const ImageDesc& desc, const ImageSpec& spec, int rank, Range range) {
  return generate({range.size(), 1, desc.color, desc.depth}, spec, rank, range.begin);
}

ConstImageView crop(const ConstImageView& v, Range range) {
  const ImageDesc d{range.size(), 1, v.desc().color, v.desc().depth};
  return ConstImageView(
      d, v.color() + static_cast<std::size_t>(range.begin) * bytes_per_pixel(d.color),
      v.depth() ? v.depth() + range.begin : nullptr);
}

std::vector<Image> make_images(const ImageDesc& desc, int ranks,
                               const std::function<ImageSpec(int)>& spec_of) {
  std::vector<Image> out;
  out.reserve(static_cast<std::size_t>(ranks));
  for (int r = 0; r < ranks; ++r) out.push_back(make_image(desc, spec_of(r), r));
  return out;
}

std::vector<ConstImageView> views(const std::vector<Image>& images) {
  std::vector<ConstImageView> v;
  v.reserve(images.size());
  for (const Image& img : images) v.push_back(img.view());
  return v;
}

std::vector<std::uint8_t> tile_flags(std::int64_t w, std::int64_t h, std::uint64_t seed, int rank) {
  std::vector<std::uint8_t> t(static_cast<std::size_t>(TileMask::count_for(w, h)));
  for (std::size_t i = 0; i < t.size(); ++i)
    t[i] = hash_of(seed, static_cast<std::uint64_t>(rank), i) % 2 ? 1 : 0;
  return t;
}

Image without_empty_tiles(const Image& im, const std::vector<std::uint8_t>& flags) {
  Image out = im;
  const ImageDesc& d = im.desc();
  const std::size_t bpp = bytes_per_pixel(d.color);
  for (std::int64_t y = 0; y < d.height; ++y)
    for (std::int64_t x = 0; x < d.width; ++x) {
      const auto t = static_cast<std::size_t>((y / TileMask::kSide) * TileMask::across(d.width) +
                                              x / TileMask::kSide);
      if (flags[t] != 0) continue;
      const std::int64_t i = y * d.width + x;
      if (out.view().color())
        std::memset(out.view().color() + static_cast<std::size_t>(i) * bpp, 0, bpp);
      if (d.depth) out.set_depth(i, kEmptyDepth);
    }
  return out;
}

void fill_bytes(const ImageView& v, std::uint8_t byte) {
  if (v.color()) std::memset(v.color(), byte, v.desc().color_bytes());
  if (v.depth()) std::memset(v.depth(), byte, v.desc().depth_bytes());
}

bool same_bytes(const ConstImageView& a, const ConstImageView& b, Range r) {
  if (!(a.desc() == b.desc())) return false;
  if (r.empty()) return true;
  const std::size_t bpp = bytes_per_pixel(a.desc().color);
  const auto off = static_cast<std::size_t>(r.begin), n = static_cast<std::size_t>(r.size());
  if (std::memcmp(a.color() + off * bpp, b.color() + off * bpp, n * bpp) != 0) return false;
  if (a.depth() && b.depth() &&
      std::memcmp(a.depth() + off, b.depth() + off, n * sizeof(float)) != 0)
    return false;
  return true;
}

std::string first_difference(const ConstImageView& a, const ConstImageView& b, Range r) {
  if (!(a.desc() == b.desc()))
    return "descriptions differ: " + a.desc().to_string() + " vs " + b.desc().to_string();
  std::string out;
  auto plane = [&](const char* name, const std::byte* pa, const std::byte* pb, std::size_t bpp) {
    std::int64_t first = -1, count = 0;
    for (std::int64_t i = r.begin; i < r.end; ++i)
      if (std::memcmp(pa + static_cast<std::size_t>(i) * bpp,
                      pb + static_cast<std::size_t>(i) * bpp, bpp) != 0) {
        if (first < 0) first = i;
        ++count;
      }
    if (count == 0) return;
    auto hex = [&](const std::byte* p) {
      std::string h;
      char buf[4];
      for (std::size_t k = 0; k < bpp; ++k) {
        std::snprintf(buf, sizeof buf, "%02x", static_cast<unsigned>(p[k]));
        h += buf;
      }
      return h;
    };
    const std::size_t off = static_cast<std::size_t>(first) * bpp;
    out += std::string(out.empty() ? "" : "; ") + name + ": " + std::to_string(count) +
           " pixels differ, the first at " + std::to_string(first) + " (" + hex(pa + off) + " vs " +
           hex(pb + off) + ")";
  };
  plane("colour", a.color(), b.color(), bytes_per_pixel(a.desc().color));
  if (a.depth() && b.depth())
    plane("depth", reinterpret_cast<const std::byte*>(a.depth()),
          reinterpret_cast<const std::byte*>(b.depth()), sizeof(float));
  return out;
}

bool all_bytes(const ConstImageView& v, Range r, std::uint8_t byte) {
  const std::size_t bpp = bytes_per_pixel(v.desc().color);
  for (std::size_t i = static_cast<std::size_t>(r.begin) * bpp;
       i < static_cast<std::size_t>(r.end) * bpp; ++i)
    if (static_cast<std::uint8_t>(v.color()[i]) != byte) return false;
  if (v.depth()) {
    const auto* d = reinterpret_cast<const std::uint8_t*>(v.depth());
    for (std::size_t i = static_cast<std::size_t>(r.begin) * sizeof(float);
         i < static_cast<std::size_t>(r.end) * sizeof(float); ++i)
      if (d[i] != byte) return false;
  }
  return true;
}

std::vector<int> random_order(int n, std::uint64_t seed) {
  std::vector<int> order(static_cast<std::size_t>(n));
  std::iota(order.begin(), order.end(), 0);
  Rng rng(seed);
  for (int i = n - 1; i > 0; --i) std::swap(order[i], order[rng.below(i + 1)]);  // Fisher-Yates
  return order;
}

void soak_cases(std::uint64_t cases, std::uint64_t salt,
                const std::function<void(Rng& rng, std::uint64_t n, std::uint64_t seed)>& each) {
  auto env = [](const char* name, std::uint64_t fallback) {
    const char* v = std::getenv(name);
    return v ? std::stoull(v) : fallback;
  };
  const std::uint64_t count = env("NUMACOMP_SOAK_CASES", cases),
                      seed = env("NUMACOMP_SOAK_SEED", 1);
  for (std::uint64_t n = 0; n < count; ++n) {
    {
      SCOPED_TRACE("case " + std::to_string(n) + " of seed " + std::to_string(seed));
      Rng rng(hash_of(seed, salt, n));
      each(rng, n, seed);
    }
    if (!all_ranks(world(), !::testing::Test::HasFailure())) break;
  }
}

std::vector<std::vector<int>> factorisations(int n) {
  if (n == 1) return {{}};
  std::vector<std::vector<int>> out;
  for (int f = 2; f <= n; ++f) {
    if (n % f != 0) continue;
    for (std::vector<int>& rest : factorisations(n / f)) {
      rest.insert(rest.begin(), f);
      out.push_back(std::move(rest));
    }
  }
  return out;
}

std::string to_string(const std::vector<int>& v) {
  std::string s = "[";
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (i) s += ',';
    s += std::to_string(v[i]);
  }
  return s + "]";
}

std::vector<Strategy> strategies_for(int ranks) {
  std::vector<Strategy> out = {
      {Strategy::Kind::automatic, {}}, {Strategy::Kind::bswap, {}}, {Strategy::Kind::direct, {}}};
  if (ranks > 1)
    for (const std::vector<int>& k : factorisations(ranks))
      out.push_back({Strategy::Kind::radixk, k});
  return out;
}

std::vector<Strategy> strategies_with_root(int ranks) {
  std::vector<Strategy> out = strategies_for(ranks);
  out.push_back({Strategy::Kind::root, {}});
  return out;
}

double blend_rounding(ColorFormat f) {
  switch (f) {
    case ColorFormat::rgba8:
      return 0.5 / 255.0;
    case ColorFormat::rgba16f:
      return std::ldexp(1.0, -12) + 3.01 * std::ldexp(1.0, -24);
    case ColorFormat::rgba32f:
      return 3.01 * std::ldexp(1.0, -24);
  }
  return 0;
}

double over_tolerance(int ranks, ColorFormat precision, ColorFormat output) {
  const double rho = blend_rounding(precision);
  double tol = 2.0 * (ranks - 1) * rho * (1.0 + ranks * rho);
  if (output != precision) {
    switch (output) {
      // the float arithmetic of v * 255 + 0.5 adds a few float roundings on top of the half unit
      case ColorFormat::rgba8:
        tol += 0.5 / 255.0 + std::ldexp(1.0, -22);
        break;
      case ColorFormat::rgba16f:
        tol += std::ldexp(1.0, -12);
        break;
      case ColorFormat::rgba32f:
        tol += std::ldexp(1.0, -25);
        break;
    }
  }
  return tol;
}

std::string Comparison::summary() const {
  std::ostringstream s;
  s << mismatches << " of " << compared << " pixels differ, max |out - ref| = " << max_abs;
  if (!first.empty()) s << "\n" << first;
  return s.str();
}

double channel(const ConstImageView& v, std::int64_t i, int c) {
  switch (v.desc().color) {
    case ColorFormat::rgba8: {
      const Rgba8 p = v.pixels<Rgba8>()[i];
      const std::uint8_t ch[4] = {p.r, p.g, p.b, p.a};
      return ch[c] / 255.0;
    }
    case ColorFormat::rgba16f: {
      const Rgba16f p = v.pixels<Rgba16f>()[i];
      const std::uint16_t ch[4] = {p.r, p.g, p.b, p.a};
      Imath::half h;
      h.setBits(ch[c]);
      return static_cast<float>(h);
    }
    case ColorFormat::rgba32f: {
      const Rgba32f p = v.pixels<Rgba32f>()[i];
      const float ch[4] = {p.r, p.g, p.b, p.a};
      return ch[c];
    }
  }
  return 0;
}

namespace {

std::uint32_t raw_channel(const ConstImageView& v, std::int64_t i, int c) {
  switch (v.desc().color) {
    case ColorFormat::rgba8:
      return static_cast<std::uint8_t>(v.color()[i * 4 + c]);
    case ColorFormat::rgba16f:
      return v.pixels<std::uint16_t>()[i * 4 + c];
    case ColorFormat::rgba32f:
      return std::bit_cast<std::uint32_t>(v.pixels<float>()[i * 4 + c]);
  }
  return 0;
}

// The raw bits the engine writes for reference value `ref` (exact in `precision`), or false when
// the reference value is not representable in `precision` (a reference bug or a bad test).
bool expected_raw(double ref, ColorFormat precision, ColorFormat output, std::uint32_t* raw) {
  float value = 0;  // the working value widened to float, as load_pixel does
  switch (precision) {
    case ColorFormat::rgba8: {
      const double q = ref * 255.0;
      const double n = std::nearbyint(q);
      if (std::fabs(q - n) > 1e-9 || n < 0 || n > 255) return false;
      if (output == ColorFormat::rgba8) {
        *raw = static_cast<std::uint32_t>(n);
        return true;
      }
      value = static_cast<float>(n) / 255.0f;
      break;
    }
    case ColorFormat::rgba16f:
      value = static_cast<float>(ref);
      if (static_cast<double>(value) != ref || static_cast<float>(Imath::half(value)) != value)
        return false;
      break;
    case ColorFormat::rgba32f:
      value = static_cast<float>(ref);
      if (static_cast<double>(value) != ref) return false;
      break;
  }
  switch (output) {
    case ColorFormat::rgba8: {
      const float c = std::clamp(value, 0.0f, 1.0f);
      *raw = static_cast<std::uint32_t>(std::floor(c * 255.0f + 0.5f));
      return true;
    }
    case ColorFormat::rgba16f:
      *raw = Imath::half(value).bits();
      return true;
    case ColorFormat::rgba32f:
      *raw = std::bit_cast<std::uint32_t>(value);
      return true;
  }
  return false;
}

void describe(Comparison& cmp, const ConstImageView& out, std::int64_t i, const std::string& what) {
  ++cmp.mismatches;
  if (cmp.mismatches > 6) return;
  const std::int64_t w = std::max<std::int64_t>(out.desc().width, 1);
  std::ostringstream s;
  s << "  pixel " << i << " (x " << i % w << ", y " << i / w << "): " << what << "\n";
  cmp.first += s.str();
}

bool check_sizes(Comparison& cmp, const ConstImageView& out, const ReferenceImage& ref, Range r) {
  if (out.desc().width != ref.width || out.desc().height != ref.height ||
      ref.color.size() != static_cast<std::size_t>(ref.width * ref.height) || r.begin < 0 ||
      r.end > out.desc().pixels() || r.begin > r.end) {
    cmp.mismatches = 1;
    cmp.first = "output " + out.desc().to_string() + " and reference " + std::to_string(ref.width) +
                "x" + std::to_string(ref.height) + " do not match, or range [" +
                std::to_string(r.begin) + ", " + std::to_string(r.end) + ") is outside the image";
    return false;
  }
  return true;
}

}  // namespace

Comparison compare_exact(const ConstImageView& out, const ReferenceImage& ref, Range range,
                         ColorFormat precision) {
  Comparison cmp;
  if (!check_sizes(cmp, out, ref, range)) return cmp;
  const bool depth = out.depth() != nullptr;
  if (depth && ref.depth.size() != ref.color.size()) {
    cmp.mismatches = 1;
    cmp.first = "the output has depth but the reference has none";
    return cmp;
  }
  for (std::int64_t i = range.begin; i < range.end; ++i) {
    ++cmp.compared;
    std::ostringstream bad;
    for (int c = 0; c < 4; ++c) {
      const double r = ref.color[static_cast<std::size_t>(i)][c];
      cmp.max_abs = std::max(cmp.max_abs, std::fabs(channel(out, i, c) - r));
      std::uint32_t want = 0;
      if (!expected_raw(r, precision, out.desc().color, &want)) {
        bad << "channel " << c << ": reference " << r << " not representable in "
            << to_string(precision) << "; ";
      } else if (raw_channel(out, i, c) != want) {
        bad << "channel " << c << ": out " << channel(out, i, c) << " (bits 0x" << std::hex
            << raw_channel(out, i, c) << ") ref " << r << " (bits 0x" << want << std::dec << "); ";
      }
    }
    if (depth) {
      const double rz = ref.depth[static_cast<std::size_t>(i)];
      const float want = std::isnan(rz) ? kEmptyDepth : static_cast<float>(rz);
      const float got = out.depth()[i];
      if (std::bit_cast<std::uint32_t>(got) != std::bit_cast<std::uint32_t>(want))
        bad << "depth: out " << got << " (bits 0x" << std::hex << std::bit_cast<std::uint32_t>(got)
            << ") ref " << want << " (bits 0x" << std::bit_cast<std::uint32_t>(want) << std::dec
            << "); ";
    }
    if (!bad.str().empty()) describe(cmp, out, i, bad.str());
  }
  return cmp;
}

Comparison compare_within(const ConstImageView& out, const ReferenceImage& ref, Range range,
                          double tol, double slack) {
  Comparison cmp;
  if (!check_sizes(cmp, out, ref, range)) return cmp;
  const double limit = tol + slack;
  double sum = 0;
  for (std::int64_t i = range.begin; i < range.end; ++i) {
    ++cmp.compared;
    std::ostringstream bad;
    for (int c = 0; c < 4; ++c) {
      const double o = channel(out, i, c), r = ref.color[static_cast<std::size_t>(i)][c];
      const double e = std::fabs(o - r);
      if (!(e <= limit)) {  // also catches NaN
        bad << "channel " << c << ": out " << o << " ref " << r << " |error| " << e << " > " << tol
            << "; ";
      }
      if (!std::isnan(e)) cmp.max_abs = std::max(cmp.max_abs, e);
      sum += o - r;
    }
    if (!bad.str().empty()) describe(cmp, out, i, bad.str());
  }
  if (cmp.compared > 0) cmp.mean_signed = sum / (4.0 * static_cast<double>(cmp.compared));
  return cmp;
}

testing::AssertionResult matches_reference(const ConstImageView& out, const ReferenceImage& ref,
                                           Range range, Mode mode, ColorFormat precision,
                                           int ranks) {
  // rgba8 values are n / 255 in double on both sides; the slack only absorbs that representation.
  const double slack = 1e-12;
  // z and depth mode select, so they are exact; over mode rounds.
  const Comparison cmp =
      mode != Mode::over
          ? compare_exact(out, ref, range, precision)
          : compare_within(out, ref, range, over_tolerance(ranks, precision, out.desc().color),
                           slack);
  if (cmp.ok()) return testing::AssertionSuccess();
  return testing::AssertionFailure()
         << to_string(mode)
         << (mode != Mode::over ? " mode, bit-exact: " : " mode, within tolerance: ")
         << cmp.summary();
}

int comm_rank(MPI_Comm comm) {
  int r = 0;
  MPI_Comm_rank(comm, &r);
  return r;
}

int comm_size(MPI_Comm comm) {
  int s = 1;
  MPI_Comm_size(comm, &s);
  return s;
}

std::vector<std::string> allgather_strings(MPI_Comm comm, const std::string& s) {
  const int size = comm_size(comm);
  const int len = static_cast<int>(s.size());
  std::vector<int> lens(static_cast<std::size_t>(size)), offs(static_cast<std::size_t>(size));
  MPI_Allgather(&len, 1, MPI_INT, lens.data(), 1, MPI_INT, comm);
  int total = 0;
  for (int r = 0; r < size; ++r) {
    offs[r] = total;
    total += lens[r];
  }
  std::vector<char> all(static_cast<std::size_t>(std::max(total, 1)));
  MPI_Allgatherv(s.data(), len, MPI_CHAR, all.data(), lens.data(), offs.data(), MPI_CHAR, comm);
  std::vector<std::string> out;
  for (int r = 0; r < size; ++r) out.emplace_back(all.data() + offs[r], lens[r]);
  return out;
}

std::vector<Range> allgather_ranges(MPI_Comm comm, Range r) {
  const int size = comm_size(comm);
  const std::int64_t mine[2] = {r.begin, r.end};
  std::vector<std::int64_t> all(2 * static_cast<std::size_t>(size));
  MPI_Allgather(mine, 2, MPI_INT64_T, all.data(), 2, MPI_INT64_T, comm);
  std::vector<Range> out;
  for (int i = 0; i < size; ++i) out.push_back({all[2 * i], all[2 * i + 1]});
  return out;
}

bool all_ranks(MPI_Comm comm, bool v) {
  int mine = v ? 1 : 0, all = 0;
  MPI_Allreduce(&mine, &all, 1, MPI_INT, MPI_MIN, comm);
  return all == 1;
}

}  // namespace numacomp::test
