#include "app/outputs.hpp"

#include "app/run.hpp"
#include "app/scene_io.hpp"
#include "render/charts.hpp"
#include "render/snapshot.hpp"
#include "render/stages.hpp"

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

// Everything a stored snapshot shares with the first one (topology, rest shape, binding) is
// dropped while it waits, and put back before it is drawn.
void strip(Snapshot<2>& s) {
  s.X0.resize(2, 0);
  s.T.resize(3, 0);
  s.boundary.clear();
  for (auto& sp : s.splines) {
    sp.p0.resize(2, 0);
    sp.element.clear();
    sp.W = RowOperator<2>{};
    sp.control.clear();
  }
}

Snapshot<2> restored(const Snapshot<2>& s, const Snapshot<2>& base) {
  Snapshot<2> r = s;
  r.X0 = base.X0, r.T = base.T, r.boundary = base.boundary;
  for (size_t i = 0; i < r.splines.size() && i < base.splines.size(); ++i) {
    r.splines[i].p0 = base.splines[i].p0;
    r.splines[i].element = base.splines[i].element;
    r.splines[i].W = base.splines[i].W;
    r.splines[i].control = base.splines[i].control;
  }
  return r;
}

render::FigureOptions figure_options(const std::string& format, int width, int height) {
  render::FigureOptions o;
  o.format = render::parse_format(format);
  o.width = width, o.height = height;
  return o;
}

} // namespace

void write_file_atomically(const std::string& path,
                           const std::function<void(const std::string& tmp)>& write) {
  const fs::path p(path);
  if (p.has_parent_path()) fs::create_directories(p.parent_path());
  const fs::path tmp = p.parent_path() / ("." + p.stem().string() + ".tmp" +
                                          std::to_string(::getpid()) + p.extension().string());
  try {
    write(tmp.string());
    if (!fs::exists(tmp)) throw std::runtime_error(path + ": nothing was written");
    fs::rename(tmp, p);
  } catch (...) {
    std::error_code ec;
    fs::remove(tmp, ec);
    throw;
  }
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

template <int D> struct OutputRenderer<D>::State {
  struct Due {
    int figure;
    double time;
  };
  std::multimap<long, Due> figures_due; // step -> figure and the time it asked for
  long tl_every = 0;                    // time-lapse: steps between moments
  std::vector<Snapshot<2>> frames, moments;
  Snapshot<2> base; // the first snapshot, complete
  bool have_base = false;
  std::vector<double> frame_ms, figure_ms, chart_ms;
  std::vector<json> samples; // charts: metrics every k steps
  long last_sample = -1, last_moment = -1;
  json written = json::array();
  json not_reached = json::array();
};

template <int D>
OutputRenderer<D>::OutputRenderer(const LoadedScene<D>& scene, const std::string& file,
                                  const std::string& out_dir)
    : scene_(scene), file_(file), dir_(out_dir.empty() ? "." : out_dir) {
  active_ = scene.outputs.renders();
  if (!active_) return;
  st_ = std::make_unique<State>();
  const Outputs& o = scene.outputs;
  for (int f = 0; f < int(o.figures.size()); ++f)
    for (double t : o.figures[f].times)
      st_->figures_due.insert({std::lround(t / scene.spec.dt), {f, t}});
  if (o.timelapse.every_s > 0)
    st_->tl_every = std::max(1L, std::lround(o.timelapse.every_s / scene.spec.dt));
}

template <int D> OutputRenderer<D>::~OutputRenderer() = default;

template <int D> void OutputRenderer<D>::observe(const Simulation<D>& sim) {
  if (!active_) return;
  const auto t0 = Clock::now();
  const Outputs& o = scene_.outputs;
  const long step = sim.steps();
  State& st = *st_;
  if constexpr (D == 2) {
    const bool figure = st.figures_due.count(step) > 0;
    const bool frame = o.frames.every > 0 && step % o.frames.every == 0;
    const bool moment = st.tl_every > 0 && step % st.tl_every == 0;
    if (figure || frame || moment || !st.have_base) {
      const auto ts = Clock::now();
      Snapshot<2> s = snapshot(sim, scene_.name);
      const double snap_ms = ms_since(ts);
      if (!st.have_base) st.base = s, st.have_base = true;
      auto range = st.figures_due.equal_range(step);
      for (auto it = range.first; it != range.second; ++it) {
        const auto tf = Clock::now();
        const FigureOutput& fo = o.figures[it->second.figure];
        const render::Stage stage = render::parse_stage(fo.stage);
        auto opt = figure_options(fo.format, fo.width, fo.height);
        opt.world = fo.window;
        const std::string name =
            scene_.name + "-" +
            (stage == render::Stage::All ? "fig2" : render::stage_letter(stage)) + "-t" +
            fmt("%.3f", it->second.time) + "s" + render::extension(opt.format);
        write_file_atomically(dir_ + "/figures/" + name, [&](const std::string& tmp) {
          render::render_figure(s, stage, opt, tmp);
        });
        st.written.push_back("figures/" + name);
        st.figure_ms.push_back(snap_ms + ms_since(tf));
      }
      if (frame) {
        Snapshot<2> f = s;
        if (!st.frames.empty()) strip(f);
        st.frames.push_back(std::move(f));
        st.frame_ms.push_back(snap_ms);
      }
      if (moment) {
        Snapshot<2> m = s;
        if (!st.moments.empty()) strip(m);
        st.moments.push_back(std::move(m));
        st.last_moment = step;
      }
    }
  }
  if (o.charts.every > 0 && step % o.charts.every == 0) {
    st.samples.push_back(metrics(sim));
    st.last_sample = step;
  }
  loop_s_ += std::chrono::duration<double>(Clock::now() - t0).count();
}

template <int D>
void OutputRenderer<D>::finish(const Simulation<D>& sim, json& report, json& skipped) {
  if (!active_) {
    skipped.push_back({{"stage", "rendering"},
                       {"why", "no figure outputs requested (outputs.figures, frames, timelapse, "
                               "charts): Cairo and PLplot never ran"}});
    return;
  }
  const auto t_finish = Clock::now();
  const Outputs& o = scene_.outputs;
  State& st = *st_;
  json r;
  json ms;
  for (auto it = st.figures_due.upper_bound(sim.steps()); it != st.figures_due.end(); ++it)
    st.not_reached.push_back(it->second.time);
  if (!st.not_reached.empty())
    skipped.push_back({{"stage", "figures"},
                       {"why", "the run ended (step " + std::to_string(sim.steps()) +
                                   ") before some figure times: " + st.not_reached.dump()}});

  if constexpr (D == 2) {
    // Frames: drawn now, all with one camera (the union of every frame's box) and one size.
    if (!st.frames.empty()) {
      const std::string ext = render::extension(render::parse_format(o.frames.format));
      fs::create_directories(dir_ + "/frames");
      for (const auto& e : fs::directory_iterator(dir_ + "/frames")) // stale frames of an older run
        if (e.path().filename().string().rfind("frame_", 0) == 0) fs::remove(e.path());
      auto opt = figure_options(o.frames.format, o.frames.width, o.frames.height);
      std::array<double, 4> box = render::world_bounds(st.frames.front());
      for (const auto& f : st.frames) { // stripped frames: their current shape and splines
        const auto b = render::world_bounds(f);
        box = {std::min(box[0], b[0]), std::min(box[1], b[1]), std::max(box[2], b[2]),
               std::max(box[3], b[3])};
      }
      opt.world = box;
      for (const auto& f : st.frames) // one energy colour scale for the whole animation
        if (f.energy_density.size() > 0)
          opt.energy_max = std::max(opt.energy_max, f.energy_density.maxCoeff());
      const render::Stage stage = render::parse_stage(o.frames.stage);
      opt.height = render::figure_size(st.frames.front(), stage, opt).second;
      std::vector<std::string> pngs;
      std::vector<double> times;
      for (size_t i = 0; i < st.frames.size(); ++i) {
        const auto tf = Clock::now();
        char name[32];
        std::snprintf(name, sizeof name, "frame_%05zu", i);
        const std::string path = dir_ + "/frames/" + name + ext;
        const Snapshot<2> s = i == 0 ? st.frames[0] : restored(st.frames[i], st.base);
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
      if (o.frames.video != "none") {
        if (!have_ffmpeg()) {
          r["video"] = "not made: ffmpeg is not installed";
          skipped.push_back(
              {{"stage", "video"},
               {"why", "ffmpeg is not installed (command -v ffmpeg finds nothing): "
                       "no " +
                           o.frames.video + "; the frames and the flipbook are there"}});
        } else {
          const auto tv = Clock::now();
          const std::string out = dir_ + "/animation." + o.frames.video;
          const std::string filter = o.frames.video == "gif"
                                         ? "split[a][b];[a]palettegen[p];[b][p]paletteuse"
                                         : "pad=ceil(iw/2)*2:ceil(ih/2)*2";
          write_file_atomically(out, [&](const std::string& tmp) {
            const std::string cmd =
                "ffmpeg -nostdin -y -loglevel error -framerate " + fmt("%g", o.frames.fps) +
                " -i " + shell_quote(dir_ + "/frames/frame_%05d.png") + " -vf " +
                shell_quote(filter) +
                (o.frames.video == "mp4" ? " -c:v libx264 -pix_fmt yuv420p" : "") + " " +
                shell_quote(tmp);
            if (std::system(cmd.c_str()) != 0)
              throw std::runtime_error(out + ": ffmpeg failed (" + cmd + ")");
          });
          st.written.push_back("animation." + o.frames.video);
          r["video"] = "animation." + o.frames.video;
          ms["video"] = ms_since(tv);
        }
      }
    }
    // Time-lapse: the moments every every_s, and the end of the run.
    if (st.tl_every > 0) {
      const auto tt = Clock::now();
      if (st.last_moment != sim.steps()) {
        Snapshot<2> s = snapshot(sim, scene_.name);
        if (!st.moments.empty()) strip(s);
        st.moments.push_back(std::move(s));
      }
      const auto opt = figure_options(o.timelapse.format, o.timelapse.width, o.timelapse.height);
      const std::string name = "timelapse" + std::string(render::extension(opt.format));
      write_file_atomically(dir_ + "/" + name, [&](const std::string& tmp) {
        render::render_timelapse(st.moments, render::parse_stage(o.timelapse.stage), opt, tmp);
      });
      st.written.push_back(name);
      r["timelapse"] = {{"moments", st.moments.size()}, {"every_s", o.timelapse.every_s}};
      st.moments.clear();
      ms["timelapse"] = ms_since(tt);
    }
  }

  // Charts of the time series (every k steps, and the last step).
  if (o.charts.every > 0) {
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
      co.title = scene_.name + ": spline strain (length / rest length - 1)";
      co.y_label = "strain";
      co.log_y = false;
      chart("lengths", lines);
    }
    if (o.charts.energies) {
      co.title = scene_.name + ": energies";
      co.y_label = "energy [J]";
      co.log_y = false;
      chart(
          "energies",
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
    r["charts"] = {{"samples", st.samples.size()}, {"every", o.charts.every}};
    ms["chart"] = mean(st.chart_ms);
    st.samples.clear();
  }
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
