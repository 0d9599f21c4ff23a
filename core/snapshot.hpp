// The one read-only view a Simulation hands out (Figure 2's four stages at one moment): what the
// figures, the files for ParaView and the studio draw. The core fills it, including the spline
// forces of the current state, so that nothing outside the core re-derives physics; render only
// draws it (and never changes the simulation).
#pragma once

#include "core/outline.hpp"
#include "core/simulation.hpp"

#include <array>
#include <string>
#include <vector>

namespace actspline {

template <int D> struct SplineSnapshot {
  using Points = typename Simplex<D>::Points;
  std::string name;
  Points p0;                ///< D x (n+1) spline points at rest (after snapping)
  Points p;                 ///< D x (n+1) spline points now, p = B x
  Points f;                 ///< D x (n+1) spline-point forces at the current state and time [N]
  Eigen::VectorXd alpha;    ///< n contraction factors at the current time
  std::vector<int> element; ///< containing element of each spline point
  RowOperator<D> W;         ///< force operator: row i is point i's neighbourhood and weights
  std::vector<typename Simplex<D>::Vec> control; ///< control polygon (empty when not known)
  Transfer scheme = Transfer::Barycentric;
  double radius = 0; ///< neighbourhood radius used [m]
  int fallbacks = 0; ///< points that fell back to barycentric
};

/// A rigid bone of a skeleton, as drawn: which vertices move with it, its surface, its joint.
template <int D> struct BoneSnapshot {
  std::string name;
  std::vector<int> elements;              ///< the elements that make up the bone
  std::vector<int> vertices;              ///< mesh vertices that move rigidly with the bone
  std::vector<std::array<int, D>> facets; ///< the bone region's boundary facets (outward)
  std::string joint;                      ///< fixed | free | ball | hinge
  typename Simplex<D>::Vec pivot = Simplex<D>::Vec::Zero();  ///< joint centre now [m]
  typename Simplex<D>::Vec axis = Simplex<D>::Vec::Zero();   ///< hinge axis now (unit; 3D), else 0
  typename Simplex<D>::Vec pivot0 = Simplex<D>::Vec::Zero(); ///< pivot at rest (stage a)
  typename Simplex<D>::Vec axis0 = Simplex<D>::Vec::Zero();  ///< axis at rest
  typename Simplex<D>::Mat R = Simplex<D>::Mat::Identity();  ///< rotation from rest
  typename Simplex<D>::Vec t = Simplex<D>::Vec::Zero();      ///< translation: x = R X + t
  int parent = -1; ///< index of the parent bone; -1: the world
};

template <int D> struct Snapshot {
  using Points = typename Simplex<D>::Points;
  std::string scene; ///< scene name, for titles
  double time = 0;   ///< [s]
  long steps = 0;
  Points X0, x;                             ///< rest and current vertex positions
  typename Simplex<D>::Elements T;          ///< (D+1) x #E elements
  std::vector<std::array<int, D>> boundary; ///< boundary facets, oriented outwards
  double mean_edge = 0;                     ///< mean rest edge length [m]
  std::vector<SplineSnapshot<D>> splines;
  Points F_act;                       ///< D x #V transferred force W^T f of the current state [N]
  Eigen::VectorXd energy_density;     ///< per element [J/m^3]
  std::vector<Outline<D>> outlines;   ///< rigid walls, obstacles and props (force fields)
  std::vector<Outline<D>> outlines0;  ///< the same at the start of the run (stage a: at rest)
  std::vector<BoneSnapshot<D>> bones; ///< the skeleton's bones (empty without one)
};

/// Copies the current state of `sim`. The spline forces are evaluated at the current positions,
/// velocities and time (eqs. 4-6 with alpha(t)), so a figure shows the state it is drawn at, not
/// the forces left over from the start of the last step.
template <int D> Snapshot<D> snapshot(const Simulation<D>& sim, const std::string& scene_name = "");

extern template Snapshot<2> snapshot(const Simulation<2>&, const std::string&);
extern template Snapshot<3> snapshot(const Simulation<3>&, const std::string&);

} // namespace actspline
