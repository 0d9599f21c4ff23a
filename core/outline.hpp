// Outlines of what a scene holds besides the body (rigid walls, obstacles, props): plain
// geometry for read-only snapshots, so that render can draw a rigid world without knowing how it
// is simulated (core never includes Box2D; render never includes it either).
#pragma once

#include "core/simplex.hpp"

#include <string>
#include <vector>

namespace actspline {

template <int D> struct Outline {
  enum class Shape { Polygon, Circle, Segment } shape = Shape::Polygon;
  typename Simplex<D>::Points points; ///< polygon corners (closed) or the segment's two ends
  typename Simplex<D>::Vec centre = Simplex<D>::Vec::Zero(); ///< circle
  double radius = 0;                                         ///< circle [m]
  double angle = 0;     ///< body angle [rad] (a circle's spoke is drawn at this angle)
  bool dynamic = false; ///< moves (a prop) or static (a wall, an obstacle)
  std::string name;
};

/// Implemented by force fields that model outlined things (the Box2D rigid world).
template <int D> class HasOutlines {
public:
  virtual ~HasOutlines() = default;
  virtual std::vector<Outline<D>> outlines() const = 0;
  /// The same things where they were at the start of the run (drawn with the rest shape).
  virtual std::vector<Outline<D>> rest_outlines() const = 0;
};

} // namespace actspline
