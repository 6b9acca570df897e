// The one configuration object, so that every setting has one place to be read, named and
// printed: read once from the environment, overridden by command-line flags in the apps, passed
// explicitly to whatever needs it. No other code calls getenv.
#pragma once

#include <optional>
#include <string>

namespace numacomp {

struct Config {
  std::string transport = "auto";  // NUMACOMP_TRANSPORT: auto | mpi | shm | cuda
  std::string strategy = "auto";   // NUMACOMP_STRATEGY: default strategy for the apps
  std::string topology_file;   // NUMACOMP_TOPOLOGY: hwloc XML to plan for instead of this machine
  int virtual_hosts = 0;       // NUMACOMP_VIRTUAL_HOSTS: split one host's ranks into N hosts
  double timeout_s = 120;      // NUMACOMP_TIMEOUT: seconds a rank waits on a peer before failing
  bool log_transport = false;  // NUMACOMP_LOG_TRANSPORT=1: print the transport chosen per pair
  int threads = 0;  // NUMACOMP_THREADS: threads a rank composites with; 0 = the cores it has

  // IceT's own variables, as set (an empty value included): the IceT layer parses and checks them
  // when a context is created, as IceT does, and reports a bad value as an IceT error.
  std::optional<std::string> icet_magic_k;          // ICET_MAGIC_K
  std::optional<std::string> icet_max_image_split;  // ICET_MAX_IMAGE_SPLIT

  // The process environment, read on first use.
  static const Config& environment();
  std::string to_text() const;
};

}  // namespace numacomp
