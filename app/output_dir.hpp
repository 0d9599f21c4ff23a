// The --out directory of a run, and failures to write into it.
//
// A run's report.json and state.json belong together: both carry the run's `run_id`, the state
// is written first and the report last (the report is the commit record: a reader that finds
// both checks that the ids agree), and a run that writes no state removes an older state.json
// so that no report ever stands beside another run's state. A second run into the same
// directory while one is writing is refused (an flock on DIR/.actspline.lock, which the kernel
// releases even when a run is killed), and the temporary files a killed run left behind are
// removed by the next run into that directory.
#pragma once

#include <stdexcept>
#include <string>
#include <vector>

namespace actspline::app {

/// An output that could not be written (exit status 1): names --out or the file.
struct OutputError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

class OutputDir {
public:
  /// Creates `dir` (and parents), takes its lock, removes leftover temporaries and the earlier
  /// run's report.json (this run writes its own last). Throws
  /// OutputError naming --out when it cannot, or when another run holds the lock.
  /// `for_run` false (a figure): the lock and the clean-up only, the report stays.
  explicit OutputDir(const std::string& dir, bool for_run = true);
  ~OutputDir();
  OutputDir(const OutputDir&) = delete;
  OutputDir& operator=(const OutputDir&) = delete;

  const std::string& run_id() const { return run_id_; }
  /// Paths of the temporary files of earlier runs that were removed.
  const std::vector<std::string>& removed() const { return removed_; }

private:
  std::string dir_, run_id_;
  std::vector<std::string> removed_;
  int fd_ = -1;
};

/// Whether `name` is a temporary file of write_file_atomically: ".STEM.actspline-tmpPID.EXT".
bool is_temporary_name(const std::string& name);

/// The files this process has written (renamed into place) so far, in order.
std::vector<std::string>& written_files();
/// Appends to written_files(), from any thread.
void record_written(const std::string& path);

} // namespace actspline::app
