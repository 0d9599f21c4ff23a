#include "app/output_dir.hpp"

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <random>
#include <regex>

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

namespace actspline::app {

namespace fs = std::filesystem;

bool is_temporary_name(const std::string& name) {
  static const std::regex re(R"(^\..*\.tmp[0-9]+(\.[A-Za-z0-9]+)?$)");
  return std::regex_match(name, re);
}

std::vector<std::string>& written_files() {
  static std::vector<std::string> files;
  return files;
}

OutputDir::OutputDir(const std::string& dir) : dir_(dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec || !fs::is_directory(dir))
    throw OutputError("--out " + dir + ": cannot create the directory (" +
                      (ec ? ec.message() : std::string("a file of that name exists")) + ")");
  const std::string lock = dir + "/.actspline.lock";
  fd_ = ::open(lock.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd_ < 0)
    throw OutputError("--out " + dir + ": cannot write into the directory (" +
                      std::strerror(errno) + ")");
  if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
    char pid[32] = {};
    const ssize_t n = ::pread(fd_, pid, sizeof pid - 1, 0);
    ::close(fd_);
    fd_ = -1;
    throw OutputError("--out " + dir + ": another actspline run" +
                      (n > 0 ? " (pid " + std::string(pid, size_t(n)) + ")" : std::string()) +
                      " is writing into it; wait for it to finish or choose another --out");
  }
  const std::string me = std::to_string(::getpid());
  if (::ftruncate(fd_, 0) != 0 || ::pwrite(fd_, me.data(), me.size(), 0) < 0) {
    // (the pid is only for the message of a second run)
  }
  // Leftover temporaries of killed runs, in the directory and its output subdirectories: with
  // the lock held, no live run is writing them.
  for (const char* sub : {"", "/figures", "/frames", "/charts", "/vtk"}) {
    const fs::path d = dir + sub;
    if (!fs::is_directory(d, ec)) continue;
    for (const auto& e : fs::directory_iterator(d, ec))
      if (e.is_regular_file(ec) && is_temporary_name(e.path().filename().string())) {
        if (fs::remove(e.path(), ec)) removed_.push_back(e.path().string());
      }
  }
  // The report of an earlier run goes first: until this run writes its own (last of all), the
  // directory has no report, so none can stand beside this run's state.
  fs::remove(dir + "/report.json", ec);
  // A run id: the time and 32 random bits.
  std::random_device rd;
  const auto now = std::chrono::system_clock::now().time_since_epoch();
  char id[64];
  std::snprintf(
      id, sizeof id, "%lld-%08x",
      static_cast<long long>(std::chrono::duration_cast<std::chrono::milliseconds>(now).count()),
      static_cast<unsigned>(rd()));
  run_id_ = id;
}

OutputDir::~OutputDir() {
  if (fd_ >= 0) ::close(fd_); // releases the lock
}

} // namespace actspline::app
