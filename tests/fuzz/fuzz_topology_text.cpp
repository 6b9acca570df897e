// Topology text (runtime/topology.hpp): Topology::from_text must give a topology or throw
// numacomp::Error for any input, and what it gives must read back from its own to_text().
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "runtime/error.hpp"
#include "runtime/topology.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  numacomp::Topology t;
  try {
    t = numacomp::Topology::from_text(text);
  } catch (const numacomp::Error&) {
    return 0;
  }
  const std::string once = t.to_text();
  const std::string twice = numacomp::Topology::from_text(once).to_text();
  if (once != twice) std::abort();  // a topology must round-trip exactly
  (void)t.tree_text();
  return 0;
}
