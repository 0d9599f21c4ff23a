// The Box2D rigid world as a force field (src2d/rigid_world.hpp): momentum exchange between a
// deformable body and a prop, penetration against a static wall, the frozen contact model's
// Jacobians, the shape tests' gaps and normals, ground friction of props, that scenes without
// rigid bodies build no Box2D world, and clear errors for bad specs.
#include <doctest/doctest.h>

#include "core/simulation.hpp"
#include "src2d/generators.hpp"
#include "src2d/rigid_world.hpp"
#include "tests/support.hpp"

#include <Eigen/Eigenvalues>

#include <cmath>
#include <functional>
#include <limits>
#include <memory>
#include <random>
#include <set>
#include <string>

using namespace actspline;
using src2d::RigidBodySpec;
using src2d::RigidWorld;
using src2d::RigidWorldSpec;
using Vec2 = Eigen::Vector2d;

namespace {

// Box2D stores positions and velocities in single precision.
constexpr double kFloatEps = std::numeric_limits<float>::epsilon();

std::shared_ptr<const Mesh<2>> rect_mesh(double length, double height, int nx, int ny,
                                         Vec2 offset = Vec2::Zero()) {
  src2d::TriMesh m = src2d::rectangle(length, height, nx, ny);
  m.X.colwise() += offset;
  return std::make_shared<const Mesh<2>>(m.X, m.T);
}

/// The soft material of a 1 m snake (E = 2e5 Pa, 1000 kg/m^3, 5 cm thick).
Material snake_material() {
  Material m;
  m.youngs = 2e5;
  m.poisson = 0.3;
  m.density = 1000;
  m.thickness = 0.05;
  return m;
}

RigidBodySpec box(const std::string& name, Vec2 centre, Vec2 size, bool dynamic, double angle = 0) {
  RigidBodySpec b;
  b.name = name;
  b.shape = RigidBodySpec::Shape::Box;
  b.dynamic = dynamic;
  b.position = centre;
  b.size = size;
  b.angle = angle;
  b.density = 100;
  return b;
}

/// A soft bar (0.4 x 0.08 m, 1.6 kg) moving at 0.5 m/s along +x into a free 0.1 m box (1 kg)
/// placed off its axis, so the box is pushed and turned. No walls, no ground friction.
struct Collision {
  std::shared_ptr<const Mesh<2>> mesh = rect_mesh(0.4, 0.08, 20, 4);
  std::shared_ptr<RigidWorld> world;
  std::unique_ptr<Simulation<2>> sim;
  Collision(Integrator integrator, double dt, int newton = 1) {
    RigidWorldSpec ws;
    ws.bodies.push_back(box("crate", Vec2(0.4 + 0.02 + 0.05, 0.025), Vec2(0.1, 0.1), true));
    world = std::make_shared<RigidWorld>(*mesh, ws);
    SimulationSpec<2> spec;
    spec.material = snake_material();
    spec.integrator = integrator;
    spec.dt = dt;
    spec.newton_iterations = newton;
    spec.newton_tolerance = 0; // all of them
    sim = std::make_unique<Simulation<2>>(mesh, spec);
    test::Points<2> v = test::Points<2>::Zero(2, mesh->n_vertices());
    v.row(0).setConstant(0.5);
    sim->set_state(mesh->rest(), v);
    sim->add_force_field(world);
  }
  Vec2 momentum() const { return sim->linear_momentum() + world->linear_momentum(); }
  double angular() const { return sim->angular_momentum()[0] + world->angular_momentum(); }
};

struct Drift {
  double linear = 0, angular = 0;
  long steps = 0;
};

/// Runs `seconds` and returns the largest deviation of total linear (and angular) momentum
/// from the initial value seen at any step.
Drift run_collision(Collision& c, double seconds) {
  const Vec2 p0 = c.momentum();
  const double L0 = c.angular();
  Drift d;
  d.steps = long(std::lround(seconds / c.sim->spec().dt));
  for (long k = 0; k < d.steps; ++k) {
    c.sim->step();
    d.linear = std::max(d.linear, (c.momentum() - p0).norm());
    d.angular = std::max(d.angular, std::abs(c.angular() - L0));
  }
  return d;
}

std::string message_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "(no error)";
}

} // namespace

TEST_CASE("implicit Euler: a soft bar pushing a free box conserves total linear momentum") {
  // One Newton step per time step (the end_step contract's linearised force), and three: the
  // frozen contact model is linear within a step, so the reaction is exact for any number.
  for (const int newton : {1, 3}) {
    CAPTURE(newton);
    Collision c(Integrator::ImplicitEuler, 1e-3, newton);
    const Vec2 p0 = c.momentum();
    const Drift d = run_collision(c, 0.4);
    // Contacts happened and carried momentum: the box now moves forward at a good fraction of the
    // bar's initial speed.
    CHECK(c.world->contact_steps() >= 20);
    CHECK(c.world->linear_momentum().x() > 0.2 * p0.x());
    // Mesh momentum is exact in double; the bodies' momentum is Box2D's float velocity: each step
    // may round it by about one float epsilon, so N steps drift at most ~N eps |p|.
    const double tol = 2 * double(d.steps) * kFloatEps * p0.norm();
    MESSAGE("implicit, " << newton << " Newton: max |p(t) - p(0)| = " << d.linear << " kg m/s over "
                         << d.steps << " steps, |p0| = " << p0.norm() << ", tolerance " << tol
                         << "; contact steps " << c.world->contact_steps() << ", max penetration "
                         << c.world->max_penetration());
    CHECK(d.linear <= tol);
  }
}

TEST_CASE("rest outlines stay where the bodies started while the pushed box moves (stage a)") {
  Collision c(Integrator::ImplicitEuler, 1e-3, 1);
  const auto before = c.world->outlines();
  run_collision(c, 0.4);
  const auto now = c.world->outlines(), rest = c.world->rest_outlines();
  REQUIRE(rest.size() == before.size());
  REQUIRE(now.size() == before.size());
  double moved = 0, rest_moved = 0;
  for (size_t i = 0; i < before.size(); ++i) {
    REQUIRE(rest[i].points.cols() == before[i].points.cols());
    if (before[i].points.cols() == 0) continue;
    moved = std::max(moved, (now[i].points - before[i].points).cwiseAbs().maxCoeff());
    rest_moved = std::max(rest_moved, (rest[i].points - before[i].points).cwiseAbs().maxCoeff());
  }
  CHECK(moved > 1e-3); // the box was pushed
  CHECK(rest_moved == 0.0);
}

TEST_CASE("symplectic Euler: a soft bar pushing a free box conserves linear and angular momentum") {
  Collision c(Integrator::SymplecticEuler, 2e-4);
  const Vec2 p0 = c.momentum();
  const Drift d = run_collision(c, 0.4);
  CHECK(c.world->contact_steps() >= 100);
  CHECK(c.world->linear_momentum().x() > 0.2 * p0.x());
  CHECK(std::abs(c.world->body(0).angular_velocity) > 0); // the off-axis push turned the box
  const double tol = 2 * double(d.steps) * kFloatEps * p0.norm();
  MESSAGE("symplectic: max |p(t) - p(0)| = "
          << d.linear << " kg m/s over " << d.steps << " steps, tolerance " << tol
          << "; max |L(t) - L(0)| = " << d.angular << " kg m^2/s; contact steps "
          << c.world->contact_steps() << ", max penetration " << c.world->max_penetration());
  CHECK(d.linear <= tol);
  // Explicit steps: the reaction acts at the vertex's start position, on the same line as the
  // vertex's force, so angular momentum about the origin is conserved too (lever ~0.5 m).
  const double tol_L = tol * 0.5;
  CHECK(d.angular <= tol_L);
}

TEST_CASE("a body pushed against a static wall by a constant load stays out of it to F/k_c") {
  // A 0.2 x 0.06 m bar (0.6 kg) at rest with its right face on the face x = 0.2 of a static wall,
  // pushed along +x by a body force of F = 20 N in total.
  const auto mesh = rect_mesh(0.2, 0.06, 10, 3);
  RigidWorldSpec ws;
  ws.bodies.push_back(box("wall", Vec2(0.25, 0), Vec2(0.1, 0.4), false));
  const double kc = ws.contact.stiffness, F = 20;
  auto world = std::make_shared<RigidWorld>(*mesh, ws);
  SimulationSpec<2> spec;
  spec.material = snake_material();
  spec.material.rayleigh_mass = 10; // settle to the static equilibrium
  spec.dt = 1e-3;
  Simulation<2> probe_sim(mesh, spec);
  const Eigen::VectorXd& m = probe_sim.elasticity().masses();
  spec.loads.setZero(2, mesh->n_vertices());
  spec.loads.row(0) = (F / m.sum()) * m.transpose();
  Simulation<2> sim(mesh, spec);
  sim.add_force_field(world);
  double max_x = 0;
  for (int k = 0; k < 2000; ++k) {
    sim.step();
    max_x = std::max(max_x, sim.x().row(0).maxCoeff());
  }
  // Each of the 4 vertices on the face carries about F/4 at equilibrium, and a load applied at
  // once overshoots the static value by at most a factor 2: F/(2 k_c). F/k_c bounds it with room.
  MESSAGE("wall: max penetration " << world->max_penetration() << " m, F/k_c = " << F / kc
                                   << " m, max x " << max_x);
  CHECK(world->max_penetration() > 0);
  CHECK(world->max_penetration() <= F / kc);
  CHECK(max_x <= 0.2 + F / kc); // nothing passed through
  // Equilibrium: the contacts carry the whole load.
  double fx = 0;
  for (const auto& c : world->contacts()) fx += c.force.x();
  CHECK(world->contact_count() >= 2);
  CHECK(fx == doctest::Approx(-F).epsilon(0.02));
  // The wall is static.
  CHECK((world->body(0).position - Vec2(0.25, 0)).norm() <= 1e-9);
}

TEST_CASE("frozen contact model: K and C are -df/dx and -df/dv, symmetric positive semi-definite") {
  const auto mesh = rect_mesh(0.2, 0.06, 10, 3);
  RigidWorldSpec ws;
  // A tilted box over the right end, a circle on the bottom side, an edge across the top side.
  ws.bodies.push_back(box("box", Vec2(0.22, 0.0), Vec2(0.06, 0.1), false, 0.2));
  RigidBodySpec circle;
  circle.name = "disc";
  circle.shape = RigidBodySpec::Shape::Circle;
  circle.dynamic = true;
  circle.position = Vec2(0.05, -0.05);
  circle.radius = 0.03;
  circle.velocity = Vec2(0.1, 0.2);
  circle.angular_velocity = 3;
  ws.bodies.push_back(circle);
  RigidBodySpec edge;
  edge.name = "fence";
  edge.shape = RigidBodySpec::Shape::Edge;
  edge.vertices = {Vec2(0.08, 0.035), Vec2(0.14, 0.025)};
  edge.radius = 0.01;
  ws.bodies.push_back(edge);
  ws.contact.friction = 0.5;
  ws.contact.damping = 5;
  RigidWorld world(*mesh, ws);
  const Elasticity<2> elastic(*mesh, snake_material());
  const ForceField<2>::StepInfo info{*mesh, elastic, 0.0, 1e-3, true};
  const test::Points<2> x0 = mesh->rest();
  const test::Points<2> v0 = test::random_field<2>(mesh->n_vertices(), 7, 0.3);
  world.begin_step(info, x0, v0);
  // Every kind of shape is touched, and the contacts have damping and friction.
  std::set<int> touched;
  for (const auto& c : world.contacts()) touched.insert(c.body);
  CHECK(touched.size() == 3);
  REQUIRE(world.contact_count() >= 4);

  // Evaluate away from the freezing state: the frozen model is linear there too.
  const test::Points<2> x = x0 + test::random_field<2>(mesh->n_vertices(), 8, 1e-3);
  const test::Points<2> v = v0 + test::random_field<2>(mesh->n_vertices(), 9, 0.1);
  const int nv = mesh->n_vertices();
  auto force_x = [&](const test::Points<2>& X) {
    test::Points<2> F = test::Points<2>::Zero(2, nv);
    world.add_forces(X, v, F);
    return F;
  };
  auto force_v = [&](const test::Points<2>& V) {
    test::Points<2> F = test::Points<2>::Zero(2, nv);
    world.add_forces(x, V, F);
    return F;
  };
  const Eigen::MatrixXd Jx = test::fd_jacobian<2>(force_x, x, 1e-6);
  const Eigen::MatrixXd Jv = test::fd_jacobian<2>(force_v, v, 1e-6);
  std::vector<test::Mat<2>> K(size_t(nv), test::Mat<2>::Zero()), C = K;
  CHECK(world.add_vertex_jacobians(x, v, K, C));
  Eigen::MatrixXd Kfull = Eigen::MatrixXd::Zero(2 * nv, 2 * nv), Cfull = Kfull;
  for (int j = 0; j < nv; ++j) {
    Kfull.block<2, 2>(2 * j, 2 * j) = K[size_t(j)];
    Cfull.block<2, 2>(2 * j, 2 * j) = C[size_t(j)];
    CHECK((K[size_t(j)] - K[size_t(j)].transpose()).norm() == 0);
    CHECK((C[size_t(j)] - C[size_t(j)].transpose()).norm() == 0);
    CHECK(Eigen::SelfAdjointEigenSolver<test::Mat<2>>(K[size_t(j)]).eigenvalues().minCoeff() >=
          -1e-9 * ws.contact.stiffness);
    CHECK(Eigen::SelfAdjointEigenSolver<test::Mat<2>>(C[size_t(j)]).eigenvalues().minCoeff() >=
          -1e-9);
  }
  CHECK(Kfull.norm() > 0);
  CHECK(Cfull.norm() > 0);
  INFO("|K + dF/dx| = " << (Kfull + Jx).norm() << " of |K| = " << Kfull.norm());
  CHECK((Kfull + Jx).norm() <= 1e-6 * Kfull.norm());
  INFO("|C + dF/dv| = " << (Cfull + Jv).norm() << " of |C| = " << Cfull.norm());
  CHECK((Cfull + Jv).norm() <= 1e-6 * Cfull.norm());

  // The contacts report the force of the frozen model at the freezing state.
  test::Points<2> F0 = test::Points<2>::Zero(2, nv);
  world.add_forces(x0, v0, F0);
  test::Points<2> Frep = test::Points<2>::Zero(2, nv);
  for (const auto& c : world.contacts()) Frep.col(c.vertex) += c.force;
  CHECK((F0 - Frep).norm() <= 1e-12 * F0.norm());
}

TEST_CASE("shape tests: gap and normal of a box, a circle and an edge match the geometry") {
  const auto mesh = rect_mesh(0.1, 0.02, 2, 1, Vec2(5, 5)); // far from everything
  RigidWorldSpec ws;
  ws.contact.margin = 0.05;
  const double a = 0.3; // box angle
  const Vec2 bc(1, 0.5);
  ws.bodies.push_back(box("box", bc, Vec2(0.4, 0.2), false, a));
  RigidBodySpec circle;
  circle.name = "disc";
  circle.shape = RigidBodySpec::Shape::Circle;
  circle.position = Vec2(-1, 0);
  circle.radius = 0.15;
  ws.bodies.push_back(circle);
  RigidBodySpec edge;
  edge.name = "fence";
  edge.shape = RigidBodySpec::Shape::Edge;
  edge.vertices = {Vec2(0, -1), Vec2(0.6, -1)};
  edge.radius = 0.02;
  ws.bodies.push_back(edge);
  RigidWorld world(*mesh, ws);

  const Eigen::Rotation2Dd R(a);
  struct Case {
    const char* what;
    Vec2 point;
    int body; // -1: nothing within the margin
    double gap;
    Vec2 normal;
  };
  const double s2 = std::sqrt(2.0);
  const Case cases[] = {
      {"box, outside its +x face", bc + R * Vec2(0.21, 0.03), 0, 0.01, R * Vec2(1, 0)},
      {"box, inside near its +x face", bc + R * Vec2(0.15, -0.02), 0, -0.05, R * Vec2(1, 0)},
      {"box, deep inside near its -y face", bc + R * Vec2(-0.05, -0.07), 0, -0.03, R * Vec2(0, -1)},
      {"box, outside its corner", bc + R * Vec2(0.22, 0.12), 0, 0.02 * s2, R * Vec2(1, 1) / s2},
      {"box, beyond the margin", bc + R * Vec2(0.3, 0), -1, 0, Vec2::Zero()},
      {"circle, outside", Vec2(-1, 0) + 0.17 * Vec2(std::cos(1.0), std::sin(1.0)), 1, 0.02,
       Vec2(std::cos(1.0), std::sin(1.0))},
      {"circle, inside", Vec2(-1, 0) + 0.1 * Vec2(std::cos(2.5), std::sin(2.5)), 1, -0.05,
       Vec2(std::cos(2.5), std::sin(2.5))},
      {"edge, above its middle", Vec2(0.3, -1 + 0.03), 2, 0.01, Vec2(0, 1)},
      {"edge, below it, inside its thickness", Vec2(0.2, -1 - 0.01), 2, -0.01, Vec2(0, -1)},
      {"edge, beyond its end", Vec2(0.6 + 0.03, -1 + 0.04), 2, 0.03, Vec2(0.6, 0.8)},
  };
  // Box2D works in float at 10 units per metre: ~1e-7 m resolution near these coordinates.
  const double tol = 2e-6;
  for (const auto& c : cases) {
    INFO(c.what);
    const auto hits = world.probe(c.point);
    if (c.body < 0) {
      CHECK(hits.empty());
      continue;
    }
    REQUIRE(hits.size() == 1);
    CHECK(hits[0].body == c.body);
    CHECK(std::abs(hits[0].gap - c.gap) <= tol);
    CHECK((hits[0].normal - c.normal).norm() <= 1e-5);
    CHECK((hits[0].point - (c.point - c.gap * c.normal)).norm() <= tol);
  }

  // Views in world coordinates: the box's corners, the circle, the edge.
  const auto b = world.body(0);
  REQUIRE(b.shape.points.size() == 4);
  for (const Vec2& corner : {Vec2(0.2, 0.1), Vec2(-0.2, 0.1), Vec2(-0.2, -0.1), Vec2(0.2, -0.1)}) {
    double best = 1e9;
    for (const auto& p : b.shape.points) best = std::min(best, (p - (bc + R * corner)).norm());
    CHECK(best <= tol);
  }
  CHECK_FALSE(b.dynamic);
  CHECK((world.body(1).shape.centre - Vec2(-1, 0)).norm() <= tol);
  CHECK(world.body(1).shape.radius == doctest::Approx(0.15));
  CHECK(world.body(2).shape.points.size() == 2);
  CHECK(world.body(2).shape.radius == doctest::Approx(0.02));
  CHECK(world.outlines().size() == 3);
}

TEST_CASE("begin_step's contacts are probe()'s at every vertex (its box pre-test drops none)") {
  // begin_step tests each vertex's box against every fixture's tight box before the narrow
  // phase, where probe() asks Box2D's tree: the contacts (gap < 0) must be the same, vertex by
  // vertex. 4000 points scattered over a tilted box, a circle, an edge and an arena's walls,
  // half of them within a margin of some surface.
  const auto mesh = rect_mesh(1, 1, 79, 24); // 2000 vertices, placed below
  RigidWorldSpec ws;
  ws.contact.margin = 0.05;
  ws.bodies.push_back(box("box", Vec2(0.3, 0.2), Vec2(0.4, 0.2), false, 0.3));
  RigidBodySpec circle;
  circle.name = "disc";
  circle.shape = RigidBodySpec::Shape::Circle;
  circle.position = Vec2(-0.5, -0.3);
  circle.radius = 0.15;
  circle.dynamic = true;
  ws.bodies.push_back(circle);
  RigidBodySpec edge;
  edge.name = "fence";
  edge.shape = RigidBodySpec::Shape::Edge;
  edge.vertices = {Vec2(-0.6, 0.5), Vec2(0.2, 0.7)};
  edge.radius = 0.02;
  ws.bodies.push_back(edge);
  ws.arena.enabled = true;
  ws.arena.lower = Vec2(-1, -1);
  ws.arena.upper = Vec2(1, 1);
  ws.arena.thickness = 0.1;
  for (int j = 0; j < mesh->n_vertices(); ++j) ws.vertices.push_back(j);
  RigidWorld world(*mesh, ws);
  const Elasticity<2> elastic(*mesh, snake_material());
  const ForceField<2>::StepInfo info{*mesh, elastic, 0.0, 1e-3, true};
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> coord(-1.1, 1.1), jitter(-0.06, 0.06);
  // Points near the surfaces: the box's corners and faces, the circle, the edge, the walls.
  const Vec2 anchors[] = {Vec2(0.3, 0.2),    Vec2(0.5, 0.26), Vec2(0.1, 0.14), Vec2(-0.5, -0.15),
                          Vec2(-0.35, -0.3), Vec2(-0.2, 0.6), Vec2(0.2, 0.7),  Vec2(-1, 0.3),
                          Vec2(0.4, 1),      Vec2(1, -0.7)};
  test::Points<2> x(2, mesh->n_vertices());
  for (int j = 0; j < mesh->n_vertices(); ++j)
    x.col(j) = j % 2 ? Vec2(coord(rng), coord(rng))
                     : Vec2(anchors[size_t(j / 2) % 10] + Vec2(jitter(rng), jitter(rng)));
  const test::Points<2> v = test::Points<2>::Zero(2, mesh->n_vertices());
  world.begin_step(info, x, v);
  std::vector<std::pair<int, int>> expected, found; // (vertex, body)
  std::vector<double> expected_gap, found_gap;
  for (int j = 0; j < mesh->n_vertices(); ++j)
    for (const auto& c : world.probe(x.col(j)))
      if (c.gap < 0) expected.emplace_back(j, c.body), expected_gap.push_back(c.gap);
  for (const auto& c : world.contacts())
    found.emplace_back(c.vertex, c.body), found_gap.push_back(c.gap);
  MESSAGE(expected.size(), " contacts at ", mesh->n_vertices(), " points");
  CHECK(expected.size() >= 200);
  CHECK(found == expected);
  CHECK(found_gap == expected_gap);
}

TEST_CASE("a scene without rigid bodies creates no Box2D world, one with them exactly one") {
  const auto mesh = rect_mesh(0.2, 0.04, 4, 2);
  SimulationSpec<2> spec;
  spec.material = snake_material();
  const long before = src2d::box2d_worlds_created();
  {
    Simulation<2> sim(mesh, spec);
    for (int k = 0; k < 5; ++k) sim.step();
  }
  CHECK(src2d::box2d_worlds_created() == before);
  {
    // An empty rigid world is allowed and free: no b2World either.
    auto empty = std::make_shared<RigidWorld>(*mesh, RigidWorldSpec{});
    CHECK_FALSE(empty->has_world());
    Simulation<2> sim(mesh, spec);
    sim.add_force_field(empty);
    for (int k = 0; k < 5; ++k) sim.step();
    CHECK(empty->contact_count() == 0);
  }
  CHECK(src2d::box2d_worlds_created() == before);
  {
    RigidWorldSpec ws;
    ws.bodies.push_back(box("crate", Vec2(1, 1), Vec2(0.1, 0.1), true));
    auto world = std::make_shared<RigidWorld>(*mesh, ws);
    CHECK(world->has_world());
    Simulation<2> sim(mesh, spec);
    sim.add_force_field(world);
    for (int k = 0; k < 5; ++k) sim.step();
  }
  CHECK(src2d::box2d_worlds_created() == before + 1);
}

TEST_CASE("ground friction of a prop: Coulomb deceleration mu g and spin-down of a disc") {
  // A disc sliding and spinning on the ground, far from the body: v(t) = v0 - mu g t and, for a
  // uniform disc, the friction torque (2/3) R mu m g gives omega(t) = w0 - 4 mu g t / (3 R).
  const auto mesh = rect_mesh(0.1, 0.02, 2, 1, Vec2(-5, -5));
  RigidWorldSpec ws;
  RigidBodySpec d;
  d.name = "puck";
  d.shape = RigidBodySpec::Shape::Circle;
  d.dynamic = true;
  d.radius = 0.1;
  d.velocity = Vec2(1, 0);
  d.angular_velocity = 20;
  d.ground_friction = 0.5;
  ws.bodies.push_back(d);
  auto world = std::make_shared<RigidWorld>(*mesh, ws);
  SimulationSpec<2> spec;
  spec.material = snake_material();
  spec.dt = 1e-3;
  spec.energy_limit = -1; // the body rests: its energy is round-off, not a guard's business
  Simulation<2> sim(mesh, spec);
  sim.add_force_field(world);
  const double g = ws.gravity, mu = d.ground_friction, t = 0.1;
  for (int k = 0; k < 100; ++k) sim.step();
  const auto b = world->body(0);
  CHECK(b.velocity.x() == doctest::Approx(1 - mu * g * t).epsilon(0.01));
  CHECK(b.angular_velocity == doctest::Approx(20 - 4 * mu * g * t / (3 * d.radius)).epsilon(0.01));
  for (int k = 0; k < 400; ++k) sim.step(); // past both stopping times (0.204 s and 0.122 s)
  CHECK(world->body(0).velocity.norm() <= 1e-6);
  CHECK(std::abs(world->body(0).angular_velocity) <= 1e-5);
  CHECK(world->body(0).position.x() == doctest::Approx(1.0 / (2 * mu * g)).epsilon(0.01));
}

TEST_CASE("an arena: four static walls whose inner faces are the arena's sides") {
  const auto mesh = rect_mesh(0.2, 0.04, 4, 2);
  RigidWorldSpec ws;
  ws.arena.enabled = true;
  ws.arena.lower = Vec2(-1, -0.5);
  ws.arena.upper = Vec2(2, 0.5);
  ws.arena.thickness = 0.1;
  ws.contact.margin = 0.02;
  RigidWorld world(*mesh, ws);
  REQUIRE(world.n_bodies() == 4);
  // Just inside each side, the probe finds that side's wall at the right gap.
  const struct {
    Vec2 p, n;
    int body;
  } sides[] = {{Vec2(-0.99, 0), Vec2(1, 0), 0},
               {Vec2(1.99, 0), Vec2(-1, 0), 1},
               {Vec2(0.5, -0.49), Vec2(0, 1), 2},
               {Vec2(0.5, 0.49), Vec2(0, -1), 3}};
  for (const auto& s : sides) {
    const auto hits = world.probe(s.p);
    REQUIRE(hits.size() == 1);
    CHECK(hits[0].body == s.body);
    CHECK(hits[0].gap == doctest::Approx(0.01).epsilon(1e-3));
    CHECK((hits[0].normal - s.n).norm() <= 1e-5);
    CHECK_FALSE(world.body(s.body).dynamic);
  }
}

TEST_CASE("bad rigid-world specs: one-line errors naming the body and the field") {
  const auto mesh = rect_mesh(0.2, 0.04, 4, 2);
  auto error = [&](RigidBodySpec b) {
    RigidWorldSpec ws;
    ws.bodies.push_back(box("fine", Vec2(1, 1), Vec2(0.1, 0.1), false));
    ws.bodies.push_back(std::move(b));
    return message_of([&] { RigidWorld w(*mesh, ws); });
  };
  auto has = [](const std::string& msg, const std::string& part) {
    INFO(msg);
    CHECK(msg.find(part) != std::string::npos);
    CHECK(msg.find('\n') == std::string::npos);
  };
  RigidBodySpec b = box("crate", Vec2(0, 0), Vec2(-0.1, 0.1), true);
  has(error(b), "rigid body 1 (\"crate\", box): size");
  b = box("crate", Vec2(0, 0), Vec2(0.1, 0.1), true);
  b.density = 0;
  has(error(b), "rigid body 1 (\"crate\", box): density");
  b.density = 100;
  b.ground_friction = -1;
  has(error(b), "ground_friction");
  RigidBodySpec c;
  c.name = "ball";
  c.shape = RigidBodySpec::Shape::Circle;
  c.radius = 0;
  has(error(c), "rigid body 1 (\"ball\", circle): radius");
  RigidBodySpec p;
  p.name = "dart";
  p.shape = RigidBodySpec::Shape::Polygon;
  p.vertices = {Vec2(0, 0), Vec2(1, 0), Vec2(0.2, 0.2), Vec2(0, 1)}; // not convex
  has(error(p), "rigid body 1 (\"dart\", polygon): vertices");
  p.vertices = {Vec2(0, 0), Vec2(1, 0)};
  has(error(p), "3 to 8");
  RigidBodySpec e;
  e.name = "fence";
  e.shape = RigidBodySpec::Shape::Edge;
  e.vertices = {Vec2(0, 0), Vec2(1, 0)};
  e.dynamic = true;
  has(error(e), "rigid body 1 (\"fence\", edge): dynamic");
  RigidWorldSpec ws;
  ws.contact.stiffness = 0;
  has(message_of([&] { RigidWorld w(*mesh, ws); }), "contact.stiffness");
  ws = RigidWorldSpec{};
  ws.arena.enabled = true;
  ws.arena.thickness = -1;
  has(message_of([&] { RigidWorld w(*mesh, ws); }), "arena.thickness");
  // A valid convex polygon in clockwise order is accepted.
  p.vertices = {Vec2(0, 0), Vec2(0, 0.1), Vec2(0.1, 0.1), Vec2(0.1, 0)};
  has(error(p), "(no error)");
}

namespace {

/// A bar at rest and a 1 kg box (0.1 m, 100 kg/m^2) thrown at its right end at 1 m/s.
struct Throw {
  std::shared_ptr<const Mesh<2>> mesh = rect_mesh(0.4, 0.08, 20, 4);
  std::shared_ptr<RigidWorld> world;
  std::unique_ptr<Simulation<2>> sim;
  explicit Throw(double energy_limit) {
    RigidWorldSpec ws;
    RigidBodySpec b = box("crate", Vec2(0.4 + 0.01 + 0.05, 0.0), Vec2(0.1, 0.1), true);
    b.velocity = Vec2(-1.0, 0.0);
    ws.bodies.push_back(b);
    world = std::make_shared<RigidWorld>(*mesh, ws);
    SimulationSpec<2> spec;
    spec.material = snake_material();
    spec.dt = 1e-3;
    spec.energy_limit = energy_limit;
    sim = std::make_unique<Simulation<2>>(mesh, spec);
    sim->add_force_field(world);
  }
};

} // namespace

TEST_CASE("energy guard with a rigid world: a thrown prop's energy counts, and none is created") {
  // The bar starts at rest with no splines, so all the energy there is comes in with the box:
  // the automatic bound (1000 x the initial energy) must include the box's kinetic energy, or
  // the first contact would count as energy from nowhere. And the coupled system (body, box,
  // contact springs) only loses energy: damped contact, implicit Euler.
  Throw t(0.0);
  const double E0 = t.sim->total_energy();
  CHECK(E0 == doctest::Approx(0.5).epsilon(1e-6)); // 1/2 m v^2 of the box: the bar is at rest
  double E_max = 0, body_max = 0;
  for (int k = 0; k < 300; ++k) {
    REQUIRE_NOTHROW(t.sim->step());
    E_max = std::max(E_max, t.sim->total_energy());
    body_max = std::max(body_max, t.sim->kinetic_energy() + t.sim->elastic_energy());
  }
  MESSAGE("thrown box: E0 = " << E0 << " J, largest total energy " << E_max
                              << " J, largest energy of the bar " << body_max << " J, "
                              << t.world->contact_steps() << " contact steps");
  CHECK(t.world->contact_steps() > 10);
  CHECK(body_max > 0.01 * E0); // the box did hand energy to the bar
  CHECK(E_max <= E0 * (1 + 1e-3));
  CHECK(t.sim->timing().guard_checks == 30);
}

TEST_CASE("energy guard with a rigid world: a failed check rolls the Box2D bodies back too") {
  // A bound below the box's own energy fails at the first check (step 10): the run stops with
  // the guard's diagnostic, and the whole state, mesh and box, is the last checked one (t = 0).
  Throw t(0.25);
  const auto start = t.world->body(0);
  const std::string what = message_of([&] {
    for (int k = 0; k < 20; ++k) t.sim->step();
  });
  CHECK(what.find("step 10 (t = 0.01 s): stage guard: energy") == 0);
  CHECK(t.sim->steps() == 0);
  CHECK(t.sim->time() == 0);
  CHECK(t.sim->x() == t.mesh->rest());
  const auto now = t.world->body(0);
  CHECK((now.position - start.position).norm() == 0);
  CHECK(now.angle == start.angle);
  CHECK((now.velocity - start.velocity).norm() == 0);
  CHECK(start.velocity.x() == doctest::Approx(-1.0));
}

TEST_CASE("fuzzed rigid worlds: every input is refused with an Error or steps without an "
          "assertion") {
  // A libFuzzer-style driver of the rigid world (issue 13, item 1b): random shapes, sizes and
  // positions log-uniform over ranges that straddle the limits (1e-4 .. 1e5 m), densities,
  // velocities, arenas, with non-finite values mixed in; each world either fails validation with
  // actspline::Error or runs 20 steps of a soft bar among its bodies. A Box2D assertion would abort
  // this process. The seed is fixed: the same 2000 worlds every run.
  std::mt19937 rng(20261215);
  std::uniform_real_distribution<double> u(0, 1);
  auto logu = [&](double lo, double hi) { return lo * std::pow(hi / lo, u(rng)); };
  auto value = [&](double lo, double hi) {
    const double r = u(rng);
    if (r < 0.02) return std::numeric_limits<double>::quiet_NaN();
    if (r < 0.04) return std::numeric_limits<double>::infinity();
    return (u(rng) < 0.5 ? -1 : 1) * logu(lo, hi);
  };
  const auto mesh = rect_mesh(0.4, 0.08, 8, 2);
  int refused = 0, stepped = 0;
  for (int trial = 0; trial < 2000; ++trial) {
    RigidWorldSpec ws;
    const int nb = int(u(rng) * 4);
    for (int k = 0; k < nb; ++k) {
      RigidBodySpec b;
      b.shape = RigidBodySpec::Shape(int(u(rng) * 4));
      b.dynamic = u(rng) < 0.5;
      b.position = Vec2(value(1e-3, 1e4), value(1e-3, 1e4));
      b.angle = value(1e-3, 1e3);
      b.size = Vec2(std::abs(value(1e-4, 1e5)), std::abs(value(1e-4, 1e5)));
      b.radius = std::abs(value(1e-4, 1e5));
      const int nv = b.shape == RigidBodySpec::Shape::Edge ? 2 : 3 + int(u(rng) * 6);
      const double R = logu(1e-4, 1e5);
      for (int i = 0; i < nv; ++i) {
        const double a = 2 * M_PI * (i + 0.3 * u(rng)) / nv;
        b.vertices.emplace_back(R * std::cos(a), R * std::sin(a));
      }
      b.density = logu(1e-3, 1e8);
      b.velocity = Vec2(value(1e-6, 1e6), value(1e-6, 1e6));
      b.friction = u(rng) * 2;
      ws.bodies.push_back(b);
    }
    if (u(rng) < 0.5) {
      ws.arena.enabled = true;
      const double half = logu(0.3, 1e5);
      ws.arena.lower = Vec2(-half, -half);
      ws.arena.upper = Vec2(half, half);
      ws.arena.thickness = std::abs(value(1e-4, 1e5));
    }
    std::shared_ptr<RigidWorld> world;
    try {
      world = std::make_shared<RigidWorld>(*mesh, ws);
    } catch (const actspline::Error&) {
      ++refused;
      continue;
    }
    SimulationSpec<2> spec;
    spec.material = snake_material();
    spec.integrator = Integrator::ImplicitEuler;
    spec.dt = 1e-3;
    spec.energy_limit = -1;
    Simulation<2> sim(mesh, spec);
    sim.add_force_field(world);
    try {
      for (int s = 0; s < 20; ++s) sim.step();
    } catch (const NumericalError&) {
      // a body flung into the bar may blow it up: a diagnosed failure, not a crash
    }
    ++stepped;
  }
  MESSAGE("fuzzed rigid worlds: ", refused, " refused by validation, ", stepped, " stepped");
  CHECK(refused > 200);
  CHECK(stepped > 200);
}

TEST_CASE("the fuzzer's reproducer: an arena wall 1e9 m thick is refused before Box2D sees it") {
  // It used to abort the process in b2_time_of_impact.cpp:56 (float coordinates that far out).
  RigidWorldSpec ws;
  ws.arena.enabled = true;
  ws.arena.lower = Vec2(-2, -2);
  ws.arena.upper = Vec2(2, 2);
  ws.arena.thickness = 1e9;
  RigidBodySpec c;
  c.shape = RigidBodySpec::Shape::Circle;
  c.radius = 0.1;
  c.dynamic = true;
  c.position = Vec2(0, 0.5);
  ws.bodies.push_back(c);
  const auto mesh = rect_mesh(0.4, 0.08, 8, 2);
  try {
    RigidWorld w(*mesh, ws);
    FAIL("no error");
  } catch (const actspline::Error& e) {
    CHECK(std::string(e.what()) ==
          "rigid body 1 (\"wall_left\", box): reaches 1.61803e+09 m from the origin; Box2D's "
          "float coordinates allow at most 1000 m (10000 units at box2d_units_per_metre 10)");
  }
}

TEST_CASE("the fuzz target's reproducers: a finite angle of 1e300 rad, dampings past a float") {
  // tests/fuzz/fuzz_rigid_world found b2Body's assertion b2IsValid(bd->angle): 1e300 rad is a
  // finite double but an infinite float. The angle is wrapped to [-pi, pi] (unchanged where it
  // is already there) and the world steps; dampings that no float holds are refused.
  const auto mesh = rect_mesh(0.4, 0.08, 8, 2);
  RigidWorldSpec ws;
  RigidBodySpec b = box("spun", Vec2(0, 1), Vec2(0.1, 0.1), true, 1e300);
  ws.bodies.push_back(b);
  ws.bodies.push_back(box("turned", Vec2(1, 1), Vec2(0.1, 0.1), false, 0.3));
  const RigidWorld w(*mesh, ws);
  CHECK(std::abs(w.body(0).angle) <= M_PI);
  CHECK(w.body(1).angle == doctest::Approx(0.3).epsilon(kFloatEps));
  b.angle = 0, b.linear_damping = 1e300;
  ws.bodies = {b};
  CHECK_THROWS_WITH_AS(RigidWorld(*mesh, ws),
                       "rigid body 0 (\"spun\", box): linear_damping and angular_damping must be "
                       ">= 0 and <= 1e6 1/s",
                       actspline::Error);
}
