// Small helpers the subcommands share: per-frame statistics, atomic text files, the {rank}
// pattern, and k-vector formatting. Header-only so adding a subcommand needs no build change.
#pragma once

#include <mpi.h>

#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "collectives/compositor.hpp"
#include "collectives/plan.hpp"
#include "runtime/error.hpp"
#include "runtime/image_io.hpp"

namespace numacomp::apps {

// Median of a sample (mean of the two middle values for an even count); 0 for no samples.
inline double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const std::size_t m = v.size() / 2;
  return v.size() % 2 ? v[m] : 0.5 * (v[m - 1] + v[m]);
}

inline double minimum(const std::vector<double>& v) {
  return v.empty() ? 0 : *std::min_element(v.begin(), v.end());
}

// Frame statistics already reduced over ranks (reduce_stats: max of times, sum of bytes), one
// entry per frame, summarised as the median over frames.
struct FrameSeries {
  std::vector<double> composite_ms, gather_ms, frame_ms;
  std::vector<std::uint64_t> bytes_sent;

  // Room for `frames` entries, touched now: appending them later neither allocates nor grows the
  // resident memory that a long run is checked by.
  void reserve(std::size_t frames) {
    for (auto* v : {&composite_ms, &gather_ms, &frame_ms}) {
      v->resize(frames);
      v->clear();
    }
    bytes_sent.resize(frames);
    bytes_sent.clear();
  }
  void add(const FrameStats& s) {
    composite_ms.push_back(s.composite_ms);
    gather_ms.push_back(s.gather_ms);
    frame_ms.push_back(s.frame_ms);
    bytes_sent.push_back(s.bytes_sent);
  }
  std::size_t frames() const { return composite_ms.size(); }
  double composite_median() const { return median(composite_ms); }
  double gather_median() const { return median(gather_ms); }
  // Median over frames of the whole frame (the slowest rank's composite plus gather), which is
  // what a bound on the frame's memory traffic compares with.
  double frame_median() const { return median(frame_ms); }
  // Bytes per frame. A plan sends the same bytes every frame; the median guards against a
  // transport that, say, sends a one-off handshake in the first frame.
  std::uint64_t bytes_per_frame() const {
    std::vector<double> b(bytes_sent.begin(), bytes_sent.end());
    return static_cast<std::uint64_t>(median(b));
  }
};

// "{rank}" in a pattern becomes the rank number (every occurrence).
inline std::string replace_rank(std::string pattern, int rank) {
  const std::string key = "{rank}", value = std::to_string(rank);
  for (std::size_t at = pattern.find(key); at != std::string::npos;
       at = pattern.find(key, at + value.size()))
    pattern.replace(at, key.size(), value);
  return pattern;
}

inline std::string k_to_string(const std::vector<int>& k) {
  std::string s = "[";
  s += join_ints(k);
  s += ']';
  return s;
}

// A plan's k-vector, and "root" for the plan that blends everything on the root.
inline std::string plan_label(const Plan& plan) {
  return plan.onto_root() ? "[" + std::to_string(plan.ranks) + "] root" : k_to_string(plan.k);
}

// What a k-vector amounts to at P ranks, for summaries: binary swap, direct send or radix-k.
inline std::string k_description(const std::vector<int>& k, int ranks) {
  if (k.empty()) return "single rank";
  int prod = 1;
  bool all2 = true;
  for (int f : k) {
    prod *= f;
    all2 = all2 && f == 2;
  }
  std::string s = k.size() == 1 ? "direct send" : all2 ? "binary swap" : "radix-k";
  if (prod < ranks) s += ", " + std::to_string(ranks - prod) + " rank(s) folded";
  return s;
}
inline std::string k_description(const Plan& plan) {
  return plan.onto_root() ? "every image blended on the root" : k_description(plan.k, plan.ranks);
}

// Checks that `path` could be created: its directory exists. Cheap, so commands call it before
// expensive work to fail early with a clear message.
inline void check_output_path(const std::string& path, const std::string& what) {
  if (path.empty()) throw Error(what + ": empty file name");
  const std::filesystem::path parent = std::filesystem::path(path).parent_path();
  std::error_code ec;
  if (!parent.empty() && !std::filesystem::is_directory(parent, ec))
    throw Error("cannot write " + what + " " + path + ": directory " + parent.string() +
                " does not exist");
}

// Writes text to path through a temporary file in the same directory and a rename, so readers see
// the whole file or none. Throws Error naming the file.
inline void write_text_atomically(const std::string& path, const std::string& text) {
  check_output_path(path, "file");
  write_file_atomically(path, [&](const std::string& tmp) {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out << text;
    out.close();
    if (!out) throw Error("write failed");
  });
}

inline void write_json_atomically(const std::string& path, const nlohmann::json& j) {
  write_text_atomically(path, j.dump(2) + "\n");
}

inline int comm_rank(MPI_Comm c) {
  int r = 0;
  MPI_Comm_rank(c, &r);
  return r;
}
inline int comm_size(MPI_Comm c) {
  int s = 1;
  MPI_Comm_size(c, &s);
  return s;
}

// Splits comma-separated option values ("a,b" "c" -> a, b, c); an empty entry is an Error naming
// the option.
inline std::vector<std::string> split_list(const std::vector<std::string>& args, const char* what) {
  std::vector<std::string> out;
  for (const std::string& arg : args) {
    std::size_t at = 0;
    while (at <= arg.size()) {
      std::size_t comma = arg.find(',', at);
      if (comma == std::string::npos) comma = arg.size();
      if (comma == at) throw Error(std::string("empty entry in ") + what + " list '" + arg + "'");
      out.push_back(arg.substr(at, comma - at));
      at = comma + 1;
    }
  }
  return out;
}

}  // namespace numacomp::apps
