// A scene: everything a simulation needs, in plain data. Made from JSON by app/ (which adds what
// a run writes: app/output_spec.hpp), consumed by the run loop; the core itself never reads JSON.
#pragma once

#include "core/simulation.hpp"

#include <array>
#include <functional>
#include <memory>
#include <string>
#include <vector>

namespace actspline {

template <int D> struct Scene {
  std::string name; ///< from the file name
  std::shared_ptr<const Mesh<D>> mesh;
  SimulationSpec<D> spec;
  double duration = 1.0; ///< [s]
  long steps = 0;        ///< number of steps (duration / dt, rounded)
  /// Force fields (ground friction, a rigid world), made afresh for each simulation of the scene.
  std::vector<std::function<std::shared_ptr<ForceField<D>>(const Simulation<D>&)>> fields;
  /// Called before every step, e.g. a controller that sets alpha (Simulation::set_alpha).
  std::function<void(Simulation<D>&)> control;
  /// Extra report sections of a scene with a controller, as the text of a JSON object (core
  /// writes no JSON; app merges it into report.json).
  std::function<std::string(const Simulation<D>&)> report;
};

} // namespace actspline
