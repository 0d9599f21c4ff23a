// actspline: the command line. The entry point sits above app/ (scenes, runs, figures) and
// bench/ (the benchmark suites); each subcommand has its own --help (CLI11).
//
//   actspline run SCENE.json [--out DIR] [--steps N] [--set /json/pointer=value ...] ...
//   actspline figure SCENE.json [--stage a|b|c|d|all] [--time T] ...
//   actspline sweep SCENE.json --vary /json/pointer=v1,v2,... [--metric /pointer] --out DIR
//   actspline bench [--quick] [--only SUITE[,SUITE]] [--list] [--out DIR]
//   actspline params            every scene parameter with default, unit and range (Markdown)
//   actspline studio [--port 8080] [--root lessons/]   the lessons in the browser (app/studio.hpp)
//
// Exit status: 0 ok, 1 I/O error writing outputs, 2 bad input, 3 numerical failure, 4 --strict
// with warnings.
#include "app/course.hpp"
#include "app/figure.hpp"
#include "app/output_dir.hpp"
#include "app/resources.hpp"
#include "app/run.hpp"
#include "app/scene_io.hpp"
#include "app/scene_schema.hpp"
#include "app/studio.hpp"
#include "app/sweep.hpp"
#include "app/watch.hpp"
#include "bench/bench.hpp"
#include "cli/options.hpp"

#include <CLI/CLI.hpp>

#include <cstdio>
#include <filesystem>
#include <iostream>
#include <string>
#include <vector>

namespace {

using actspline::cli::cat;
using actspline::cli::Usage;

constexpr const char* kExitStatus =
    "exit status: 0 ok, 1 I/O error writing outputs, 2 bad input (an unreadable scene file\n"
    "included), 3 the run went numerically wrong, 4 run --strict and the run had warnings";

/// What `run`, `figure` and `sweep` share: one scene file, --out DIR, --set /ptr=value,
/// --threads, --max-memory.
struct SceneArgs {
  std::string scene_file, out_dir;
  std::vector<std::string> sets;
  std::string threads, max_memory;
};

void add_scene_options(CLI::App& cmd, SceneArgs& a, const char* out_help) {
  cmd.add_option("SCENE", a.scene_file, "the scene file (JSON)")->required();
  cmd.add_option("--out", a.out_dir, out_help);
  cmd.add_option("--set", a.sets,
                 "overrides one scene value before validation, e.g. "
                 "--set /splines/0/activation/keys/1/alpha=0.8 (lesson 01; repeatable)")
      ->type_name("/json/pointer=value")
      ->allow_extra_args(false); // one value each: `--set A scene.json` leaves the scene
  cmd.add_option("--threads", a.threads,
                 "sets /integrator/threads (element loops; results do not depend on it)")
      ->type_name("N");
  cmd.add_option("--max-memory", a.max_memory,
                 "refuses a scene whose estimated memory is larger, before building it "
                 "(default half the machine's memory)")
      ->type_name("SIZE")
      ->check(actspline::cli::memory_size());
}

/// The scene file with its --set overrides, validated and with every default filled in, and
/// refused before anything is built when its estimated memory exceeds --max-memory.
actspline::app::json load_scene(SceneArgs& a, int& dim) {
  using namespace actspline::app;
  if (a.out_dir.empty())
    a.out_dir = cat("out/", std::filesystem::path(a.scene_file).stem().string());
  std::vector<std::string> sets = a.sets;
  if (!a.threads.empty()) sets.push_back("/integrator/threads=" + a.threads); // validated
  return actspline::app::load_scene(
      a.scene_file, sets, a.max_memory.empty() ? 0 : parse_memory_size(a.max_memory), dim);
}

int run_command(SceneArgs& a, long steps, bool strict) {
  using namespace actspline;
  using namespace actspline::app;
  int dim = 2;
  json j = load_scene(a, dim);
  RunOptions opt;
  opt.steps = steps;
  opt.out_dir = a.out_dir;
  opt.progress = true;
  const std::string& file = a.scene_file;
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

struct FigureArgs {
  std::string stage = "all", format = "png", size, view, look, section;
  double time = -1;
};

int figure_command(SceneArgs& a, const FigureArgs& f) {
  using namespace actspline;
  using namespace actspline::app;
  FigureRequest req;
  req.stage = render::parse_stage(f.stage);
  req.options.format = render::parse_format(f.format);
  if (f.time >= 0) req.time = f.time;
  if (!f.size.empty()) {
    const auto [w, h] = cli::parse_size(f.size);
    req.options.width = w, req.options.height = h;
  }
  if (!f.view.empty()) {
    const auto v = cli::parse_view(f.view);
    req.azimuth = v.azimuth, req.elevation = v.elevation;
    if (!v.projection.empty()) req.projection = v.projection;
  }
  req.look = f.look;
  if (!f.section.empty()) {
    const auto s = cli::parse_section(f.section);
    req.section = true;
    req.cut_point = render::Vec3(s[0], s[1], s[2]);
    req.cut_normal = render::Vec3(s[3], s[4], s[5]);
    if (req.look.empty()) req.look = "section";
  }
  int dim = 2;
  const json j = load_scene(a, dim);
  if (dim != 3 && (req.section || req.look == "section"))
    throw Usage("--section and --look section need a 3D scene");
  req.out_dir = a.out_dir;
  const OutputDir out(req.out_dir, /*for_run=*/false); // locked: no run writes here meanwhile
  const std::string& file = a.scene_file;
  const auto written = dim == 2 ? figure(build_scene<2>(j, file), file, req)
                                : figure(build_scene<3>(j, file), file, req);
  for (const auto& path : written) std::printf("wrote %s\n", path.c_str());
  return 0;
}

struct SweepArgs {
  std::vector<std::string> vary;
  std::string metric, jobs;
  long steps = -1;
  bool strict = false, dry_run = false;
};

int sweep_command(SceneArgs& a, const SweepArgs& w) {
  using namespace actspline::app;
  SweepOptions o;
  // A sweep file (saved demos) or a scene with --vary.
  if (is_sweep_file(read_json(a.scene_file))) {
    o = read_sweep_file(a.scene_file);
    o.sets.insert(o.sets.end(), a.sets.begin(), a.sets.end());
  } else {
    o.scene_file = a.scene_file;
    o.sets = a.sets;
  }
  for (const auto& v : w.vary) {
    try {
      o.vary.push_back(parse_vary(v));
    } catch (const std::invalid_argument& e) {
      throw Usage(e.what());
    }
  }
  if (o.vary.empty()) throw Usage("sweep needs --vary /json/pointer=v1,v2,... (or a sweep file)");
  if (!w.metric.empty()) o.metric = w.metric;
  if (!w.jobs.empty()) o.jobs = std::stoi(w.jobs);
  if (w.steps >= 0) o.steps = w.steps;
  if (!a.threads.empty()) o.sets.push_back("/integrator/threads=" + a.threads);
  if (!a.max_memory.empty()) o.max_memory = parse_memory_size(a.max_memory);
  std::string stem = std::filesystem::path(a.scene_file).stem().string(); // kappa.sweep.json
  if (stem.size() > 6 && stem.substr(stem.size() - 6) == ".sweep") stem.resize(stem.size() - 6);
  o.out_dir = !a.out_dir.empty() ? a.out_dir : cat("out/", stem, "-sweep");
  o.progress = true;
  o.dry_run = w.dry_run;
  if (o.dry_run) {
    const json list = sweep(o);
    for (const auto& r : list["runs"]) std::printf("%s\n", r["command"].get<std::string>().c_str());
    return 0;
  }
  json out;
  try {
    out = sweep(o);
  } catch (const std::invalid_argument& e) {
    throw Usage(e.what());
  }
  std::printf("sweep: %zu run(s) in %.2f s; wrote %s/sweep.json, sweep.csv", out["runs"].size(),
              out["wall_time_s"].get<double>(), o.out_dir.c_str());
  for (const auto& f : out["written"])
    if (f != "sweep.csv") std::printf(", %s", f.get<std::string>().c_str());
  std::printf("\n");
  // A run that went numerically wrong makes the sweep's status what `run`'s would be.
  long failed = 0;
  for (const auto& r : out["runs"]) failed += r["status"] == "ok" ? 0 : 1;
  if (failed > 0) {
    std::fprintf(stderr, "actspline: sweep: %ld run(s) failed; exit status 3\n", failed);
    return 3;
  }
  if (w.strict && !out["warnings"].empty()) {
    std::fprintf(stderr, "actspline: --strict: %zu warning(s); exit status 4\n",
                 out["warnings"].size());
    return 4;
  }
  return 0;
}

int bench_command(actspline::bench::Options opt, const std::vector<std::string>& only, bool list) {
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

int main_checked(int argc, char** argv) {
  CLI::App app{"actspline: activation splines in soft 2D and 3D bodies", "actspline"};
  app.require_subcommand(1);
  app.footer(kExitStatus);

  SceneArgs scene;
  long steps = -1;
  bool strict = false;
  auto* run = app.add_subcommand("run", "runs a scene; writes DIR/report.json and state.json");
  add_scene_options(*run, scene, "the output directory (default out/<scene name>)");
  run->add_option("--steps", steps, "replaces duration / dt (0 to 1000000000)")
      ->check(actspline::cli::whole_number(0, actspline::app::kMaxSteps));
  run->add_flag("--strict", strict,
                "a run with warnings (inverted elements, fallbacks, ...) exits with status 4");
  run->footer(
      "It also draws what the scene's outputs ask for: figures at chosen times (DIR/figures/),\n"
      "frames every k steps (DIR/frames/, DIR/flipbook.html, a video with ffmpeg), a time-lapse\n"
      "(DIR/timelapse.png), Figure 1 (DIR/figure1.png), charts of the time series (DIR/charts/)\n"
      "and files for ParaView (DIR/vtk/, DIR/body.pvd). After the run it prints a summary:\n"
      "spline strains, momentum, energy, inverted elements, fallbacks, solver convergence and\n"
      "the warnings (also in report.json).\n\n" +
      std::string(kExitStatus));

  FigureArgs fig;
  auto* figure =
      app.add_subcommand("figure", "runs a scene up to time T and draws the stages of Figure 2");
  add_scene_options(*figure, scene,
                    "the output directory (default out/<scene name>); writes "
                    "DIR/<scene>-<stage>-t<T>s.<ext>");
  figure
      ->add_option("--stage", fig.stage,
                   "a binding, b spline forces, c transfer, d update, all (four panels)")
      ->check(CLI::IsMember({"a", "b", "c", "d", "all"}))
      ->capture_default_str();
  figure->add_option("--time", fig.time, "the time [s] (default: the scene's duration)")
      ->type_name("T")
      ->check(actspline::cli::seconds());
  figure->add_option("--format", fig.format, "the file format")
      ->check(CLI::IsMember({"png", "svg", "pdf"}))
      ->capture_default_str();
  figure->add_option("--size", fig.size, "width x height in px (H = 0: from the body's shape)")
      ->type_name("WxH")
      ->check(actspline::cli::size_check());
  figure->add_option("--view", fig.view, "3D: azimuth and elevation [deg] and the projection")
      ->type_name("AZ,EL[,persp|ortho]")
      ->check(actspline::cli::view_check());
  figure->add_option("--look", fig.look, "3D: how the body is drawn")
      ->check(CLI::IsMember({"auto", "surface", "see-through", "section"}));
  figure
      ->add_option("--section", fig.section,
                   "3D: a cut plane through point X,Y,Z [m] with normal NX,NY,NZ "
                   "(implies --look section)")
      ->type_name("X,Y,Z,NX,NY,NZ")
      ->check(actspline::cli::section_check());

  SweepArgs sw;
  auto* sweep = app.add_subcommand(
      "sweep", "runs a scene once per value of one or more parameters; a table, charts and a "
               "contact sheet");
  add_scene_options(*sweep, scene, "the output directory (default out/<scene name>-sweep)");
  sweep->get_option("SCENE")->description(
      "the scene file (JSON), or a sweep file: {\"scene\": ..., \"vary\": [{\"pointer\": ..., "
      "\"values\": [...]}], \"set\", \"metric\", \"steps\", \"jobs\"}");
  sweep
      ->add_option("--vary", sw.vary,
                   "one varied parameter and its values (repeatable: every combination runs), "
                   "e.g. --vary /splines/0/kappa=250,1000,4000; /a,/b=1,2 sets both "
                   "pointers to each value")
      ->type_name("/json/pointer=v1,v2,...")
      ->allow_extra_args(false);
  sweep
      ->add_option("--metric", sw.metric,
                   "a JSON pointer into each run's report.json, charted against the first "
                   "varied parameter and over time (default /metrics/splines/0/strain)")
      ->type_name("/pointer");
  sweep->add_option("--jobs", sw.jobs, "runs at once (default: the hardware threads)")
      ->type_name("N")
      ->check(actspline::cli::whole_number(1, 256));
  sweep->add_option("--steps", sw.steps, "replaces duration / dt in every run (0 to 1000000000)")
      ->check(actspline::cli::whole_number(0, actspline::app::kMaxSteps));
  sweep->add_flag("--dry-run", sw.dry_run,
                  "validates every run and prints the command that makes each; runs nothing");
  sweep->add_flag("--strict", sw.strict,
                  "a sweep with warnings (failed runs, runs with warnings) exits with status 4");
  sweep->footer(
      "Each run goes to DIR/runs/NN/ (report.json, state.json) as `actspline run` would write\n"
      "it (no figure outputs), validated before any runs. DIR/sweep.csv and sweep.json list per\n"
      "run its values, status, warnings, the metric, key metrics and the command that reproduces\n"
      "it; DIR/metric.png charts the metric against the first varied parameter (one line per\n"
      "combination of the others), DIR/metric_over_time.png over time, and\n"
      "DIR/contact_sheet.png shows every run's final state (stage d; one box, one energy\n"
      "scale), captioned by its values.\n\n" +
      std::string(kExitStatus));

  actspline::app::WatchOptions wo;
  auto* watch = app.add_subcommand(
      "watch", "runs a scene again whenever its file is saved; DIR/watch.html shows the result");
  add_scene_options(*watch, scene, "the output directory (default out/<scene name>)");
  watch->add_option("--steps", wo.steps, "replaces duration / dt (0 to 1000000000)")
      ->check(actspline::cli::whole_number(0, actspline::app::kMaxSteps));
  watch->add_option("--poll", wo.poll_s, "how often the file is checked [s]")
      ->check(CLI::Range(0.01, 10.0))
      ->capture_default_str();
  watch->add_option("--max-runs", wo.max_runs, "stop after N runs (default: until Ctrl-C)")
      ->type_name("N")
      ->check(actspline::cli::whole_number(1, 1000000));
  watch->footer(
      "Open DIR/watch.html in a browser: it reloads itself every second and shows the status\n"
      "of the last run, its summary, and every figure, time-lapse and chart the scene draws\n"
      "(a four-panel figure at the end when it asks for none). Edit the scene and save: it runs\n"
      "again. A bad edit shows its one-line error on the page and keeps the last good result.\n"
      "The runs go to DIR/run-a and DIR/run-b in turn (never over the last good one);\n"
      "DIR/watch.json says what the page says, for scripts.\n\n" +
      std::string(kExitStatus));

  actspline::app::CourseOptions co;
  co.repo_dir = ACTSPLINE_SOURCE_DIR;
  co.out_dir = "out/course";
  auto* course = app.add_subcommand(
      "course", "runs every lesson's commands and writes DIR/index.html linking their figures");
  course->add_option("--out", co.out_dir, "the output directory")->capture_default_str();
  course->add_option("--only", co.only, "the lessons to build, by number or name")
      ->delimiter(',')
      ->type_name("NN[,NN]")
      ->allow_extra_args(false);
  course
      ->add_option("--source", co.repo_dir,
                   "the repository root (lessons/ and the commands' relative paths)")
      ->capture_default_str();
  course->footer(
      "Each lesson's commands are the ones its README gives (listed in its checks.json); each\n"
      "runs into DIR/<lesson>/<name>/ (console.txt, report.json, figures, ...). DIR/index.html\n"
      "shows per lesson its title, idea and a link to its README, and per command its status,\n"
      "warnings, console summary and figures; DIR/course.json says the same for scripts. Most\n"
      "of the time goes to lesson 04's 3D arm runs (about 40 s, the mesh cached; --only skips "
      "them).\n\n" +
      std::string(kExitStatus));

  actspline::bench::Options bopt;
  bopt.source_dir = ACTSPLINE_SOURCE_DIR;
  bopt.progress = true;
  std::vector<std::string> only;
  bool list = false;
  auto* bench = app.add_subcommand(
      "bench", "runs the benchmark suites; writes DIR/<suite>.json, charts and DIR/bench.json");
  bench->add_flag("--quick", bopt.quick, "a reduced sweep that checks the output's shape");
  bench->add_option("--only", only, "the suites to run (see --list)")
      ->delimiter(',')
      ->type_name("SUITE[,SUITE]")
      ->allow_extra_args(false);
  bench->add_flag("--list", list, "names the suites");
  bench->add_option("--out", bopt.out_dir, "the output directory")->capture_default_str();
  bench->add_option("--source", bopt.source_dir, "the repository root (lesson scenes)")
      ->capture_default_str();

  actspline::app::StudioOptions so;
  auto* studio = app.add_subcommand(
      "studio", "serves the lessons as web pages: a control per parameter, runs on every change");
  studio->add_option("--port", so.port, "the TCP port (0: a free one, printed)")
      ->check(actspline::cli::whole_number(0, 65535))
      ->capture_default_str();
  studio
      ->add_option("--host", so.host,
                   "the address to listen on (others can reach it unless loopback)")
      ->capture_default_str();
  studio->add_option("--root", so.root, "the lessons folder")->capture_default_str();
  studio->add_option("--max-steps", so.max_steps, "a run of more steps (duration / dt) is refused")
      ->check(actspline::cli::whole_number(1, actspline::app::kMaxSteps))
      ->capture_default_str();
  studio->add_option("--max-elements", so.max_elements, "a mesh of more elements is refused")
      ->check(actspline::cli::whole_number(1, 100000000))
      ->capture_default_str();
  studio->add_option("--max-wall", so.max_wall_s, "a run is stopped after this long [s]")
      ->check(CLI::Range(0.1, 86400.0))
      ->capture_default_str();
  studio->add_option("--jobs", so.max_jobs, "runs at once over every scene (one per scene)")
      ->check(actspline::cli::whole_number(1, 256))
      ->capture_default_str();
  studio->footer(
      "Open the URL it prints. The index lists the lessons and their scenes; a scene's page has a\n"
      "control for every parameter of `actspline params` (range, unit, default) and shows the\n"
      "--set lines that reproduce its changes. A change runs the scene again (a newer run cancels\n"
      "the running one); the server draws the four stage figures (SVG) at a chosen time, the\n"
      "charts and the summary. Bad values get the command line's message next to the control.\n"
      "Downloads: the modified scene (JSON) and a zip of the figures.\n\n" +
      std::string(kExitStatus));

  auto* params = app.add_subcommand(
      "params", "prints every scene parameter with its default, unit and allowed range");

  app.set_help_all_flag("--help-all", "every command's options");
  app.get_formatter()->column_width(28);
  // A first word that is no command: say so, and which there are.
  std::string names;
  for (const auto* s : app.get_subcommands({}))
    names += (names.empty() ? "" : ", ") + s->get_name();
  if (argc < 2) throw Usage(cat("no command given; commands: ", names, " (see actspline --help)"));
  if (std::string(argv[1]) == "help") { // as before CLI11: `actspline help [COMMAND]`
    const CLI::App* sub = nullptr;
    for (const auto* s : app.get_subcommands({}))
      if (argc > 2 && s->get_name() == argv[2]) sub = s;
    std::cout << (sub ? sub->help() : app.help());
    return 0;
  }
  bool known = false;
  for (const auto* s : app.get_subcommands({})) known = known || s->get_name() == argv[1];
  if (const std::string first = argv[1]; first[0] != '-' && !known)
    throw Usage(cat("unknown command '", first, "'; commands: ", names, " (see actspline --help)"));
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp&) {
    std::cout << app.help();
    return 0;
  } catch (const CLI::CallForAllHelp&) {
    std::cout << app.help("", CLI::AppFormatMode::All);
    return 0;
  } catch (const CLI::ParseError& e) {
    // "actspline: <what>" and where to read more: the failing command's --help.
    const CLI::App* sub = nullptr;
    for (const auto* s : app.get_subcommands()) sub = s;
    if (e.get_name() == "CallForHelp" && sub) {
      std::cout << sub->help();
      return 0;
    }
    throw Usage(
        cat(e.what(), "; see actspline", sub ? " " + sub->get_name() : std::string(), " --help"));
  }
  if (run->parsed()) return run_command(scene, steps, strict);
  if (figure->parsed()) return figure_command(scene, fig);
  if (course->parsed()) {
    co.lessons_dir = (std::filesystem::path(co.repo_dir) / "lessons").string();
    co.binary = std::filesystem::read_symlink("/proc/self/exe").string();
    co.progress = true;
    actspline::app::json c;
    try {
      c = actspline::app::build_course(co);
    } catch (const std::invalid_argument& e) {
      throw Usage(e.what());
    }
    std::printf("course: %d lesson(s), %d command(s), %d failed, in %.1f s; wrote %s/index.html\n",
                c["lessons"].get<int>(), c["commands"].get<int>(), c["failures"].get<int>(),
                c["wall_time_s"].get<double>(), co.out_dir.c_str());
    return c["failures"].get<int>() > 0 ? 3 : 0;
  }
  if (sweep->parsed()) return sweep_command(scene, sw);
  if (watch->parsed()) {
    wo.scene_file = scene.scene_file;
    wo.sets = scene.sets;
    if (!scene.threads.empty()) wo.sets.push_back("/integrator/threads=" + scene.threads);
    if (!scene.max_memory.empty())
      wo.max_memory = actspline::app::parse_memory_size(scene.max_memory);
    wo.out_dir = !scene.out_dir.empty()
                     ? scene.out_dir
                     : cat("out/", std::filesystem::path(scene.scene_file).stem().string());
    std::printf("watch: %s -> %s/watch.html (Ctrl-C stops)\n", wo.scene_file.c_str(),
                wo.out_dir.c_str());
    actspline::app::watch(wo);
    return 0;
  }
  if (bench->parsed()) return bench_command(bopt, only, list);
  if (studio->parsed()) {
    // Run from elsewhere than the repository: its lessons.
    if (studio->count("--root") == 0 && !std::filesystem::exists(so.root))
      so.root = std::string(ACTSPLINE_SOURCE_DIR) + "/lessons/";
    so.log = true;
    try {
      actspline::app::studio(so);
    } catch (const std::runtime_error& e) {
      throw Usage(cat("studio: ", e.what()));
    }
    return 0;
  }
  if (params->parsed()) {
    std::cout << actspline::app::document(actspline::app::scene_schema());
    return 0;
  }
  return 0;
}

} // namespace

int main(int argc, char** argv) {
  try {
    return main_checked(argc, argv);
  } catch (const Usage& e) {
    std::fprintf(stderr, "actspline: %s\n", e.what());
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
