// Activation spline curves (eq. 1): p(u) = sum_k N_k(u) g_k, and their arc-length sampling.
#pragma once

#include "core/simplex.hpp"

#include <array>
#include <vector>

namespace actspline {

/// Spline bases. All are partitions of unity, so the curve is affine-invariant.
enum class Basis {
  Linear,     ///< the control polygon itself
  CatmullRom, ///< uniform Catmull-Rom: passes through every control point
  BSpline,    ///< uniform cubic B-spline, clamped: passes through the end points only
};

/// A curve over the global parameter u in [0, 1] (the paper's s, rescaled).
template <int D> class Spline {
public:
  using Vec = typename Simplex<D>::Vec;

  /// Needs at least 2 control points (a B-spline with fewer than 4 lowers its degree).
  Spline(std::vector<Vec> control_points, Basis basis);

  /// Basis weights at u: out[k] = N_k(u) for every control point (most are zero).
  void weights(double u, Eigen::VectorXd& out) const;
  /// Derivative of the basis weights dN_k/du at u.
  void weight_derivatives(double u, Eigen::VectorXd& out) const;
  Vec eval(double u) const;    ///< p(u), eq. (1)
  Vec tangent(double u) const; ///< dp/du (not normalised)
  /// Arc length between u = 0 and u = 1 (adaptive 7-point Gauss-Legendre, absolute error about
  /// 1e-13 times the control polygon's length).
  double length() const;
  /// n + 1 points p_0..p_n evenly spaced in arc length from u = 0 to u = 1: the spline points.
  /// The arc lengths between consecutive points agree to `rel_tol` relative to their mean;
  /// `params`, if given, receives the curve parameters u_i of the points.
  std::vector<Vec> sample_arclength(int n_segments, double rel_tol = 1e-10,
                                    std::vector<double>* params = nullptr) const;
  /// Arc length between parameters u0 and u1.
  double arc(double u0, double u1) const;

  const std::vector<Vec>& control_points() const { return g_; }
  Basis basis() const { return basis_; }

private:
  /// The basis weights (or their derivatives) that can be non-zero at u: N_{first+r}(u) = w[r]
  /// for r < count (at most 4: each basis has local support).
  struct Local {
    int first = 0, count = 0;
    std::array<double, 4> w{};
  };
  Local local(double u, bool derivative) const;
  Vec combine(const Local& l) const; ///< sum_r w[r] g_{first+r}

  std::vector<Vec> g_;
  Basis basis_;
  int degree_ = 1;
  std::vector<double> knots_; // clamped uniform knot vector (B-spline only)
  double polygon_length_ = 0; // sum of |g_{k+1} - g_k|: arc()'s length scale
  double reach_ = 0;          // max |g_k|: the scale of arc()'s round-off
};

extern template class Spline<2>;
extern template class Spline<3>;

} // namespace actspline
