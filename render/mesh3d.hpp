// Drawing tetrahedral bodies with Cairo: the boundary surface and its edges, back-face culling,
// the painter's algorithm (back to front), Lambert shading, and section polygons of a cut plane.
// Pure geometry of the snapshot's positions and connectivity; no physics.
#pragma once

#include "render/camera.hpp"
#include "render/canvas.hpp"

#include "core/simplex.hpp"

#include <array>
#include <vector>

namespace actspline::render {

using Points3 = Simplex<3>::Points;
using Elements3 = Simplex<3>::Elements;

/// The boundary of a tet mesh: its outward facets, the element each belongs to, and its edges
/// with their (up to two) facets. Topology only: computed once per figure.
struct Surface {
  std::vector<std::array<int, 3>> tri;        ///< #F outward facets (the snapshot's boundary)
  std::vector<int> element;                   ///< #F owning tet of each facet (-1: none found)
  std::vector<std::array<int, 2>> edges;      ///< #Ed vertex pairs (a < b)
  std::vector<std::array<int, 2>> edge_faces; ///< #Ed facets on each side (-1: none; a border)
  std::vector<std::array<int, 3>> face_edges; ///< #F edges of each facet
};

/// `facets` (outward, as Snapshot<3>::boundary) and the elements they come from (`T`, 4 x #E;
/// may be empty: then element is -1 everywhere).
Surface make_surface(const std::vector<std::array<int, 3>>& facets, const Elements3& T);

/// Lambert shading by a key light and a head light over an ambient term:
/// shade = ambient + key max(0, n . l) + head max(0, n . v), clamped to 1, with l fixed in the
/// camera's frame (above, left and in front of the eye) and v towards the eye; faces that look
/// at the eye are never darker than ambient + head.
struct Light {
  double ambient = 0.3, key = 0.5, head = 0.3;
  double right = -0.35, up = 0.6, toward = 0.72; ///< key light direction in camera axes
  Vec3 direction(const Projector& p) const {
    return (right * p.right + up * p.up + toward * p.toward).normalized();
  }
};

/// One frame of a surface under a projector.
struct SurfaceView {
  std::vector<Vec3> P;           ///< #V (device x, device y, depth) of every vertex
  std::vector<Vec3> normal;      ///< #F unit outward normals (world)
  std::vector<double> depth;     ///< #F mean depth of the facet's corners (larger: farther)
  std::vector<char> front;       ///< #F faces the eye (not culled)
  std::vector<double> shade;     ///< #F Lambert factor in [ambient, 1] (see Light)
  std::vector<char> visible_pos; ///< #F every corner in front of the eye (perspective)
};

SurfaceView view_surface(const Surface& s, const Points3& X, const Projector& p,
                         const Light& light = {});

/// Facets with front == `front`, sorted back to front (painter's order; ties by index).
std::vector<int> painter_order(const SurfaceView& v, bool front);

/// Indices 0..n-1 of items at `depth`, sorted back to front (ties by index).
std::vector<int> back_to_front(const std::vector<double>& depth);

enum class EdgeKind : char {
  None,       ///< an ordinary edge between two faces of the same side, nearly flat
  Feature,    ///< the dihedral angle between its faces exceeds the feature angle
  Silhouette, ///< one face towards the eye, the other away
  Border,     ///< only one face (an open surface)
};

/// Classifies every edge of `s` in view `v`; feature_angle in degrees.
std::vector<EdgeKind> classify_edges(const Surface& s, const SurfaceView& v, double feature_angle);

/// A polygon in device space with its colour: what the painter sorts and draws.
struct Face {
  std::array<double, 8> xy{}; ///< up to 4 corners (x0, y0, x1, y1, ...)
  int n = 3;
  double depth = 0;
  Rgb colour;
  double alpha = 1;
};

/// Fills `faces` back to front (farthest first); `seams` strokes each face with a hairline of its
/// own colour so that antialiasing leaves no gaps between neighbours (vector formats).
void paint_faces(Canvas& c, const std::vector<Face>& faces, bool seams, double u);

/// The polygon where the plane through `point` with `normal` cuts element e.
struct CutPolygon {
  int element = -1;
  std::array<Vec3, 4> p; ///< corners in order (3 or 4)
  int n = 0;
};

/// Every element of (X, T) with corners on both sides of the plane (signed distance > 0 on one
/// side, <= 0 on the other), with its cross-section polygon.
std::vector<CutPolygon> section(const Points3& X, const Elements3& T, const Vec3& point,
                                const Vec3& normal);

/// The part of triangle (a, b, c) with signed distance <= 0 to the plane (Sutherland-Hodgman):
/// 0, 3 or 4 corners into out; returns the count.
int clip_triangle(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& point,
                  const Vec3& normal, std::array<Vec3, 4>& out);

} // namespace actspline::render
