#include "render/mesh3d.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>

namespace actspline::render {

Surface make_surface(const std::vector<std::array<int, 3>>& facets, const Elements3& T) {
  Surface s;
  s.tri = facets;
  const int nf = int(facets.size());
  s.element.assign(nf, -1);
  // The element of a facet: the tet among its first corner's tets that holds all three corners
  // (vertex -> tets in compressed rows).
  if (T.cols() > 0) {
    const int nv = T.maxCoeff() + 1;
    std::vector<int> offset(nv + 1, 0), tets(4 * T.cols());
    for (Eigen::Index e = 0; e < T.cols(); ++e)
      for (int k = 0; k < 4; ++k) ++offset[T(k, e) + 1];
    std::partial_sum(offset.begin(), offset.end(), offset.begin());
    std::vector<int> fill(offset.begin(), offset.end() - 1);
    for (Eigen::Index e = 0; e < T.cols(); ++e)
      for (int k = 0; k < 4; ++k) tets[fill[T(k, e)]++] = int(e);
    auto has = [&](int e, int v) {
      return T(0, e) == v || T(1, e) == v || T(2, e) == v || T(3, e) == v;
    };
    for (int f = 0; f < nf; ++f) {
      const auto& t = facets[f];
      if (t[0] < 0 || t[0] >= nv) continue;
      for (int k = offset[t[0]]; k < offset[t[0] + 1]; ++k)
        if (has(tets[k], t[1]) && has(tets[k], t[2])) {
          s.element[f] = tets[k];
          break;
        }
    }
  }
  // Edges: (a, b, facet) sorted, runs of one key are one edge.
  struct Half {
    int a, b, f;
  };
  std::vector<Half> h;
  h.reserve(3 * nf);
  for (int f = 0; f < nf; ++f)
    for (int k = 0; k < 3; ++k) {
      const int a = facets[f][k], b = facets[f][(k + 1) % 3];
      h.push_back({std::min(a, b), std::max(a, b), f});
    }
  std::sort(h.begin(), h.end(), [](const Half& x, const Half& y) {
    return x.a != y.a ? x.a < y.a : x.b != y.b ? x.b < y.b : x.f < y.f;
  });
  s.face_edges.assign(nf, {-1, -1, -1});
  for (size_t i = 0; i < h.size();) {
    size_t j = i;
    while (j < h.size() && h[j].a == h[i].a && h[j].b == h[i].b) ++j;
    const int id = int(s.edges.size());
    s.edges.push_back({h[i].a, h[i].b});
    // Two facets: an ordinary edge; one: a border; more (a non-manifold edge): the first two.
    s.edge_faces.push_back({h[i].f, j - i > 1 ? h[i + 1].f : -1});
    for (size_t k = i; k < j; ++k) {
      auto& fe = s.face_edges[h[k].f];
      for (int& slot : fe)
        if (slot < 0) {
          slot = id;
          break;
        }
    }
    i = j;
  }
  return s;
}

SurfaceView view_surface(const Surface& s, const Points3& X, const Projector& p,
                         const Light& light) {
  SurfaceView v;
  const Eigen::Index nv = X.cols();
  v.P.resize(nv);
  for (Eigen::Index j = 0; j < nv; ++j) v.P[j] = p.project(X.col(j));
  const int nf = int(s.tri.size());
  v.normal.resize(nf), v.depth.resize(nf), v.front.resize(nf), v.shade.resize(nf);
  v.visible_pos.resize(nf);
  const Vec3 l = light.direction(p);
  for (int f = 0; f < nf; ++f) {
    const auto& t = s.tri[f];
    const Vec3 a = X.col(t[0]), b = X.col(t[1]), c = X.col(t[2]);
    Vec3 n = (b - a).cross(c - a);
    const double len = n.norm();
    n = len > 0 ? Vec3(n / len) : Vec3::Zero();
    v.normal[f] = n;
    v.depth[f] = (v.P[t[0]].z() + v.P[t[1]].z() + v.P[t[2]].z()) / 3;
    v.front[f] = n.dot(p.to_eye((a + b + c) / 3)) > 0;
    v.visible_pos[f] = !p.persp || (v.P[t[0]].z() > 1e-3 * p.dist &&
                                    v.P[t[1]].z() > 1e-3 * p.dist && v.P[t[2]].z() > 1e-3 * p.dist);
    // Back faces are lit as if their normal were flipped (they are seen from inside).
    const Vec3 m = v.front[f] ? n : Vec3(-n);
    const double e = m.dot(p.to_eye((a + b + c) / 3));
    v.shade[f] = std::min(1.0, light.ambient + light.key * std::max(0.0, m.dot(l)) +
                                   light.head * std::max(0.0, e));
  }
  return v;
}

std::vector<int> back_to_front(const std::vector<double>& depth) {
  std::vector<int> order(depth.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return depth[a] > depth[b]; });
  return order;
}

std::vector<int> painter_order(const SurfaceView& v, bool front) {
  std::vector<int> out;
  for (int f = 0; f < int(v.front.size()); ++f)
    if (bool(v.front[f]) == front && v.visible_pos[f]) out.push_back(f);
  std::stable_sort(out.begin(), out.end(), [&](int a, int b) { return v.depth[a] > v.depth[b]; });
  return out;
}

std::vector<EdgeKind> classify_edges(const Surface& s, const SurfaceView& v, double feature_angle) {
  const double c = std::cos(feature_angle * M_PI / 180);
  std::vector<EdgeKind> k(s.edges.size(), EdgeKind::None);
  for (size_t e = 0; e < s.edges.size(); ++e) {
    const int f = s.edge_faces[e][0], g = s.edge_faces[e][1];
    if (g < 0)
      k[e] = EdgeKind::Border;
    else if (v.front[f] != v.front[g])
      k[e] = EdgeKind::Silhouette;
    else if (v.normal[f].dot(v.normal[g]) < c)
      k[e] = EdgeKind::Feature;
  }
  return k;
}

void paint_faces(Canvas& c, const std::vector<Face>& faces, bool seams, double u) {
  std::vector<double> depth(faces.size());
  for (size_t i = 0; i < faces.size(); ++i) depth[i] = faces[i].depth;
  for (int i : back_to_front(depth)) {
    const Face& f = faces[i];
    c.move_to(f.xy[0], f.xy[1]);
    for (int k = 1; k < f.n; ++k) c.line_to(f.xy[2 * k], f.xy[2 * k + 1]);
    c.close();
    if (seams) {
      c.fill(f.colour, f.alpha, true);
      c.stroke(f.colour, f.alpha, 0.5 * u);
    } else
      c.fill(f.colour, f.alpha);
  }
}

std::vector<CutPolygon> section(const Points3& X, const Elements3& T, const Vec3& point,
                                const Vec3& normal) {
  std::vector<CutPolygon> out;
  const Vec3 n = normal.normalized();
  std::vector<double> s(X.cols());
  for (Eigen::Index j = 0; j < X.cols(); ++j) s[j] = (X.col(j) - point).dot(n);
  auto cut = [&](int a, int b) { // the point on edge ab where s = 0
    const double t = s[a] / (s[a] - s[b]);
    return Vec3(X.col(a) + t * (X.col(b) - X.col(a)));
  };
  for (Eigen::Index e = 0; e < T.cols(); ++e) {
    int pos[4], neg[4], np = 0, nn = 0;
    for (int k = 0; k < 4; ++k) {
      const int v = T(k, e);
      if (s[v] > 0)
        pos[np++] = v;
      else
        neg[nn++] = v;
    }
    if (np == 0 || nn == 0) continue;
    CutPolygon c;
    c.element = int(e);
    if (np == 1 || nn == 1) { // one corner alone: a triangle of its three edges
      const int lone = np == 1 ? pos[0] : neg[0];
      const int* other = np == 1 ? neg : pos;
      for (int k = 0; k < 3; ++k) c.p[k] = cut(lone, other[k]);
      c.n = 3;
    } else { // two and two: a quadrilateral; consecutive edges share a face of the tet
      const int a = pos[0], b = pos[1], cc = neg[0], d = neg[1];
      c.p[0] = cut(a, cc), c.p[1] = cut(a, d), c.p[2] = cut(b, d), c.p[3] = cut(b, cc);
      c.n = 4;
    }
    out.push_back(c);
  }
  return out;
}

int clip_triangle(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& point,
                  const Vec3& normal, std::array<Vec3, 4>& out) {
  const Vec3 P[3] = {a, b, c};
  double s[3];
  for (int k = 0; k < 3; ++k) s[k] = (P[k] - point).dot(normal);
  int n = 0;
  for (int k = 0; k < 3; ++k) {
    const int l = (k + 1) % 3;
    const bool kin = s[k] <= 0, lin = s[l] <= 0;
    if (kin) out[n++] = P[k];
    if (kin != lin && n < 4) out[n++] = P[k] + (s[k] / (s[k] - s[l])) * (P[l] - P[k]);
  }
  return n;
}

} // namespace actspline::render
