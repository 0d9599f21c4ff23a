// A uniform background grid over a rest mesh: point location and radius queries in time that
// does not grow with the mesh (a scan over all elements would).
#pragma once

#include "core/mesh.hpp"

#include <vector>

namespace actspline {

template <int D> class SpatialGrid {
public:
  using Vec = typename Simplex<D>::Vec;
  using Bary = typename Simplex<D>::Bary;

  /// Cell size defaults to about twice the mean edge length (a handful of elements per cell).
  explicit SpatialGrid(const Mesh<D>& mesh, double cell_size = 0);

  /// The element containing p (barycentric coordinates all >= -tol) and its coordinates, or -1.
  /// Of several candidates (p on a shared facet) the one with the largest minimum coordinate wins.
  int locate(const Vec& p, Bary& bary, double tol = 1e-10) const;
  /// The element nearest to p, and the barycentric coordinates of the nearest point in it
  /// (clamped to the element). Used to snap points that lie just outside the mesh.
  int nearest(const Vec& p, Bary& bary) const;
  /// Vertices with |x0_j - p| <= r, appended to out.
  void vertices_within(const Vec& p, double r, std::vector<int>& out) const;

  /// Barycentric coordinates of p in element e of the rest mesh.
  Bary barycentric(int e, const Vec& p) const;

private:
  using Cell = Eigen::Matrix<int, D, 1>;
  Cell cell_of(const Vec& p) const;
  int flat(const Cell& c) const;
  template <class F> void for_cells(const Vec& lo, const Vec& hi, F&& f) const;

  const Mesh<D>* mesh_;
  Vec origin_;
  double h_;
  Cell dims_;
  // Compressed cell lists: items of cell c are index[offset[c] .. offset[c+1]).
  std::vector<int> elem_offset_, elem_index_, vert_offset_, vert_index_;
  std::vector<typename Simplex<D>::Mat> inv_; // per element: inverse of [x1-x0, ..., xD-x0]
};

extern template class SpatialGrid<2>;
extern template class SpatialGrid<3>;

} // namespace actspline
