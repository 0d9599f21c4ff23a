// Parameter sweeps: one scene run once per value (or per combination of values) of one or more
// parameters, the runs' key metrics in one table, a chart of a metric against the parameter and
// over time, and a contact sheet of the final states (`actspline sweep`, issue 14).
#pragma once

#include "app/schema.hpp"

#include <cstdint>
#include <string>
#include <vector>

namespace actspline::app {

/// One varied parameter: a JSON pointer into the scene and its values, each as the text a
/// `--set pointer=text` line would give (a number, true/false, a quoted string, an array).
struct Vary {
  std::string pointer;
  std::vector<std::string> values;
  /// More pointers that take the same value in each run (both sides' wave frequency): one
  /// parameter of the sweep, set in several places.
  std::vector<std::string> also;
};

/// Parses "/json/pointer=v1,v2,..." (a comma inside [], {} or "" does not split), or
/// "/a,/b=v1,v2,..." for several pointers that take the same values. Throws
/// std::invalid_argument with a one-line message naming `--vary`.
Vary parse_vary(const std::string& arg);

struct SweepOptions {
  std::string scene_file;        ///< the scene every run starts from
  std::vector<std::string> sets; ///< fixed --set overrides, applied before the varied values
  std::vector<Vary> vary;        ///< one run per combination; the last pointer varies fastest
  /// A JSON pointer into each run's report.json ("": /metrics/splines/0/strain, or
  /// /metrics/max_displacement for a scene without splines).
  std::string metric;
  std::string out_dir;
  long steps = -1;              ///< overrides duration / dt when >= 0
  int jobs = 0;                 ///< runs at once; 0: the hardware threads
  std::uint64_t max_memory = 0; ///< per run; 0: default_memory_limit()
  bool progress = false;        ///< a line per finished run on stdout
  bool dry_run = false;         ///< validate every run and list their commands; run nothing
};

/// At most this many runs in one sweep.
inline constexpr int kMaxSweepRuns = 256;

/// A sweep file: {"scene": "bar.json", "vary": [{"pointer": "/...", "values": [...]}, ...],
/// (or "pointers": ["/a", "/b"] for one parameter set in several places)
/// "set": ["/pointer=value", ...], "metric": "/metrics/...", "steps": N, "jobs": N,
/// "description": "..."}; the scene's path is relative to the sweep file. Throws SceneError
/// naming the file and the pointer.
SweepOptions read_sweep_file(const std::string& path);

/// Whether a parsed JSON file is a sweep file (an object with "vary") rather than a scene.
bool is_sweep_file(const json& j);

/// Validates every combination first (a bad value is refused before any run, naming it), then
/// runs them, `jobs` at a time, each like `actspline run` into out_dir/runs/NN/ (report.json,
/// state.json; no figure outputs). Writes out_dir/sweep.json and sweep.csv (per run its values,
/// status, warnings, the metric and key metrics, and the command that reproduces it),
/// out_dir/metric.png (the metric against the first varied parameter, a line per combination
/// of the others), out_dir/metric_over_time.png (when the metric is under /metrics/ and the
/// runs record series) and out_dir/contact_sheet.png (each run's final state, stage d, one box
/// and one energy scale, captioned by its values). Returns sweep.json's content.
json sweep(const SweepOptions& opt);

} // namespace actspline::app
