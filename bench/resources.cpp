// Suite `resources`: what a scene costs before it runs (issue 13, item 6).
//
//  - spline_setup: seconds to construct a spline of K control points and sample 40 arc-length
//    segments from it (Spline<2>, every basis), K = 250 .. 8000, with the fitted exponent of
//    time against K. Each basis evaluation touches only the (at most 4) control points whose
//    basis functions are non-zero, so the set-up is linear in K (it was quadratic: through
//    `actspline run`, 1000 B-spline points took 0.74 s and 2000 Catmull-Rom points 2.27 s).
//  - memory: app/resources.cpp's estimate of peak memory against the peak resident size
//    (the child's report: peak_memory_bytes) of `actspline run` on squares and boxes of growing
//    resolution,
//    two implicit co-rotational steps each; the ratio estimate / measured says how far the
//    limit behind --max-memory can be trusted.
//
// Writes DIR/resources.json. --quick: K up to 1000 and the two smallest meshes.
#include "bench/bench.hpp"

#include "app/resources.hpp"
#include "app/scene_io.hpp"
#include "core/spline.hpp"

#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

using namespace actspline;
using namespace actspline::app;

namespace {

// Least-squares slope of log y against log x.
double loglog_slope(const std::vector<double>& x, const std::vector<double>& y) {
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  const double n = double(x.size());
  for (size_t i = 0; i < x.size(); ++i) {
    const double a = std::log(x[i]), b = std::log(y[i]);
    sx += a, sy += b, sxx += a * a, sxy += a * b;
  }
  return (n * sxy - sx * sy) / (n * sxx - sx * sx);
}

json spline_setup(const bench::Options& opt) {
  const std::vector<int> Ks = opt.quick ? std::vector<int>{250, 500, 1000}
                                        : std::vector<int>{250, 500, 1000, 2000, 4000, 8000};
  json out = json::object();
  for (const auto& [basis, name] :
       {std::pair{Basis::Linear, "linear"}, std::pair{Basis::CatmullRom, "catmull-rom"},
        std::pair{Basis::BSpline, "bspline"}}) {
    json rows = json::array();
    std::vector<double> x, y;
    for (const int K : Ks) {
      // A wavy curve (not a straight line, so arc lengths are not trivially exact).
      std::vector<Eigen::Vector2d> g;
      for (int k = 0; k < K; ++k) {
        const double s = double(k) / (K - 1);
        g.emplace_back(s, 0.05 * std::sin(40 * s));
      }
      std::vector<double> times;
      for (int rep = 0; rep < 3; ++rep) {
        const bench::Stopwatch sw;
        const Spline<2> spline(g, basis);
        const auto pts = spline.sample_arclength(40);
        times.push_back(sw.seconds());
        if (pts.size() != 41) throw std::runtime_error("resources: spline sampling failed");
      }
      const double t = bench::quartiles(times).median;
      rows.push_back({{"control_points", K}, {"seconds", t}});
      x.push_back(K), y.push_back(t);
    }
    out[name] = {{"rows", rows}, {"exponent", loglog_slope(x, y)}};
    bench::progress(opt, std::string("resources: spline set-up ") + name + " exponent " +
                             std::to_string(loglog_slope(x, y)));
  }
  return out;
}

// Peak resident bytes of `actspline run SCENE` in a child process (this binary), as the child
// records it in its report (peak_memory_bytes: its own VmHWM; getrusage's ru_maxrss of a child
// would include this process's resident size at the fork).
double child_peak_bytes(const std::string& scene, const std::string& out_dir) {
  const pid_t pid = fork();
  if (pid < 0) throw std::runtime_error("resources: fork failed");
  if (pid == 0) {
    const int null = ::open("/dev/null", O_WRONLY);
    if (null >= 0) dup2(null, 1), dup2(null, 2);
    execl("/proc/self/exe", "actspline", "run", scene.c_str(), "--out", out_dir.c_str(),
          static_cast<char*>(nullptr));
    _exit(127);
  }
  int status = 0;
  if (waitpid(pid, &status, 0) != pid || !WIFEXITED(status) || WEXITSTATUS(status) != 0)
    throw std::runtime_error("resources: actspline run " + scene + " failed (status " +
                             std::to_string(status) + ")");
  std::ifstream in(out_dir + "/report.json");
  const json report = json::parse(in);
  return report.at("peak_memory_bytes").get<double>();
}

json memory(const bench::Options& opt) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::path(opt.out_dir) / "resources";
  fs::create_directories(dir);
  struct Case {
    int dim, n;
  };
  const std::vector<Case> cases = opt.quick
                                      ? std::vector<Case>{{2, 30}, {3, 8}}
                                      : std::vector<Case>{{2, 30}, {2, 100}, {2, 300}, {2, 600},
                                                          {3, 8},  {3, 16},  {3, 24},  {3, 36}};
  json rows = json::array();
  double lo = 1e300, hi = 0;
  for (const auto& c : cases) {
    json s = bench::lesson(opt, "lessons/01-contracting-bar/bar.json");
    if (c.dim == 2) {
      s["mesh"] = {
          {"type", "rectangle"}, {"length", 1.0}, {"height", 1.0}, {"nx", c.n}, {"ny", c.n}};
    } else {
      s = {{"dimension", 3},
           {"mesh",
            {{"type", "box"},
             {"lx", 1},
             {"ly", 1},
             {"lz", 1},
             {"nx", c.n},
             {"ny", c.n},
             {"nz", c.n}}},
           {"splines",
            {{{"control_points", {{0.1, 0, 0}, {0.9, 0, 0}}},
              {"segments", 40},
              {"activation", {{"type", "constant"}, {"alpha", 0.9}}}}}},
           {"integrator", {{"type", "implicit-euler"}, {"dt", 0.01}}}};
    }
    s["duration"] = 2 * s["integrator"].value("dt", 1e-3);
    s["outputs"] = json::object();
    char name_buf[32];
    std::snprintf(name_buf, sizeof name_buf, "d%d_n%d", c.dim, c.n);
    const std::string name = name_buf;
    const std::string file = (dir / (name + ".json")).string();
    std::ofstream(file) << s.dump(1);
    json resolved = s;
    const int dim = resolve(resolved, file);
    const ResourceEstimate e = estimate_resources(resolved, dim, file);
    const double measured = child_peak_bytes(file, (dir / name).string());
    const double ratio = e.bytes / measured;
    lo = std::min(lo, ratio), hi = std::max(hi, ratio);
    rows.push_back({{"dimension", c.dim},
                    {"elements", e.elements},
                    {"estimate_bytes", e.bytes},
                    {"measured_bytes", measured},
                    {"ratio", ratio}});
    bench::progress(opt, "resources: " + name + " estimate/measured " + std::to_string(ratio));
  }
  return {{"rows", rows}, {"ratio_min", lo}, {"ratio_max", hi}};
}

json run_resources(const bench::Options& opt) {
  json out = {{"spline_setup", spline_setup(opt)}, {"memory", memory(opt)}};
  bench::write_json(opt, "resources.json", out);
  json summary = {{"memory_ratio_min", out["memory"]["ratio_min"]},
                  {"memory_ratio_max", out["memory"]["ratio_max"]}};
  for (const auto& [basis, v] : out["spline_setup"].items())
    summary["spline_setup_exponent_" + basis] = v["exponent"];
  return summary;
}

} // namespace

ACTSPLINE_BENCH_SUITE(resources,
                      "spline set-up against control points; memory estimate against "
                      "measured peak memory",
                      run_resources);
