// Suite `accuracy`: run time against error for the lesson scenes (issue 5, part 1).
//
// For the contracting bar (lesson 01) and the bending snake (lesson 02) the suite sweeps mesh
// resolution, dt, integrator, Newton iterations, elasticity model, transfer scheme and radius,
// one parameter at a time around the lesson's own settings, and measures for each configuration
//   - cost: wall time of the step loop per simulated second (binding excluded; the minimum of up
//     to three runs when a run is short, since the machine is shared),
//   - error against a reference at matched times t_m (0.04, 0.2, 1.0 s):
//       displacement: the volume-weighted RMS over the reference's rest vertices of
//         |u(X) - u_ref(X)| / body size, u(X) interpolated barycentrically in the configuration's
//         own mesh (SpatialGrid::locate; nearest element for points just outside a coarse
//         polygonal boundary), so meshes of different resolution compare on common points;
//       length: |L - L_ref| / L_rest of one spline (the bar: its middle half, DESIGN.md §1; the
//         snake: the whole contracting left spline);
//     each reported per matched time and as the RMS over the matched times (`error` is the
//     displacement one: the chart's y axis).
// The reference is the same scene at a much finer mesh and a much smaller dt with tight Newton
// tolerances, the transfer radius fixed in metres (otherwise it would not converge, DESIGN §1).
// The bar also has an analytic check: the middle-half strain at rest equilibrium is
// -kappa (1 - alpha) / (E A + kappa) = -0.05 (lesson 01); `analytic_strain_error` compares each
// configuration's middle-half strain at the last matched time with it.
// A second reference at the lesson's mesh and a tiny dt gives each configuration on that mesh its
// `temporal_error` (time discretisation alone), from which the order in dt is fitted; the order in
// h is fitted from a mesh series run at the fine reference's dt and solver settings (so only the
// mesh differs). Orders are log-log slopes of successive refinements and a least-squares fit.
//
// Output: DIR/accuracy.json (one row per configuration, the Pareto front of error against time
// per simulated second, each row's dominance factor, the convergence orders) and the charts
// DIR/accuracy/<scene>_error_vs_time.png (and bar_final_error_vs_time.png, where the static
// integrator is meaningful).
#include "bench/bench.hpp"

#include "app/scene_io.hpp"
#include "core/spatial_grid.hpp"
#include "render/charts.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <time.h>

using namespace actspline;

namespace {

using json = app::json;
using Points = Simplex<2>::Points;
using Bary = Simplex<2>::Bary;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// --- Scenes and settings ----------------------------------------------------------------------

struct SceneDef {
  std::string name, file, title;
  std::string mesh_a, mesh_b; ///< mesh keys: cells along the body, cells across
  int across_per_along = 10;  ///< mesh series keep mesh_b = mesh_a / this (at least 1)
  int length_spline = 0;      ///< spline whose length error is measured
  bool middle_half = false;   ///< measure its middle half (else the whole spline)
  bool with_static = false;   ///< the static integrator is meaningful (a settled equilibrium)
  double analytic_middle_strain = kNaN;
};

struct Settings {
  int na = 0, nb = 0;
  std::string integrator = "implicit-euler";
  double dt = 1e-3;
  int newton = 1;
  double newton_tol = 1e-8;
  double cg_tol = 1e-4; ///< conjugate gradients' relative residual (integrator/cg_tolerance)
  std::string model = "corotational";
  std::string scheme = "consistent";
  double radius = 0.03;
  std::string radius_unit = "m";
  bool implicit_splines = true;
};

json to_json(const SceneDef& d, const Settings& s) {
  return {{"mesh", {{d.mesh_a, s.na}, {d.mesh_b, s.nb}}},
          {"integrator", s.integrator},
          {"dt", s.dt},
          {"newton_iterations", s.newton},
          {"newton_tolerance", s.newton_tol},
          {"cg_tolerance", s.cg_tol},
          {"model", s.model},
          {"implicit_splines", s.implicit_splines},
          {"transfer", s.scheme},
          {"radius", s.radius},
          {"radius_unit", s.radius_unit}};
}

std::string num(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%g", v);
  return b;
}

std::string label(const SceneDef& d, const Settings& s) {
  std::string l = d.mesh_a + "=" + std::to_string(s.na) + " " + d.mesh_b + "=" +
                  std::to_string(s.nb) + ", " + s.integrator + " dt=" + num(s.dt);
  if (s.integrator == "implicit-euler" || s.integrator == "bdf2")
    l += " N=" + std::to_string(s.newton);
  if (s.newton_tol != 1e-8) l += " tol=" + num(s.newton_tol);
  if (s.cg_tol != 1e-4) l += " cg=" + num(s.cg_tol);
  l += ", " + s.model;
  if (!s.implicit_splines) l += " (explicit splines)";
  l += ", " + s.scheme;
  if (s.scheme != "barycentric")
    l += " r=" + num(s.radius) + (s.radius_unit == "m" ? " m" : " edges");
  return l;
}

/// The lesson's own settings, read from its resolved scene.
Settings lesson_settings(const SceneDef& d, json j) {
  app::resolve(j, d.file);
  Settings s;
  s.na = j["mesh"][d.mesh_a];
  s.nb = j["mesh"][d.mesh_b];
  const json& in = j["integrator"];
  s.integrator = in["type"];
  s.dt = in["dt"];
  s.newton = in["newton_iterations"];
  s.newton_tol = in["newton_tolerance"];
  s.cg_tol = in["cg_tolerance"];
  s.implicit_splines = in["implicit_splines"];
  s.model = j["material"]["model"];
  const json& tr = j["splines"][0]["transfer"];
  s.scheme = tr["scheme"];
  s.radius = tr["radius"];
  s.radius_unit = tr["radius_unit"];
  return s;
}

json scene_json(const json& lesson, const SceneDef& d, const Settings& s, double duration) {
  json j = lesson;
  j["mesh"][d.mesh_a] = s.na;
  j["mesh"][d.mesh_b] = s.nb;
  j["material"]["model"] = s.model;
  json& in = j["integrator"];
  in["type"] = s.integrator;
  in["dt"] = s.dt;
  in["newton_iterations"] = s.newton;
  in["newton_tolerance"] = s.newton_tol;
  in["cg_tolerance"] = s.cg_tol;
  in["implicit_splines"] = s.implicit_splines;
  for (auto& sp : j["splines"]) {
    sp["transfer"]["scheme"] = s.scheme;
    sp["transfer"]["radius"] = s.radius;
    sp["transfer"]["radius_unit"] = s.radius_unit;
  }
  j["duration"] = duration;
  j["outputs"] = json{{"state", false}}; // nothing drawn, nothing written
  return j;
}

// --- Runs -------------------------------------------------------------------------------------

/// CPU time of this thread [s]. The step loop is single-threaded, so on an idle core this is its
/// wall time; on a shared, loaded machine it is the far steadier measure of the same cost (the
/// wall time is kept in the rows too).
double thread_cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return double(ts.tv_sec) + 1e-9 * double(ts.tv_nsec);
}

struct Snapshot {
  Points x;
  std::vector<Points> p; ///< spline points of every spline
};

struct RunOut {
  std::shared_ptr<const Mesh<2>> mesh;
  std::vector<Points> p0; ///< rest spline points of every spline
  std::vector<Snapshot> at;
  double loop_s = 0, loop_cpu_s = 0, bind_s = 0;
  int repeats = 0;
  long steps = 0, factorizations = 0, newton = 0;
  double radius_m = 0;
  int fallback_points = 0;
};

/// Runs the scene to the last matched time, keeping the state at every matched time. Throws
/// NumericalError (an unstable configuration) or Error.
RunOut simulate(const json& lesson, const SceneDef& d, const Settings& s,
                const std::vector<double>& times, bool repeat_timing) {
  json j = scene_json(lesson, d, s, times.back());
  const std::string file = d.file + " [" + label(d, s) + "]";
  app::resolve(j, file);
  const Scene<2> sc = app::build_scene<2>(j, file);
  std::vector<long> at_step;
  for (double t : times) {
    const long k = std::lround(t / s.dt);
    if (k < 1 || std::abs(double(k) * s.dt - t) > 1e-9 * t)
      throw Error("accuracy: matched time " + num(t) + " s is not a multiple of dt " + num(s.dt));
    at_step.push_back(k);
  }
  RunOut r;
  r.mesh = sc.mesh;
  const bench::Stopwatch total;
  for (int rep = 0;; ++rep) {
    const bench::Stopwatch bind;
    Simulation<2> sim = app::make_simulation(sc, file);
    const double bind_s = bind.seconds();
    std::vector<Snapshot> snaps;
    size_t next = 0;
    const bench::Stopwatch loop;
    const double cpu0 = thread_cpu_seconds();
    for (long k = 1; k <= at_step.back(); ++k) {
      if (sc.control) sc.control(sim);
      sim.step();
      if (k == at_step[next]) {
        Snapshot sn;
        sn.x = sim.x();
        for (int i = 0; i < int(sim.splines().size()); ++i) sn.p.push_back(sim.spline_points(i));
        snaps.push_back(std::move(sn));
        ++next;
      }
    }
    const double loop_s = loop.seconds(), loop_cpu_s = thread_cpu_seconds() - cpu0;
    if (rep == 0) {
      r.at = std::move(snaps);
      r.loop_s = loop_s;
      r.loop_cpu_s = loop_cpu_s;
      r.bind_s = bind_s;
      r.steps = sim.steps();
      r.factorizations = sim.timing().factorizations;
      r.newton = sim.timing().newton_iterations;
      for (const auto& sp : sim.splines()) {
        r.p0.push_back(sp.binding.p0);
        r.radius_m = sp.binding.radius;
        for (const auto& pb : sp.binding.points) r.fallback_points += pb.fallback;
      }
    } else {
      r.loop_s = std::min(r.loop_s, loop_s);
      r.loop_cpu_s = std::min(r.loop_cpu_s, loop_cpu_s);
    }
    r.repeats = rep + 1;
    // Short runs are timed again (the minimum is the least disturbed by other work).
    if (!repeat_timing || rep == 2 || loop_cpu_s > 0.25 || total.seconds() > 1.0) break;
  }
  return r;
}

// --- Errors -----------------------------------------------------------------------------------

/// Where the reference's rest vertices lie in a configuration's rest mesh.
struct Sampler {
  std::vector<int> element;
  std::vector<Bary> bary;
};

Sampler locate_all(const Mesh<2>& mesh, const Points& X) {
  const SpatialGrid<2> grid(mesh);
  Sampler s;
  for (int i = 0; i < int(X.cols()); ++i) {
    Bary b;
    int e = grid.locate(X.col(i), b, 1e-9);
    if (e < 0) e = grid.nearest(X.col(i), b); // outside a coarser polygonal boundary
    s.element.push_back(e);
    s.bary.push_back(b);
  }
  return s;
}

/// Displacement of the state x at the sample points.
Points displacement_at(const Mesh<2>& mesh, const Sampler& s, const Points& x) {
  Points u = Points::Zero(2, Eigen::Index(s.element.size()));
  for (size_t i = 0; i < s.element.size(); ++i)
    for (int k = 0; k < 3; ++k) {
      const int v = mesh.elements()(k, s.element[i]);
      u.col(Eigen::Index(i)) += s.bary[i][k] * (x.col(v) - mesh.rest().col(v));
    }
  return u;
}

double part_length(const Points& p, bool middle) {
  const int n = int(p.cols()) - 1, a = middle ? n / 4 : 0, b = middle ? (3 * n) / 4 : n;
  double l = 0;
  for (int i = a; i < b; ++i) l += (p.col(i + 1) - p.col(i)).norm();
  return l;
}

double rms(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x * x;
  return v.empty() ? kNaN : std::sqrt(s / double(v.size()));
}

struct Errors {
  std::vector<double> disp, length;
};

Errors compare(const SceneDef& d, const RunOut& row, const RunOut& ref) {
  const Sampler s = locate_all(*row.mesh, ref.mesh->rest());
  const Eigen::VectorXd& w = ref.mesh->vertex_volumes();
  const double size = (ref.mesh->upper() - ref.mesh->lower()).maxCoeff();
  const double l_rest = part_length(ref.p0[size_t(d.length_spline)], d.middle_half);
  Errors e;
  for (size_t t = 0; t < ref.at.size(); ++t) {
    const Points u = displacement_at(*row.mesh, s, row.at[t].x);
    const Points u_ref = ref.at[t].x - ref.mesh->rest();
    const double sq = ((u - u_ref).colwise().squaredNorm().transpose().array() * w.array()).sum();
    e.disp.push_back(std::sqrt(sq / w.sum()) / size);
    const double l = part_length(row.at[t].p[size_t(d.length_spline)], d.middle_half),
                 l_ref = part_length(ref.at[t].p[size_t(d.length_spline)], d.middle_half);
    e.length.push_back(std::abs(l - l_ref) / l_rest);
  }
  return e;
}

// --- Pareto front and convergence orders --------------------------------------------------------

/// Indices (into t, e) of the non-dominated points, sorted by t: no other point is at least as
/// fast and at least as accurate and better in one of the two.
std::vector<int> pareto_front(const std::vector<double>& t, const std::vector<double>& e) {
  std::vector<int> front;
  for (int i = 0; i < int(t.size()); ++i) {
    bool dominated = false;
    for (int j = 0; j < int(t.size()) && !dominated; ++j)
      dominated = j != i && t[j] <= t[i] && e[j] <= e[i] && (t[j] < t[i] || e[j] < e[i]);
    if (!dominated) front.push_back(i);
  }
  std::sort(front.begin(), front.end(), [&](int a, int b) { return t[a] < t[b]; });
  return front;
}

/// The largest factor f by which some other point is both f times faster and f times more
/// accurate than point i (<= 1: none is both), and which point that is (-1: none).
std::pair<double, int> dominance(int i, const std::vector<double>& t,
                                 const std::vector<double>& e) {
  double best = 0;
  int by = -1;
  for (int j = 0; j < int(t.size()); ++j) {
    if (j == i) continue;
    const double f = std::min(t[i] / t[j], e[i] / e[j]);
    if (f > best) best = f, by = j;
  }
  return {best, by};
}

/// Slopes of log e against log v between successive points, and the least-squares slope.
std::pair<std::vector<double>, double> orders(const std::vector<double>& v,
                                              const std::vector<double>& e) {
  std::vector<double> successive;
  for (size_t i = 0; i + 1 < v.size(); ++i)
    successive.push_back(std::log(e[i] / e[i + 1]) / std::log(v[i] / v[i + 1]));
  double mx = 0, my = 0;
  for (size_t i = 0; i < v.size(); ++i) mx += std::log(v[i]), my += std::log(e[i]);
  mx /= double(v.size()), my /= double(v.size());
  double sxy = 0, sxx = 0;
  for (size_t i = 0; i < v.size(); ++i) {
    const double dx = std::log(v[i]) - mx;
    sxy += dx * (std::log(e[i]) - my), sxx += dx * dx;
  }
  return {successive, sxx > 0 ? sxy / sxx : kNaN};
}

// --- The sweep --------------------------------------------------------------------------------

/// Which chart group a configuration belongs to (the first sweep that asked for it).
enum Group {
  kDefault,
  kDtMesh,
  kFine,
  kNewton,
  kModel,
  kSymplectic,
  kStatic,
  kCg,
  kBdf2,
  kGroupCount
};
// Short: the chart's legend has three columns under the plot.
const char* const kGroupNames[kGroupCount] = {
    "lesson default", "IE: dt, mesh", "mesh, ref. dt",    "IE: Newton > 1", "model, transfer",
    "symplectic",     "static",       "IE: CG tolerance", "BDF2: dt, mesh"};
const unsigned kGroupColours[kGroupCount] = {0xD00000, 0x0072B2, 0x009E73, 0xCC79A7, 0xE69F00,
                                             0x56B4E9, 0x8C8C8C, 0x6A3D9A, 0x111111};

struct Plan {
  std::vector<std::pair<Group, Settings>> configs;
  std::vector<std::pair<std::string, std::vector<int>>> series; ///< name -> config indices
};

/// What to sweep around the lesson's settings (mesh values are cells along the body; the cells
/// across follow at the lesson's aspect).
struct Sweep {
  std::vector<double> dts;                         ///< implicit Euler at the lesson's mesh
  std::vector<int> meshes_default_dt;              ///< at the lesson's dt
  std::vector<int> grid_meshes;                    ///< mesh x dt grid ...
  std::vector<double> grid_dts;                    ///< ... (implicit Euler, one Newton step)
  std::vector<int> meshes_fine_dt;                 ///< at the reference's dt and tolerances
  std::vector<double> symplectic_dts;              ///< symplectic Euler at the lesson's mesh
  std::vector<double> bdf2_dts;                    ///< BDF2 at the lesson's mesh and Newton steps
  std::vector<int> bdf2_grid_meshes;               ///< BDF2 mesh x dt grid ...
  std::vector<double> bdf2_grid_dts;               ///< ... (the lesson's Newton steps)
  std::vector<std::pair<double, int>> bdf2_newton; ///< BDF2 (dt, iterations) at the lesson's mesh
  std::vector<std::pair<double, int>> newton;      ///< (dt, iterations) at the lesson's mesh
  bool models = true; ///< linear (implicit and explicit splines) and neo-hookean
  std::vector<std::pair<std::string, double>> transfers; ///< (scheme, radius / lesson's radius)
  std::vector<int> edges_meshes; ///< meshes with the lesson's radius in edges (if it is)
  std::vector<int> static_meshes;
  double static_dt = 0.04;
  std::vector<double> cg_tols; ///< CG tolerances at the lesson's settings
};

int across(const SceneDef& d, const Settings& def, int na) {
  if (na == def.na) return def.nb;
  return std::max(1, d.across_per_along > 0 ? na / d.across_per_along : def.nb * na / def.na);
}

Plan make_plan(const SceneDef& d, const Settings& def, double radius_m, const Sweep& w,
               const Settings& reference) {
  Plan p;
  // Other meshes keep the lesson's radius in metres (its value at the lesson's own mesh), so that
  // only the discretisation changes; at the lesson's mesh that is the lesson's setting itself.
  auto at_mesh = [&](Settings s, int na) {
    if (na != def.na) {
      s.na = na;
      s.nb = across(d, def, na);
      if (s.radius_unit == "edges") s.radius = radius_m, s.radius_unit = "m";
    }
    return s;
  };
  std::map<std::string, int> index;
  auto add = [&](const std::string& series, Group g, const Settings& s) {
    const std::string key = to_json(d, s).dump();
    auto it = index.find(key);
    int id;
    if (it == index.end()) {
      id = int(p.configs.size());
      index[key] = id;
      p.configs.push_back({g, s});
    } else {
      id = it->second;
    }
    auto ser = std::find_if(p.series.begin(), p.series.end(),
                            [&](const auto& e) { return e.first == series; });
    if (ser == p.series.end()) {
      p.series.push_back({series, {}});
      ser = p.series.end() - 1;
    }
    if (std::find(ser->second.begin(), ser->second.end(), id) == ser->second.end())
      ser->second.push_back(id);
  };
  add("default", kDefault, def);
  add("dt", kDefault, def);
  for (double dt : w.dts) {
    Settings s = def;
    s.dt = dt;
    add("dt", kDtMesh, s);
  }
  add("mesh (default dt)", kDefault, def);
  for (int na : w.meshes_default_dt) add("mesh (default dt)", kDtMesh, at_mesh(def, na));
  for (int na : w.grid_meshes)
    for (double dt : w.grid_dts) {
      Settings s = at_mesh(def, na);
      s.dt = dt;
      add("mesh x dt", kDtMesh, s);
    }
  for (int na : w.meshes_fine_dt) {
    Settings s = at_mesh(def, na);
    s.integrator = reference.integrator;
    s.dt = reference.dt, s.newton = reference.newton, s.newton_tol = reference.newton_tol;
    s.cg_tol = reference.cg_tol;
    add("mesh (reference dt and tolerances)", kFine, s);
  }
  if (!w.newton.empty()) add("newton iterations", kDefault, def);
  for (auto [dt, n] : w.newton) {
    Settings s = def;
    s.dt = dt;
    s.newton = n;
    add("newton iterations", n == 1 ? kDtMesh : kNewton, s);
  }
  for (double dt : w.symplectic_dts) {
    Settings s = def;
    s.integrator = "symplectic-euler";
    s.dt = dt;
    add("symplectic dt", kSymplectic, s);
  }
  // BDF2 (second order): the same Newton steps, tolerances and physics as the lesson; the series
  // "bdf2 dt" gives its order in dt, the grid what a finer mesh at a large step costs.
  for (double dt : w.bdf2_dts) {
    Settings s = def;
    s.integrator = "bdf2";
    s.dt = dt;
    add("bdf2 dt", kBdf2, s);
  }
  for (int na : w.bdf2_grid_meshes)
    for (double dt : w.bdf2_grid_dts) {
      Settings s = at_mesh(def, na);
      s.integrator = "bdf2";
      s.dt = dt;
      add("bdf2 mesh x dt", kBdf2, s);
    }
  for (auto [dt, n] : w.bdf2_newton) {
    Settings s = def;
    s.integrator = "bdf2";
    s.dt = dt;
    s.newton = n;
    add("bdf2 dt, N=" + std::to_string(n), kBdf2, s);
  }
  if (w.models) {
    Settings s = def;
    s.model = "linear";
    add("elasticity model", kModel, s);
    s.implicit_splines = false; // the matrix is then constant: factorised once
    add("elasticity model", kModel, s);
    s = def;
    s.model = "neo-hookean"; // finite-strain, recovers from inversion; a different continuum
    add("elasticity model", kModel, s);
  }
  for (auto [scheme, factor] : w.transfers) {
    Settings s = def;
    s.scheme = scheme;
    s.radius = radius_m * factor;
    s.radius_unit = "m";
    add("transfer scheme and radius", kModel, s);
  }
  if (def.radius_unit == "edges")
    for (int na : w.edges_meshes) {
      Settings s = def; // the lesson's radius in edges, whatever the mesh
      s.na = na;
      s.nb = across(d, def, na);
      add("mesh, radius in edges", kModel, s);
    }
  if (!w.cg_tols.empty()) add("cg tolerance", kDefault, def);
  for (double tol : w.cg_tols) {
    Settings s = def;
    s.cg_tol = tol;
    add("cg tolerance", kCg, s);
  }
  if (d.with_static)
    for (int na : w.static_meshes) {
      Settings s = at_mesh(def, na);
      s.integrator = "static";
      s.dt = w.static_dt;
      add("static", kStatic, s);
    }
  return p;
}

/// The mean edge length of the lesson's own mesh and the radius its binding uses [m].
std::pair<double, double> lesson_scales(const json& lesson, const SceneDef& d) {
  json j = lesson;
  j["outputs"] = json{{"state", false}};
  app::resolve(j, d.file);
  const Scene<2> sc = app::build_scene<2>(j, d.file);
  const Simulation<2> sim = app::make_simulation(sc, d.file);
  return {sc.mesh->mean_edge_length(), sim.splines()[0].binding.radius};
}

json run_scene(const bench::Options& opt, const SceneDef& d, const Sweep& w,
               const std::vector<double>& times, Settings reference, Settings time_reference,
               json& rows_out, json& charts_out) {
  const json lesson = bench::lesson(opt, d.file);
  const Settings def = lesson_settings(d, lesson);
  const auto [edge_m, radius_m] = lesson_scales(lesson, d);
  // The references keep the lesson's physics (model, scheme, radius in metres).
  for (Settings* r : {&reference, &time_reference}) {
    r->model = def.model;
    r->scheme = def.scheme;
    r->radius = radius_m;
    r->radius_unit = "m";
  }
  time_reference.na = def.na;
  time_reference.nb = def.nb;
  const Plan plan = make_plan(d, def, radius_m, w, reference);

  auto run_ref = [&](const char* what, const Settings& s) {
    bench::progress(opt, "accuracy " + d.name + ": " + what + " " + label(d, s));
    const bench::Stopwatch sw;
    RunOut r = simulate(lesson, d, s, times, false);
    bench::progress(opt, "  " + num(sw.seconds()) + " s wall, " + num(r.loop_cpu_s) + " s CPU");
    return r;
  };
  const bench::Stopwatch scene_clock;
  const RunOut ref = run_ref("reference", reference);
  // The time reference: BDF2 at a tiny dt on the lesson's mesh, Richardson-extrapolated,
  // x(dt) + (x(dt) - x(2 dt)) / 3, which removes BDF2's O(dt^2) error term (symplectic Euler
  // at small steps and BDF2 are far more accurate than implicit Euler at the same step: their
  // temporal errors need this).
  RunOut tref = run_ref("time reference", time_reference);
  double richardson_correction = 0;
  {
    Settings coarse = time_reference;
    coarse.dt *= 2;
    const RunOut c = run_ref("time reference (2 dt)", coarse);
    std::vector<double> corr;
    for (size_t t = 0; t < tref.at.size(); ++t) {
      // ~ the O(dt^2) error of the fine run: x(2 dt) - x(dt) ~ 3 C dt^2.
      const Points dx = (tref.at[t].x - c.at[t].x) / 3;
      const Eigen::VectorXd& wv = tref.mesh->vertex_volumes();
      corr.push_back(std::sqrt((dx.colwise().squaredNorm().transpose().array() * wv.array()).sum() /
                               wv.sum()) /
                     (tref.mesh->upper() - tref.mesh->lower()).maxCoeff());
      tref.at[t].x += (tref.at[t].x - c.at[t].x) / 3;
      for (size_t i = 0; i < tref.at[t].p.size(); ++i)
        tref.at[t].p[i] += (tref.at[t].p[i] - c.at[t].p[i]) / 3;
    }
    richardson_correction = rms(corr);
    tref.loop_cpu_s += c.loop_cpu_s;
    tref.loop_s += c.loop_s;
  }

  json j_ref = {{"settings", to_json(d, reference)},
                {"label", label(d, reference)},
                {"vertices", ref.mesh->n_vertices()},
                {"elements", ref.mesh->n_elements()},
                {"h_m", ref.mesh->mean_edge_length()},
                {"radius_m", ref.radius_m},
                {"fallback_points", ref.fallback_points},
                {"wall_time_s", ref.loop_s + ref.bind_s},
                {"time_per_simulated_second", ref.loop_cpu_s / times.back()}};
  json j_tref = {{"settings", to_json(d, time_reference)},
                 {"label", label(d, time_reference)},
                 {"vertices", tref.mesh->n_vertices()},
                 {"richardson", "x(dt) + (x(dt) - x(2 dt)) / 3 (BDF2), dt = " +
                                    num(time_reference.dt) + " s; both runs timed"},
                 {"fine_run_error_estimate", richardson_correction},
                 {"wall_time_s", tref.loop_s + tref.bind_s},
                 {"time_per_simulated_second", tref.loop_cpu_s / times.back()}};
  {
    // How far the two references are apart (the time reference's spatial error) and, for the
    // bar, how close the fine reference is to the analytic strain.
    const Errors e = compare(d, tref, ref);
    j_tref["error_vs_reference"] = {{"displacement", e.disp}, {"length", e.length}};
  }
  std::vector<double> ref_strain;
  for (const auto& sn : ref.at) {
    const Points& p0 = ref.p0[size_t(d.length_spline)];
    const Points& p = sn.p[size_t(d.length_spline)];
    ref_strain.push_back(part_length(p, d.middle_half) / part_length(p0, d.middle_half) - 1);
  }
  j_ref[d.middle_half ? "middle_half_strain" : "strain"] = ref_strain;
  {
    std::vector<double> rms_u;
    for (const auto& sn : ref.at) {
      const Points u = sn.x - ref.mesh->rest();
      const Eigen::VectorXd& wv = ref.mesh->vertex_volumes();
      rms_u.push_back(
          std::sqrt((u.colwise().squaredNorm().transpose().array() * wv.array()).sum() / wv.sum()) /
          (ref.mesh->upper() - ref.mesh->lower()).maxCoeff());
    }
    j_ref["rms_displacement_over_body_size"] = rms_u; // the size of the signal
  }
  if (std::isfinite(d.analytic_middle_strain)) {
    j_ref["analytic_note"] =
        "the analytic strain is the rest equilibrium: static rows meet it to the 1D model's "
        "accuracy; dynamic runs at the last matched time still carry the decaying transient, "
        "whose size is the reference's own analytic_strain_error";
    j_ref["analytic_middle_half_strain"] = d.analytic_middle_strain;
    j_ref["analytic_strain_error"] =
        std::abs(ref_strain.back() - d.analytic_middle_strain) / std::abs(d.analytic_middle_strain);
  }

  // Every configuration.
  json rows = json::array(), unstable = json::array();
  std::vector<int> row_of(plan.configs.size(), -1);
  std::vector<Group> groups;
  std::vector<Settings> row_settings;
  for (size_t c = 0; c < plan.configs.size(); ++c) {
    const auto& [g, s] = plan.configs[c];
    const std::string lab = label(d, s);
    std::string series;
    for (const auto& [name, ids] : plan.series)
      if (std::find(ids.begin(), ids.end(), int(c)) != ids.end())
        series += (series.empty() ? "" : ", ") + name;
    RunOut r;
    try {
      r = simulate(lesson, d, s, times, true);
    } catch (const NumericalError& e) {
      bench::progress(opt, "accuracy " + d.name + ": unstable " + lab);
      unstable.push_back({{"label", lab}, {"settings", to_json(d, s)}, {"error", e.what()}});
      continue;
    }
    const Errors e = compare(d, r, ref);
    json row = {{"scene", d.name},
                {"label", lab},
                {"settings", to_json(d, s)},
                {"series", series},
                {"group", kGroupNames[g]},
                {"is_default", g == kDefault},
                {"vertices", r.mesh->n_vertices()},
                {"elements", r.mesh->n_elements()},
                {"h_m", r.mesh->mean_edge_length()},
                {"radius_m", s.scheme == "barycentric" ? 0.0 : r.radius_m},
                {"fallback_points", r.fallback_points},
                {"steps", r.steps},
                {"factorizations", r.factorizations},
                {"newton_iterations_total", r.newton},
                {"bind_s", r.bind_s},
                {"loop_cpu_s", r.loop_cpu_s},
                {"loop_wall_s", r.loop_s},
                {"timing_runs", r.repeats},
                {"time_per_simulated_second", r.loop_cpu_s / times.back()},
                {"wall_time_per_simulated_second", r.loop_s / times.back()},
                {"displacement_error", {{"at", e.disp}, {"rms_over_times", rms(e.disp)}}},
                {"length_error", {{"at", e.length}, {"rms_over_times", rms(e.length)}}},
                {"error", rms(e.disp)},
                {"final_error", e.disp.back()}};
    // Time discretisation alone: against the tiny-dt run on the same mesh and physics.
    const Settings& tr = time_reference;
    if (s.integrator != "static" && s.na == tr.na && s.nb == tr.nb && s.model == tr.model &&
        s.scheme == tr.scheme && std::abs(r.radius_m - tref.radius_m) < 1e-12) {
      const Errors et = compare(d, r, tref);
      row["temporal_error"] = rms(et.disp);
      row["temporal_error_at"] = et.disp;
    } else {
      row["temporal_error"] = nullptr;
    }
    if (std::isfinite(d.analytic_middle_strain)) {
      const Points& p0 = r.p0[size_t(d.length_spline)];
      const double strain =
          part_length(r.at.back().p[size_t(d.length_spline)], true) / part_length(p0, true) - 1;
      row["middle_half_strain_final"] = strain;
      row["analytic_strain_error"] =
          std::abs(strain - d.analytic_middle_strain) / std::abs(d.analytic_middle_strain);
    }
    bench::progress(opt, "accuracy " + d.name + ": " + lab + ": " +
                             num(r.loop_cpu_s / times.back()) + " s/s, error " + num(rms(e.disp)) +
                             ", length error " + num(rms(e.length)));
    // Only the discretisation differs from the lesson (mesh, dt, integrator, Newton steps): the
    // rows a recommendation may come from. The others change the model the reference solves.
    row["same_physics"] =
        s.model == def.model && s.scheme == def.scheme && std::abs(r.radius_m - radius_m) < 1e-12;
    row_of[c] = int(rows.size());
    rows.push_back(row);
    groups.push_back(g);
    row_settings.push_back(s);
  }
  // A second timing pass, minutes after the first: the minimum of the two is less disturbed by
  // the other work on a shared machine (long runs are steady enough with one).
  for (size_t i = 0; i < rows.size(); ++i) {
    json& row = rows[i];
    if (row["loop_cpu_s"].get<double>() > 2.0) continue;
    const RunOut again = simulate(lesson, d, row_settings[i], times, false);
    const double cpu = std::min(row["loop_cpu_s"].get<double>(), again.loop_cpu_s),
                 wall = std::min(row["loop_wall_s"].get<double>(), again.loop_s);
    row["loop_cpu_s"] = cpu;
    row["loop_wall_s"] = wall;
    row["timing_runs"] = row["timing_runs"].get<int>() + 1;
    row["time_per_simulated_second"] = cpu / times.back();
    row["wall_time_per_simulated_second"] = wall / times.back();
  }
  if (rows.empty())
    throw std::runtime_error("accuracy: every configuration of " + d.name + " failed");

  // Ids are global over scenes (rows_out collects both).
  const int id0 = int(rows_out.size());
  for (size_t i = 0; i < rows.size(); ++i) rows[i]["id"] = id0 + int(i);

  // Pareto fronts: time-averaged error, and error at the last matched time.
  auto fronts = [&](const char* error_key, const char* front_key, const char* factor_key,
                    const std::vector<int>& members) {
    std::vector<double> t, e;
    for (int i : members)
      t.push_back(rows[size_t(i)]["time_per_simulated_second"]),
          e.push_back(rows[size_t(i)][error_key]);
    const std::vector<int> f = pareto_front(t, e);
    json ids = json::array();
    for (int k : f) ids.push_back(rows[size_t(members[size_t(k)])]["id"]);
    for (size_t k = 0; k < members.size(); ++k) {
      json& row = rows[size_t(members[k])];
      const auto [factor, by] = dominance(int(k), t, e);
      row[front_key] = std::find(f.begin(), f.end(), int(k)) != f.end();
      row[factor_key] = factor;
      row[std::string(factor_key) + "_by"] =
          factor > 1 ? json(rows[size_t(members[size_t(by)])]["id"]) : json(nullptr);
    }
    return ids;
  };
  std::vector<int> dynamic, all;
  for (int i = 0; i < int(rows.size()); ++i) {
    all.push_back(i);
    if (groups[size_t(i)] != kStatic) dynamic.push_back(i);
  }
  // The dynamic front leaves the quasi-static rows out: they do not model the transient that
  // the time-averaged error measures. The final-time front has all rows.
  const json front = fronts("error", "on_front", "dominance_factor", dynamic);
  const json final_front = fronts("final_error", "on_final_front", "final_dominance_factor", all);
  for (int i : all)
    if (groups[size_t(i)] == kStatic) {
      rows[size_t(i)]["on_front"] = nullptr;
      rows[size_t(i)]["dominance_factor"] = nullptr;
      rows[size_t(i)]["dominance_factor_by"] = nullptr;
    }

  // Convergence orders.
  json conv = json::array();
  auto add_order = [&](const std::string& name, const std::string& series, const char* value_ptr,
                       const char* error_ptr, const std::string& note) {
    auto it = std::find_if(plan.series.begin(), plan.series.end(),
                           [&](const auto& e) { return e.first == series; });
    if (it == plan.series.end()) return;
    std::vector<std::pair<double, int>> pts; // (value, row)
    for (int c : it->second) {
      const int r = row_of[size_t(c)];
      if (r < 0) continue;
      const json& v = rows[size_t(r)][json::json_pointer(error_ptr)];
      if (!v.is_number()) continue;
      pts.push_back({rows[size_t(r)][json::json_pointer(value_ptr)].get<double>(), r});
    }
    std::sort(pts.begin(), pts.end(), [](auto a, auto b) { return a.first > b.first; });
    if (pts.size() < 2) return;
    std::vector<double> v, e;
    json ids = json::array();
    for (auto [val, r] : pts) {
      v.push_back(val);
      e.push_back(rows[size_t(r)][json::json_pointer(error_ptr)]);
      ids.push_back(rows[size_t(r)]["id"]);
    }
    const auto [succ, fit] = orders(v, e);
    conv.push_back({{"name", name},
                    {"rows", ids},
                    {"value", value_ptr},
                    {"error", error_ptr},
                    {"values", v},
                    {"errors", e},
                    {"successive_orders", succ},
                    {"fitted_order", fit},
                    {"note", note}});
  };
  add_order("dt, implicit Euler", "dt", "/settings/dt", "/temporal_error",
            "temporal error (against the same mesh at a tiny dt), lesson mesh, one Newton step");
  add_order("dt, BDF2", "bdf2 dt", "/settings/dt", "/temporal_error",
            "temporal error (against the same mesh at a tiny dt), lesson mesh and Newton steps");
  add_order("dt, BDF2, 2 Newton steps", "bdf2 dt, N=2", "/settings/dt", "/temporal_error",
            "temporal error (against the same mesh at a tiny dt), lesson mesh, 2 Newton steps");
  add_order("dt, symplectic Euler", "symplectic dt", "/settings/dt", "/temporal_error",
            "temporal error (against the same mesh at a tiny dt), stable steps only");
  add_order("h, at the reference's dt", "mesh (reference dt and tolerances)", "/h_m", "/error",
            "error against the fine reference at the same dt and tolerances: the mesh alone");
  add_order("h, at the default dt", "mesh (default dt)", "/h_m", "/error",
            "error against the fine reference (includes the time error of the default dt)");

  // The lesson default against the front: the dominance factor, and what the sweep offers at no
  // more cost (the smallest error) and at no more error (the least time).
  json defaults;
  auto brief = [](const json& r) {
    return json{{"id", r["id"]},
                {"label", r["label"]},
                {"time_per_simulated_second", r["time_per_simulated_second"]},
                {"error", r["error"]}};
  };
  // Row i against the rows `among`: the largest factor by which one of them is both faster and
  // more accurate, the most accurate at no more time, the fastest at no more error.
  auto against = [&](int i, const std::vector<int>& among) {
    const json& row = rows[size_t(i)];
    const double t0 = row["time_per_simulated_second"], e0 = row["error"];
    double factor = 0;
    int by = -1, best_e = i, best_t = i;
    for (int k : among) {
      if (k == i) continue;
      const json& q = rows[size_t(k)];
      const double t = q["time_per_simulated_second"], e = q["error"];
      if (std::min(t0 / t, e0 / e) > factor) factor = std::min(t0 / t, e0 / e), by = k;
      if (t <= t0 && e < rows[size_t(best_e)]["error"].get<double>()) best_e = k;
      if (e <= e0 && t < rows[size_t(best_t)]["time_per_simulated_second"].get<double>())
        best_t = k;
    }
    json j = {{"dominance_factor", factor},
              {"dominated_by", factor > 1 ? brief(rows[size_t(by)]) : json(nullptr)},
              {"most_accurate_at_no_more_time", brief(rows[size_t(best_e)])},
              {"error_ratio_at_no_more_time", e0 / rows[size_t(best_e)]["error"].get<double>()},
              {"fastest_at_no_more_error", brief(rows[size_t(best_t)])},
              {"time_ratio_at_no_more_error",
               t0 / rows[size_t(best_t)]["time_per_simulated_second"].get<double>()}};
    return j;
  };
  std::vector<int> same_physics;
  for (int i : dynamic)
    if (rows[size_t(i)]["same_physics"]) same_physics.push_back(i);
  for (int i : dynamic)
    if (rows[size_t(i)]["is_default"]) {
      const json& row = rows[size_t(i)];
      defaults = brief(row);
      defaults["on_front"] = row["on_front"];
      defaults["against_all_rows"] = against(i, dynamic);
      defaults["against_same_physics_rows"] = against(i, same_physics);
    }

  // Charts: error against run time, markers by group, the front as a line.
  std::filesystem::create_directories(opt.out_dir + "/accuracy");
  auto chart = [&](const char* error_key, const json& front_ids, const std::string& title,
                   const std::string& y_label, const std::string& file, bool with_static) {
    std::vector<render::Line> lines;
    for (int g = kGroupCount - 1; g >= 0; --g) { // default last: drawn on top
      if (g == kStatic && !with_static) continue;
      render::Line l;
      l.label = kGroupNames[g];
      l.colour = kGroupColours[g];
      l.line = false;
      for (size_t i = 0; i < rows.size(); ++i)
        if (groups[i] == g) {
          l.x.push_back(rows[i]["time_per_simulated_second"]);
          l.y.push_back(rows[i][error_key]);
        }
      if (!l.x.empty()) lines.push_back(l);
    }
    render::Line fl;
    fl.label = "Pareto front";
    fl.colour = 0x222222;
    fl.dashed = true;
    for (const auto& id : front_ids) {
      const json& row = rows[size_t(id.get<int>() - id0)];
      fl.x.push_back(row["time_per_simulated_second"]);
      fl.y.push_back(row[error_key]);
    }
    lines.insert(lines.begin(), fl); // under the markers of its points
    render::ChartOptions co;
    co.title = title;
    co.x_label = "step-loop CPU time per simulated second [s]";
    co.y_label = y_label;
    co.width = 1000;
    co.height = 760;
    const std::string path = opt.out_dir + "/accuracy/" + file;
    render::render_loglog(lines, co, path);
    charts_out.push_back(path);
  };
  std::string times_s;
  for (double t : times) times_s += (times_s.empty() ? "" : ", ") + num(t);
  chart("error", front, d.title + ": error vs run time (RMS, t = " + times_s + " s)",
        "RMS displacement error / body size", d.name + "_error_vs_time.png", false);
  {
    // The order plot: each integrator's temporal error against dt on the lesson's mesh, with
    // slopes 1 and 2 for the eye (through a first-order and a second-order series' largest dt).
    struct Kind {
      const char *series, *name;
      unsigned colour;
      int order;
    };
    const Kind kinds[] = {{"dt", "implicit Euler", kGroupColours[kDtMesh], 1},
                          {"bdf2 dt", "BDF2", kGroupColours[kBdf2], 2},
                          {"bdf2 dt, N=2", "BDF2, 2 Newton steps", 0xCC79A7, 2},
                          {"symplectic dt", "symplectic Euler", kGroupColours[kSymplectic], 1}};
    std::vector<render::Line> lines, guides;
    for (const Kind& k : kinds) {
      auto it = std::find_if(plan.series.begin(), plan.series.end(),
                             [&](const auto& e) { return e.first == k.series; });
      if (it == plan.series.end()) continue;
      std::vector<std::pair<double, double>> pts;
      for (int c : it->second) {
        const int r = row_of[size_t(c)];
        if (r >= 0 && rows[size_t(r)]["temporal_error"].is_number())
          pts.push_back({rows[size_t(r)]["settings"]["dt"], rows[size_t(r)]["temporal_error"]});
      }
      if (pts.size() < 2) continue;
      std::sort(pts.begin(), pts.end());
      render::Line l;
      l.label = k.name;
      l.colour = k.colour;
      l.markers = true;
      for (auto [dt, e] : pts) l.x.push_back(dt), l.y.push_back(e);
      lines.push_back(l);
      render::Line g;
      g.label = k.order == 1 ? "slope 1" : "slope 2";
      g.colour = 0x8C8C8C;
      g.dotted = true;
      const auto [dt1, e1] = pts.back();
      for (auto [dt, e] : pts) g.x.push_back(dt), g.y.push_back(e1 * std::pow(dt / dt1, k.order));
      // One guide per order, through the last series of that order to be second order in
      // fact (BDF2 with 2 Newton steps where the sweep has it: one step is first order on the
      // snake) and through the first first-order one (implicit Euler).
      auto same = std::find_if(guides.begin(), guides.end(),
                               [&](const render::Line& o) { return o.label == g.label; });
      if (same == guides.end())
        guides.push_back(g);
      else if (k.order == 2)
        *same = g;
    }
    if (!lines.empty()) {
      lines.insert(lines.begin(), guides.begin(), guides.end());
      render::ChartOptions co;
      co.title = d.title + ": time error against dt (lesson mesh)";
      co.x_label = "dt [s]";
      co.y_label = "RMS time error / body size";
      co.log_x = co.log_y = true;
      co.width = 1000;
      co.height = 700;
      const std::string path = opt.out_dir + "/accuracy/" + d.name + "_order_dt.png";
      render::render_chart(lines, co, path); // (markers on the measured lines only)
      charts_out.push_back(path);
    }
  }
  if (d.with_static)
    chart("final_error", final_front,
          d.title + ": error at t = " + num(times.back()) + " s vs run time",
          "RMS displacement error / body size", d.name + "_final_error_vs_time.png", true);

  json front_table = json::array();
  for (const auto& id : front) {
    const json& row = rows[size_t(id.get<int>() - id0)];
    front_table.push_back({{"id", id},
                           {"label", row["label"]},
                           {"time_per_simulated_second", row["time_per_simulated_second"]},
                           {"error", row["error"]},
                           {"length_error", row["length_error"]["rms_over_times"]},
                           {"same_physics", row["same_physics"]}});
  }
  for (auto& r : rows) rows_out.push_back(r);
  return {{"name", d.name},
          {"scene", d.file},
          {"body_size_m", (ref.mesh->upper() - ref.mesh->lower()).maxCoeff()},
          {"lesson_mean_edge_m", edge_m},
          {"lesson_radius_m", radius_m},
          {"length_measure", std::string(d.middle_half ? "middle half" : "whole") + " of spline " +
                                 std::to_string(d.length_spline)},
          {"reference", j_ref},
          {"time_reference", j_tref},
          {"front", front},
          {"front_table", front_table},
          {"final_front", final_front},
          {"default", defaults},
          {"convergence", conv},
          {"unstable", unstable},
          {"wall_time_s", scene_clock.seconds()}};
}

json run_accuracy(const bench::Options& opt) {
  SceneDef bar{"bar", "lessons/01-contracting-bar/bar.json", "contracting bar", "nx", "ny"};
  bar.middle_half = true;
  bar.with_static = true;
  bar.analytic_middle_strain = -0.05; // -kappa (1 - alpha) / (E A + kappa), lesson 01
  SceneDef snake{"snake", "lessons/02-bending-snake/snake_bend.json", "bending snake", "n_along",
                 "n_across"};
  snake.across_per_along = 10;
  snake.length_spline = 0; // "left", the contracting side

  std::vector<double> times;
  Settings ref_bar, tref_bar, ref_snake, tref_snake;
  Sweep wb, ws;
  // Reference solver settings: the time step and tolerance given, Newton steps as given, and
  // conjugate gradients to 1e-12.
  // Both references step with BDF2 (second order): their own time error is then far below
  // that of any configuration's.
  auto tight = [](Settings& s, int na, int nb, double dt, int newton) {
    s.integrator = "bdf2";
    s.na = na, s.nb = nb, s.dt = dt, s.newton = newton, s.newton_tol = 1e-10, s.cg_tol = 1e-12;
  };
  if (opt.quick) {
    // A few coarse, short configurations: the same JSON shape in a few seconds.
    times = {0.04, 0.2};
    tight(ref_bar, 40, 4, 2.5e-4, 2);
    tight(tref_bar, 0, 0, 1.25e-4, 2); // the time reference is on the lesson's mesh
    wb.dts = {4e-3, 2e-3};
    wb.meshes_fine_dt = {10, 20};
    wb.symplectic_dts = {1.25e-4};
    wb.bdf2_dts = {4e-3, 2e-3};
    wb.models = false;
    wb.transfers = {{"barycentric", 1.0}};
    wb.static_meshes = {20};
    tight(ref_snake, 60, 6, 5e-4, 2);
    tight(tref_snake, 0, 0, 2.5e-4, 2);
    ws.dts = {4e-3};
    ws.bdf2_dts = {4e-3};
    ws.meshes_fine_dt = {20, 30};
    ws.models = false;
  } else {
    times = {0.04, 0.2, 1.0};
    // The bar: 4x finer (h/4), dt/8. One Newton step: in this suite N = 1, 2, 4 change the bar's
    // error by < 0.3% even at dt = 4 ms, while each step costs a factorisation.
    tight(ref_bar, 160, 16, 1.25e-4, 1);
    tight(tref_bar, 0, 0, 6.25e-5, 2);
    wb.dts = {8e-3, 4e-3, 2e-3, 5e-4, 2.5e-4};
    wb.meshes_default_dt = {10, 20, 80};
    wb.grid_meshes = {20, 80};
    wb.grid_dts = {4e-3, 2e-3, 5e-4};
    wb.meshes_fine_dt = {10, 20, 40, 80};
    wb.symplectic_dts = {2.5e-4, 1.25e-4, 6.25e-5, 3.125e-5};
    wb.bdf2_dts = {8e-3, 4e-3, 2e-3, 1e-3, 5e-4, 2.5e-4};
    wb.bdf2_grid_meshes = {20, 80};
    wb.bdf2_grid_dts = {8e-3, 4e-3, 2e-3};
    wb.bdf2_newton = {{8e-3, 2}, {4e-3, 2}, {2e-3, 2}, {1e-3, 2}};
    wb.newton = {{1e-3, 2}, {1e-3, 4}, {4e-3, 1}, {4e-3, 2}, {4e-3, 4}};
    wb.transfers = {
        {"barycentric", 1.0}, {"average", 1.0}, {"consistent", 0.5}, {"consistent", 2.0}};
    wb.static_meshes = {10, 20, 40, 80, 160};
    wb.cg_tols = {1e-2, 1e-3, 1e-6, 1e-10};
    // The snake: 2.5x finer, dt/4 with two Newton steps. The snake rotates: one linearised step
    // leaves a time error 5x that of two at dt = 1 ms (measured here), so two steps at dt/4 are
    // more accurate than one at dt/8, for the same cost.
    tight(ref_snake, 150, 15, 2.5e-4, 2);
    tight(tref_snake, 0, 0, 1.25e-4, 2);
    ws.dts = {8e-3, 4e-3, 2e-3, 5e-4, 2.5e-4};
    ws.meshes_default_dt = {30, 90};
    ws.grid_meshes = {30, 90};
    ws.grid_dts = {4e-3, 2e-3, 5e-4};
    ws.meshes_fine_dt = {30, 60, 90};
    // The snake's tapered tips have edges of ~2 mm: explicit steps with its Rayleigh damping are
    // stable only below ~1e-6 s. Two attempts document that (they fail within a few steps).
    ws.symplectic_dts = {3.125e-5, 7.8125e-6};
    ws.bdf2_dts = {8e-3, 4e-3, 2e-3, 1e-3, 5e-4, 2.5e-4};
    ws.bdf2_grid_meshes = {30, 90};
    ws.bdf2_grid_dts = {8e-3, 4e-3, 2e-3};
    // With one Newton step of the warped tangent BDF2 is only first order on the turning snake
    // (the step's linearisation error is O(dt^2) a step); converged steps restore order 2.
    ws.bdf2_newton = {{8e-3, 2}, {8e-3, 4}, {4e-3, 2}, {4e-3, 4}, {2e-3, 2}, {1e-3, 2}};
    ws.newton = {{1e-3, 2}, {1e-3, 4}, {4e-3, 1}, {4e-3, 2}, {4e-3, 4}};
    ws.transfers = {
        {"barycentric", 1.0}, {"average", 1.0}, {"consistent", 2.0 / 3.0}, {"consistent", 2.0}};
    ws.edges_meshes = {30, 90};
    ws.cg_tols = {1e-2, 1e-3, 1e-6, 1e-10};
  }
  json rows = json::array(), charts = json::array(), scenes = json::array();
  scenes.push_back(run_scene(opt, bar, wb, times, ref_bar, tref_bar, rows, charts));
  scenes.push_back(run_scene(opt, snake, ws, times, ref_snake, tref_snake, rows, charts));

  json out = {{"benchmark", "accuracy"},
              {"quick", opt.quick},
              {"matched_times", times},
              {"error",
               "RMS over the matched times of the volume-weighted RMS displacement error at the "
               "reference's rest vertices, over the body size"},
              {"final_error", "the same at the last matched time only"},
              {"length_error",
               "|L - L_ref| / L_rest of the measured part of one spline, RMS over the matched "
               "times"},
              {"time", "wall time of the step loop per simulated second (binding excluded)"},
              {"scenes", scenes},
              {"rows", rows},
              {"charts", charts}};
  bench::write_json(opt, "accuracy.json", out);

  json summary = {{"rows", rows.size()}, {"charts", charts.size()}};
  for (const auto& s : scenes) {
    json orders = json::object();
    for (const auto& c : s["convergence"]) orders[c["name"].get<std::string>()] = c["fitted_order"];
    summary[s["name"].get<std::string>()] = {{"default", s["default"]},
                                             {"front_size", s["front"].size()},
                                             {"fitted_orders", orders},
                                             {"unstable", s["unstable"].size()}};
  }
  return summary;
}

} // namespace

ACTSPLINE_BENCH_SUITE(accuracy, "run time against error of the lesson scenes", run_accuracy);
