// Suite `stages`: per-stage timing of the contracting bar (lesson 01) at three mesh resolutions.
//
// Each resolution runs N steps; the time of every stage is read per step from the simulation's
// stage clock, and the table reports the median (and quartiles) over steps, in ms per step.
// Two configurations: the lesson's (co-rotational, splines implicit: the matrix is re-factorised
// every step) and a linear material with explicit splines (factorised once).
#include "bench/bench.hpp"

#include "app/run.hpp"
#include "app/scene_io.hpp"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

using namespace actspline;
using namespace actspline::app;

namespace {

using bench::Quartiles;
using bench::quartiles;

json scene(const bench::Options& opt, int nx, bool lesson) {
  json j = bench::lesson(opt, "lessons/01-contracting-bar/bar.json");
  j["mesh"]["nx"] = nx;
  j["mesh"]["ny"] = nx / 10;
  j["splines"][0]["segments"] = nx; // about one spline point per element column
  if (!lesson) {
    j["material"]["model"] = "linear";
    j["integrator"]["implicit_splines"] = false;
    j["integrator"]["dt"] = 1e-4; // explicit spline springs need a smaller step
  }
  return j;
}

json run_stages(const bench::Options& opt) {
  const long steps = opt.quick ? 20 : 300;
  json results = json::array();
  if (opt.progress) std::fprintf(stderr, "%-34s %6s %6s | %-22s %-22s %-22s %-22s | %s\n", "configuration", "verts", "elems",
              "step ms (q1 med q3)", "spline_forces ms", "transfer ms", "integrate ms",
              "spline share");
  for (bool lesson : {true, false})
    for (int nx : {40, 80, 160}) {
      json j = scene(opt, nx, lesson);
      const std::string file = "bar(nx=" + std::to_string(nx) + ")";
      resolve(j, file);
      const Scene<2> sc = build_scene<2>(j, file);
      Simulation<2> sim = make_simulation(sc, file);
      std::vector<double> total, stage[kStageCount];
      auto prev = sim.timing().seconds;
      for (long i = 0; i < steps; ++i) {
        const auto t0 = std::chrono::steady_clock::now();
        sim.step();
        total.push_back(
            std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0)
                .count());
        const auto now = sim.timing().seconds;
        for (int s = 0; s < kStageCount; ++s) stage[s].push_back(1e3 * (now[s] - prev[s]));
        prev = now;
      }
      const Quartiles qt = quartiles(total), qf = quartiles(stage[kSplineForces]),
                      qr = quartiles(stage[kTransfer]), qi = quartiles(stage[kIntegrate]);
      const double share = (qf.median + qr.median) / qt.median;
      const std::string name =
          std::string(lesson ? "corotational, implicit splines" : "linear, explicit splines") +
          " nx=" + std::to_string(nx);
      if (opt.progress) std::fprintf(stderr, "%-34s %6d %6d | %6.3f %6.3f %6.3f   %6.4f %6.4f %6.4f   %6.4f %6.4f %6.4f   "
                  "%6.3f %6.3f %6.3f   | %5.2f%%\n",
                  name.c_str(), sc.mesh->n_vertices(), sc.mesh->n_elements(), qt.q1, qt.median,
                  qt.q3, qf.q1, qf.median, qf.q3, qr.q1, qr.median, qr.q3, qi.q1, qi.median, qi.q3,
                  100 * share);
      json r = {{"configuration", name},
                {"vertices", sc.mesh->n_vertices()},
                {"elements", sc.mesh->n_elements()},
                {"spline_points", sc.spec.splines[0].points.cols()},
                {"steps", steps},
                {"factorizations", sim.timing().factorizations},
                {"step_ms", {{"q1", qt.q1}, {"median", qt.median}, {"q3", qt.q3}}},
                {"spline_share_of_step", share}};
      for (int s = 0; s < kStageCount; ++s) {
        const Quartiles q = quartiles(stage[s]);
        r["stage_ms"][kStageNames[s]] = {{"q1", q.q1}, {"median", q.median}, {"q3", q.q3}};
      }
      results.push_back(r);
    }
  bench::write_json(opt, "stages.json", json{{"benchmark", "stages"}, {"results", results}});
  return json{{"configurations", results.size()}};
}

} // namespace

ACTSPLINE_BENCH_SUITE(stages, "per-stage timing of the contracting bar", run_stages);

