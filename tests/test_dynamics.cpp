// The simulation loop (Figure 2) as physics: conservation on a free body, the quasi-static
// contraction of a bar against the 1D balance, integrator stability, pins, gravity, static
// loads, and the numerical-error guard.
#include <doctest/doctest.h>

#include "core/simulation.hpp"
#include "tests/support.hpp"

#include <Eigen/Cholesky>

#include <cmath>
#include <functional>
#include <sstream>
#include <string>
#include <vector>

using namespace actspline;
using test::D2;
using test::D3;

namespace {

constexpr Transfer kSchemes[] = {Transfer::Barycentric, Transfer::Average, Transfer::Consistent};

template <int D>
SplineSpec<D> spline(const test::Points<D>& points, Transfer scheme, double radius_m, double kappa,
                     double eta, double alpha) {
  SplineSpec<D> s;
  s.name = "muscle";
  s.points = points;
  s.bind.scheme = scheme;
  s.bind.radius = radius_m;
  s.bind.radius_in_edges = false;
  s.kappa = kappa;
  s.eta = eta;
  s.activation.alpha = Eigen::VectorXd::Constant(1, alpha);
  return s;
}

/// A curved spline inside the bar [0, 1] x [-0.05, 0.05] (x [-0.05, 0.05]): a Catmull-Rom arc
/// that bends in y (and twists in z), so its forces have moments about the origin.
template <int D> test::Points<D> curved_points(int n) {
  std::vector<test::Vec<D>> g(3, test::Vec<D>::Zero());
  g[0][0] = 0.1, g[1][0] = 0.5, g[2][0] = 0.9;
  g[0][1] = -0.03, g[1][1] = 0.03, g[2][1] = -0.02;
  if constexpr (D == 3) g[0][2] = 0.025, g[2][2] = -0.03;
  const auto p = Spline<D>(g, Basis::CatmullRom).sample_arclength(n);
  test::Points<D> P(D, n + 1);
  for (int i = 0; i <= n; ++i) P.col(i) = p[i];
  return P;
}

/// Total energy: kinetic + elastic + spline springs.
template <int D> double total_energy(const Simulation<D>& s) {
  return s.kinetic_energy() + s.elastic_energy() + s.spline_energy();
}

template <int D> double total_mass(const Simulation<D>& s) {
  return s.elasticity().masses().sum();
}

/// Runs `steps` steps, tracking the largest momenta and a typical speed sqrt(2 KE / m).
template <int D> struct Drift { double p = 0, L = 0, speed = 0; };
template <int D> Drift<D> run_and_track(Simulation<D>& s, int steps) {
  Drift<D> d;
  for (int k = 0; k < steps; ++k) {
    s.step();
    d.p = std::max(d.p, s.linear_momentum().norm());
    d.L = std::max(d.L, s.angular_momentum().norm());
    d.speed = std::max(d.speed, std::sqrt(2 * s.kinetic_energy() / total_mass(s)));
  }
  return d;
}

/// The free bar of the conservation tests: 1 x 0.1 (x 0.1), corotational, E = 1e5.
template <int D> std::shared_ptr<const Mesh<D>> free_bar() {
  return D == 2 ? test::bar<D>(1, 0.1, 0.1, 20, 4) : test::bar<D>(1, 0.1, 0.1, 10, 2);
}

template <int D> SimulationSpec<D> free_spec(Transfer scheme, Integrator integrator) {
  SimulationSpec<D> spec;
  spec.material.youngs = 1e5;
  spec.material.model = ElasticModel::Corotational;
  spec.integrator = integrator;
  spec.dt = integrator == Integrator::SymplecticEuler ? 1e-4 : 1e-3;
  // radius: two edge lengths of the coarser direction
  spec.splines.push_back(spline<D>(curved_points<D>(16), scheme, D == 2 ? 0.1 : 0.2, 1000, 2, 0.8));
  return spec;
}

} // namespace

TEST_CASE_TEMPLATE("free body with an active spline: linear momentum stays zero", T, D2, D3) {
  constexpr int D = T::value;
  const auto mesh = free_bar<D>();
  for (Integrator integrator : {Integrator::SymplecticEuler, Integrator::ImplicitEuler})
    for (Transfer scheme : kSchemes) {
      CAPTURE(std::string(name(integrator)));
      CAPTURE(std::string(name(scheme)));
      // Exact solves (a factorisation every step) conserve momentum to round-off, and so do
      // conjugate gradients stopped at a relative residual of 1e-4 (the default), thanks to
      // their closing Galerkin correction on the rigid translations (LinearSolver::pcg).
      using Refactor = typename SimulationSpec<D>::Refactor;
      for (Refactor refactor : {Refactor::Always, Refactor::Adaptive}) {
        if (integrator == Integrator::SymplecticEuler && refactor == Refactor::Adaptive) continue;
        SimulationSpec<D> spec = free_spec<D>(scheme, integrator);
        spec.refactor = refactor;
        Simulation<D> sim(mesh, spec);
        REQUIRE(sim.splines()[0].binding.fallbacks() == 0);
        const Drift<D> d = run_and_track(sim, integrator == Integrator::SymplecticEuler ? 300 : 60);
        const double m = total_mass(sim);
        const bool cg = refactor == Refactor::Adaptive;
        MESSAGE(std::string(name(integrator)), " ", std::string(name(scheme)),
                std::string(cg ? " (CG)" : ""), ": max |p| / (m v) = ", d.p / (m * d.speed),
                ", typical speed ", d.speed, " m/s");
        REQUIRE(d.speed > 1e-3); // the spline did move the body
        // Round-off bound: |p| <= 1e-10 m v, v = max over the run of sqrt(2 KE / m).
        CHECK(d.p <= 1e-10 * m * d.speed);
      }
    }
}

TEST_CASE_TEMPLATE("free body, symplectic Euler: angular momentum stays zero with B = W transfer",
                   T, D2, D3) {
  constexpr int D = T::value;
  const auto mesh = free_bar<D>();
  const double R = mesh->rest().colwise().norm().maxCoeff(); // lever arm about the origin
  for (Transfer scheme : kSchemes) {
    CAPTURE(std::string(name(scheme)));
    Simulation<D> sim(mesh, free_spec<D>(scheme, Integrator::SymplecticEuler));
    const Drift<D> d = run_and_track(sim, 300);
    const double m = total_mass(sim), ref = m * d.speed * R;
    MESSAGE(std::string(name(scheme)), ": max |L| / (m v R) = ", d.L / ref);
    REQUIRE(d.speed > 1e-3);
    if (scheme == Transfer::Average) {
      // W != B: forces are applied at the neighbourhood centroids, not at the spline points,
      // so the couple of a curved spline's pull does not cancel (DESIGN.md: torque error).
      CHECK(d.L > 1e-6 * ref);
    } else {
      // Round-off bound: |L| <= 1e-10 m v R.
      CHECK(d.L <= 1e-10 * ref);
    }
  }
}

namespace {

/// Sum of m_j (a_j x b_j) over the vertices (2D: the z component).
template <int D>
typename Skeleton<D>::Ang moment_sum(const Eigen::VectorXd& m, const test::Points<D>& a,
                                     const test::Points<D>& b) {
  typename Skeleton<D>::Ang L = Skeleton<D>::Ang::Zero();
  for (int j = 0; j < int(a.cols()); ++j)
    L += m[j] * Skeleton<D>::torque(test::Vec<D>(a.col(j)), test::Vec<D>(b.col(j)));
  return L;
}

struct AngularDrift {
  double per_step_error = 0; ///< max over steps of |(L1 - L0) - h sum m v1 x v0|
  double per_step = 0;       ///< max over steps of |L1 - L0|
  double final_L = 0;        ///< |L| at the end (L = 0 at the start)
  bool converged = true;     ///< every step's Newton solve reached its tolerance
};

/// The free bar with its curved B = W spline under implicit Euler or BDF2 for `seconds`.
template <int D>
AngularDrift implicit_angular_drift(double dt, int newton, double seconds, double& ref,
                                    Integrator integrator = Integrator::ImplicitEuler) {
  const auto mesh = free_bar<D>();
  SimulationSpec<D> spec = free_spec<D>(Transfer::Barycentric, integrator);
  spec.dt = dt;
  spec.newton_iterations = newton;
  spec.newton_tolerance = 1e-10;
  spec.refactor = SimulationSpec<D>::Refactor::Always; // exact linear solves
  Simulation<D> sim(mesh, spec);
  const Eigen::VectorXd& m = sim.elasticity().masses();
  const double R = mesh->rest().colwise().norm().maxCoeff();
  AngularDrift d;
  double speed = 0;
  const int steps = int(std::lround(seconds / dt));
  test::Points<D> x_prev, v_prev; // the state before the last (BDF2)
  for (int k = 0; k < steps; ++k) {
    const test::Points<D> x0 = sim.x(), v0 = sim.v();
    const Eigen::VectorXd L0 = sim.angular_momentum();
    sim.step();
    if (newton > 1) d.converged = d.converged && sim.last_solve().converged;
    const Eigen::VectorXd L1 = sim.angular_momentum();
    // Backward Euler from (x0, v0) with weight h, or (from the second step on) BDF2: backward
    // Euler from (x^, v^) = ((4 x0 - x_-1) / 3, (4 v0 - v_-1) / 3) with weight 2h/3, which adds
    // (2h/3) sum m v1 x v^ to sum m x^ x v^ (the same derivation with x^, v^ for x0, v0).
    typename Skeleton<D>::Ang predicted;
    if (integrator == Integrator::BDF2 && k > 0) {
      const test::Points<D> xh = (4 * x0 - x_prev) / 3, vh = (4 * v0 - v_prev) / 3;
      predicted = moment_sum<D>(m, xh, vh) - typename Skeleton<D>::Ang(L0) +
                  (2 * dt / 3) * moment_sum<D>(m, sim.v(), vh);
    } else {
      predicted = dt * moment_sum<D>(m, sim.v(), v0);
    }
    x_prev = x0, v_prev = v0;
    d.per_step_error = std::max(d.per_step_error, (L1 - L0 - predicted).norm());
    d.per_step = std::max(d.per_step, (L1 - L0).norm());
    speed = std::max(speed, std::sqrt(2 * sim.kinetic_energy() / total_mass(sim)));
  }
  d.final_L = sim.angular_momentum().norm();
  ref = total_mass(sim) * speed * R;
  return d;
}

} // namespace

TEST_CASE_TEMPLATE("free body, implicit Euler and BDF2: a converged step adds h sum m v1 x v0 of "
                   "angular momentum, BDF2's its extrapolated-state analogue (and a table of what "
                   "each dt and Newton count adds)",
                   T, D2, D3) {
  // Backward Euler M (v1 - v0) = h f(x1, v1) with x1 = x0 + h v1, and forces without torque
  // (sum x1 x f = 0: elasticity, springs transferred with B = W, no Rayleigh damping). Since
  // x1 x v1 = x0 x v1,
  //   L1 - L0 = sum m (x1 x v1 - x0 x v0) = sum x0 x m (v1 - v0) = h sum (x1 - h v1) x f
  //           = -h sum v1 x m (v1 - v0) = h sum m v1 x v0,
  // which is O(h^2 |a| |v|) a step: implicit Euler adds angular momentum even when every step is
  // solved exactly (symplectic Euler, with sum x0 x f = 0, adds none: the test above). With one
  // Newton iteration (the default) the step is the linearised one and adds more (the table).
  constexpr int D = T::value;
  const double seconds = 0.064;
  double ref = 0;
  std::ostringstream table;
  table << "free bar (" << D << "D), " << seconds
        << " s from rest: integrator, dt [ms], Newton iterations, max |dL| a step, |L(end)|, "
           "|L(end)| / (m v R) with v the largest sqrt(2 KE / m) and R the largest lever";
  for (Integrator integrator : {Integrator::ImplicitEuler, Integrator::BDF2})
    for (double dt : {2e-3, 1e-3, 5e-4})
      for (int newton : {1, 2, 20}) {
        CAPTURE(dt);
        CAPTURE(newton);
        CAPTURE(std::string(name(integrator)));
        const AngularDrift d = implicit_angular_drift<D>(dt, newton, seconds, ref, integrator);
        table << "\n  " << name(integrator) << ", " << dt * 1e3 << ", " << newton << ", "
              << d.per_step << ", " << d.final_L << ", " << d.final_L / ref;
        // Every configuration: at most 1e-4 m v R over the run for implicit Euler (measured at
        // most 4.0e-5, 3D at dt = 2 ms with one Newton iteration; 2.2e-5 in 2D), 2e-4 for BDF2
        // (1.04e-4, the same case: its linearised step from the extrapolated state adds more).
        CHECK(d.final_L <= (integrator == Integrator::BDF2 ? 2e-4 : 1e-4) * ref);
        if (newton != 20) continue;
        REQUIRE(d.converged);
        // Converged: the identity holds to round-off (measured at most 0.12 of this bound).
        CHECK(d.per_step_error <= 1e-6 * d.per_step);
      }
  MESSAGE(table.str());
}

namespace {

/// Middle-half strain of the spline of a free bar contracted statically (see the test).
template <int D>
double middle_strain(int n_along, int n_across, Transfer scheme, double radius, int n, int& fb) {
  const double E = 1e5, height = 0.1, depth = 0.1, A = height * depth;
  const auto mesh = test::bar<D>(1, height, depth, n_along, n_across);
  SimulationSpec<D> spec;
  spec.material.youngs = E;
  spec.material.model = ElasticModel::Linear;
  spec.material.thickness = depth;
  spec.integrator = Integrator::Static;
  spec.dt = 1;
  const test::Points<D> P = test::segment_points<D>(test::Vec<D>::Zero(), test::ex<D>(), n);
  spec.splines.push_back(spline<D>(P, scheme, radius, E * A, 0, 0.9));
  Simulation<D> sim(mesh, spec);
  fb = sim.splines()[0].binding.fallbacks();
  sim.step();
  const test::Points<D> p = sim.spline_points(0);
  const int a = n / 4, b = 3 * n / 4;
  return (p.col(b) - p.col(a)).norm() / (P.col(b) - P.col(a)).norm() - 1;
}

} // namespace

namespace {

/// The round-off floor tests: a free co-rotational bar (E = 1e5) contracting under its spline,
/// at the origin and 1000 m along x, solved with `integrator` (`configure` sets its iterations
/// and tolerance) for `steps` steps. Checks that Newton stopped at the floor, above the tolerance
/// and before its cap, and that the floor is more than 100 times higher far from the origin.
template <int D>
void check_round_off_floor(Integrator integrator, double dt, int steps,
                           const std::function<void(SimulationSpec<D>&)>& configure) {
  double floor_at[2] = {0, 0};
  int i = 0;
  for (const double shift : {0.0, 1000.0}) {
    CAPTURE(shift);
    const auto base = free_bar<D>();
    test::Points<D> X = base->rest();
    X.row(0).array() += shift;
    const auto mesh = std::make_shared<const Mesh<D>>(X, base->elements());
    SimulationSpec<D> spec;
    spec.material.youngs = 1e5;
    spec.material.model = ElasticModel::Corotational;
    spec.integrator = integrator;
    spec.dt = dt;
    configure(spec);
    const test::Vec<D> a = shift * test::ex<D>(), b = (shift + 1) * test::ex<D>();
    spec.splines.push_back(
        spline<D>(test::segment_points<D>(a, b, 20), Transfer::Barycentric, 0.1, 1000, 0, 0.9));
    Simulation<D> sim(mesh, spec);
    for (int s = 0; s < steps; ++s) sim.step();
    const auto& ls = sim.last_solve();
    MESSAGE(D, "D, x + ", shift, " m: ", ls.iterations, " Newton iterations, residual ",
            ls.residual, ", floor ", ls.floor);
    CHECK(ls.converged);
    CHECK(ls.at_floor);
    const int cap =
        integrator == Integrator::Static ? spec.static_iterations : spec.newton_iterations;
    CHECK(ls.iterations < cap);
    CHECK(ls.residual <= ls.floor);
    CHECK(ls.residual > spec.newton_tolerance);
    floor_at[i++] = ls.floor;
  }
  CHECK(floor_at[1] > 100 * floor_at[0]);
}

} // namespace

TEST_CASE_TEMPLATE("static solve: Newton stops at the residual's round-off floor, which grows "
                   "with the distance from the origin",
                   T, D2, D3) {
  // Asked for a relative residual of 1e-14, below what forces computed from absolute positions
  // allow (about eps K |x|), Newton stops where the residual reaches the floor, before the
  // iteration cap, and says so (at_floor). The same bar 1000 m from the origin has a floor
  // about 1000 times higher. (Measured: 9 and 7 iterations in 2D; 19 in 3D, where the warped
  // co-rotational tangent converges linearly.)
  check_round_off_floor<T::value>(Integrator::Static, 1, 1, [](auto& spec) {
    spec.newton_tolerance = 1e-14;
    spec.static_iterations = 50;
  });
}

TEST_CASE_TEMPLATE("implicit Newton: stops at the residual's round-off floor, which grows with the "
                   "distance from the origin",
                   T, D2, D3) {
  // The iterated implicit step (integrator/newton_iterations > 1), five steps so that the bar
  // moves (M (v - v0) is not zero), asked for a relative residual of 1e-17: below what h f(x)
  // of absolute positions allows (eps h K |x|, and eps M |v|). (Measured: 6, 5, 5 and 4
  // iterations. In 2D at the origin with the floor switched off, the residual falls to 5e-13 in
  // 4 iterations, then wanders between 4e-14 and 1e-13 until the cap of 50; the floor is 8e-13.)
  check_round_off_floor<T::value>(Integrator::ImplicitEuler, 1e-3, 5, [](auto& spec) {
    spec.newton_iterations = 50;
    spec.newton_tolerance = 1e-17;
  });
}

TEST_CASE("contracted free bar (2D): middle-half strain matches the 1D balance") {
  // 1D balance. The spline is n springs in series, k_i = kappa / l0_i, all at alpha = 0.9. In
  // the middle of the bar (away from the ends, Saint-Venant) every spline segment and the bar
  // share the same strain eps. Segment tension T = k_i (l_i - alpha l0_i) = kappa (1 + eps -
  // alpha); the bar, free at its ends, carries the opposite compression E A eps (uniaxial stress,
  // so nu does not enter). Balance T + E A eps = 0 gives
  //   eps = -kappa (1 - alpha) / (E A + kappa) = -1000 x 0.1 / (1000 + 1000) = -0.05
  // with kappa = E A = 1e5 x 0.1 x 0.1 = 1000 N.
  const double E = 1e5, A = 0.1 * 0.1, kappa = E * A, alpha = 0.9;
  const double want = -kappa * (1 - alpha) / (E * A + kappa);
  REQUIRE(want == doctest::Approx(-0.05));
  for (Transfer scheme : {Transfer::Barycentric, Transfer::Consistent})
    for (auto [nx, ny] : {std::pair{40, 4}, {80, 8}}) {
      CAPTURE(std::string(name(scheme)));
      CAPTURE(nx);
      int fb = 0;
      const double eps = middle_strain<2>(nx, ny, scheme, 0.03, 40, fb);
      MESSAGE("2D ", std::string(name(scheme)), " ", nx, "x", ny, ": middle-half strain ", eps,
              " (", 100 * (eps / want - 1), "% off)");
      CHECK(fb == 0);
      CHECK(std::abs(eps / want - 1) <= 0.005);
    }
}

TEST_CASE("contracted free bar (3D box): middle-half strain matches the 1D balance") {
  // Same balance as in 2D with A = ly lz = 0.01: eps = -0.05.
  const double want = -0.05;
  for (Transfer scheme : {Transfer::Barycentric, Transfer::Consistent})
    for (auto [nx, ny] : {std::pair{20, 2}, {24, 3}}) {
      CAPTURE(std::string(name(scheme)));
      CAPTURE(nx);
      int fb = 0;
      // Radius 0.06: the box's cells are 0.05 and 0.042 long, so a ball of radius 0.03 around
      // the axis catches one plane of vertices at most (coplanar: a consistent fit is singular).
      const double eps = middle_strain<3>(nx, ny, scheme, 0.06, 40, fb);
      MESSAGE("3D ", std::string(name(scheme)), " ", nx, "x", ny, "x", ny, ": middle-half strain ",
              eps, " (", 100 * (eps / want - 1), "% off)");
      CHECK(fb == 0);
      CHECK(std::abs(eps / want - 1) <= 0.005);
    }
}

namespace {

/// A stiff spline on the vertex row y = 0 of a 10 x 2 rectangle (spline points at vertices).
struct Stiff {
  std::shared_ptr<const Mesh<2>> mesh = test::bar<2>(1, 0.1, 0.1, 10, 2);
  SimulationSpec<2> spec;
  double dt_crit = 0;
  Stiff() {
    spec.material.youngs = 1e5;
    spec.material.model = ElasticModel::Linear;
    const double kappa = 1e5;
    spec.splines.push_back(
        spline<2>(test::segment_points<2>(Eigen::Vector2d(0, 0), Eigen::Vector2d(1, 0), 10),
                  Transfer::Barycentric, 0, kappa, 0, 0.8));
    // dt_crit ~ 2 sqrt(m / k) for the stiffest spring (k = kappa / l0 = 1e6 N/m) and the
    // lightest vertex it moves.
    const Elasticity<2> el(*mesh, spec.material);
    dt_crit = 2 * std::sqrt(el.masses().minCoeff() / (kappa / 0.1));
  }
};

/// Runs until `steps` or a NumericalError; returns the largest total energy seen (inf on error).
double max_energy(Simulation<2>& sim, int steps) {
  double worst = total_energy(sim);
  try {
    for (int k = 0; k < steps; ++k) {
      sim.step();
      worst = std::max(worst, total_energy(sim));
    }
  } catch (const NumericalError&) {
    return INFINITY;
  }
  return worst;
}

} // namespace

TEST_CASE("implicit Euler stays bounded at 5 dt_crit, where symplectic Euler diverges") {
  Stiff s;
  const double E0 = [&] {
    Simulation<2> sim(s.mesh, s.spec);
    return total_energy(sim); // the spline's stored energy at t = 0 (alpha 0.8)
  }();
  REQUIRE(E0 > 0);
  auto run = [&](Integrator integrator, double dt, int steps) {
    SimulationSpec<2> spec = s.spec;
    spec.integrator = integrator;
    spec.dt = dt;
    Simulation<2> sim(s.mesh, spec);
    const double worst = max_energy(sim, steps);
    return std::pair{worst, sim.x().allFinite()};
  };
  const auto [se_big, se_big_finite] = run(Integrator::SymplecticEuler, 5 * s.dt_crit, 200);
  const auto [ie_big, ie_big_finite] = run(Integrator::ImplicitEuler, 5 * s.dt_crit, 200);
  const auto [se_small, se_small_finite] = run(Integrator::SymplecticEuler, 0.1 * s.dt_crit, 2000);
  MESSAGE("dt_crit ~ ", s.dt_crit, " s; max E / E0: symplectic at 5 dt_crit ", se_big / E0,
          ", implicit at 5 dt_crit ", ie_big / E0, ", symplectic at 0.1 dt_crit ", se_small / E0);
  CHECK(se_big > 1e3 * E0); // diverged (or threw NumericalError)
  CHECK(ie_big_finite);
  CHECK(se_small_finite);
  CHECK(se_big_finite); // a diverging run is rolled back to its last good state
  // Bounded: no external work and no damping in the model, so a stable integrator keeps the
  // energy near E0 (symplectic Euler's modified energy oscillates by O(h) around it; whether
  // implicit Euler never exceeds E0 is the next test).
  CHECK(ie_big <= 1.5 * E0);
  CHECK(se_small <= 1.5 * E0);
}

TEST_CASE("implicit Euler dissipates: the total energy never grows") {
  // Backward Euler on a convex potential (linear elasticity; a spline stretched beyond alpha l0)
  // loses energy every step: E1 - E0 = -|v1 - v0|_M^2 / 2 - dx^T H dx / 2 <= 0. Here the spline
  // runs along the vertex row y = 0 of a symmetric mesh and stays nearly straight, so the system
  // is nearly linear and one linearised Newton step is (almost) the exact backward Euler step,
  // provided its right-hand side carries the whole stiffness, h (f - h K v) with
  // K = K_elastic + W^T H B, consistently with the matrix M + h^2 K. More Newton steps converge
  // to the exact step whatever the first one did.
  for (int newton : {1, 2}) {
    CAPTURE(newton);
    Stiff s;
    s.spec.integrator = Integrator::ImplicitEuler;
    s.spec.dt = 5 * s.dt_crit;
    s.spec.newton_iterations = newton;
    s.spec.newton_tolerance = 1e-12;
    Simulation<2> sim(s.mesh, s.spec);
    const double E0 = total_energy(sim);
    double previous = E0, worst_growth = 0;
    int grew = 0;
    for (int k = 0; k < 100; ++k) {
      sim.step();
      const double E = total_energy(sim);
      if (E > previous * (1 + 1e-9)) ++grew;
      worst_growth = std::max(worst_growth, E / previous - 1);
      previous = E;
    }
    MESSAGE("implicit Euler at 5 dt_crit, ", newton, " Newton step(s): energy grew in ", grew,
            " of 100 steps (worst step +", 100 * worst_growth, "%), E(100) / E0 = ", previous / E0);
    CHECK(grew == 0);
    CHECK(previous < 0.1 * E0);
  }
}

TEST_CASE_TEMPLATE("pinned vertices do not move, and gravity bends a cantilever downward", T, D2,
                   D3) {
  constexpr int D = T::value;
  const auto mesh = D == 2 ? test::bar<D>(1, 0.1, 0.1, 20, 2) : test::bar<D>(1, 0.1, 0.1, 10, 1);
  SimulationSpec<D> base;
  base.material.youngs = 1e8;
  base.material.model = ElasticModel::Linear;
  for (int v = 0; v < mesh->n_vertices(); ++v)
    if (mesh->rest()(0, v) == 0.0) base.pinned.push_back(v);
  base.gravity[1] = -9.81;
  for (Integrator integrator :
       {Integrator::SymplecticEuler, Integrator::ImplicitEuler, Integrator::Static}) {
    CAPTURE(std::string(name(integrator)));
    SimulationSpec<D> spec = base;
    spec.integrator = integrator;
    spec.dt = integrator == Integrator::SymplecticEuler ? 1e-5 : 1e-3;
    if (integrator != Integrator::Static) // a spline too, so the pinned vertices feel it
      spec.splines.push_back(
          spline<D>(test::segment_points<D>(test::Vec<D>::Zero(), 0.5 * test::ex<D>(), 5),
                    Transfer::Consistent, 0.1, 100, 1, 0.9));
    Simulation<D> sim(mesh, spec);
    for (int k = 0; k < 20; ++k) sim.step();
    double pinned_moved = 0;
    for (int v : spec.pinned) pinned_moved += (sim.x().col(v) - mesh->rest().col(v)).norm();
    CHECK(pinned_moved == 0.0);
    CHECK(sim.max_displacement() > 0);
  }
  // Static: the whole bar sags, more with distance from the wall.
  SimulationSpec<D> spec = base;
  spec.integrator = Integrator::Static;
  Simulation<D> sim(mesh, spec);
  sim.step();
  const test::Points<D> u = sim.x() - mesh->rest();
  std::vector<double> sag; // y displacement of the bottom-front edge, by x
  for (int v = 0; v < mesh->n_vertices(); ++v)
    if (mesh->rest()(1, v) == mesh->lower()[1] &&
        (D == 2 || mesh->rest()(D - 1, v) == mesh->lower()[D - 1]))
      sag.push_back(u(1, v));
  REQUIRE(sag.size() == (D == 2 ? 21u : 11u));
  for (size_t i = 1; i < sag.size(); ++i) CHECK(sag[i] < sag[i - 1]);
  CHECK(u.row(1).maxCoeff() <= 1e-12);
  MESSAGE(D, "D cantilever under gravity: tip sag ", sag.back(), " m");
}

TEST_CASE_TEMPLATE("static solve under a nodal load equals the linear solution K u = f", T, D2,
                   D3) {
  constexpr int D = T::value;
  const auto mesh = D == 2 ? test::bar<D>(1, 0.1, 0.1, 10, 2) : test::bar<D>(1, 0.1, 0.1, 6, 1);
  SimulationSpec<D> spec;
  spec.material.youngs = 1e6;
  spec.material.model = ElasticModel::Linear;
  spec.integrator = Integrator::Static;
  spec.loads = test::Points<D>::Zero(D, mesh->n_vertices());
  std::vector<char> fixed(size_t(mesh->n_vertices()), 0);
  for (int v = 0; v < mesh->n_vertices(); ++v) {
    if (mesh->rest()(0, v) == 0.0) spec.pinned.push_back(v), fixed[size_t(v)] = 1;
    if (mesh->rest()(0, v) == 1.0) spec.loads(1, v) = -0.5, spec.loads(0, v) = 0.2;
  }
  Simulation<D> sim(mesh, spec);
  sim.step();
  const test::Points<D> u = sim.x() - mesh->rest();
  // Reference: K assembled from the element stiffnesses, pinned dofs removed, dense solve.
  const int n = D * mesh->n_vertices();
  Eigen::MatrixXd K = Eigen::MatrixXd::Zero(n, n);
  const auto& T_ = mesh->elements();
  for (int e = 0; e < mesh->n_elements(); ++e) {
    const auto Ke = sim.elasticity().element_stiffness(e, mesh->rest());
    for (int a = 0; a <= D; ++a)
      for (int b = 0; b <= D; ++b)
        K.block(D * T_(a, e), D * T_(b, e), D, D) += Ke.block(D * a, D * b, D, D);
  }
  std::vector<int> free;
  for (int i = 0; i < n; ++i)
    if (!fixed[size_t(i / D)]) free.push_back(i);
  const int nf = int(free.size());
  Eigen::MatrixXd Kf(nf, nf);
  Eigen::VectorXd ff(nf);
  for (int a = 0; a < nf; ++a) {
    ff[a] = spec.loads.reshaped()[free[a]];
    for (int b = 0; b < nf; ++b) Kf(a, b) = K(free[a], free[b]);
  }
  const Eigen::VectorXd uf = Kf.ldlt().solve(ff);
  double err = 0;
  for (int a = 0; a < nf; ++a) err = std::max(err, std::abs(u.reshaped()[free[a]] - uf[a]));
  CHECK(err <= 1e-8 * uf.cwiseAbs().maxCoeff());
  CHECK(uf.cwiseAbs().maxCoeff() > 1e-4); // a visible deflection
}

TEST_CASE("a step that produces NaN throws NumericalError and keeps the last good state") {
  // A state in which every spline segment has zero length (the body collapsed onto the origin,
  // so p = B x = 0 exactly): the direction e = d / |d| is 0 / 0, and the spline forces and then
  // the whole state become NaN within the step.
  Stiff s;
  s.spec.integrator = Integrator::SymplecticEuler;
  s.spec.dt = 0.1 * s.dt_crit;
  Simulation<2> sim(s.mesh, s.spec);
  for (int k = 0; k < 3; ++k) sim.step();
  const test::Points<2> x = test::Points<2>::Zero(2, s.mesh->n_vertices());
  sim.set_state(x, sim.v());
  const test::Points<2> v = sim.v();
  bool thrown = false;
  try {
    sim.step();
  } catch (const NumericalError& e) {
    thrown = true;
    const std::string what = e.what();
    CAPTURE(what);
    CHECK(what.find("step 4 ") != std::string::npos);
    CHECK(what.find("integrate") != std::string::npos);
    CHECK(what.find("non-finite") != std::string::npos);
    // The diagnosis names the worst element of the last good state (the one kept).
    const auto [worst, det] = sim.elasticity().worst_element(x);
    std::ostringstream os;
    os << "smallest det F " << det << " in element " << worst;
    const std::string want = os.str();
    CAPTURE(want);
    CHECK(what.find(want) != std::string::npos);
  }
  CHECK(thrown);
  CHECK(sim.steps() == 3);
  CHECK(sim.x() == x);
  CHECK(sim.v() == v);
  CHECK(sim.x().allFinite());
}

TEST_CASE("a diverging explicit run throws NumericalError and keeps the last good state") {
  Stiff s;
  s.spec.integrator = Integrator::SymplecticEuler;
  s.spec.dt = 100 * s.dt_crit;
  Simulation<2> sim(s.mesh, s.spec);
  bool thrown = false;
  for (int k = 0; k < 1000 && !thrown; ++k) {
    const test::Points<2> x = sim.x(), v = sim.v();
    const long steps = sim.steps();
    const double t = sim.time();
    try {
      sim.step();
    } catch (const NumericalError& e) {
      thrown = true;
      const std::string what = e.what();
      CAPTURE(what);
      CHECK(what.find("step " + std::to_string(steps + 1) + " ") != std::string::npos);
      CHECK(what.find("integrate") != std::string::npos);
      CHECK(sim.steps() == steps);
      CHECK(sim.time() == t);
      CHECK(sim.x() == x);
      CHECK(sim.v() == v);
      CHECK(sim.x().allFinite());
      CHECK(sim.v().allFinite());
      // The last good state is within the guard's 100 body sizes of rest.
      CHECK(sim.max_displacement() <= 100 * (s.mesh->upper() - s.mesh->lower()).norm());
    }
  }
  CHECK(thrown);
}

TEST_CASE("an inverted element alone is not an error, and the co-rotational body recovers") {
  // One interior vertex is shot through its neighbours in a single step: everything stays
  // finite, elements invert. simulation.hpp: inversion is reported by inverted_elements(), and
  // the co-rotational model pushes the vertex back.
  const auto mesh = test::bar<2>(1, 0.1, 0.1, 4, 2);
  SimulationSpec<2> spec;
  spec.material.model = ElasticModel::Corotational;
  spec.material.rayleigh_mass = 20;
  spec.integrator = Integrator::SymplecticEuler;
  spec.dt = 1e-3;
  Simulation<2> sim(mesh, spec);
  test::Points<2> v = test::Points<2>::Zero(2, mesh->n_vertices());
  const int centre = 1 * 5 + 2; // vertex (2, 1) at (0.5, 0)
  REQUIRE(mesh->rest().col(centre).isApprox(Eigen::Vector2d(0.5, 0)));
  v(1, centre) = 100; // moves 0.1 m up, past the top row at y = 0.05
  sim.set_state(mesh->rest(), v);
  CHECK_NOTHROW(sim.step());
  CHECK(sim.inverted_elements() > 0);
  CHECK(sim.inverted_elements() == [&] {
    int n = 0;
    for (int e = 0; e < mesh->n_elements(); ++e) n += sim.elasticity().det_F(e, sim.x()) <= 0;
    return n;
  }());
  sim.set_state(sim.x(), test::Points<2>::Zero(2, mesh->n_vertices()));
  spec.integrator = Integrator::ImplicitEuler;
  Simulation<2> relax(mesh, spec);
  relax.set_state(sim.x(), sim.v());
  for (int k = 0; k < 2000 && relax.inverted_elements() > 0; ++k) relax.step();
  CHECK(relax.inverted_elements() == 0);
  MESSAGE("inverted elements: ", sim.inverted_elements(), " after the shot; recovered after ",
          relax.steps(), " implicit steps");
}

TEST_CASE_TEMPLATE("a body squashed flat through itself: the neo-hookean model recovers it", T, D2,
                   D3) {
  // Every element starts inverted: the bar's cross-section mirrored and flattened to 30 %
  // (y -> -0.3 y). Released with implicit Euler, the neo-hookean energy's (J - 1)^2 term drives
  // each det F back through zero to about 1: no element is left inverted, and the body is back
  // to its rest shape up to a rigid motion (elastic energy ~0). (The bench's forced-inversion
  // stress case, as a property; the co-rotational model's result is reported for comparison.)
  constexpr int D = T::value;
  const auto mesh = free_bar<D>();
  auto released = [&](ElasticModel model) {
    SimulationSpec<D> spec;
    spec.material.youngs = 1e5;
    spec.material.model = model;
    spec.material.rayleigh_stiffness = 0.01;
    spec.dt = 1e-3;
    auto sim = std::make_unique<Simulation<D>>(mesh, spec);
    test::Points<D> X = mesh->rest();
    X.row(1) *= -0.3;
    sim->set_state(X, test::Points<D>::Zero(D, mesh->n_vertices()));
    REQUIRE(sim->inverted_elements() == mesh->n_elements());
    for (int k = 0; k < 1000; ++k) sim->step();
    return sim;
  };
  const auto nh = released(ElasticModel::NeoHookean);
  const auto co = released(ElasticModel::Corotational);
  test::Points<D> X0 = mesh->rest();
  X0.row(1) *= -0.3;
  const double E0 = nh->elasticity().energy(X0);
  MESSAGE("squashed and released for 1 s: inverted elements left, neo-hookean "
          << nh->inverted_elements() << ", co-rotational " << co->inverted_elements() << " of "
          << mesh->n_elements() << "; elastic energy " << nh->elastic_energy() << " / "
          << co->elastic_energy() << " J (" << E0 << " J squashed)");
  CHECK(nh->inverted_elements() == 0);
  CHECK(nh->elastic_energy() < 1e-3 * E0);
}

TEST_CASE_TEMPLATE("linear material: Rayleigh damping acts in every Newton iterate", T, D2, D3) {
  // The linear model's force comes from its stored stiffness; the Newton residual (implicit
  // splines re-assemble the matrix every iterate) must keep -b K v in it. A free body, set
  // spinning, damped by b = 0.02 s: one Newton step and four to 1e-10 dissipate the same energy
  // to within the linearisation of the spline (a few percent), and both far more than b = 0.
  constexpr int D = T::value;
  const auto mesh = free_bar<D>();
  auto kinetic = [&](double b, int newton) {
    SimulationSpec<D> spec = free_spec<D>(Transfer::Consistent, Integrator::ImplicitEuler);
    spec.material.model = ElasticModel::Linear;
    spec.material.rayleigh_stiffness = b;
    spec.newton_iterations = newton;
    spec.newton_tolerance = 1e-10;
    Simulation<D> sim(mesh, spec);
    typename Simulation<D>::Points v = sim.x();
    v.setZero();
    for (int j = 0; j < int(v.cols()); ++j)
      v(0, j) = -mesh->rest()(1, j), v(1, j) = mesh->rest()(0, j);
    sim.set_state(mesh->rest(), 0.5 * v);
    for (int k = 0; k < 60; ++k) sim.step();
    return sim.kinetic_energy();
  };
  const double one = kinetic(0.02, 1), four = kinetic(0.02, 4), undamped = kinetic(0, 4);
  MESSAGE("KE after 60 steps: N=1 ", one, ", N=4 ", four, ", N=4 undamped ", undamped);
  CHECK(std::abs(four - one) <= 0.05 * one);
  CHECK(four < 0.9 * undamped);
}

namespace {

/// Cook's membrane, in metres: the tapered panel (0, 0), (0.48, 0.44), (0.48, 0.60), (0, 0.44)
/// on an n x n grid of quadrilaterals (two triangles each), clamped at x = 0 and sheared by a
/// vertical load on the free edge (its vertices sharing `load` N as the edge's integral would).
SimulationSpec<2> cook(int n, double load, std::shared_ptr<const Mesh<2>>& mesh) {
  Eigen::Matrix2Xd X(2, (n + 1) * (n + 1));
  Eigen::Matrix3Xi T(3, 2 * n * n);
  auto id = [n](int i, int j) { return j * (n + 1) + i; };
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i) {
      const double u = double(i) / n, v = double(j) / n, lo = 0.44 * u, hi = 0.44 + 0.16 * u;
      X.col(id(i, j)) << 0.48 * u, lo + (hi - lo) * v;
    }
  for (int j = 0, e = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      T.col(e++) << id(i, j), id(i + 1, j), id(i + 1, j + 1);
      T.col(e++) << id(i, j), id(i + 1, j + 1), id(i, j + 1);
    }
  mesh = std::make_shared<const Mesh<2>>(X, T);
  SimulationSpec<2> spec;
  spec.material.youngs = 1e5;
  spec.material.poisson = 0.3;
  spec.material.thickness = 1.0;
  spec.material.plane = PlaneModel::Strain;
  spec.integrator = Integrator::Static;
  spec.loads = test::Points<2>::Zero(2, X.cols());
  for (int j = 0; j <= n; ++j) {
    spec.pinned.push_back(id(0, j));
    spec.loads(1, id(n, j)) = load / n * (j == 0 || j == n ? 0.5 : 1.0);
  }
  return spec;
}

/// The soft cantilever of issue 15, smaller: a 1 m x 0.1 m x 0.1 m box of 16 x 3 x 3 cells
/// (864 tets), E = 1e5 Pa, pinned at x = 0, hanging under gravity along -z (the tip sags to
/// about z = -1 m).
SimulationSpec<3> soft_cantilever(std::shared_ptr<const Mesh<3>>& mesh) {
  mesh = test::bar<3>(1, 0.1, 0.1, 16, 3);
  SimulationSpec<3> spec;
  spec.material.youngs = 1e5;
  spec.material.poisson = 0.3;
  spec.integrator = Integrator::Static;
  spec.gravity[2] = -9.81;
  for (int v = 0; v < mesh->n_vertices(); ++v)
    if (mesh->rest()(0, v) == 0.0) spec.pinned.push_back(v);
  return spec;
}

/// A 2D bar pinned at x = 0 with a spline along its upper side contracted to alpha 0.6: it
/// curls up, compressing the lower side (consistent transfer, so W = B and the potential is
/// the line search's merit; the springs' exact Hessian is in the matrix).
SimulationSpec<2> curling_bar(std::shared_ptr<const Mesh<2>>& mesh) {
  mesh = test::bar<2>(1, 0.1, 0.1, 40, 4);
  SimulationSpec<2> spec;
  spec.material.youngs = 1e5;
  spec.material.thickness = 0.1;
  spec.integrator = Integrator::Static;
  test::Vec<2> a(0.05, 0.03), b(0.95, 0.03);
  spec.splines.push_back(
      spline<2>(test::segment_points<2>(a, b, 30), Transfer::Consistent, 0.04, 300, 0, 0.6));
  for (int v = 0; v < mesh->n_vertices(); ++v)
    if (mesh->rest()(0, v) == 0.0) spec.pinned.push_back(v);
  return spec;
}

/// One static step from rest with at most `cap` Newton iterations.
template <int D> struct StaticSolve {
  typename Simulation<D>::SolveStatus status;
  test::Points<D> x;
};
template <int D>
StaticSolve<D> static_solve(std::shared_ptr<const Mesh<D>> mesh, SimulationSpec<D> spec,
                            Tangent tangent, int cap) {
  spec.tangent = tangent;
  spec.static_iterations = cap;
  spec.newton_tolerance = 1e-10;
  spec.load_steps = 1; // plain Newton at the full load (a capped run is a residual history)
  Simulation<D> sim(mesh, spec);
  sim.step();
  return {sim.last_solve(), sim.x()};
}

/// The exact tangent against the warped one on one static problem: the same equilibrium, at
/// most `most` Newton steps and a third of the warped tangent's, and quadratic convergence at
/// the end.
template <int D>
void check_exact_tangent(const std::string& what, std::shared_ptr<const Mesh<D>> mesh,
                         const SimulationSpec<D>& spec, int most) {
  CAPTURE(what);
  const StaticSolve<D> warped = static_solve<D>(mesh, spec, Tangent::Warped, 1000);
  const StaticSolve<D> exact = static_solve<D>(mesh, spec, Tangent::Exact, 1000);
  REQUIRE(warped.status.converged);
  REQUIRE(exact.status.converged);
  const double size = (mesh->upper() - mesh->lower()).norm();
  const double u = (exact.x - mesh->rest()).cwiseAbs().maxCoeff();
  CHECK(u > 0.1 * size); // a large deformation: rotations matter
  CHECK((exact.x - warped.x).cwiseAbs().maxCoeff() <= 1e-7 * size);
  const int n = exact.status.iterations;
  CHECK(n <= most);
  CHECK(warped.status.iterations >= 3 * n);
  // The residual after each of the first n - 1 steps (a run capped there).
  std::vector<double> r;
  for (int cap = 1; cap < n; ++cap)
    r.push_back(static_solve<D>(mesh, spec, Tangent::Exact, cap).status.residual);
  r.push_back(exact.status.residual);
  // After the last residual above 1e-2 (the energy line search does not make the residual
  // monotone before it), each step squares it: r_(k+1) <= 100 r_k^2 while r_k > 1e-6 (below,
  // the square is under the round-off floor). Linear convergence at a rate of 0.3 fails this
  // once r < 3e-3.
  int first = n - 1;
  while (first > 0 && r[size_t(first - 1)] <= 1e-2) --first;
  int quadratic = 0;
  for (int k = first; k + 1 < n; ++k)
    if (r[size_t(k)] > 1e-6) {
      CHECK(r[size_t(k + 1)] <= 100 * r[size_t(k)] * r[size_t(k)]);
      ++quadratic;
    }
  CHECK(quadratic >= 1);
  std::ostringstream os;
  for (double v : r) os << " " << v;
  MESSAGE(what, ": Newton steps warped ", warped.status.iterations, ", exact ", n, " (",
          exact.status.projected, " with the projected Hessian); relative residuals:", os.str());
}

} // namespace

TEST_CASE("static solves with the exact co-rotational tangent converge quadratically to the "
          "warped tangent's equilibrium") {
  {
    std::shared_ptr<const Mesh<2>> mesh;
    const SimulationSpec<2> spec = cook(16, 3000, mesh);
    check_exact_tangent<2>("Cook's membrane 16 x 16, 3000 N", mesh, spec, 10);
  }
  {
    std::shared_ptr<const Mesh<2>> mesh;
    const SimulationSpec<2> spec = curling_bar(mesh);
    check_exact_tangent<2>("2D bar curled by a spline at alpha 0.6", mesh, spec, 25);
  }
  {
    std::shared_ptr<const Mesh<3>> mesh;
    const SimulationSpec<3> spec = soft_cantilever(mesh);
    check_exact_tangent<3>("soft 3D cantilever under gravity, 864 tets", mesh, spec, 20);
  }
}

TEST_CASE("automatic load stepping: a static solve that does not converge at full load is "
          "solved again in increments, to the same equilibrium as fixed increments") {
  // The 864-tet cantilever, neo-Hookean and 100 times softer (E = 1e3 Pa: under its own
  // weight it stretches to several times its length): from rest, Newton at the full load does
  // not converge within 50 steps; from half of it, it does.
  std::shared_ptr<const Mesh<3>> mesh;
  SimulationSpec<3> spec = soft_cantilever(mesh);
  spec.static_iterations = 50;
  spec.newton_tolerance = 1e-10;
  spec.material.model = ElasticModel::NeoHookean;
  spec.material.youngs = 1e3;
  auto solve = [&](int load_steps) {
    SimulationSpec<3> s = spec;
    s.load_steps = load_steps;
    Simulation<3> sim(mesh, s);
    sim.step();
    return StaticSolve<3>{sim.last_solve(), sim.x()};
  };
  const StaticSolve<3> once = solve(1), automatic = solve(0), four = solve(4);
  MESSAGE("full load: converged ", once.status.converged, " after ", once.status.iterations,
          " steps; automatic: ", automatic.status.load_steps, " increments, ",
          automatic.status.iterations, " steps (", automatic.status.discarded_iterations,
          " discarded); 4 increments: ", four.status.iterations, " steps");
  CHECK_FALSE(once.status.converged);
  REQUIRE(automatic.status.converged);
  REQUIRE(four.status.converged);
  CHECK(automatic.status.load_steps > 1);
  CHECK(automatic.status.discarded_iterations >= 50); // the failed try at the full load
  CHECK(four.status.load_steps == 4);
  CHECK(four.status.discarded_iterations == 0);
  const double size = (mesh->upper() - mesh->lower()).norm();
  CHECK((automatic.x - four.x).cwiseAbs().maxCoeff() <= 1e-7 * size);
  // The loads are restored after stepping: a second static step, from the equilibrium and
  // under the same loads, is at equilibrium at once (it does not step them again).
  {
    SimulationSpec<3> s = spec;
    s.load_steps = 4;
    Simulation<3> sim(mesh, s);
    sim.step();
    sim.step();
    CHECK(sim.last_solve().converged);
    CHECK(sim.last_solve().iterations <= 1);
    CHECK(sim.last_solve().load_steps == 1);
    CHECK((sim.x() - four.x).cwiseAbs().maxCoeff() <= 1e-7 * size);
  }
  // A stepped solve that does not converge (one Newton step an increment) still ends at the
  // full load: the loads and gravity are the scene's again, and the residual reported is the
  // full load's (the same as an unstepped solve from that state measures).
  {
    SimulationSpec<3> s = spec;
    s.load_steps = 4;
    s.static_iterations = 1;
    Simulation<3> sim(mesh, s);
    sim.step();
    CHECK_FALSE(sim.last_solve().converged);
    CHECK(sim.last_solve().load_steps == 4);
    CHECK(sim.spec().gravity == spec.gravity);
    SimulationSpec<3> again = spec;
    again.load_steps = 1;
    again.static_iterations = 0; // only measure the residual at the given state
    Simulation<3> check(mesh, again);
    check.set_state(sim.x(), sim.v());
    check.step();
    CHECK(check.last_solve().residual == doctest::Approx(sim.last_solve().residual).epsilon(1e-9));
  }
  // The automatic tries together stay within 4 x static_iterations Newton steps, and where
  // none converges the closest one at the full load counts: never farther than the full load
  // at once.
  {
    SimulationSpec<3> s = spec;
    s.static_iterations = 3;
    Simulation<3> sim(mesh, s);
    sim.step();
    CHECK_FALSE(sim.last_solve().converged);
    CHECK(sim.last_solve().iterations + sim.last_solve().discarded_iterations <= 12);
    CHECK(sim.spec().gravity == spec.gravity);
    s.load_steps = 1;
    Simulation<3> plain(mesh, s);
    plain.step();
    CHECK(sim.last_solve().residual <= plain.last_solve().residual);
    // The reported residual is the state's: measured again from it, the same.
    SimulationSpec<3> again = spec;
    again.load_steps = 1;
    again.static_iterations = 0;
    Simulation<3> check(mesh, again);
    check.set_state(sim.x(), sim.v());
    check.step();
    CHECK(check.last_solve().residual == doctest::Approx(sim.last_solve().residual).epsilon(1e-9));
  }
  // Without loads or gravity there is nothing to step: the spline-curled bar solves at once.
  std::shared_ptr<const Mesh<2>> bar;
  SimulationSpec<2> curl = curling_bar(bar);
  curl.load_steps = 4;
  Simulation<2> sim(bar, curl);
  sim.step();
  CHECK(sim.last_solve().converged);
  CHECK(sim.last_solve().load_steps == 1);
}

namespace {

/// The free bar of the conservation tests, its curved spline at alpha 0.8 and no damping
/// (eta = 0, no Rayleigh), co-rotational: its axial and bending modes start to ring at t = 0.
/// Newton to 1e-11 per step, so that the integrator's error is what the tests see.
template <int D> SimulationSpec<D> ringing_bar(Integrator integrator, double dt) {
  SimulationSpec<D> spec = free_spec<D>(Transfer::Consistent, integrator);
  spec.splines[0].eta = 0;
  spec.dt = dt;
  spec.newton_iterations = 20;
  spec.newton_tolerance = 1e-11;
  spec.refactor = SimulationSpec<D>::Refactor::Always;
  spec.energy_limit = -1;
  return spec;
}

template <int D> test::Points<D> run_to(Integrator integrator, double dt, double T) {
  Simulation<D> sim(free_bar<D>(), ringing_bar<D>(integrator, dt));
  const int n = int(std::lround(T / dt));
  for (int k = 0; k < n; ++k) sim.step();
  return sim.x();
}

} // namespace

TEST_CASE_TEMPLATE("BDF2 converges at second order in dt, implicit Euler at most at first", T, D2,
                   D3) {
  constexpr int D = T::value;
  // Positions at T = 0.1 s (half a period of the bar's axial mode, c / 2L = 5 Hz) against a
  // BDF2 reference at dt = 1/32 ms; the observed order from successive halvings of dt.
  const double Tend = 0.1;
  const test::Points<D> ref = run_to<D>(Integrator::BDF2, 1e-3 / 32, Tend);
  double bdf_err = 0;
  for (Integrator integrator : {Integrator::BDF2, Integrator::ImplicitEuler}) {
    std::vector<double> err;
    for (double dt : {4e-3, 2e-3, 1e-3, 0.5e-3})
      err.push_back((run_to<D>(integrator, dt, Tend) - ref).cwiseAbs().maxCoeff());
    std::ostringstream os;
    for (size_t k = 0; k + 1 < err.size(); ++k) os << " " << std::log2(err[k] / err[k + 1]);
    MESSAGE(D, "D ", std::string(name(integrator)),
            ": max position error at dt = 4, 2, 1, 0.5 ms: ", err[0], " ", err[1], " ", err[2], " ",
            err[3], "; orders", os.str());
    // (Implicit Euler's observed order is at most one: at these dt its error is not yet in the
    // asymptotic range, 0.8 in 2D and 0.5 in 3D.)
    const double order = std::log2(err[2] / err[3]);
    if (integrator == Integrator::BDF2)
      CHECK((order >= 1.8 && order <= 2.3));
    else
      CHECK(order <= 1.2);
    if (integrator == Integrator::BDF2)
      bdf_err = err[3];
    else
      CHECK(err[3] >= 5 * bdf_err); // at 0.5 ms BDF2 is 12x more accurate (2D and 3D)
  }
}

TEST_CASE_TEMPLATE("an undamped free bar over 10^4 steps: BDF2 loses at most 0.6 of the "
                   "energy implicit Euler loses and neither exceeds its first step's energy",
                   T, D2, D3) {
  constexpr int D = T::value;
  // dt = 1 ms, 10 s: 50 periods of the axial mode. Total energy (kinetic + elastic + spline)
  // relative to the first step's. The spline's sudden pull also rings the mesh's stiff modes,
  // which both integrators damp (they are L-stable): implicit Euler loses about half of the
  // energy in the first second, BDF2 3 % (2D) and 2 % (3D). BDF2 keeps losing afterwards, at a
  // slower rate: the co-rotational body passes energy from its smooth modes to stiff ones.
  // (Measured with Newton to 1e-11 too: the same numbers to 2 %, so it is not the solve.)
#if defined(__SANITIZE_ADDRESS__)
  // 2 x 10^4 steps in 3D take over 6 minutes under AddressSanitizer (9 s in Release): the
  // Release suite checks 3D, the ASan build 2D.
  if (D == 3) return;
#endif
  double kept[2] = {0, 0}, late[2] = {0, 0}, highest[2] = {0, 0};
  int i = 0;
  for (Integrator integrator : {Integrator::BDF2, Integrator::ImplicitEuler}) {
    SimulationSpec<D> spec = ringing_bar<D>(integrator, 1e-3);
    spec.newton_iterations = 4;
    spec.newton_tolerance = 1e-9;
    spec.refactor = SimulationSpec<D>::Refactor::Adaptive;
    Simulation<D> sim(free_bar<D>(), spec);
    sim.step();
    const double E0 = total_energy(sim);
    double E1 = 0;
    for (int k = 1; k < 10000; ++k) {
      sim.step();
      highest[i] = std::max(highest[i], total_energy(sim) / E0);
      if (k == 999) E1 = total_energy(sim);
    }
    kept[i] = total_energy(sim) / E0;
    late[i] = 1 - total_energy(sim) / E1;
    MESSAGE(D, "D ", std::string(name(integrator)), ": energy kept after 10^4 steps ", kept[i],
            " (after 1 s ", E1 / E0, "; lost from 1 s to 10 s ", late[i], "), highest ",
            highest[i]);
    ++i;
  }
  CHECK(highest[0] <= 1 + 1e-6);
  CHECK(highest[1] <= 1 + 1e-6);
  CHECK(1 - kept[0] <= 0.6 * (1 - kept[1]));
}

TEST_CASE("BDF2 refuses bones, and restarts with a backward-Euler step after set_state") {
  const auto mesh = free_bar<2>();
  SimulationSpec<2> spec = ringing_bar<2>(Integrator::BDF2, 1e-3);
  spec.bones.push_back({});
  CHECK_THROWS_WITH(Simulation<2>(mesh, spec),
                    "the bdf2 integrator does not support bones yet: use implicit-euler");
  // The first step of BDF2 is implicit Euler's, exactly; so is the first after set_state.
  Simulation<2> bdf(mesh, ringing_bar<2>(Integrator::BDF2, 1e-3));
  Simulation<2> ie(mesh, ringing_bar<2>(Integrator::ImplicitEuler, 1e-3));
  bdf.step(), ie.step();
  CHECK((bdf.x() - ie.x()).cwiseAbs().maxCoeff() == 0.0);
  bdf.step(), ie.step(); // from the same state: a BDF2 step differs from implicit Euler's
  CHECK((bdf.x() - ie.x()).cwiseAbs().maxCoeff() > 1e-9);
  bdf.set_state(ie.x(), ie.v());
  bdf.step(), ie.step();
  CHECK((bdf.x() - ie.x()).cwiseAbs().maxCoeff() == 0.0);
}

TEST_CASE_TEMPLATE("a column loaded beyond its Euler load buckles: the static solve falls back to "
                   "the projected Hessian where the true one is indefinite",
                   T, D2, D3) {
  constexpr int D = T::value;
  // Fixed at x = 0, free at x = 1, 0.1 m square section (2D: 0.1 m thick), E = 1e5 Pa:
  // P_cr = pi^2 E I / (4 L^2) = 2.06 N. An axial 10 N (about 5 P_cr) with a 1 % side load: the
  // straight compressed column is unstable, so the true Hessian is indefinite on the way, and
  // the buckled equilibrium (the tip far to the side) is what the solve must find.
  const auto mesh = D == 2 ? test::bar<D>(1, 0.1, 0.1, 40, 4) : test::bar<D>(1, 0.1, 0.1, 20, 2);
  SimulationSpec<D> spec;
  spec.material.youngs = 1e5;
  spec.material.thickness = 0.1;
  spec.integrator = Integrator::Static;
  spec.static_iterations = 200;
  spec.loads = test::Points<D>::Zero(D, mesh->n_vertices());
  std::vector<int> tip;
  for (int v = 0; v < mesh->n_vertices(); ++v) {
    if (mesh->rest()(0, v) == 0.0) spec.pinned.push_back(v);
    if (mesh->rest()(0, v) == 1.0) tip.push_back(v);
  }
  for (int v : tip)
    spec.loads(0, v) = -10.0 / double(tip.size()), spec.loads(1, v) = 0.1 / double(tip.size());
  Simulation<D> sim(mesh, spec);
  sim.step();
  const auto& st = sim.last_solve();
  double side = 0;
  for (int v : tip) side += (sim.x()(1, v) - mesh->rest()(1, v)) / double(tip.size());
  MESSAGE(D, "D column at 5 P_cr: ", st.iterations, " Newton steps, ", st.projected,
          " with the projected Hessian; tip moved sideways by ", side, " m");
  CHECK(st.converged);
  CHECK(st.projected >= 1);
  CHECK(st.projected < st.iterations); // the true Hessian again near the buckled equilibrium
  CHECK(side > 0.3);
}
