// Lateral undulation (src2d/crawl.hpp) and the ground friction it pushes against
// (core/force_field.hpp, GroundFriction): the classic result of snake locomotion as properties.
//
// Why a snake crawls: where the body slides sideways the friction across its axis (mu_n) has a
// component along the heading, and where it slides along its axis the friction is the smaller
// mu_t. For a wave of slope theta travelling tail-ward at c = f lambda and a body moving at U,
// each point's velocity is (U, c theta) (small slopes), its sideways slip theta (c - U) and its
// axial slip U + c theta^2; the Coulomb balance along the heading, mu_n theta^2 (c - U) =
// mu_t (U + c theta^2) weighted by 1 / |v|, gives for small U / c
//   U / c ~ (r - 1) theta0^2 / ln(4 theta0 c / U),   r = mu_n / mu_t,
// theta0 the slope amplitude (= curvature amplitude / (2 pi / lambda)). The default crawl has
// r = 3 and a quasi-static curvature amplitude kappa d A / (EI + 2 kappa d^2) ~ 4.6 1/m
// (src2d/crawl.hpp), theta0 ~ 0.55 at lambda = 0.75 m: U / c ~ 0.2. The small-slope estimate
// overshoots at that slope, and a finite body recoils (it swings sideways and yaws, which
// wastes part of the wave), so the tests ask for a quarter of it: U > 0.05 c. With r = 1 the
// law is isotropic and the thrust term (r - 1) vanishes: what is left comes from the
// nonlinearity of Coulomb friction on a body that is not head-tail symmetric, a higher-order
// effect, so |U| stays below a tenth of the anisotropic speed.
#include <doctest/doctest.h>

#include "core/force_field.hpp"
#include "core/simulation.hpp"
#include "src2d/crawl.hpp"
#include "tests/support.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>

#include <cmath>
#include <memory>
#include <numbers>
#include <vector>

using namespace actspline;
using src2d::CrawlOptions;
using src2d::CrawlResult;
using test::D2;
using test::D3;

namespace {

constexpr double kPi = std::numbers::pi;

// A short crawl for the tests: the defaults (f = 1 Hz, A = 0.3, lambda = 0.75 m, mu 0.1 / 0.3)
// at f = 2 Hz: half a second of transient, then two whole periods.
CrawlOptions short_crawl() {
  CrawlOptions o;
  o.wave.frequency = 2.0;
  o.transient = 0.5;
  o.duration = 1.5;
  return o;
}

// The friction model at the start of a step, for a body in state (x, v).
template <int D> struct Field {
  std::shared_ptr<const Mesh<D>> mesh;
  std::unique_ptr<Elasticity<D>> elastic;
  std::unique_ptr<GroundFriction<D>> friction;

  explicit Field(typename GroundFriction<D>::Options o) {
    mesh = test::bar<D>(1.0, 0.1, 0.1, 10, 2);
    Material m;
    elastic = std::make_unique<Elasticity<D>>(*mesh, m);
    friction = std::make_unique<GroundFriction<D>>(*mesh, elastic->masses(), std::move(o));
  }
  void begin(const test::Points<D>& x, const test::Points<D>& v) {
    const typename ForceField<D>::StepInfo info{*mesh, *elastic, 0.0, 1e-3, true};
    friction->begin_step(info, x, v);
  }
  test::Points<D> force(const test::Points<D>& x, const test::Points<D>& v) const {
    test::Points<D> F = test::Points<D>::Zero(D, x.cols());
    friction->add_forces(x, v, F);
    return F;
  }
};

template <int D> typename GroundFriction<D>::Options friction_options() {
  typename GroundFriction<D>::Options o;
  o.mu_axial = 0.1;
  o.mu_normal = 0.4;
  o.regularize = 0.01;
  return o;
}

// The rest mesh turned rigidly by R about the origin and moved by c.
template <int D>
test::Points<D> rigid(const Mesh<D>& mesh, const test::Mat<D>& R, const test::Vec<D>& c) {
  return (R * mesh.rest()).colwise() + c;
}

} // namespace

TEST_CASE_TEMPLATE("ground friction at the step's start is the regularised Coulomb law, and its C "
                   "block is -df/dv",
                   T, D2, D3) {
  constexpr int D = T::value;
  Field<D> f(friction_options<D>());
  const auto& o = f.friction->options();
  const double angle = 0.7;
  const test::Points<D> x = rigid<D>(*f.mesh, test::rotation<D>(angle), test::Vec<D>::Ones()) +
                            test::random_field<D>(f.mesh->n_vertices(), 3, 0.005);
  // Speeds from well below to well above the regularisation speed.
  test::Points<D> v = test::random_field<D>(f.mesh->n_vertices(), 4, 0.3);
  v.col(0) *= 1e-3;
  v.col(1) *= 0.02;
  f.begin(x, v);
  const test::Points<D> F = f.force(x, v);
  const test::Vec<D> up = D == 3 ? test::Vec<D>(o.up) : test::Vec<D>::Zero();
  for (int j = 0; j < f.mesh->n_vertices(); ++j) {
    const test::Vec<D> t = f.friction->axis().col(j);
    CHECK(t.norm() == doctest::Approx(1).epsilon(1e-12));
    CHECK(std::abs(t.dot(up)) < 1e-12); // the axis lies on the ground
    // f = -N (mu_t (t.v) t + mu_n (v_ground - (t.v) t)) / sqrt(|v|^2 + eps^2).
    const test::Vec<D> vg = v.col(j) - up * up.dot(v.col(j));
    const double N = f.elastic->masses()[j] * o.gravity;
    const test::Vec<D> expect = -N *
                                (o.mu_axial * t.dot(vg) * t + o.mu_normal * (vg - t.dot(vg) * t)) /
                                std::sqrt(vg.squaredNorm() + o.regularize * o.regularize);
    CHECK((F.col(j) - expect).norm() <= 1e-12 * (expect.norm() + 1e-12));
  }
  // The Jacobian blocks against central differences of the force in v (at fixed x).
  std::vector<test::Mat<D>> K(f.mesh->n_vertices(), test::Mat<D>::Zero()),
      C(f.mesh->n_vertices(), test::Mat<D>::Zero());
  REQUIRE(f.friction->add_vertex_jacobians(x, v, K, C));
  const Eigen::MatrixXd J =
      test::fd_jacobian<D>([&](const test::Points<D>& w) { return f.force(x, w); }, v, 1e-6);
  Eigen::MatrixXd Cfull = Eigen::MatrixXd::Zero(J.rows(), J.cols());
  for (int j = 0; j < f.mesh->n_vertices(); ++j) {
    Cfull.block<D, D>(D * j, D * j) = C[size_t(j)];
    CHECK(K[size_t(j)].norm() == 0); // no stiffness: the force does not depend on x in a step
    CHECK((C[size_t(j)] - C[size_t(j)].transpose()).norm() <= 1e-14 * C[size_t(j)].norm());
  }
  CHECK((Cfull + J).norm() <= 1e-7 * Cfull.norm());
  // ... and of the force in x: zero.
  const Eigen::MatrixXd Jx =
      test::fd_jacobian<D>([&](const test::Points<D>& y) { return f.force(y, v); }, x, 1e-6);
  CHECK(Jx.norm() == 0);
}

TEST_CASE_TEMPLATE("ground friction never injects energy: its power -f.v >= 0 for every velocity",
                   T, D2, D3) {
  constexpr int D = T::value;
  for (unsigned seed = 1; seed <= 6; ++seed) {
    auto o = friction_options<D>();
    o.mu_axial = 0.05 * seed, o.mu_normal = 0.6 / seed; // both orders of anisotropy
    Field<D> f(o);
    const test::Points<D> x =
        rigid<D>(*f.mesh, test::rotation<D>(0.9 * seed), test::Vec<D>::Zero()) +
        test::random_field<D>(f.mesh->n_vertices(), seed, 0.01);
    const double scale = std::pow(10.0, -3.0 + double(seed)); // 1e-2 .. 1e3 m/s
    const test::Points<D> v0 = test::random_field<D>(f.mesh->n_vertices(), 10 + seed, scale);
    f.begin(x, v0);
    CAPTURE(seed);
    CHECK(f.friction->dissipation() >= 0);
    CHECK(f.friction->dissipation() ==
          doctest::Approx(-f.force(x, v0).cwiseProduct(v0).sum()).epsilon(1e-12));
    // Within the step the frozen model is -C v with C positive semi-definite: dissipative at
    // whatever velocity the integrator tries.
    std::vector<test::Mat<D>> K(f.mesh->n_vertices(), test::Mat<D>::Zero()), C = K;
    f.friction->add_vertex_jacobians(x, v0, K, C);
    for (const auto& c : C) {
      Eigen::SelfAdjointEigenSolver<test::Mat<D>> es(c);
      CHECK(es.eigenvalues().minCoeff() >= -1e-14 * (c.norm() + 1e-300));
    }
    for (unsigned k = 0; k < 5; ++k) {
      const test::Points<D> w = test::random_field<D>(f.mesh->n_vertices(), 100 * seed + k, 1);
      CHECK(-f.force(x, w).cwiseProduct(w).sum() >= 0);
    }
  }
}

TEST_CASE_TEMPLATE("the friction axis turns with a rigidly rotated body", T, D2, D3) {
  constexpr int D = T::value;
  Field<D> f(friction_options<D>());
  const test::Points<D> v = test::Points<D>::Zero(D, f.mesh->n_vertices());
  for (double angle : {0.0, 0.4, 1.7, kPi, -2.5}) {
    CAPTURE(angle);
    // In 3D a turn about `up` (the ground's normal): the body stays on the ground.
    test::Mat<D> R;
    if constexpr (D == 2)
      R = test::rotation<2>(angle);
    else
      R = Eigen::AngleAxisd(angle, f.friction->options().up).toRotationMatrix();
    f.begin(rigid<D>(*f.mesh, R, test::Vec<D>::Constant(0.3)), v);
    const test::Vec<D> t = R * test::ex<D>();
    for (int j = 0; j < f.mesh->n_vertices(); ++j)
      CHECK((f.friction->axis().col(j) - t).norm() < 1e-12);
  }
  if constexpr (D == 3) {
    // A body tilted out of the ground plane: the axis is the rotated one projected onto it.
    const test::Mat<3> R = test::rotation<3>(0.8);
    f.begin(rigid<3>(*f.mesh, R, test::Vec<3>::Zero()), v);
    const test::Vec<3> up = f.friction->options().up;
    const test::Vec<3> t = (R * test::ex<3>() - up * up.dot(R * test::ex<3>())).normalized();
    for (int j = 0; j < f.mesh->n_vertices(); ++j)
      CHECK((f.friction->axis().col(j) - t).norm() < 1e-12);
  }
}

TEST_CASE("friction only: a sliding snake's momentum decays, it stops, and it slides v0^2 / "
          "(2 mu g) along its own axis whichever way it points") {
  // No splines: a snake launched with a uniform velocity v0 decelerates at mu g (Coulomb, the
  // same for every vertex, so the body does not deform), with mu = mu_t along its axis and mu_n
  // across it, wherever the axis points. Sliding distance v0^2 / (2 mu g); 3% covers the
  // lagged coefficient (each step removes h mu g v1 / |v0|) and the viscous tail below eps.
  CrawlOptions o;
  o.splines = false;
  o.mu_axial = 0.1, o.mu_normal = 0.3;
  const double v0 = 0.4, g = o.gravity;
  for (double angle : {0.0, 1.0}) {
    for (bool along : {true, false}) {
      CAPTURE(angle);
      CAPTURE(along);
      src2d::CrawlSnake s = src2d::make_crawl_snake(o);
      Simulation<2>& sim = *s.sim;
      const Eigen::Matrix2d R = Eigen::Rotation2Dd(angle).toRotationMatrix();
      const Eigen::Vector2d dir = R * Eigen::Vector2d(along ? 1 : 0, along ? 0 : 1);
      const Eigen::Matrix2Xd x = R * sim.mesh().rest();
      const Eigen::Matrix2Xd v = (v0 * dir).replicate(1, x.cols());
      sim.set_state(x, v);
      const double mu = along ? o.mu_axial : o.mu_normal, t_stop = v0 / (mu * g);
      const Eigen::Vector2d c0 = src2d::body_pose(sim).com;
      const double p0 = sim.linear_momentum().norm();
      double p_prev = p0;
      bool monotone = true;
      while (sim.time() < 1.5 * t_stop) {
        sim.step();
        const double p = sim.linear_momentum().norm();
        monotone = monotone && p <= p_prev * (1 + 1e-12);
        p_prev = p;
      }
      CHECK(monotone);
      CHECK(p_prev < 1e-3 * p0); // stopped
      CHECK(sim.kinetic_energy() < 1e-6 * 0.5 * v0 * v0 * s.sim->elasticity().masses().sum());
      const Eigen::Vector2d d = src2d::body_pose(sim).com - c0;
      const double expect = v0 * v0 / (2 * mu * g);
      CHECK(d.dot(dir) == doctest::Approx(expect).epsilon(0.03));
      CHECK(std::abs(d[0] * dir[1] - d[1] * dir[0]) < 1e-3 * expect); // no sideways drift
    }
  }
}

TEST_CASE("a snake at rest with no activation stays at rest on the ground") {
  CrawlOptions o = short_crawl();
  o.wave.amplitude = 0; // alpha = 1 everywhere: splines at rest length
  src2d::CrawlSnake s = src2d::make_crawl_snake(o);
  for (int i = 0; i < 200; ++i) s.sim->step();
  CHECK(s.sim->max_displacement() < 1e-12);
  CHECK(s.sim->v().cwiseAbs().maxCoeff() < 1e-12);
  CHECK(s.friction->dissipation() < 1e-20); // round-off velocities only
}

TEST_CASE("crawl activation: the wave travels tail-ward for direction +1, the sides alternate") {
  src2d::CrawlWave w;
  w.frequency = 2, w.amplitude = 0.3, w.wavelength = 0.5;
  // Sample s densely over one wavelength; track the crest (least alpha) of the left side.
  Eigen::VectorXd s(500);
  for (int i = 0; i < 500; ++i) s[i] = 0.25 + 0.5 * (i + 0.5) / 500;
  auto crest = [&](double t) {
    Eigen::Index k;
    src2d::crawl_alpha(w, src2d::Side::Left, t, s).minCoeff(&k);
    return s[k];
  };
  const double dt = 0.01; // the crest moves f lambda dt = 0.01 m
  CHECK(crest(dt) - crest(0) == doctest::Approx(-w.speed() * dt).epsilon(0.05));
  w.direction = -1;
  CHECK(crest(dt) - crest(0) == doctest::Approx(w.speed() * dt).epsilon(0.05));
  // Where one side contracts the other is relaxed; both span [1 - A, 1].
  for (double t : {0.0, 0.13, 0.4}) {
    const Eigen::VectorXd l = src2d::crawl_alpha(w, src2d::Side::Left, t, s),
                          r = src2d::crawl_alpha(w, src2d::Side::Right, t, s);
    CHECK(((1 - l.array()) * (1 - r.array())).abs().maxCoeff() < 1e-15);
    CHECK(l.minCoeff() >= 1 - w.amplitude - 1e-15);
    CHECK(r.minCoeff() >= 1 - w.amplitude - 1e-15);
    CHECK(std::max(l.maxCoeff(), r.maxCoeff()) <= 1);
  }
}

TEST_CASE("lateral undulation on anisotropic friction crawls head first") {
  const CrawlOptions o = short_crawl();
  REQUIRE(o.mu_normal > o.mu_axial);
  const CrawlResult r = src2d::run_crawl(o);
  MESSAGE("speed ", r.speed, " m/s = ", r.speed / r.wave_speed, " f lambda; curvature amplitude ",
          r.curvature_amplitude, " 1/m; lateral ", r.lateral_speed, " m/s; heading change ",
          r.heading_change, " rad");
  // The body visibly undulates (half the quasi-static curvature estimate at least) and moves
  // head first (+x) faster than a quarter of the estimate in the file comment.
  CHECK(r.curvature_amplitude > 2.3);
  CHECK(r.speed > 0.05 * r.wave_speed);
  // It keeps its heading: the alternating wave has no left-right bias.
  CHECK(std::abs(r.heading_change) < 0.3);
}

TEST_CASE("lateral undulation on isotropic friction goes nowhere") {
  CrawlOptions o = short_crawl();
  const CrawlResult aniso = src2d::run_crawl(o);
  o.mu_normal = o.mu_axial; // isotropic, same axial friction
  const CrawlResult iso = src2d::run_crawl(o);
  MESSAGE("anisotropic ", aniso.speed, " m/s, isotropic ", iso.speed, " m/s");
  REQUIRE(aniso.speed > 0);
  CHECK(std::abs(iso.speed) < 0.1 * aniso.speed);
}

TEST_CASE("reversing the wave reverses the motion") {
  CrawlOptions o = short_crawl();
  o.wave.direction = -1; // wave travels head-ward: the snake backs up, tail first
  const CrawlResult r = src2d::run_crawl(o);
  MESSAGE("reversed wave: speed ", r.speed, " m/s = ", r.speed / r.wave_speed, " f lambda");
  CHECK(r.speed < -0.05 * r.wave_speed);
}
