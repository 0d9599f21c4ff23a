#include "app/outputs.hpp"
#include "app/output_dir.hpp"

#include "app/run.hpp"
#include "app/scene_io.hpp"
#include "app/vtk.hpp"
#include "render/charts.hpp"
#include "render/snapshot.hpp"
#include "render/stages.hpp"
#include "render/stages3d.hpp"

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <unistd.h>

namespace actspline::app {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

namespace {

double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

std::string read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(path + ": cannot read the file");
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string shell_quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

std::string fmt(const char* f, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, v);
  return buf;
}

double mean(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return v.empty() ? 0.0 : s / double(v.size());
}

// Everything a stored snapshot shares with the first one (topology, rest shape, binding, bone
// regions) is dropped while it waits, and put back before it is drawn.
template <int D> void strip(Snapshot<D>& s) {
  s.X0.resize(D, 0);
  s.T.resize(D + 1, 0);
  s.boundary.clear();
  for (auto& sp : s.splines) {
    sp.p0.resize(D, 0);
    sp.element.clear();
    sp.W = RowOperator<D>{};
    sp.control.clear();
  }
  for (auto& b : s.bones) b.elements.clear(), b.vertices.clear(), b.facets.clear();
}

template <int D> Snapshot<D> restored(const Snapshot<D>& s, const Snapshot<D>& base) {
  Snapshot<D> r = s;
  r.X0 = base.X0, r.T = base.T, r.boundary = base.boundary;
  for (size_t i = 0; i < r.splines.size() && i < base.splines.size(); ++i) {
    r.splines[i].p0 = base.splines[i].p0;
    r.splines[i].element = base.splines[i].element;
    r.splines[i].W = base.splines[i].W;
    r.splines[i].control = base.splines[i].control;
  }
  for (size_t i = 0; i < r.bones.size() && i < base.bones.size(); ++i)
    r.bones[i].elements = base.bones[i].elements, r.bones[i].vertices = base.bones[i].vertices,
    r.bones[i].facets = base.bones[i].facets;
  return r;
}

// Keeps a snapshot for later drawing: the first complete, later ones stripped.
template <int D> void keep(std::vector<Snapshot<D>>& list, const Snapshot<D>& s) {
  Snapshot<D> k = s;
  if (!list.empty()) strip(k);
  list.push_back(std::move(k));
}

template <int D> std::vector<Snapshot<D>> restored_all(const std::vector<Snapshot<D>>& list) {
  std::vector<Snapshot<D>> out;
  for (size_t i = 0; i < list.size(); ++i)
    out.push_back(i == 0 ? list[0] : restored(list[i], list[0]));
  return out;
}

render::FigureOptions sized(render::FigureOptions o, const std::string& format, int width,
                            int height) {
  o.format = render::parse_format(format);
  o.width = width, o.height = height;
  return o;
}

// One camera for a whole animation: the box of every stored frame (the first holds the rest
// shape) is the box every frame fits.
void share_box(const std::vector<Snapshot<2>>& frames, render::FigureOptions& opt) {
  std::array<double, 4> box = render::world_bounds(frames.front());
  for (const auto& f : frames) { // stripped frames: their current shape and splines
    const auto b = render::world_bounds(f);
    box = {std::min(box[0], b[0]), std::min(box[1], b[1]), std::max(box[2], b[2]),
           std::max(box[3], b[3])};
  }
  opt.world = box;
}
void share_box(const std::vector<Snapshot<3>>& frames, render::FigureOptions& opt) {
  for (const auto& f : frames) opt.world3.add(render::world_fit(f, frames.front().boundary));
}

} // namespace

void write_file_atomically(const std::string& path,
                           const std::function<void(const std::string& tmp)>& write) {
  // Every failure here is an OutputError naming the file (exit status 1).
  const fs::path p(path);
  std::error_code ec;
  if (p.has_parent_path() && (fs::create_directories(p.parent_path(), ec), ec))
    throw OutputError(path + ": cannot create its directory (" + ec.message() + ")");
  // The pid and a counter: unique across processes and across the threads of one (a sweep).
  static std::atomic<long> serial{0};
  const fs::path tmp =
      p.parent_path() / ("." + p.stem().string() + ".actspline-tmp" + std::to_string(::getpid()) +
                         "-" + std::to_string(++serial) + p.extension().string());
  auto fail = [&](const std::string& why) {
    fs::remove(tmp, ec);
    throw OutputError(path + ": cannot write the file (" + why + ")");
  };
  try {
    write(tmp.string());
  } catch (const OutputError&) {
    fs::remove(tmp, ec);
    throw;
  } catch (const std::exception& e) {
    std::string why = e.what();
    if (why.rfind(path + ": ", 0) == 0) why = why.substr(path.size() + 2);
    fail(why);
  }
  if (!fs::exists(tmp, ec)) fail("nothing was written");
  fs::rename(tmp, p, ec);
  if (ec) fail(ec.message());
  record_written(path);
}

std::string base64(const std::string& in) {
  static const char* abc = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((in.size() + 2) / 3 * 4);
  size_t i = 0;
  for (; i + 2 < in.size(); i += 3) {
    const unsigned v =
        (unsigned char)in[i] << 16 | (unsigned char)in[i + 1] << 8 | (unsigned char)in[i + 2];
    out += abc[v >> 18], out += abc[(v >> 12) & 63], out += abc[(v >> 6) & 63], out += abc[v & 63];
  }
  if (i + 1 == in.size()) {
    const unsigned v = (unsigned char)in[i] << 16;
    out += abc[v >> 18], out += abc[(v >> 12) & 63], out += "==";
  } else if (i + 2 == in.size()) {
    const unsigned v = (unsigned char)in[i] << 16 | (unsigned char)in[i + 1] << 8;
    out += abc[v >> 18], out += abc[(v >> 12) & 63], out += abc[(v >> 6) & 63], out += '=';
  }
  return out;
}

std::string flipbook_html(const std::string& title, const std::vector<std::string>& png_files,
                          const std::vector<double>& times, double fps) {
  auto escape = [](const std::string& s) {
    std::string o;
    for (char c : s) {
      if (c == '<')
        o += "&lt;";
      else if (c == '>')
        o += "&gt;";
      else if (c == '&')
        o += "&amp;";
      else if (c == '"')
        o += "&quot;";
      else
        o += c;
    }
    return o;
  };
  std::ostringstream h;
  const int n = int(png_files.size());
  h << "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>"
    << escape(title) << "</title>\n"
    << "<style>\n"
       "body { font-family: \"DejaVu Sans\", Verdana, sans-serif; margin: 16px; color: #222; }\n"
       "h1 { font-size: 17px; margin: 0 0 8px 0; }\n"
       ".bar { display: flex; gap: 12px; align-items: center; margin: 8px 0; max-width: 100%; }\n"
       ".bar input[type=range] { flex: 1; }\n"
       "#label { font-variant-numeric: tabular-nums; min-width: 17em; }\n"
       "img { max-width: 100%; border: 1px solid #ccc; display: block; }\n"
       "</style>\n</head>\n<body>\n"
    << "<h1>" << escape(title) << "</h1>\n"
    << "<div class=\"bar\"><button id=\"play\" type=\"button\">play</button>"
    << "<input id=\"slider\" type=\"range\" min=\"0\" max=\"" << std::max(0, n - 1)
    << "\" value=\"0\" step=\"1\" aria-label=\"frame\">"
    << "<span id=\"label\"></span></div>\n"
    << "<img id=\"frame\" alt=\"frame of the simulation\">\n"
    << "<p style=\"font-size: 12px; color: #666\">" << n << " frames at " << fmt("%g", fps)
    << " frames per second; arrow keys step, space plays and pauses. Everything is in this file."
    << "</p>\n<script>\n\"use strict\";\nconst frames = [\n";
  for (int i = 0; i < n; ++i)
    h << "\"data:image/png;base64," << base64(read_bytes(png_files[i])) << "\""
      << (i + 1 < n ? ",\n" : "\n");
  h << "];\nconst times = [";
  for (int i = 0; i < n; ++i)
    h << (i ? ", " : "") << fmt("%.6g", i < int(times.size()) ? times[i] : 0);
  h << "];\nconst fps = " << fmt("%g", fps) << ";\n"
    << "const img = document.getElementById(\"frame\"), slider = "
       "document.getElementById(\"slider\"),\n"
       "      label = document.getElementById(\"label\"), play = "
       "document.getElementById(\"play\");\n"
       "let timer = null;\n"
       "function show(i) {\n"
       "  i = Math.max(0, Math.min(frames.length - 1, i));\n"
       "  slider.value = i;\n"
       "  img.src = frames[i];\n"
       "  label.textContent = \"frame \" + (i + 1) + \" / \" + frames.length + \", t = \" +\n"
       "                      times[i].toFixed(3) + \" s\";\n"
       "}\n"
       "function toggle() {\n"
       "  if (timer) { clearInterval(timer); timer = null; play.textContent = \"play\"; return; }\n"
       "  play.textContent = \"pause\";\n"
       "  timer = setInterval(() => show((Number(slider.value) + 1) % frames.length), 1000 / "
       "fps);\n"
       "}\n"
       "slider.addEventListener(\"input\", () => show(Number(slider.value)));\n"
       "play.addEventListener(\"click\", toggle);\n"
       "document.addEventListener(\"keydown\", (e) => {\n"
       "  if (e.key === \"ArrowRight\") show(Number(slider.value) + 1);\n"
       "  else if (e.key === \"ArrowLeft\") show(Number(slider.value) - 1);\n"
       "  else if (e.key === \" \") { e.preventDefault(); toggle(); }\n"
       "});\n"
       "if (frames.length > 0) show(0);\n"
       "</script>\n</body>\n</html>\n";
  return h.str();
}

bool have_ffmpeg() {
  return std::system("command -v ffmpeg >/dev/null 2>&1") == 0;
}

render::FigureOptions view_options(const Outputs& o, const std::string& look,
                                   const CameraSpec& camera) {
  render::FigureOptions opt;
  opt.camera.azimuth = camera.azimuth, opt.camera.elevation = camera.elevation;
  opt.camera.distance = camera.distance, opt.camera.fov = camera.fov;
  opt.camera.projection = render::parse_projection(camera.projection);
  opt.camera.up = camera.up == "z" ? 'z' : 'y';
  opt.look = render::parse_look(look.empty() ? o.view.look : look);
  opt.opacity = o.view.opacity;
  opt.feature_angle = o.view.feature_angle;
  opt.cut_point_set = o.view.cut_point_set;
  opt.cut_point = render::Vec3(o.view.cut_point[0], o.view.cut_point[1], o.view.cut_point[2]);
  opt.cut_normal = render::Vec3(o.view.cut_normal[0], o.view.cut_normal[1], o.view.cut_normal[2]);
  return opt;
}

template <int D> struct OutputRenderer<D>::State {
  struct Due {
    int figure;
    double time;
  };
  std::multimap<long, Due> figures_due; // step -> figure and the time it asked for
  std::multimap<long, double> figure1_due;
  long tl_every = 0; // time-lapse: steps between moments
  std::vector<Snapshot<D>> frames, moments, figure1;
  std::vector<double> frame_ms, figure_ms, chart_ms;
  std::vector<json> samples; // charts: metrics every k steps
  long last_sample = -1, last_moment = -1;
  json written = json::array();
  json not_reached = json::array();
  std::unique_ptr<VtkSeries<D>> vtk;
};

template <int D>
OutputRenderer<D>::OutputRenderer(const LoadedScene<D>& scene, const std::string& file,
                                  const std::string& out_dir)
    : scene_(scene), file_(file), dir_(out_dir.empty() ? "." : out_dir) {
  const Outputs& o = scene.outputs;
  active_ = o.renders() || o.vtk.every > 0;
  if (!active_) return;
  st_ = std::make_unique<State>();
  for (int f = 0; f < int(o.figures.size()); ++f)
    for (double t : o.figures[f].times)
      st_->figures_due.insert({std::lround(t / scene.spec.dt), {f, t}});
  for (double t : o.figure1.times) st_->figure1_due.insert({std::lround(t / scene.spec.dt), t});
  if (o.timelapse.every_s > 0)
    st_->tl_every = std::max(1L, std::lround(o.timelapse.every_s / scene.spec.dt));
  if (o.vtk.every > 0) st_->vtk = std::make_unique<VtkSeries<D>>(o.vtk, dir_);
}

template <int D> OutputRenderer<D>::~OutputRenderer() = default;

template <int D> void OutputRenderer<D>::observe(const Simulation<D>& sim) {
  if (!active_) return;
  const auto t0 = Clock::now();
  const Outputs& o = scene_.outputs;
  const long step = sim.steps();
  State& st = *st_;
  const bool figure = st.figures_due.count(step) > 0;
  const bool frame = o.frames.every > 0 && step % o.frames.every == 0;
  const bool moment = st.tl_every > 0 && step % st.tl_every == 0;
  const bool fig1 = st.figure1_due.count(step) > 0;
  const bool vtk = st.vtk && step % o.vtk.every == 0;
  if (figure || frame || moment || fig1 || vtk) {
    const auto ts = Clock::now();
    const Snapshot<D> s = snapshot(sim, scene_.name);
    const double snap_ms = ms_since(ts);
    auto range = st.figures_due.equal_range(step);
    for (auto it = range.first; it != range.second; ++it) {
      const auto tf = Clock::now();
      const FigureOutput& fo = o.figures[it->second.figure];
      const render::Stage stage = render::parse_stage(fo.stage);
      auto opt = sized(view_options(o, fo.look, fo.own_camera ? fo.camera : o.camera), fo.format,
                       fo.width, fo.height);
      opt.world = fo.window;
      // A 3D figure with a look or camera of its own says so in its name, so that two figures
      // of one stage and time do not overwrite each other.
      std::string view;
      if (D == 3 && !fo.look.empty()) view += "-" + fo.look;
      if (D == 3 && fo.own_camera)
        view += "-az" + fmt("%g", fo.camera.azimuth) + "el" + fmt("%g", fo.camera.elevation);
      const std::string name =
          scene_.name + "-" + (stage == render::Stage::All ? "fig2" : render::stage_letter(stage)) +
          view + "-t" + fmt("%.3f", it->second.time) + "s" + render::extension(opt.format);
      write_file_atomically(dir_ + "/figures/" + name, [&](const std::string& tmp) {
        render::render_figure(s, stage, opt, tmp);
      });
      st.written.push_back("figures/" + name);
      st.figure_ms.push_back(snap_ms + ms_since(tf));
    }
    if (frame) {
      keep(st.frames, s);
      st.frame_ms.push_back(snap_ms);
    }
    if (moment) {
      keep(st.moments, s);
      st.last_moment = step;
    }
    if (fig1 && (st.figure1.empty() || st.figure1.back().steps != step)) keep(st.figure1, s);
    if (vtk) st.vtk->write(s, sim.v());
  }
  if (o.charts.every > 0 && step % o.charts.every == 0) {
    st.samples.push_back(metrics(sim));
    st.last_sample = step;
  }
  loop_s_ += std::chrono::duration<double>(Clock::now() - t0).count();
}

template <int D> void OutputRenderer<D>::finish_frames(json& r, json& ms, json& skipped) {
  const Outputs& o = scene_.outputs;
  State& st = *st_;
  if (st.frames.empty()) return;
  const std::string ext = render::extension(render::parse_format(o.frames.format));
  fs::create_directories(dir_ + "/frames");
  for (const auto& e : fs::directory_iterator(dir_ + "/frames")) // stale frames of an older run
    if (e.path().filename().string().rfind("frame_", 0) == 0) fs::remove(e.path());
  // One camera (the box of every frame), one size and one energy colour scale for all frames.
  auto opt = sized(view_options(o, o.frames.look, o.camera), o.frames.format, o.frames.width,
                   o.frames.height);
  share_box(st.frames, opt);
  // 3D: the 99th percentile of every frame's elements together (render::energy_top), so that
  // the few extreme elements of one frame do not darken every other.
  if constexpr (D == 3) {
    Eigen::Index n = 0;
    for (const auto& f : st.frames) n += f.energy_density.size();
    Eigen::VectorXd all(n);
    n = 0;
    for (const auto& f : st.frames)
      all.segment(n, f.energy_density.size()) = f.energy_density, n += f.energy_density.size();
    opt.energy_max = render::energy_top(all);
  } else {
    for (const auto& f : st.frames)
      if (f.energy_density.size() > 0)
        opt.energy_max = std::max(opt.energy_max, f.energy_density.maxCoeff());
  }
  const render::Stage stage = render::parse_stage(o.frames.stage);
  // One legend band for every frame (2D), so that the plot area and the view stay put.
  if constexpr (D == 2)
    for (size_t i = 0; i < st.frames.size(); ++i)
      opt.min_band =
          std::max(opt.min_band,
                   render::legend_band(i == 0 ? st.frames[0] : restored(st.frames[i], st.frames[0]),
                                       stage, opt));
  opt.height = render::figure_size(st.frames.front(), stage, opt).second;
  std::vector<std::string> pngs;
  std::vector<double> times;
  for (size_t i = 0; i < st.frames.size(); ++i) {
    const auto tf = Clock::now();
    char name[32];
    std::snprintf(name, sizeof name, "frame_%05zu", i);
    const std::string path = dir_ + "/frames/" + name + ext;
    const Snapshot<D> s = i == 0 ? st.frames[0] : restored(st.frames[i], st.frames[0]);
    write_file_atomically(
        path, [&](const std::string& tmp) { render::render_figure(s, stage, opt, tmp); });
    st.frame_ms[i] += ms_since(tf);
    pngs.push_back(path);
    times.push_back(s.time);
  }
  r["frames"] = {{"count", st.frames.size()},
                 {"every", o.frames.every},
                 {"stage", o.frames.stage},
                 {"size", {opt.width, opt.height}},
                 {"files", "frames/frame_00000" + ext + " ... frames/" +
                               fs::path(pngs.back()).filename().string()}};
  st.written.push_back("frames/ (" + std::to_string(pngs.size()) + " files)");
  ms["frame"] = mean(st.frame_ms);
  st.frames.clear();
  if (o.frames.flipbook) {
    const auto tb = Clock::now();
    write_atomically(dir_ + "/flipbook.html",
                     flipbook_html(scene_.name + ": " + render::stage_title(stage) + ", " +
                                       std::to_string(pngs.size()) + " frames",
                                   pngs, times, o.frames.fps));
    st.written.push_back("flipbook.html");
    ms["flipbook"] = ms_since(tb);
  }
  if (o.frames.video == "none") return;
  if (!have_ffmpeg()) {
    r["video"] = "not made: ffmpeg is not installed";
    skipped.push_back({{"stage", "video"},
                       {"why", "ffmpeg is not installed (command -v ffmpeg finds nothing): "
                               "no " +
                                   o.frames.video + "; the frames and the flipbook are there"}});
    return;
  }
  const auto tv = Clock::now();
  const std::string out = dir_ + "/animation." + o.frames.video;
  const std::string filter = o.frames.video == "gif"
                                 ? "split[a][b];[a]palettegen[p];[b][p]paletteuse"
                                 : "pad=ceil(iw/2)*2:ceil(ih/2)*2";
  write_file_atomically(out, [&](const std::string& tmp) {
    const std::string cmd =
        "ffmpeg -nostdin -y -loglevel error -framerate " + fmt("%g", o.frames.fps) + " -i " +
        shell_quote(dir_ + "/frames/frame_%05d.png") + " -vf " + shell_quote(filter) +
        (o.frames.video == "mp4" ? " -c:v libx264 -pix_fmt yuv420p" : "") + " " + shell_quote(tmp);
    if (std::system(cmd.c_str()) != 0)
      throw std::runtime_error(out + ": ffmpeg failed (" + cmd + ")");
  });
  st.written.push_back("animation." + o.frames.video);
  r["video"] = "animation." + o.frames.video;
  ms["video"] = ms_since(tv);
}

template <int D>
void OutputRenderer<D>::finish_timelapse(const Simulation<D>& sim, json& r, json& ms) {
  const Outputs& o = scene_.outputs;
  State& st = *st_;
  if (st.tl_every <= 0) return;
  // The moments every every_s, and the end of the run.
  const auto tt = Clock::now();
  if (st.last_moment != sim.steps()) keep(st.moments, snapshot(sim, scene_.name));
  const auto opt = sized(view_options(o, "", o.camera), o.timelapse.format, o.timelapse.width,
                         o.timelapse.height);
  const std::string name = "timelapse" + std::string(render::extension(opt.format));
  const std::vector<Snapshot<D>> moments = restored_all(st.moments);
  write_file_atomically(dir_ + "/" + name, [&](const std::string& tmp) {
    render::render_timelapse(moments, render::parse_stage(o.timelapse.stage), opt, tmp);
  });
  st.written.push_back(name);
  r["timelapse"] = {{"moments", st.moments.size()}, {"every_s", o.timelapse.every_s}};
  st.moments.clear();
  ms["timelapse"] = ms_since(tt);
}

template <int D> void OutputRenderer<D>::finish_figure1(json& r, json& ms, json& skipped) {
  const Outputs& o = scene_.outputs;
  State& st = *st_;
  if (o.figure1.times.empty()) return;
  json missing = json::array();
  for (const auto& [step, t] : st.figure1_due)
    if (step > scene_steps_) missing.push_back(t);
  if (!missing.empty())
    skipped.push_back({{"stage", "figure1"},
                       {"why", "the run ended before some of Figure 1's times: " + missing.dump() +
                                   " (drawn without them)"}});
  if (st.figure1.empty()) return;
  const auto t1 = Clock::now();
  const auto opt = sized(view_options(o, o.figure1.look, o.camera), o.figure1.format,
                         o.figure1.width, o.figure1.height);
  const std::string name = "figure1" + std::string(render::extension(opt.format));
  const std::vector<Snapshot<D>> moments = restored_all(st.figure1);
  write_file_atomically(dir_ + "/" + name,
                        [&](const std::string& tmp) { render::render_moments(moments, opt, tmp); });
  st.written.push_back(name);
  json times = json::array();
  for (const auto& m : moments) times.push_back(m.time);
  r["figure1"] = {{"moments", times}};
  st.figure1.clear();
  ms["figure1"] = ms_since(t1);
}

template <int D>
void OutputRenderer<D>::finish_charts(const Simulation<D>& sim, json& r, json& ms, json& skipped) {
  const Outputs& o = scene_.outputs;
  State& st = *st_;
  if (o.charts.every <= 0) return;
  // Charts of the time series (every k steps, and the last step).
  if (st.last_sample != sim.steps()) st.samples.push_back(metrics(sim));
  render::ChartOptions co;
  co.width = o.charts.width, co.height = o.charts.height;
  co.format = render::parse_format(o.charts.format);
  co.x_label = "time t [s]";
  const std::string ext = render::extension(co.format);
  std::vector<double> t;
  for (const auto& m : st.samples) t.push_back(m["time"]);
  auto series = [&](auto get) {
    std::vector<double> y;
    for (const auto& m : st.samples) y.push_back(get(m));
    return y;
  };
  auto chart = [&](const std::string& name, const std::vector<render::Line>& lines) {
    const auto tc = Clock::now();
    write_file_atomically(dir_ + "/charts/" + name + ext,
                          [&](const std::string& tmp) { render::render_chart(lines, co, tmp); });
    st.written.push_back("charts/" + name + ext);
    st.chart_ms.push_back(ms_since(tc));
  };
  const int n_splines = int(sim.splines().size());
  if (o.charts.lengths && n_splines > 0) {
    std::vector<render::Line> lines;
    for (int s = 0; s < n_splines; ++s) {
      const std::string name = sim.splines()[s].name;
      const unsigned c = render::chart_colour(s);
      lines.push_back({name + ": whole spline", t, series([&](const json& m) {
                         return m["splines"][s]["strain"].get<double>();
                       }),
                       c, false, false, true});
      lines.push_back({name + ": middle half", t, series([&](const json& m) {
                         return m["splines"][s]["middle_half_strain"].get<double>();
                       }),
                       c, true, false, true});
    }
    // Reference lines (a prediction the lesson states), dotted grey across the whole run.
    for (double ref : o.charts.strain_reference)
      lines.push_back({"reference " + fmt("%g", ref),
                       {t.front(), t.back()},
                       {ref, ref},
                       0x666666,
                       false,
                       false,
                       true,
                       true});
    co.title = scene_.name + ": spline strain (length / rest length - 1)";
    co.y_label = "strain";
    co.log_y = false;
    chart("lengths", lines);
  }
  if (o.charts.energies) {
    co.title = scene_.name + ": energies";
    co.y_label = "energy [J]";
    co.log_y = false;
    chart("energies",
          {{"kinetic", t, series([](const json& m) { return m["kinetic_energy"].get<double>(); })},
           {"elastic", t, series([](const json& m) { return m["elastic_energy"].get<double>(); })},
           {"spline", t, series([](const json& m) { return m["spline_energy"].get<double>(); })}});
  }
  if (o.charts.momentum) {
    auto norm = [](const json& v) {
      if (v.is_number()) return std::abs(v.get<double>());
      double s = 0;
      for (const auto& x : v) s += x.get<double>() * x.get<double>();
      return std::sqrt(s);
    };
    co.title = scene_.name + ": total momentum (log scale; zeros left out)";
    co.y_label = "|P| [kg m/s], |L| [kg m^2/s]";
    co.log_y = true;
    const auto P = series([&](const json& m) { return norm(m["linear_momentum"]); });
    const auto L = series([&](const json& m) { return norm(m["angular_momentum"]); });
    bool any = false;
    for (size_t i = 0; i < P.size(); ++i) any = any || P[i] > 0 || L[i] > 0;
    if (any)
      chart("momentum", {{"|linear momentum|", t, P}, {"|angular momentum|", t, L}});
    else
      skipped.push_back({{"stage", "charts/momentum"},
                         {"why", "the momentum is exactly zero at every sample: nothing to draw "
                                 "on a log scale"}});
  }
  if (o.charts.joints && sim.skeleton()) {
    // Each joint's angle: a hinge's, and the elevation of a bone that has an axis (a ball
    // joint's arm above the horizontal).
    std::vector<render::Line> lines;
    const json& first = st.samples.front()["bones"];
    for (size_t b = 0; b < first.size(); ++b) {
      const std::string name = first[b]["name"];
      const unsigned c = render::chart_colour(int(b));
      for (const char* key : {"angle", "elevation"}) {
        if (!first[b].contains(key) || first[b]["joint"] == "fixed") continue;
        lines.push_back({name + (key[0] == 'a' ? ": hinge angle" : ": elevation"), t,
                         series([&](const json& m) { return m["bones"][b][key].get<double>(); }), c,
                         key[0] == 'e', false, true});
      }
    }
    if (!lines.empty()) {
      co.title = scene_.name + ": joint angles";
      co.y_label = "angle [deg]";
      co.log_y = false;
      chart("joints", lines);
    }
  }
  if (o.charts.alphas && n_splines > 0) {
    std::vector<render::Line> lines;
    for (int s = 0; s < n_splines; ++s)
      lines.push_back({sim.splines()[s].name, t, series([&](const json& m) {
                         return m["splines"][s]["alpha_mean"].get<double>();
                       }),
                       render::chart_colour(s), false, false, true});
    co.title = scene_.name + ": contraction factor alpha (mean over each spline's segments)";
    co.y_label = "alpha";
    co.log_y = false;
    chart("alphas", lines);
  }
  r["charts"] = {{"samples", st.samples.size()}, {"every", o.charts.every}};
  ms["chart"] = mean(st.chart_ms);
  st.samples.clear();
}

template <int D>
void OutputRenderer<D>::finish(const Simulation<D>& sim, json& report, json& skipped) {
  const Outputs& o = scene_.outputs;
  if (!o.renders())
    skipped.push_back({{"stage", "rendering"},
                       {"why", "no figure outputs requested (outputs.figures, frames, timelapse, "
                               "figure1, charts): Cairo and PLplot never ran"}});
  if (!active_) return;
  State& st = *st_;
  if (st.vtk) report["vtk"] = st.vtk->finish();
  if (!o.renders()) return;
  const auto t_finish = Clock::now();
  scene_steps_ = sim.steps();
  json r;
  json ms;
  for (auto it = st.figures_due.upper_bound(sim.steps()); it != st.figures_due.end(); ++it)
    st.not_reached.push_back(it->second.time);
  if (!st.not_reached.empty())
    skipped.push_back({{"stage", "figures"},
                       {"why", "the run ended (step " + std::to_string(sim.steps()) +
                                   ") before some figure times: " + st.not_reached.dump()}});
  finish_frames(r, ms, skipped);
  finish_timelapse(sim, r, ms);
  finish_figure1(r, ms, skipped);
  finish_charts(sim, r, ms, skipped);
  if (!st.figure_ms.empty()) ms["figure"] = mean(st.figure_ms);
  r["written"] = st.written;
  r["render_ms"] = ms; // per frame / figure / chart (mean); time-lapse, flipbook, video: total
  r["render_s"] = loop_s_ + std::chrono::duration<double>(Clock::now() - t_finish).count();
  if (!st.not_reached.empty()) r["figure_times_not_reached"] = st.not_reached;
  report["rendering"] = r;
}

template class OutputRenderer<2>;
template class OutputRenderer<3>;

} // namespace actspline::app
