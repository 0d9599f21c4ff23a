// actspline: run activation-spline scenes from the command line.
//
//   actspline run SCENE.json [--out DIR] [--steps N] [--set /json/pointer=value ...]
//   actspline figure SCENE.json --stage a|b|c|d|all [--time T] [--format png|svg|pdf]
//                   [--size WxH] [--view AZ,EL[,persp]] [--look L] [--section X,Y,Z,NX,NY,NZ]
//                   [--out DIR] [--set /json/pointer=value ...]
//   actspline params            every scene parameter with default, unit and range (Markdown)
#include "app/figure.hpp"
#include "app/output_dir.hpp"
#include "app/resources.hpp"
#include "app/run.hpp"
#include "app/scene_io.hpp"
#include "app/scene_schema.hpp"
#include "bench/bench.hpp"

#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

namespace {

constexpr const char* kUsage =
    "usage: actspline run SCENE.json [--out DIR] [--steps N] [--threads N] [--max-memory SIZE]\n"
    "                     [--strict] [--set /json/pointer=value ...]\n"
    "       actspline figure SCENE.json [--stage a|b|c|d|all] [--time T] [--format png|svg|pdf]\n"
    "                        [--size WxH] [--view AZ,EL[,persp|ortho]]\n"
    "                        [--look auto|surface|see-through|section]\n"
    "                        [--section X,Y,Z,NX,NY,NZ] [--out DIR] [--max-memory SIZE]\n"
    "                        [--set /json/pointer=value ...]\n"
    "       actspline bench [--quick] [--only SUITE[,SUITE]] [--list] [--out DIR]\n"
    "       actspline params\n"
    "\n"
    "run     runs a scene and writes DIR/report.json and DIR/state.json (DIR defaults to\n"
    "        out/<scene name>); --set overrides one scene value before validation, e.g.\n"
    "        --set /splines/0/activation/alpha=0.8; --steps replaces duration / dt; --threads\n"
    "        sets /integrator/threads (element loops; results do not depend on it);\n"
    "        --max-memory (default half the machine's memory; run and figure) refuses a\n"
    "        scene whose estimated memory is larger, before building it; --strict makes\n"
    "        a run with warnings (inverted elements, fallbacks, ...) exit with status 4.\n"
    "        It also draws what the scene's outputs ask for: figures at chosen times\n"
    "        (DIR/figures/), frames every k steps (DIR/frames/, DIR/flipbook.html, a video\n"
    "        with ffmpeg), a time-lapse (DIR/timelapse.png), Figure 1 (DIR/figure1.png),\n"
    "        charts of the time series (DIR/charts/) and files for ParaView (DIR/vtk/,\n"
    "        DIR/body.pvd).\n"
    "figure  runs a scene up to time T (default: its duration) and draws the stages of\n"
    "        Figure 2: a binding, b spline forces, c transfer, d update, all (four panels,\n"
    "        the default); PNG by default, --size 1600x0 sets the width (0: height from\n"
    "        the body's shape); writes DIR/<scene>-<stage>.<ext> (DIR defaults to out/<scene>).\n"
    "        3D scenes use outputs.camera and outputs.view; --view sets azimuth and elevation\n"
    "        [deg] (and the projection), --look how the body is drawn, --section a cut plane\n"
    "        through point X,Y,Z [m] with normal NX,NY,NZ (implies --look section).\n"
    "bench   runs the benchmark suites (run time against error, stage timing, stability,\n"
    "        savings of skipped work, ...) and writes DIR/<suite>.json, charts and\n"
    "        DIR/bench.json (DIR defaults to out/bench); --quick is a reduced sweep that\n"
    "        checks the output's shape; --list names the suites.\n"
    "params  prints every scene parameter with its default, unit and allowed range.\n"
    "\n"
    "exit status: 0 ok, 1 I/O error writing outputs, 2 bad input (an unreadable scene file\n"
    "included), 3 the run went numerically wrong, 4 run --strict and the run had warnings\n";

struct Usage : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Joins the parts of a message (an ostringstream sidesteps a GCC 12 -Wrestrict false positive
// on chains of std::string operator+).
template <class... T> std::string cat(const T&... parts) {
  std::ostringstream os;
  (os << ... << parts);
  return os.str();
}

/// What `run` and `figure` share: one scene file, --out DIR, --set /ptr=value. Other options go
/// to `extra(option, value)`, which returns false for an option it does not know; `value(what)`
/// takes the option's argument.
struct SceneArgs {
  std::string scene_file, out_dir;
  std::vector<std::string> sets;
  std::uint64_t max_memory = actspline::app::default_memory_limit();
};

/// Calls take(arg, value) for each argument after the command; value(what) consumes the next
/// argument, or fails naming `what` when there is none. take returns false for an argument it
/// does not know, which is an error.
template <class Take> void for_each_arg(int argc, char** argv, Take&& take) {
  for (int i = 2; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&](const char* what) {
      if (i + 1 >= argc) throw Usage(cat(a, " needs ", what));
      return std::string(argv[++i]);
    };
    bool known = false;
    try {
      known = take(a, value);
    } catch (const std::invalid_argument& e) {
      throw Usage(e.what());
    }
    if (!known) throw Usage(cat("unknown option ", a));
  }
}

template <class Extra>
SceneArgs parse_scene_args(int argc, char** argv, const char* command, Extra&& extra) {
  SceneArgs args;
  for_each_arg(argc, argv, [&](const std::string& a, auto& value) {
    if (a == "--out")
      args.out_dir = value("a directory");
    else if (a == "--set")
      args.sets.push_back(value("/json/pointer=value"));
    else if (a == "--max-memory")
      args.max_memory = actspline::app::parse_memory_size(value("a size such as 8G"));
    else if (a == "--threads") // the scene's integrator/threads, validated with the scene
      args.sets.push_back("/integrator/threads=" + value("a thread count"));
    else if (!a.empty() && a[0] == '-')
      return bool(extra(a, value));
    else if (args.scene_file.empty())
      args.scene_file = a;
    else
      throw Usage(cat("only one scene file, got ", args.scene_file, " and ", a));
    return true;
  });
  if (args.scene_file.empty()) throw Usage(cat(command, " needs a scene file"));
  if (args.out_dir.empty())
    args.out_dir = cat("out/", std::filesystem::path(args.scene_file).stem().string());
  return args;
}

/// The scene file with its --set overrides, validated and with every default filled in, and
/// refused before anything is built when its estimated memory exceeds --max-memory.
actspline::app::json load_scene(const SceneArgs& args, int& dim) {
  using namespace actspline::app;
  json j = read_json(args.scene_file);
  apply_overrides(j, args.sets, args.scene_file);
  dim = resolve(j, args.scene_file);
  check_resources(estimate_resources(j, dim, args.scene_file), args.max_memory, args.scene_file);
  return j;
}

int run_command(int argc, char** argv) {
  using namespace actspline;
  using namespace actspline::app;
  RunOptions opt;
  bool strict = false;
  const SceneArgs args =
      parse_scene_args(argc, argv, "run", [&](const std::string& a, auto& value) {
        if (a == "--strict") return strict = true;
        if (a != "--steps") return false;
        const std::string v = value("a number of steps");
        char* end = nullptr;
        errno = 0;
        const long n = std::strtol(v.c_str(), &end, 10);
        if (v.empty() || !std::isdigit(static_cast<unsigned char>(v[0])) || *end != '\0' ||
            errno == ERANGE || n > kMaxSteps)
          throw Usage(
              cat("--steps must be a whole number from 0 to ", kMaxSteps, " (got ", v, ")"));
        opt.steps = n;
        return true;
      });
  int dim = 2;
  json j = load_scene(args, dim);
  opt.out_dir = args.out_dir;
  opt.progress = true;
  const std::string& file = args.scene_file;
  const OutputDir out(opt.out_dir); // created, locked, cleared of a killed run's temporaries
  opt.run_id = out.run_id();
  opt.removed_temporaries = out.removed();
  const json report = dim == 2 ? run<2>(build_scene<2>(j, file), file, opt)
                               : run<3>(build_scene<3>(j, file), file, opt);
  std::printf("%s: %ld steps of %g s in %.3f s; wrote %s/report.json\n", file.c_str(),
              report["steps"].get<long>(), report["dt"].get<double>(),
              report["wall_time_s"].get<double>(), opt.out_dir.c_str());
  std::fputs(summary(report).c_str(), stdout);
  if (strict && !report["warnings"].empty()) {
    std::fprintf(stderr, "actspline: --strict: %zu warning(s); exit status 4\n",
                 report["warnings"].size());
    return 4;
  }
  return 0;
}

int figure_command(int argc, char** argv) {
  using namespace actspline;
  using namespace actspline::app;
  FigureRequest req;
  const SceneArgs args =
      parse_scene_args(argc, argv, "figure", [&](const std::string& a, auto& value) {
        if (a == "--stage")
          req.stage = render::parse_stage(value("a, b, c, d or all"));
        else if (a == "--format")
          req.options.format = render::parse_format(value("png, svg or pdf"));
        else if (a == "--time") {
          const std::string v = value("a time in seconds");
          char* end = nullptr;
          const double t = std::strtod(v.c_str(), &end);
          if (v.empty() || std::isspace(static_cast<unsigned char>(v[0])) || *end != '\0' ||
              !(t >= 0) || !std::isfinite(t))
            throw Usage(cat("--time must be a number of seconds >= 0 (got ", v, ")"));
          req.time = t;
        } else if (a == "--size") {
          const std::string v = value("WxH");
          int w = 0, h = 0;
          char tail = 0;
          if (std::sscanf(v.c_str(), "%dx%d%c", &w, &h, &tail) != 2 || w < 64 || w > 20000 ||
              h < 0 || h > 20000 || (h > 0 && h < 64))
            throw Usage(cat("--size must be WxH with 64 <= W <= 20000 and H = 0 (automatic) or ",
                            "64 <= H <= 20000 (got ", v, ")"));
          req.options.width = w, req.options.height = h;
        } else if (a == "--view") {
          const std::string v = value("AZ,EL[,persp|ortho]");
          double az = 0, el = 0;
          char proj[16] = "", tail = 0;
          const int got = std::sscanf(v.c_str(), "%lf,%lf,%15[a-z]%c", &az, &el, proj, &tail);
          if ((got != 2 && got != 3) || !(az >= -360 && az <= 360) || !(el >= -90 && el <= 90) ||
              (got == 3 && std::strcmp(proj, "persp") != 0 && std::strcmp(proj, "ortho") != 0))
            throw Usage(cat("--view must be AZ,EL or AZ,EL,persp or AZ,EL,ortho in degrees with ",
                            "-360 <= AZ <= 360 and -90 <= EL <= 90 (got ", v, ")"));
          req.azimuth = az, req.elevation = el;
          if (got == 3) req.projection = std::string(proj);
        } else if (a == "--look") {
          req.look = value("auto, surface, see-through or section");
          render::parse_look(req.look); // throws std::invalid_argument: a usage error
        } else if (a == "--section") {
          const std::string v = value("X,Y,Z,NX,NY,NZ");
          double p[6];
          char tail = 0;
          if (std::sscanf(v.c_str(), "%lf,%lf,%lf,%lf,%lf,%lf%c", &p[0], &p[1], &p[2], &p[3], &p[4],
                          &p[5], &tail) != 6 ||
              !(p[3] * p[3] + p[4] * p[4] + p[5] * p[5] > 0))
            throw Usage(cat("--section must be X,Y,Z,NX,NY,NZ: a point of the cut plane [m] and ",
                            "its normal (not zero) (got ", v, ")"));
          req.section = true;
          req.cut_point = render::Vec3(p[0], p[1], p[2]);
          req.cut_normal = render::Vec3(p[3], p[4], p[5]);
          if (req.look.empty()) req.look = "section";
        } else
          return false;
        return true;
      });
  int dim = 2;
  const json j = load_scene(args, dim);
  if (dim != 3 && (req.section || req.look == "section"))
    throw Usage("--section and --look section need a 3D scene");
  req.out_dir = args.out_dir;
  const OutputDir out(req.out_dir, /*for_run=*/false); // locked: no run writes here meanwhile
  const std::string& file = args.scene_file;
  const auto written = dim == 2 ? figure(build_scene<2>(j, file), file, req)
                                : figure(build_scene<3>(j, file), file, req);
  for (const auto& path : written) std::printf("wrote %s\n", path.c_str());
  return 0;
}

int bench_command(int argc, char** argv) {
  actspline::bench::Options opt;
  opt.source_dir = ACTSPLINE_SOURCE_DIR;
  opt.progress = true;
  std::vector<std::string> only;
  bool list = false;
  for_each_arg(argc, argv, [&](const std::string& a, auto& value) {
    if (a == "--quick")
      opt.quick = true;
    else if (a == "--out")
      opt.out_dir = value("a directory");
    else if (a == "--source")
      opt.source_dir = value("the repository root");
    else if (a == "--only") {
      std::stringstream ss(value("suite names separated by commas"));
      for (std::string name; std::getline(ss, name, ',');)
        if (!name.empty()) only.push_back(name);
    } else if (a == "--list")
      list = true;
    else
      return false;
    return true;
  });
  if (list) {
    for (const auto& s : actspline::bench::suites())
      std::printf("%-12s %s\n", s.name.c_str(), s.what.c_str());
    return 0;
  }
  const auto summary = actspline::bench::run_suites(opt, only);
  std::printf("bench: %zu suite(s) in %.1f s; wrote %s/bench.json\n", summary["suites"].size(),
              summary["wall_time_s"].get<double>(), opt.out_dir.c_str());
  return 0;
}

} // namespace

int main(int argc, char** argv) {
  try {
    if (argc < 2) throw Usage("no command given");
    const std::string cmd = argv[1];
    if (cmd == "run") return run_command(argc, argv);
    if (cmd == "figure") return figure_command(argc, argv);
    if (cmd == "bench") return bench_command(argc, argv);
    if (cmd == "params") {
      std::cout << actspline::app::document(actspline::app::scene_schema());
      return 0;
    }
    if (cmd == "--help" || cmd == "-h" || cmd == "help") {
      std::cout << kUsage;
      return 0;
    }
    throw Usage(cat("unknown command '", cmd, "'"));
  } catch (const Usage& e) {
    std::fprintf(stderr, "actspline: %s\n%s", e.what(), kUsage);
    return 2;
  } catch (const actspline::NumericalError& e) {
    std::fprintf(stderr, "actspline: numerical failure: %s (last good state written)\n", e.what());
    return 3;
  } catch (const actspline::app::SceneError& e) {
    std::fprintf(stderr, "actspline: %s\n", e.what());
    return 2;
  } catch (const actspline::app::OutputError& e) {
    // Say what was written before the failure (the report is written last).
    const auto& w = actspline::app::written_files();
    std::string done =
        w.empty() ? "nothing was written"
                  : std::to_string(w.size()) + " file(s) written before it, the last " + w.back();
    std::fprintf(stderr, "actspline: %s; %s\n", e.what(), done.c_str());
    return 1;
  } catch (const std::filesystem::filesystem_error& e) {
    std::fprintf(stderr, "actspline: %s\n", e.what());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "actspline: %s\n", e.what());
    return 2;
  }
}
