#include "collectives/bound.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "runtime/error.hpp"

namespace numacomp {

namespace {

// Bytes of `pixels` pixels of which the fraction `a` is stored, at `bpp` bytes each.
std::uint64_t bytes(std::int64_t pixels, double a, std::size_t bpp) {
  return static_cast<std::uint64_t>(
      std::llround(static_cast<double>(pixels) * a * static_cast<double>(bpp)));
}

// The active fraction of a blend of operands with fractions a and b (independent, see the header).
double either(double a, double b) {
  return a + b - a * b;
}

}  // namespace

std::uint64_t FrameTraffic::total() const {
  std::uint64_t t = 0;
  for (const RankTraffic& r : rank) t += r.touched();
  return t;
}

std::uint64_t FrameTraffic::max_rank() const {
  std::uint64_t m = 0;
  for (const RankTraffic& r : rank) m = std::max(m, r.touched());
  return m;
}

FrameTraffic frame_traffic(const Plan& plan, const std::vector<double>& active,
                           const TrafficOptions& o) {
  const int P = plan.ranks;
  if (static_cast<int>(active.size()) != P)
    throw Error("frame_traffic: " + std::to_string(active.size()) + " active fractions for " +
                std::to_string(P) + " ranks");
  for (double a : active)
    if (!(a >= 0 && a <= 1)) throw Error("frame_traffic: active fractions must lie in [0, 1]");
  if (o.gather && (o.root < 0 || o.root >= P))
    throw Error("frame_traffic: root " + std::to_string(o.root) + " is not a rank");

  const WireFormat& w = o.wire;
  const bool sparse = o.encoding == Encoding::sparse;
  const std::int64_t n = plan.pixels;
  // Bytes per pixel: the input as the load reads it (depth mode reads no colour, over mode no
  // depth), the working image (depth is stored as float even when it travels quantised), the
  // rounds' wire, the result's wire (without depth when the output takes none, as
  // Compositor::result_wire) and the output.
  const std::size_t in_bpp = (w.has_color ? bytes_per_pixel(o.input_color) : 0) +
                             (w.has_depth && o.input_depth ? sizeof(float) : 0);
  const std::size_t work_bpp =
      (w.has_color ? bytes_per_pixel(w.work) : 0) + (w.has_depth ? sizeof(float) : 0);
  WireFormat g = w;
  if (!(o.output_depth && w.mode != Mode::over) && w.mode != Mode::depth) {
    g.has_depth = false;
    g.alpha = true;
  }
  const std::size_t wire_bpp = w.pixel_bytes(), result_bpp = g.pixel_bytes();
  const std::size_t out_bpp =
      bytes_per_pixel(o.output_color) + (o.output_depth ? sizeof(float) : 0);

  FrameTraffic t;
  t.rank.resize(static_cast<std::size_t>(P));
  // Each rank's accumulator fraction: what is active in the range it holds. Dense counts all.
  std::vector<double> a(static_cast<std::size_t>(P), 1.0);
  if (sparse) a = active;
  auto at = [](auto& v, int r) -> auto& {
    return v[static_cast<std::size_t>(r)];
  };

  // z and depth mode need the colour of fragments only (the depth tells where they are), unless
  // the colour is a float format, whose every value the load checks for NaN and infinity.
  const std::size_t in_depth_bpp = w.has_depth && o.input_depth ? sizeof(float) : 0;
  const bool fragments_only = in_depth_bpp > 0 && o.input_color == ColorFormat::rgba8;
  for (int r = 0; r < P; ++r) {
    at(t.rank, r).input_read = fragments_only ? bytes(n, 1.0, in_depth_bpp) +
                                                    bytes(n, at(active, r), in_bpp - in_depth_bpp)
                                              : bytes(n, 1.0, in_bpp);
    at(t.rank, r).load_written = o.lent ? 0 : bytes(n, at(a, r), work_bpp);
  }
  // The fold: the receiver blends its partner's whole image into its own.
  for (int r = 0; r < P; ++r) {
    const RankPlan& rp = at(plan.rank, r);
    if (rp.fold != RankPlan::Fold::receive) continue;
    const double merged = either(at(a, r), at(a, rp.fold_peer));
    RankTraffic& rt = at(t.rank, r);
    rt.blend_read += bytes(n, at(a, r), work_bpp) + bytes(n, at(a, rp.fold_peer), wire_bpp);
    rt.blend_written += bytes(n, merged, work_bpp);
    at(a, r) = merged;
  }
  // The rounds: every member of a group ends up holding the blend of the whole group's ranges.
  for (int i = 0; i < plan.rounds(); ++i) {
    std::vector<double> next = a;
    for (int r = 0; r < P; ++r) {
      const RankPlan& rp = at(plan.rank, r);
      if (i >= static_cast<int>(rp.rounds.size())) continue;
      const Round& rd = rp.rounds[static_cast<std::size_t>(i)];
      const std::int64_t m = rd.pieces[static_cast<std::size_t>(rd.position)].size();
      double merged = at(a, r);
      RankTraffic& rt = at(t.rank, r);
      rt.blend_read += bytes(m, at(a, r), work_bpp);
      for (int peer : rd.group) {
        if (peer == r) continue;
        rt.blend_read += bytes(m, at(a, peer), wire_bpp);
        merged = either(merged, at(a, peer));
      }
      rt.blend_written += bytes(m, merged, work_bpp);
      at(next, r) = merged;
    }
    a = next;
  }
  // The result: each holder's range once to the output.
  for (int r = 0; r < P; ++r) {
    const std::int64_t m = at(plan.rank, r).result.size();
    if (m == 0) continue;
    const bool own = !o.gather || o.lent_result;  // the holder writes its part itself
    RankTraffic& reader = at(t.rank, own ? r : o.root);
    reader.gather_read += bytes(m, at(a, r), result_bpp);
    if (own) reader.gather_written += bytes(m, 1.0, out_bpp);
  }
  if (o.gather && !o.lent_result) at(t.rank, o.root).gather_written += bytes(n, 1.0, out_bpp);
  return t;
}

Bound frame_bound(const FrameTraffic& traffic, const Bandwidth& bw) {
  Bound b;
  if (bw.single > 0) b.single_ms = static_cast<double>(traffic.max_rank()) / bw.single * 1e3;
  if (bw.aggregate > 0) b.aggregate_ms = static_cast<double>(traffic.total()) / bw.aggregate * 1e3;
  return b;
}

}  // namespace numacomp
