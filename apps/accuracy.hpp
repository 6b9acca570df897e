// `numacomp bench --accuracy`: what each precision choice costs in error and gains in time.
//
// Every variant (a working precision, optionally with a narrower wire colour format, quantised
// wire depth, the opaque RGB wire or the sparse encoding) composites the same per-rank inputs of
// the same scene (apps/accuracy_scenes.hpp) with the same strategy and ranks. For each the root
// prints, side by side: time (median over frames of the max over ranks, compositing and gather),
// bytes sent per frame (all ranks), and the error of the gathered result (in the variant's
// narrowest colour format, the one that bounds its information) against the float64
// serial reference (runtime/reference.hpp) in two ways:
//  - total: against the composite of the float32 inputs in double, so it includes rounding the
//    inputs to the variant's formats (what a user trading precision for time gets);
//  - compositing: against the reference of the inputs rounded to the variant's narrowest colour
//    format, i.e. the error the blends themselves add (0 in z mode unless a winner changed).
// It writes the table as JSON (--json) and a PNG plot of RMSE against time (--plot).
//
// The reference is computed on the root one band of rows at a time, regenerating every rank's
// input band (scenes are pure functions of rank and pixel), so the check fits in memory at
// 8192x8192. Variants are timed interleaved, frame by frame with the starting variant rotating
// (machine noise then falls on all alike), when they fit in --memory-mib per rank together;
// otherwise one after another, each checked and freed before the next.
#pragma once

#include <mpi.h>

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <CLI/CLI.hpp>

#include "collectives/sparse.hpp"
#include "runtime/image.hpp"
#include "runtime/operators.hpp"

namespace numacomp::apps {

// One variant: "PRECISION[/wire=FORMAT][/depth=u16|u24][/opaque][/sparse]", e.g. "rgba8",
// "rgba32f/wire=rgba16f", "rgba32f/depth=u16", "rgba8/opaque/sparse". depth= and opaque apply to
// z mode only (an over-mode scene skips such variants and says so).
struct AccuracyVariant {
  ColorFormat precision = ColorFormat::rgba32f;
  std::optional<ColorFormat> wire;  // narrower colour on the wire (CompositeOptions::wire_color)
  DepthWire depth = DepthWire::f32;
  bool opaque = false;
  bool sparse = false;

  // The narrowest colour format the pixels pass through (what the inputs are rounded to).
  ColorFormat narrowest() const { return wire ? *wire : precision; }
  bool z_only() const { return depth != DepthWire::f32 || opaque; }
  std::string label() const;  // the canonical spelling, parse_accuracy_variant(label()) == *this
  bool operator==(const AccuracyVariant&) const = default;
};
AccuracyVariant parse_accuracy_variant(std::string_view s);  // throws Error naming the bad part
// The default set for a mode: every precision, the wire narrowings, and in z mode the quantised
// depths and the cheapest combination.
std::vector<AccuracyVariant> default_accuracy_variants(Mode mode);

struct AccuracyOptions {
  std::int64_t width = 256, height = 256;
  std::vector<std::string> scenes{"random", "volume", "mesh"};  // entries may be comma lists
  std::vector<std::string> variants;  // entries may be comma lists; empty: the defaults per mode
  std::string strategy = "auto";
  std::string transport;  // empty: the environment's (NUMACOMP_TRANSPORT)
  int frames = 10, warmup = 2;
  int root = 0;
  std::uint32_t seed = 1;
  std::string json;          // results as JSON (root)
  std::string plot;          // PNG plot of error against time (root)
  bool check = true;         // false: time only, no reference (--no-check)
  double memory_mib = 2048;  // per rank, for timing every variant of a scene interleaved
};

// Adds the options of the accuracy bench to `sub`. With `common` also those that `numacomp bench`
// already has (--width, --height, --frames, --warmup, --strategy, --transport, --root, --seed,
// --json); without it only --scene, --variant, --plot, --no-check and --memory-mib, so bench can
// add them next to its own and copy its values over.
void add_accuracy_options(CLI::App* sub, AccuracyOptions& o, bool common);

// Runs the accuracy bench on every rank of comm (collective); the root prints the table and writes
// the files. Bad options give every rank the same CollectiveError. Returns 0.
int run_accuracy_bench(MPI_Comm comm, const AccuracyOptions& o);

}  // namespace numacomp::apps
