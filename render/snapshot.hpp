// A read-only copy of what the stage figures draw, taken from a 2D Simulation at one moment.
// Render never changes the simulation: it reads it once through const accessors into this plain
// struct and draws only from the copy.
#pragma once

#include "core/outline.hpp"
#include "core/simulation.hpp"

#include <string>
#include <vector>

namespace actspline::render {

using Points2 = Simplex<2>::Points;
using Vec2 = Simplex<2>::Vec;

struct SplineSnapshot {
  std::string name;
  Points2 p0;                ///< 2 x (n+1) spline points at rest (after snapping)
  Points2 p;                 ///< 2 x (n+1) spline points now, p = B x
  Points2 f;                 ///< 2 x (n+1) spline-point forces at the current state and time [N]
  Eigen::VectorXd alpha;     ///< n contraction factors at the current time
  std::vector<int> element;  ///< containing element of each spline point
  RowOperator<2> W;          ///< force operator: row i is point i's neighbourhood and weights
  std::vector<Vec2> control; ///< control polygon (empty when the caller does not know it)
  Transfer scheme = Transfer::Barycentric;
  double radius = 0; ///< neighbourhood radius used [m]
  int fallbacks = 0; ///< points that fell back to barycentric
};

struct Snapshot {
  std::string scene; ///< scene name, for titles
  double time = 0;   ///< [s]
  long steps = 0;
  Points2 X0, x;                            ///< rest and current vertex positions
  Simplex<2>::Elements T;                   ///< 3 x #E triangles
  std::vector<std::array<int, 2>> boundary; ///< boundary edges
  double mean_edge = 0;                     ///< mean rest edge length [m]
  std::vector<SplineSnapshot> splines;
  Points2 F_act;                  ///< 2 x #V transferred force W^T f [N]
  Eigen::VectorXd energy_density; ///< per element [J/m^3]
  std::vector<Outline<2>>
      outlines; ///< rigid walls, obstacles and props (force fields that have them)
};

/// Copies the current state of `sim`. The spline forces are evaluated at the current positions,
/// velocities and time (eqs. 4-6 with alpha(t)), so the figure shows the state it is drawn at,
/// not the forces left over from the start of the last step.
Snapshot snapshot(const Simulation<2>& sim, const std::string& scene_name = "");

} // namespace actspline::render
