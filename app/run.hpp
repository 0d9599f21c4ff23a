// Running a scene: the step loop, its report and its final state.
#pragma once

#include "app/output_spec.hpp"
#include "app/schema.hpp"

#include "core/snapshot.hpp"

#include <atomic>
#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

namespace actspline::app {

struct RunOptions {
  /// Called with the final state's snapshot, before the report is written (a sweep's contact
  /// sheet).
  std::function<void(const Snapshot<2>&)> final_snapshot2;
  std::function<void(const Snapshot<3>&)> final_snapshot3;
  std::string console_name; ///< how warnings name the run on the console ("": the file)
  std::string out_dir;      ///< where report.json and state.json go
  long steps = -1;          ///< overrides the scene's duration / dt when >= 0
  bool progress = false;    ///< progress line on stderr
  std::string run_id;       ///< written into report.json and state.json (OutputDir::run_id)
  std::vector<std::string> removed_temporaries; ///< reported (OutputDir::removed)
  /// Read before every step: once it is true the step loop stops and run() throws Cancelled,
  /// writing nothing more (the studio's newer job, its Stop button and its wall-time limit).
  const std::atomic<bool>* cancel = nullptr;
  /// Called before the first step (step 0) and after every step with the steps done and the
  /// steps the run makes: the studio's progress and snapshots. Read-only.
  std::function<void(const Simulation<2>&, long step, long steps)> observe2;
  std::function<void(const Simulation<3>&, long step, long steps)> observe3;
};

/// A run stopped through RunOptions::cancel: what() says at which step.
struct Cancelled : std::runtime_error {
  using std::runtime_error::runtime_error;
};

/// Runs the scene and writes DIR/report.json (and DIR/state.json), and the figure outputs the
/// scene asks for (app/outputs.hpp; report["rendering"]). Returns the report.
/// On a NumericalError the report says "failed", the last good state is written, and the error
/// is rethrown for the caller to print.
template <int D>
json run(const LoadedScene<D>& scene, const std::string& file, const RunOptions& options);

/// This process's peak resident memory in bytes (VmHWM of /proc/self/status; 0 if unknown).
/// report.json records it as peak_memory_bytes.
double peak_resident_bytes();

/// What a run prints after its one-line result: a few indented lines from its report, per
/// spline its strain, middle-half strain and mean alpha; the body's kinetic energy, momenta,
/// largest displacement and inverted elements; transfer fallbacks; the solver's counts; and how
/// many warnings there are (each was printed on its own line already).
std::string summary(const json& report);

/// Writes text to path via a temporary file and a rename: readers never see half a file.
void write_atomically(const std::string& path, const std::string& text);

/// The end-of-run metrics of a simulation (momentum, energies, spline lengths, ...).
template <int D> json metrics(const Simulation<D>& sim);

/// Positions, velocities and spline points.
template <int D> json state(const Simulation<D>& sim);

/// The solver's counts (factorisations, solves, Newton and CG iterations, ...) and the mean ms
/// per step of the integrate stage's sub-stages: report.json's "solver".
template <int D> json solver_report(const Simulation<D>& sim);

} // namespace actspline::app
