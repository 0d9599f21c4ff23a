// Suite `perf3d`: what an implicit 3D step costs (issue 12), against mesh size.
//
// Bodies: a box 1 m x 0.1 m x 0.1 m and a cylinder 1 m long of radius 0.05 m, at about 2,000,
// 7,000, 20,000 and 50,000 tets (box 37x3x3, 47x5x5, 68x7x7, 103x9x9 cells, 6 tets a cell; the
// cylinder with the same slices along and cells across), E = 1e5 Pa, nu = 0.3, 1000 kg/m^3, no
// damping, the vertices at x = 0 pinned, gravity -9.81 m/s^2 along y: the cantilever of the
// issue's VegaFEM comparison (47x5x5 = 7,050 tets). Each case runs co-rotational and linear,
// at dt = 1/60 s and 1/240 s, with 1 thread and with all hardware threads
// (SimulationSpec::threads), implicit Euler with the default solver (CHOLMOD) and refactorisation
// policy (CG preconditioned by the last factor, warp-cancelling for co-rotational).
//
// Per case: `warmup` steps untimed (the first factorisation, the symbolic analysis), then each of
// `steps` steps timed on its own (wall clock around Simulation::step()): median and quartiles of
// ms per step; the stage clock's split (DESIGN.md §2) and, within the integrate stage, the
// simulation's sub-stage timers (elements: the element pass; assembly: the rest of the matrix;
// factor; solve: direct and CG solves), as medians and means per step; the factorisations, CG
// solves and CG iterations of the timed steps. Per (body, material, dt, threads) series, the
// exponent p of ms = c tets^p fitted by least squares on log-log, on the chart and in the JSON.
//
// The lesson-04 arm (lessons/04-arm/arm.json, Gmsh's mesh from the cache or meshed once) runs
// too, without outputs, with 1 thread and all threads. The SCA real-time factor is the `sca`
// suite's (not repeated here).
//
// The CG tolerance study (cg_tolerance_study) runs too; ACTSPLINE_PERF3D_CASES=cg runs it alone.
//
// Each case records the inverted elements at its end; a case with any is a warning (stderr and
// perf3d.json `warnings`): its times are of a doubtful state.
//
// ACTSPLINE_PERF3D_CASES=substring runs only the cases whose name ("box 7050 corotational
// dt=1/60 1thr") contains it (and no arm unless it contains "arm"): for profiling one case.
//
// --quick: tiny boxes and cylinders, 1 warm-up and 3 timed steps, no arm: the output's shape only.
//
// Writes DIR/perf3d.json, DIR/perf3d/ms_per_step_{box,cylinder}.png (log-log, fitted exponents
// in the legend),
// DIR/perf3d/threads.png (1 thread against all) and DIR/perf3d/stages.png (sub-stages of the
// co-rotational box at dt = 1/60 s, 1 thread).
#include "bench/bench.hpp"

#include "app/run.hpp"
#include "app/scene_io.hpp"
#include "render/charts.hpp"
#include "src3d/generators.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <map>
#include <string>
#include <thread>
#include <vector>

namespace actspline {

using bench::json;

namespace {

struct Size {
  int n_along, n_across; // box: n_along x n_across x n_across cells; cylinder: slices, n_radial
};

const std::vector<Size> kSizes = {{37, 3}, {47, 5}, {68, 7}, {103, 9}};
const std::vector<Size> kQuickSizes = {{6, 2}, {10, 2}};

struct Case {
  std::string shape; // "box" or "cylinder"
  Size size;
  ElasticModel model;
  double dt;
  int threads;
};

const char* model_name(ElasticModel m) {
  return m == ElasticModel::Linear         ? "linear"
         : m == ElasticModel::Corotational ? "corotational"
                                           : "neo-hookean";
}

std::shared_ptr<const Mesh<3>> make_mesh(const std::string& shape, const Size& s) {
  const src3d::TetMesh m = shape == "box"
                               ? src3d::box(1.0, 0.1, 0.1, s.n_along, s.n_across, s.n_across)
                               : src3d::cylinder(1.0, 0.05, s.n_along, s.n_across);
  return std::make_shared<const Mesh<3>>(m.X, m.T);
}

// Per-step samples of a run, ms.
struct Samples {
  std::vector<double> step, stage[kStageCount], elements, assembly, factor, solve;
  json sub(const std::vector<double>& v) const {
    double sum = 0;
    for (double x : v) sum += x;
    json j = bench::to_json(bench::quartiles(v));
    j["mean"] = v.empty() ? 0.0 : sum / double(v.size());
    return j;
  }
};

// Times `steps` steps of sim after `warmup` untimed ones.
template <int D>
json time_steps(Simulation<D>& sim, int warmup, int steps,
                const std::function<void(Simulation<D>&)>& control) {
  for (int i = 0; i < warmup; ++i) {
    if (control) control(sim);
    sim.step();
  }
  const auto t0 = sim.timing();
  Samples s;
  bench::StepTimes times;
  for (int i = 0; i < steps; ++i) {
    const auto before = sim.timing();
    times.time(sim, [&] {
      if (control) control(sim);
      sim.step();
    });
    const auto& after = sim.timing();
    s.elements.push_back(1e3 * (after.elements_s - before.elements_s));
    s.assembly.push_back(1e3 * (after.assembly_s - before.assembly_s));
    s.factor.push_back(1e3 * (after.factor_s - before.factor_s));
    s.solve.push_back(1e3 * (after.solve_s - before.solve_s));
  }
  const auto& t1 = sim.timing();
  json stages;
  for (int k = 0; k < kStageCount; ++k)
    stages[kStageNames[k]] = bench::to_json(bench::quartiles(times.stage_ms[k]));
  const bench::Quartiles q = bench::quartiles(times.step_ms);
  return {{"step_ms", bench::to_json(q)},
          {"real_time_factor", sim.spec().dt / (1e-3 * q.median)},
          {"stage_ms", stages},
          {"integrate_ms",
           {{"elements", s.sub(s.elements)},
            {"assembly", s.sub(s.assembly)},
            {"factor", s.sub(s.factor)},
            {"solve", s.sub(s.solve)}}},
          {"factorizations", t1.factorizations - t0.factorizations},
          {"solves", t1.solves - t0.solves},
          {"cg_solves", t1.cg_solves - t0.cg_solves},
          {"cg_iterations", t1.cg_iterations - t0.cg_iterations},
          {"cg_failures", t1.cg_failures - t0.cg_failures}};
}

json run_case(const bench::Options& opt, const Case& c, int warmup, int steps) {
  const auto mesh = make_mesh(c.shape, c.size);
  SimulationSpec<3> spec;
  spec.material.youngs = 1e5;
  spec.material.poisson = 0.3;
  spec.material.density = 1000;
  spec.material.model = c.model;
  spec.gravity = Eigen::Vector3d(0, -9.81, 0);
  spec.integrator = Integrator::ImplicitEuler;
  spec.dt = c.dt;
  spec.threads = c.threads;
  for (int j = 0; j < mesh->n_vertices(); ++j)
    if (mesh->rest()(0, j) < 1e-9) spec.pinned.push_back(j);
  const bench::Stopwatch setup;
  Simulation<3> sim(mesh, spec);
  const double setup_s = setup.seconds();
  json r = {{"shape", c.shape},
            {"cells", c.shape == "box"
                          ? json::array({c.size.n_along, c.size.n_across, c.size.n_across})
                          : json{{"n_along", c.size.n_along}, {"n_radial", c.size.n_across}}},
            {"tets", mesh->n_elements()},
            {"vertices", mesh->n_vertices()},
            {"pinned", spec.pinned.size()},
            {"material", model_name(c.model)},
            {"dt", c.dt},
            {"threads", c.threads},
            {"warmup", warmup},
            {"steps", steps},
            {"setup_s", setup_s}};
  r.update(time_steps<3>(sim, warmup, steps, nullptr));
  r["max_displacement_m"] = sim.max_displacement();
  r["inverted_elements"] = sim.inverted_elements(); // at the end of the timed steps
  if (opt.progress)
    std::fprintf(stderr,
                 "  %-8s %6d tets %-12s dt=1/%-3.0f %d thr: %8.3f [%8.3f %8.3f] ms/step  "
                 "elements %.3f assembly %.3f factor %.3f solve %.3f (mean ms)  %ld factor., %ld "
                 "CG it.\n",
                 c.shape.c_str(), mesh->n_elements(), model_name(c.model), 1 / c.dt, c.threads,
                 r["step_ms"]["median"].get<double>(), r["step_ms"]["q1"].get<double>(),
                 r["step_ms"]["q3"].get<double>(),
                 r["integrate_ms"]["elements"]["mean"].get<double>(),
                 r["integrate_ms"]["assembly"]["mean"].get<double>(),
                 r["integrate_ms"]["factor"]["mean"].get<double>(),
                 r["integrate_ms"]["solve"]["mean"].get<double>(), r["factorizations"].get<long>(),
                 r["cg_iterations"].get<long>());
  return r;
}

json run_arm(const bench::Options& opt, int threads, int warmup, int steps) {
  const std::string file = opt.source_dir + "/lessons/04-arm/arm.json";
  json j = app::read_json(file);
  j.erase("outputs");
  app::resolve(j, file);
  app::LoadedScene<3> sc = app::build_scene<3>(j, file);
  sc.spec.threads = threads;
  Simulation<3> sim = app::make_simulation<3>(sc, file);
  json r = {{"scene", "lessons/04-arm/arm.json"},
            {"tets", sc.mesh->n_elements()},
            {"vertices", sc.mesh->n_vertices()},
            {"material", model_name(sc.spec.material.model)},
            {"dt", sc.spec.dt},
            {"threads", threads},
            {"warmup", warmup},
            {"steps", steps},
            {"mesh_from_cache", sc.mesh_info.from_cache}};
  r.update(time_steps<3>(sim, warmup, steps, sc.control));
  r["inverted_elements"] = sim.inverted_elements();
  bench::progress(
      opt, "  arm " + std::to_string(sc.mesh->n_elements()) + " tets, " + std::to_string(threads) +
               " thr: " + std::to_string(r["step_ms"]["median"].get<double>()) + " ms/step");
  return r;
}

// ms = c tets^p by least squares on (log tets, log ms).
std::pair<double, double> fit(const std::vector<double>& x, const std::vector<double>& y) {
  const size_t n = x.size();
  if (n < 2) return {NAN, NAN};
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  for (size_t i = 0; i < n; ++i) {
    const double lx = std::log(x[i]), ly = std::log(y[i]);
    sx += lx, sy += ly, sxx += lx * lx, sxy += lx * ly;
  }
  const double p = (n * sxy - sx * sy) / (n * sxx - sx * sx);
  return {p, std::exp((sy - p * sx) / double(n))};
}

std::string series_key(const json& r) {
  char buf[128];
  std::snprintf(buf, sizeof buf, "%s %s dt=1/%.0f %dthr", r["shape"].get<std::string>().c_str(),
                r["material"].get<std::string>().c_str(), 1 / r["dt"].get<double>(),
                r["threads"].get<int>());
  return buf;
}

// What the CG tolerance costs in accuracy: the co-rotational box (7050 tets; quick: 240) run
// for 65 steps at dt = 1/60 s with each tolerance, against the same run with a factorisation
// every step (exact solves), beside the time step's own error (the exact run at dt/2 over the
// same time). Errors: the largest vertex distance [m].
json cg_tolerance_study(const bench::Options& opt) {
  const Size size = opt.quick ? kQuickSizes.back() : Size{47, 5};
  const auto mesh = make_mesh("box", size);
  const int n = opt.quick ? 10 : 65;
  auto final_x = [&](double tol, bool exact, double dt, int steps, double& ms) {
    SimulationSpec<3> spec;
    spec.material.youngs = 1e5, spec.material.poisson = 0.3, spec.material.density = 1000;
    spec.material.model = ElasticModel::Corotational;
    spec.gravity = Eigen::Vector3d(0, -9.81, 0);
    spec.dt = dt;
    spec.cg_tolerance = tol;
    if (exact) spec.refactor = SimulationSpec<3>::Refactor::Always;
    for (int j = 0; j < mesh->n_vertices(); ++j)
      if (mesh->rest()(0, j) < 1e-9) spec.pinned.push_back(j);
    Simulation<3> sim(mesh, spec);
    const bench::Stopwatch sw;
    for (int k = 0; k < steps; ++k) sim.step();
    ms = 1e3 * sw.seconds() / steps;
    return Simulation<3>::Points(sim.x());
  };
  double ms = 0;
  const auto exact = final_x(1e-4, true, 1.0 / 60, n, ms);
  const double exact_ms = ms;
  const auto half = final_x(1e-4, true, 1.0 / 120, 2 * n, ms);
  json rows = json::array();
  for (double tol : {1e-2, 1e-3, 1e-4, 1e-6, 1e-10}) {
    const auto x = final_x(tol, false, 1.0 / 60, n, ms);
    rows.push_back({{"cg_tolerance", tol},
                    {"error_vs_exact_m", (x - exact).colwise().norm().maxCoeff()},
                    {"ms_per_step", ms}});
    char line[160];
    std::snprintf(line, sizeof line, "  CG tolerance %g: max |x - x_exact| %.3g m, %.3g ms/step",
                  tol, rows.back()["error_vs_exact_m"].get<double>(), ms);
    bench::progress(opt, line);
  }
  const double time_error = (exact - half).colwise().norm().maxCoeff();
  char line[160];
  std::snprintf(line, sizeof line,
                "  the time step's own error (dt against dt/2): %.3g m; exact solves %.3g ms/step",
                time_error, exact_ms);
  bench::progress(opt, line);
  return {{"tets", mesh->n_elements()},
          {"steps", n},
          {"dt", 1.0 / 60},
          {"max_displacement_m", (exact - mesh->rest()).colwise().norm().maxCoeff()},
          {"time_error_dt_vs_half_m", time_error},
          {"exact_ms_per_step", exact_ms},
          {"tolerances", rows}};
}

json run_perf3d(const bench::Options& opt) {
  namespace fs = std::filesystem;
  const int hw = std::max(1, int(std::thread::hardware_concurrency()));
  const int warmup = opt.quick ? 1 : 5, steps = opt.quick ? 3 : 60;
  std::vector<int> thread_counts = {1};
  if (hw > 1) thread_counts.push_back(hw);
  std::vector<Case> cases;
  for (const char* shape : {"box", "cylinder"})
    for (const Size& s : opt.quick ? kQuickSizes : kSizes)
      for (ElasticModel m : {ElasticModel::Corotational, ElasticModel::Linear})
        for (double dt : {1.0 / 60, 1.0 / 240})
          for (int t : thread_counts) cases.push_back({shape, s, m, dt, t});
  const char* filter = std::getenv("ACTSPLINE_PERF3D_CASES");
  json results = json::array();
  for (const Case& c : cases) {
    const int tets = 6 * c.size.n_along * c.size.n_across * c.size.n_across;
    char name[128];
    std::snprintf(name, sizeof name, "%s %d %s dt=1/%.0f %dthr", c.shape.c_str(), tets,
                  model_name(c.model), 1 / c.dt, c.threads);
    if (filter && !std::strstr(name, filter)) continue;
    results.push_back(run_case(opt, c, warmup, steps));
  }

  // Fits per series.
  std::map<std::string, std::vector<const json*>> series;
  for (const json& r : results) series[series_key(r)].push_back(&r);
  json fits = json::array();
  std::map<std::string, double> exponent;
  for (const auto& [key, rs] : series) {
    std::vector<double> x, y;
    for (const json* r : rs)
      x.push_back(r->at("tets").get<double>()), y.push_back(r->at("step_ms").at("median"));
    const auto [p, c] = fit(x, y);
    exponent[key] = p;
    const json& r0 = *rs.front();
    fits.push_back({{"shape", r0["shape"]},
                    {"material", r0["material"]},
                    {"dt", r0["dt"]},
                    {"threads", r0["threads"]},
                    {"exponent", p},
                    {"ms_at_1000_tets", c * std::pow(1000.0, p)},
                    {"tets", x},
                    {"median_ms", y}});
  }
  // Thread speed-up per case (1 thread over all threads).
  json speedup = json::array();
  if (hw > 1)
    for (const json& r : results) {
      if (r["threads"] != 1) continue;
      for (const json& o : results)
        if (o["threads"] == hw && o["shape"] == r["shape"] && o["tets"] == r["tets"] &&
            o["material"] == r["material"] && o["dt"] == r["dt"])
          speedup.push_back(
              {{"shape", r["shape"]},
               {"tets", r["tets"]},
               {"material", r["material"]},
               {"dt", r["dt"]},
               {"ms_1_thread", r["step_ms"]["median"]},
               {"ms_all_threads", o["step_ms"]["median"]},
               {"threads", hw},
               {"speedup",
                r["step_ms"]["median"].get<double>() / o["step_ms"]["median"].get<double>()},
               {"elements_speedup", r["integrate_ms"]["elements"]["mean"].get<double>() /
                                        o["integrate_ms"]["elements"]["mean"].get<double>()}});
    }
  json arm = json::array();
  if (!opt.quick && (!filter || std::strstr(filter, "arm"))) try {
      for (int t : thread_counts) arm.push_back(run_arm(opt, t, 5, 60));
    } catch (const std::exception& e) {
      arm = {{"skipped", std::string("the arm scene could not be built: ") + e.what()}};
    }

  // Charts.
  const fs::path dir = fs::path(opt.out_dir) / "perf3d";
  fs::create_directories(dir);
  std::vector<std::string> written;
  // Every chart here: a log-log chart of ms per step against tets into perf3d/<file>.
  using render::Line;
  auto loglog = [&](std::vector<Line> lines, const std::string& title, const std::string& file) {
    // Series without a case (ACTSPLINE_PERF3D_CASES ran a subset) are left out, and a chart
    // without any is not drawn.
    std::erase_if(lines, [](const Line& l) { return l.x.empty(); });
    if (lines.empty()) return;
    render::ChartOptions o;
    o.title = title;
    o.x_label = "tetrahedra";
    o.y_label = "ms per step";
    o.width = 1100, o.height = 700;
    render::render_loglog(lines, o, (dir / file).string());
    written.push_back("perf3d/" + file);
  };
  for (const char* shape : {"box", "cylinder"}) {
    // One chart per body: four series each, so that the legend fits.
    std::vector<Line> lines;
    int colour = 0;
    for (const char* mat : {"corotational", "linear"})
      for (double dt : {1.0 / 60, 1.0 / 240}) {
        json probe = {{"shape", shape}, {"material", mat}, {"dt", dt}, {"threads", 1}};
        const std::string key = series_key(probe);
        if (!series.count(key)) continue;
        Line l;
        char label[160];
        std::snprintf(label, sizeof label, "%s, dt = 1/%.0f s: p = %.2f",
                      std::string(mat) == "linear" ? "linear" : "co-rotational", 1 / dt,
                      exponent[key]);
        l.label = label;
        l.colour = render::chart_colour(colour++);
        l.markers = true;
        for (const json* r : series[key])
          l.x.push_back(r->at("tets").get<double>()), l.y.push_back(r->at("step_ms").at("median"));
        lines.push_back(std::move(l));
      }
    const std::string file = "ms_per_step_" + std::string(shape) + ".png";
    loglog(lines, std::string(shape) + ", 1 thread: median ms per step (p: fitted exponent)", file);
  }
  if (hw > 1) {
    std::vector<Line> lines;
    int colour = 0;
    for (const char* mat : {"corotational", "linear"})
      for (int t : thread_counts) {
        json probe = {{"shape", "box"}, {"material", mat}, {"dt", 1.0 / 60}, {"threads", t}};
        const std::string key = series_key(probe);
        Line l;
        char label[160];
        std::snprintf(label, sizeof label, "%s, %d thr.: p=%.2f",
                      std::string(mat) == "linear" ? "linear" : "co-rot.", t, exponent[key]);
        l.label = label;
        l.colour = render::chart_colour(colour++);
        l.dashed = t > 1;
        l.markers = true;
        for (const json* r : series[key])
          l.x.push_back(r->at("tets").get<double>()), l.y.push_back(r->at("step_ms").at("median"));
        lines.push_back(std::move(l));
      }
    loglog(lines, "Box, dt = 1/60 s: 1 thread against " + std::to_string(hw), "threads.png");
  }
  {
    json probe = {{"shape", "box"}, {"material", "corotational"}, {"dt", 1.0 / 60}, {"threads", 1}};
    const auto& rs = series[series_key(probe)];
    std::vector<Line> lines;
    int colour = 0;
    auto add = [&](const std::string& label, auto value) {
      Line l;
      l.label = label;
      l.colour = render::chart_colour(colour++);
      l.markers = true;
      for (const json* r : rs) l.x.push_back(r->at("tets").get<double>()), l.y.push_back(value(*r));
      lines.push_back(std::move(l));
    };
    add("whole step (median)", [](const json& r) { return r["step_ms"]["median"].get<double>(); });
    for (const char* part : {"elements", "assembly", "factor", "solve"})
      add(std::string(part) + " (mean)",
          [&](const json& r) { return r["integrate_ms"][part]["mean"].get<double>(); });
    loglog(lines, "Co-rotational box, dt = 1/60 s, 1 thread: sub-stages", "stages.png");
  }

  const json cg = !filter || std::strstr(filter, "cg") ? cg_tolerance_study(opt) : json(nullptr);
  // A timing case whose body ended with inverted elements is timed on a doubtful state: say so.
  json warnings = json::array();
  auto check = [&](const json& r, const std::string& what) {
    if (r.contains("inverted_elements") && r["inverted_elements"].get<int>() > 0)
      warnings.push_back(what + ": " + std::to_string(r["inverted_elements"].get<int>()) +
                         " inverted element(s) at the end of the timed steps");
  };
  for (const json& r : results)
    check(r, r["shape"].get<std::string>() + " " + std::to_string(r["tets"].get<int>()) + " " +
                 r["material"].get<std::string>() + " dt=1/" +
                 std::to_string(int(std::lround(1 / r["dt"].get<double>()))) + " " +
                 std::to_string(r["threads"].get<int>()) + "thr");
  if (arm.is_array())
    for (const json& r : arm) check(r, "arm " + std::to_string(r["threads"].get<int>()) + "thr");
  for (const json& w : warnings)
    std::fprintf(stderr, "bench perf3d: warning: %s\n", w.get<std::string>().c_str());
  json out = {{"benchmark", "perf3d"},
              {"warnings", warnings},
              {"quick", opt.quick},
              {"what", "implicit 3D steps of a pinned cantilever under gravity (box and cylinder, "
                       "co-rotational and linear, dt = 1/60 s and 1/240 s, 1 thread and all): "
                       "ms per step (median and quartiles over the timed steps), stage and "
                       "sub-stage split, factorisations and CG iterations"},
              {"hardware_threads", hw},
              {"warmup_steps", warmup},
              {"timed_steps", steps},
              {"cases", results},
              {"fits", fits},
              {"thread_speedup", speedup},
              {"arm", arm},
              {"cg_tolerance", cg},
              {"sca", "see the sca suite (sca.json: real_time_factor)"},
              {"charts", written}};
  bench::write_json(opt, "perf3d.json", out);
  json summary;
  summary["warnings"] = warnings.size();
  for (const json& f : fits) summary["exponent"][series_key(f)] = f["exponent"];
  for (const json& r : results)
    if (r["shape"] == "box" && r["threads"] == 1 && r["dt"] == 1.0 / 60)
      summary["box_1_thread_dt_1_60_ms"]
             [r["material"].get<std::string>() + " " + std::to_string(r["tets"].get<int>())] =
                 r["step_ms"]["median"];
  return summary;
}

} // namespace

ACTSPLINE_BENCH_SUITE(perf3d, "implicit 3D step cost against tets, materials, dt and threads",
                      run_perf3d);

} // namespace actspline
