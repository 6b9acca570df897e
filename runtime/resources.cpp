#include "runtime/resources.hpp"

#include <dirent.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>

namespace numacomp {

namespace {

long resident_kib() {
  std::FILE* f = std::fopen("/proc/self/status", "r");
  if (!f) return -1;
  char line[256];
  long kib = -1;
  while (std::fgets(line, sizeof line, f))
    if (std::strncmp(line, "VmRSS:", 6) == 0) kib = std::strtol(line + 6, nullptr, 10);
  std::fclose(f);
  return kib;
}

long lines(const char* path) {
  std::FILE* f = std::fopen(path, "r");
  if (!f) return -1;
  long n = 0;
  for (int c; (c = std::fgetc(f)) != EOF;) n += c == '\n';
  std::fclose(f);
  return n;
}

}  // namespace

long directory_entries(const char* path) {
  DIR* d = opendir(path);
  if (!d) return -1;
  long n = 0;
  while (const dirent* e = readdir(d))
    if (std::strcmp(e->d_name, ".") != 0 && std::strcmp(e->d_name, "..") != 0) ++n;
  closedir(d);
  return n;
}

ProcessUsage process_usage() {
  ProcessUsage u;
  u.resident_kib = resident_kib();
  // The listing holds the descriptor that reads it.
  const long fds = directory_entries("/proc/self/fd");
  u.descriptors = fds < 0 ? -1 : fds - 1;
  u.mappings = lines("/proc/self/maps");
  return u;
}

}  // namespace numacomp
