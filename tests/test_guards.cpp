// The numerical guards (issue 5.4): NaN or Inf, a diverging state, or energy growth beyond a
// bound stops the run with a one-line diagnostic naming the step, the stage and the worst element
// and segment, and the last good state is kept. Through the core and through `actspline run`.
#include <doctest/doctest.h>

#include "app/scene_io.hpp"
#include "core/simulation.hpp"
#include "tests/support.hpp"

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>
#include <sys/wait.h>
#include <vector>

using namespace actspline;
using json = nlohmann::json;

namespace {

using P2 = test::Points<2>;

/// The bar of lesson 01 (1 x 0.1, thickness 0.1, E = 1e5) at nx x ny cells with a centreline
/// spline (consistent transfer, r = 0.03 m) at a constant alpha.
struct Bar {
  std::shared_ptr<const Mesh<2>> mesh;
  SimulationSpec<2> spec;
  Bar(int nx = 20, int ny = 2, double kappa = 1000, double alpha = 0.8) {
    mesh = test::bar<2>(1, 0.1, 0.1, nx, ny);
    spec.material.youngs = 1e5;
    spec.material.thickness = 0.1;
    SplineSpec<2> s;
    s.name = "centre";
    s.points = test::segment_points<2>(test::Vec<2>::Zero(), test::ex<2>(), 2 * nx);
    s.bind.scheme = Transfer::Consistent;
    s.bind.radius = 0.03;
    s.bind.radius_in_edges = false;
    s.kappa = kappa;
    s.activation.alpha = Eigen::VectorXd::Constant(1, alpha);
    spec.splines.push_back(s);
  }
};

double total_energy(const Simulation<2>& s) {
  return s.kinetic_energy() + s.elastic_energy() + s.spline_energy();
}

/// The first integer after `word` in `text` (-1 if none).
long number_after(const std::string& text, const std::string& word) {
  const std::smatch m = [&] {
    std::smatch r;
    std::regex_search(text, r, std::regex(word + " (-?[0-9]+)"));
    return r;
  }();
  return m.empty() ? -1 : std::stol(m[1].str());
}

/// Negative mass damping: f_j = +gamma m_j v_j pumps energy into every motion (no Jacobian).
struct Pump : ForceField<2> {
  Eigen::VectorXd m;
  double gamma;
  Pump(Eigen::VectorXd masses, double g) : m(std::move(masses)), gamma(g) {}
  const char* name() const override { return "pump"; }
  void add_forces(const Points& x, const Points& v, Points& F) const override {
    (void)x;
    F += gamma * v * m.asDiagonal();
  }
};

std::string temp_dir(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() /
                   ("actspline_" + name + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir.string();
}

std::string slurp(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

} // namespace

TEST_CASE("an explicit run far above the stable dt stops with a one-line diagnostic and keeps "
          "the last good state") {
  Bar b;
  b.spec.integrator = Integrator::SymplecticEuler;
  b.spec.dt = 1e-2; // dt_crit of this mesh is about 2e-3 s
  Simulation<2> sim(b.mesh, b.spec);
  // The state after every step: the last good state is the one of the last passed check.
  std::vector<P2> xs{sim.x()}, vs{sim.v()};
  std::string what;
  for (int k = 0; k < 10000 && what.empty(); ++k) try {
      sim.step();
      xs.push_back(sim.x()), vs.push_back(sim.v());
    } catch (const NumericalError& e) {
      what = e.what();
    }
  REQUIRE(!what.empty());
  CAPTURE(what);
  CHECK(what.find('\n') == std::string::npos);
  const long step = number_after(what, "step");
  const long element = number_after(what, "element");
  const long segment = number_after(what, "segment");
  CHECK(step > 0);
  CHECK(element >= 0);
  CHECK(element < b.mesh->n_elements());
  CHECK(segment >= 0);
  CHECK(segment < long(sim.splines()[0].coef.l0.size()));
  CHECK(what.find("centre segment") != std::string::npos); // the spline is named
  const bool energy = what.find("stage guard") != std::string::npos;
  const bool integrate = what.find("stage integrate") != std::string::npos;
  CHECK(energy != integrate); // exactly one stage is named
  // The kept state: the one before the failing step (integrate: check() passes every step) or
  // the one of the last energy check (guard: every guard_every steps).
  const long kept = sim.steps();
  if (integrate) CHECK(kept == step - 1);
  if (energy) {
    CHECK(kept % b.spec.guard_every == 0);
    CHECK(kept < step);
  }
  REQUIRE(kept < long(xs.size()));
  CHECK(sim.x() == xs[size_t(kept)]);
  CHECK(sim.v() == vs[size_t(kept)]);
  CHECK(sim.x().allFinite());
  CHECK(sim.v().allFinite());
  CHECK(sim.time() == doctest::Approx(kept * b.spec.dt));
  CHECK(what.find("(try a smaller dt or the implicit integrator)") != std::string::npos);
  MESSAGE("explicit at dt = 1e-2: ", what);
}

TEST_CASE("a passive body at rest never trips the automatic energy guard") {
  // The fuzzer's reproducer (issue 13, item 8): no splines, no loads, the body at rest. Its
  // energy is round-off (1.9e-30 J at step 10); the bound used to be 1e-300 J.
  for (const Integrator integrator : {Integrator::SymplecticEuler, Integrator::ImplicitEuler})
    for (const ElasticModel model : {ElasticModel::Linear, ElasticModel::Corotational}) {
      Bar b;
      b.spec.splines.clear();
      b.spec.integrator = integrator;
      b.spec.material.model = model;
      b.spec.dt = integrator == Integrator::SymplecticEuler ? 1e-4 : 1e-3;
      P2 x0 = b.mesh->rest();
      x0 += 1e-12 * P2::Random(2, x0.cols()); // round-off-sized disturbances
      Simulation<2> sim(b.mesh, b.spec);
      sim.set_state(x0, P2::Zero(2, x0.cols()));
      CHECK_NOTHROW(for (int k = 0; k < 200; ++k) sim.step());
      CHECK(sim.timing().guard_checks >= 20);
    }
}

TEST_CASE("a non-finite step names step, stage, element and segment, and keeps the state") {
  Bar b;
  b.spec.integrator = Integrator::SymplecticEuler;
  b.spec.dt = 1e-4;
  Simulation<2> sim(b.mesh, b.spec);
  for (int k = 0; k < 5; ++k) sim.step();
  // Collapse the body onto a point: every segment has zero length, e = 0 / 0.
  const P2 x = P2::Zero(2, b.mesh->n_vertices()), v = sim.v();
  sim.set_state(x, v);
  std::string what;
  try {
    sim.step();
  } catch (const NumericalError& e) {
    what = e.what();
  }
  CAPTURE(what);
  REQUIRE(!what.empty());
  CHECK(what.find('\n') == std::string::npos);
  CHECK(number_after(what, "step") == 6);
  CHECK(what.find("stage integrate") != std::string::npos);
  CHECK(what.find("non-finite") != std::string::npos);
  CHECK(number_after(what, "element") >= 0);
  CHECK(number_after(what, "segment") >= 0);
  CHECK(sim.steps() == 5);
  CHECK(sim.x() == x);
  CHECK(sim.v() == v);
}

TEST_CASE("the energy guard fires on real energy growth before the divergence guard, at the "
          "documented automatic bound") {
  // A cantilever (pinned at x = 0) with a contracting spline, small loads and gravity, started
  // stretched by 1 % (set_state), integrated by implicit Euler (stable at this dt) while a force
  // field pumps energy into every motion: the energy grows by e^(2 gamma t), about 1.5 x per
  // guard check, and nothing diverges for a long time.
  Bar b(20, 2, 1000, 0.8);
  b.spec.integrator = Integrator::ImplicitEuler;
  b.spec.material.model = ElasticModel::Linear;
  b.spec.dt = 1e-3;
  for (int v = 0; v < b.mesh->n_vertices(); ++v)
    if (b.mesh->rest()(0, v) == 0.0) b.spec.pinned.push_back(v);
  b.spec.loads = P2::Zero(2, b.mesh->n_vertices());
  for (int v = 0; v < b.mesh->n_vertices(); ++v)
    if (b.mesh->rest()(0, v) == 1.0) b.spec.loads(1, v) = 0.01;
  b.spec.gravity = Eigen::Vector2d(0, -0.05);
  REQUIRE(b.spec.energy_limit == 0); // automatic
  Simulation<2> sim(b.mesh, b.spec);
  P2 x0 = b.mesh->rest();
  x0.row(0) *= 1.01;
  sim.set_state(x0, P2::Zero(2, x0.cols()));
  sim.add_force_field(std::make_shared<Pump>(sim.elasticity().masses(), 20.0));

  // The bound of SimulationSpec::energy_limit, from its definition: 1000 x (initial energy +
  // sum k_i/2 ((1 - alpha_i) l0_i)^2 + sum_j |load_j + m_j g| x body size), the initial energy
  // being that of the state given by set_state (kinetic + elastic + spline).
  const Elasticity<2> el(*b.mesh, b.spec.material);
  const double E_initial = [&] {
    double E = el.energy(x0);
    // Spline energy at x0 from the spline points p = B x0 (rows of B sum to 1).
    P2 p;
    sim.splines()[0].binding.B.apply(x0, p);
    const auto& c = sim.splines()[0].coef;
    for (Eigen::Index i = 0; i < c.l0.size(); ++i) {
      const double l = (p.col(i + 1) - p.col(i)).norm();
      E += 0.5 * c.k[i] * std::pow(l - 0.8 * c.l0[i], 2);
    }
    return E;
  }();
  CHECK(E_initial == doctest::Approx(total_energy(sim)).epsilon(1e-12));
  const auto& c = sim.splines()[0].coef;
  const double capacity = 0.5 * (c.k.array() * (0.2 * c.l0.array()).square()).sum();
  CHECK(capacity == doctest::Approx(0.5 * 1000 * 0.04 * 1.0)); // kappa / 2 (1 - alpha)^2 L
  const double size = (b.mesh->upper() - b.mesh->lower()).norm();
  double work = 0;
  for (int v = 0; v < b.mesh->n_vertices(); ++v)
    work += (b.spec.loads.col(v) + el.masses()[v] * b.spec.gravity).norm() * size;
  // ... plus the floor: the elastic energy at a uniform strain of 1e-3, E 1e-6 V / 2.
  const double volume = el.masses().sum() / b.spec.material.density;
  const double bound = 1000 * (E_initial + capacity + work) + 0.5 * 1e5 * 1e-6 * volume;

  std::vector<double> checked_energy; // total energy at every guard check that passed
  std::vector<P2> checked_x;
  std::string what;
  for (int k = 0; k < 20000 && what.empty(); ++k) try {
      sim.step();
      if (sim.steps() % b.spec.guard_every == 0)
        checked_energy.push_back(total_energy(sim)), checked_x.push_back(sim.x());
    } catch (const NumericalError& e) {
      what = e.what();
    }
  CAPTURE(what);
  REQUIRE(!what.empty());
  CHECK(what.find('\n') == std::string::npos);
  CHECK(what.find("stage guard") != std::string::npos);
  CHECK(what.find("energy") != std::string::npos);
  CHECK(what.find("non-finite") == std::string::npos);
  CHECK(what.find("diverging") == std::string::npos);
  // Advice for the integrator in use (implicit Euler here).
  CHECK(what.find("more Newton iterations per step: integrator/newton_iterations") !=
        std::string::npos);
  CHECK(what.find("the implicit integrator") == std::string::npos);
  CHECK(number_after(what, "element") >= 0);
  CHECK(number_after(what, "segment") >= 0);
  // It took real growth: many checks passed, the energy rose steadily up to the bound.
  REQUIRE(checked_energy.size() > 5);
  CHECK(checked_energy.back() > 100 * E_initial);
  CHECK(checked_energy.back() <= bound);
  CHECK(checked_energy.back() > bound / 3); // the guard fired at the first check above it
  // The bound in the message is the one computed here.
  std::smatch m;
  REQUIRE(std::regex_search(what, m, std::regex("the bound ([-+.eE0-9]+) J")));
  CHECK(std::stod(m[1].str()) == doctest::Approx(bound).epsilon(1e-5));
  // The state kept is that of the last passed check, finite and nowhere near divergence.
  CHECK(sim.steps() == long(checked_x.size()) * b.spec.guard_every);
  CHECK(sim.x() == checked_x.back());
  CHECK(sim.x().allFinite());
  CHECK(sim.max_displacement() < 100 * size); // the divergence guard never fired
  MESSAGE("pumped cantilever: ", what);
}

TEST_CASE("an explicit energy limit is used as given, and a negative one switches the guard off") {
  Bar b;
  b.spec.integrator = Integrator::ImplicitEuler;
  b.spec.dt = 1e-3;
  b.spec.energy_limit = 1e-3; // the spline alone stores 0.5 * 1000 * 0.04 = 20 J at rest
  {
    Simulation<2> sim(b.mesh, b.spec);
    std::string what;
    try {
      for (int k = 0; k < 10; ++k) sim.step();
    } catch (const NumericalError& e) {
      what = e.what();
    }
    CAPTURE(what);
    CHECK(number_after(what, "step") == 10);
    CHECK(what.find("bound 0.001 J") != std::string::npos);
    CHECK(sim.steps() == 0); // the initial state is the last that passed
    CHECK(sim.x() == b.mesh->rest());
  }
  b.spec.energy_limit = -1;
  Simulation<2> sim(b.mesh, b.spec);
  for (int k = 0; k < 50; ++k) CHECK_NOTHROW(sim.step());
  CHECK(sim.timing().guard_checks == 0);
}

TEST_CASE("stable long runs never trip the energy guard") {
  // The lesson bar as the scene file gives it (keyframed contraction, stiffness damping).
  {
    json j = app::read_json(ACTSPLINE_SOURCE_DIR "/lessons/01-contracting-bar/bar.json");
    const std::string file = "bar.json";
    app::resolve(j, file);
    const Scene<2> sc = app::build_scene<2>(j, file);
    Simulation<2> sim = app::make_simulation(sc, file);
    for (int k = 0; k < 3000; ++k) REQUIRE_NOTHROW(sim.step());
    CHECK(sim.timing().guard_checks == 300);
  }
  // A crawling-type activation: a travelling wave, undamped body, implicit Euler.
  {
    Bar b;
    b.spec.integrator = Integrator::ImplicitEuler;
    b.spec.dt = 2e-3;
    auto& a = b.spec.splines[0].activation;
    a.kind = Activation::Kind::Wave;
    a.amplitude = 0.3, a.wavelength = 0.5, a.frequency = 2;
    Simulation<2> sim(b.mesh, b.spec);
    for (int k = 0; k < 3000; ++k) REQUIRE_NOTHROW(sim.step());
    CHECK(sim.timing().guard_checks == 300);
  }
  // Symplectic Euler below its limit, conservative (no damping, constant alpha).
  {
    Bar b(10, 1, 1000, 0.9);
    b.spec.integrator = Integrator::SymplecticEuler;
    b.spec.material.model = ElasticModel::Linear;
    b.spec.dt = 2e-4;
    Simulation<2> sim(b.mesh, b.spec);
    const double E0 = total_energy(sim);
    for (int k = 0; k < 20000; ++k) REQUIRE_NOTHROW(sim.step());
    CHECK(std::abs(total_energy(sim) - E0) < 0.1 * E0);
  }
  // A body released from a squashed state given by set_state (all energy elastic, no spline
  // energy at rest): the bound follows the state given, so the release is no false alarm.
  {
    Bar b(10, 1, 1000, 1.0);
    b.spec.integrator = Integrator::ImplicitEuler;
    b.spec.dt = 1e-3;
    Simulation<2> sim(b.mesh, b.spec);
    P2 x = b.mesh->rest();
    x.row(1) *= -0.5;
    sim.set_state(x, P2::Zero(2, x.cols()));
    for (int k = 0; k < 500; ++k) REQUIRE_NOTHROW(sim.step());
  }
}

TEST_CASE("actspline run: a numerical failure exits with status 3, one line, and complete files") {
  const std::string dir = temp_dir("guards_cli");
  // A tiny scene: lesson 01 without its figure outputs.
  json j = app::read_json(ACTSPLINE_SOURCE_DIR "/lessons/01-contracting-bar/bar.json");
  j.erase("outputs");
  j["duration"] = 5.0;
  const std::string scene = dir + "/bar.json";
  std::ofstream(scene) << j.dump(2);
  const std::string out = dir + "/out", err = dir + "/stderr.txt", log = dir + "/stdout.txt";
  const std::string cmd = std::string("'") + ACTSPLINE_BINARY + "' run '" + scene + "' --out '" +
                          out +
                          "' --set /integrator/type=symplectic-euler --set /integrator/dt=0.01 >'" +
                          log + "' 2>'" + err + "'";
  const int status = std::system(cmd.c_str());
  REQUIRE(WIFEXITED(status));
  CHECK(WEXITSTATUS(status) == 3);
  const std::string e = slurp(err);
  CAPTURE(e);
  REQUIRE(!e.empty());
  CHECK(e.back() == '\n');
  CHECK(e.find('\n') == e.size() - 1); // one line
  CHECK(number_after(e, "step") > 0);
  CHECK(e.find("stage ") != std::string::npos);
  CHECK(number_after(e, "element") >= 0);
  CHECK(number_after(e, "segment") >= 0);
  // Both files are complete JSON (written atomically: no temporary file left behind).
  json report, state;
  REQUIRE_NOTHROW(report = json::parse(slurp(out + "/report.json")));
  REQUIRE_NOTHROW(state = json::parse(slurp(out + "/state.json")));
  CHECK(report["status"] == "failed");
  CHECK(report["error"].get<std::string>().find("stage ") != std::string::npos);
  CHECK(e.find(report["error"].get<std::string>()) != std::string::npos);
  CHECK(state["steps"] == report["steps"]);
  CHECK(state["steps"].get<long>() < 500);
  const auto& pos = state["positions"];
  REQUIRE(pos.size() == report["vertices"].get<size_t>());
  bool finite = true;
  for (const auto& p : pos)
    for (const auto& c : p) finite = finite && c.is_number() && std::isfinite(c.get<double>());
  CHECK(finite);
  for (const auto& f : std::filesystem::directory_iterator(out))
    CHECK(f.path().filename().string().find(".tmp") == std::string::npos);
  std::filesystem::remove_all(dir);
}
