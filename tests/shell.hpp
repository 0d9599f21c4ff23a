// Running a shell command from a test.
#pragma once

#include <cstdio>
#include <string>

namespace test {

/// stdout of a shell command (empty if it could not be started).
inline std::string output_of(const std::string& cmd) {
  std::string out;
  if (FILE* p = ::popen(cmd.c_str(), "r")) {
    char buf[4096];
    for (size_t n; (n = std::fread(buf, 1, sizeof buf, p)) > 0;) out.append(buf, n);
    ::pclose(p);
  }
  return out;
}

} // namespace test
