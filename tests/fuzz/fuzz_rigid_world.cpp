// Fuzz target: the Box2D coupling (src2d/rigid_world.cpp). The bytes choose up to four rigid
// bodies (shape, position, angle, sizes, corners, density, velocity, friction, restitution) and
// an arena, with doubles taken raw from the input so that NaN, infinities and extreme values
// come up; every world is refused with a one-line actspline::Error or steps a small soft bar
// among its bodies without reaching a Box2D assertion (which would abort the process).
#include "core/simulation.hpp"
#include "src2d/generators.hpp"
#include "src2d/rigid_world.hpp"
#include "tests/fuzz/fuzz_support.hpp"

#include <fuzzer/FuzzedDataProvider.h>

namespace {

using namespace actspline;
using src2d::RigidBodySpec;
using src2d::RigidWorldSpec;
using Vec2 = Eigen::Vector2d;

// Half of the values scaled into ranges that straddle the limits (1e-4 .. 1e5 m), half raw.
double value(FuzzedDataProvider& in) {
  if (in.ConsumeBool()) return in.ConsumeFloatingPoint<double>();
  const double mag = std::pow(10.0, in.ConsumeFloatingPointInRange(-4.0, 5.0));
  return in.ConsumeBool() ? -mag : mag;
}

} // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const auto mesh = [] {
    const src2d::TriMesh m = src2d::rectangle(0.4, 0.08, 4, 1);
    return std::make_shared<const Mesh<2>>(m.X, m.T);
  }();
  FuzzedDataProvider in(data, size);
  RigidWorldSpec ws;
  const int nb = in.ConsumeIntegralInRange(0, 4);
  for (int k = 0; k < nb; ++k) {
    RigidBodySpec b;
    b.shape = RigidBodySpec::Shape(in.ConsumeIntegralInRange(0, 3));
    b.dynamic = in.ConsumeBool();
    b.position = Vec2(value(in), value(in));
    b.angle = value(in);
    b.size = Vec2(value(in), value(in));
    b.radius = value(in);
    const int nv = in.ConsumeIntegralInRange(0, 10);
    for (int i = 0; i < nv; ++i) b.vertices.emplace_back(value(in), value(in));
    b.density = value(in);
    b.velocity = Vec2(value(in), value(in));
    b.angular_velocity = value(in);
    b.friction = value(in);
    b.restitution = in.ConsumeFloatingPointInRange(-0.5, 1.5);
    b.ground_friction = in.ConsumeBool() ? value(in) : 0.0;
    b.linear_damping = in.ConsumeBool() ? value(in) : 0.0;
    b.angular_damping = in.ConsumeBool() ? value(in) : 0.0;
    ws.bodies.push_back(b);
  }
  if (in.ConsumeBool()) {
    ws.arena.enabled = true;
    ws.arena.lower = Vec2(value(in), value(in));
    ws.arena.upper = Vec2(value(in), value(in));
    ws.arena.thickness = value(in);
  }
  std::shared_ptr<src2d::RigidWorld> world;
  try {
    world = std::make_shared<src2d::RigidWorld>(*mesh, ws);
  } catch (const std::runtime_error& e) {
    fuzz::check_message(e);
    return 0;
  }
  SimulationSpec<2> spec;
  spec.material.youngs = 2e5, spec.material.density = 1000, spec.material.thickness = 0.05;
  spec.integrator = in.ConsumeBool() ? Integrator::ImplicitEuler : Integrator::SymplecticEuler;
  spec.dt = 1e-3;
  spec.energy_limit = -1;
  try {
    Simulation<2> sim(mesh, spec);
    sim.add_force_field(world);
    for (int s = 0; s < 3; ++s) sim.step();
  } catch (const std::runtime_error& e) {
    fuzz::check_message(e); // a body flung into the bar may blow it up: diagnosed, not a crash
  }
  return 0;
}
