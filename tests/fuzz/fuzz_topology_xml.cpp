// hwloc XML (runtime/topology.hpp): load_machine_xml_text hands the bytes to hwloc's XML reader
// (hwloc_topology_set_xmlbuffer) and walks the tree it builds; any input must give a topology or
// throw numacomp::Error, and the topology must round-trip through its text form.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "runtime/error.hpp"
#include "runtime/topology.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view xml(reinterpret_cast<const char*>(data), size);
  numacomp::Topology t;
  try {
    t = numacomp::load_machine_xml_text(xml);
  } catch (const numacomp::Error&) {
    return 0;
  }
  const std::string once = t.to_text();
  if (numacomp::Topology::from_text(once).to_text() != once) std::abort();
  return 0;
}
