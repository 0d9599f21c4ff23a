// Suite `crawl`: lateral undulation (src2d/crawl.hpp). A snake with a travelling wave of
// contraction on alternating sides crawls on anisotropic ground friction; the suite measures the
// forward speed (mean centre-of-mass velocity along the initial heading over whole wave periods
// after a transient) against the wave frequency, the amplitude and the friction ratio
// mu_normal / mu_axial (1 = isotropic: no propulsion expected).
//
// Writes DIR/crawl.json (every run: parameters, speed, speed / wave speed, lateral speed,
// heading change, curvature amplitude, friction power, cost of transport, wall time) and the
// charts DIR/crawl/speed_frequency.png, speed_amplitude.png, speed_friction.png. `--quick` runs
// two points per sweep on a coarse mesh and short runs: it checks the shape of the output only.
#include "bench/bench.hpp"

#include "render/charts.hpp"
#include "src2d/crawl.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

using namespace actspline;
using bench::json;
using src2d::CrawlOptions;
using src2d::CrawlResult;

namespace {

// The recommended crawl (src2d::CrawlOptions defaults): f = 1 Hz, A = 0.3, lambda = 0.75 m,
// mu_axial = 0.1, mu_normal = 0.3 (ratio 3), eps = 0.01 m/s, 40 x 4 cells, dt = 2 ms.
CrawlOptions base(const bench::Options& opt) {
  CrawlOptions o;
  if (opt.quick) o.n_along = 20, o.n_across = 2, o.dt = 5e-3;
  return o;
}

// One wave period of transient (at least 0.5 s: the friction relaxes the body's momentum in
// about v / (mu g) ~ 0.1 s), then two whole periods measured (one in --quick).
void set_times(const bench::Options& opt, CrawlOptions& o) {
  const double T = 1 / o.wave.frequency;
  o.transient = opt.quick ? 0.5 * T : std::max(T, 0.5);
  o.duration = o.transient + (opt.quick ? 1 : 2) * T;
}

std::string fmt(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
}

struct Point {
  double x;
  CrawlResult r;
  double wall;
};

json to_json(const CrawlOptions& o, const CrawlResult& r, double wall) {
  const double g = o.gravity;
  return {
      {"frequency_hz", o.wave.frequency},
      {"amplitude", o.wave.amplitude},
      {"wavelength_m", o.wave.wavelength},
      {"mu_axial", o.mu_axial},
      {"mu_normal", o.mu_normal},
      {"friction_ratio", o.mu_normal / o.mu_axial},
      {"wave_speed_m_s", r.wave_speed},
      {"speed_m_s", r.speed},
      {"speed_over_wave_speed", r.speed / r.wave_speed},
      {"lateral_speed_m_s", r.lateral_speed},
      {"heading_change_rad", r.heading_change},
      {"curvature_amplitude_1_m", r.curvature_amplitude},
      {"friction_power_w", r.dissipation},
      // Energy dissipated per weight and distance (the cost of transport, dimensionless).
      {"cost_of_transport", r.speed > 0 ? r.dissipation / (r.mass * g * r.speed) : std::nan("")},
      {"window_s", {r.window_start, r.window_end}},
      {"periods", r.periods},
      {"steps", r.steps},
      {"wall_s", wall}};
}

struct Sweep {
  std::string id, title, x_label, parameter;
  std::vector<double> values;
  void (*apply)(CrawlOptions&, double);
  std::vector<Point> points;
};

void chart(const bench::Options& opt, const Sweep& s, const std::string& path, bool log_x,
           const render::Line* reference) {
  using render::Line;
  Line fwd, lat, eff;
  fwd.label = "forward (COM along +x)";
  fwd.markers = true;
  fwd.colour = render::chart_colour(0);
  lat.label = "lateral (COM along +y)";
  lat.markers = true;
  lat.dashed = true;
  lat.colour = render::chart_colour(1);
  for (const Point& p : s.points) {
    fwd.x.push_back(p.x), fwd.y.push_back(p.r.speed);
    lat.x.push_back(p.x), lat.y.push_back(p.r.lateral_speed);
  }
  std::vector<Line> lines = {fwd, lat};
  if (reference) lines.push_back(*reference);
  Line zero;
  zero.colour = 0x888888;
  zero.dashed = true;
  zero.x = {s.points.front().x, s.points.back().x}, zero.y = {0, 0};
  lines.push_back(zero);
  render::ChartOptions o;
  o.title = s.title + (opt.quick ? " (--quick: shape only)" : "");
  o.x_label = s.x_label;
  o.y_label = "mean COM speed [m/s]";
  o.log_x = log_x;
  o.width = 1000, o.height = 560;
  render::render_chart(lines, o, path);
}

json run_crawl_suite(const bench::Options& opt) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::path(opt.out_dir) / "crawl";
  fs::create_directories(dir);
  const CrawlOptions b = base(opt);
  std::vector<Sweep> sweeps = {
      {"frequency",
       "Speed vs wave frequency (A 0.3, lambda 0.75 m, mu 0.1/0.3)",
       "wave frequency f [Hz]",
       "frequency_hz",
       opt.quick ? std::vector<double>{1, 2} : std::vector<double>{0.5, 1, 1.5, 2, 3},
       [](CrawlOptions& o, double v) { o.wave.frequency = v; },
       {}},
      {"amplitude",
       "Speed vs amplitude (f 1 Hz, lambda 0.75 m, mu 0.1/0.3)",
       "amplitude A (alpha down to 1 - A)",
       "amplitude",
       opt.quick ? std::vector<double>{0.15, 0.3} : std::vector<double>{0.1, 0.2, 0.3, 0.4, 0.5},
       [](CrawlOptions& o, double v) { o.wave.amplitude = v; },
       {}},
      {"friction",
       "Speed vs friction ratio (mu_axial 0.1, A 0.3, f 1 Hz)",
       "mu_normal / mu_axial (1 = isotropic)",
       "friction_ratio",
       opt.quick ? std::vector<double>{1, 3} : std::vector<double>{1, 1.5, 2, 3, 5, 10},
       [](CrawlOptions& o, double v) { o.mu_normal = v * o.mu_axial; },
       {}},
  };
  json out = {{"benchmark", "crawl"},
              {"quick", opt.quick},
              {"base",
               {{"frequency_hz", b.wave.frequency},
                {"amplitude", b.wave.amplitude},
                {"wavelength_m", b.wave.wavelength},
                {"direction", b.wave.direction},
                {"mu_axial", b.mu_axial},
                {"mu_normal", b.mu_normal},
                {"regularize_m_s", b.regularize},
                {"n_along", b.n_along},
                {"n_across", b.n_across},
                {"dt_s", b.dt},
                {"kappa_n", b.kappa},
                {"integrator", "implicit-euler"}}},
              {"sweeps", json::object()}};
  json summary = {{"sweeps", json::object()}};
  if (opt.progress)
    std::fprintf(stderr, "%-10s %8s | %8s %8s %8s %8s %8s | %6s\n", "sweep", "value", "speed",
                 "/fλ", "lateral", "heading", "curv", "wall");
  for (Sweep& s : sweeps) {
    json rows = json::array();
    for (double v : s.values) {
      CrawlOptions o = b;
      s.apply(o, v);
      set_times(opt, o);
      const bench::Stopwatch sw;
      const CrawlResult r = src2d::run_crawl(o);
      const double wall = sw.seconds();
      s.points.push_back({v, r, wall});
      rows.push_back(to_json(o, r, wall));
      if (opt.progress)
        std::fprintf(stderr, "%-10s %8.3g | %8.4f %8.4f %8.4f %8.4f %8.3f | %5.2fs\n", s.id.c_str(),
                     v, r.speed, r.speed / r.wave_speed, r.lateral_speed, r.heading_change,
                     r.curvature_amplitude, wall);
    }
    const std::string png = "speed_" + s.id + ".png";
    // Coulomb friction does not depend on the sliding speed: in the quasi-static limit the
    // whole motion scales with f, so U = (U / f lambda at the base frequency) f lambda.
    render::Line ref;
    if (s.id == "frequency")
      for (const Point& p : s.points)
        if (p.x == b.wave.frequency) {
          ref.label = "U ~ f (through " + fmt(p.x) + " Hz)";
          ref.colour = 0x888888;
          ref.dashed = true;
          for (const Point& q : s.points)
            ref.x.push_back(q.x), ref.y.push_back(p.r.speed / p.r.wave_speed * q.r.wave_speed);
        }
    chart(opt, s, (dir / png).string(), s.id == "friction", ref.x.empty() ? nullptr : &ref);
    out["sweeps"][s.id] = {{"parameter", s.parameter}, {"runs", rows}, {"chart", "crawl/" + png}};
    json sm = json::array();
    for (const Point& p : s.points) sm.push_back({p.x, p.r.speed});
    summary["sweeps"][s.id] = {{"parameter", s.parameter}, {"speed_m_s", sm}};
  }
  // Resolution: the recommended crawl on finer meshes and steps (the sweeps' error bar).
  json res = json::array();
  const std::vector<std::array<double, 3>> grids =
      opt.quick ? std::vector<std::array<double, 3>>{{20, 2, 5e-3}, {30, 3, 5e-3}}
                : std::vector<std::array<double, 3>>{
                      {40, 4, 2e-3}, {40, 4, 1e-3}, {60, 6, 1e-3}, {80, 8, 1e-3}};
  std::vector<double> res_speed;
  for (const auto& [nx, ny, dt] : grids) {
    CrawlOptions o = b;
    o.n_along = int(nx), o.n_across = int(ny), o.dt = dt;
    set_times(opt, o);
    const bench::Stopwatch sw;
    const CrawlResult r = src2d::run_crawl(o);
    json row = to_json(o, r, sw.seconds());
    row["n_along"] = o.n_along, row["n_across"] = o.n_across, row["dt_s"] = o.dt;
    res.push_back(row);
    res_speed.push_back(r.speed);
    if (opt.progress)
      std::fprintf(stderr, "%-10s %3dx%d %.0e | %8.4f %8.4f %8.4f %8.4f %8.3f | %5.2fs\n",
                   "resolution", o.n_along, o.n_across, o.dt, r.speed, r.speed / r.wave_speed,
                   r.lateral_speed, r.heading_change, r.curvature_amplitude, sw.seconds());
  }
  out["resolution"] = res;
  summary["resolution_spread"] = (*std::max_element(res_speed.begin(), res_speed.end()) -
                                  *std::min_element(res_speed.begin(), res_speed.end())) /
                                 std::abs(res_speed.back());

  // Headline numbers: the recommended crawl and its isotropic counterpart (friction sweep).
  const auto& fr = sweeps[2].points;
  for (const Point& p : fr) {
    if (p.x == 1) summary["isotropic_speed_m_s"] = p.r.speed;
    if (p.x == 3) {
      summary["default_speed_m_s"] = p.r.speed;
      summary["default_speed_over_wave_speed"] = p.r.speed / p.r.wave_speed;
    }
  }
  bench::write_json(opt, "crawl.json", out);
  summary["charts"] = {"crawl/speed_frequency.png", "crawl/speed_amplitude.png",
                       "crawl/speed_friction.png"};
  return summary;
}

} // namespace

ACTSPLINE_BENCH_SUITE(crawl,
                      "lateral undulation: crawl speed against frequency, amplitude, friction",
                      run_crawl_suite);
