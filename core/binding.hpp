// Binding a spline to the rest mesh (Figure 2a): containing elements, neighbourhoods, and the
// weights of the two sparse operators B (positions, p = B x) and W (forces, F_act = W^T f) that
// core/transfer.hpp applies.
#pragma once

#include "core/spatial_grid.hpp"
#include "core/transfer.hpp"

#include <string>
#include <vector>

namespace actspline {

/// How a spline-point force is spread over the mesh (DESIGN.md §1).
enum class Transfer {
  Barycentric, ///< the containing element's vertices, weights = barycentric coordinates (W = B)
  Average,     ///< vertices within radius r, weights = lumped volume / total (eq. 7 literally)
  Consistent,  ///< vertices within r, volume x smooth kernel, corrected to reproduce p (B = W)
};

/// The scheme's name as scenes spell it.
constexpr const char* name(Transfer t) {
  switch (t) {
  case Transfer::Barycentric:
    return "barycentric";
  case Transfer::Average:
    return "average";
  case Transfer::Consistent:
    return "consistent";
  }
  return "?";
}

struct BindOptions {
  Transfer scheme = Transfer::Barycentric;
  /// Neighbourhood radius for Average/Consistent: in scene units [m], or, when
  /// `radius_in_edges` is true, as a multiple of the mesh's mean edge length.
  double radius = 2.0;
  bool radius_in_edges = true;
  /// Move spline points that lie outside the mesh to the nearest element instead of failing.
  bool snap_outside = false;
};

/// Per spline point, what the binding found (the binding report).
template <int D> struct PointBinding {
  int element = -1;
  typename Simplex<D>::Bary bary;
  int neighbourhood = 0; ///< vertices that receive its force
  bool fallback = false; ///< radius caught fewer than D+1 usable vertices: barycentric used
  double snapped = 0;    ///< distance moved onto the mesh (0 when it was inside) [m]
};

/// A bound spline: what the binding found, and the transfer operators B, E and W.
template <int D> struct Binding : TransferOperators<D> {
  using Points = typename Simplex<D>::Points;
  Transfer scheme = Transfer::Barycentric;
  double radius = 0;                   ///< radius actually used [m]
  Points p0;                           ///< D x (n+1) spline points at rest (after snapping)
  Eigen::VectorXd l0;                  ///< n rest segment lengths [m]
  std::vector<PointBinding<D>> points; ///< n+1 entries
  int fallbacks() const;
  int snapped() const;
};

/// Binds spline points (D x (n+1), at rest) to the mesh. Throws Error naming `name` and the
/// point index if a point is outside the mesh and snapping is off.
template <int D>
Binding<D> bind(const Mesh<D>& mesh, const SpatialGrid<D>& grid,
                const typename Simplex<D>::Points& points, const BindOptions& options,
                const std::string& name);

} // namespace actspline
