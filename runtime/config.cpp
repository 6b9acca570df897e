#include "runtime/config.hpp"

#include <cstdlib>
#include <string>

#include "runtime/error.hpp"

namespace numacomp {

namespace {

Config read_environment() {
  Config c;
  auto get = [](const char* name) -> const char* {
    const char* v = std::getenv(name);
    return v && *v ? v : nullptr;
  };
  if (const char* v = get("NUMACOMP_TRANSPORT")) c.transport = v;
  if (const char* v = get("NUMACOMP_STRATEGY")) c.strategy = v;
  if (const char* v = get("NUMACOMP_TOPOLOGY")) c.topology_file = v;
  try {
    if (const char* v = get("NUMACOMP_VIRTUAL_HOSTS")) c.virtual_hosts = std::stoi(v);
    if (const char* v = get("NUMACOMP_TIMEOUT")) c.timeout_s = std::stod(v);
    if (const char* v = get("NUMACOMP_THREADS")) c.threads = std::stoi(v);
  } catch (const std::exception&) {
    throw Error("NUMACOMP_VIRTUAL_HOSTS, NUMACOMP_TIMEOUT and NUMACOMP_THREADS must be numbers");
  }
  if (c.threads < 0)
    throw Error("NUMACOMP_THREADS must be 0 (the cores each rank has) or positive, not " +
                std::to_string(c.threads));
  if (const char* v = get("NUMACOMP_LOG_TRANSPORT")) c.log_transport = std::string(v) != "0";
  // Unlike ours, IceT's variables count when set to the empty string (IceT rejects that value).
  if (const char* v = std::getenv("ICET_MAGIC_K")) c.icet_magic_k = v;
  if (const char* v = std::getenv("ICET_MAX_IMAGE_SPLIT")) c.icet_max_image_split = v;
  return c;
}

}  // namespace

const Config& Config::environment() {
  static const Config c = read_environment();
  return c;
}

std::string Config::to_text() const {
  return "transport=" + transport + " strategy=" + strategy +
         " topology=" + (topology_file.empty() ? "(this machine)" : topology_file) +
         " virtual_hosts=" + std::to_string(virtual_hosts) +
         " timeout_s=" + std::to_string(timeout_s) +
         " log_transport=" + (log_transport ? "1" : "0") + " threads=" + std::to_string(threads);
}

}  // namespace numacomp
