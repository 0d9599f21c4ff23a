// Spline forces (eqs. 4-6, Figure 2b): a damped spring per segment with contraction factor alpha.
//
// For segment i joining spline points p_i and p_{i+1}:
//   l_i = |p_{i+1} - p_i|, e_i = (p_{i+1} - p_i) / l_i,
//   a^i_{i+1} = -k_i (l_i - alpha_i l0_i) e_i - c_i e_i e_i^T (v_{i+1} - v_i),   a^i_i =
//   -a^i_{i+1}, f_i = a^{i-1}_i + a^i_i.
// The spring part is -grad of E_i = k_i / 2 (l_i - alpha_i l0_i)^2.
#pragma once

#include "core/simplex.hpp"

namespace actspline {

/// Per-segment coefficients of one spline (all of length n = number of segments).
struct SegmentCoefficients {
  Eigen::VectorXd l0; ///< rest lengths [m]
  Eigen::VectorXd k;  ///< spring stiffness [N/m]
  Eigen::VectorXd c;  ///< spring damping [N s/m]
};

/// f (D x (n+1)) = spline-point forces for positions P and velocities V (both D x (n+1)), eq. 6.
/// Velocities are ignored when `damped` is false (all c_i zero): the damping term is skipped.
template <int D>
void spline_forces(const typename Simplex<D>::Points& P, const typename Simplex<D>::Points& V,
                   const SegmentCoefficients& s, const Eigen::VectorXd& alpha, bool damped,
                   typename Simplex<D>::Points& f);

/// Stored spring energy sum_i k_i / 2 (l_i - alpha_i l0_i)^2 [J].
template <int D>
double spline_energy(const typename Simplex<D>::Points& P, const SegmentCoefficients& s,
                     const Eigen::VectorXd& alpha);

/// The D x D block H of segment i's spring Hessian, projected to be positive semi-definite:
/// d^2 E_i / d(p_i, p_{i+1})^2 = [H, -H; -H, H],  H = k (e e^T + max(0, 1 - alpha l0 / l)(I - e
/// e^T)). Without the max() this is the exact Hessian; the projection drops the negative transverse
/// stiffness of a compressed spring (`project` = false keeps it: the exact Hessian).
template <int D>
typename Simplex<D>::Mat segment_hessian(const typename Simplex<D>::Vec& d, double l0, double k,
                                         double alpha, bool project = true);

/// The segment's damping Jacobian block: c e e^T (same [C, -C; -C, C] pattern).
template <int D>
typename Simplex<D>::Mat segment_damping(const typename Simplex<D>::Vec& d, double c);

} // namespace actspline
