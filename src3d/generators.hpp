// Tetrahedral-mesh generators for 3D bodies (box, cylinder) and their body frames.
//
// Every generator returns a conforming mesh (each interior triangle is shared by exactly two
// tetrahedra) whose tetrahedra all have positive volume, det[x1-x0, x2-x0, x3-x0] > 0.
// Lengths are in metres (scene units). Bad parameters throw actspline::Error with a one-line
// message that names the function, the parameter and the allowed range.
#pragma once

#include <Eigen/Core>

#include <functional>
#include <vector>

namespace actspline::src3d {

/// A tetrahedral mesh.
struct TetMesh {
  Eigen::Matrix3Xd X; ///< 3 x #V vertex positions [m], one column per vertex
  Eigen::Matrix4Xi T; ///< 4 x #T vertex indices into X, one column per tet, positive volume
};

/// Body frame: u in [0,1] along +x, (w1, w2) in [-1,1]^2 across (w1 along y, w2 along z).
struct BodyFrame3 {
  std::function<Eigen::Vector3d(double u, double w1, double w2)> point; ///< -> position [m]
  double length; ///< body length along the axis [m]
};

/// Box [0, lx] x [-ly/2, ly/2] x [-lz/2, lz/2] meshed as nx by ny by nz cubes, each split into
/// 6 tetrahedra around its main diagonal (Kuhn/Freudenthal split, the same in every cube, so
/// the mesh is conforming).
///
/// Inputs:
///   lx, ly, lz  > 0, extents [m]
///   nx, ny, nz  >= 1, cells per axis
/// Outputs:
///   mesh with (nx+1)(ny+1)(nz+1) vertices (vertex (i, j, k) is column
///   (k (ny+1) + j) (nx+1) + i) and 6 nx ny nz tetrahedra
TetMesh box(double lx, double ly, double lz, int nx, int ny, int nz);

/// Frame of box(lx, ly, lz, ...): point(u, w1, w2) = (u lx, w1 ly / 2, w2 lz / 2).
BodyFrame3 box_frame(double lx, double ly, double lz);

/// Cylinder along +x from 0 to length with the given radius. The cross-section is the square
/// [-1, 1]^2 gridded n_radial by n_radial and mapped to the disc of the given radius by the
/// concentric square-to-disc map (the square of half-side max(|a|, |b|) goes to the circle of
/// that radius, along rays from the centre), so the boundary vertices lie exactly on the
/// cylinder surface; n_along slices along x. Each hex is split into 6 tetrahedra by a Kuhn
/// split reflected per quadrant of the cross-section (its diagonal points away from the axis),
/// which is conforming because the reflection of an axis depends only on the cell index along
/// that axis, and which cuts the cells on the square's diagonals (where the map flattens the
/// cell's angle to 180 degrees) through that vertex, so no tetrahedron degenerates. The
/// concentric map is used instead of the elliptical map (a sqrt(1 - b^2/2), b sqrt(1 - a^2/2))
/// because the latter's Jacobian is singular at the square's corners, which makes the corner
/// elements degenerate as n_radial grows; the concentric map keeps the quality independent of
/// the resolution.
///
/// Inputs:
///   length    > 0 [m]
///   radius    > 0 [m]
///   n_along   >= 1, slices along x
///   n_radial  >= 1, cells across the cross-section per direction (over 2 radius)
/// Outputs:
///   mesh with (n_along+1)(n_radial+1)^2 vertices (vertex (i along x, j along y, k along z) is
///   column (k (n_radial+1) + j) (n_along+1) + i) and 6 n_along n_radial^2 tetrahedra
TetMesh cylinder(double length, double radius, int n_along, int n_radial);

/// Frame of cylinder(length, radius, ...): point(u, w1, w2) = (u length, radius disc(w1, w2))
/// with disc the concentric square-to-disc map used by the mesh (so (w1, w2) on the boundary
/// of [-1, 1]^2 is on the cylinder surface, and disc(w, 0) = (w, 0)).
BodyFrame3 cylinder_frame(double length, double radius);

/// K points evenly spaced in u from u0 to u1 along the frame at offset (w1, w2) (for spline
/// control points). Requires K >= 2, u0 and u1 in [0, 1], w1 and w2 in [-1, 1].
std::vector<Eigen::Vector3d> frame_polyline(const BodyFrame3& frame, double w1, double w2,
                                            double u0, double u1, int K);

} // namespace actspline::src3d
