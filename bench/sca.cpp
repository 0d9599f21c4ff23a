// Suite `sca`: how much faster than real time the SCA lesson (lessons/03-sca-snakes/sca.json)
// runs at its default resolution, without outputs (what a run costs when nothing is drawn), and
// what the set-up costs (the pose controller's static solves for each letter).
//
// Reported: wall time of the set-up (mesh, poses, binding), per-step medians and quartiles of the
// whole step and of each stage, and the real-time factor = simulated time / wall time of the step
// loop (> 1: faster than real time). --quick runs 100 steps.
#include "bench/bench.hpp"

#include "app/run.hpp"
#include "app/scene_io.hpp"

#include <vector>

namespace actspline {

using bench::json;

namespace {

json run_sca(const bench::Options& opt) {
  const std::string file = opt.source_dir + "/lessons/03-sca-snakes/sca.json";
  json j = app::read_json(file);
  j.erase("outputs"); // nothing drawn: the simulation's own cost
  app::resolve(j, file);
  const bench::Stopwatch setup_clock;
  const Scene<2> sc = app::build_scene<2>(j, file);
  Simulation<2> sim = app::make_simulation(sc, file);
  const double setup_s = setup_clock.seconds();
  const long steps = opt.quick ? 100 : sc.steps;
  bench::StepTimes times;
  const bench::Stopwatch loop;
  for (long i = 0; i < steps; ++i)
    times.time(sim, [&] {
      sc.control(sim);
      sim.step();
    });
  const double loop_s = loop.seconds();
  const auto& step_ms = times.step_ms;
  const auto& stage_ms = times.stage_ms;
  json stages;
  for (int s = 0; s < kStageCount; ++s)
    stages[kStageNames[s]] = bench::to_json(bench::quartiles(stage_ms[s]));
  const json letters = json::parse(sc.report(sim));
  const double simulated = sim.time();
  json r = {{"scene", "lessons/03-sca-snakes/sca.json"},
            {"vertices", sc.mesh->n_vertices()},
            {"elements", sc.mesh->n_elements()},
            {"splines", sc.spec.splines.size()},
            {"dt", sc.spec.dt},
            {"steps", steps},
            {"simulated_s", simulated},
            {"setup_s", setup_s},
            {"loop_s", loop_s},
            {"real_time_factor", simulated / loop_s},
            {"real_time_factor_with_setup", simulated / (loop_s + setup_s)},
            {"step_ms", bench::to_json(bench::quartiles(step_ms))},
            {"stage_ms", stages},
            {"factorizations", sim.timing().factorizations},
            {"solver", app::solver_report(sim)},
            {"letters", letters}};
  bench::write_json(opt, "sca.json", r);
  bench::progress(opt, "sca: " + std::to_string(simulated) + " s simulated in " +
                           std::to_string(loop_s) + " s (real-time factor " +
                           std::to_string(simulated / loop_s) + "), set-up " +
                           std::to_string(setup_s) + " s");
  return {{"real_time_factor", simulated / loop_s},
          {"setup_s", setup_s},
          {"step_ms_median", r["step_ms"]["median"]}};
}

} // namespace

ACTSPLINE_BENCH_SUITE(sca, "the SCA lesson's run time against real time", run_sca);

} // namespace actspline
