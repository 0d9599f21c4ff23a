// Shared helper of the output tests: a report without what differs from run to run.
#pragma once

#include "app/schema.hpp"

namespace actspline::test {

/// The report without its timings and the records of what was drawn or written, so that two
/// runs of one scene compare equal exactly when their physics does.
inline app::json comparable(app::json r) {
  for (const char* k :
       {"wall_time_s", "bind_s", "stage_ms", "rendering", "skipped", "vtk", "peak_memory_bytes"})
    r.erase(k);
  if (r.contains("solver")) r["solver"].erase("ms_per_step");
  if (r.contains("mesh")) r["mesh"].erase("seconds");
  return r;
}

} // namespace actspline::test
