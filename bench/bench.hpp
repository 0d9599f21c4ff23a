// Benchmarks: `actspline bench [--quick] [--only NAME[,NAME]] --out DIR`.
//
// Each suite measures one thing the project claims (run time against error, stage timing,
// stability, the savings of skipped work, ...), writes DIR/<suite>.json (and charts under
// DIR/<suite>/), and returns a summary for DIR/bench.json. Suites register themselves with
// ACTSPLINE_BENCH_SUITE in their own .cpp file; the bench library is an object library, so every
// suite linked into `actspline` is there. Timings are medians and quartiles from one run on a
// shared machine: compare ratios, not absolute numbers. `--quick` runs a reduced sweep that
// checks the shape of the output (CI smoke test), never a timing.
#pragma once

#include "app/schema.hpp"
#include "core/simulation.hpp"

#include <chrono>
#include <functional>
#include <string>
#include <vector>

namespace actspline::bench {

using json = app::json;

struct Options {
  bool quick = false;
  std::string out_dir = "out/bench";
  std::string source_dir; ///< repository root (lessons/ live there)
  bool progress = false;  ///< progress lines on stderr
};

struct Suite {
  std::string name, what;
  std::function<json(const Options&)> run;
};

/// Every registered suite, in name order.
std::vector<Suite>& suites();

struct Register {
  Register(std::string name, std::string what, std::function<json(const Options&)> run);
};
#define ACTSPLINE_BENCH_SUITE(id, what, fn)                                                        \
  static const ::actspline::bench::Register actspline_bench_register_##id(#id, what, fn)

/// Runs the named suites (all when `only` is empty) and writes DIR/bench.json with each suite's
/// summary and wall time. Throws std::runtime_error naming an unknown suite.
json run_suites(const Options& opt, const std::vector<std::string>& only);

// --- Helpers shared by the suites ---

struct Quartiles {
  double q1 = 0, median = 0, q3 = 0;
};
Quartiles quartiles(std::vector<double> v);
json to_json(const Quartiles& q);

/// Wall-clock seconds since construction.
class Stopwatch {
public:
  Stopwatch() : t0_(std::chrono::steady_clock::now()) {}
  double seconds() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0_).count();
  }

private:
  std::chrono::steady_clock::time_point t0_;
};

/// Per-step times of a run, in ms: the whole step (wall clock around it) and each stage (the
/// simulation's stage clock, DESIGN.md §2).
struct StepTimes {
  std::vector<double> step_ms, stage_ms[kStageCount];
  /// Times one call of `step` (sim.step() and whatever belongs to the step, e.g. a controller).
  template <int D, class Step> void time(const Simulation<D>& sim, Step&& step) {
    const auto before = sim.timing().seconds;
    const Stopwatch sw;
    step();
    step_ms.push_back(1e3 * sw.seconds());
    const auto& after = sim.timing().seconds;
    for (int s = 0; s < kStageCount; ++s) stage_ms[s].push_back(1e3 * (after[s] - before[s]));
  }
};

/// Reads a lesson scene (relative to the repository root), e.g.
/// "lessons/01-contracting-bar/bar.json".
json lesson(const Options& opt, const std::string& relative);

/// Writes DIR/<name> atomically (creating DIR), pretty-printed; returns the path.
std::string write_json(const Options& opt, const std::string& name, const json& j);

/// Prints a line on stderr when opt.progress.
void progress(const Options& opt, const std::string& line);

} // namespace actspline::bench
