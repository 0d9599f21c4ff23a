// Rigid bones on joints inside a soft body (core/skeleton.hpp): the bones' mass and inertia are
// those of their volume, the kinematics P are the derivative of the joints' motion and P^T its
// adjoint, bones stay rigid and joints hold while the tissue moves them, a free-floating body
// keeps its momentum, joint limits hold, and passive motion under gravity loses energy.
#include "core/simulation.hpp"
#include "support.hpp"

#include <doctest/doctest.h>

#include <Eigen/Geometry>

#include <cmath>

using namespace actspline;
using test::D2;
using test::D3;
using test::rigid_fit;
using test::rigidity_error;

namespace {

constexpr double kPi = 3.14159265358979323846;

template <int D> using Points = typename Simplex<D>::Points;
template <int D> using Vec = typename Simplex<D>::Vec;
template <int D> using Mat = typename Simplex<D>::Mat;

// A limb: the bar [0, 1] x [-0.05, 0.05]^(D-1), 40 cells along, 4 across, with two bones in its
// core (|y|, |z| < 0.025): the upper one for x in [0.05, 0.4], the lower one in [0.55, 0.95].
constexpr double kHalf = 0.025;
template <int D> std::shared_ptr<const Mesh<D>> limb_mesh() {
  return test::bar<D>(1.0, 0.1, 0.1, 40, 4);
}

template <int D>
std::vector<int> elements_in(const Mesh<D>& mesh, double x0, double x1, double half = kHalf) {
  std::vector<int> out;
  const auto& T = mesh.elements();
  for (int e = 0; e < mesh.n_elements(); ++e) {
    Vec<D> c = Vec<D>::Zero();
    for (int k = 0; k <= D; ++k) c += mesh.rest().col(T(k, e));
    c /= D + 1;
    bool in = c[0] > x0 && c[0] < x1;
    for (int d = 1; d < D; ++d) in = in && std::abs(c[d]) < half;
    if (in) out.push_back(e);
  }
  return out;
}

enum class Root { Pinned, Free };

// Upper bone on a ball joint at x = 0.02 (2D: a hinge), lower bone on a hinge about z at
// x = 0.475. Pinned: the face x = 0 is held. Free: nothing is held and the upper bone hangs
// from a free joint.
template <int D> std::vector<BoneSpec<D>> limb_bones(const Mesh<D>& mesh, Root root) {
  using Type = typename JointSpec<D>::Type;
  BoneSpec<D> upper, lower;
  upper.name = "upper";
  upper.elements = elements_in<D>(mesh, 0.05, 0.4);
  upper.joint.type = root == Root::Free ? Type::Free : (D == 2 ? Type::Hinge : Type::Ball);
  upper.joint.pivot = 0.02 * Vec<D>::Unit(0);
  lower.name = "lower";
  lower.elements = elements_in<D>(mesh, 0.55, 0.95);
  lower.parent = 0;
  lower.joint.type = Type::Hinge;
  lower.joint.pivot = 0.475 * Vec<D>::Unit(0);
  if constexpr (D == 3) lower.joint.axis = Vec<D>::Unit(2);
  return {upper, lower};
}

template <int D> SimulationSpec<D> limb_spec(const Mesh<D>& mesh, Root root) {
  SimulationSpec<D> spec;
  spec.material.youngs = 1e5;
  spec.material.rayleigh_stiffness = 0.002;
  spec.integrator = Integrator::ImplicitEuler;
  spec.dt = 1.0 / 60;
  spec.bones = limb_bones<D>(mesh, root);
  if (root == Root::Pinned)
    for (int j = 0; j < mesh.n_vertices(); ++j)
      if (mesh.rest()(0, j) < 1e-9) spec.pinned.push_back(j);
  return spec;
}

// A spline in the tissue along the limb's side at y = side * 0.035, from x = 0.2 to 0.8.
template <int D> SplineSpec<D> side_spline(double side, double alpha) {
  SplineSpec<D> s;
  s.name = side > 0 ? "flexor" : "extensor";
  Vec<D> a = Vec<D>::Zero(), b = Vec<D>::Zero();
  a[0] = 0.2, b[0] = 0.8, a[1] = b[1] = side * 0.035;
  s.points = test::segment_points<D>(a, b, 24);
  s.bind.scheme = Transfer::Consistent;
  s.bind.radius = 1.5;
  s.bind.radius_in_edges = true;
  s.kappa = 2000;
  s.activation.alpha = Eigen::VectorXd::Constant(1, alpha);
  return s;
}

template <int D> double potential(const Simulation<D>& sim) {
  // Gravitational potential -m g . x of the lumped vertex masses and of the bones' volumes.
  double V = -(sim.spec().gravity.transpose() * sim.x() * sim.masses())(0);
  if (const auto* sk = sim.skeleton())
    for (int b = 0; b < sk->n_bones(); ++b)
      V -= sk->mass(b) * sim.spec().gravity.dot(sk->centre_of_mass(b));
  return V;
}

} // namespace

TEST_CASE_TEMPLATE("a bone has the mass and inertia of its volume", T, D2, D3) {
  constexpr int D = T::value;
  const auto mesh = limb_mesh<D>();
  const Elasticity<D> el(*mesh, Material{});
  auto bones = limb_bones<D>(*mesh, Root::Pinned);
  bones[0].density = 1900;
  const Skeleton<D> sk(*mesh, el.weights(), bones);
  // The upper bone is the box [0.05, 0.4] x [-0.025, 0.025]^(D-1) (x the 2D thickness 0.1),
  // tiled exactly by its elements: its moments are the box's.
  const double a = 0.35, b = 2 * kHalf, depth = D == 2 ? 0.1 : 2 * kHalf;
  const double m = 1900 * a * b * depth;
  CHECK(sk.mass(0) == doctest::Approx(m).epsilon(1e-12));
  const Vec<D> c = sk.centre_of_mass(0);
  CHECK(c[0] == doctest::Approx(0.225).epsilon(1e-12));
  CHECK(std::abs(c[1]) < 1e-14);
  const auto I = sk.inertia(0);
  if constexpr (D == 2) {
    CHECK(I(0, 0) == doctest::Approx(m * (a * a + b * b) / 12).epsilon(1e-12));
  } else {
    CHECK(I(0, 0) == doctest::Approx(m * (b * b + depth * depth) / 12).epsilon(1e-12));
    CHECK(I(1, 1) == doctest::Approx(m * (a * a + depth * depth) / 12).epsilon(1e-12));
    CHECK(I(2, 2) == doctest::Approx(m * (a * a + b * b) / 12).epsilon(1e-12));
    CHECK(std::abs(I(0, 1)) < 1e-14 * I(0, 0));
  }
  // mass_product(t, t) = int rho |v|^2 dV for a twist's velocity field, against the exact
  // degree-2 quadrature on every element of the bone (an independent integration).
  typename Skeleton<D>::Twist t{Vec<D>::Zero(), Skeleton<D>::Ang::Zero()};
  t.lin.setLinSpaced(0.3, -0.7);
  t.ang.setLinSpaced(1.1, 0.4);
  double quad = 0;
  const auto& Te = mesh->elements();
  for (int e : bones[0].elements) {
    // Points b_i = (1 - (D+1) beta) x_i + beta sum_j x_j, weights 1/(D+1): exact for quadratics.
    const double beta = D == 2 ? 1.0 / 6 : 0.1381966011250105;
    const double alpha = D == 2 ? 2.0 / 3 : 0.5854101966249685;
    Vec<D> sum = Vec<D>::Zero();
    for (int k = 0; k <= D; ++k) sum += mesh->rest().col(Te(k, e));
    for (int k = 0; k <= D; ++k) {
      const Vec<D> xq =
          alpha * mesh->rest().col(Te(k, e)) + beta * (sum - mesh->rest().col(Te(k, e)));
      const Vec<D> v = t.lin + Skeleton<D>::spin(t.ang, xq);
      quad += 1900 * el.weight(e) / (D + 1) * v.squaredNorm();
    }
  }
  CHECK(sk.mass_product(0, t, t) == doctest::Approx(quad).epsilon(1e-11));
}

TEST_CASE_TEMPLATE(
    "the bone rows of P are the derivative of the joints' motion, P^T is its adjoint", T, D2, D3) {
  constexpr int D = T::value;
  const auto mesh = limb_mesh<D>();
  const Elasticity<D> el(*mesh, Material{});
  Skeleton<D> sk(*mesh, el.weights(), limb_bones<D>(*mesh, Root::Free));
  const std::vector<char> pinned(mesh->n_vertices(), 0);
  const Unknowns<D> u(*mesh, pinned, &sk);
  REQUIRE(u.n_joint() == (D == 2 ? 4 : 7)); // free root + hinge
  // Away from the rest pose.
  Eigen::VectorXd q = Eigen::VectorXd::LinSpaced(u.n_joint(), 0.4, -0.9);
  sk.advance(q, 1.0);
  const auto q0 = sk.state();
  Points<D> x0 = mesh->rest();
  sk.place(x0);
  const Eigen::VectorXd rates = Eigen::VectorXd::LinSpaced(u.n_joint(), -0.3, 0.8);
  Eigen::VectorXd w = Eigen::VectorXd::Zero(u.size());
  w.tail(u.n_joint()) = rates;
  Points<D> v;
  u.prolong(w, x0, v);
  // Central difference of the positions along the rates.
  const double h = 1e-5;
  Points<D> xp = x0, xm = x0;
  sk.advance(rates, h);
  sk.place(xp);
  sk.set_state(q0);
  sk.advance(rates, -h);
  sk.place(xm);
  sk.set_state(q0);
  const Points<D> fd = (xp - xm) / (2 * h);
  double err = 0, scale = 0;
  for (int j = 0; j < mesh->n_vertices(); ++j)
    if (u.bone(j) >= 0) {
      err = std::max(err, (fd.col(j) - v.col(j)).norm());
      scale = std::max(scale, v.col(j).norm());
    }
  CHECK(scale > 0.1);
  CHECK(err < 1e-8 * scale);
  // <P w, F> = <w, P^T F> for any force field F.
  const Points<D> F = test::random_field<D>(mesh->n_vertices(), 7, 1.0);
  Eigen::VectorXd w2 = Eigen::VectorXd::LinSpaced(u.size(), -1.0, 2.0), r;
  u.prolong(w2, x0, v);
  u.restrict(F, x0, r);
  CHECK((v.array() * F.array()).sum() == doctest::Approx(w2.dot(r)).epsilon(1e-12));
}

TEST_CASE_TEMPLATE("bones stay rigid and joints hold while the tissue swings them under gravity", T,
                   D2, D3) {
  constexpr int D = T::value;
  const auto mesh = limb_mesh<D>();
  auto spec = limb_spec<D>(*mesh, Root::Pinned);
  spec.gravity = -9.81 * Vec<D>::Unit(1);
  // One linearised Newton step at dt = 1/60 s gains up to 0.14 J (of 40 J of kinetic energy)
  // in the fastest part of the swing, with or without bones: the linearisation of large
  // rotations. A second Newton iterate (a converged backward Euler step) removes the gain.
  spec.newton_iterations = 2;
  Simulation<D> sim(mesh, spec);
  const auto& sk = *sim.skeleton();
  double E_prev = sim.total_energy() + potential(sim);
  const double E0 = E_prev;
  double energy_gain = 0, rigid = 0, drift = 0;
  for (int i = 0; i < 120; ++i) {
    sim.step();
    for (int b = 0; b < 2; ++b)
      rigid = std::max(rigid, rigidity_error(*mesh, sim.x(), sk.vertices(b)));
    // The hinge's pivot seen from each bone: the rest pivot through a rigid fit of that bone's
    // vertices.
    const Vec<D> pivot = sk.spec(1).joint.pivot;
    const auto [Ru, tu] = rigid_fit(*mesh, sim.x(), sk.vertices(0));
    const auto [Rl, tl] = rigid_fit(*mesh, sim.x(), sk.vertices(1));
    drift = std::max(drift, (Ru * pivot + tu - (Rl * pivot + tl)).norm());
    const double E = sim.total_energy() + potential(sim);
    energy_gain = std::max(energy_gain, E - E_prev);
    E_prev = E;
  }
  INFO("energy at rest " << E0 << " J, after 2 s " << E_prev << " J");
  CHECK(sim.max_displacement() > 0.05); // it swung down
  CHECK(rigid < 1e-10);                 // relative change of pairwise distances
  CHECK(drift < 1e-10);                 // [m]
  // Backward Euler with damping: total energy (potential included) never grows.
  CHECK(energy_gain <= 1e-9 * std::abs(E0 - E_prev));
  CHECK(E_prev < E0);
}

TEST_CASE_TEMPLATE("a free-floating limb with an active spline keeps its linear momentum", T, D2,
                   D3) {
  constexpr int D = T::value;
  const auto mesh = limb_mesh<D>();
  auto spec = limb_spec<D>(*mesh, Root::Free);
  spec.splines.push_back(side_spline<D>(1.0, 0.7));
  Simulation<D> sim(mesh, spec);
  double vmax = 0, pmax = 0;
  const double m = sim.masses().sum() + sim.skeleton()->mass(0) + sim.skeleton()->mass(1);
  for (int i = 0; i < 60; ++i) {
    sim.step();
    vmax = std::max(vmax, sim.v().colwise().norm().maxCoeff());
    pmax = std::max(pmax, sim.linear_momentum().norm());
  }
  INFO("largest speed " << vmax << " m/s, largest |p| " << pmax << " N s");
  CHECK(vmax > 0.01);             // the spline moved it
  CHECK(pmax < 1e-10 * m * vmax); // round-off over 60 steps of forces up to 1e3 N
  // The hinge flexed towards the contracting side (+y: positive about z).
  CHECK(sim.skeleton()->angle(1) > 0.05);
}

TEST_CASE_TEMPLATE("a spline's pull moves a bone only through the tissue, both ways", T, D2, D3) {
  constexpr int D = T::value;
  const auto mesh = limb_mesh<D>();
  for (double side : {1.0, -1.0}) {
    auto spec = limb_spec<D>(*mesh, Root::Pinned);
    spec.bones[1].joint.min_angle = -kPi;
    spec.splines.push_back(side_spline<D>(side, 0.8));
    Simulation<D> sim(mesh, spec);
    for (int i = 0; i < 60; ++i) sim.step();
    INFO("side " << side << ": hinge angle " << sim.skeleton()->angle(1));
    CHECK(side * sim.skeleton()->angle(1) > 0.05);
  }
}

TEST_CASE_TEMPLATE("hinge limits hold against a strong contraction", T, D2, D3) {
  constexpr int D = T::value;
  const auto mesh = limb_mesh<D>();
  auto spec = limb_spec<D>(*mesh, Root::Pinned);
  spec.bones[1].joint.min_angle = -0.1;
  spec.bones[1].joint.max_angle = 0.3;
  auto s = side_spline<D>(1.0, 0.5); // free, the hinge would bend to 1.6 rad
  s.kappa = 3000;
  spec.splines.push_back(s);
  Simulation<D> sim(mesh, spec);
  double worst = -1;
  for (int i = 0; i < 120; ++i) {
    sim.step();
    worst = std::max(worst, sim.skeleton()->angle(1));
  }
  INFO("largest hinge angle " << worst);
  CHECK(worst > 0.29); // it reached the stop
  CHECK(worst < 0.3 + 1e-3);
}

TEST_CASE("a 3D ball joint's cone limit holds under gravity") {
  const auto mesh = limb_mesh<3>();
  auto spec = limb_spec<3>(*mesh, Root::Pinned);
  spec.gravity = Vec<3>(0, -9.81, 0);
  spec.material.youngs = 2e4; // soft shoulder: gravity alone would swing the limb far down
  auto& j = spec.bones[0].joint;
  j.cone_angle = 0.2;
  j.cone_axis = Vec<3>::Unit(0);
  j.bone_axis = Vec<3>::Unit(0);
  Simulation<3> sim(mesh, spec);
  double worst = 0;
  for (int i = 0; i < 120; ++i) {
    sim.step();
    worst = std::max(worst, sim.skeleton()->cone_angle_now(0));
  }
  INFO("largest cone angle " << worst);
  CHECK(worst > 0.19);
  CHECK(worst < 0.2 + 2e-3);
}

TEST_CASE_TEMPLATE("the static equilibrium with bones is where a damped run comes to rest", T, D2,
                   D3) {
  constexpr int D = T::value;
  const auto mesh = limb_mesh<D>();
  auto spec = limb_spec<D>(*mesh, Root::Pinned);
  spec.bones[1].joint.min_angle = -kPi;
  spec.gravity = -0.981 * Vec<D>::Unit(1);
  spec.splines.push_back(side_spline<D>(1.0, 0.9));
  auto st = spec;
  st.integrator = Integrator::Static;
  st.static_iterations = 400; // the warped stiffness converges slowly (linearly) here
  Simulation<D> stat(mesh, st);
  stat.step();
  REQUIRE(stat.last_solve().converged);
  spec.material.rayleigh_mass = 5;
  spec.dt = 0.05;
  Simulation<D> dyn(mesh, spec);
  for (int i = 0; i < 300; ++i) dyn.step();
  INFO("static " << stat.skeleton()->angle(1) << " rad after " << stat.last_solve().iterations
                 << " Newton steps, dynamic " << dyn.skeleton()->angle(1) << " rad");
  CHECK(dyn.kinetic_energy() < 1e-8);
  CHECK(std::abs(stat.skeleton()->angle(1)) > 0.1);
  CHECK(std::abs(stat.skeleton()->angle(1) - dyn.skeleton()->angle(1)) < 1e-4);
  CHECK((stat.x() - dyn.x()).cwiseAbs().maxCoeff() < 1e-4);
}
