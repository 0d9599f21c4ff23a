// Mesh generators (src2d, src3d) and the Gmsh reader (core/gmsh): every test states a property
// of the mesh (orientation, conformity, measure, boundary on the analytic outline) and the
// checkers themselves are shown to reject broken meshes.
#include <doctest/doctest.h>

#include "core/gmsh.hpp"
#include "src2d/generators.hpp"
#include "src3d/generators.hpp"

#include <Eigen/Dense>

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iomanip>
#include <limits>
#include <map>
#include <numbers>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <type_traits>
#include <vector>

using actspline::Error;
using actspline::Simplex;
namespace s2 = actspline::src2d;
namespace s3 = actspline::src3d;

namespace {

constexpr double kPi = std::numbers::pi;

template <int D> using Points = typename Simplex<D>::Points;
template <int D> using Elements = typename Simplex<D>::Elements;
template <int D> using Facet = std::array<int, D>;

/// Signed measure (area, volume) of element e.
template <int D> double signed_measure(const Points<D>& X, const Elements<D>& T, Eigen::Index e) {
  typename Simplex<D>::Mat J;
  for (int v = 1; v <= D; ++v) J.col(v - 1) = X.col(T(v, e)) - X.col(T(0, e));
  return J.determinant() / (D == 2 ? 2.0 : 6.0);
}

/// Longest edge of element e.
template <int D> double longest_edge(const Points<D>& X, const Elements<D>& T, Eigen::Index e) {
  double h = 0;
  for (int a = 0; a <= D; ++a)
    for (int b = 0; b < a; ++b) h = std::max(h, (X.col(T(a, e)) - X.col(T(b, e))).norm());
  return h;
}

/// Number of elements that are not positively oriented or are nearly degenerate
/// (measure <= 1e-6 h^D with h the longest edge).
template <int D> int count_bad_elements(const Points<D>& X, const Elements<D>& T) {
  int bad = 0;
  for (Eigen::Index e = 0; e < T.cols(); ++e)
    if (!(signed_measure<D>(X, T, e) > 1e-6 * std::pow(longest_edge<D>(X, T, e), D))) ++bad;
  return bad;
}

template <int D> double total_measure(const Points<D>& X, const Elements<D>& T) {
  double s = 0;
  for (Eigen::Index e = 0; e < T.cols(); ++e) s += signed_measure<D>(X, T, e);
  return s;
}

/// How many elements share each facet (vertex indices sorted).
template <int D> std::map<Facet<D>, int> facet_counts(const Elements<D>& T) {
  std::map<Facet<D>, int> c;
  for (Eigen::Index e = 0; e < T.cols(); ++e)
    for (int skip = 0; skip <= D; ++skip) {
      Facet<D> f;
      int n = 0;
      for (int v = 0; v <= D; ++v)
        if (v != skip) f[static_cast<size_t>(n++)] = T(v, e);
      std::sort(f.begin(), f.end());
      ++c[f];
    }
  return c;
}

/// Result of the conformity check: facets shared by more than two elements, the boundary
/// facets (shared by one), and vertices no element uses.
template <int D> struct Conformity {
  int overshared = 0;
  std::vector<Facet<D>> boundary;
  int interior = 0;
  int unused_vertices = 0;
};

template <int D> Conformity<D> conformity(const Points<D>& X, const Elements<D>& T) {
  Conformity<D> r;
  for (const auto& [f, n] : facet_counts<D>(T)) {
    if (n > 2) ++r.overshared;
    if (n == 2) ++r.interior;
    if (n == 1) r.boundary.push_back(f);
  }
  std::vector<bool> used(static_cast<size_t>(X.cols()), false);
  for (Eigen::Index e = 0; e < T.cols(); ++e)
    for (int v = 0; v <= D; ++v) used[static_cast<size_t>(T(v, e))] = true;
  r.unused_vertices = static_cast<int>(std::count(used.begin(), used.end(), false));
  return r;
}

/// The boundary of a CCW triangle mesh as one closed loop of vertex indices, in CCW order
/// (empty if the boundary edges do not form exactly one closed loop).
std::vector<int> boundary_loop(const Eigen::Matrix3Xi& T) {
  std::map<std::pair<int, int>, int> directed;
  for (Eigen::Index e = 0; e < T.cols(); ++e)
    for (int k = 0; k < 3; ++k) ++directed[{T(k, e), T((k + 1) % 3, e)}];
  std::map<int, int> next;
  int n_boundary = 0;
  for (const auto& [edge, n] : directed) {
    if (n != 1) return {}; // an edge used twice in the same direction: inconsistent
    if (directed.count({edge.second, edge.first})) continue;
    if (next.count(edge.first)) return {}; // two boundary edges leave this vertex
    next[edge.first] = edge.second;
    ++n_boundary;
  }
  if (next.empty()) return {};
  std::vector<int> loop{next.begin()->first};
  while (true) {
    const auto it = next.find(loop.back());
    if (it == next.end()) return {};
    if (it->second == loop.front()) break;
    loop.push_back(it->second);
    if (static_cast<int>(loop.size()) > n_boundary) return {};
  }
  if (static_cast<int>(loop.size()) != n_boundary) return {}; // more than one loop
  return loop;
}

double polygon_area(const Eigen::Matrix2Xd& X, const std::vector<int>& loop) {
  double a = 0;
  for (size_t k = 0; k < loop.size(); ++k) {
    const Eigen::Vector2d p = X.col(loop[k]), q = X.col(loop[(k + 1) % loop.size()]);
    a += 0.5 * (p.x() * q.y() - p.y() * q.x());
  }
  return a;
}

/// Smallest interior angle of any triangle [degrees].
double min_angle_deg(const Eigen::Matrix2Xd& X, const Eigen::Matrix3Xi& T) {
  double m = 180;
  for (Eigen::Index e = 0; e < T.cols(); ++e)
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector2d a = X.col(T((k + 1) % 3, e)) - X.col(T(k, e));
      const Eigen::Vector2d b = X.col(T((k + 2) % 3, e)) - X.col(T(k, e));
      m = std::min(m,
                   std::acos(std::clamp(a.dot(b) / (a.norm() * b.norm()), -1.0, 1.0)) * 180 / kPi);
    }
  return m;
}

/// Smallest dihedral angle of any tetrahedron [degrees].
double min_dihedral_deg(const Eigen::Matrix3Xd& X, const Eigen::Matrix4Xi& T) {
  double m = 180;
  for (Eigen::Index e = 0; e < T.cols(); ++e) {
    std::array<Eigen::Vector3d, 4> n; // outward face normals; face k is opposite vertex k
    for (int k = 0; k < 4; ++k) {
      const Eigen::Vector3d a = X.col(T((k + 1) % 4, e)), b = X.col(T((k + 2) % 4, e)),
                            c = X.col(T((k + 3) % 4, e)), o = X.col(T(k, e));
      Eigen::Vector3d nk = (b - a).cross(c - a).normalized();
      if (nk.dot(o - a) > 0) nk = -nk;
      n[static_cast<size_t>(k)] = nk;
    }
    for (size_t i = 0; i < 4; ++i)
      for (size_t j = i + 1; j < 4; ++j)
        m = std::min(m, 180 - std::acos(std::clamp(n[i].dot(n[j]), -1.0, 1.0)) * 180 / kPi);
  }
  return m;
}

/// True if p lies in (or on) some element of the mesh.
template <int D>
bool inside_mesh(const Points<D>& X, const Elements<D>& T, const Eigen::Matrix<double, D, 1>& p) {
  for (Eigen::Index e = 0; e < T.cols(); ++e) {
    typename Simplex<D>::Mat J;
    for (int v = 1; v <= D; ++v) J.col(v - 1) = X.col(T(v, e)) - X.col(T(0, e));
    const Eigen::Matrix<double, D, 1> b = J.lu().solve(p - X.col(T(0, e)));
    if (b.minCoeff() >= -1e-12 && b.sum() <= 1 + 1e-12) return true;
  }
  return false;
}

/// The generic mesh properties: every element positive and non-degenerate, every facet shared
/// by one or two elements, every vertex used, every boundary vertex on the analytic outline.
template <int D, class OnBoundary>
Conformity<D> check_mesh(const Points<D>& X, const Elements<D>& T, OnBoundary on_boundary) {
  CHECK(T.cols() > 0);
  CHECK(T.minCoeff() >= 0);
  CHECK(T.maxCoeff() < X.cols());
  CHECK(count_bad_elements<D>(X, T) == 0);
  const Conformity<D> c = conformity<D>(X, T);
  CHECK(c.overshared == 0);
  CHECK(c.unused_vertices == 0);
  int off = 0;
  for (const auto& f : c.boundary)
    for (int v : f)
      if (!on_boundary(Eigen::Matrix<double, D, 1>(X.col(v)))) ++off;
  CHECK_MESSAGE(off == 0, "boundary vertices off the analytic outline");
  return c;
}

bool near(double a, double b, double tol = 1e-12) {
  return std::abs(a - b) <= tol;
}

double snake_area(const s2::SnakeShape& s) {
  const double mid = s.length - s.head_length - s.tail_length;
  return s.width * mid + s.tail_length * (s.tip_width + 0.5 * (s.width - s.tip_width)) +
         s.head_length * (s.tip_width + (s.width - s.tip_width) * kPi / 4);
}

} // namespace

// ---------------------------------------------------------------------------------------------
// The checkers: they must catch what they claim to catch.

TEST_CASE("mesh checkers reject flipped, overlapping, non-conforming and holed meshes") {
  const s2::TriMesh good = s2::rectangle(1, 1, 2, 2);
  REQUIRE(count_bad_elements<2>(good.X, good.T) == 0);
  REQUIRE(boundary_loop(good.T).size() == 8);

  s2::TriMesh flipped = good;
  std::swap(flipped.T(1, 3), flipped.T(2, 3));
  CHECK(count_bad_elements<2>(flipped.X, flipped.T) == 1);

  s2::TriMesh degenerate = good;
  degenerate.X.col(degenerate.T(0, 0)) =
      0.5 * (degenerate.X.col(degenerate.T(1, 0)) + degenerate.X.col(degenerate.T(2, 0)));
  CHECK(count_bad_elements<2>(degenerate.X, degenerate.T) >= 1);

  s2::TriMesh doubled = good; // one triangle twice: its edges are shared three times
  doubled.T.conservativeResize(3, good.T.cols() + 1);
  doubled.T.col(good.T.cols()) = good.T.col(0);
  CHECK(conformity<2>(doubled.X, doubled.T).overshared > 0);

  // Two rectangles side by side that do not share vertices: a crack, two boundary loops.
  s2::TriMesh cracked;
  cracked.X.resize(2, 2 * good.X.cols());
  cracked.X << good.X, (good.X.array().colwise() + Eigen::Array2d(1, 0)).matrix();
  cracked.T.resize(3, 2 * good.T.cols());
  cracked.T << good.T, (good.T.array() + static_cast<int>(good.X.cols())).matrix();
  CHECK(boundary_loop(cracked.T).empty());

  // A hole: drop the triangles around the centre vertex.
  s2::TriMesh holed = s2::rectangle(1, 1, 4, 4);
  const int centre = 2 * 5 + 2;
  std::vector<int> keep;
  for (Eigen::Index e = 0; e < holed.T.cols(); ++e)
    if ((holed.T.col(e).array() != centre).all()) keep.push_back(static_cast<int>(e));
  Eigen::Matrix3Xi kept(3, static_cast<Eigen::Index>(keep.size()));
  for (size_t k = 0; k < keep.size(); ++k)
    kept.col(static_cast<Eigen::Index>(k)) = holed.T.col(keep[k]);
  CHECK(boundary_loop(kept).empty());

  // A vertex moved off the outline is seen by the outline predicate.
  s2::TriMesh bulged = good;
  bulged.X(1, 1) -= 0.1; // bottom edge vertex pushed down
  int off = 0;
  for (int v : boundary_loop(bulged.T))
    if (!(near(bulged.X(0, v), 0) || near(bulged.X(0, v), 1) ||
          near(std::abs(bulged.X(1, v)), 0.5)))
      ++off;
  CHECK(off == 1);
}

// ---------------------------------------------------------------------------------------------
// 2D generators

TEST_CASE("rectangle: positive, conforming, exact area, boundary on the rectangle") {
  for (auto [nx, ny] : {std::pair{1, 1}, {3, 2}, {10, 3}, {40, 4}}) {
    CAPTURE(nx);
    CAPTURE(ny);
    const double L = 1.3, H = 0.2;
    const s2::TriMesh m = s2::rectangle(L, H, nx, ny);
    CHECK(m.X.cols() == (nx + 1) * (ny + 1));
    CHECK(m.T.cols() == 2 * nx * ny);
    const auto c = check_mesh<2>(m.X, m.T, [&](const Eigen::Vector2d& p) {
      return near(p.x(), 0) || near(p.x(), L) || near(std::abs(p.y()), H / 2);
    });
    CHECK(c.boundary.size() == static_cast<size_t>(2 * (nx + ny)));
    CHECK(total_measure<2>(m.X, m.T) == doctest::Approx(L * H).epsilon(1e-12));
    const auto loop = boundary_loop(m.T);
    CHECK(loop.size() == static_cast<size_t>(2 * (nx + ny)));
    CHECK(polygon_area(m.X, loop) == doctest::Approx(L * H).epsilon(1e-12));
    CHECK(m.X.row(0).minCoeff() == 0.0);
    CHECK(m.X.row(0).maxCoeff() == doctest::Approx(L).epsilon(1e-15));
    CHECK(m.X.row(1).minCoeff() == doctest::Approx(-H / 2).epsilon(1e-15));
    // Vertex (i, j) is column j*(nx+1) + i.
    CHECK(m.X(0, 1 * (nx + 1) + 1) == doctest::Approx(L / nx));
    CHECK(m.X(1, 1 * (nx + 1) + 1) == doctest::Approx(-H / 2 + H / ny));
  }
}

TEST_CASE("rectangle: diagonals alternate, so the mesh is mirror-symmetric for even ny") {
  const s2::TriMesh m = s2::rectangle(2, 1, 6, 4);
  int up = 0, down = 0; // diagonal edges of direction (+,+) and (+,-)
  for (const auto& [f, n] : facet_counts<2>(m.T)) {
    const Eigen::Vector2d d = m.X.col(f[1]) - m.X.col(f[0]);
    if (std::abs(d.x()) > 1e-12 && std::abs(d.y()) > 1e-12) (d.x() * d.y() > 0 ? up : down)++;
  }
  CHECK(up == 12);
  CHECK(down == 12);
  // Mirror y -> -y maps the set of edges onto itself.
  auto key = [&](int v, double s) {
    return std::pair{std::lround(m.X(0, v) * 1e6), std::lround(s * m.X(1, v) * 1e6)};
  };
  std::set<std::pair<std::pair<long, long>, std::pair<long, long>>> edges, mirrored;
  for (const auto& [f, n] : facet_counts<2>(m.T)) {
    edges.insert(std::minmax(key(f[0], 1), key(f[1], 1)));
    mirrored.insert(std::minmax(key(f[0], -1), key(f[1], -1)));
  }
  CHECK(edges == mirrored);
}

TEST_CASE("capsule: positive, conforming, boundary on the stadium outline, good angles") {
  const double L = 1.0, r = 0.1;
  auto on_outline = [&](const Eigen::Vector2d& p) {
    if (p.x() < 0) return near(p.norm(), r, 1e-12);
    if (p.x() > L) return near((p - Eigen::Vector2d(L, 0)).norm(), r, 1e-12);
    return near(std::abs(p.y()), r, 1e-12);
  };
  // Straight cells near-square, so the min angle measures the caps.
  for (auto [nx, ny] :
       {std::pair{10, 2}, {15, 3}, {20, 4}, {35, 7}, {40, 8}, {80, 16}, {320, 64}}) {
    CAPTURE(nx);
    CAPTURE(ny);
    const s2::TriMesh m = s2::capsule(L, r, nx, ny);
    check_mesh<2>(m.X, m.T, on_outline);
    const auto loop = boundary_loop(m.T);
    REQUIRE(!loop.empty());
    const double area = total_measure<2>(m.X, m.T);
    CHECK(polygon_area(m.X, loop) == doctest::Approx(area).epsilon(1e-12));
    const double exact = 2 * r * L + kPi * r * r;
    CHECK(area < exact); // the outline is inscribed in the caps' circles
    CHECK(area > 0.97 * exact);
    if (ny % 2 == 0) { // the tips are vertices
      CHECK(m.X.row(0).minCoeff() == doctest::Approx(-r).epsilon(1e-14));
      CHECK(m.X.row(0).maxCoeff() == doctest::Approx(L + r).epsilon(1e-14));
    }
    CHECK(m.X.row(0).minCoeff() >= -r);
    CHECK(m.X.row(0).maxCoeff() <= L + r);
    CHECK(min_angle_deg(m.X, m.T) > 15.0);
  }
  const s2::TriMesh d = s2::capsule(1, 0.1, 40, 8);
  MESSAGE("capsule(1, 0.1, 40, 8): ", d.X.cols(), " vertices, ", d.T.cols(),
          " triangles, min angle ", min_angle_deg(d.X, d.T), " deg");
}

TEST_CASE("capsule: area converges to 2 r L + pi r^2 at second order") {
  const double L = 1.0, r = 0.1, exact = 2 * r * L + kPi * r * r;
  const s2::TriMesh coarse = s2::capsule(L, r, 20, 4), fine = s2::capsule(L, r, 40, 8);
  const double e1 = exact - total_measure<2>(coarse.X, coarse.T);
  const double e2 = exact - total_measure<2>(fine.X, fine.T);
  const double order = std::log2(e1 / e2);
  MESSAGE("capsule area error ", e1 / exact, " -> ", e2 / exact, ", order ", order);
  CHECK(e2 > 0);
  CHECK(e2 < e1);
  CHECK(order > 1.7);
  CHECK(order < 2.3);
  CHECK(e2 / exact < 0.01);
}

TEST_CASE("snake_half_width: width/2 in the middle, monotone tapers to tip_width/2") {
  const s2::SnakeShape s; // defaults
  const double lo = s.tip_width / 2, hi = s.width / 2;
  CHECK(s2::snake_half_width(s, 0) == doctest::Approx(lo).epsilon(1e-14));
  CHECK(s2::snake_half_width(s, s.length) == doctest::Approx(lo).epsilon(1e-14));
  for (int k = 0; k <= 100; ++k) {
    const double x = s.tail_length + (s.length - s.head_length - s.tail_length) * k / 100;
    CHECK(s2::snake_half_width(s, x) == hi);
  }
  const int n = 1000;
  double prev = s2::snake_half_width(s, 0);
  for (int k = 1; k <= n; ++k) { // tail: strictly increasing
    const double w = s2::snake_half_width(s, s.tail_length * k / n);
    CHECK(w > prev);
    prev = w;
  }
  CHECK(prev == doctest::Approx(hi).epsilon(1e-14)); // continuous at the tail junction
  prev = s2::snake_half_width(s, s.length - s.head_length);
  CHECK(prev == doctest::Approx(hi).epsilon(1e-14)); // continuous at the head junction
  for (int k = 1; k <= n; ++k) {                     // head: strictly decreasing
    const double w = s2::snake_half_width(s, s.length - s.head_length + s.head_length * k / n);
    CHECK(w < prev);
    CHECK(w >= lo);
    prev = w;
  }
  // The head is rounded (vertical tangent at the tip): most of the drop is in the last 10%.
  CHECK(s2::snake_half_width(s, s.length - 0.1 * s.head_length) > lo + 0.4 * (hi - lo));

  CHECK_THROWS_WITH_AS(s2::snake_half_width(s, 1.5),
                       "snake_half_width: x must be in [0, length] (got 1.5)", Error);
  s2::SnakeShape bad = s;
  bad.tip_width = 0.1;
  CHECK_THROWS_WITH_AS(s2::snake_half_width(bad, 0.5),
                       "snake_half_width: tip_width must be <= width (got 0.1)", Error);
  bad = s;
  bad.head_length = 0.8;
  CHECK_THROWS_WITH_AS(s2::snake(bad, 10, 2),
                       "snake: head_length + tail_length must be <= length (got 1.1)", Error);
}

TEST_CASE("snake: positive, conforming, boundary on the profile, area converges") {
  const s2::SnakeShape s;
  for (auto [na, nc] : {std::pair{10, 1}, {30, 3}, {60, 6}, {120, 8}}) {
    CAPTURE(na);
    CAPTURE(nc);
    const s2::TriMesh m = s2::snake(s, na, nc);
    CHECK(m.X.cols() == (na + 1) * (nc + 1));
    check_mesh<2>(m.X, m.T, [&](const Eigen::Vector2d& p) {
      return near(p.x(), 0) || near(p.x(), s.length) ||
             near(std::abs(p.y()), s2::snake_half_width(s, p.x()), 1e-14);
    });
    const auto loop = boundary_loop(m.T);
    CHECK(loop.size() == static_cast<size_t>(2 * (na + nc)));
    // Vertex (i, j) at (x_i, hw(x_i) (2 j / n_across - 1)).
    const int i = na / 3, j = nc;
    const double x = s.length * i / na;
    CHECK(m.X(0, j * (na + 1) + i) == doctest::Approx(x));
    CHECK(m.X(1, j * (na + 1) + i) == doctest::Approx(s2::snake_half_width(s, x)));
  }
  const double exact = snake_area(s);
  const s2::TriMesh coarse = s2::snake(s, 60, 6), fine = s2::snake(s, 240, 6);
  const double e1 = std::abs(exact - total_measure<2>(coarse.X, coarse.T));
  const double e2 = std::abs(exact - total_measure<2>(fine.X, fine.T));
  MESSAGE("snake area error ", e1 / exact, " -> ", e2 / exact, " (order ",
          std::log(e1 / e2) / std::log(4.0), "; the elliptic head tip limits it to ~1.5)");
  CHECK(e1 / exact < 0.01);
  CHECK(e2 < e1 / 4);
  const s2::TriMesh d = s2::snake(s, 60, 6);
  MESSAGE("snake(default, 60, 6): min angle ", min_angle_deg(d.X, d.T), " deg");
  CHECK(min_angle_deg(d.X, d.T) > 2.0);
}

TEST_CASE("frames: endpoints, spacing and orientation of the 2D frames") {
  const s2::BodyFrame2 rf = s2::rectangle_frame(2, 0.4);
  CHECK(rf.length == 2);
  CHECK((rf.point(0.5, 1) - Eigen::Vector2d(1, 0.2)).norm() < 1e-15); // +1 = left = +y
  CHECK((rf.point(1, -1) - Eigen::Vector2d(2, -0.2)).norm() < 1e-15);
  const s2::BodyFrame2 cf = s2::capsule_frame(1, 0.1);
  CHECK(cf.length == doctest::Approx(1.2));
  CHECK((cf.point(0, 0) - Eigen::Vector2d(-0.1, 0)).norm() < 1e-15);
  CHECK((cf.point(1, 0) - Eigen::Vector2d(1.1, 0)).norm() < 1e-15);
  CHECK((cf.point(0.5, 1) - Eigen::Vector2d(0.5, 0.1)).norm() < 1e-15);
  const s2::SnakeShape s;
  const s2::BodyFrame2 sf = s2::snake_frame(s);
  CHECK((sf.point(0.5, -0.5) - Eigen::Vector2d(0.5, -0.02)).norm() < 1e-15);
  const auto pl = s2::frame_polyline(sf, 0.25, 0.1, 0.9, 5);
  REQUIRE(pl.size() == 5);
  for (size_t k = 0; k < pl.size(); ++k) {
    CHECK(pl[k].x() == doctest::Approx(0.1 + 0.2 * k));
    CHECK(pl[k].y() == doctest::Approx(0.25 * s2::snake_half_width(s, pl[k].x())));
  }
  CHECK_THROWS_WITH_AS(s2::frame_polyline(sf, 0, 0, 1, 1), "frame_polyline: K must be >= 2 (got 1)",
                       Error);
  CHECK_THROWS_WITH_AS(s2::frame_polyline(sf, 1.5, 0, 1, 4),
                       "frame_polyline: w must be in [-1, 1] (got 1.5)", Error);
  CHECK_THROWS_WITH_AS(s2::frame_polyline(sf, 0, -0.1, 1, 4),
                       "frame_polyline: u0 must be in [0, 1] (got -0.1)", Error);
}

TEST_CASE("generator parameter errors name the parameter and its range") {
  CHECK_THROWS_WITH_AS(s2::rectangle(1, 1, 0, 1), "rectangle: nx must be >= 1 (got 0)", Error);
  CHECK_THROWS_WITH_AS(s2::rectangle(-1, 1, 1, 1), "rectangle: length must be > 0 (got -1)", Error);
  CHECK_THROWS_WITH_AS(s2::rectangle(1, 0, 1, 1), "rectangle: height must be > 0 (got 0)", Error);
  CHECK_THROWS_WITH_AS(s2::capsule(1, 0.1, 4, 1), "capsule: ny must be >= 2 (got 1)", Error);
  CHECK_THROWS_WITH_AS(s2::capsule(1, std::nan(""), 4, 2), "capsule: radius must be > 0 (got nan)",
                       Error);
  CHECK_THROWS_WITH_AS(s2::snake(s2::SnakeShape{}, 10, 0), "snake: n_across must be >= 1 (got 0)",
                       Error);
  CHECK_THROWS_WITH_AS(s3::box(1, 1, 1, 1, 1, 0), "box: nz must be >= 1 (got 0)", Error);
  CHECK_THROWS_WITH_AS(s3::box(1, 1, -2, 1, 1, 1), "box: lz must be > 0 (got -2)", Error);
  CHECK_THROWS_WITH_AS(s3::cylinder(1, 0.1, 4, 0), "cylinder: n_radial must be >= 1 (got 0)",
                       Error);
  CHECK_THROWS_WITH_AS(s3::cylinder(0, 0.1, 4, 2), "cylinder: length must be > 0 (got 0)", Error);
  CHECK_THROWS_WITH_AS(s3::frame_polyline(s3::box_frame(1, 1, 1), 0, 2, 0, 1, 3),
                       "frame_polyline: w2 must be in [-1, 1] (got 2)", Error);
}

// ---------------------------------------------------------------------------------------------
// 3D generators

TEST_CASE("box: positive, conforming, exact volume, boundary on the box faces") {
  for (auto [nx, ny, nz] : {std::array{1, 1, 1}, {3, 2, 1}, {5, 3, 4}}) {
    CAPTURE(nx);
    CAPTURE(ny);
    CAPTURE(nz);
    const double lx = 1.5, ly = 0.3, lz = 0.2;
    const s3::TetMesh m = s3::box(lx, ly, lz, nx, ny, nz);
    CHECK(m.X.cols() == (nx + 1) * (ny + 1) * (nz + 1));
    CHECK(m.T.cols() == 6 * nx * ny * nz);
    const auto c = check_mesh<3>(m.X, m.T, [&](const Eigen::Vector3d& p) {
      return near(p.x(), 0) || near(p.x(), lx) || near(std::abs(p.y()), ly / 2) ||
             near(std::abs(p.z()), lz / 2);
    });
    CHECK(c.boundary.size() == static_cast<size_t>(4 * (nx * ny + ny * nz + nz * nx)));
    // Every boundary triangle lies in one face of the box (not only its vertices).
    int across = 0;
    for (const auto& f : c.boundary) {
      Eigen::Matrix3d P;
      for (int k = 0; k < 3; ++k) P.col(k) = m.X.col(f[static_cast<size_t>(k)]);
      const bool flat = near(P.row(0).minCoeff(), P.row(0).maxCoeff()) ||
                        near(P.row(1).minCoeff(), P.row(1).maxCoeff()) ||
                        near(P.row(2).minCoeff(), P.row(2).maxCoeff());
      if (!flat) ++across;
    }
    CHECK(across == 0);
    CHECK(total_measure<3>(m.X, m.T) == doctest::Approx(lx * ly * lz).epsilon(1e-12));
  }
}

TEST_CASE("cylinder: positive, conforming, boundary on the cylinder surface") {
  const double L = 1.0, r = 0.1;
  for (auto [na, nr] : {std::pair{1, 1}, {2, 2}, {4, 3}, {10, 4}, {6, 8}}) {
    CAPTURE(na);
    CAPTURE(nr);
    const s3::TetMesh m = s3::cylinder(L, r, na, nr);
    CHECK(m.X.cols() == (na + 1) * (nr + 1) * (nr + 1));
    CHECK(m.T.cols() == 6 * na * nr * nr);
    const auto c = check_mesh<3>(m.X, m.T, [&](const Eigen::Vector3d& p) {
      return near(p.x(), 0) || near(p.x(), L) || near(std::hypot(p.y(), p.z()), r, 1e-14);
    });
    CHECK(c.boundary.size() == static_cast<size_t>(2 * 2 * nr * nr + na * 4 * nr * 2));
    // Every boundary triangle is on an end cap or has all three vertices on the surface.
    int across = 0;
    for (const auto& f : c.boundary) {
      bool cap0 = true, cap1 = true, side = true;
      for (int v : f) {
        cap0 = cap0 && near(m.X(0, v), 0);
        cap1 = cap1 && near(m.X(0, v), L);
        side = side && near(std::hypot(m.X(1, v), m.X(2, v)), r, 1e-14);
      }
      if (!(cap0 || cap1 || side)) ++across;
    }
    CHECK(across == 0);
    CHECK(total_measure<3>(m.X, m.T) < kPi * r * r * L);
  }
  // Quality does not decay with refinement (cells kept near-cubic: dx ~ 2 r / n_radial).
  for (auto [na, nr] : {std::pair{10, 2}, {20, 4}, {40, 8}, {80, 16}}) {
    const s3::TetMesh d = s3::cylinder(L, r, na, nr);
    const double q = min_dihedral_deg(d.X, d.T);
    MESSAGE("cylinder(1, 0.1, ", na, ", ", nr, "): ", d.X.cols(), " vertices, ", d.T.cols(),
            " tets, min dihedral angle ", q, " deg");
    CHECK(q > 15.0);
  }
}

TEST_CASE("cylinder: volume converges to pi r^2 L at second order") {
  const double L = 1.0, r = 0.1, exact = kPi * r * r * L;
  const s3::TetMesh coarse = s3::cylinder(L, r, 3, 4), fine = s3::cylinder(L, r, 3, 8);
  const double e1 = exact - total_measure<3>(coarse.X, coarse.T);
  const double e2 = exact - total_measure<3>(fine.X, fine.T);
  const double order = std::log2(e1 / e2);
  MESSAGE("cylinder volume error ", e1 / exact, " -> ", e2 / exact, ", order ", order);
  CHECK(e2 > 0);
  CHECK(order > 1.7);
  CHECK(order < 2.3);
}

TEST_CASE("frames: 3D frames map to the body") {
  const s3::BodyFrame3 bf = s3::box_frame(2, 0.4, 0.2);
  CHECK(bf.length == 2);
  CHECK((bf.point(0.5, 1, -1) - Eigen::Vector3d(1, 0.2, -0.1)).norm() < 1e-15);
  const s3::BodyFrame3 cf = s3::cylinder_frame(1, 0.1);
  CHECK((cf.point(0.25, 0.5, 0) - Eigen::Vector3d(0.25, 0.05, 0)).norm() < 1e-15);
  CHECK(cf.point(0.3, 1, 1).tail<2>().norm() == doctest::Approx(0.1)); // corner -> surface
  CHECK(cf.point(0.3, -1, 0.4).tail<2>().norm() == doctest::Approx(0.1));
  const auto pl = s3::frame_polyline(cf, 0.5, -0.5, 0, 1, 11);
  REQUIRE(pl.size() == 11);
  for (size_t k = 0; k < pl.size(); ++k) CHECK(pl[k].x() == doctest::Approx(0.1 * k));
}

// ---------------------------------------------------------------------------------------------
// Both dimensions

namespace {

template <int D> struct Body {
  Points<D> X;
  Elements<D> T;
  std::string name;
  std::vector<std::vector<Eigen::Matrix<double, D, 1>>> polylines;
};

template <int D> std::vector<Body<D>> bodies();

template <> std::vector<Body<2>> bodies<2>() {
  std::vector<Body<2>> out;
  auto add = [&](const s2::TriMesh& m, const s2::BodyFrame2& f, std::string name) {
    Body<2> b{m.X, m.T, std::move(name), {}};
    for (double w : {-0.7, 0.0, 0.7})
      for (const auto& [u0, u1] : {std::pair{0.02, 0.98}, {0.5, 0.1}})
        b.polylines.push_back(s2::frame_polyline(f, w, u0, u1, 25));
    out.push_back(std::move(b));
  };
  add(s2::rectangle(1, 0.1, 20, 2), s2::rectangle_frame(1, 0.1), "rectangle");
  add(s2::capsule(1, 0.1, 40, 8), s2::capsule_frame(1, 0.1), "capsule");
  add(s2::capsule(1, 0.1, 10, 2), s2::capsule_frame(1, 0.1), "coarse capsule");
  add(s2::snake(s2::SnakeShape{}, 60, 6), s2::snake_frame(s2::SnakeShape{}), "snake");
  return out;
}

template <> std::vector<Body<3>> bodies<3>() {
  std::vector<Body<3>> out;
  auto add = [&](const s3::TetMesh& m, const s3::BodyFrame3& f, std::string name) {
    Body<3> b{m.X, m.T, std::move(name), {}};
    for (auto [w1, w2] : {std::pair{0.0, 0.0}, {0.7, 0.0}, {-0.7, 0.7}, {0.0, -0.95}})
      b.polylines.push_back(s3::frame_polyline(f, w1, w2, 0.0, 1.0, 15));
    out.push_back(std::move(b));
  };
  add(s3::box(1, 0.1, 0.1, 10, 2, 2), s3::box_frame(1, 0.1, 0.1), "box");
  add(s3::cylinder(1, 0.1, 10, 4), s3::cylinder_frame(1, 0.1), "cylinder");
  add(s3::cylinder(1, 0.1, 5, 2), s3::cylinder_frame(1, 0.1), "coarse cylinder");
  return out;
}

/// Writes (X, T) as Gmsh 2.2 or 4.1 with the things real files have: sparse node tags, an
/// unused node, lower-dimensional elements, extra sections, and element `flip` stored with
/// negative orientation.
template <int D>
void write_msh(const std::string& path, const Points<D>& X, const Elements<D>& T, bool v41,
               Eigen::Index flip) {
  std::ofstream f(path);
  f << std::setprecision(17);
  const Eigen::Index nv = X.cols(), ne = T.cols();
  auto tag = [](Eigen::Index v) { return 10 + 3 * v; };
  auto coords = [&](Eigen::Index v) {
    std::ostringstream s;
    s << std::setprecision(17) << X(0, v) << " " << X(1, v) << " " << (D == 3 ? X(D - 1, v) : 0.0);
    return s.str();
  };
  auto nodes_of = [&](Eigen::Index e) {
    std::array<int, D + 1> n;
    for (int k = 0; k <= D; ++k) n[static_cast<size_t>(k)] = T(k, e);
    if (e == flip) std::swap(n[1], n[2]);
    std::string s;
    for (int v : n) s.append(" ").append(std::to_string(tag(v))); // (+ trips GCC 12 -Wrestrict)
    return s;
  };
  const int type = D == 2 ? 2 : 4, low_type = D == 2 ? 1 : 2;
  // The lower-dimensional element: the first D vertices of element 0 (a boundary-like facet).
  std::string low;
  for (int k = 0; k < D; ++k) low.append(" ").append(std::to_string(tag(T(k, 0))));
  if (!v41) {
    f << "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n";
    f << "$PhysicalNames\n1\n" << D << " 1 \"body\"\n$EndPhysicalNames\n";
    f << "$Nodes\n" << nv + 1 << "\n";
    f << "5 9 9 9\n"; // unused node
    for (Eigen::Index v = 0; v < nv; ++v) f << tag(v) << " " << coords(v) << "\n";
    f << "$EndNodes\n$Elements\n" << ne + 2 << "\n";
    f << "1 15 2 0 1 " << tag(0) << "\n";
    f << "2 " << low_type << " 2 0 1" << low << "\n";
    for (Eigen::Index e = 0; e < ne; ++e)
      f << 100 + e << " " << type << " 2 1 1" << nodes_of(e) << "\n";
    f << "$EndElements\n";
  } else {
    f << "$MeshFormat\n4.1 0 8\n$EndMeshFormat\n";
    f << "$Entities\n0 0 0 1\n1 0 0 0 1 1 1 1 0 0\n$EndEntities\n";
    const Eigen::Index half = nv / 2;
    f << "$Nodes\n3 " << nv + 1 << " 5 " << tag(nv - 1) << "\n";
    f << "0 1 0 1\n5\n9 9 9\n";
    f << D << " 1 0 " << half << "\n";
    for (Eigen::Index v = 0; v < half; ++v) f << tag(v) << "\n";
    for (Eigen::Index v = 0; v < half; ++v) f << coords(v) << "\n";
    f << D << " 1 1 " << nv - half << "\n"; // parametric block: extra u v values per node
    for (Eigen::Index v = half; v < nv; ++v) f << tag(v) << "\n";
    for (Eigen::Index v = half; v < nv; ++v) f << coords(v) << " 0.5 0.5\n";
    f << "$EndNodes\n";
    const Eigen::Index eh = ne / 2;
    f << "$Elements\n3 " << ne + 1 << " 1 " << 100 + ne << "\n";
    f << D - 1 << " 1 " << low_type << " 1\n1" << low << "\n";
    f << D << " 1 " << type << " " << eh << "\n";
    for (Eigen::Index e = 0; e < eh; ++e) f << 100 + e << nodes_of(e) << "\n";
    f << D << " 1 " << type << " " << ne - eh << "\n";
    for (Eigen::Index e = eh; e < ne; ++e) f << 100 + e << nodes_of(e) << "\n";
    f << "$EndElements\n";
  }
}

/// A fresh directory under the system temp dir, removed at scope exit.
struct TempDir {
  std::filesystem::path path;
  TempDir() {
    std::random_device rd;
    path = std::filesystem::temp_directory_path() /
           ("actspline_test_gmsh_" + std::to_string(rd()) + std::to_string(rd()));
    std::filesystem::create_directories(path);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path, ec);
  }
  std::string file(const std::string& name, const std::string& content = "") const {
    const std::string p = (path / name).string();
    if (!content.empty()) std::ofstream(p) << content;
    return p;
  }
};

using D2 = std::integral_constant<int, 2>;
using D3 = std::integral_constant<int, 3>;

} // namespace

TEST_CASE_TEMPLATE("frame_polyline points lie inside the mesh outline", Dim, D2, D3) {
  constexpr int D = Dim::value;
  for (const auto& b : bodies<D>()) {
    CAPTURE(b.name);
    int outside = 0;
    for (const auto& line : b.polylines)
      for (const auto& p : line)
        if (!inside_mesh<D>(b.X, b.T, p)) ++outside;
    CHECK(outside == 0);
  }
  // The test can fail: a point just beyond the body is outside.
  const auto b = bodies<D>().front();
  Eigen::Matrix<double, D, 1> beyond = b.polylines.front().back();
  beyond.x() = b.X.row(0).maxCoeff() + 1e-6;
  CHECK_FALSE(inside_mesh<D>(b.X, b.T, beyond));
}

TEST_CASE_TEMPLATE("Gmsh round trip (2.2 and 4.1): equal positions and elements", Dim, D2, D3) {
  constexpr int D = Dim::value;
  const TempDir dir;
  for (const auto& b : bodies<D>()) {
    for (bool v41 : {false, true}) {
      CAPTURE(b.name);
      CAPTURE(v41);
      const std::string path = dir.file(b.name + (v41 ? "_41.msh" : "_22.msh"));
      write_msh<D>(path, b.X, b.T, v41, 1);
      const actspline::GmshMesh<D> m = actspline::read_gmsh<D>(path);
      CHECK(m.flipped == 1);
      REQUIRE(m.X.cols() == b.X.cols()); // the unused node was dropped
      REQUIRE(m.T.cols() == b.T.cols()); // lower-dimensional elements were skipped
      CHECK(m.X == b.X);
      CHECK(m.T == b.T);
      CHECK(count_bad_elements<D>(m.X, m.T) == 0);
    }
  }
}

TEST_CASE_TEMPLATE("Gmsh reader renumbers, keeping only used nodes in file order", Dim, D2, D3) {
  constexpr int D = Dim::value;
  const TempDir dir;
  // Nodes 7 (unused), 3, 9, 4, 8 (D = 3 only); one element using them out of order.
  std::string s = "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$Nodes\n5\n7 5 5 0\n3 0 0 0\n9 1 0 0\n"
                  "4 0 1 0\n8 0 0 1\n$EndNodes\n$Elements\n1\n";
  s += D == 2 ? "1 2 0 9 4 3\n" : "1 4 0 9 4 3 8\n";
  s += "$EndElements\n";
  if (D == 2) s.replace(s.find("8 0 0 1"), 7, "8 0 0 0");
  const auto m = actspline::read_gmsh<D>(dir.file("renumber.msh", s));
  CHECK(m.X.cols() == D + 1);
  CHECK(m.X.col(0).norm() == 0.0); // node 3 comes first in the file
  CHECK(m.X(0, 1) == 1.0);         // node 9
  CHECK(m.X(1, 2) == 1.0);         // node 4
  Eigen::Matrix<int, D + 1, 1> want;
  if constexpr (D == 2)
    want << 1, 2, 0;
  else
    want << 1, 2, 0, 3;
  // Stored as (9, 4, 3[, 8]) = (1, 2, 0[, 3]), positively oriented.
  CHECK(m.T.col(0) == want);
  CHECK(m.flipped == 0);
}

TEST_CASE_TEMPLATE("Gmsh reader errors name the file and line", Dim, D2, D3) {
  constexpr int D = Dim::value;
  const TempDir dir;
  using actspline::read_gmsh;
  const std::string missing = (dir.path / "x.msh").string();
  CHECK_THROWS_WITH_AS(read_gmsh<D>(missing), ("cannot open mesh file '" + missing + "'").c_str(),
                       Error);

  const std::string head = "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n";
  const std::string bad_node =
      dir.file("bad_node.msh", head + "$Nodes\n3\n1 0 0 0\n2 0.5 abc 0\n3 1 1 0\n$EndNodes\n");
  CHECK_THROWS_WITH_AS(read_gmsh<D>(bad_node),
                       (bad_node + ":7: expected a node 'tag x y z', got '2 0.5 abc 0'").c_str(),
                       Error);

  const std::string nodes = "$Nodes\n4\n1 0 0 0\n2 1 0 0\n3 0 1 0\n4 0 0 1\n$EndNodes\n";
  const std::string short_el =
      dir.file("short.msh", head + nodes + "$Elements\n1\n1 " + (D == 2 ? "2 0 1 2" : "4 0 1 2 3") +
                                "\n$EndElements\n");
  const std::string want_short =
      short_el + ":13: expected an element of type " + (D == 2 ? "2" : "4") + " with 0 tags and " +
      std::to_string(D + 1) + " nodes, got '1 " + (D == 2 ? "2 0 1 2" : "4 0 1 2 3") + "'";
  CHECK_THROWS_WITH_AS(read_gmsh<D>(short_el), want_short.c_str(), Error);

  const std::string binary = dir.file("bin.msh", "$MeshFormat\n2.2 1 8\n");
  CHECK_THROWS_WITH_AS(read_gmsh<D>(binary),
                       (binary + ": binary Gmsh files are not supported; save as ASCII").c_str(),
                       Error);

  const std::string v40 = dir.file("v40.msh", "$MeshFormat\n4 0 8\n$EndMeshFormat\n");
  CHECK_THROWS_WITH_AS(
      read_gmsh<D>(v40),
      (v40 + ":2: unsupported Gmsh format version 4 (supported: 2.2 and 4.1)").c_str(), Error);

  const std::string lines_only =
      dir.file("lines.msh", head + nodes + "$Elements\n1\n1 1 0 1 2\n$EndElements\n");
  const std::string want_none =
      lines_only + ": no elements of dimension " + std::to_string(D) +
      (D == 2 ? " (3-node triangles, Gmsh type 2)" : " (4-node tetrahedra, Gmsh type 4)");
  CHECK_THROWS_WITH_AS(read_gmsh<D>(lines_only), want_none.c_str(), Error);

  const std::string undefined =
      dir.file("undef.msh", head + nodes + "$Elements\n1\n7 " +
                                (D == 2 ? "2 0 1 2 5" : "4 0 1 2 3 5") + "\n$EndElements\n");
  CHECK_THROWS_WITH_AS(
      read_gmsh<D>(undefined),
      (undefined + ":13: element 7 uses node 5, which $Nodes does not define").c_str(), Error);

  const std::string unterminated = dir.file("unterm.msh", head + "$Nodes\n1\n1 0 0 0\n");
  CHECK_THROWS_WITH_AS(read_gmsh<D>(unterminated),
                       (unterminated + ":6: expected $EndNodes, got end of file").c_str(), Error);

  if constexpr (D == 2) {
    const std::string lifted =
        dir.file("lifted.msh", head + nodes + "$Elements\n1\n1 2 0 1 2 4\n$EndElements\n");
    CHECK_THROWS_WITH_AS(
        read_gmsh<2>(lifted),
        (lifted + ":9: node 4 has z = 1, but a 2D mesh must lie in the plane z = 0").c_str(),
        Error);
    const std::string flat = dir.file(
        "flat.msh", head + "$Nodes\n3\n1 0 0 0\n2 1 0 0\n3 2 0 0\n$EndNodes\n$Elements\n1\n"
                           "4 2 0 1 2 3\n$EndElements\n");
    CHECK_THROWS_WITH_AS(read_gmsh<2>(flat),
                         (flat + ":12: element 4 is degenerate (zero area)").c_str(), Error);
  }
}

TEST_CASE_TEMPLATE("Gmsh reader: boundary elements are counted, other dropped elements are errors",
                   Dim, D2, D3) {
  // Issue 13, item 7: nothing is dropped silently.
  constexpr int D = Dim::value;
  const TempDir dir;
  using actspline::read_gmsh;
  const std::string head = "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n";
  const std::string nodes = D == 2 ? "$Nodes\n4\n1 0 0 0\n2 1 0 0\n3 0 1 0\n4 1 1 0\n$EndNodes\n"
                                   : "$Nodes\n4\n1 0 0 0\n2 1 0 0\n3 0 1 0\n4 0 0 1\n$EndNodes\n";
  const std::string simplex = D == 2 ? "9 2 0 1 2 3\n" : "9 4 0 1 2 3 4\n";
  // Two points, three lines and (3D) one triangle beside the simplex: counted.
  std::string els = "1 15 0 1\n2 15 0 2\n3 1 0 1 2\n4 1 0 2 3\n5 1 0 3 1\n";
  if (D == 3) els += "6 2 0 1 2 3\n";
  const std::string counted =
      dir.file("counted.msh", head + nodes + "$Elements\n" + std::to_string(D == 2 ? 6 : 7) + "\n" +
                                  els + simplex + "$EndElements\n");
  const auto m = read_gmsh<D>(counted);
  CHECK(m.T.cols() == 1);
  CHECK(m.skipped[0] == 2);
  CHECK(m.skipped[1] == 3);
  CHECK(m.skipped[2] == (D == 3 ? 1 : 0));
  // A quad (2D) or a prism (3D) beside the simplex: an error naming it and its line.
  const std::string other = dir.file(
      "other.msh", head + nodes + "$Elements\n2\n" + simplex +
                       (D == 2 ? "10 3 0 1 2 4 3\n" : "10 6 0 1 2 3 4 1 2\n") + "$EndElements\n");
  CHECK_THROWS_WITH_AS(
      read_gmsh<D>(other),
      (other + ":14: element 10 has Gmsh type " + (D == 2 ? "3" : "6") + ", a " +
       std::to_string(D) + "D element other than " +
       (D == 2 ? "3-node triangles" : "4-node tetrahedra") +
       " (quads or higher order are not supported; re-mesh with first-order simplices)")
          .c_str(),
      Error);
  // An unknown type.
  const std::string unknown = dir.file("unknown.msh", head + nodes + "$Elements\n2\n" + simplex +
                                                          "11 99 0 1\n$EndElements\n");
  CHECK_THROWS_WITH_AS(read_gmsh<D>(unknown),
                       (unknown +
                        ":14: element 11 has Gmsh type 99, which this reader does not "
                        "know (it reads " +
                        (D == 2 ? "3-node triangles, type 2)" : "4-node tetrahedra, type 4)"))
                           .c_str(),
                       Error);
  if constexpr (D == 2) {
    // A tetrahedron in a 2D scene.
    const std::string tet = dir.file("tet.msh", head + nodes + "$Elements\n2\n" + simplex +
                                                    "12 4 0 1 2 3 4\n$EndElements\n");
    CHECK_THROWS_WITH_AS(read_gmsh<2>(tet),
                         (tet + ":14: element 12 is 3D (Gmsh type 4) in a 2D scene; set "
                                "dimension to 3 to read this mesh")
                             .c_str(),
                         Error);
  }
}

TEST_CASE("Gmsh reader: a line quoted in a message has its control characters escaped") {
  // The fuzz target's finding: "got '...'" echoed a carriage return or a vertical tab, and the
  // message no longer was one line on a terminal.
  const TempDir dir;
  const std::string f = dir.file("ctl.msh", std::string("\r\x0b\n"));
  CHECK_THROWS_WITH_AS(actspline::read_gmsh<3>(f),
                       (f + ":1: expected $MeshFormat (is this a Gmsh .msh file?), got "
                            "'\\x0d\\x0b'")
                           .c_str(),
                       Error);
  // Every message of the reader, not only "got": a stray end marker with a control character.
  const std::string g =
      dir.file("end.msh", std::string("$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$EndX\x10\n"));
  CHECK_THROWS_WITH_AS(actspline::read_gmsh<3>(g),
                       (g + ":4: unexpected $EndX\\x10 outside its section").c_str(), Error);
}

TEST_CASE("Gmsh reader: a node count the file cannot hold is an error before any allocation") {
  // Issue 13, item 6: an MSH 4.1 block announcing 4e8 nodes took 3.1 GB and 10 s before failing.
  const TempDir dir;
  const std::string f =
      dir.file("big.msh", "$MeshFormat\n4.1 0 8\n$EndMeshFormat\n$Nodes\n1 400000000 1 "
                          "400000000\n2 1 0 400000000\n1\n$EndNodes\n");
  CHECK_THROWS_WITH_AS(actspline::read_gmsh<2>(f),
                       (f + ":6: the node block announces 400000000 nodes, more than the file (94 "
                            "bytes) can hold")
                           .c_str(),
                       Error);
}
