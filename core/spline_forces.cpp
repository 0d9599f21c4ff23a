#include "core/spline_forces.hpp"

#include <algorithm>

namespace actspline {

template <int D>
void spline_forces(const typename Simplex<D>::Points& P, const typename Simplex<D>::Points& V,
                   const SegmentCoefficients& s, const Eigen::VectorXd& alpha, bool damped,
                   typename Simplex<D>::Points& f) {
  using Vec = typename Simplex<D>::Vec;
  const int n = int(s.l0.size());
  f.resize(D, n + 1);
  // f_i = a^{i-1}_i + a^i_i = a_{i-1} - a_i with a_i = a^i_{i+1}: each column is written once and
  // a_{i-1} is carried in registers (no read-modify-write chain through f from one segment to
  // the next). The same operations in the same order as accumulating into a zeroed f.
  Vec prev = Vec::Zero();
  for (int i = 0; i < n; ++i) {
    const Vec d = P.col(i + 1) - P.col(i);
    const double l = d.norm();
    const double inv_l = 1.0 / l; // e = d / l: one division per segment, not one per component
    double mag = -s.k[i] * (l - alpha[i] * s.l0[i]);
    if (damped) mag -= s.c[i] * inv_l * d.dot(V.col(i + 1) - V.col(i));
    const Vec a = (mag * inv_l) * d; // a^i_{i+1} = mag e, eq. (4); a^i_i = -a, eq. (5)
    f.col(i) = prev - a;
    prev = a;
  }
  f.col(n) = prev;
}

template <int D>
double spline_energy(const typename Simplex<D>::Points& P, const SegmentCoefficients& s,
                     const Eigen::VectorXd& alpha) {
  double E = 0;
  for (int i = 0; i < int(s.l0.size()); ++i) {
    const double r = (P.col(i + 1) - P.col(i)).norm() - alpha[i] * s.l0[i];
    E += 0.5 * s.k[i] * r * r;
  }
  return E;
}

template <int D>
typename Simplex<D>::Mat segment_hessian(const typename Simplex<D>::Vec& d, double l0, double k,
                                         double alpha, bool project) {
  using Mat = typename Simplex<D>::Mat;
  const double l = d.norm();
  const Mat ee = d * d.transpose() / (l * l);
  const double transverse = project ? std::max(0.0, 1.0 - alpha * l0 / l) : 1.0 - alpha * l0 / l;
  return k * (ee + transverse * (Mat::Identity() - ee));
}

template <int D>
typename Simplex<D>::Mat segment_damping(const typename Simplex<D>::Vec& d, double c) {
  return c * d * d.transpose() / d.squaredNorm();
}

#define ACTSPLINE_INSTANTIATE(D)                                                                   \
  template void spline_forces<D>(const Simplex<D>::Points&, const Simplex<D>::Points&,             \
                                 const SegmentCoefficients&, const Eigen::VectorXd&, bool,         \
                                 Simplex<D>::Points&);                                             \
  template double spline_energy<D>(const Simplex<D>::Points&, const SegmentCoefficients&,          \
                                   const Eigen::VectorXd&);                                        \
  template Simplex<D>::Mat segment_hessian<D>(const Simplex<D>::Vec&, double, double, double,      \
                                              bool);                                               \
  template Simplex<D>::Mat segment_damping<D>(const Simplex<D>::Vec&, double);
ACTSPLINE_INSTANTIATE(2)
ACTSPLINE_INSTANTIATE(3)
#undef ACTSPLINE_INSTANTIATE

} // namespace actspline
