#include "core/mesh.hpp"

#include <Eigen/LU>

#include <algorithm>
#include <map>
#include <sstream>

namespace actspline {

template <int D> double Mesh<D>::signed_measure(const Eigen::Matrix<double, D, D + 1>& Xe) {
  typename S::Mat Ds;
  for (int k = 0; k < D; ++k) Ds.col(k) = Xe.col(k + 1) - Xe.col(0);
  return Ds.determinant() / (D == 2 ? 2.0 : 6.0);
}

template <int D> Mesh<D>::Mesh(Points X0, Elements T) : X0_(std::move(X0)), T_(std::move(T)) {
  const int nv = n_vertices(), ne = n_elements();
  if (nv == 0 || ne == 0) throw Error("mesh has no elements");
  if (!X0_.allFinite()) throw Error("mesh has a vertex position that is not finite");
  std::vector<char> used(nv, 0);
  for (int e = 0; e < ne; ++e)
    for (int k = 0; k <= D; ++k) {
      const int v = T_(k, e);
      if (v < 0 || v >= nv) {
        std::ostringstream os;
        os << "element " << e << " refers to vertex " << v << ", but the mesh has " << nv
           << " vertices";
        throw ElementError(e, os.str());
      }
      used[v] = 1;
    }
  for (int v = 0; v < nv; ++v)
    if (!used[v]) throw Error("vertex " + std::to_string(v) + " belongs to no element");

  // Rest measures; a scale-aware threshold separates degenerate from small elements.
  vol_.resize(ne);
  Eigen::Matrix<double, D, D + 1> Xe;
  for (int e = 0; e < ne; ++e) {
    for (int k = 0; k <= D; ++k) Xe.col(k) = X0_.col(T_(k, e));
    vol_[e] = signed_measure(Xe);
  }
  const double mean = vol_.cwiseAbs().mean();
  for (int e = 0; e < ne; ++e) {
    if (vol_[e] <= 1e-12 * mean) {
      std::ostringstream os;
      os << "element " << e << " is " << (vol_[e] < 0 ? "inverted" : "degenerate") << " (signed "
         << (D == 2 ? "area " : "volume ") << vol_[e] << "; vertices must be ordered "
         << (D == 2 ? "counter-clockwise" : "with positive orientation") << ")";
      throw ElementError(e, os.str());
    }
  }
  vvol_ = Eigen::VectorXd::Zero(nv);
  for (int e = 0; e < ne; ++e)
    for (int k = 0; k <= D; ++k) vvol_[T_(k, e)] += vol_[e] / (D + 1);

  // Facets: the facet opposite local vertex k. Sorted keys find the shared ones.
  nbr_.setConstant(D + 1, ne, -1);
  std::map<Facet, std::pair<int, int>> seen; // sorted facet -> (element, local vertex)
  for (int e = 0; e < ne; ++e)
    for (int k = 0; k <= D; ++k) {
      Facet f;
      for (int j = 0, m = 0; j <= D; ++j)
        if (j != k) f[m++] = T_(j, e);
      Facet key = f;
      std::sort(key.begin(), key.end());
      auto [it, fresh] = seen.try_emplace(key, e, k);
      if (!fresh) {
        if (it->second.first < 0) {
          std::ostringstream os;
          os << "mesh is not a manifold: a facet is shared by more than two elements (element " << e
             << ")";
          throw Error(os.str());
        }
        nbr_(k, e) = it->second.first;
        nbr_(it->second.second, it->second.first) = e;
        it->second.first = -1; // mark as matched
      }
    }
  for (int e = 0; e < ne; ++e)
    for (int k = 0; k <= D; ++k) {
      if (nbr_(k, e) >= 0) continue;
      // Outward orientation. Moving vertex k to the end of (v0..vD) takes D - k transpositions.
      // With an even count, vertex k lies on the positive side of the remaining ordered facet:
      // in 2D that ordered edge already runs counter-clockwise, in 3D its normal points at
      // vertex k, i.e. inwards. So: flip odd facets in 2D and even facets in 3D.
      Facet f;
      for (int j = 0, m = 0; j <= D; ++j)
        if (j != k) f[m++] = T_(j, e);
      const bool odd = (D - k) % 2 == 1;
      if (odd == (D == 2)) std::swap(f[0], f[1]);
      boundary_.push_back(f);
    }

  // Vertex adjacency (edges of the elements) and mean edge length.
  std::vector<std::vector<int>> adj(nv);
  for (int e = 0; e < ne; ++e)
    for (int a = 0; a <= D; ++a)
      for (int b = 0; b <= D; ++b)
        if (a != b) adj[T_(a, e)].push_back(T_(b, e));
  vv_offset_.assign(nv + 1, 0);
  double sum = 0;
  long count = 0;
  for (int v = 0; v < nv; ++v) {
    auto& a = adj[v];
    std::sort(a.begin(), a.end());
    a.erase(std::unique(a.begin(), a.end()), a.end());
    vv_offset_[v + 1] = vv_offset_[v] + int(a.size());
    for (int w : a) {
      vv_index_.push_back(w);
      if (w > v) {
        sum += (X0_.col(w) - X0_.col(v)).norm();
        ++count;
      }
    }
  }
  mean_edge_ = sum / double(std::max<long>(count, 1));
}

template class Mesh<2>;
template class Mesh<3>;

} // namespace actspline
