// Suite `stability` (issue 5.3): a stress test of numerical stability.
//
// The body is the bar of lesson 01 (1 m x 0.1 m, thickness 0.1 m, E = 1e5 Pa, so E A = 1e3 N)
// with one spline on its centreline (consistent transfer, r = 0.03 m), activated at once at a
// constant alpha from rest, with zero damping unless a scenario says otherwise. Each run is one
// row of DIR/stability.json:
//   stable  <=>  no NumericalError (the simulation's own guards: non-finite, diverging, energy
//                beyond its auto bound), every sampled energy finite and <= `energy_bound`,
//                and no element inverted (det F <= 0) at the end.
// energy_bound = 2 (E0 + C) with E0 the total energy of the initial state and C the most the
// splines can store, sum k_i/2 ((1 - alpha_min) l0_i)^2 (alpha_min: the smallest alpha the run
// uses). A conservative run (no damping, constant alpha) keeps E = E0 exactly in the continuum;
// the factor 2 leaves room for symplectic Euler's O(h omega) energy oscillation. `drift` is
// (E_end - E0) / E0 for conservative runs (implicit Euler's numerical dissipation shows as a
// negative drift), and max E / energy_bound otherwise.
//
// Scenarios: `map` (dt against kappa / E A on a log-log grid, one map per integrator x material
// x implicit variant; materials linear, co-rotational and neo-hookean; DIR/stability/map_*.png),
// `alpha` (alpha down to 0.05), `poisson` (nu 0.49 in plane strain), `sliver` (rows of cells 500
// times wider than high along the spline), `inversion` (the body mirrored through its centreline
// and squashed to half height by set_state, then released with mass damping), `noisy` (a random
// alpha in [0.05, 1] per segment and step via set_alpha, stiffness damping) and `long` (10^5
// steps).
//
// Implicit variants (the map before and after making the implicit integrator robust):
//   explicit-splines  implicit_splines off: the spline springs are explicit forces
//   local-1           the default: W^T H B replaced by E^T H E, one Newton step
//   exact-1           the exact Jacobian W^T H B, one Newton step
//   robust            exact Jacobian, up to 8 Newton steps with a line search on the residual
//                     (SimulationSpec::newton_line_search)
#include "bench/bench.hpp"

#include "core/simulation.hpp"
#include "render/charts.hpp"
#include "src2d/generators.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>
#include <random>
#include <string>
#include <vector>

using namespace actspline;
using actspline::bench::json;

namespace {

constexpr double kLength = 1.0, kHeight = 0.1, kThickness = 0.1, kYoungs = 1e5;
constexpr double kEA = kYoungs * kHeight * kThickness; // [N]

struct Config {
  std::string scenario = "map";
  Integrator integrator = Integrator::ImplicitEuler;
  ElasticModel model = ElasticModel::Corotational;
  std::string variant = "-"; ///< implicit Euler: explicit-splines | local-1 | exact-1 | robust
  double dt = 1e-3;
  double kappa_rel = 1; ///< kappa / (E A)
  double alpha = 0.5;
  double poisson = 0.3;
  bool plane_strain = false;
  bool sliver = false;
  int nx = 20, ny = 2;
  long steps = 300;
  bool noisy = false;  ///< random alpha in [alpha, 1] per segment and step
  bool invert = false; ///< start mirrored and squashed through the centreline
  double rayleigh_mass = 0, rayleigh_stiffness = 0;
};

std::string material_name(ElasticModel m) {
  return m == ElasticModel::Linear       ? "linear"
         : m == ElasticModel::NeoHookean ? "neo-hookean"
                                         : "corotational";
}

std::shared_ptr<const Mesh<2>> make_mesh(const Config& c) {
  src2d::TriMesh m = src2d::rectangle(kLength, kHeight, c.nx, c.ny);
  if (c.sliver) {
    // The rows next to the centreline are moved to y = +-1e-4: cells of 1e-4 m height and
    // L / nx width (aspect 500 at nx = 20), flat triangles right where the spline pulls.
    for (int j = 0; j < m.X.cols(); ++j) {
      const double y = m.X(1, j);
      if (std::abs(std::abs(y) - kHeight / 2) > 1e-12 && std::abs(y) > 1e-12)
        m.X(1, j) = std::copysign(1e-4, y);
    }
  }
  return std::make_shared<const Mesh<2>>(m.X, m.T);
}

SimulationSpec<2> make_spec(const Config& c) {
  SimulationSpec<2> spec;
  spec.material.youngs = kYoungs;
  spec.material.poisson = c.poisson;
  spec.material.density = 1000;
  spec.material.thickness = kThickness;
  spec.material.model = c.model;
  spec.material.plane = c.plane_strain ? PlaneModel::Strain : PlaneModel::Stress;
  spec.material.rayleigh_mass = c.rayleigh_mass;
  spec.material.rayleigh_stiffness = c.rayleigh_stiffness;
  SplineSpec<2> s;
  s.name = "centre";
  const int n = 2 * c.nx; // two segments per element column
  s.points.resize(2, n + 1);
  for (int i = 0; i <= n; ++i) s.points.col(i) = Eigen::Vector2d(kLength * i / n, 0.0);
  s.bind.scheme = Transfer::Consistent;
  s.bind.radius = 0.03;
  s.bind.radius_in_edges = false;
  s.kappa = c.kappa_rel * kEA;
  s.activation.alpha = Eigen::VectorXd::Constant(1, c.alpha);
  spec.splines.push_back(s);
  spec.integrator = c.integrator;
  spec.dt = c.dt;
  if (c.integrator == Integrator::ImplicitEuler) {
    using J = SimulationSpec<2>::SplineJacobian;
    if (c.variant == "explicit-splines") spec.implicit_splines = false;
    if (c.variant == "exact-1" || c.variant == "robust") spec.spline_jacobian = J::Exact;
    if (c.variant == "robust") {
      spec.newton_iterations = 8;
      spec.newton_tolerance = 1e-6;
      spec.newton_line_search = true;
    }
  }
  return spec;
}

double total_energy(const Simulation<2>& s) {
  return s.kinetic_energy() + s.elastic_energy() + s.spline_energy();
}

json run_case(const Config& c) {
  const bench::Stopwatch sw;
  const auto mesh = make_mesh(c);
  Simulation<2> sim(mesh, make_spec(c));
  if (c.invert) {
    Simulation<2>::Points x = mesh->rest();
    x.row(1) *= -0.5; // every element inverted (det F = -0.5)
    sim.set_state(x, Simulation<2>::Points::Zero(2, x.cols()));
  }
  const auto& sp = sim.splines()[0];
  const double alpha_min = c.alpha;
  const double capacity =
      0.5 * (sp.coef.k.array() * ((1 - alpha_min) * sp.coef.l0.array()).square()).sum();
  const double E0 = total_energy(sim);
  const double bound = 2 * (E0 + capacity);
  const bool conservative = !c.noisy && c.rayleigh_mass == 0 && c.rayleigh_stiffness == 0;
  std::mt19937 rng(12345);
  std::uniform_real_distribution<double> u(c.alpha, 1.0);
  Eigen::VectorXd alpha(sp.coef.l0.size());
  const long sample = std::max(1L, c.steps / 1000);
  double Emax = E0;
  bool finite = true;
  std::string error;
  try {
    for (long k = 0; k < c.steps; ++k) {
      if (c.noisy) {
        for (Eigen::Index i = 0; i < alpha.size(); ++i) alpha[i] = u(rng);
        sim.set_alpha(0, alpha);
      }
      sim.step();
      if ((k + 1) % sample == 0 || k + 1 == c.steps) {
        const double E = total_energy(sim);
        finite = finite && std::isfinite(E);
        if (!(E <= Emax)) Emax = E;
      }
    }
  } catch (const NumericalError& e) {
    error = e.what();
  }
  const double Eend = total_energy(sim);
  const int inverted = sim.inverted_elements();
  const bool bounded = finite && std::isfinite(Emax) && Emax <= bound;
  const bool stable = error.empty() && bounded && inverted == 0;
  json reasons = json::array();
  if (!error.empty()) reasons.push_back("guard");
  if (!bounded) reasons.push_back("energy");
  if (inverted > 0) reasons.push_back("inverted");
  json row = {{"scenario", c.scenario},
              {"integrator", name(c.integrator)},
              {"material", material_name(c.model)},
              {"variant", c.variant},
              {"dt", c.dt},
              {"kappa_rel", c.kappa_rel},
              {"kappa", c.kappa_rel * kEA},
              {"alpha", c.alpha},
              {"poisson", c.poisson},
              {"plane", c.plane_strain ? "strain" : "stress"},
              {"mesh", std::string(c.sliver ? "sliver" : "bar") + " " + std::to_string(c.nx) + "x" +
                           std::to_string(c.ny)},
              {"rayleigh_mass", c.rayleigh_mass},
              {"rayleigh_stiffness", c.rayleigh_stiffness},
              {"noisy", c.noisy},
              {"inverted_start", c.invert},
              {"steps", c.steps},
              {"steps_run", sim.steps()},
              {"error", error.empty() ? json(nullptr) : json(error)},
              {"finite", finite},
              {"energy0", E0},
              {"energy_end", std::isfinite(Eend) ? json(Eend) : json(nullptr)},
              {"energy_max", std::isfinite(Emax) ? json(Emax) : json(nullptr)},
              {"energy_bound", bound},
              {"bounded", bounded},
              {"inverted_end", inverted},
              {"conservative", conservative},
              {"stable", stable},
              {"reasons", reasons},
              {"wall_s", sw.seconds()}};
  if (conservative)
    row["drift"] = {
        {"kind", "relative"},
        {"value", std::isfinite(Eend) && E0 > 0 ? json((Eend - E0) / E0) : json(nullptr)}};
  else
    row["drift"] = {{"kind", "max_over_bound"},
                    {"value", std::isfinite(Emax) ? json(Emax / bound) : json(nullptr)}};
  return row;
}

struct Grid {
  std::vector<double> dt, kappa;
};

std::string map_key(const std::string& integ, const std::string& mat, const std::string& var) {
  return var == "-" ? integ + "_" + mat : integ + "_" + mat + "_" + var;
}

json run_stability(const bench::Options& opt) {
  const bench::Stopwatch total;
  const bool quick = opt.quick;
  const Grid grid =
      quick ? Grid{{1e-4, 1e-2}, {1e-2, 1e2}}
            : Grid{{1e-5, 1e-4, 1e-3, 1e-2, 1.0 / 30}, {1e-2, 1e-1, 1, 1e1, 1e2, 1e3, 1e4}};
  const std::vector<std::string> variants =
      quick ? std::vector<std::string>{"local-1", "robust"}
            : std::vector<std::string>{"explicit-splines", "local-1", "exact-1", "robust"};
  const ElasticModel models[] = {ElasticModel::Linear, ElasticModel::Corotational,
                                 ElasticModel::NeoHookean};
  // Every cell of the full map runs the same simulated time, so that "no element left inverted"
  // is judged after the contraction's transient: with a cap of 1000 steps the dt = 1e-5 and
  // 1e-4 cells ended 0.01 and 0.1 s into the crush of the stiffest splines, with elements that
  // were still inverted then and recovered later (30000 steps: about half a minute of the map).
  const double duration = 0.3; // simulated time of a map cell [s], within the step limits below
  const long min_steps = quick ? 20 : 100, max_steps = quick ? 100 : 30000;
  auto cell_steps = [&](double dt) {
    return std::clamp(long(std::lround(duration / dt)), min_steps, max_steps);
  };

  json rows = json::array();
  auto add = [&](const Config& c) {
    json r = run_case(c);
    bench::progress(opt, "stability " + c.scenario + " " + name(c.integrator) + " " +
                             material_name(c.model) + " " + c.variant + " dt=" +
                             std::to_string(c.dt) + " kappa/EA=" + std::to_string(c.kappa_rel) +
                             ": " + (r["stable"].get<bool>() ? "stable" : "UNSTABLE") + " (" +
                             std::to_string(r["wall_s"].get<double>()) + " s)");
    rows.push_back(r);
    return r;
  };

  // --- Maps: dt against kappa / E A ---
  json maps = json::array();
  for (ElasticModel m : models)
    for (Integrator integ : {Integrator::SymplecticEuler, Integrator::ImplicitEuler})
      for (const std::string& var :
           integ == Integrator::ImplicitEuler ? variants : std::vector<std::string>{"-"}) {
        // Neo-Hookean elements cost an eigen-decomposition each per assembly (about 30 s a
        // map): one map, the default implicit variant, answers whether a material that recovers
        // from inversion changes the picture.
        if (m == ElasticModel::NeoHookean && var != "local-1") continue;
        json cells = json::array();
        render::Line st{"stable", {}, {}, 0x009E73, false, true, false},
            inv{"inverted at end", {}, {}, 0xE69F00, false, true, false},
            un{"unstable", {}, {}, 0xD55E00, false, true, false};
        for (double dt : grid.dt)
          for (double kr : grid.kappa) {
            Config c;
            c.integrator = integ, c.model = m, c.variant = var, c.dt = dt, c.kappa_rel = kr;
            c.steps = cell_steps(dt);
            const json r = add(c);
            const bool ok = r["stable"];
            const bool only_inverted = !ok && r["error"].is_null() && r["bounded"].get<bool>();
            cells.push_back({{"dt", dt},
                             {"kappa_rel", kr},
                             {"stable", ok},
                             {"outcome", ok              ? "stable"
                                         : only_inverted ? "inverted"
                                                         : "unstable"},
                             {"row", rows.size() - 1}});
            render::Line& l = ok ? st : only_inverted ? inv : un;
            l.x.push_back(kr * kEA);
            l.y.push_back(dt);
          }
        const std::string key = map_key(name(integ), material_name(m), var);
        const std::string png = opt.out_dir + "/stability/map_" + key + ".png";
        std::filesystem::create_directories(opt.out_dir + "/stability");
        render::ChartOptions co;
        co.title = std::string("stability: ") + name(integ) + ", " + material_name(m) +
                   (var == "-" ? "" : ", " + var) + " (alpha 0.5, E A = 1e3 N)";
        co.x_label = "spline stiffness kappa [N]";
        co.y_label = "time step dt [s]";
        co.width = 900, co.height = 600;
        std::vector<render::Line> lines;
        if (!st.x.empty()) lines.push_back(st);
        if (!inv.x.empty()) lines.push_back(inv);
        if (!un.x.empty()) lines.push_back(un);
        render::render_chart(
            lines,
            [&] {
              auto o = co;
              o.log_x = o.log_y = true;
              return o;
            }(),
            png);
        maps.push_back({{"integrator", name(integ)},
                        {"material", material_name(m)},
                        {"variant", var},
                        {"alpha", 0.5},
                        {"dt", grid.dt},
                        {"kappa_rel", grid.kappa},
                        {"cells", cells},
                        {"png", png}});
      }

  // --- Stress scenarios: each integrator x material at a few (dt, kappa) points ---
  struct Point {
    Integrator integ;
    std::string variant;
    double dt;
  };
  const std::vector<Point> points =
      quick ? std::vector<Point>{{Integrator::SymplecticEuler, "-", 1e-5},
                                 {Integrator::ImplicitEuler, "robust", 1.0 / 30}}
            : std::vector<Point>{{Integrator::SymplecticEuler, "-", 1e-5},
                                 {Integrator::ImplicitEuler, "local-1", 1e-3},
                                 {Integrator::ImplicitEuler, "local-1", 1.0 / 30},
                                 {Integrator::ImplicitEuler, "robust", 1e-3},
                                 {Integrator::ImplicitEuler, "robust", 1.0 / 30},
                                 {Integrator::Static, "-", 1e-2}};
  auto scenario_steps = [&](const Point& p, double seconds) {
    if (p.integ == Integrator::Static) return quick ? 2L : 10L;
    return std::clamp(long(std::lround(seconds / p.dt)), min_steps, quick ? 200L : 20000L);
  };
  for (ElasticModel m : models)
    for (const Point& p : points) {
      auto base = [&](const std::string& scenario) {
        Config c;
        c.scenario = scenario, c.integrator = p.integ, c.model = m, c.variant = p.variant;
        c.dt = p.dt;
        c.steps = scenario_steps(p, 0.3);
        return c;
      };
      for (double kr : quick ? std::vector<double>{1} : std::vector<double>{1, 1e2, 1e4}) {
        Config c = base("alpha");
        c.alpha = 0.05, c.kappa_rel = kr;
        add(c);
      }
      {
        Config c = base("poisson");
        c.poisson = 0.49, c.plane_strain = true, c.kappa_rel = 10;
        add(c);
      }
      {
        Config c = base("sliver");
        c.sliver = true, c.kappa_rel = 10;
        add(c);
      }
      {
        Config c = base("inversion");
        c.invert = true, c.kappa_rel = 1, c.alpha = 0.8, c.rayleigh_mass = 20;
        c.steps = scenario_steps(p, 1.0);
        add(c);
      }
      {
        Config c = base("noisy");
        c.noisy = true, c.alpha = 0.05, c.kappa_rel = 10, c.rayleigh_stiffness = 0.01;
        c.steps = scenario_steps(p, 0.3);
        add(c);
      }
    }
  // --- Long runs: 10^5 steps (10^3 in --quick) of two cheap configurations ---
  for (auto [integ, var, dt, m] :
       {std::tuple{Integrator::SymplecticEuler, std::string("-"), 1e-5, ElasticModel::Linear},
        std::tuple{Integrator::ImplicitEuler, std::string("local-1"), 1e-3,
                   ElasticModel::Linear}}) {
    Config c;
    c.scenario = "long", c.integrator = integ, c.variant = var, c.dt = dt, c.model = m;
    c.kappa_rel = 1, c.alpha = 0.5, c.nx = 10, c.ny = 1;
    c.steps = quick ? 1000 : 100000;
    add(c);
  }

  long stable = 0;
  for (const auto& r : rows) stable += r["stable"].get<bool>();
  const json out = {{"benchmark", "stability"},
                    {"quick", quick},
                    {"EA", kEA},
                    {"criterion",
                     "stable: no NumericalError, energy finite and <= energy_bound = 2 (E0 + "
                     "capacity), no element inverted at the end"},
                    {"rows", rows},
                    {"maps", maps},
                    {"wall_time_s", total.seconds()}};
  bench::write_json(opt, "stability.json", out);
  return json{{"rows", rows.size()}, {"stable", stable}, {"maps", maps.size()}};
}

} // namespace

ACTSPLINE_BENCH_SUITE(stability, "numerical stability: dt x spline stiffness maps, stress cases",
                      run_stability);
