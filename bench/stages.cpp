// Suite `stages`: stage timing as in the paper's Figure 4.
//
// A strip (the contracting bar of lesson 01, 1 m x 0.1 m) with one 100-point spline on its
// centre line, at five or six mesh resolutions, 1000 steps each (the paper: "contracted for 1000
// frames"). Per step, the whole step is timed around Simulation::step() and the spline stage
// (spline_forces: p = B x and eqs. 4-6; transfer: F_act = W^T f) is read from the simulation's
// stage clock. Reported per resolution: median and quartiles over the steps of both, and the
// spline stage's share of the step (median spline stage / median step).
//
// Configurations:
//  - `corotational-implicit`: the lesson's set-up (co-rotational material, implicit Euler with
//    the spline springs in the matrix): the matrix is re-assembled and re-factorised every step,
//    like the paper's frame, which includes a full implicit solve. (Stops at 240 x 24 cells:
//    the factorisation makes finer meshes too slow for a two-minute suite.)
//  - `linear-explicit-splines`: a linear material at a fixed dt with the spline forces explicit:
//    the matrix is factorised once and every step is one elastic force evaluation and one pair
//    of triangular solves. This is the cheapest step the code has, so the spline stage's share
//    is largest here: on coarse meshes a 100-point spline is a large part of such a step.
//  - `linear-explicit-splines-r2edges`: the same with a transfer radius of 2 mean edge lengths.
//  - `corotational-implicit-3d`: the paper's own set-up, a tetrahedral cylinder (1 m long, radius
//    5 cm) with the spline on its axis, co-rotational implicit Euler as in the first. 300 steps
//    per resolution, not 1000: a 3D step is 3-70 ms here.
// The first two use the lesson's transfer (consistent, r = 0.03 m in scene units: the radius that
// makes results converge under refinement, DESIGN.md §1), so their neighbourhoods grow with the
// mesh (about 285 vertices per spline point at 320 x 32 cells) and the spline stage with them;
// the third shows the stage with neighbourhoods of bounded size.
//
// Writes DIR/stages.json, DIR/stages/figure4.png (step and spline-stage time against vertices,
// log-log, quartile bars) and DIR/stages/spline_share.png.
#include "bench/bench.hpp"

#include "app/run.hpp"
#include "app/scene_io.hpp"
#include "render/charts.hpp"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

using namespace actspline;
using namespace actspline::app;

namespace {

using bench::Quartiles;
using bench::quartiles;

constexpr int kSplinePoints = 100;    // the target is stated for a 100-point spline
constexpr double kMaxShare = 0.01;    // spline stage <= 1% of the step (paper: 0.5-1%)
constexpr double kMaxSplineMs = 0.02; // ... and <= 0.02 ms (paper: 0.02-0.3 ms)

struct Config {
  const char* name;
  const char* label; // short, for chart legends
  const char* what;
  bool lesson;   // the lesson's integrator and material; else linear with explicit splines
  double radius; // transfer radius: > 0 in metres (the lesson's 0.03), < 0: -radius edges
  std::vector<int> nx, nx_quick;
  int dimension = 2; // 3: the tet cylinder, nx slices along, n_radial(nx) across
  long steps = 1000; // per resolution (--quick: 20)
};

// Cells across the cylinder's section for nx slices along it.
int n_radial(int nx) {
  return std::max(2, nx / 15);
}

const Config kConfigs[] = {
    {"corotational-implicit",
     "co-rot.",
     "co-rotational material, implicit Euler, spline springs in the matrix (local Jacobian), "
     "dt = 1e-3 s, consistent transfer r = 0.03 m: re-assembled and re-factorised every step",
     true,
     0.03,
     {20, 40, 80, 160, 240},
     {10, 14, 20, 28, 40}},
    {"linear-explicit-splines",
     "linear",
     "linear material, implicit Euler with explicit spline forces, dt = 1e-4 s, consistent "
     "transfer r = 0.03 m: factorised once, one elastic force evaluation and one solve per step",
     false,
     0.03,
     {20, 40, 80, 160, 240, 320},
     {10, 14, 20, 28, 40}},
    {"linear-explicit-splines-r2edges",
     "r = 2 edges",
     "as linear-explicit-splines, but the transfer radius is 2 mean edge lengths: bounded "
     "neighbourhoods (what the spline stage costs when r does not grow in vertices)",
     false,
     -2.0,
     {20, 40, 80, 160, 240, 320},
     {10, 14, 20, 28, 40}},
    {"corotational-implicit-3d",
     "3D co-rot.",
     "the paper's set-up: a tetrahedral cylinder (1 m, radius 0.05 m) with the spline on its axis, "
     "co-rotational implicit Euler, spline springs in the matrix, dt = 1e-3 s, consistent "
     "transfer r = 0.03 m; 300 steps per resolution",
     true,
     0.03,
     {20, 30, 40, 50, 60},
     {4, 5, 6, 7, 8},
     3,
     300},
};

json scene(const bench::Options& opt, int nx, const Config& c) {
  json j = bench::lesson(opt, "lessons/01-contracting-bar/bar.json");
  if (c.dimension == 3) {
    // The lesson's material and spline on a cylinder of the same length.
    j["dimension"] = 3;
    j["mesh"] = {{"type", "cylinder"},
                 {"length", 1.0},
                 {"radius", 0.05},
                 {"n_along", nx},
                 {"n_radial", n_radial(nx)}};
    j["material"].erase("thickness");
    j["material"].erase("plane");
    j["splines"][0]["body"]["offset"] = json::array({0.0, 0.0});
    j["splines"][0]["segments"] = kSplinePoints - 1;
    j["splines"][0]["transfer"]["radius"] = c.radius;
    j["splines"][0]["transfer"]["radius_unit"] = "m";
    j["outputs"] = json::object();
    return j;
  }
  j["mesh"]["nx"] = nx;
  j["mesh"]["ny"] = std::max(2, nx / 10);
  j["splines"][0]["segments"] = kSplinePoints - 1;
  j["splines"][0]["transfer"]["radius"] = std::abs(c.radius);
  j["splines"][0]["transfer"]["radius_unit"] = c.radius > 0 ? "m" : "edges";
  j["outputs"] = json::object(); // timing only: no figures
  if (!c.lesson) {
    j["material"]["model"] = "linear";
    j["integrator"]["implicit_splines"] = false;
    j["integrator"]["dt"] = 1e-4; // explicit spline springs need a smaller step
  }
  return j;
}

json quartiles_json(const Quartiles& q) {
  return bench::to_json(q);
}

struct Row {
  int vertices = 0;
  Quartiles step, spline;
  double share = 0;
};

template <int D>
json run_one(const bench::Options& opt, const Config& c, int nx, long steps, Row& row) {
  json j = scene(opt, nx, c);
  const std::string file = std::string(c.name) + "(nx=" + std::to_string(nx) + ")";
  resolve(j, file);
  const Scene<D> sc = build_scene<D>(j, file);
  Simulation<D> sim = make_simulation(sc, file);
  bench::StepTimes times;
  std::vector<double> spline_ms;
  for (long i = 0; i < steps; ++i) {
    times.time(sim, [&] { sim.step(); });
    spline_ms.push_back(times.stage_ms[kSplineForces].back() + times.stage_ms[kTransfer].back());
  }
  const auto& step_ms = times.step_ms;
  const auto& stage = times.stage_ms;
  const auto& sp = sim.splines()[0];
  int nmin = 1 << 30, nmax = 0;
  double nsum = 0;
  for (const auto& p : sp.binding.points) {
    nmin = std::min(nmin, p.neighbourhood), nmax = std::max(nmax, p.neighbourhood);
    nsum += p.neighbourhood;
  }
  row.vertices = sc.mesh->n_vertices();
  row.step = quartiles(step_ms);
  row.spline = quartiles(spline_ms);
  row.share = row.spline.median / row.step.median;
  json r = {
      {"nx", nx},
      {"ny", c.dimension == 3 ? n_radial(nx) : int(j["mesh"]["ny"])},
      {"vertices", sc.mesh->n_vertices()},
      {"elements", sc.mesh->n_elements()},
      {"spline_points", sp.binding.points.size()},
      {"neighbourhood",
       {{"min", nmin},
        {"mean", nsum / double(sp.binding.points.size())},
        {"max", nmax},
        {"fallbacks", sp.binding.fallbacks()}}},
      {"operator_entries", {{"B", sp.binding.B.vertex.size()}, {"W", sp.binding.W.vertex.size()}}},
      {"steps", sim.steps()},
      {"factorizations", sim.timing().factorizations},
      {"solves", sim.timing().solves},
      {"cg_solves", sim.timing().cg_solves},
      {"cg_iterations", sim.timing().cg_iterations},
      {"step_ms", quartiles_json(row.step)},
      {"spline_ms", quartiles_json(row.spline)},
      {"spline_share", row.share},
      {"meets_share_target", row.share <= kMaxShare},
      {"meets_time_target", row.spline.median <= kMaxSplineMs}};
  for (int s = 0; s < kStageCount; ++s)
    r["stage_ms"][kStageNames[s]] = quartiles_json(quartiles(stage[s]));
  if (opt.progress)
    std::fprintf(stderr,
                 "  %-24s nx=%4d %6d verts  step %8.4f [%8.4f %8.4f] ms  spline %7.4f [%7.4f "
                 "%7.4f] ms  share %5.2f%%  (neighbourhood mean %.0f)\n",
                 c.name, nx, row.vertices, row.step.median, row.step.q1, row.step.q3,
                 row.spline.median, row.spline.q1, row.spline.q3, 100 * row.share,
                 nsum / double(sp.binding.points.size()));
  return r;
}

void charts(const bench::Options& opt, const std::vector<std::vector<Row>>& rows,
            std::vector<std::string>& written) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::path(opt.out_dir) / "stages";
  fs::create_directories(dir);
  using render::Line;
  // Figure 4: step and spline stage against vertices, medians with markers and q1..q3 bars.
  std::vector<Line> lines;
  std::vector<Line> bars;
  double vmin = 1e300, vmax = 0;
  for (size_t c = 0; c < rows.size(); ++c)
    for (int what = 0; what < 2; ++what) {
      const unsigned colour = render::chart_colour(int(c)); // one per configuration; spline dashed
      Line med;
      med.label = std::string(kConfigs[c].label) + (what == 0 ? ": step" : ": spline");
      med.colour = colour;
      med.markers = true;
      med.dashed = what == 1;
      for (const Row& r : rows[c]) {
        const Quartiles& q = what == 0 ? r.step : r.spline;
        med.x.push_back(r.vertices), med.y.push_back(q.median);
        Line bar;
        bar.colour = colour;
        bar.x = {double(r.vertices), double(r.vertices)};
        bar.y = {q.q1, q.q3};
        bars.push_back(bar);
        vmin = std::min(vmin, double(r.vertices)), vmax = std::max(vmax, double(r.vertices));
      }
      lines.push_back(std::move(med));
    }
  Line target;
  target.label = "target 0.02 ms";
  target.colour = 0x888888;
  target.dashed = true;
  target.x = {vmin, vmax}, target.y = {kMaxSplineMs, kMaxSplineMs};
  lines.push_back(target);
  lines.insert(lines.end(), bars.begin(), bars.end()); // unlabelled: no legend entries
  render::ChartOptions o;
  o.title = "Figure 4: time per step, 100-point spline (median, q1-q3 bars)";
  o.x_label = "mesh vertices";
  o.y_label = "time per step [ms]";
  o.log_x = o.log_y = true;
  o.width = 1000, o.height = 650;
  const std::string f4 = (dir / "figure4.png").string();
  render::render_chart(lines, o, f4);
  written.push_back("stages/figure4.png");

  // The spline stage's share of the step.
  std::vector<Line> share;
  for (size_t c = 0; c < rows.size(); ++c) {
    Line l;
    l.label = kConfigs[c].label;
    l.colour = render::chart_colour(int(c));
    l.markers = true;
    for (const Row& r : rows[c]) l.x.push_back(r.vertices), l.y.push_back(100 * r.share);
    share.push_back(std::move(l));
  }
  for (double pct : {1.0, 0.5}) {
    Line l;
    l.label = pct == 1.0 ? "target 1%" : "paper 0.5%";
    l.colour = pct == 1.0 ? 0x888888 : 0xBBBBBB;
    l.dashed = true;
    l.x = {vmin, vmax}, l.y = {pct, pct};
    share.push_back(std::move(l));
  }
  render::ChartOptions s;
  s.title = "Spline stage (spline_forces + transfer) as a share of the step";
  s.x_label = "mesh vertices";
  s.y_label = "share of the step [%]";
  s.log_x = s.log_y = true;
  s.width = 1000, s.height = 650;
  render::render_chart(share, s, (dir / "spline_share.png").string());
  written.push_back("stages/spline_share.png");
}

json run_stages(const bench::Options& opt) {
  json configurations = json::array(), summary = json::object();
  std::vector<std::vector<Row>> rows;
  bool all_met = true;
  for (const Config& c : kConfigs) {
    json results = json::array();
    rows.emplace_back();
    double max_share = 0, max_spline = 0;
    const long steps = opt.quick ? 20 : c.steps;
    for (int nx : opt.quick ? c.nx_quick : c.nx) {
      Row row;
      results.push_back(c.dimension == 3 ? run_one<3>(opt, c, nx, steps, row)
                                         : run_one<2>(opt, c, nx, steps, row));
      max_share = std::max(max_share, row.share);
      max_spline = std::max(max_spline, row.spline.median);
      rows.back().push_back(row);
    }
    const bool share_ok = max_share <= kMaxShare, time_ok = max_spline <= kMaxSplineMs;
    all_met = all_met && share_ok && time_ok;
    configurations.push_back(
        {{"name", c.name},
         {"what", c.what},
         {"dimension", c.dimension},
         {"steps", steps},
         {"transfer_radius", c.radius > 0 ? json{{"m", c.radius}} : json{{"edges", -c.radius}}},
         {"results", results},
         {"max_spline_share", max_share},
         {"max_spline_ms", max_spline},
         {"meets_share_target", share_ok},
         {"meets_time_target", time_ok}});
    summary[c.name] = {{"max_spline_share", max_share}, {"max_spline_ms", max_spline}};
  }
  std::vector<std::string> written;
  charts(opt, rows, written);
  json out = {{"benchmark", "stages"},
              {"quick", opt.quick},
              {"what", "Figure 4: whole step and spline stage (spline_forces + transfer) per step, "
                       "median and quartiles over the steps, against mesh resolution"},
              {"spline_points", kSplinePoints},
              {"share_definition", "spline_ms.median / step_ms.median"},
              {"targets", {{"max_spline_share", kMaxShare}, {"max_spline_ms", kMaxSplineMs}}},
              {"configurations", configurations},
              {"meets_targets", all_met},
              {"charts", written}};
  bench::write_json(opt, "stages.json", out);
  summary["meets_targets"] = all_met;
  return summary;
}

} // namespace

ACTSPLINE_BENCH_SUITE(stages, "Figure 4: step and spline-stage time against mesh resolution",
                      run_stages);
