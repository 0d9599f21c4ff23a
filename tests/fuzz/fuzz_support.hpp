// What the fuzz targets share (tests/fuzz/README.md): the input as an in-memory file, and the
// rule for what counts as a finding.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <string>
#include <sys/mman.h>
#include <unistd.h>

namespace actspline::fuzz {

/// The fuzzer's bytes as a regular file (memfd) named /proc/self/fd/N, for readers that take a
/// path; rewritten for every input.
class MemoryFile {
public:
  MemoryFile() : fd_(memfd_create("actspline-fuzz", 0)) {
    if (fd_ < 0) std::abort();
    path_ = "/proc/self/fd/" + std::to_string(fd_);
  }
  const std::string& write(const std::uint8_t* data, std::size_t size) {
    if (ftruncate(fd_, 0) != 0 || lseek(fd_, 0, SEEK_SET) != 0) std::abort();
    for (std::size_t done = 0; done < size;) {
      const ssize_t n = ::write(fd_, data + done, size - done);
      if (n <= 0) std::abort();
      done += std::size_t(n);
    }
    return path_;
  }

private:
  int fd_;
  std::string path_;
};

/// An expected rejection is a std::runtime_error (SceneError, actspline::Error, NumericalError,
/// the strict JSON errors) whose message is one non-empty line. Anything else that escapes a
/// target is a finding: the target aborts, so libFuzzer saves the input.
inline void check_message(const std::runtime_error& e) {
  const std::string m = e.what();
  bool control = false; // a newline, a tab, any control character breaks "one line"
  for (const char c : m) control = control || static_cast<unsigned char>(c) < 0x20;
  if (m.empty() || control) {
    std::fprintf(stderr, "finding: an error message that is not one line: [%s]\n", m.c_str());
    std::abort();
  }
}

} // namespace actspline::fuzz
