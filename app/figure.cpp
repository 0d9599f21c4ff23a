#include "app/figure.hpp"

#include "app/outputs.hpp"
#include "app/scene_io.hpp"

#include <cmath>
#include <filesystem>

namespace actspline::app {

std::vector<std::string> figure(const Scene<2>& scene, const std::string& file,
                                const FigureRequest& req) {
  Simulation<2> sim = make_simulation(scene, file);
  const double T = req.time >= 0 ? req.time : scene.duration;
  const long steps = std::max(0L, std::lround(T / scene.spec.dt));
  for (long i = 0; i < steps; ++i) sim.step();
  const Snapshot<2> s = snapshot(sim, scene.name);
  std::filesystem::create_directories(req.out_dir.empty() ? "." : req.out_dir);
  const std::string base =
      (req.out_dir.empty() ? std::string(".") : req.out_dir) + "/" + scene.name + "-";
  std::vector<std::string> written;
  const std::string ext = render::extension(req.options.format);
  const std::string path =
      base + (req.stage == render::Stage::All ? "fig2" : render::stage_letter(req.stage)) + ext;
  write_file_atomically(
      path, [&](const std::string& tmp) { render::render_figure(s, req.stage, req.options, tmp); });
  written.push_back(path);
  return written;
}

} // namespace actspline::app
