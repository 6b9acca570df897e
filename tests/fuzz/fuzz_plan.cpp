// Plan text (collectives/plan.hpp): parse_plan must give a Plan or throw numacomp::Error for any
// input, and a parsed plan that validates must read back from its own to_text() unchanged.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "collectives/plan.hpp"
#include "runtime/error.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  numacomp::Plan plan;
  try {
    plan = numacomp::parse_plan(text);
  } catch (const numacomp::Error&) {
    return 0;
  }
  try {
    plan.validate();
  } catch (const numacomp::Error&) {
    return 0;
  }
  const std::string once = plan.to_text();
  const std::string twice = numacomp::parse_plan(once).to_text();
  if (once != twice) std::abort();  // a valid plan must round-trip exactly
  return 0;
}
