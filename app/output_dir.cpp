#include "app/output_dir.hpp"

#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <regex>

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

namespace actspline::app {

namespace fs = std::filesystem;

bool is_temporary_name(const std::string& name) {
  static const std::regex re(R"(^\..*\.actspline-tmp[0-9]+(-[0-9]+)?(\.[A-Za-z0-9]+)?$)");
  return std::regex_match(name, re);
}

std::vector<std::string>& written_files() {
  static std::vector<std::string> files;
  return files;
}

void record_written(const std::string& path) {
  // Runs of a sweep write from several threads.
  static std::mutex m;
  const std::lock_guard<std::mutex> lock(m);
  written_files().push_back(path);
}

OutputDir::OutputDir(const std::string& dir, bool for_run) : dir_(dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec || !fs::is_directory(dir))
    throw OutputError("--out " + dir + ": cannot create the directory (" +
                      (ec ? ec.message() : std::string("a file of that name exists")) + ")");
  const std::string lock = dir + "/.actspline.lock";
  // Not through a symbolic link, and only a regular file: the lock file is written to.
  fd_ = ::open(lock.c_str(), O_RDWR | O_CREAT | O_CLOEXEC | O_NOFOLLOW | O_NONBLOCK, 0644);
  if (fd_ < 0)
    throw OutputError("--out " + dir + ": cannot open its lock file .actspline.lock (" +
                      std::strerror(errno) + ")");
  struct stat st {};
  if (::fstat(fd_, &st) != 0 || !S_ISREG(st.st_mode)) {
    ::close(fd_);
    fd_ = -1;
    throw OutputError("--out " + dir + ": .actspline.lock is not a regular file; remove it");
  }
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
    for (fs::directory_iterator it(d, ec), end; !ec && it != end; it.increment(ec))
      if (it->is_regular_file(ec) && is_temporary_name(it->path().filename().string())) {
        if (fs::remove(it->path(), ec)) removed_.push_back(it->path().string());
      }
    ec.clear();
  }
  // The report of an earlier run goes first: until this run writes its own (last of all), the
  // directory has no report, so none can stand beside this run's state.
  if (for_run) fs::remove(dir + "/report.json", ec);
  // A run id: the time in milliseconds, the pid and a counter (unique on this machine).
  static std::atomic<int> count{0}; // (runs of a sweep start in parallel threads)
  const auto now = std::chrono::system_clock::now().time_since_epoch();
  char id[64];
  std::snprintf(
      id, sizeof id, "%lld-%d-%d",
      static_cast<long long>(std::chrono::duration_cast<std::chrono::milliseconds>(now).count()),
      int(::getpid()), ++count);
  run_id_ = id;
}

OutputDir::~OutputDir() {
  if (fd_ >= 0) ::close(fd_); // releases the lock
}

} // namespace actspline::app
