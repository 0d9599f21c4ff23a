// Suite `skips`: what each skip of DESIGN.md §3 saves, measured as time per step with the skip
// and with the work forced back in, on the same scene, and whether the skip changes the results.
//
//  - factor_reuse: a linear material at a fixed dt factorises M + hC + h^2 K once. Forced off by
//    a force field that reports (all-zero) Jacobian blocks: the simulation then re-assembles and
//    re-factorises every step, with a matrix whose values are identical, so the results must be
//    bitwise identical. Both runs carry the field (the reference one without Jacobians), so the
//    difference is the re-assembly and factorisation alone. For comparison, the same scene with
//    a co-rotational material of the same stiffness (re-assembles by design; not identical).
//  - inactive_spline: SplineSpec::inactive = Off against Spring for a spline that contracts for
//    the first 20% of the run and then rests at alpha = 1. Off is a relaxed muscle (no force);
//    Spring is eq. 4 as written (the spring at alpha = 1 still resists length changes), so the
//    skip changes the physics by design: how much is reported.
//  - no_rigid_world: a scene without a rigid world against the same scene with a Box2D world
//    (src2d::RigidWorld) holding one static box 100 m away: the world is queried and stepped
//    every step but never touches the body. Also the bare force-field hook (a field that does
//    nothing). Results must be bitwise identical.
//  - no_outputs: the lesson scene through app::run with no figure outputs against frames every
//    step. Rendering only reads the simulation, so the final states must be identical.
//
// Writes DIR/skips.json. Times are medians over steps (app::run: wall time over steps) from one
// run on a shared machine; `ratio` = time without the skip / time with it.
#include "bench/bench.hpp"

#include "app/run.hpp"
#include "app/scene_io.hpp"
#include "src2d/rigid_world.hpp"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

using namespace actspline;
using namespace actspline::app;

namespace {

using bench::Quartiles;
using bench::quartiles;
using Points = Simplex<2>::Points;

// A force field that does nothing: no force and (by default) no Jacobian blocks.
struct NullField : ForceField<2> {
  const char* name() const override { return "null"; }
  void add_forces(const Points&, const Points&, Points&) const override {}
};

// Reports Jacobian blocks that are all zero: the implicit matrix is re-assembled and
// re-factorised every step (its values do not change), which disables the factor reuse of a
// linear material without changing a single number of the result.
struct ZeroJacobianField : NullField {
  bool add_vertex_jacobians(const Points&, const Points&, std::vector<Mat>&,
                            std::vector<Mat>&) const override {
    return true;
  }
};

json bar(const bench::Options& opt, int nx, bool linear_explicit) {
  json j = bench::lesson(opt, "lessons/01-contracting-bar/bar.json");
  j["mesh"]["nx"] = nx;
  j["mesh"]["ny"] = std::max(2, nx / 10);
  j["splines"][0]["segments"] = 99; // a 100-point spline
  j["outputs"] = json::object();
  if (linear_explicit) {
    j["material"]["model"] = "linear";
    j["integrator"]["implicit_splines"] = false;
    j["integrator"]["dt"] = 1e-4;
  }
  return j;
}

Scene<2> build(json j, const std::string& file) {
  resolve(j, file);
  return build_scene<2>(j, file);
}

struct Timed {
  std::vector<double> step_ms;
  Points x, v;
  long factorizations = 0;
  double max_spline_force = 0; // largest |f_i| seen in the steps flagged by `watch`
};

// Steps `sim` n times; before_step(i) may change the simulation; watch(i) says whether step i
// counts for max_spline_force.
template <class Before, class Watch>
Timed time_steps(Simulation<2>& sim, long n, Before before_step, Watch watch) {
  Timed r;
  r.step_ms.reserve(n);
  for (long i = 0; i < n; ++i) {
    before_step(i);
    const bench::Stopwatch sw;
    sim.step();
    r.step_ms.push_back(1e3 * sw.seconds());
    if (watch(i))
      for (const auto& s : sim.splines())
        r.max_spline_force = std::max(r.max_spline_force, s.f.colwise().norm().maxCoeff());
  }
  r.x = sim.x(), r.v = sim.v();
  r.factorizations = sim.timing().factorizations;
  return r;
}
Timed time_steps(Simulation<2>& sim, long n) {
  return time_steps(
      sim, n, [](long) {}, [](long) { return false; });
}

json side(const Quartiles& q, long steps, long factorizations = -1) {
  json j = {{"step_ms", bench::to_json(q)}, {"steps", steps}};
  if (factorizations >= 0) j["factorizations"] = factorizations;
  return j;
}

// Largest absolute difference and whether the two are bitwise identical.
json difference(const Points& xa, const Points& va, const Points& xb, const Points& vb,
                bool must_match) {
  const double dx = (xa - xb).cwiseAbs().maxCoeff(), dv = (va - vb).cwiseAbs().maxCoeff();
  const bool bitwise = (xa.array() == xb.array()).all() && (va.array() == vb.array()).all();
  return {{"must_match", must_match},
          {"max_abs_diff_x", dx},
          {"max_abs_diff_v", dv},
          {"bitwise_identical", bitwise},
          {"identical", dx <= 1e-12 && dv <= 1e-12}};
}

json entry(const std::string& name, const std::string& what, const std::string& scene,
           const json& with, const json& without, const json& physics) {
  const double a = with["step_ms"]["median"], b = without["step_ms"]["median"];
  return {{"name", name},
          {"what", what},
          {"scene", scene},
          {"with_skip", with},
          {"without_skip", without},
          {"ratio", b / a},
          {"saving_ms_per_step", b - a},
          {"physics", physics}};
}

void report(const bench::Options& opt, const json& e) {
  if (!opt.progress) return;
  std::fprintf(stderr, "  %-16s with %9.4f ms  without %9.4f ms  ratio %6.2f  %s\n",
               e["name"].get<std::string>().c_str(),
               e["with_skip"]["step_ms"]["median"].get<double>(),
               e["without_skip"]["step_ms"]["median"].get<double>(), e["ratio"].get<double>(),
               e["physics"]["must_match"].get<bool>()
                   ? (e["physics"]["identical"].get<bool>() ? "identical" : "DIFFERENT")
                   : "differs by design");
}

json factor_reuse(const bench::Options& opt) {
  const int nx = opt.quick ? 20 : 160;
  const long steps = opt.quick ? 10 : 500;
  const Scene<2> sc = build(bar(opt, nx, true), "factor_reuse");
  Simulation<2> a = make_simulation(sc, "factor_reuse");
  a.add_force_field(std::make_shared<NullField>());
  const Timed ta = time_steps(a, steps);
  Scene<2> sb = sc;
  sb.spec.refactor = SimulationSpec<2>::Refactor::Always; // no conjugate-gradient shortcut
  Simulation<2> b = make_simulation(sb, "factor_reuse");
  b.add_force_field(std::make_shared<ZeroJacobianField>());
  const Timed tb = time_steps(b, steps);
  // Alternative: a co-rotational material of the same stiffness re-assembles by design.
  json jc = bar(opt, nx, true);
  jc["material"]["model"] = "corotational";
  const Scene<2> scc = build(jc, "factor_reuse_corotational");
  Simulation<2> c = make_simulation(scc, "factor_reuse_corotational");
  const Timed tc = time_steps(c, steps);
  json phys = difference(ta.x, ta.v, tb.x, tb.v, true);
  const Quartiles qc = quartiles(tc.step_ms);
  phys["corotational_same_stiffness"] = {
      {"step_ms", bench::to_json(qc)},
      {"factorizations", tc.factorizations},
      {"ratio_to_reuse", qc.median / quartiles(ta.step_ms).median},
      {"max_abs_diff_x_to_linear", (tc.x - ta.x).cwiseAbs().maxCoeff()},
      {"max_displacement", (ta.x - sc.mesh->rest()).cwiseAbs().maxCoeff()}};
  return entry("factor_reuse",
               "linear material at fixed dt: factorise once (skip) vs re-assemble and "
               "re-factorise every step, forced by a force field reporting all-zero Jacobian "
               "blocks (same matrix values)",
               "bar nx=" + std::to_string(nx) + ", " + std::to_string(sc.mesh->n_vertices()) +
                   " vertices, linear, implicit Euler, explicit splines, dt = 1e-4 s",
               side(quartiles(ta.step_ms), steps, ta.factorizations),
               side(quartiles(tb.step_ms), steps, tb.factorizations), phys);
}

json inactive_spline(const bench::Options& opt) {
  const int nx = opt.quick ? 20 : 80;
  const long steps = opt.quick ? 20 : 1000, active = steps / 5;
  json j = bar(opt, nx, false);
  j["splines"][0]["activation"] = {{"type", "constant"}, {"alpha", 1.0}};
  Scene<2> sc = build(j, "inactive_spline");
  // alpha is set from outside (set_alpha): the automatic energy bound follows the activation
  // only at its checks, which may all fall after the release; the guard is off for this pair.
  sc.spec.energy_limit = -1;
  const Eigen::VectorXd contract = Eigen::VectorXd::Constant(1, 0.9),
                        rest = Eigen::VectorXd::Constant(1, 1.0);
  Timed t[2];
  std::vector<double> length[2];
  for (int off = 0; off < 2; ++off) {
    sc.spec.splines[0].inactive =
        off ? SplineSpec<2>::Inactive::Off : SplineSpec<2>::Inactive::Spring;
    Simulation<2> sim = make_simulation(sc, "inactive_spline");
    auto& len = length[off];
    t[off] = time_steps(
        sim, steps,
        [&](long i) {
          if (i == 0) sim.set_alpha(0, contract);
          if (i == active) sim.set_alpha(0, rest);
          if (i > 0) len.push_back(sim.spline_length(0));
        },
        [&](long i) { return i >= active; });
    len.push_back(sim.spline_length(0));
  }
  // Time over the inactive phase, where the skip applies (the active phase is the same work).
  auto inactive_q = [&](const Timed& r) {
    return quartiles(std::vector<double>(r.step_ms.begin() + active, r.step_ms.end()));
  };
  const auto& pts = sc.spec.splines[0].points; // a straight spline: its rest length
  const double L0 = (pts.rightCols(1) - pts.leftCols(1)).norm();
  double dl = 0;
  for (size_t i = 0; i < length[0].size(); ++i)
    dl = std::max(dl, std::abs(length[0][i] - length[1][i]) / L0);
  json phys = difference(t[1].x, t[1].v, t[0].x, t[0].v, false);
  phys["by_design"] =
      "Off: a relaxed muscle exerts no force; Spring (eq. 4 as written) resists length changes "
      "at alpha = 1, so the bar springs back differently after release";
  phys["max_spline_force_inactive"] = {{"off", t[1].max_spline_force},
                                       {"spring", t[0].max_spline_force}};
  phys["max_spline_strain_difference"] = dl;
  phys["spline_strain_at_release"] = length[0][size_t(active) - 1] / L0 - 1;
  json with = side(inactive_q(t[1]), steps - active),
       without = side(inactive_q(t[0]), steps - active);
  with["whole_run_step_ms"] = bench::to_json(quartiles(t[1].step_ms));
  without["whole_run_step_ms"] = bench::to_json(quartiles(t[0].step_ms));
  return entry("inactive_spline",
               "SplineSpec::inactive = Off (skip) vs Spring; alpha = 0.9 for the first 20% of "
               "the steps, then 1; times over the inactive 80%",
               "bar nx=" + std::to_string(nx) + ", " + std::to_string(sc.mesh->n_vertices()) +
                   " vertices, co-rotational, implicit Euler, spline springs in the matrix, "
                   "dt = 1e-3 s",
               with, without, phys);
}

json no_rigid_world(const bench::Options& opt) {
  const int nx = opt.quick ? 20 : 80;
  const long steps = opt.quick ? 20 : 1000;
  const Scene<2> sc = build(bar(opt, nx, true), "no_rigid_world");
  Simulation<2> a = make_simulation(sc, "no_rigid_world");
  const Timed ta = time_steps(a, steps);
  // A static Box2D box 100 m away: a b2World exists and is queried and stepped every step, but
  // nothing ever touches the bar.
  src2d::RigidWorldSpec world;
  src2d::RigidBodySpec box;
  box.name = "far_box";
  box.shape = src2d::RigidBodySpec::Shape::Box;
  box.position = Eigen::Vector2d(100, 100);
  box.size = Eigen::Vector2d(1, 1);
  world.bodies.push_back(box);
  Simulation<2> b = make_simulation(sc, "no_rigid_world");
  auto rigid = std::make_shared<src2d::RigidWorld>(*sc.mesh, world);
  b.add_force_field(rigid);
  const Timed tb = time_steps(b, steps);
  // The force-field hook alone: a field that does nothing.
  Simulation<2> c = make_simulation(sc, "no_rigid_world");
  c.add_force_field(std::make_shared<NullField>());
  const Timed tc = time_steps(c, steps);
  json phys = difference(ta.x, ta.v, tb.x, tb.v, true);
  phys["rigid_world"] = {{"has_b2world", rigid->has_world()},
                         {"total_contacts", rigid->total_contacts()},
                         {"factorizations", tb.factorizations}};
  const Quartiles qa = quartiles(ta.step_ms), qc = quartiles(tc.step_ms);
  phys["trivial_field"] = {
      {"what", "a force field with no force and no Jacobians: the cost of the hook alone"},
      {"step_ms", bench::to_json(qc)},
      {"ratio", qc.median / qa.median},
      {"bitwise_identical",
       (ta.x.array() == tc.x.array()).all() && (ta.v.array() == tc.v.array()).all()}};
  return entry("no_rigid_world",
               "no rigid world (skip) vs a Box2D world (src2d::RigidWorld) with one static box "
               "100 m away: broad-phase queries of the boundary vertices and b2World::Step every "
               "step, never a contact",
               "bar nx=" + std::to_string(nx) + ", " + std::to_string(sc.mesh->n_vertices()) +
                   " vertices, linear, implicit Euler, explicit splines, dt = 1e-4 s",
               side(qa, steps, ta.factorizations),
               side(quartiles(tb.step_ms), steps, tb.factorizations), phys);
}

json no_outputs(const bench::Options& opt) {
  namespace fs = std::filesystem;
  const long steps = opt.quick ? 5 : 200;
  const fs::path tmp =
      fs::temp_directory_path() / ("actspline_bench_skips_" + std::to_string(::getpid()));
  json run_json[2];
  Timed t[2];
  double wall[2] = {0, 0}, render_s[2] = {0, 0};
  for (int frames = 0; frames < 2; ++frames) {
    json j = bench::lesson(opt, "lessons/01-contracting-bar/bar.json");
    j["outputs"] = {{"state", true}};
    if (frames) j["outputs"]["frames"] = {{"every", 1}, {"stage", "update"}, {"size", {800, 0}}};
    const std::string file = "lessons/01-contracting-bar/bar.json";
    resolve(j, file);
    const LoadedScene<2> sc = build_scene<2>(j, file);
    RunOptions ro;
    ro.out_dir = (tmp / (frames ? "frames" : "none")).string();
    ro.steps = steps;
    fs::create_directories(ro.out_dir);
    const bench::Stopwatch sw;
    const json rep = run<2>(sc, file, ro);
    wall[frames] = sw.seconds();
    if (rep.contains("rendering") && rep["rendering"].contains("render_s"))
      render_s[frames] = rep["rendering"]["render_s"];
    run_json[frames] = read_json(ro.out_dir + "/state.json");
    auto load = [&](const char* key) {
      const json& a = run_json[frames][key];
      Points X(2, a.size());
      for (size_t c = 0; c < a.size(); ++c) X(0, c) = a[c][0], X(1, c) = a[c][1];
      return X;
    };
    t[frames].x = load("positions"), t[frames].v = load("velocities");
  }
  std::error_code ec;
  fs::remove_all(tmp, ec);
  auto per_step = [&](int k) {
    Quartiles q;
    q.q1 = q.median = q.q3 = 1e3 * wall[k] / double(steps);
    return q;
  };
  json with = side(per_step(0), steps), without = side(per_step(1), steps);
  with["render_s"] = render_s[0], without["render_s"] = render_s[1];
  without["frames_written"] = steps + 1;
  json phys = difference(t[0].x, t[0].v, t[1].x, t[1].v, true);
  phys["compared"] = "final positions and velocities from the two runs' state.json";
  return entry("no_outputs",
               "app::run of lesson 01 with no figure outputs (skip) vs a frame (stage 'update', "
               "800 px PNG) every step; time per step = wall time of app::run (including "
               "drawing at the end) / steps, so q1 = median = q3",
               "lessons/01-contracting-bar/bar.json as written (co-rotational, implicit), " +
                   std::to_string(steps) + " steps",
               with, without, phys);
}

json run_skips(const bench::Options& opt) {
  json skips = json::array(), summary = json::object();
  for (auto fn : {factor_reuse, inactive_spline, no_rigid_world, no_outputs}) {
    json e = fn(opt);
    report(opt, e);
    summary[e["name"].get<std::string>()] = {{"ratio", e["ratio"]},
                                             {"identical", e["physics"]["identical"]}};
    skips.push_back(std::move(e));
  }
  bench::write_json(opt, "skips.json",
                    json{{"benchmark", "skips"},
                         {"quick", opt.quick},
                         {"what", "time per step with each skip of DESIGN.md §3 and with the work "
                                  "forced back in; ratio = without / with"},
                         {"skips", skips}});
  return summary;
}

} // namespace

ACTSPLINE_BENCH_SUITE(skips, "the saving of each skip (DESIGN.md §3), with results compared",
                      run_skips);
