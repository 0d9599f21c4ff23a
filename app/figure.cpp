#include "app/figure.hpp"

#include "app/outputs.hpp"
#include "app/scene_io.hpp"
#include "render/stages3d.hpp"
#include "render/style.hpp"

#include <cmath>
#include <filesystem>

namespace actspline::app {

template <int D>
std::vector<std::string> figure(const LoadedScene<D>& scene, const std::string& file,
                                const FigureRequest& req) {
  // A time past the scene's end is refused, as run refuses a figure time past it.
  if (req.time > scene.duration * (1 + 1e-12))
    throw SceneError(file, "--time",
                     "must be <= the scene's duration " + render::fmt("%g", scene.duration) +
                         " s (got " + render::fmt("%g", req.time) +
                         "; a longer run: --set /duration=" + render::fmt("%g", req.time) + ")");
  Simulation<D> sim = make_simulation(scene, file);
  const double T = req.time >= 0 ? req.time : scene.duration;
  const long steps = step_count(T, scene.spec.dt, file, req.time >= 0 ? "--time" : "/duration");
  for (long i = 0; i < steps; ++i) {
    if (scene.control) scene.control(sim);
    sim.step();
  }
  const Snapshot<D> s = snapshot(sim, scene.name);
  std::filesystem::create_directories(req.out_dir.empty() ? "." : req.out_dir);
  const std::string base =
      (req.out_dir.empty() ? std::string(".") : req.out_dir) + "/" + scene.name + "-";
  // The scene's camera and view, with what the command line changes.
  CameraSpec cam = scene.outputs.camera;
  if (req.azimuth) cam.azimuth = *req.azimuth;
  if (req.elevation) cam.elevation = *req.elevation;
  if (req.projection) cam.projection = *req.projection;
  Outputs o = scene.outputs;
  if (req.section) {
    o.view.cut_point_set = true;
    for (int k = 0; k < 3; ++k) o.view.cut_point[k] = req.cut_point[k];
    for (int k = 0; k < 3; ++k) o.view.cut_normal[k] = req.cut_normal[k];
  }
  render::FigureOptions opt = view_options(o, req.look, cam);
  opt.format = req.options.format;
  opt.width = req.options.width, opt.height = req.options.height;
  std::vector<std::string> written;
  const std::string ext = render::extension(opt.format);
  // Named by stage and time, as a run names a figure without a look or camera of its own
  // (figures/<scene>-<stage>-t<T>s.png): a second call with another --look or --view into the
  // same --out replaces the file.
  const std::string path =
      base + (req.stage == render::Stage::All ? "fig2" : render::stage_letter(req.stage)) + "-t" +
      render::fmt("%.3f", s.time) + "s" + ext;
  write_file_atomically(
      path, [&](const std::string& tmp) { render::render_figure(s, req.stage, opt, tmp); });
  written.push_back(path);
  return written;
}

template std::vector<std::string> figure<2>(const LoadedScene<2>&, const std::string&,
                                            const FigureRequest&);
template std::vector<std::string> figure<3>(const LoadedScene<3>&, const std::string&,
                                            const FigureRequest&);

} // namespace actspline::app
