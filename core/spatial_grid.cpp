#include "core/spatial_grid.hpp"

#include <Eigen/Cholesky>
#include <Eigen/LU>

#include <algorithm>
#include <cmath>
#include <limits>

namespace actspline {

template <int D> SpatialGrid<D>::SpatialGrid(const Mesh<D>& mesh, double cell_size) : mesh_(&mesh) {
  const Vec lo = mesh.lower(), hi = mesh.upper();
  h_ = cell_size > 0 ? cell_size : 2.0 * mesh.mean_edge_length();
  // Keep the grid no larger than a few cells per element (long thin bodies).
  const Vec ext = hi - lo;
  for (;;) {
    double cells = 1;
    for (int d = 0; d < D; ++d) cells *= std::floor(ext[d] / h_) + 1;
    if (cells <= 4.0 * mesh.n_elements() + 64) break;
    h_ *= 1.5;
  }
  origin_ = lo;
  for (int d = 0; d < D; ++d) dims_[d] = int(std::floor(ext[d] / h_)) + 1;
  int n_cells = 1;
  for (int d = 0; d < D; ++d) n_cells *= dims_[d];

  const auto& X = mesh.rest();
  const auto& T = mesh.elements();
  inv_.resize(mesh.n_elements());
  // Counting sort of elements into every cell their bounding box overlaps.
  std::vector<std::vector<int>> cells(n_cells);
  for (int e = 0; e < mesh.n_elements(); ++e) {
    Vec a = X.col(T(0, e)), b = a;
    typename Simplex<D>::Mat Ds;
    for (int k = 1; k <= D; ++k) {
      a = a.cwiseMin(X.col(T(k, e)));
      b = b.cwiseMax(X.col(T(k, e)));
      Ds.col(k - 1) = X.col(T(k, e)) - X.col(T(0, e));
    }
    inv_[e] = Ds.inverse();
    for_cells(a, b, [&](int c) { cells[c].push_back(e); });
  }
  elem_offset_.assign(n_cells + 1, 0);
  for (int c = 0; c < n_cells; ++c) {
    elem_offset_[c + 1] = elem_offset_[c] + int(cells[c].size());
    elem_index_.insert(elem_index_.end(), cells[c].begin(), cells[c].end());
    cells[c].clear();
  }
  for (int v = 0; v < mesh.n_vertices(); ++v) cells[flat(cell_of(X.col(v)))].push_back(v);
  vert_offset_.assign(n_cells + 1, 0);
  for (int c = 0; c < n_cells; ++c) {
    vert_offset_[c + 1] = vert_offset_[c] + int(cells[c].size());
    vert_index_.insert(vert_index_.end(), cells[c].begin(), cells[c].end());
  }
}

template <int D> typename SpatialGrid<D>::Cell SpatialGrid<D>::cell_of(const Vec& p) const {
  Cell c;
  for (int d = 0; d < D; ++d)
    c[d] = std::clamp(int(std::floor((p[d] - origin_[d]) / h_)), 0, dims_[d] - 1);
  return c;
}

template <int D> int SpatialGrid<D>::flat(const Cell& c) const {
  int i = c[D - 1];
  for (int d = D - 2; d >= 0; --d) i = i * dims_[d] + c[d];
  return i;
}

template <int D>
template <class F>
void SpatialGrid<D>::for_cells(const Vec& lo, const Vec& hi, F&& f) const {
  const Cell a = cell_of(lo), b = cell_of(hi);
  Cell c = a;
  for (;;) {
    f(flat(c));
    int d = 0;
    while (d < D && ++c[d] > b[d]) c[d] = a[d], ++d;
    if (d == D) break;
  }
}

template <int D>
typename SpatialGrid<D>::Bary SpatialGrid<D>::barycentric(int e, const Vec& p) const {
  const Vec r = inv_[e] * (p - mesh_->rest().col(mesh_->elements()(0, e)));
  Bary b;
  b[0] = 1.0 - r.sum();
  b.template tail<D>() = r;
  return b;
}

template <int D> int SpatialGrid<D>::locate(const Vec& p, Bary& bary, double tol) const {
  for (int d = 0; d < D; ++d)
    if (p[d] < origin_[d] - h_ || p[d] > origin_[d] + h_ * dims_[d] + h_) return -1;
  const int c = flat(cell_of(p));
  int best = -1;
  double best_min = -std::numeric_limits<double>::infinity();
  for (int i = elem_offset_[c]; i < elem_offset_[c + 1]; ++i) {
    const int e = elem_index_[i];
    const Bary b = barycentric(e, p);
    const double m = b.minCoeff();
    if (m >= -tol && m > best_min) best = e, best_min = m, bary = b;
  }
  return best;
}

namespace {

// Barycentric coordinates of the point of simplex Xe (D x (D+1)) closest to p: the best of the
// orthogonal projections onto every face (each vertex subset's affine hull) that lands inside
// its face. Exact, and cheap enough for snapping (at most 15 subsets in 3D).
template <int D>
typename Simplex<D>::Bary closest_in_simplex(const Eigen::Matrix<double, D, D + 1>& Xe,
                                             const typename Simplex<D>::Vec& p) {
  using Bary = typename Simplex<D>::Bary;
  Bary best = Bary::Zero();
  double best_d = std::numeric_limits<double>::infinity();
  for (int mask = 1; mask < (1 << (D + 1)); ++mask) {
    int idx[D + 1], m = 0;
    for (int k = 0; k <= D; ++k)
      if (mask & (1 << k)) idx[m++] = k;
    // Minimise |x_0 + sum_a t_a (x_a - x_0) - p| over the face's affine hull.
    Eigen::Matrix<double, D, Eigen::Dynamic> A(D, m - 1);
    for (int a = 1; a < m; ++a) A.col(a - 1) = Xe.col(idx[a]) - Xe.col(idx[0]);
    Eigen::VectorXd t = Eigen::VectorXd::Zero(m - 1);
    if (m > 1) t = (A.transpose() * A).ldlt().solve(A.transpose() * (p - Xe.col(idx[0])));
    const double t0 = 1.0 - t.sum();
    if (t0 < -1e-12 || (m > 1 && t.minCoeff() < -1e-12)) continue;
    Bary b = Bary::Zero();
    b[idx[0]] = t0;
    for (int a = 1; a < m; ++a) b[idx[a]] = t[a - 1];
    b = b.cwiseMax(0.0);
    b /= b.sum();
    const double d = (Xe * b - p).squaredNorm();
    if (d < best_d) best_d = d, best = b;
  }
  return best;
}

} // namespace

template <int D> int SpatialGrid<D>::nearest(const Vec& p, Bary& bary) const {
  // Search growing shells of cells until a candidate is found and the shell is farther than it.
  const auto& X = mesh_->rest();
  const auto& T = mesh_->elements();
  int best = -1;
  double best_d = std::numeric_limits<double>::infinity();
  for (int ring = 1;; ++ring) {
    const Vec lo = p - Vec::Constant(ring * h_), hi = p + Vec::Constant(ring * h_);
    for_cells(lo, hi, [&](int c) {
      for (int i = elem_offset_[c]; i < elem_offset_[c + 1]; ++i) {
        const int e = elem_index_[i];
        Eigen::Matrix<double, D, D + 1> Xe;
        for (int k = 0; k <= D; ++k) Xe.col(k) = X.col(T(k, e));
        const Bary b = closest_in_simplex<D>(Xe, p);
        const Vec q = Xe * b;
        const double d = (q - p).norm();
        if (d < best_d) best_d = d, best = e, bary = b;
      }
    });
    int max_dims = 0;
    for (int d = 0; d < D; ++d) max_dims = std::max(max_dims, dims_[d]);
    if ((best >= 0 && best_d <= ring * h_) || ring > max_dims + 1) break;
  }
  return best;
}

template <int D>
void SpatialGrid<D>::vertices_within(const Vec& p, double r, std::vector<int>& out) const {
  const auto& X = mesh_->rest();
  for_cells(p - Vec::Constant(r), p + Vec::Constant(r), [&](int c) {
    for (int i = vert_offset_[c]; i < vert_offset_[c + 1]; ++i) {
      const int v = vert_index_[i];
      if ((X.col(v) - p).squaredNorm() <= r * r) out.push_back(v);
    }
  });
}

template class SpatialGrid<2>;
template class SpatialGrid<3>;

} // namespace actspline
