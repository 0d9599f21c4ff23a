#include "src2d/generators.hpp"

#include "core/simplex.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <sstream>
#include <string>

namespace actspline::src2d {

namespace {

[[noreturn]] void fail(const char* fn, const char* what, const char* range, double got) {
  std::ostringstream os;
  os << fn << ": " << what << " must be " << range << " (got " << got << ")";
  throw Error(os.str());
}

void require_positive(const char* fn, const char* name, double v) {
  if (!(v > 0.0) || !std::isfinite(v)) fail(fn, name, "> 0", v);
}

void require_at_least(const char* fn, const char* name, int v, int lo) {
  if (v < lo) fail(fn, name, lo == 1 ? ">= 1" : ">= 2", v);
}

/// Concentric square-to-disc map of (a, b) in [-1, 1]^2 to the unit disc: the square of
/// half-side rho = max(|a|, |b|) goes to the circle of radius rho, each point along its ray
/// from the centre. It keeps the axes (a, 0) and (0, b) fixed and puts the square's boundary on
/// the circle. It is bi-Lipschitz (unlike the elliptical map (a sqrt(1 - b^2/2),
/// b sqrt(1 - a^2/2)), whose Jacobian is singular at the square's corners: there the corner
/// cell's inner vertex lands O(h^2) from the circle, so the corner triangles' min angle decays
/// like 1/n, 25 deg at 8 cells across, 13 deg at 16, 3.5 deg at 64). With cells split along
/// the diagonal that points away from the centre, the min angle stays above 27 degrees at any
/// resolution.
Eigen::Vector2d square_to_disc(double a, double b) {
  const double rho = std::max(std::abs(a), std::abs(b)), n = std::hypot(a, b);
  if (n == 0.0) return {0.0, 0.0};
  return Eigen::Vector2d(a, b) * (rho / n);
}

/// Appends the two triangles of the CCW quad (p0, p1, p2, p3), split along p0-p2 when
/// `diag02`, else along p1-p3.
void add_quad(std::vector<Eigen::Vector3i>& tris, int p0, int p1, int p2, int p3, bool diag02) {
  if (diag02) {
    tris.emplace_back(p0, p1, p2);
    tris.emplace_back(p0, p2, p3);
  } else {
    tris.emplace_back(p0, p1, p3);
    tris.emplace_back(p1, p2, p3);
  }
}

TriMesh assemble(const std::vector<Eigen::Vector2d>& pts,
                 const std::vector<Eigen::Vector3i>& tris) {
  TriMesh m;
  m.X.resize(2, static_cast<Eigen::Index>(pts.size()));
  for (size_t i = 0; i < pts.size(); ++i) m.X.col(static_cast<Eigen::Index>(i)) = pts[i];
  m.T.resize(3, static_cast<Eigen::Index>(tris.size()));
  for (size_t e = 0; e < tris.size(); ++e) m.T.col(static_cast<Eigen::Index>(e)) = tris[e];
  return m;
}

/// Structured mesh of (nx+1) x (ny+1) vertices placed by `pos(i, j)`; vertex (i, j) is column
/// j*(nx+1) + i; cells split with checkerboard-alternating diagonals.
template <class Pos> TriMesh structured(int nx, int ny, Pos pos) {
  std::vector<Eigen::Vector2d> pts;
  pts.reserve(static_cast<size_t>((nx + 1) * (ny + 1)));
  for (int j = 0; j <= ny; ++j)
    for (int i = 0; i <= nx; ++i) pts.push_back(pos(i, j));
  std::vector<Eigen::Vector3i> tris;
  tris.reserve(static_cast<size_t>(2 * nx * ny));
  auto id = [nx](int i, int j) { return j * (nx + 1) + i; };
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i)
      add_quad(tris, id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1), (i + j) % 2 == 0);
  return assemble(pts, tris);
}

void check_snake(const char* fn, const SnakeShape& s) {
  require_positive(fn, "length", s.length);
  require_positive(fn, "width", s.width);
  require_positive(fn, "tip_width", s.tip_width);
  if (!(s.tip_width <= s.width)) fail(fn, "tip_width", "<= width", s.tip_width);
  require_positive(fn, "head_length", s.head_length);
  require_positive(fn, "tail_length", s.tail_length);
  if (!(s.head_length + s.tail_length <= s.length))
    fail(fn, "head_length + tail_length", "<= length", s.head_length + s.tail_length);
}

double half_width_unchecked(const SnakeShape& s, double x) {
  const double lo = 0.5 * s.tip_width, hi = 0.5 * s.width;
  if (x < s.tail_length) {
    const double t = x / s.tail_length;
    return lo + (hi - lo) * 0.5 * (1.0 - std::cos(std::numbers::pi * t));
  }
  if (x > s.length - s.head_length) {
    const double t = (s.length - x) / s.head_length;
    const double q = 1.0 - t;
    return lo + (hi - lo) * std::sqrt(std::max(0.0, 1.0 - q * q));
  }
  return hi;
}

} // namespace

TriMesh rectangle(double length, double height, int nx, int ny) {
  require_positive("rectangle", "length", length);
  require_positive("rectangle", "height", height);
  require_at_least("rectangle", "nx", nx, 1);
  require_at_least("rectangle", "ny", ny, 1);
  return structured(nx, ny, [&](int i, int j) {
    return Eigen::Vector2d(length * i / nx, height * (static_cast<double>(j) / ny - 0.5));
  });
}

BodyFrame2 rectangle_frame(double length, double height) {
  require_positive("rectangle_frame", "length", length);
  require_positive("rectangle_frame", "height", height);
  return {[=](double u, double w) { return Eigen::Vector2d(u * length, 0.5 * w * height); },
          length};
}

TriMesh capsule(double length, double radius, int nx, int ny) {
  require_positive("capsule", "length", length);
  require_positive("capsule", "radius", radius);
  require_at_least("capsule", "nx", nx, 1);
  require_at_least("capsule", "ny", ny, 2);
  // Cap depth coordinates s_0 = 0 < s_1 < ... < s_m = 1: the distinct |b_j|, so that the
  // half-square grid lines are the concentric squares the disc map sends to circles.
  const int m = (ny + 1) / 2;
  auto s_of = [ny](int k) { return k == 0 ? 0.0 : static_cast<double>(2 * k - ny % 2) / ny; };
  auto b_of = [ny](int j) { return -1.0 + 2.0 * j / ny; };

  std::vector<Eigen::Vector2d> pts;
  std::vector<Eigen::Vector3i> tris;
  // Straight part: vertex (i, j) is pts[j*(nx+1) + i], same layout as rectangle().
  for (int j = 0; j <= ny; ++j)
    for (int i = 0; i <= nx; ++i) pts.emplace_back(length * i / nx, radius * b_of(j));
  auto sid = [nx](int i, int j) { return j * (nx + 1) + i; };
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i)
      add_quad(tris, sid(i, j), sid(i + 1, j), sid(i + 1, j + 1), sid(i, j + 1), (i + j) % 2 == 0);

  // Caps: logical half-square grid (k, j), k = 0..m with a_k = side * s_k; k = 0 is the flat
  // side shared with the straight part's end column `i_end`.
  for (int side : {-1, +1}) {
    const double cx = side < 0 ? 0.0 : length;
    const int i_end = side < 0 ? 0 : nx;
    std::vector<int> id(static_cast<size_t>((m + 1) * (ny + 1)));
    auto cid = [&](int k, int j) -> int& { return id[static_cast<size_t>(j * (m + 1) + k)]; };
    for (int j = 0; j <= ny; ++j) {
      cid(0, j) = sid(i_end, j);
      for (int k = 1; k <= m; ++k) {
        cid(k, j) = static_cast<int>(pts.size());
        pts.push_back(Eigen::Vector2d(cx, 0.0) + radius * square_to_disc(side * s_of(k), b_of(j)));
      }
    }
    for (int j = 0; j < ny; ++j)
      for (int k = 0; k < m; ++k) {
        // Corners in logical space, CCW: (a0,b0), (a1,b0), (a1,b1), (a0,b1) with a0 < a1.
        const int k0 = side < 0 ? k + 1 : k, k1 = side < 0 ? k : k + 1;
        const double ac = side, bc = 2.0 * j + 1.0 - ny; // signs of the cell centre
        add_quad(tris, cid(k0, j), cid(k1, j), cid(k1, j + 1), cid(k0, j + 1), ac * bc >= 0.0);
      }
  }
  return assemble(pts, tris);
}

BodyFrame2 capsule_frame(double length, double radius) {
  require_positive("capsule_frame", "length", length);
  require_positive("capsule_frame", "radius", radius);
  const double total = length + 2.0 * radius;
  return {[=](double u, double w) {
            const double x = -radius + u * total;
            const double d = x < 0.0 ? -x : (x > length ? x - length : 0.0);
            const double hw = std::sqrt(std::max(0.0, radius * radius - d * d));
            return Eigen::Vector2d(x, w * hw);
          },
          total};
}

double snake_half_width(const SnakeShape& shape, double x) {
  check_snake("snake_half_width", shape);
  if (!(x >= 0.0 && x <= shape.length)) fail("snake_half_width", "x", "in [0, length]", x);
  return half_width_unchecked(shape, x);
}

TriMesh snake(const SnakeShape& shape, int n_along, int n_across) {
  check_snake("snake", shape);
  require_at_least("snake", "n_along", n_along, 1);
  require_at_least("snake", "n_across", n_across, 1);
  return structured(n_along, n_across, [&](int i, int j) {
    const double x = i == n_along ? shape.length : shape.length * i / n_along;
    return Eigen::Vector2d(x, half_width_unchecked(shape, x) * (2.0 * j / n_across - 1.0));
  });
}

BodyFrame2 snake_frame(const SnakeShape& shape) {
  check_snake("snake_frame", shape);
  return {[shape](double u, double w) {
            const double x = std::clamp(u * shape.length, 0.0, shape.length);
            return Eigen::Vector2d(x, w * half_width_unchecked(shape, x));
          },
          shape.length};
}

std::vector<Eigen::Vector2d> frame_polyline(const BodyFrame2& frame, double w, double u0, double u1,
                                            int K) {
  if (!frame.point) throw Error("frame_polyline: frame has no point function");
  if (K < 2) fail("frame_polyline", "K", ">= 2", K);
  if (!(u0 >= 0.0 && u0 <= 1.0)) fail("frame_polyline", "u0", "in [0, 1]", u0);
  if (!(u1 >= 0.0 && u1 <= 1.0)) fail("frame_polyline", "u1", "in [0, 1]", u1);
  if (!(w >= -1.0 && w <= 1.0)) fail("frame_polyline", "w", "in [-1, 1]", w);
  std::vector<Eigen::Vector2d> out;
  out.reserve(static_cast<size_t>(K));
  for (int k = 0; k < K; ++k) {
    const double u = k == K - 1 ? u1 : u0 + (u1 - u0) * k / (K - 1);
    out.push_back(frame.point(u, w));
  }
  return out;
}

} // namespace actspline::src2d
