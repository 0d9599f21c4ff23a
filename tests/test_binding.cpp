// Binding spline points to the rest mesh (Figure 2a): the operators B (positions) and W (forces)
// of each transfer scheme reproduce what DESIGN.md §1 says they reproduce, and no more.
#include <doctest/doctest.h>

#include "core/binding.hpp"
#include "tests/support.hpp"

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

using namespace actspline;
using test::D2;
using test::D3;

namespace {

constexpr Transfer kSchemes[] = {Transfer::Barycentric, Transfer::Average, Transfer::Consistent};

/// The body: [0, 1] x [-0.1, 0.1] (x [-0.1, 0.1]), 10 x 4 cells in 2D, 8 x 3 x 3 in 3D.
template <int D> std::shared_ptr<const Mesh<D>> body() {
  return D == 2 ? test::bar<D>(1, 0.2, 0.1, 10, 4) : test::bar<D>(1, 0.2, 0.2, 8, 3);
}

/// 13 points on a wavy curve through the body, some near its faces (|y| up to 0.085).
template <int D> test::Points<D> curve() {
  test::Points<D> P(D, 13);
  for (int i = 0; i < 13; ++i) {
    const double t = i / 12.0;
    P(0, i) = 0.03 + 0.94 * t;
    P(1, i) = 0.085 * std::sin(5.0 * t + 0.3);
    if constexpr (D == 3) P(2, i) = 0.08 * std::cos(4.0 * t);
  }
  return P;
}

template <int D> double row_sum_error(const RowOperator<D>& op) {
  double worst = 0;
  for (int i = 0; i < op.rows(); ++i) {
    double s = 0;
    for (int k = op.offset[i]; k < op.offset[i + 1]; ++k) s += op.weight[k];
    worst = std::max(worst, std::abs(s - 1));
  }
  return worst;
}

template <int D> std::vector<int> row_vertices(const RowOperator<D>& op, int i) {
  std::vector<int> v(op.vertex.begin() + op.offset[i], op.vertex.begin() + op.offset[i + 1]);
  std::sort(v.begin(), v.end());
  return v;
}

/// z-component (2D) or vector (3D) of sum_i X_i x F_i.
template <int D> Eigen::Vector3d moment(const test::Points<D>& X, const test::Points<D>& F) {
  Eigen::Vector3d m = Eigen::Vector3d::Zero();
  for (Eigen::Index i = 0; i < X.cols(); ++i) {
    Eigen::Vector3d x = Eigen::Vector3d::Zero(), f = Eigen::Vector3d::Zero();
    x.head<D>() = X.col(i);
    f.head<D>() = F.col(i);
    m += x.cross(f);
  }
  return m;
}

} // namespace

TEST_CASE_TEMPLATE("every scheme: B x0 = p0, rows of B and W sum to 1, neighbourhood = ball", T, D2,
                   D3) {
  constexpr int D = T::value;
  const auto mesh = body<D>();
  const SpatialGrid<D> grid(*mesh);
  const test::Points<D> P = curve<D>();
  for (Transfer scheme : kSchemes)
    for (double radius : {1.5, 2.5}) {
      CAPTURE(std::string(name(scheme)));
      CAPTURE(radius);
      BindOptions opt;
      opt.scheme = scheme;
      opt.radius = radius;
      const Binding<D> b = bind(*mesh, grid, P, opt, "curve");
      REQUIRE(b.B.rows() == P.cols());
      REQUIRE(b.W.rows() == P.cols());
      CHECK(b.p0 == P);
      CHECK(b.radius == doctest::Approx(radius * mesh->mean_edge_length()));
      CHECK(b.fallbacks() == 0);
      test::Points<D> p;
      b.B.apply(mesh->rest(), p);
      CHECK((p - P).cwiseAbs().maxCoeff() <= 1e-12);
      CHECK(row_sum_error(b.B) <= 1e-12);
      CHECK(row_sum_error(b.W) <= 1e-12);
      for (int i = 0; i + 1 < P.cols(); ++i)
        CHECK(b.l0[i] == doctest::Approx((P.col(i + 1) - P.col(i)).norm()).epsilon(1e-14));
      // The sparse matrix is the same operator.
      const auto Bm = b.B.matrix(mesh->n_vertices());
      for (int d = 0; d < D; ++d)
        CHECK((Bm * mesh->rest().row(d).transpose() - p.row(d).transpose()).norm() <= 1e-13);
      CHECK(b.same_operator == (scheme != Transfer::Average));
      if (scheme == Transfer::Barycentric) {
        for (int i = 0; i < P.cols(); ++i) {
          CHECK(b.W.offset[i + 1] - b.W.offset[i] == D + 1);
          CHECK(b.points[i].bary.minCoeff() >= -1e-10);
        }
        CHECK(b.W.weight == b.B.weight);
      } else {
        // Neighbourhood N_i: exactly the vertices within r of p_i at rest.
        for (int i = 0; i < P.cols(); ++i) {
          std::vector<int> ball;
          for (int j = 0; j < mesh->n_vertices(); ++j)
            if ((mesh->rest().col(j) - P.col(i)).norm() <= b.radius) ball.push_back(j);
          CHECK(row_vertices(b.W, i) == ball);
          CHECK(b.points[i].neighbourhood == int(ball.size()));
        }
      }
      if (scheme == Transfer::Consistent) CHECK(b.W.weight == b.B.weight);
      if (scheme == Transfer::Average) // B stays barycentric: D+1 entries per row
        for (int i = 0; i < P.cols(); ++i) CHECK(b.B.offset[i + 1] - b.B.offset[i] == D + 1);
    }
}

TEST_CASE_TEMPLATE("consistent W reproduces first moments, average does not near a face", T, D2,
                   D3) {
  constexpr int D = T::value;
  const auto mesh = body<D>();
  const SpatialGrid<D> grid(*mesh);
  test::Points<D> P = curve<D>();
  // Point 12: near the top face y = 0.1 (0.01 below it), away from the ends.
  P.col(12).setZero();
  P(0, 12) = 0.52;
  P(1, 12) = 0.09;
  BindOptions opt;
  opt.radius = 0.15;
  opt.radius_in_edges = false;
  test::Points<D> wx;

  opt.scheme = Transfer::Consistent;
  const Binding<D> c = bind(*mesh, grid, P, opt, "curve");
  REQUIRE(c.fallbacks() == 0);
  c.W.apply(mesh->rest(), wx);
  CHECK((wx - P).cwiseAbs().maxCoeff() <= 1e-12);

  opt.scheme = Transfer::Average;
  const Binding<D> a = bind(*mesh, grid, P, opt, "curve");
  REQUIRE(a.fallbacks() == 0);
  // Eq. (7) literally: weights are lumped vertex volumes over their sum.
  for (int i = 0; i < P.cols(); ++i) {
    double total = 0;
    for (int k = a.W.offset[i]; k < a.W.offset[i + 1]; ++k)
      total += mesh->vertex_volumes()[a.W.vertex[k]];
    for (int k = a.W.offset[i]; k < a.W.offset[i + 1]; ++k)
      CHECK(a.W.weight[k] ==
            doctest::Approx(mesh->vertex_volumes()[a.W.vertex[k]] / total).epsilon(1e-13));
  }
  a.W.apply(mesh->rest(), wx);
  // The ball around point 12 is cut by the face: its volume centroid lies inside, below p.
  const double shift = P(1, 12) - wx(1, 12);
  MESSAGE("average: neighbourhood centroid of the point 0.01 below the face is ", shift,
          " m further inside");
  CHECK(shift > 0.005);
}

TEST_CASE_TEMPLATE("a point outside the mesh: exact error, or snapped onto the mesh", T, D2, D3) {
  constexpr int D = T::value;
  const auto mesh = body<D>();
  const SpatialGrid<D> grid(*mesh);
  test::Points<D> P = test::Points<D>::Zero(D, 3);
  P(0, 0) = 0.5;
  P(0, 1) = 0.9;
  P.col(2).setConstant(0.5);
  P(0, 2) = 1.5;
  const std::string where = D == 2 ? "(1.5 0.5)" : "(1.5 0.5 0.5)";
  for (Transfer scheme : kSchemes) {
    CAPTURE(std::string(name(scheme)));
    BindOptions opt;
    opt.scheme = scheme;
    const std::string want = "tendon: spline point 2 at " + where +
                             " lies outside the mesh (move the spline inside, or set snap to true)";
    CHECK_THROWS_WITH_AS(bind(*mesh, grid, P, opt, "tendon"), want.c_str(), Error);
  }

  // Snapping: points just outside a face, beyond an end, and beyond an edge/corner.
  test::Points<D> Q = test::Points<D>::Zero(D, 4);
  Q(0, 0) = 0.5;                  // inside
  Q(0, 1) = 1.02, Q(1, 1) = 0.03; // 0.02 beyond the end x = 1
  Q(0, 2) = 0.3, Q(1, 2) = 0.105; // 0.005 above the face y = 0.1
  Q(0, 3) = -0.01, Q(1, 3) = -0.02;
  if constexpr (D == 3) Q(2, 1) = -0.02;
  BindOptions opt;
  opt.snap_outside = true;
  const Binding<D> b = bind(*mesh, grid, Q, opt, "tendon");
  CHECK(b.snapped() == 3);
  CHECK(b.points[0].snapped == 0.0);
  CHECK(b.p0.col(0) == Q.col(0));
  const test::Vec<D> lo = mesh->lower(), hi = mesh->upper();
  for (int i = 1; i < 4; ++i) {
    CAPTURE(i);
    const test::Vec<D> moved = b.p0.col(i);
    // On the mesh, where the operators put it, and the report says how far it moved.
    typename Simplex<D>::Bary bary;
    CHECK(grid.locate(moved, bary) >= 0);
    test::Points<D> p;
    b.B.apply(mesh->rest(), p);
    CHECK((p.col(i) - moved).norm() <= 1e-12);
    CHECK(b.points[i].snapped == doctest::Approx((moved - Q.col(i)).norm()).epsilon(1e-12));
    // The mesh is the box [lo, hi]: its nearest point is the clamped point. "Snap to the
    // nearest element" (DESIGN.md §1; SpatialGrid::nearest: "the nearest point in it").
    const test::Vec<D> nearest = Q.col(i).cwiseMax(lo).cwiseMin(hi);
    CHECK(b.points[i].snapped <= (nearest - Q.col(i)).norm() * (1 + 1e-9));
  }
}

TEST_CASE_TEMPLATE("a radius that catches fewer than D+1 vertices falls back to barycentric", T, D2,
                   D3) {
  constexpr int D = T::value;
  const auto mesh = body<D>();
  const SpatialGrid<D> grid(*mesh);
  const test::Points<D> P = curve<D>();
  for (Transfer scheme : {Transfer::Average, Transfer::Consistent}) {
    CAPTURE(std::string(name(scheme)));
    BindOptions opt;
    opt.scheme = scheme;
    opt.radius = 0.2; // a fifth of an edge: at most one vertex in any ball
    const Binding<D> b = bind(*mesh, grid, P, opt, "curve");
    BindOptions bary_opt;
    const Binding<D> ref = bind(*mesh, grid, P, bary_opt, "curve");
    CHECK(b.fallbacks() == P.cols());
    for (int i = 0; i < P.cols(); ++i) {
      std::vector<int> ball;
      grid.vertices_within(P.col(i), b.radius, ball);
      REQUIRE(int(ball.size()) < D + 1);
      CHECK(b.points[i].fallback);
      CHECK(b.points[i].neighbourhood == D + 1);
      CHECK(row_vertices(b.W, i) == row_vertices(ref.W, i));
    }
    CHECK(b.W.weight == ref.W.weight);
    // A radius that is large enough does not fall back.
    opt.radius = 2.0;
    const Binding<D> wide = bind(*mesh, grid, P, opt, "curve");
    CHECK(wide.fallbacks() == 0);
    for (const auto& pb : wide.points) CHECK(!pb.fallback);
  }
  // Enough vertices, but all in the plane x = 0.5 of a grid column: the consistent weights are
  // undetermined (singular moment matrix), so the point falls back; the average does not.
  test::Points<D> Q = test::Points<D>::Zero(D, 2);
  Q(0, 0) = 0.5, Q(1, 0) = 0.01;
  Q(0, 1) = 0.8;
  BindOptions opt;
  opt.radius_in_edges = false;
  opt.radius = 0.09; // below the x spacing (0.1 in 2D, 0.125 in 3D), above the y spacing
  std::vector<int> ball;
  grid.vertices_within(Q.col(0), opt.radius, ball);
  REQUIRE(int(ball.size()) >= D + 1);
  for (int v : ball) REQUIRE(mesh->rest()(0, v) == doctest::Approx(0.5));
  opt.scheme = Transfer::Consistent;
  CHECK(bind(*mesh, grid, Q, opt, "column").points[0].fallback);
  opt.scheme = Transfer::Average;
  CHECK(!bind(*mesh, grid, Q, opt, "column").points[0].fallback);
}

TEST_CASE_TEMPLATE("transfer W^T f preserves total force, and with B = W also moment and power", T,
                   D2, D3) {
  constexpr int D = T::value;
  const auto mesh = body<D>();
  const SpatialGrid<D> grid(*mesh);
  const test::Points<D> P = curve<D>();
  const test::Points<D> f = test::random_field<D>(P.cols(), 7, 10.0);
  const test::Points<D> v = test::random_field<D>(mesh->n_vertices(), 8, 1.0);
  for (Transfer scheme : kSchemes) {
    CAPTURE(std::string(name(scheme)));
    BindOptions opt;
    opt.scheme = scheme;
    const Binding<D> b = bind(*mesh, grid, P, opt, "curve");
    test::Points<D> F = test::Points<D>::Zero(D, mesh->n_vertices());
    b.W.add_transpose(f, F);
    CHECK((F.rowwise().sum() - f.rowwise().sum()).norm() <= 1e-12 * f.cwiseAbs().sum());
    // Moment about the origin at rest: sum_j x0_j x F_j = sum_i (W x0)_i x f_i, which is
    // sum_i p0_i x f_i when W reproduces the points (barycentric, consistent).
    const double dm = (moment<D>(mesh->rest(), F) - moment<D>(P, f)).norm();
    // Power: f . (B v) = (W^T f) . v when B = W.
    test::Points<D> vp;
    b.B.apply(v, vp);
    const double dp = std::abs((f.array() * vp.array()).sum() - (F.array() * v.array()).sum());
    if (scheme == Transfer::Average) {
      CHECK(dm > 1e-3);
      CHECK(dp > 1e-3);
    } else {
      CHECK(dm <= 1e-12 * f.cwiseAbs().sum());
      CHECK(dp <= 1e-12 * f.cwiseAbs().sum());
    }
  }
}

TEST_CASE_TEMPLATE("the fast loops apply, apply_pair and add_transpose are the sparse products", T,
                   D2, D3) {
  // The spline stage's kernels (two partial sums per row, two fields per pass, SSE2 in 2D)
  // against Eigen's sparse matrix with the same entries, coordinate by coordinate: rows of
  // odd and even length (barycentric D+1, and neighbourhoods of any size) and both fields.
  constexpr int D = T::value;
  const auto mesh = body<D>();
  const SpatialGrid<D> grid(*mesh);
  const test::Points<D> P = curve<D>();
  const test::Points<D> x = test::random_field<D>(mesh->n_vertices(), 3, 1.0);
  const test::Points<D> v = test::random_field<D>(mesh->n_vertices(), 4, 2.0);
  const test::Points<D> f = test::random_field<D>(P.cols(), 5, 10.0);
  for (Transfer scheme : kSchemes) {
    CAPTURE(std::string(name(scheme)));
    BindOptions opt;
    opt.scheme = scheme;
    opt.radius = 2.5;
    const Binding<D> b = bind(*mesh, grid, P, opt, "curve");
    bool odd = false, even = false;
    for (int i = 0; i < b.W.rows(); ++i)
      ((b.W.offset[i + 1] - b.W.offset[i]) % 2 ? odd : even) = true;
    CHECK((scheme == Transfer::Barycentric || (odd && even)));
    for (const RowOperator<D>* op : {&b.B, &b.W}) {
      const auto M = op->matrix(mesh->n_vertices());
      test::Points<D> px, pv, qx, qv;
      op->apply(x, px);
      op->apply_pair(x, qx, v, qv);
      const test::Points<D> ex = (M * x.transpose()).transpose();
      const test::Points<D> ev = (M * v.transpose()).transpose();
      CHECK((px - ex).cwiseAbs().maxCoeff() <= 1e-14 * x.cwiseAbs().maxCoeff());
      CHECK((qx - ex).cwiseAbs().maxCoeff() <= 1e-14 * x.cwiseAbs().maxCoeff());
      CHECK((qv - ev).cwiseAbs().maxCoeff() <= 1e-14 * v.cwiseAbs().maxCoeff());
      test::Points<D> F = test::Points<D>::Constant(D, mesh->n_vertices(), 0.5);
      op->add_transpose(f, F);
      const test::Points<D> eF =
          (M.transpose() * f.transpose()).transpose() +
          test::Points<D>::Constant(D, mesh->n_vertices(), 0.5); // it adds to F
      CHECK((F - eF).cwiseAbs().maxCoeff() <= 1e-13 * f.cwiseAbs().maxCoeff());
    }
  }
}
