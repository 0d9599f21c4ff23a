#include "core/transfer.hpp"

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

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

template struct RowOperator<2>;
template struct RowOperator<3>;

} // namespace actspline
