// Spline curves (eq. 1) and their arc-length sampling: every basis is a partition of unity with
// derivatives that match finite differences; Catmull-Rom interpolates, the clamped B-spline
// interpolates its ends; spline points are evenly spaced in arc length, measured here by an
// independent quadrature.
#include <doctest/doctest.h>

#include "core/spline.hpp"
#include "tests/support.hpp"

#include <cmath>
#include <numbers>
#include <string>
#include <vector>

using namespace actspline;
using test::D2;
using test::D3;

namespace {

constexpr double kPi = std::numbers::pi;
constexpr Basis kBases[] = {Basis::Linear, Basis::CatmullRom, Basis::BSpline};

std::string name(Basis b) {
  switch (b) {
  case Basis::Linear:
    return "linear";
  case Basis::CatmullRom:
    return "catmull-rom";
  case Basis::BSpline:
    return "bspline";
  }
  return "?";
}

/// K control points on a wavy, non-uniformly spaced path (no two consecutive ones coincide).
template <int D> std::vector<test::Vec<D>> wavy(int K) {
  std::vector<test::Vec<D>> g;
  for (int k = 0; k < K; ++k) {
    test::Vec<D> p = test::Vec<D>::Zero();
    p[0] = 0.3 * k + 0.05 * k * k;
    p[1] = 0.2 * std::sin(1.7 * k) + 0.1;
    if constexpr (D == 3) p[2] = 0.15 * std::cos(1.1 * k) - 0.05 * k;
    g.push_back(p);
  }
  return g;
}

/// Parameters where a basis may have a kink (piece or knot boundaries).
std::vector<double> breakpoints(Basis b, int K) {
  const int pieces = b == Basis::BSpline ? std::max(1, K - std::min(3, K - 1)) : K - 1;
  std::vector<double> u;
  for (int i = 0; i <= pieces; ++i) u.push_back(double(i) / pieces);
  return u;
}

// 5-point Gauss-Legendre nodes and weights on [-1, 1].
constexpr double kGLx[5] = {0.0, -0.5384693101056831, 0.5384693101056831, -0.9061798459386640,
                            0.9061798459386640};
constexpr double kGLw[5] = {0.5688888888888889, 0.4786286704993665, 0.4786286704993665,
                            0.2369268850561891, 0.2369268850561891};

/// Arc length from u0 to u1 by composite 5-point Gauss-Legendre on |tangent| with the
/// breakpoints as sub-interval ends (independent of Spline::arc).
template <int D> double reference_arc(const Spline<D>& s, double u0, double u1) {
  std::vector<double> cuts{u0};
  for (double b : breakpoints(s.basis(), int(s.control_points().size())))
    if (b > u0 && b < u1) cuts.push_back(b);
  cuts.push_back(u1);
  double total = 0;
  for (size_t c = 0; c + 1 < cuts.size(); ++c) {
    const int m = 64;
    const double h = (cuts[c + 1] - cuts[c]) / m;
    for (int i = 0; i < m; ++i) {
      const double mid = cuts[c] + (i + 0.5) * h;
      for (int q = 0; q < 5; ++q)
        total += 0.5 * h * kGLw[q] * s.tangent(mid + 0.5 * h * kGLx[q]).norm();
    }
  }
  return total;
}

/// Sample parameters in [0, 1] that avoid the breakpoints by at least 1e-3 (for differences).
std::vector<double> sample_params(Basis b, int K) {
  std::vector<double> u;
  for (int i = 0; i <= 97; ++i) {
    const double t = (i + 0.37) / 98.5;
    bool near_break = false;
    for (double k : breakpoints(b, K)) near_break = near_break || std::abs(t - k) < 1e-3;
    if (!near_break) u.push_back(t);
  }
  return u;
}

} // namespace

TEST_CASE("a spline needs two finite control points") {
  CHECK_THROWS_AS(Spline<2>({Eigen::Vector2d(0, 0)}, Basis::Linear), Error);
  CHECK_THROWS_AS(Spline<2>({Eigen::Vector2d(0, 0), Eigen::Vector2d(NAN, 0)}, Basis::Linear),
                  Error);
}

TEST_CASE("bases: partition of unity, derivatives sum to zero and match differences") {
  for (Basis basis : kBases)
    for (int K : {2, 3, 4, 5, 8}) {
      CAPTURE(name(basis));
      CAPTURE(K);
      const Spline<2> s(wavy<2>(K), basis);
      Eigen::VectorXd N, dN, Np, Nm;
      double worst_sum = 0, worst_dsum = 0, worst_fd = 0, min_weight = 1;
      for (double u : sample_params(basis, K)) {
        s.weights(u, N);
        s.weight_derivatives(u, dN);
        REQUIRE(N.size() == K);
        REQUIRE(dN.size() == K);
        worst_sum = std::max(worst_sum, std::abs(N.sum() - 1));
        worst_dsum = std::max(worst_dsum, std::abs(dN.sum()));
        const double h = 1e-6;
        s.weights(u + h, Np);
        s.weights(u - h, Nm);
        worst_fd = std::max(worst_fd, ((Np - Nm) / (2 * h) - dN).cwiseAbs().maxCoeff());
        min_weight = std::min(min_weight, N.minCoeff());
      }
      // Derivative weights are O(K) (d/du of a piece of width 1/(K-1)); FD error O(h^2 K^3).
      CHECK(worst_sum <= 1e-14);
      CHECK(worst_dsum <= 1e-12 * K);
      CHECK(worst_fd <= 1e-6 * K * K);
      // Linear and B-spline weights are non-negative (convex hull property); Catmull-Rom's are
      // not (it overshoots to interpolate), except with 2 points where it is the segment.
      if (basis != Basis::CatmullRom || K == 2) CHECK(min_weight >= -1e-15);
      if (basis == Basis::CatmullRom && K >= 4) CHECK(min_weight < -1e-3);
    }
}

TEST_CASE_TEMPLATE("Catmull-Rom and linear splines pass through every control point", T, D2, D3) {
  constexpr int D = T::value;
  for (Basis basis : {Basis::Linear, Basis::CatmullRom})
    for (int K : {2, 3, 6}) {
      CAPTURE(name(basis));
      CAPTURE(K);
      const auto g = wavy<D>(K);
      const Spline<D> s(g, basis);
      for (int k = 0; k < K; ++k) CHECK((s.eval(double(k) / (K - 1)) - g[k]).norm() <= 1e-14);
    }
}

TEST_CASE_TEMPLATE("clamped B-spline passes through its end points, not its interior ones", T, D2,
                   D3) {
  constexpr int D = T::value;
  for (int K : {2, 3, 4, 5, 9}) {
    CAPTURE(K);
    const auto g = wavy<D>(K);
    const Spline<D> s(g, Basis::BSpline);
    CHECK((s.eval(0.0) - g.front()).norm() <= 1e-14);
    CHECK((s.eval(1.0) - g.back()).norm() <= 1e-14);
    // Clamped: the end tangent points at the neighbouring control point, with magnitude
    // p (g_1 - g_0) / (t_{p+1} - t_1) for degree p and uniform interior knots 1/spans.
    const int p = std::min(3, K - 1), spans = K - p;
    CHECK((s.tangent(0.0) - p * spans * (g[1] - g[0])).norm() <= 1e-12 * (g[1] - g[0]).norm());
    CHECK((s.tangent(1.0) - p * spans * (g[K - 1] - g[K - 2])).norm() <=
          1e-12 * (g[K - 1] - g[K - 2]).norm());
    if (K >= 4) {
      // An interior control point of this zig-zag is not on the curve (approximating basis).
      double closest = 1e9;
      for (int i = 0; i <= 2000; ++i)
        closest = std::min(closest, (s.eval(i / 2000.0) - g[1]).norm());
      CHECK(closest > 1e-3);
    }
  }
}

TEST_CASE_TEMPLATE("tangent matches the central difference of eval", T, D2, D3) {
  constexpr int D = T::value;
  for (Basis basis : kBases)
    for (int K : {2, 4, 7}) {
      CAPTURE(name(basis));
      CAPTURE(K);
      const Spline<D> s(wavy<D>(K), basis);
      double worst = 0, scale = 0;
      for (double u : sample_params(basis, K)) {
        const double h = 1e-6;
        const test::Vec<D> fd = (s.eval(u + h) - s.eval(u - h)) / (2 * h);
        worst = std::max(worst, (fd - s.tangent(u)).norm());
        scale = std::max(scale, s.tangent(u).norm());
      }
      CHECK(worst <= 1e-7 * scale);
    }
}

TEST_CASE("straight 2-point linear spline: exact length and exactly even sampling") {
  const Eigen::Vector3d a(0.1, -0.2, 0.3), b(1.3, 0.7, -0.1);
  const Spline<3> s({a, b}, Basis::Linear);
  // |tangent| is constant, so any quadrature whose weights sum to the interval length is exact
  // up to the round-off of summing its 56 terms (~1e-15 relative).
  CHECK(std::abs(s.length() - (b - a).norm()) <= 1e-14 * (b - a).norm());
  const Spline<2> unit({Eigen::Vector2d(0, 0), Eigen::Vector2d(1, 0)}, Basis::Linear);
  CHECK(std::abs(unit.length() - 1.0) <= 1e-14);
  std::vector<double> u;
  const auto P = s.sample_arclength(7, 1e-10, &u);
  REQUIRE(P.size() == 8);
  for (int i = 0; i <= 7; ++i) {
    CHECK((P[i] - (a + (b - a) * (i / 7.0))).norm() <= 1e-14);
    CHECK(std::abs(u[i] - i / 7.0) <= 1e-12);
  }
}

TEST_CASE_TEMPLATE("arc-length sampling: consecutive arcs agree to 1e-8 relative and sum to length",
                   T, D2, D3) {
  constexpr int D = T::value;
  for (Basis basis : kBases)
    for (int n : {1, 5, 17}) {
      CAPTURE(name(basis));
      CAPTURE(n);
      const Spline<D> s(wavy<D>(6), basis);
      std::vector<double> u;
      const auto P = s.sample_arclength(n, 1e-10, &u);
      REQUIRE(int(P.size()) == n + 1);
      REQUIRE(int(u.size()) == n + 1);
      CHECK(u.front() == 0.0);
      CHECK(u.back() == 1.0);
      double total = 0, lo = 1e300, hi = 0;
      for (int i = 0; i < n; ++i) {
        CHECK(u[i + 1] > u[i]);
        CHECK((P[i] - s.eval(u[i])).norm() <= 1e-14);
        const double a = reference_arc(s, u[i], u[i + 1]);
        total += a;
        lo = std::min(lo, a);
        hi = std::max(hi, a);
      }
      const double L = s.length();
      CHECK(std::abs(reference_arc(s, 0, 1) - L) <= 1e-12 * L); // length() is accurate
      CHECK(std::abs(total - L) <= 1e-12 * L);
      // Tolerance: arcs agree to 1e-8 relative to their mean (requested 1e-10).
      CHECK((hi - lo) <= 1e-8 * (total / n));
    }
}

TEST_CASE("Catmull-Rom through points of a circle: length converges to 2 pi r") {
  const double r = 0.3, exact = 2 * kPi * r;
  double previous = 1;
  for (int K : {9, 17, 33, 65}) {
    CAPTURE(K);
    std::vector<Eigen::Vector2d> g;
    for (int k = 0; k < K; ++k) {
      const double th = 2 * kPi * k / (K - 1);
      g.emplace_back(r * std::cos(th), r * std::sin(th));
    }
    const double err = std::abs(Spline<2>(g, Basis::CatmullRom).length() - exact) / exact;
    MESSAGE("K = ", K, ": relative length error ", err);
    // At least second-order convergence in the control-point spacing.
    CHECK(err <= previous / 4);
    previous = err;
  }
  CHECK(previous <= 1e-4);
}

TEST_CASE("length() keeps its documented accuracy where the tangent nearly vanishes") {
  // spline.hpp: "adaptive Gauss-Legendre to ~1e-12 relative". A clamped cubic (a Bezier curve)
  // that doubles back on itself: |p'(u)| dips to O(eps) near u = 1/2, a kink smoothed over a
  // width O(eps) in u, which a fixed rule has to resolve adaptively.
  for (double eps : {1e-1, 1e-2}) {
    CAPTURE(eps);
    const Spline<2> s({{0, 0}, {1, 0}, {0, eps}, {1, eps}}, Basis::BSpline);
    // Reference: composite 5-point Gauss-Legendre on 2^16 sub-intervals (width 1.5e-5 in u).
    const int m = 1 << 16;
    double fine = 0;
    for (int i = 0; i < m; ++i) {
      const double mid = (i + 0.5) / m, half = 0.5 / m;
      for (int q = 0; q < 5; ++q) fine += half * kGLw[q] * s.tangent(mid + half * kGLx[q]).norm();
    }
    const double L = s.length();
    MESSAGE("eps = ", eps, ": length() relative error ", (L - fine) / fine);
    CHECK(std::abs(L - fine) <= 1e-11 * fine);
  }
}

TEST_CASE("local support: at most 4 non-zero weights, contiguous, and eval is their sum") {
  // eval() and tangent() touch only the control points whose basis functions are non-zero (the
  // set-up of a spline of K points is O(K), not O(K^2)); they must agree with the full weights.
  for (Basis basis : kBases) {
    CAPTURE(name(basis));
    const int K = 50;
    const auto g = wavy<3>(K);
    const Spline<3> s(g, basis);
    Eigen::VectorXd N, dN;
    double worst = 0;
    for (int i = 0; i <= 1000; ++i) {
      const double u = i / 1000.0;
      s.weights(u, N);
      s.weight_derivatives(u, dN);
      int first = K, last = -1;
      for (int k = 0; k < K; ++k)
        if (N[k] != 0 || dN[k] != 0) first = std::min(first, k), last = std::max(last, k);
      CHECK(last - first + 1 <= 4);
      test::Vec<3> p = test::Vec<3>::Zero(), t = test::Vec<3>::Zero();
      for (int k = 0; k < K; ++k) p += N[k] * g[k], t += dN[k] * g[k];
      worst = std::max({worst, (p - s.eval(u)).norm(), (t - s.tangent(u)).norm() / K});
    }
    CHECK(worst <= 1e-12);
  }
}

TEST_CASE("8000 collinear control points: sampled evenly, in bounded time") {
  // The arc-length quadrature's tolerance has a round-off floor (eps (K - 1) max|g|): below it
  // the halving cannot meet the tolerance, and it recursed to depth 40 on every interval (2^40
  // rule evaluations: the run never ended). With the floor every basis samples this line.
  std::vector<test::Vec<2>> g;
  const int K = 8000;
  for (int k = 0; k < K; ++k) g.emplace_back(3.0 * k / (K - 1) + 1.0, 2.0);
  for (Basis basis : kBases) {
    CAPTURE(name(basis));
    const Spline<2> s(g, basis);
    CHECK(s.length() == doctest::Approx(3.0).epsilon(1e-9));
    const auto p = s.sample_arclength(40);
    REQUIRE(p.size() == 41);
    double worst = 0;
    for (size_t i = 0; i < p.size(); ++i)
      worst = std::max(worst, std::abs(p[i][0] - (1.0 + 3.0 * double(i) / 40)));
    CHECK(worst <= 1e-8);
  }
}

TEST_CASE("control points at the ends of the double range: a one-line error, not an endless sum") {
  // A fuzz finding: control points of +-1e308 are finite, but their differences overflow, so
  // the speed |p'| is inf and the quadrature's test inf - inf is NaN: every interval halved to
  // depth 40 (2^40 rule evaluations). At the other end, a polygon 1e-120 long would have a
  // tolerance of 1e-133, whose squares are subnormal. Both are refused where the spline is made.
  for (double big : {1e308, 1e300}) {
    CAPTURE(big);
    CHECK_THROWS_WITH_AS(Spline<2>({{0, 0}, {big, 0}, {-big, big}}, Basis::CatmullRom),
                         doctest::Contains("within +-1e100"), Error);
  }
  CHECK_THROWS_WITH_AS(Spline<2>({{0, 0}, {1e-120, 0}, {0, 1e-120}}, Basis::CatmullRom),
                       doctest::Contains("within +-1e100"), Error);
}
