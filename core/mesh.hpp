// The passive body: a P1 simplex mesh at rest (triangles in 2D, tetrahedra in 3D).
#pragma once

#include "core/simplex.hpp"

#include <array>
#include <vector>

namespace actspline {

/// A rest mesh with everything the method derives from it once: rest volumes (areas in 2D),
/// lumped vertex volumes, boundary facets and adjacency. Immutable after construction.
template <int D> class Mesh {
public:
  using S = Simplex<D>;
  using Points = typename S::Points;
  using Elements = typename S::Elements;
  using Facet = std::array<int, D>;

  /// X0: D x #V rest positions; T: (D+1) x #E vertex indices. Throws Error naming the first
  /// element that is inverted or degenerate (relative measure below 1e-12 of the mean), an index
  /// out of range, or a vertex no element uses.
  Mesh(Points X0, Elements T);

  int n_vertices() const { return int(X0_.cols()); }
  int n_elements() const { return int(T_.cols()); }
  const Points& rest() const { return X0_; }
  const Elements& elements() const { return T_; }
  /// #E rest measures (area in 2D, volume in 3D), all positive.
  const Eigen::VectorXd& volumes() const { return vol_; }
  /// #V lumped vertex measures: each element gives 1/(D+1) of its measure to each vertex.
  const Eigen::VectorXd& vertex_volumes() const { return vvol_; }
  /// Facets (edges in 2D, triangles in 3D) used by exactly one element, oriented outwards.
  const std::vector<Facet>& boundary_facets() const { return boundary_; }
  /// Vertex-vertex adjacency in compressed rows: neighbours of v are
  /// vv_index[vv_offset[v] .. vv_offset[v+1]).
  const std::vector<int>& vv_offset() const { return vv_offset_; }
  const std::vector<int>& vv_index() const { return vv_index_; }
  /// Element-element adjacency: neighbour(k, e) is the element across the facet opposite local
  /// vertex k of e, or -1 on the boundary.
  const Elements& neighbours() const { return nbr_; }
  /// Mean rest length of the mesh edges [m].
  double mean_edge_length() const { return mean_edge_; }
  /// Axis-aligned bounding box of the rest shape.
  typename S::Vec lower() const { return X0_.rowwise().minCoeff(); }
  typename S::Vec upper() const { return X0_.rowwise().maxCoeff(); }
  double total_volume() const { return vol_.sum(); }

  /// Signed measure of the simplex with the given vertex positions (D x (D+1)).
  static double signed_measure(const Eigen::Matrix<double, D, D + 1>& Xe);

private:
  Points X0_;
  Elements T_;
  Eigen::VectorXd vol_, vvol_;
  std::vector<Facet> boundary_;
  std::vector<int> vv_offset_, vv_index_;
  Elements nbr_;
  double mean_edge_ = 0;
};

extern template class Mesh<2>;
extern template class Mesh<3>;

} // namespace actspline
