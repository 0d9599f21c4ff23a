// Triangle-mesh generators for 2D bodies (rectangle, capsule, snake) and their body frames.
//
// Every generator returns a conforming mesh (each interior edge is shared by exactly two
// triangles) whose triangles are all counter-clockwise (positive area) and non-degenerate.
// Lengths are in metres (scene units). Bad parameters throw actspline::Error with a one-line
// message that names the function, the parameter and the allowed range.
#pragma once

#include <Eigen/Core>

#include <functional>
#include <vector>

namespace actspline::src2d {

/// A triangle mesh.
struct TriMesh {
  Eigen::Matrix2Xd X; ///< 2 x #V vertex positions [m], one column per vertex
  Eigen::Matrix3Xi T; ///< 3 x #T vertex indices into X, one column per triangle, CCW
};

/// A body frame maps body coordinates (u in [0,1] along the body axis, w in [-1,1] across it,
/// -1 = right side, +1 = left side when looking along +x) to a point of the rest shape.
/// Used to place splines on a body's centreline (w = 0) or offset to its sides.
struct BodyFrame2 {
  std::function<Eigen::Vector2d(double u, double w)> point; ///< (u, w) -> position [m]
  double length;                                            ///< body length along the axis [m]
};

/// Rectangle [0, length] x [-height/2, height/2] meshed as nx by ny cells, each split into two
/// triangles; the diagonals alternate in a checkerboard (crossed) pattern, so the mesh has no
/// preferred diagonal direction and, for even ny, is mirror-symmetric about y = 0.
///
/// Inputs:
///   length  > 0, extent along x [m]
///   height  > 0, extent along y [m]
///   nx, ny  >= 1, cells along x and y
/// Outputs:
///   mesh with (nx+1)(ny+1) vertices (vertex (i, j) is column j*(nx+1) + i) and 2 nx ny triangles
TriMesh rectangle(double length, double height, int nx, int ny);

/// Frame of rectangle(length, height, ...): point(u, w) = (u length, w height / 2).
BodyFrame2 rectangle_frame(double length, double height);

/// Capsule (stadium): the rectangle [0, length] x [-radius, radius] with semicircular caps of
/// the given radius centred at (0, 0) and (length, 0); x runs from -radius to length + radius.
/// The straight part is a grid of nx by ny cells (alternating diagonals). Each cap is a
/// half-square [-1, 0] x [-1, 1] (or [0, 1] x [-1, 1]) gridded with ceil(ny/2) by ny cells and
/// mapped to the half-disc by the concentric square-to-disc map (the square of half-side
/// max(|a|, |b|) goes to the circle of that radius, along rays from the centre), which keeps
/// the flat side unchanged, so the caps share the straight part's end vertices, and puts the
/// curved side's vertices exactly on the circle. Cap quads are split along the diagonal that
/// points away from the cap centre, through the vertex where the map flattens the quad's angle
/// to 180 degrees. Min angle >= 27 degrees in the caps at any resolution (the elliptical map
/// (a sqrt(1 - b^2/2), b sqrt(1 - a^2/2)) degenerates at the square's corners under refinement:
/// 25 degrees at ny = 8, 13 at ny = 16). For odd ny the tip (x = -radius) is an edge, not a
/// vertex.
///
/// Inputs:
///   length  > 0, distance between the two cap centres [m]
///   radius  > 0, cap radius = half the body width [m]
///   nx      >= 1, cells along the straight part
///   ny      >= 2, cells across the body (over 2 radius)
/// Outputs:
///   conforming CCW triangle mesh of the capsule
TriMesh capsule(double length, double radius, int nx, int ny);

/// Frame of capsule(length, radius, ...): u in [0, 1] spans the whole body, x = -radius + u
/// (length + 2 radius), and w scales the local half-width (radius on the straight part, the
/// circle's half-chord on the caps): point(u, w) = (x, w halfwidth(x)). frame.length is
/// length + 2 radius.
BodyFrame2 capsule_frame(double length, double radius);

/// Shape of a snake body lying along +x from x = 0 (tail tip) to x = length (head tip).
struct SnakeShape {
  double length = 1.0;       ///< m, tail tip to head tip
  double width = 0.08;       ///< m, full width of the body's middle
  double head_length = 0.08; ///< m
  double tail_length = 0.3;  ///< m
  double tip_width = 0.01;   ///< m, width at both tips (> 0 so no element degenerates)
};

/// Half-width [m] of the snake at x in [0, length] [m]:
///   tail  (x < tail_length):          tip/2 + (width/2 - tip/2) (1 - cos(pi t)) / 2,
///                                     t = x / tail_length (smooth cosine taper);
///   middle:                           width / 2;
///   head  (x > length - head_length): tip/2 + (width/2 - tip/2) sqrt(1 - (1 - t)^2),
///                                     t = (length - x) / head_length (elliptic, rounded).
/// Requires 0 < tip_width <= width, head_length > 0, tail_length > 0,
/// head_length + tail_length <= length.
double snake_half_width(const SnakeShape& shape, double x);

/// Structured snake mesh: n_along columns by n_across rows; vertex (i, j) (column
/// j*(n_along+1) + i) is at (x_i, snake_half_width(x_i) (2 j / n_across - 1)) with
/// x_i = i length / n_along. Diagonals alternate as in rectangle().
///
/// Inputs:
///   shape     valid SnakeShape (see snake_half_width)
///   n_along   >= 1, cells along the body
///   n_across  >= 1, cells across the body
TriMesh snake(const SnakeShape& shape, int n_along, int n_across);

/// Frame of snake(shape, ...): point(u, w) = (u length, w snake_half_width(u length)).
BodyFrame2 snake_frame(const SnakeShape& shape);

/// K points evenly spaced in u from u0 to u1 along the frame at offset w (for spline control
/// points). Requires K >= 2, u0 and u1 in [0, 1], w in [-1, 1].
std::vector<Eigen::Vector2d> frame_polyline(const BodyFrame2& frame, double w, double u0, double u1,
                                            int K);

} // namespace actspline::src2d
