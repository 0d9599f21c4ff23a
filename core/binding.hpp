// Binding a spline to the rest mesh (Figure 2a): containing elements, neighbourhoods, and the
// two sparse operators B (positions, p = B x) and W (forces, F_act = W^T f).
#pragma once

#include "core/spatial_grid.hpp"

#include <Eigen/SparseCore>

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

/// A sparse row operator with rows that sum to 1: row i lists (vertex, weight) pairs.
/// It maps vertex fields to spline-point fields (apply) and forces back (add_transpose).
template <int D> struct RowOperator {
  using Points = typename Simplex<D>::Points;
  std::vector<int> offset{0}; ///< row i is entries offset[i] .. offset[i+1]
  std::vector<int> vertex;
  std::vector<double> weight;

  int rows() const { return int(offset.size()) - 1; }
  /// out.col(i) = sum_j w_ij X.col(j). out: D x rows.
  void apply(const Points& X, Points& out) const;
  /// apply to two fields in one pass over the operator (positions and velocities).
  void apply_pair(const Points& X, Points& out_x, const Points& V, Points& out_v) const;
  /// F.col(j) += sum_i w_ij f.col(i). F: D x #V.
  void add_transpose(const Points& f, Points& F) const;
  /// The scalar (rows x n_vertices) matrix; act on each coordinate separately.
  Eigen::SparseMatrix<double, Eigen::RowMajor> matrix(int n_vertices) const;
};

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

template <int D> struct Binding {
  using Points = typename Simplex<D>::Points;
  Transfer scheme = Transfer::Barycentric;
  double radius = 0;                   ///< radius actually used [m]
  Points p0;                           ///< D x (n+1) spline points at rest (after snapping)
  Eigen::VectorXd l0;                  ///< n rest segment lengths [m]
  std::vector<PointBinding<D>> points; ///< n+1 entries
  RowOperator<D> B;                    ///< positions and velocities: p = B x
  RowOperator<D> E;                    ///< the containing elements' barycentric operator
  RowOperator<D> W;                    ///< forces: F_act = W^T f
  bool same_operator = false;          ///< B and W hold the same entries (set by bind())
  int fallbacks() const;
  int snapped() const;
};

/// Binds spline points (D x (n+1), at rest) to the mesh. Throws Error naming `name` and the
/// point index if a point is outside the mesh and snapping is off.
template <int D>
Binding<D> bind(const Mesh<D>& mesh, const SpatialGrid<D>& grid,
                const typename Simplex<D>::Points& points, const BindOptions& options,
                const std::string& name);

extern template struct RowOperator<2>;
extern template struct RowOperator<3>;

} // namespace actspline
