#include "core/binding.hpp"

#include <Eigen/LU>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include <cmath>
#include <sstream>

namespace actspline {

// The spline stage is a gather (apply) and a scatter (add_transpose) over every (point, vertex)
// pair of the operator: with neighbourhoods of fixed physical radius these pairs grow with the
// mesh (about 160 per point at 6000 vertices), so both loops are written for throughput:
//  - the gather keeps two partial sums per row (even and odd entries), so that consecutive
//    multiply-adds do not wait on each other (one sum: the row is a chain of dependent adds);
//  - positions and velocities are gathered in one pass (apply_pair): a damped spline reads its
//    weights once;
//  - in 2D a vertex is one SSE2 register of two doubles; elsewhere plain loops over raw pointers.
// Sums are exact to rounding; their order differs from a one-sum loop in the last bits only.
// (Tried and not kept, measured with the `stages` bench: rows stored as runs of consecutive
// vertices, no faster in place; rows sorted by vertex, no faster. Rejected unmeasured: float
// weights, whose row sums would hold to 1e-7 rather than 1e-16, so the transfer would no longer
// conserve total force to rounding.)
namespace {

#if defined(__SSE2__)
inline __m128d madd(__m128d acc, double w, const double* x) {
  return _mm_add_pd(acc, _mm_mul_pd(_mm_set1_pd(w), _mm_loadu_pd(x)));
}
#endif

// out_m.col(i) = sum_j w_ij X_m.col(j) for K fields X_0 .. X_{K-1} in one pass over the operator.
template <int D, int K>
void gather(const RowOperator<D>& op, const double* const* x, double* const* out) {
  const int* off = op.offset.data();
  const int* vx = op.vertex.data();
  const double* w = op.weight.data();
  const int n = op.rows();
#if defined(__SSE2__)
  if constexpr (D == 2) {
    for (int i = 0; i < n; ++i) {
      __m128d a[K], b[K];
      for (int m = 0; m < K; ++m) a[m] = b[m] = _mm_setzero_pd();
      int k = off[i];
      for (; k + 1 < off[i + 1]; k += 2)
        for (int m = 0; m < K; ++m) {
          a[m] = madd(a[m], w[k], x[m] + 2 * vx[k]);
          b[m] = madd(b[m], w[k + 1], x[m] + 2 * vx[k + 1]);
        }
      if (k < off[i + 1])
        for (int m = 0; m < K; ++m) a[m] = madd(a[m], w[k], x[m] + 2 * vx[k]);
      for (int m = 0; m < K; ++m) _mm_storeu_pd(out[m] + 2 * i, _mm_add_pd(a[m], b[m]));
    }
    return;
  }
#endif
  for (int i = 0; i < n; ++i) {
    double a[K][D] = {}, b[K][D] = {};
    int k = off[i];
    for (; k + 1 < off[i + 1]; k += 2)
      for (int m = 0; m < K; ++m)
        for (int d = 0; d < D; ++d) {
          a[m][d] += w[k] * x[m][D * vx[k] + d];
          b[m][d] += w[k + 1] * x[m][D * vx[k + 1] + d];
        }
    if (k < off[i + 1])
      for (int m = 0; m < K; ++m)
        for (int d = 0; d < D; ++d) a[m][d] += w[k] * x[m][D * vx[k] + d];
    for (int m = 0; m < K; ++m)
      for (int d = 0; d < D; ++d) out[m][D * i + d] = a[m][d] + b[m][d];
  }
}

} // namespace

template <int D> void RowOperator<D>::apply(const Points& X, Points& out) const {
  out.resize(D, rows());
  const double* x[1] = {X.data()};
  double* o[1] = {out.data()};
  gather<D, 1>(*this, x, o);
}

template <int D>
void RowOperator<D>::apply_pair(const Points& X, Points& out_x, const Points& V,
                                Points& out_v) const {
  out_x.resize(D, rows());
  out_v.resize(D, rows());
  const double* x[2] = {X.data(), V.data()};
  double* o[2] = {out_x.data(), out_v.data()};
  gather<D, 2>(*this, x, o);
}

template <int D> void RowOperator<D>::add_transpose(const Points& f, Points& F) const {
  const int n = rows();
  const double* fp = f.data();
  double* o = F.data();
  const int* off = offset.data();
  const int* vx = vertex.data();
  const double* w = weight.data();
#if defined(__SSE2__)
  if constexpr (D == 2) {
    for (int i = 0; i < n; ++i) {
      const __m128d fi = _mm_loadu_pd(fp + 2 * i);
      for (int k = off[i]; k < off[i + 1]; ++k) {
        double* Fj = o + 2 * vx[k];
        _mm_storeu_pd(Fj, _mm_add_pd(_mm_loadu_pd(Fj), _mm_mul_pd(_mm_set1_pd(w[k]), fi)));
      }
    }
    return;
  }
#endif
  for (int i = 0; i < n; ++i) {
    double fi[D];
    for (int d = 0; d < D; ++d) fi[d] = fp[D * i + d];
    for (int k = off[i]; k < off[i + 1]; ++k) {
      double* Fj = o + D * vx[k];
      for (int d = 0; d < D; ++d) Fj[d] += w[k] * fi[d];
    }
  }
}

template <int D>
Eigen::SparseMatrix<double, Eigen::RowMajor> RowOperator<D>::matrix(int n_vertices) const {
  std::vector<Eigen::Triplet<double>> t;
  for (int i = 0; i < rows(); ++i)
    for (int k = offset[i]; k < offset[i + 1]; ++k) t.emplace_back(i, vertex[k], weight[k]);
  Eigen::SparseMatrix<double, Eigen::RowMajor> M(rows(), n_vertices);
  M.setFromTriplets(t.begin(), t.end());
  return M;
}

template <int D> int Binding<D>::fallbacks() const {
  int n = 0;
  for (auto& p : points) n += p.fallback;
  return n;
}
template <int D> int Binding<D>::snapped() const {
  int n = 0;
  for (auto& p : points) n += p.snapped > 0;
  return n;
}

namespace {

// Smooth compactly supported kernel: (1 - (d/r)^2)^2 for d < r.
double kernel(double d, double r) {
  const double q = 1.0 - (d * d) / (r * r);
  return q > 0 ? q * q : 0.0;
}

// Consistent (moving-least-squares) weights: w_j = V_j phi_j (beta0 + beta . (x_j - p)), chosen so
// that sum_j w_j = 1 and sum_j w_j (x_j - p) = 0. Returns false when the moment matrix is singular
// (too few or collinear/coplanar vertices), so the caller falls back to barycentric weights.
template <int D>
bool consistent_weights(const Mesh<D>& mesh, const typename Simplex<D>::Vec& p, double r,
                        const std::vector<int>& nb, std::vector<double>& w) {
  using MatM = Eigen::Matrix<double, D + 1, D + 1>;
  using VecM = Eigen::Matrix<double, D + 1, 1>;
  MatM M = MatM::Zero();
  std::vector<double> omega(nb.size());
  for (size_t a = 0; a < nb.size(); ++a) {
    const auto d = (mesh.rest().col(nb[a]) - p).eval();
    omega[a] = mesh.vertex_volumes()[nb[a]] * kernel(d.norm(), r);
    VecM q;
    q << 1.0, d / r; // scaled for conditioning
    M += omega[a] * q * q.transpose();
  }
  Eigen::FullPivLU<MatM> lu(M);
  if (lu.rank() < D + 1 || std::abs(M.determinant()) < 1e-10 * std::pow(M.trace(), D + 1))
    return false;
  const VecM beta = lu.solve(VecM::Unit(0));
  w.resize(nb.size());
  for (size_t a = 0; a < nb.size(); ++a) {
    VecM q;
    q << 1.0, (mesh.rest().col(nb[a]) - p) / r;
    w[a] = omega[a] * beta.dot(q);
  }
  return true;
}

} // namespace

template <int D>
Binding<D> bind(const Mesh<D>& mesh, const SpatialGrid<D>& grid,
                const typename Simplex<D>::Points& points, const BindOptions& opt,
                const std::string& name) {
  using Vec = typename Simplex<D>::Vec;
  Binding<D> b;
  b.scheme = opt.scheme;
  b.radius = opt.radius_in_edges ? opt.radius * mesh.mean_edge_length() : opt.radius;
  const int n1 = int(points.cols());
  if (n1 < 2) throw Error(name + ": a spline needs at least 2 spline points");
  if (opt.scheme != Transfer::Barycentric && !(b.radius > 0))
    throw Error(name + ": transfer radius must be > 0");
  b.p0 = points;
  b.points.resize(n1);
  const auto& T = mesh.elements();
  // Containing elements: the barycentric operator, which B always is unless the scheme is
  // consistent (then B = W, so that the transfer is power-conserving).
  RowOperator<D> bary;
  for (int i = 0; i < n1; ++i) {
    auto& pb = b.points[i];
    const Vec p = points.col(i);
    pb.element = grid.locate(p, pb.bary);
    if (pb.element < 0) {
      if (!opt.snap_outside) {
        std::ostringstream os;
        os << name << ": spline point " << i << " at (" << p.transpose()
           << ") lies outside the mesh (move the spline inside, or set snap to true)";
        throw Error(os.str());
      }
      pb.element = grid.nearest(p, pb.bary);
      Vec q = Vec::Zero();
      for (int k = 0; k <= D; ++k) q += pb.bary[k] * mesh.rest().col(T(k, pb.element));
      pb.snapped = (q - p).norm();
      b.p0.col(i) = q;
    }
    for (int k = 0; k <= D; ++k) {
      bary.vertex.push_back(T(k, pb.element));
      bary.weight.push_back(pb.bary[k]);
    }
    bary.offset.push_back(int(bary.vertex.size()));
    pb.neighbourhood = D + 1;
  }
  b.l0.resize(n1 - 1);
  for (int i = 0; i + 1 < n1; ++i) {
    b.l0[i] = (b.p0.col(i + 1) - b.p0.col(i)).norm();
    if (!(b.l0[i] > 0)) {
      std::ostringstream os;
      os << name << ": spline points " << i << " and " << i + 1 << " coincide";
      throw Error(os.str());
    }
  }

  if (opt.scheme == Transfer::Barycentric) {
    b.B = bary;
    b.W = bary;
    b.E = bary;
    b.same_operator = true;
    return b;
  }

  RowOperator<D> W;
  std::vector<int> nb;
  std::vector<double> w;
  for (int i = 0; i < n1; ++i) {
    auto& pb = b.points[i];
    const Vec p = b.p0.col(i);
    nb.clear();
    grid.vertices_within(p, b.radius, nb);
    bool ok = int(nb.size()) >= D + 1;
    if (ok && opt.scheme == Transfer::Average) {
      double total = 0;
      for (int v : nb) total += mesh.vertex_volumes()[v];
      w.resize(nb.size());
      for (size_t a = 0; a < nb.size(); ++a) w[a] = mesh.vertex_volumes()[nb[a]] / total;
    } else if (ok) {
      ok = consistent_weights(mesh, p, b.radius, nb, w);
    }
    if (!ok) {
      pb.fallback = true;
      for (int k = bary.offset[i]; k < bary.offset[i + 1]; ++k) {
        W.vertex.push_back(bary.vertex[k]);
        W.weight.push_back(bary.weight[k]);
      }
      pb.neighbourhood = D + 1;
    } else {
      W.vertex.insert(W.vertex.end(), nb.begin(), nb.end());
      W.weight.insert(W.weight.end(), w.begin(), w.end());
      pb.neighbourhood = int(nb.size());
    }
    W.offset.push_back(int(W.vertex.size()));
  }
  b.W = W;
  b.same_operator = opt.scheme == Transfer::Consistent;
  b.B = b.same_operator ? W : bary;
  b.E = std::move(bary);
  return b;
}

template struct RowOperator<2>;
template struct RowOperator<3>;
template struct Binding<2>;
template struct Binding<3>;
template Binding<2> bind(const Mesh<2>&, const SpatialGrid<2>&, const Simplex<2>::Points&,
                         const BindOptions&, const std::string&);
template Binding<3> bind(const Mesh<3>&, const SpatialGrid<3>&, const Simplex<3>::Points&,
                         const BindOptions&, const std::string&);

} // namespace actspline
