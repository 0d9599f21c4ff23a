#include "app/run.hpp"

#include "app/outputs.hpp"
#include "app/scene_io.hpp"
#include "core/spline_forces.hpp"

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <sstream>
#include <unistd.h>

namespace actspline::app {

template <int D> using Vec = typename Simplex<D>::Vec;

void write_atomically(const std::string& path, const std::string& text) {
  write_file_atomically(path, [&](const std::string& tmp) {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out << text;
    out.flush();
    if (!out) throw std::runtime_error(errno ? std::strerror(errno) : "the stream failed");
  });
}

namespace {

/// 3 significant digits, for messages.
std::string short_number(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.3g", v);
  return b;
}

template <class M> json columns(const M& X) {
  json a = json::array();
  for (Eigen::Index j = 0; j < X.cols(); ++j) {
    json c = json::array();
    for (Eigen::Index d = 0; d < X.rows(); ++d) c.push_back(X(d, j));
    a.push_back(std::move(c));
  }
  return a;
}

template <class V> json vector(const V& v) {
  json a = json::array();
  for (Eigen::Index i = 0; i < v.size(); ++i) a.push_back(v[i]);
  return a;
}

// Strain of the middle half of a spline: |p_{3n/4} - p_{n/4}| over its rest value, minus 1.
// Away from the ends, where point loads concentrate (DESIGN.md §1).
template <int D>
double middle_strain(const typename Simplex<D>::Points& p, const typename Simplex<D>::Points& p0) {
  const int n = int(p.cols()) - 1, a = n / 4, b = (3 * n) / 4;
  if (b <= a) return 0.0;
  double l = 0, l0 = 0;
  for (int i = a; i < b; ++i) {
    l += (p.col(i + 1) - p.col(i)).norm();
    l0 += (p0.col(i + 1) - p0.col(i)).norm();
  }
  return l / l0 - 1;
}

} // namespace

// How the Newton solves of one kind ended (static steps, or iterated implicit steps): counts and
// the largest relative residuals and round-off floors, for report.json and the warnings.
struct SolveTally {
  long steps = 0, not_converged = 0, at_floor = 0;
  double residual = 0;        // the largest final relative residual
  double capped_residual = 0; // ... of the solves stopped at their cap
  double floor_residual = 0;  // ... of the solves stopped at their floor
  double floor = 0;           // the largest relative round-off floor
  int max_load_steps = 1;     // static: the most load increments a solve needed
  int capped_load_steps = 1;  // ... of the solves that did not converge
  long discarded = 0;         // static: Newton steps of automatic load stepping's failed tries
  template <class Status> void add(const Status& ls) {
    ++steps;
    max_load_steps = std::max(max_load_steps, ls.load_steps);
    discarded += ls.discarded_iterations;
    if (!ls.converged)
      ++not_converged, capped_residual = std::max(capped_residual, ls.residual),
                       capped_load_steps = std::max(capped_load_steps, ls.load_steps);
    if (ls.converged && ls.at_floor)
      ++at_floor, floor_residual = std::max(floor_residual, ls.residual);
    residual = std::max(residual, ls.residual);
    floor = std::max(floor, ls.floor);
  }
  json to_json(double tolerance) const {
    return {{"steps", steps},
            {"converged", steps - not_converged},
            {"at_round_off_floor", at_floor},
            {"not_converged", not_converged},
            {"max_residual", residual},
            {"max_round_off_floor", floor},
            {"tolerance", tolerance}};
  }
  /// "<counted> stopped at their residual's round-off floor (...)", for at_floor > 0.
  std::string floor_warning(const std::string& counted, double tolerance) const {
    return counted + " stopped at their residual's round-off floor (relative residual up to " +
           short_number(floor_residual) + ", floor up to " + short_number(floor) +
           ") above integrator/newton_tolerance = " + short_number(tolerance) +
           ": forces computed from positions of this size are not more exact than that";
  }
};

template <int D> json solver_report(const Simulation<D>& sim) {
  const auto& tm = sim.timing();
  const double per = sim.steps() > 0 ? 1e3 / double(sim.steps()) : 0.0;
  return {{"factorizations", tm.factorizations},
          {"solves", tm.solves},
          {"newton_iterations", tm.newton_iterations},
          {"cg_solves", tm.cg_solves},
          {"cg_iterations", tm.cg_iterations},
          {"cg_failures", tm.cg_failures},
          {"limit_solves", tm.limit_solves},
          {"ms_per_step",
           {{"elements", tm.elements_s * per},
            {"assembly", tm.assembly_s * per},
            {"factorization", tm.factor_s * per},
            {"solve", tm.solve_s * per}}}};
}

template <int D> json metrics(const Simulation<D>& sim) {
  json m;
  m["time"] = sim.time();
  m["linear_momentum"] = vector(sim.linear_momentum());
  const Eigen::VectorXd L = sim.angular_momentum();
  m["angular_momentum"] = D == 2 ? json(L[0]) : vector(L);
  m["kinetic_energy"] = sim.kinetic_energy();
  m["elastic_energy"] = sim.elastic_energy();
  m["spline_energy"] = sim.spline_energy();
  // Kinetic + elastic + spline energy + the mesh's potential in gravity, -sum m_j g . (x_j - X_j):
  // conserved by the exact flow of a scene without damping (Rayleigh or the splines'), friction,
  // loads or bones, at constant activation (lesson 11 measures what the integrators lose of it).
  // Loads, bones' gravity and the force fields' energy are not in it.
  double gravity_potential = 0;
  if (sim.spec().gravity.squaredNorm() > 0)
    gravity_potential = -(sim.spec().gravity.transpose() *
                          ((sim.x() - sim.mesh().rest()) * sim.masses().asDiagonal()))
                             .sum();
  m["mechanical_energy"] =
      sim.kinetic_energy() + sim.elastic_energy() + sim.spline_energy() + gravity_potential;
  m["max_displacement"] = sim.max_displacement();
  // Where the body is (a crawl's distance, lesson 10): the vertices' mass-weighted mean
  // position (lumped masses; a bone's own mass is not in them).
  const auto& mass = sim.masses();
  m["centre_of_mass"] = vector(Vec<D>(sim.x() * mass / std::max(mass.sum(), 1e-300)));
  m["inverted_elements"] = sim.inverted_elements();
  json lengths = json::array();
  for (int s = 0; s < int(sim.splines().size()); ++s) {
    const auto& sp = sim.splines()[s];
    const double rest = sp.coef.l0.sum(), now = sim.spline_length(s);
    // The springs' tension k_i (l_i - alpha_i l0_i) [N] (eq. 4 without its damping term):
    // positive pulls the segment's ends together.
    const auto P = sim.spline_points(s);
    double t_min = 0, t_max = 0;
    for (Eigen::Index i = 0; i < sp.coef.l0.size(); ++i) {
      const double l = (P.col(i + 1) - P.col(i)).norm();
      const double t = sp.coef.k[i] * (l - sp.alpha[i] * sp.coef.l0[i]);
      t_min = i == 0 ? t : std::min(t_min, t), t_max = i == 0 ? t : std::max(t_max, t);
    }
    lengths.push_back(
        {{"name", sp.name},
         {"rest_length", rest},
         {"length", now},
         {"strain", now / rest - 1},
         {"middle_half_strain", middle_strain<D>(sim.spline_points(s), sp.binding.p0)},
         {"alpha_mean", sp.alpha.mean()},
         {"alpha_min", sp.alpha.minCoeff()},
         {"tension_min", t_min},
         {"tension_max", t_max},
         {"energy", spline_energy<D>(P, sp.coef, sp.alpha)}});
  }
  m["splines"] = lengths;
  if (const auto* sk = sim.skeleton()) {
    // Joint angles [deg]: a hinge's (0 at rest), a 3D ball joint's bone axis against its cone
    // axis, and its elevation (the angle of the bone axis above the plane normal to up: against
    // gravity when there is gravity, else +y).
    constexpr double deg = 180 / 3.14159265358979323846;
    Vec<D> up = Vec<D>::Unit(1);
    if (sim.spec().gravity.norm() > 0) up = -sim.spec().gravity.normalized();
    json bones = json::array();
    for (int b = 0; b < sk->n_bones(); ++b) {
      const auto type = sk->spec(b).joint.type;
      json jb = {{"name", sk->spec(b).name}, {"joint", name<D>(type)}};
      if (type == JointSpec<D>::Type::Hinge || (D == 2 && type == JointSpec<D>::Type::Ball))
        jb["angle"] = sk->angle(b) * deg;
      const Vec<D> axis = sk->bone_axis(b);
      if (axis.norm() > 0) {
        jb["axis"] = vector(axis);
        jb["elevation"] = std::asin(std::clamp(axis.dot(up), -1.0, 1.0)) * deg;
        if constexpr (D == 3)
          if (type == JointSpec<D>::Type::Ball) jb["cone_angle"] = sk->cone_angle_now(b) * deg;
      }
      jb["pivot"] = vector(sk->pivot(b));
      bones.push_back(jb);
    }
    m["bones"] = bones;
  }
  return m;
}

json mesh_json(const MeshInfo& m) {
  json j = {{"generator", m.generator}, {"seconds", m.seconds}};
  if (!m.cache_file.empty()) j["cache"] = {{"file", m.cache_file}, {"hit", m.from_cache}};
  if (!m.skipped.empty())
    j["skipped_elements"] = {
        {"points", m.skipped[0]}, {"lines", m.skipped[1]}, {"triangles", m.skipped[2]}};
  if (m.has_quality)
    j["quality"] = {{"min_dihedral_deg", m.min_dihedral},
                    {"p01_dihedral_deg", m.p01_dihedral},
                    {"max_dihedral_deg", m.max_dihedral},
                    {"worst_radius_ratio", m.worst_radius_ratio},
                    {"worst_tet", m.worst_tet}};
  return j;
}

template <int D> json state(const Simulation<D>& sim) {
  json s;
  s["time"] = sim.time();
  s["steps"] = sim.steps();
  s["positions"] = columns(sim.x());
  s["velocities"] = columns(sim.v());
  s["rest_positions"] = columns(sim.mesh().rest());
  s["elements"] = columns(sim.mesh().elements()); // D+1 vertex indices each
  json sp = json::array();
  for (int i = 0; i < int(sim.splines().size()); ++i)
    sp.push_back({{"name", sim.splines()[i].name}, {"points", columns(sim.spline_points(i))}});
  s["splines"] = sp;
  return s;
}

template <int D>
json run(const LoadedScene<D>& scene, const std::string& file, const RunOptions& opt) {
  using Clock = std::chrono::steady_clock;
  const auto t_setup = Clock::now();
  Simulation<D> sim = make_simulation(scene, file);
  const double bind_s = std::chrono::duration<double>(Clock::now() - t_setup).count();
  const long steps = opt.steps >= 0 ? opt.steps : scene.steps;
  const bool progress = opt.progress && ::isatty(STDERR_FILENO);

  json report;
  report["scene"] = scene.name;
  report["file"] = file;
  report["dimension"] = D;
  report["vertices"] = scene.mesh->n_vertices();
  report["elements"] = scene.mesh->n_elements();
  // The body's rest measure: area [m^2] in 2D (times the thickness for a volume), volume [m^3]
  // in 3D: a polygonal section is smaller than its circle (lesson 08).
  report["rest_measure"] = scene.mesh->volumes().sum();
  report["integrator"] = name(scene.spec.integrator);
  report["dt"] = scene.spec.dt;
  json splines = json::array();
  for (const auto& s : sim.splines()) {
    int nmin = 1 << 30, nmax = 0;
    double nsum = 0;
    json points = json::array();
    for (const auto& p : s.binding.points) {
      nmin = std::min(nmin, p.neighbourhood), nmax = std::max(nmax, p.neighbourhood);
      nsum += p.neighbourhood;
      json pj = {{"element", p.element}, {"neighbourhood", p.neighbourhood}};
      if (p.fallback) pj["fallback"] = true;
      if (p.snapped > 0) pj["snapped"] = p.snapped;
      points.push_back(pj);
    }
    splines.push_back({{"name", s.name},
                       {"segments", s.coef.l0.size()},
                       {"scheme", name(s.binding.scheme)},
                       {"radius", s.binding.radius},
                       {"fallbacks", s.binding.fallbacks()},
                       {"snapped", s.binding.snapped()},
                       {"neighbourhood",
                        {{"min", nmin}, {"mean", nsum / s.binding.points.size()}, {"max", nmax}}},
                       {"binding", points}});
  }
  report["splines"] = splines;

  json series = json::array();
  auto record = [&] {
    json m = metrics(sim);
    series.push_back(std::move(m));
  };
  const int every = scene.outputs.series_every;
  if (every > 0) record();
  // Figure outputs: only when the scene asks for some (otherwise observe() returns at once and
  // nothing is drawn).
  OutputRenderer<D> renderer(scene, file, opt.out_dir);
  std::string failure;
  try {
    renderer.observe(sim);
  } catch (const NumericalError& e) {
    failure = e.what();
  }

  const auto t0 = Clock::now();
  auto last_print = t0;
  SolveTally statics; // the static steps' Newton solves
  // Implicit steps that iterate Newton to a tolerance (more than one iteration, or the line
  // search) and stopped at integrator/newton_iterations without reaching it. (One iteration is
  // the linearised step by design: no tolerance to miss.)
  const bool newton = implicit_dynamics(scene.spec.integrator) &&
                      (scene.spec.newton_iterations > 1 || scene.spec.newton_line_search);
  SolveTally newtons;   // ... the iterated implicit steps'
  double control_s = 0; // in the scene's controller (letters' poses, joint targets)
  auto observe = [&](long done) {
    if constexpr (D == 2) {
      if (opt.observe2) opt.observe2(sim, done, steps);
    } else {
      if (opt.observe3) opt.observe3(sim, done, steps);
    }
  };
  observe(0);
  try {
    for (long i = 0; i < steps && failure.empty(); ++i) {
      if (opt.cancel && opt.cancel->load(std::memory_order_relaxed))
        throw Cancelled("cancelled at step " + std::to_string(i) + " of " + std::to_string(steps));
      if (scene.control) {
        const auto tc = Clock::now();
        scene.control(sim);
        control_s += std::chrono::duration<double>(Clock::now() - tc).count();
      }
      sim.step();
      // (Counted here, not from sim.steps(): the energy guard can wind that back.)
      if (scene.spec.integrator == Integrator::Static) statics.add(sim.last_solve());
      if (newton) newtons.add(sim.last_solve());
      if (every > 0 && (i + 1) % every == 0) record();
      renderer.observe(sim);
      observe(i + 1);
      if (progress) {
        const auto now = Clock::now();
        if (now - last_print > std::chrono::milliseconds(200)) {
          std::fprintf(stderr, "\r%s: step %ld/%ld, t = %.4g s", scene.name.c_str(), i + 1, steps,
                       sim.time());
          last_print = now;
        }
      }
    }
  } catch (const NumericalError& e) {
    failure = e.what();
  }
  const double wall = std::chrono::duration<double>(Clock::now() - t0).count();
  if (progress) std::fprintf(stderr, "\r%*s\r", 60, "");

  report["steps"] = sim.steps();
  report["time"] = sim.time();
  report["bind_s"] = bind_s;
  report["wall_time_s"] = wall;
  const auto& tm = sim.timing();
  json stage_ms;
  const double per = sim.steps() > 0 ? 1e3 / double(sim.steps()) : 0.0;
  double accounted = 0;
  for (int s = 0; s < kStageCount; ++s) {
    if (tm.calls[s] == 0) continue;
    stage_ms[kStageNames[s]] = tm.seconds[s] * per;
    accounted += tm.seconds[s];
  }
  // "control": the scene's controller between steps (the joint targets solve their poses in
  // the first call). "rest": everything in the loop that no stage claims (recording, progress,
  // bookkeeping), but not rendering, which report["rendering"] times on its own.
  if (scene.control) stage_ms["control"] = control_s * per;
  stage_ms["rest"] = std::max(0.0, wall - accounted - control_s - renderer.loop_seconds()) * per;
  report["stage_ms"] = stage_ms;
  report["solver"] = solver_report(sim);
  if (statics.steps > 0) {
    report["solver"]["static"] = statics.to_json(scene.spec.newton_tolerance);
    report["solver"]["static"]["max_load_steps"] = statics.max_load_steps;
    report["solver"]["static"]["discarded_newton_iterations"] = statics.discarded;
  }
  if (newton) report["solver"]["newton"] = newtons.to_json(scene.spec.newton_tolerance);
  json skipped = json::array();
  for (auto& [what, why] : sim.skipped()) skipped.push_back({{"stage", what}, {"why", why}});
  bool rigid = false;
  for (const auto& f : sim.force_fields()) rigid = rigid || std::string(f->name()) == "rigid_world";
  if (!rigid)
    skipped.push_back(
        {{"stage", "rigid_world"}, {"why", "the scene has no rigid bodies: no Box2D world"}});
  json fields = json::array();
  for (const auto& f : sim.force_fields()) fields.push_back(f->name());
  report["force_fields"] = fields;
  if (scene.report) report.update(json::parse(scene.report(sim)));
  report["mesh"] = mesh_json(scene.mesh_info);

  // A run never succeeds quietly with a doubtful answer: these go to the console and the report.
  json warnings = report.contains("warnings") ? report["warnings"] : json::array();
  const json final_metrics = metrics(sim);
  if (const int inv = final_metrics["inverted_elements"]; inv > 0)
    warnings.push_back(std::to_string(inv) + " inverted element(s) at the end of the run");
  if (!scene.mesh_info.skipped.empty()) {
    const auto& k = scene.mesh_info.skipped;
    if (k[0] + k[1] + k[2] > 0)
      warnings.push_back("the mesh file's lower-dimensional elements were skipped: " +
                         std::to_string(k[0]) + " point(s), " + std::to_string(k[1]) + " line(s)" +
                         (D == 3 ? ", " + std::to_string(k[2]) + " triangle(s)" : std::string()) +
                         " (report mesh/skipped_elements)");
  }
  for (const auto& s : sim.splines())
    if (s.binding.fallbacks() > 0)
      warnings.push_back("spline " + s.name + ": " + std::to_string(s.binding.fallbacks()) +
                         " point(s) fell back to barycentric transfer (no neighbourhood within "
                         "the radius)");
  const double tol = scene.spec.newton_tolerance;
  if (statics.not_converged > 0)
    warnings.push_back(std::to_string(statics.not_converged) + " static step(s) stopped at " +
                       std::to_string(scene.spec.static_iterations) +
                       " Newton iterations (integrator/static_iterations) before converging "
                       "(relative residual up to " +
                       short_number(statics.capped_residual) +
                       ", integrator/newton_tolerance = " + short_number(tol) + ")" +
                       (statics.capped_load_steps > 1 || statics.discarded > 0
                            ? "; automatic load stepping (integrator/load_steps) kept the "
                              "closest of its tries, in " +
                                  std::to_string(statics.capped_load_steps) + " increment(s)"
                            : ""));
  if (statics.at_floor > 0)
    warnings.push_back(
        statics.floor_warning(std::to_string(statics.at_floor) + " static step(s)", tol));
  if (newtons.not_converged > 0)
    warnings.push_back(
        std::to_string(newtons.not_converged) + " of " + std::to_string(newtons.steps) +
        " implicit step(s) stopped at " + std::to_string(scene.spec.newton_iterations) +
        " Newton iterations (integrator/newton_iterations) above the tolerance "
        "integrator/newton_tolerance = " +
        short_number(tol) + " (relative residual up to " + short_number(newtons.capped_residual) +
        "; with approximate tangents Newton converges linearly: more iterations, "
        "a larger tolerance, or integrator/spline_jacobian = exact)");
  if (newtons.at_floor > 0)
    warnings.push_back(newtons.floor_warning(std::to_string(newtons.at_floor) + " of " +
                                                 std::to_string(newtons.steps) +
                                                 " implicit step(s)",
                                             tol));
  // (A failed run says one line, its failure; the warnings are in its report.)
  if (failure.empty())
    for (const auto& w : warnings)
      std::fprintf(stderr, "actspline: warning: %s: %s\n",
                   (opt.console_name.empty() ? file : opt.console_name).c_str(),
                   w.get<std::string>().c_str());
  report["warnings"] = warnings;
  renderer.finish(sim, report, skipped);
  report["skipped"] = skipped;
  report["metrics"] = final_metrics;
  if constexpr (D == 2) {
    if (opt.final_snapshot2) opt.final_snapshot2(snapshot(sim, scene.name));
  } else {
    if (opt.final_snapshot3) opt.final_snapshot3(snapshot(sim, scene.name));
  }
  if (every > 0) report["series"] = series;
  report["status"] = failure.empty() ? "ok" : "failed";
  if (!failure.empty()) report["error"] = failure;

  // The pair: the state first, the report last (the commit record), both with the run id; a
  // run without a state removes an older run's (app/output_dir.hpp).
  if (!opt.run_id.empty()) report["run_id"] = opt.run_id;
  if (const double peak = peak_resident_bytes(); peak > 0) report["peak_memory_bytes"] = peak;
  if (!opt.removed_temporaries.empty()) report["removed_temporaries"] = opt.removed_temporaries;
  if (scene.outputs.state || !failure.empty()) {
    json st = state(sim);
    if (!opt.run_id.empty()) st["run_id"] = opt.run_id;
    write_atomically(opt.out_dir + "/state.json", st.dump(1) + "\n");
  } else {
    std::error_code ec;
    std::filesystem::remove(opt.out_dir + "/state.json", ec);
  }
  write_atomically(opt.out_dir + "/report.json", report.dump(2) + "\n");
  if (!failure.empty()) throw NumericalError(failure);
  return report;
}

double peak_resident_bytes() {
  // VmHWM: the high-water mark of this process image's resident set (not inherited through
  // fork and exec, unlike getrusage's ru_maxrss).
  std::ifstream in("/proc/self/status");
  for (std::string line; std::getline(in, line);)
    if (line.rfind("VmHWM:", 0) == 0) return 1024.0 * std::atof(line.c_str() + 6); // kB
  return 0;
}

std::string summary(const json& r) {
  std::ostringstream os;
  os << std::setprecision(3);
  const json& m = r["metrics"];
  for (const auto& s : m["splines"])
    os << "  spline " << s["name"].get<std::string>() << ": strain " << s["strain"].get<double>()
       << " (middle half " << s["middle_half_strain"].get<double>() << "), alpha mean "
       << s["alpha_mean"].get<double>() << "\n";
  double p2 = 0;
  for (const auto& c : m["linear_momentum"]) p2 += c.get<double>() * c.get<double>();
  double l2 = 0;
  if (m["angular_momentum"].is_array())
    for (const auto& c : m["angular_momentum"]) l2 += c.get<double>() * c.get<double>();
  else
    l2 = m["angular_momentum"].get<double>() * m["angular_momentum"].get<double>();
  os << "  body: kinetic energy " << m["kinetic_energy"].get<double>() << " J, |momentum| "
     << std::sqrt(p2) << " kg m/s, |angular momentum| " << std::sqrt(l2)
     << " kg m^2/s, max displacement " << m["max_displacement"].get<double>() << " m, "
     << m["inverted_elements"].get<int>() << " inverted element(s)\n";
  long fallbacks = 0;
  for (const auto& s : r["splines"]) fallbacks += s["fallbacks"].get<long>();
  const json& v = r["solver"];
  os << "  transfer: " << fallbacks << " fallback(s); solver: " << v.value("factorizations", 0)
     << " factorisation(s), " << v.value("solves", 0) << " solve(s), "
     << v.value("newton_iterations", 0) << " Newton iteration(s), " << v.value("cg_iterations", 0)
     << " CG iteration(s), " << v.value("cg_failures", 0) << " CG failure(s)\n";
  const size_t w = r.contains("warnings") ? r["warnings"].size() : 0;
  os << "  " << (w == 0 ? std::string("no warnings") : std::to_string(w) + " warning(s), above")
     << "\n";
  return os.str();
}

template json run<2>(const LoadedScene<2>&, const std::string&, const RunOptions&);
template json run<3>(const LoadedScene<3>&, const std::string&, const RunOptions&);
template json solver_report<2>(const Simulation<2>&);
template json solver_report<3>(const Simulation<3>&);
template json metrics<2>(const Simulation<2>&);
template json metrics<3>(const Simulation<3>&);
template json state<2>(const Simulation<2>&);
template json state<3>(const Simulation<3>&);

} // namespace actspline::app
