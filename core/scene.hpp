// A scene: everything a run needs, in plain data. Made from JSON by app/, consumed by the run
// loop; the core itself never reads JSON.
#pragma once

#include "core/simulation.hpp"

#include <memory>
#include <string>

namespace actspline {

/// What a run writes besides its report.
struct Outputs {
  bool state = true;    ///< final positions, velocities and spline points (state.json)
  int series_every = 0; ///< record metrics every k steps into the report (0: off)
};

template <int D> struct Scene {
  std::string name; ///< from the file name
  std::shared_ptr<const Mesh<D>> mesh;
  SimulationSpec<D> spec;
  double duration = 1.0; ///< [s]
  long steps = 0;        ///< number of steps (duration / dt, rounded)
  Outputs outputs;
};

} // namespace actspline
