// Reader for Gmsh ASCII mesh files (MSH 2.x and 4.1).
#pragma once

#include "core/simplex.hpp"

#include <array>
#include <string>
#include <vector>

namespace actspline {

/// A simplex mesh read from a Gmsh file.
template <int D> struct GmshMesh {
  typename Simplex<D>::Points X;   ///< D x #V vertex positions (file units), one column per vertex
  typename Simplex<D>::Elements T; ///< (D+1) x #E vertex indices into X, all positively oriented
  int flipped = 0; ///< how many elements had negative orientation in the file and were flipped
  /// Lower-dimensional elements skipped, by dimension (points, lines, and in 3D triangles): the
  /// boundary entities Gmsh writes with every mesh.
  std::array<long long, 3> skipped{};
  /// Per element its region: the physical group it belongs to (MSH 2.x: its first tag; 4.1: the
  /// first physical tag of its entity, or the entity's own tag when it has none; 0: no tags).
  std::vector<int> region;
};

/// Reads a Gmsh ASCII mesh file (format 2.2 and 4.1), keeping the elements of dimension D
/// (3-node triangles, type 2, for D = 2; 4-node tetrahedra, type 4, for D = 3), dropping nodes
/// no element uses and renumbering. For D = 2 the z coordinate must be 0 (error otherwise).
/// Elements with negative orientation are flipped (and counted); errors name the file and line.
///
/// Inputs:
///   path  file name of a Gmsh ASCII file, version 2.x (2.0, 2.1, 2.2) or 4.1
/// Outputs:
///   mesh whose vertices are the used nodes in file order (node tags need not be contiguous)
///   and whose elements are in file order; lower-dimensional elements (boundary points, lines,
///   and in 3D triangles) are skipped and counted in `skipped`; an element of dimension D of
///   another type (quads, higher order), of a higher dimension (a tet in a 2D scene) or of an
///   unknown type is an error naming its line. Sections other than $MeshFormat, $Nodes and
///   $Elements are ignored.
/// Throws actspline::Error, one line, naming the file (and line where one applies):
///   "cannot open mesh file 'x.msh'", "x.msh: binary Gmsh files are not supported; save as
///   ASCII", "x.msh:123: expected ...", degenerate (zero-volume) elements, nodes referenced but
///   not defined, no elements of dimension D.
template <int D> GmshMesh<D> read_gmsh(const std::string& path);

extern template GmshMesh<2> read_gmsh<2>(const std::string& path);
extern template GmshMesh<3> read_gmsh<3>(const std::string& path);

} // namespace actspline
