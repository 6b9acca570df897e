// What a process holds of the operating system, for checking that long runs leave nothing behind:
// resident memory, open file descriptors and memory mappings (a leaked shared-memory window or
// segment is one mapping more). Linux's /proc/self; -1 where it cannot be read.
#pragma once

namespace numacomp {

struct ProcessUsage {
  long resident_kib = -1;  // VmRSS
  long descriptors = -1;   // entries of /proc/self/fd
  long mappings = -1;      // lines of /proc/self/maps
};

ProcessUsage process_usage();

// Entries of a directory other than "." and "..", -1 when it cannot be read.
long directory_entries(const char* path);

}  // namespace numacomp
