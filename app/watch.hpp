// Watch mode (`actspline watch`, issue 14): the scene runs again whenever its file is saved, and
// an auto-refreshing page shows the latest figures and summary. A bad edit shows its one-line
// error on the page and keeps the last good result.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace actspline::app {

struct WatchOptions {
  std::string scene_file, out_dir;
  std::vector<std::string> sets; ///< --set overrides, applied to every run
  long steps = -1;               ///< overrides duration / dt when >= 0
  double poll_s = 0.25;          ///< how often the file's time stamp is read [s]
  long max_runs = 0;             ///< stop after this many runs (0: until interrupted)
  std::uint64_t max_memory = 0;  ///< 0: default_memory_limit()
  bool quiet = false;            ///< no line per run on stdout
};

/// Runs the scene now and after every save (a changed modification time or size that then
/// stays the same for one poll), like `actspline run` into out_dir/run-a or run-b (in turn, never
/// into the last good run's), adding a four-panel figure
/// at the end when the scene asks for none. After each run it writes out_dir/watch.html (reloads
/// itself every second: the status, the summary, every figure, time-lapse and chart of the
/// last good run) and out_dir/watch.json (runs so far, status "ok", "error" or "failed", the
/// error, the last good run). Returns when max_runs runs were made or on SIGINT / SIGTERM.
void watch(const WatchOptions& opt);

/// The page of watch.html for a status (exposed for tests): HTML-escaped text throughout.
std::string watch_page(const std::string& scene, const std::string& status,
                       const std::string& message, const std::string& summary,
                       const std::vector<std::string>& images, const std::string& dir,
                       bool flipbook, long run, long good_run);

} // namespace actspline::app
