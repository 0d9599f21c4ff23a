#include "src3d/generators.hpp"

#include "core/simplex.hpp"

#include <Eigen/Dense>

#include <algorithm>
#include <array>
#include <cmath>
#include <sstream>
#include <string>

namespace actspline::src3d {

namespace {

[[noreturn]] void fail(const char* fn, const char* what, const char* range, double got) {
  std::ostringstream os;
  os << fn << ": " << what << " must be " << range << " (got " << got << ")";
  throw Error(os.str());
}

void require_positive(const char* fn, const char* name, double v) {
  if (!(v > 0.0) || !std::isfinite(v)) fail(fn, name, "> 0", v);
}

void require_at_least_1(const char* fn, const char* name, int v) {
  if (v < 1) fail(fn, name, ">= 1", v);
}

/// Concentric square-to-disc map (see src2d/generators.cpp): the square of half-side
/// max(|a|, |b|) goes to the circle of that radius, along rays from the centre. Bi-Lipschitz,
/// so cell quality does not decay under refinement (the elliptical map's does, at the corners).
Eigen::Vector2d square_to_disc(double a, double b) {
  const double rho = std::max(std::abs(a), std::abs(b)), n = std::hypot(a, b);
  if (n == 0.0) return {0.0, 0.0};
  return Eigen::Vector2d(a, b) * (rho / n);
}

/// The 6 axis permutations of the Kuhn split.
constexpr std::array<std::array<int, 3>, 6> kPerms{
    {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}}};

/// Structured tet mesh on an (n0+1) x (n1+1) x (n2+1) vertex grid placed by pos(i0, i1, i2),
/// vertex column (i2 (n1+1) + i1) (n0+1) + i0. Each cell is Kuhn-split starting from its
/// corner selected by flip(axis, cell index) (false: the low corner along that axis). Tets are
/// oriented by their actual (mapped) volume.
template <class Pos, class Flip>
TetMesh structured(int n0, int n1, int n2, Pos pos, Flip flip, const char* fn) {
  TetMesh m;
  const Eigen::Index nv = static_cast<Eigen::Index>(n0 + 1) * (n1 + 1) * (n2 + 1);
  m.X.resize(3, nv);
  auto id = [&](int i0, int i1, int i2) { return (i2 * (n1 + 1) + i1) * (n0 + 1) + i0; };
  for (int i2 = 0; i2 <= n2; ++i2)
    for (int i1 = 0; i1 <= n1; ++i1)
      for (int i0 = 0; i0 <= n0; ++i0) m.X.col(id(i0, i1, i2)) = pos(i0, i1, i2);
  m.T.resize(4, static_cast<Eigen::Index>(6) * n0 * n1 * n2);
  Eigen::Index e = 0;
  for (int c2 = 0; c2 < n2; ++c2)
    for (int c1 = 0; c1 < n1; ++c1)
      for (int c0 = 0; c0 < n0; ++c0) {
        const std::array<int, 3> cell{c0, c1, c2};
        std::array<int, 3> start, step;
        for (int a = 0; a < 3; ++a) {
          const bool f = flip(a, cell[a]);
          start[a] = cell[a] + (f ? 1 : 0);
          step[a] = f ? -1 : 1;
        }
        for (const auto& p : kPerms) {
          std::array<int, 3> g = start;
          Eigen::Vector4i t;
          t[0] = id(g[0], g[1], g[2]);
          for (int s = 0; s < 3; ++s) {
            g[p[s]] += step[p[s]];
            t[s + 1] = id(g[0], g[1], g[2]);
          }
          Eigen::Matrix3d J;
          for (int s = 0; s < 3; ++s) J.col(s) = m.X.col(t[s + 1]) - m.X.col(t[0]);
          const double det = J.determinant();
          if (!(std::abs(det) > 0.0)) throw Error(std::string(fn) + ": degenerate tetrahedron");
          if (det < 0.0) std::swap(t[2], t[3]);
          m.T.col(e++) = t;
        }
      }
  return m;
}

} // namespace

TetMesh box(double lx, double ly, double lz, int nx, int ny, int nz) {
  require_positive("box", "lx", lx);
  require_positive("box", "ly", ly);
  require_positive("box", "lz", lz);
  require_at_least_1("box", "nx", nx);
  require_at_least_1("box", "ny", ny);
  require_at_least_1("box", "nz", nz);
  return structured(
      nx, ny, nz,
      [&](int i, int j, int k) {
        return Eigen::Vector3d(lx * i / nx, ly * (static_cast<double>(j) / ny - 0.5),
                               lz * (static_cast<double>(k) / nz - 0.5));
      },
      [](int, int) { return false; }, "box");
}

BodyFrame3 box_frame(double lx, double ly, double lz) {
  require_positive("box_frame", "lx", lx);
  require_positive("box_frame", "ly", ly);
  require_positive("box_frame", "lz", lz);
  return {[=](double u, double w1, double w2) {
            return Eigen::Vector3d(u * lx, 0.5 * w1 * ly, 0.5 * w2 * lz);
          },
          lx};
}

TetMesh cylinder(double length, double radius, int n_along, int n_radial) {
  require_positive("cylinder", "length", length);
  require_positive("cylinder", "radius", radius);
  require_at_least_1("cylinder", "n_along", n_along);
  require_at_least_1("cylinder", "n_radial", n_radial);
  const int n = n_radial;
  return structured(
      n_along, n, n,
      [&](int i, int j, int k) {
        const Eigen::Vector2d d = radius * square_to_disc(-1.0 + 2.0 * j / n, -1.0 + 2.0 * k / n);
        return Eigen::Vector3d(i == n_along ? length : length * i / n_along, d.x(), d.y());
      },
      // Reflect the split across the axis: in the lower half of the cross-section start at the
      // cell's high corner, so the split's diagonal always points away from the axis.
      [n](int axis, int c) { return axis != 0 && 2 * c + 1 < n; }, "cylinder");
}

BodyFrame3 cylinder_frame(double length, double radius) {
  require_positive("cylinder_frame", "length", length);
  require_positive("cylinder_frame", "radius", radius);
  return {[=](double u, double w1, double w2) {
            const Eigen::Vector2d d = radius * square_to_disc(w1, w2);
            return Eigen::Vector3d(u * length, d.x(), d.y());
          },
          length};
}

std::vector<Eigen::Vector3d> frame_polyline(const BodyFrame3& frame, double w1, double w2,
                                            double u0, double u1, int K) {
  if (!frame.point) throw Error("frame_polyline: frame has no point function");
  if (K < 2) fail("frame_polyline", "K", ">= 2", K);
  if (!(u0 >= 0.0 && u0 <= 1.0)) fail("frame_polyline", "u0", "in [0, 1]", u0);
  if (!(u1 >= 0.0 && u1 <= 1.0)) fail("frame_polyline", "u1", "in [0, 1]", u1);
  if (!(w1 >= -1.0 && w1 <= 1.0)) fail("frame_polyline", "w1", "in [-1, 1]", w1);
  if (!(w2 >= -1.0 && w2 <= 1.0)) fail("frame_polyline", "w2", "in [-1, 1]", w2);
  std::vector<Eigen::Vector3d> out;
  out.reserve(static_cast<size_t>(K));
  for (int k = 0; k < K; ++k) {
    const double u = k == K - 1 ? u1 : u0 + (u1 - u0) * k / (K - 1);
    out.push_back(frame.point(u, w1, w2));
  }
  return out;
}

} // namespace actspline::src3d
