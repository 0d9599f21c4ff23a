// Spline forces (eqs. 4-6): worked by hand, against an independent evaluation of the formula,
// as the negative gradient of the spring energy, and their Jacobians against segment_hessian
// (exact when stretched, the PSD projection of the exact Hessian when compressed).
#include <doctest/doctest.h>

#include "core/spline_forces.hpp"
#include "tests/support.hpp"

#include <Eigen/SVD>

#include <cmath>
#include <functional>

using namespace actspline;
using test::D2;
using test::D3;

namespace {

template <int D> SegmentCoefficients coefficients(const Eigen::VectorXd& l0, double k, double c) {
  SegmentCoefficients s;
  s.l0 = l0;
  s.k = Eigen::VectorXd::Constant(l0.size(), k);
  s.c = Eigen::VectorXd::Constant(l0.size(), c);
  return s;
}

/// The formula of eqs. 4-6, written out independently of the library: per segment the end
/// forces a^i_{i+1} = -k (l - alpha l0) e - c (e e^T) (v_{i+1} - v_i), a^i_i = -a^i_{i+1}.
template <int D>
test::Points<D> reference_forces(const test::Points<D>& P, const test::Points<D>& V,
                                 const SegmentCoefficients& s, const Eigen::VectorXd& alpha) {
  const Eigen::Index n = P.cols() - 1;
  test::Points<D> a_next(D, n), a_self(D, n); // a^i_{i+1} and a^i_i
  for (Eigen::Index i = 0; i < n; ++i) {
    const test::Vec<D> d = P.col(i + 1) - P.col(i);
    const double l = std::sqrt(d.dot(d));
    const test::Vec<D> e = d / l;
    const test::Mat<D> E = e * e.transpose();
    a_next.col(i) = -s.k[i] * (l - alpha[i] * s.l0[i]) * e - s.c[i] * E * (V.col(i + 1) - V.col(i));
    a_self.col(i) = -a_next.col(i);
  }
  test::Points<D> f(D, n + 1);
  for (Eigen::Index i = 0; i <= n; ++i) {
    test::Vec<D> fi = test::Vec<D>::Zero();
    if (i >= 1) fi += a_next.col(i - 1); // a^{i-1}_i
    if (i < n) fi += a_self.col(i);      // a^i_i
    f.col(i) = fi;
  }
  return f;
}

/// A random spline of n segments: points along x with random transverse offsets.
template <int D> test::Points<D> random_spline(int n, unsigned seed) {
  test::Points<D> P = test::random_field<D>(n + 1, seed, 0.2);
  for (int i = 0; i <= n; ++i) P(0, i) += 0.5 * i;
  return P;
}

/// Eigen-decomposition of a symmetric matrix A = U diag(lambda) U^T through its SVD
/// A = U S V^T: lambda_i = +-s_i with the sign of u_i . v_i.
template <int D>
void symmetric_eigen(const test::Mat<D>& A, test::Mat<D>& U, test::Vec<D>& lambda) {
  Eigen::JacobiSVD<test::Mat<D>> svd(A, Eigen::ComputeFullU | Eigen::ComputeFullV);
  U = svd.matrixU();
  for (int i = 0; i < D; ++i)
    lambda[i] = svd.singularValues()[i] * (U.col(i).dot(svd.matrixV().col(i)) < 0 ? -1.0 : 1.0);
}

} // namespace

TEST_CASE_TEMPLATE("3-point collinear spline: forces worked by hand", T, D2, D3) {
  constexpr int D = T::value;
  // p0 = 0, p1 = 1.2 x, p2 = 2.0 x: e = x for both segments, l = (1.2, 0.8), l0 = (1, 1).
  test::Points<D> P = test::Points<D>::Zero(D, 3), V = test::Points<D>::Zero(D, 3);
  P(0, 1) = 1.2;
  P(0, 2) = 2.0;
  V(0, 0) = 0.1, V(0, 1) = -0.2, V(0, 2) = 0.4;
  V(1, 0) = 0.5, V(1, 1) = 0.3, V(1, 2) = -1.0; // transverse: no effect (e e^T projects on x)
  SegmentCoefficients s;
  s.l0 = Eigen::Vector2d(1.0, 1.0);
  s.k = Eigen::Vector2d(100, 200);
  s.c = Eigen::Vector2d(3, 5);
  const Eigen::VectorXd alpha = Eigen::Vector2d(0.8, 0.9);
  // Segment 0: spring -k (l - alpha l0) = -100 (1.2 - 0.8) = -40; damping
  //   -c e.(v1 - v0) = -3 (-0.2 - 0.1) = +0.9; a^0_1 = -39.1 x, a^0_0 = +39.1 x.
  // Segment 1: spring -200 (0.8 - 0.9) = +20 (compressed below alpha l0: pushes apart); damping
  //   -5 (0.4 - (-0.2)) = -3; a^1_2 = 17 x, a^1_1 = -17 x.
  // f0 = a^0_0 = 39.1, f1 = a^0_1 + a^1_1 = -56.1, f2 = a^1_2 = 17 (all along x).
  test::Points<D> want = test::Points<D>::Zero(D, 3);
  want(0, 0) = 39.1, want(0, 1) = -56.1, want(0, 2) = 17.0;
  test::Points<D> f;
  spline_forces<D>(P, V, s, alpha, true, f);
  CHECK((f - want).cwiseAbs().maxCoeff() <= 1e-12);
  // Undamped: the velocities are ignored: f = (40, -40 - 20, 20).
  want.setZero();
  want(0, 0) = 40, want(0, 1) = -60, want(0, 2) = 20;
  spline_forces<D>(P, V, s, alpha, false, f);
  CHECK((f - want).cwiseAbs().maxCoeff() <= 1e-12);
  // Energy: 100/2 0.4^2 + 200/2 0.1^2 = 8 + 1 = 9 J.
  CHECK(spline_energy<D>(P, s, alpha) == doctest::Approx(9.0).epsilon(1e-14));
}

TEST_CASE_TEMPLATE("generic spline: forces equal eqs. 4-6, sum to zero, have no net moment", T, D2,
                   D3) {
  constexpr int D = T::value;
  for (int n : {2, 7}) {
    CAPTURE(n);
    const test::Points<D> P = random_spline<D>(n, 11 + n);
    const test::Points<D> V = test::random_field<D>(n + 1, 12 + n, 1.0);
    Eigen::VectorXd l0(n), alpha(n);
    SegmentCoefficients s;
    s.k.resize(n);
    s.c.resize(n);
    for (int i = 0; i < n; ++i) {
      l0[i] = 0.45 + 0.02 * i;
      alpha[i] = 0.7 + 0.05 * i;
      s.k[i] = 50 + 10 * i;
      s.c[i] = 0.5 + 0.3 * i;
    }
    s.l0 = l0;
    test::Points<D> f;
    spline_forces<D>(P, V, s, alpha, true, f);
    const test::Points<D> ref = reference_forces<D>(P, V, s, alpha);
    CHECK((f - ref).cwiseAbs().maxCoeff() <= 1e-12 * ref.cwiseAbs().maxCoeff());
    CHECK(f.rowwise().sum().norm() <= 1e-12 * f.cwiseAbs().sum());
    // Each segment's pair of forces lies along the segment: no net moment about any point.
    Eigen::Vector3d m = Eigen::Vector3d::Zero();
    for (int i = 0; i <= n; ++i) {
      Eigen::Vector3d x = Eigen::Vector3d::Zero(), fi = Eigen::Vector3d::Zero();
      x.head<D>() = P.col(i) + test::Vec<D>::Constant(3.0); // about a point off the spline
      fi.head<D>() = f.col(i);
      m += x.cross(fi);
    }
    CHECK(m.norm() <= 1e-12 * f.cwiseAbs().sum() * 10);
    // Damping alone (k = 0) never does positive work: sum_i f_i . v_i = -sum c (e.dv)^2 <= 0.
    SegmentCoefficients damp = s;
    damp.k.setZero();
    spline_forces<D>(P, V, damp, alpha, true, f);
    CHECK((f.array() * V.array()).sum() < 0);
  }
}

TEST_CASE_TEMPLATE("spring forces are -grad of spline_energy (central differences)", T, D2, D3) {
  constexpr int D = T::value;
  const int n = 5;
  const test::Points<D> P = random_spline<D>(n, 21);
  const SegmentCoefficients s = coefficients<D>(Eigen::VectorXd::Constant(n, 0.5), 80, 0);
  Eigen::VectorXd alpha(n);
  alpha << 0.6, 0.8, 1.0, 1.2, 0.9;
  test::Points<D> f;
  spline_forces<D>(P, P, s, alpha, false, f);
  const test::Points<D> g = test::fd_gradient<D>(
      [&](const test::Points<D>& X) { return spline_energy<D>(X, s, alpha); }, P, 1e-6);
  CHECK((f + g).cwiseAbs().maxCoeff() <= 1e-7 * f.cwiseAbs().maxCoeff());
}

TEST_CASE_TEMPLATE(
    "stretched segment: FD Jacobian of the forces is -(H -H, -H H) from segment_hessian", T, D2,
    D3) {
  constexpr int D = T::value;
  const double k = 120, alpha = 0.8, l0 = 0.5;
  test::Points<D> P = test::random_field<D>(2, 31, 0.3);
  const test::Vec<D> d = P.col(1) - P.col(0);
  P.col(1) = P.col(0) + d.normalized() * 0.55; // l = 0.55 > alpha l0 = 0.4
  const SegmentCoefficients s = coefficients<D>(Eigen::VectorXd::Constant(1, l0), k, 0);
  const Eigen::VectorXd a = Eigen::VectorXd::Constant(1, alpha);
  const Eigen::MatrixXd J = test::fd_jacobian<D>(
      [&](const test::Points<D>& X) {
        test::Points<D> f;
        spline_forces<D>(X, X, s, a, false, f);
        return f;
      },
      P, 1e-6);
  const test::Mat<D> H = segment_hessian<D>(P.col(1) - P.col(0), l0, k, alpha);
  Eigen::MatrixXd want(2 * D, 2 * D);
  want << -H, H, H, -H;
  CHECK((J - want).cwiseAbs().maxCoeff() <= 1e-6 * k);
  // Stretched, nothing is projected away: the transverse stiffness is k (1 - alpha l0 / l) > 0.
  const test::Vec<D> e = (P.col(1) - P.col(0)).normalized();
  const test::Mat<D> Pt = test::Mat<D>::Identity() - e * e.transpose();
  CHECK((Pt * H * Pt - k * (1 - alpha * l0 / 0.55) * Pt).norm() <= 1e-12 * k);
}

TEST_CASE_TEMPLATE("compressed segment: segment_hessian is the PSD projection of the exact one", T,
                   D2, D3) {
  constexpr int D = T::value;
  const double k = 120, alpha = 0.9, l0 = 0.5, l = 0.3; // l < alpha l0 = 0.45
  test::Points<D> P = test::random_field<D>(2, 41, 0.3);
  const test::Vec<D> e = (P.col(1) - P.col(0)).normalized();
  P.col(1) = P.col(0) + e * l;
  const test::Mat<D> H = segment_hessian<D>(P.col(1) - P.col(0), l0, k, alpha);
  test::Mat<D> U;
  test::Vec<D> lambda;
  symmetric_eigen<D>(H, U, lambda);
  CHECK(lambda.minCoeff() >= -1e-12 * k);
  CHECK((U * lambda.asDiagonal() * U.transpose() - H).norm() <= 1e-12 * k);
  const test::Mat<D> Pt = test::Mat<D>::Identity() - e * e.transpose();
  CHECK(e.dot(H * e) == doctest::Approx(k).epsilon(1e-12)); // along e: k
  CHECK((Pt * H * Pt).norm() <= 1e-12 * k);                 // transverse: 0
  CHECK((Pt * H * e).norm() <= 1e-12 * k);

  // The exact Hessian block: d^2 E / d p_1^2 = -d f_1 / d p_1, by central differences.
  const SegmentCoefficients s = coefficients<D>(Eigen::VectorXd::Constant(1, l0), k, 0);
  const Eigen::VectorXd a = Eigen::VectorXd::Constant(1, alpha);
  const Eigen::MatrixXd J = test::fd_jacobian<D>(
      [&](const test::Points<D>& X) {
        test::Points<D> f;
        spline_forces<D>(X, X, s, a, false, f);
        return f;
      },
      P, 1e-6);
  const test::Mat<D> exact = -J.block(D, D, D, D);
  // Its transverse stiffness is negative, k (1 - alpha l0 / l) = 120 (1 - 1.5) = -60 ...
  CHECK((Pt * exact * Pt - k * (1 - alpha * l0 / l) * Pt).norm() <= 1e-6 * k);
  // ... and clamping its negative eigenvalues to zero gives segment_hessian.
  symmetric_eigen<D>(0.5 * (exact + exact.transpose()), U, lambda);
  CHECK(lambda.minCoeff() < -0.4 * k); // (FD: the exact Hessian is indefinite)
  const test::Mat<D> projected = U * lambda.cwiseMax(0.0).asDiagonal() * U.transpose();
  CHECK((projected - H).norm() <= 1e-6 * k);
}

TEST_CASE_TEMPLATE(
    "damping: FD Jacobian in the velocities is -(C -C, -C C) with C = segment_damping", T, D2, D3) {
  constexpr int D = T::value;
  const double c = 7;
  const test::Points<D> P = test::random_field<D>(2, 51, 0.3);
  const test::Points<D> V = test::random_field<D>(2, 52, 1.0);
  const SegmentCoefficients s = coefficients<D>(Eigen::VectorXd::Constant(1, 0.4), 0, c);
  const Eigen::VectorXd a = Eigen::VectorXd::Constant(1, 0.8);
  const Eigen::MatrixXd J = test::fd_jacobian<D>(
      [&](const test::Points<D>& W) {
        test::Points<D> f;
        spline_forces<D>(P, W, s, a, true, f);
        return f;
      },
      V, 1e-6);
  const test::Mat<D> C = segment_damping<D>(P.col(1) - P.col(0), c);
  Eigen::MatrixXd want(2 * D, 2 * D);
  want << -C, C, C, -C;
  CHECK((J - want).cwiseAbs().maxCoeff() <= 1e-8 * c);
}
