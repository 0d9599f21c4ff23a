// Scenes and the command line: bad input is rejected before anything runs, with the file, the
// JSON pointer of the field and what is allowed, in one line; good input runs repeatably.
#include "app/resources.hpp"
#include "app/run.hpp"
#include "app/scene_io.hpp"
#include "app/sweep.hpp"

#include <doctest/doctest.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

using namespace actspline;
using namespace actspline::app;
namespace fs = std::filesystem;

namespace {

fs::path temp_dir() {
  static const fs::path dir = [] {
    fs::path d = fs::temp_directory_path() / ("actspline_test_scene_" + std::to_string(::getpid()));
    fs::create_directories(d);
    return d;
  }();
  return dir;
}

std::string write(const std::string& name, const std::string& text) {
  const fs::path p = temp_dir() / name;
  std::ofstream(p) << text;
  return p.string();
}

// A small valid scene to start each case from.
json bar() {
  return json::parse(R"({
    "dimension": 2,
    "mesh": {"type": "rectangle", "length": 1.0, "height": 0.1, "nx": 10, "ny": 2},
    "material": {"youngs": 1e5, "poisson": 0.3},
    "splines": [{"body": {"offset": 0, "from": 0, "to": 1, "count": 2}, "basis": "linear",
                 "segments": 10, "kappa": 1000,
                 "activation": {"type": "constant", "alpha": 0.9}}],
    "integrator": {"type": "implicit-euler", "dt": 0.001},
    "duration": 0.01
  })");
}

// The message a scene produces when it is loaded, validated, built and bound.
std::string error_of(json j, const std::string& file = "scene.json") {
  try {
    const int dim = resolve(j, file);
    if (dim == 2)
      make_simulation(build_scene<2>(j, file), file);
    else
      make_simulation(build_scene<3>(j, file), file);
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

struct Result {
  int status;
  std::string out, err;
};

Result run_cli(const std::string& args) {
  const std::string err_file = (temp_dir() / "stderr.txt").string();
  const std::string cmd = std::string(ACTSPLINE_BINARY) + " " + args + " 2>" + err_file;
  Result r{};
  FILE* p = ::popen(cmd.c_str(), "r");
  REQUIRE(p != nullptr);
  std::array<char, 4096> buf;
  size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), p)) > 0) r.out.append(buf.data(), n);
  const int st = ::pclose(p);
  r.status = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  std::ifstream in(err_file);
  std::stringstream ss;
  ss << in.rdbuf();
  r.err = ss.str();
  return r;
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

} // namespace

TEST_CASE("the reference scene is valid") {
  CHECK(error_of(bar()) == "");
}

TEST_CASE("an unknown key is an error naming its pointer and the allowed keys") {
  json j = bar();
  j["material"]["youngs_modulus"] = 1e5;
  CHECK(error_of(j) == "scene.json: /material/youngs_modulus: unknown key; allowed here: youngs, "
                       "poisson, density, model, plane, thickness, rayleigh_mass, "
                       "rayleigh_stiffness");
  json k = bar();
  k["splines"][0]["activation"]["amplitude"] = 0.3; // a wave key on a constant activation
  CHECK(error_of(k) ==
        "scene.json: /splines/0/activation/amplitude: unknown key; allowed here: alpha");
  // A misspelling gets the nearest allowed key.
  json typo = bar();
  typo["material"]["poison"] = 0.3;
  CHECK(error_of(typo) ==
        "scene.json: /material/poison: unknown key; did you mean poisson? allowed "
        "here: youngs, poisson, density, model, plane, thickness, rayleigh_mass, "
        "rayleigh_stiffness");
}

TEST_CASE("an out-of-range value names the range and the value") {
  json j = bar();
  j["material"]["poisson"] = 0.7;
  CHECK(error_of(j) == "scene.json: /material/poisson: must be >= 0 and < 0.5 (got 0.7)");
  json k = bar();
  k["integrator"]["dt"] = -1;
  CHECK(error_of(k) == "scene.json: /integrator/dt: must be > 0 and <= 1 s (got -1)");
  json a = bar();
  a["splines"][0]["activation"]["alpha"] = json::array({0.9, 0.0});
  CHECK(error_of(a) ==
        "scene.json: /splines/0/activation/alpha/1: must be > 0 and <= 10 (got 0.0)");
  json t = bar();
  t["mesh"]["nx"] = 2.5;
  CHECK(error_of(t) == "scene.json: /mesh/nx: must be an integer >= 1 and <= 100000 (got 2.5)");
  json e = bar();
  e["material"]["model"] = "mooney-rivlin";
  CHECK(error_of(e) == "scene.json: /material/model: must be one of: linear, corotational, "
                       "neo-hookean (got \"mooney-rivlin\")");
}

TEST_CASE("a spline outside the mesh names the spline and the point") {
  json j = bar();
  j["splines"][0].erase("body");
  j["splines"][0]["control_points"] = json::parse("[[0.5, 0.0], [1.02, 0.0]]");
  const std::string e = error_of(j);
  CHECK(e.rfind("scene.json: /splines/0: spline 0: spline point 10 at (", 0) == 0);
  CHECK(e.find("lies outside the mesh (move the spline inside, or set snap to true)") !=
        std::string::npos);
  // With snap the same spline binds, and the report counts the snapped points.
  j["splines"][0]["transfer"]["snap"] = true;
  CHECK(error_of(j) == "");
}

TEST_CASE("a spline of 1e308-m control points is refused with its pointer (a fuzz finding)") {
  // The differences of such points overflow; their arc length was summed without end.
  json j = bar();
  j["splines"][0].erase("body");
  j["splines"][0]["control_points"] = json::parse("[[0.5, 0.0], [1e308, 0.0], [-1e308, 1e308]]");
  CHECK(error_of(j) == "scene.json: /splines/0: a spline's control points must have coordinates "
                       "within +-1e100 and a polygon at least 1e-100 long (largest 1e+308, "
                       "length inf)");
}

TEST_CASE("an inverted inline element is rejected with its index") {
  json j = bar();
  j["mesh"] = json::parse(R"({"type": "inline",
      "vertices": [[0, 0], [1, 0], [1, 1], [0, 1]],
      "elements": [[0, 1, 2], [0, 3, 2]]})");
  j["splines"] = json::array();
  const std::string e = error_of(j);
  CHECK(e.rfind("scene.json: /mesh/elements/1: element 1 is inverted (signed area -0.5", 0) == 0);
  j["mesh"]["elements"][1] = json::parse("[0, 2, 7]");
  CHECK(error_of(j) ==
        "scene.json: /mesh/elements/1/2: must be a vertex index from 0 to 3 (got 7)");
}

TEST_CASE("malformed JSON gives the file, line and column") {
  const std::string f =
      write("broken.json", "{\n  \"dimension\": 2,\n  \"mesh\": {\"type\": }\n}\n");
  try {
    read_json(f);
    FAIL("no error");
  } catch (const std::exception& e) {
    const std::string m = e.what();
    CAPTURE(m);
    CHECK(m.rfind(f + ":3:20: malformed JSON: ", 0) == 0);
  }
}

TEST_CASE("missing and conflicting fields") {
  json j = bar();
  j.erase("mesh");
  CHECK(error_of(j) == "scene.json: /mesh: required (a mesh, or letters that generate the bodies)");
  json k = bar();
  k["splines"][0]["k"] = 5.0;
  CHECK(error_of(k) ==
        "scene.json: /splines/0: give kappa/eta (resolution-independent) or k/c (per "
        "segment), not both");
  json v = bar();
  v["gravity"] = json::array({0, -9.81, 0});
  CHECK(error_of(v) ==
        "scene.json: /gravity: must be an array of 2 numbers (the scene's dimension) "
        "(got [0,-9.81,0])");
  json a = bar();
  a["splines"][0]["activation"]["alpha"] = json::array({0.9, 0.9, 0.9});
  CHECK(error_of(a) == "scene.json: /splines/0: spline 0: alpha has 3 values; give 1 or one per "
                       "segment (10)");
}

TEST_CASE("--set overrides a value before validation") {
  json j = bar();
  apply_overrides(j, {"/splines/0/activation/alpha=0.8", "/mesh/nx=20", "/material/model=linear"},
                  "scene.json");
  CHECK(j["splines"][0]["activation"]["alpha"] == 0.8);
  CHECK(j["mesh"]["nx"] == 20);
  CHECK(j["material"]["model"] == "linear");
  CHECK(error_of(j) == "");
  json k = bar();
  apply_overrides(k, {"/material/youngs_modulus=3"}, "scene.json");
  CHECK(error_of(k).find("/material/youngs_modulus: unknown key") != std::string::npos);
  // An array index past the end is named as typed, not as the null entry it would create.
  json m = bar();
  REQUIRE(m["splines"].size() == 1);
  std::string what;
  try {
    apply_overrides(m, {"/splines/3/kappa=400"}, "scene.json");
  } catch (const SceneError& e) {
    what = e.what();
  }
  CHECK(what ==
        "scene.json: /splines/3: --set: index 3 is past the end of /splines (it has 1 entry)");
  CHECK(m["splines"].size() == 1); // nothing was changed
  apply_overrides(m, {"/splines/0/kappa=400"}, "scene.json");
  CHECK(m["splines"][0]["kappa"] == 400);
  // The fuzz target's reproducer: below a key that does not exist, nlohmann would create an
  // array of 44444444445 entries for the index (ASan: out of memory trying 330 GB). Refused.
  CHECK_THROWS_WITH(apply_overrides(m, {"/splinradies/44444444444/integrator/dt=1"}, "s.json"),
                    "s.json: /splinradies/44444444444: --set: /splinradies does not exist, so "
                    "index \"44444444444\" names nothing; an index must name an entry of an "
                    "existing array");
  CHECK_THROWS_WITH(apply_overrides(m, {"/outputs/new/x/7=1"}, "s.json"),
                    "s.json: /outputs/new/x/7: --set: /outputs/new/x does not exist, so index "
                    "\"7\" names nothing; an index must name an entry of an existing array");
  // An argument without '=' is quoted with its control characters escaped (a fuzz finding).
  CHECK_THROWS_WITH(apply_overrides(m, {"--set va\bx"}, "s.json"),
                    "--set --set va\\x08x: expected /json/pointer=value");
  // An invalid escape is named by the escaped pointer; the fuzz target's input (backspaces and
  // a NUL in the pointer) gives a message without a control character.
  CHECK_THROWS_WITH(apply_overrides(m, {"/a~2b=1"}, "s.json"),
                    "s.json: /a~02b: --set: not a JSON pointer this scene can take (RFC 6901: "
                    "tokens separated by '/', '~' only as ~0 or ~1)");
  try {
    apply_overrides(m, {std::string("/splinradies~0/s\b\b\bal//\0sypes/nts=8", 35)}, "s.json");
    FAIL("no error");
  } catch (const std::runtime_error& e) {
    const std::string w = e.what();
    CAPTURE(w);
    CHECK(std::none_of(w.begin(), w.end(), [](char c) { return (unsigned char)c < 0x20; }));
  }
  // A key that holds null is missing too (the reviewer's way around the first guard), and a
  // pointer through a number or into an array by name says what is there, on one line.
  json nul = bar();
  nul["extra"] = nullptr;
  CHECK_THROWS_WITH(apply_overrides(nul, {"/extra/44444444444=1"}, "s.json"),
                    "s.json: /extra/44444444444: --set: /extra does not exist, so index "
                    "\"44444444444\" names nothing; an index must name an entry of an existing "
                    "array");
  CHECK_THROWS_WITH(apply_overrides(m, {"/duration/x=1"}, "s.json"),
                    "s.json: /duration/x: --set: /duration is a number, not an object or array, "
                    "so it has no \"x\"");
  CHECK_THROWS_WITH(apply_overrides(m, {"/splines/kappa=1"}, "s.json"),
                    "s.json: /splines/kappa: --set: /splines is an array of 1 entry: give an "
                    "index, or - to append");
  CHECK_THROWS_WITH(apply_overrides(m, {"/a\nb/0=1"}, "s.json"),
                    "s.json: /a\\nb/0: --set: /a\\nb does not exist, so index \"0\" names "
                    "nothing; an index must name an entry of an existing array");
  // Missing objects are still created (and then validated like any key).
  apply_overrides(m, {"/splines/0/transfer/radius=0.05"}, "scene.json");
  CHECK(m["splines"][0]["transfer"]["radius"] == 0.05);
}

TEST_CASE("the command line: one-line errors, exit codes, nothing half-written") {
  const fs::path out = temp_dir() / "cli_bad";
  json j = bar();
  j["material"]["poisson"] = 0.7;
  const std::string f = write("bad.json", j.dump());
  const Result r = run_cli("run " + f + " --out " + out.string());
  CHECK(r.status == 2);
  CHECK(r.err == "actspline: " + f + ": /material/poisson: must be >= 0 and < 0.5 (got 0.7)\n");
  CHECK_FALSE(fs::exists(out / "report.json"));
  const Result u = run_cli("run " + f + " --frobnicate");
  CHECK(u.status == 2);
  CHECK(u.err == "actspline: The following argument was not expected: --frobnicate; see actspline "
                 "run --help\n");
  // A first word that is no command, and no command at all, name the commands there are.
  const Result c = run_cli("frobnicate " + f);
  CHECK(c.status == 2);
  CHECK(c.err.rfind("actspline: unknown command 'frobnicate'; commands: run, figure, ", 0) == 0);
  CHECK(run_cli("").err.rfind("actspline: no command given; commands: run, figure, ", 0) == 0);
  // Each command has its own help, on stdout, exit status 0.
  const Result h = run_cli("figure --help");
  CHECK(h.status == 0);
  CHECK(h.out.find("--stage TEXT:{a,b,c,d,all}=all") != std::string::npos);
  CHECK(h.out.find("--steps") == std::string::npos); // run's option, not figure's
  // A directory given as the scene (a lesson's folder) names the scene files in it.
  const fs::path lesson = temp_dir() / "lesson_dir";
  fs::create_directories(lesson);
  write("lesson_dir/b.json", "{}"), write("lesson_dir/a.json", "{}");
  const Result d = run_cli("run " + lesson.string());
  CHECK(d.status == 2);
  CHECK(d.err == "actspline: " + lesson.string() + ": is a directory, not a scene file; give a " +
                     "scene file, e.g. " + (lesson / "a.json").string() + " or " +
                     (lesson / "b.json").string() + "\n");
  const Result m = run_cli("run " + (temp_dir() / "missing.json").string());
  CHECK(m.status == 2);
  CHECK(m.err ==
        "actspline: " + (temp_dir() / "missing.json").string() + ": cannot open the file\n");
}

TEST_CASE("a run writes its report and state, repeatably, and --set and --steps act") {
  const std::string f = write("good.json", bar().dump());
  const fs::path a = temp_dir() / "run_a", b = temp_dir() / "run_b", c = temp_dir() / "run_c";
  REQUIRE(run_cli("run " + f + " --out " + a.string()).status == 0);
  REQUIRE(run_cli("run " + f + " --out " + b.string()).status == 0);
  // Same scene, same numbers: the state is bit-identical between runs (but for the run's id).
  json sa = json::parse(slurp(a / "state.json")), sb = json::parse(slurp(b / "state.json"));
  CHECK(sa["run_id"] != sb["run_id"]);
  sa.erase("run_id"), sb.erase("run_id");
  CHECK(sa.dump() == sb.dump());
  const json ra = json::parse(slurp(a / "report.json"));
  CHECK(ra["status"] == "ok");
  CHECK(ra["steps"] == 10);
  CHECK(ra["vertices"] == 33);
  CHECK(ra["elements"] == 40);
  for (const char* k : {"spline_forces", "transfer", "integrate", "rest"})
    CHECK(ra["stage_ms"].contains(k));
  for (const char* k : {"linear_momentum", "angular_momentum", "kinetic_energy", "elastic_energy",
                        "spline_energy", "max_displacement", "splines"})
    CHECK(ra["metrics"].contains(k));
  CHECK(ra["skipped"].size() >= 1);
  // --steps replaces the duration; --set changes the physics.
  REQUIRE(run_cli("run " + f + " --out " + c.string() +
                  " --steps 3 --set /splines/0/activation/alpha=1")
              .status == 0);
  const json rc = json::parse(slurp(c / "report.json"));
  CHECK(rc["steps"] == 3);
  // alpha = 1 at rest: no spline force, nothing moves.
  CHECK(rc["metrics"]["max_displacement"].get<double>() < 1e-15);
  CHECK(ra["metrics"]["max_displacement"].get<double>() > 0.0);
  // No temporary files are left behind.
  for (auto& e : fs::directory_iterator(a))
    CHECK((e.path().extension() == ".json" || e.path().filename() == ".actspline.lock"));
}

TEST_CASE(
    "a run that goes numerically wrong stops with a diagnostic and keeps the last good state") {
  json j = bar();
  j["integrator"] = json::parse(R"({"type": "symplectic-euler", "dt": 0.01})");
  j["duration"] = 1.0;
  const std::string f = write("unstable.json", j.dump());
  const fs::path out = temp_dir() / "unstable";
  const Result r = run_cli("run " + f + " --out " + out.string());
  CHECK(r.status == 3);
  CHECK(r.err.rfind("actspline: numerical failure: step ", 0) == 0);
  CHECK(r.err.find("stage integrate ") != std::string::npos);
  CHECK(std::count(r.err.begin(), r.err.end(), '\n') == 1);
  const json rep = json::parse(slurp(out / "report.json"));
  CHECK(rep["status"] == "failed");
  const json st = json::parse(slurp(out / "state.json"));
  for (auto& p : st["positions"])
    for (auto& x : p) CHECK(std::isfinite(x.get<double>()));
}

TEST_CASE("step counts in checked arithmetic: no run of 0 steps or without end from bad numbers") {
  const std::string f = write("steps.json", bar().dump());
  const fs::path out = temp_dir() / "steps";
  // dt = 1e-19 over 1 s: 1e19 steps overflow a long; the scene is rejected at /duration.
  Result r =
      run_cli("run " + f + " --set /integrator/dt=1e-19 --set /duration=1 --out " + out.string());
  CHECK(r.status == 2);
  CHECK(r.err == "actspline: " + f +
                     ": /duration: duration / dt = 1e+19 steps; at most 1000000000 are allowed "
                     "(a larger dt or a shorter time)\n");
  // --steps parses strictly: no leading blank, no saturation of a huge count.
  r = run_cli("run " + f + " --steps ' 5' --out " + out.string());
  CHECK(r.status == 2);
  CHECK(r.err == "actspline: --steps: must be a whole number from 0 to 1000000000 (got  5); see "
                 "actspline run --help\n");
  r = run_cli("run " + f + " --steps 100000000000000000000000 --out " + out.string());
  CHECK(r.status == 2);
  CHECK(r.err.rfind("actspline: --steps: must be a whole number from 0 to 1000000000 (got "
                    "100000000000000000000000); ",
                    0) == 0);
  // figure --time: inf is refused, and a finite time past the scene's duration is refused with
  // the --set that runs longer (whose value is then checked at /duration).
  r = run_cli("figure " + f + " --time inf --out " + out.string());
  CHECK(r.status == 2);
  CHECK(r.err.rfind("actspline: --time: must be a number of seconds >= 0 (got inf); ", 0) == 0);
  r = run_cli("figure " + f + " --time 1e300 --out " + out.string());
  CHECK(r.status == 2);
  CHECK(r.err == "actspline: " + f +
                     ": --time: must be <= the scene's duration 0.01 s (got 1e+300; a longer "
                     "run: --set /duration=1e+300)\n");
  r = run_cli("figure " + f + " --time 1e300 --set /duration=1e300 --out " + out.string());
  CHECK(r.status == 2);
  CHECK(r.err == "actspline: " + f + ": /duration: must be >= 0 and <= 1e+06 s (got 1e+300)\n");
}

TEST_CASE("an implicit Newton solve capped before its tolerance is a warning, one that reaches "
          "it is not") {
  // The co-rotational tangent is the warped stiffness, not the exact one (issue 15): Newton
  // converges linearly, and 2 iterations cannot reach 1e-14. The linear model's matrix is its
  // exact Jacobian: 4 iterations reach 1e-9.
  auto newton_run = [&](const char* model, int iterations, double tol) {
    json j = bar();
    j["material"]["model"] = model;
    j["integrator"]["newton_iterations"] = iterations;
    j["integrator"]["newton_tolerance"] = tol;
    const std::string f = write(std::string("newton_") + model + ".json", j.dump());
    const fs::path out = temp_dir() / (std::string("newton_") + model);
    const Result r = run_cli("run " + f + " --out " + out.string());
    CHECK(r.status == 0);
    return json::parse(slurp(out / "report.json"))["warnings"];
  };
  const json capped = newton_run("corotational", 2, 1e-14);
  REQUIRE(capped.size() == 1);
  const std::string w = capped[0];
  CHECK(w.rfind("10 of 10 implicit step(s) stopped at 2 Newton iterations "
                "(integrator/newton_iterations) above the tolerance integrator/newton_tolerance "
                "= 1e-14 (relative residual up to ",
                0) == 0);
  CHECK(newton_run("linear", 4, 1e-9) == json::array());
}

TEST_CASE("letters: a pose controller that stops above its tolerance and a snake cut short are "
          "warnings") {
  // Lesson 03 for 50 steps (0.2 s), with a pose tolerance no 2 equilibria reach.
  const std::string scene = std::string(ACTSPLINE_SOURCE_DIR) + "/lessons/03-sca-snakes/sca.json";
  const fs::path out = temp_dir() / "letters_warn";
  const Result r = run_cli("run " + scene + " --steps 50 --set /letters/pose_tolerance=0.001 " +
                           "--set /letters/pose_iterations=2 --out " + out.string());
  CHECK(r.status == 0);
  const json rep = json::parse(slurp(out / "report.json"));
  int pose = 0, crawling = 0;
  for (const auto& w : rep["warnings"]) {
    const std::string s = w;
    CAPTURE(s);
    if (s.find("letters: the pose controller of ") == 0) {
      ++pose;
      CHECK(s.find(" stopped after 2 equilibria at ") != std::string::npos);
      CHECK(s.find("above its tolerance /letters/pose_tolerance = 0.001") != std::string::npos);
    }
    if (s.find(" was still crawling when the run ended (t = 0.2 s, ") != std::string::npos)
      ++crawling;
  }
  CHECK(pose == 3); // S, C and A
  CHECK(crawling == 3);
  CHECK(run_cli("run " + scene + " --steps 50 --strict --set /letters/pose_iterations=2 --out " +
                out.string())
            .status == 4);
}

TEST_CASE("lesson 01 crushed (alpha = 0.1): the inverted elements at the end are a warning") {
  // The issue's case: the run exited 0 with a crushed bar and no word of its inverted elements.
  const std::string f = std::string(ACTSPLINE_SOURCE_DIR) + "/lessons/01-contracting-bar/bar.json";
  const fs::path out = temp_dir() / "crushed";
  const std::string args =
      "run " + f + " --set /outputs={} --set /splines/0/activation/keys/1/alpha=0.1 --out " +
      out.string();
  const Result r = run_cli(args);
  CHECK(r.status == 0);
  const json rep = json::parse(slurp(out / "report.json"));
  const int inverted = rep["metrics"]["inverted_elements"];
  REQUIRE(inverted > 0);
  const std::string w = std::to_string(inverted) + " inverted element(s) at the end of the run";
  CHECK(rep["warnings"] == json::array({w}));
  CHECK(r.err.find("actspline: warning: " + f + ": " + w + "\n") != std::string::npos);
  CHECK(r.out.find(", " + std::to_string(inverted) + " inverted element(s)\n") !=
        std::string::npos);
  CHECK(run_cli(args + " --strict").status == 4);
}

TEST_CASE("a static solve asked for more than round-off allows stops at the residual's floor, "
          "and says so") {
  // Forces computed from absolute positions carry an error of about eps K |x|: the residual
  // cannot fall below it. A tolerance of 1e-14 once ran all 50 Newton iterations; now Newton
  // stops where the residual reaches its floor and warns that the tolerance was not met, while
  // the default tolerance converges quietly. (tests/test_dynamics.cpp: the floor grows with |x|.)
  json j = bar();
  j["integrator"] = json::parse(R"({"type": "static", "dt": 0.1})");
  j["material"]["model"] = "corotational";
  j["duration"] = 0.1;
  for (const double tol : {1e-8, 1e-14}) {
    CAPTURE(tol);
    j["integrator"]["newton_tolerance"] = tol;
    const std::string f = write("floor.json", j.dump());
    const fs::path out = temp_dir() / "floor";
    const Result r = run_cli("run " + f + " --out " + out.string());
    REQUIRE(r.status == 0);
    const json rep = json::parse(slurp(out / "report.json"));
    const json& st = rep["solver"]["static"];
    CHECK(st["converged"] == 1);
    CHECK(rep["solver"]["newton_iterations"].get<int>() < 50); // before the cap (measured 3)
    const double floor = st["max_round_off_floor"], res = st["max_residual"];
    CHECK(floor > 0);
    if (tol == 1e-14) {
      // Stopped at the floor, above the tolerance: a warning naming both.
      CHECK(st["at_round_off_floor"] == 1);
      CHECK(res <= floor);
      CHECK(res > tol);
      REQUIRE(rep["warnings"].size() == 1);
      const std::string w = rep["warnings"][0];
      CHECK(w.rfind("1 static step(s) stopped at their residual's round-off floor", 0) == 0);
      CHECK(r.err.find("actspline: warning: " + f + ": " + w + "\n") != std::string::npos);
      CHECK(run_cli("run " + f + " --strict --out " + out.string()).status == 4);
    } else {
      CHECK(st["at_round_off_floor"] == 0);
      CHECK(res <= tol);
      CHECK(rep["warnings"] == json::array());
    }
  }
}

TEST_CASE("an implicit Newton solve asked for more than round-off allows stops at its floor, "
          "and the report counts it") {
  // The same for the iterated implicit step: with a tolerance of 1e-17, below the floor, every
  // step stops at its floor before the cap of 30 iterations and the run warns; with 1e-8 every
  // step converges quietly.
  json j = bar();
  j["material"]["model"] = "linear";
  j["integrator"]["newton_iterations"] = 30;
  for (const double tol : {1e-8, 1e-17}) {
    CAPTURE(tol);
    j["integrator"]["newton_tolerance"] = tol;
    const std::string f = write("newton_floor.json", j.dump());
    const fs::path out = temp_dir() / "newton_floor";
    const Result r = run_cli("run " + f + " --out " + out.string());
    REQUIRE(r.status == 0);
    const json rep = json::parse(slurp(out / "report.json"));
    const json& nw = rep["solver"]["newton"];
    const long steps = rep["steps"];
    CHECK(nw["steps"] == steps);
    CHECK(nw["converged"] == steps);
    CHECK(nw["not_converged"] == 0);
    CHECK(nw["tolerance"] == tol);
    const double floor = nw["max_round_off_floor"], res = nw["max_residual"];
    CHECK(floor > 0);
    if (tol == 1e-17) {
      CHECK(nw["at_round_off_floor"].get<long>() > 0);
      CHECK(res > tol);
      REQUIRE(rep["warnings"].size() == 1);
      const std::string w = rep["warnings"][0];
      CHECK(w.find(" implicit step(s) stopped at their residual's round-off floor (relative "
                   "residual up to ") != std::string::npos);
      CHECK(r.err.find("actspline: warning: " + f + ": " + w + "\n") != std::string::npos);
      CHECK(run_cli("run " + f + " --strict --out " + out.string()).status == 4);
    } else {
      CHECK(nw["at_round_off_floor"] == 0);
      CHECK(res <= tol);
      CHECK(rep["warnings"] == json::array());
    }
  }
}

TEST_CASE("a doubtful answer is a warning on the console and in the report") {
  // (1) A spline whose radius catches too few vertices falls back to barycentric transfer; (2) a
  // static solve capped at 1 Newton step on a nonlinear problem stops before converging.
  json j = bar();
  j["splines"][0]["transfer"] = json::parse(R"({"scheme": "consistent", "radius": 0.2})");
  j["integrator"] = json::parse(R"({"type": "static", "dt": 0.1, "static_iterations": 1})");
  j["material"]["model"] = "corotational";
  j["duration"] = 0.2;
  const std::string f = write("doubtful.json", j.dump());
  const fs::path out = temp_dir() / "doubtful";
  const Result r = run_cli("run " + f + " --out " + out.string());
  CHECK(r.status == 0); // a warning, not a failure
  const json rep = json::parse(slurp(out / "report.json"));
  REQUIRE(rep["warnings"].is_array());
  const int fallbacks = rep["splines"][0]["fallbacks"];
  REQUIRE(fallbacks > 0);
  const std::string name = rep["splines"][0]["name"];
  const std::string w0 = "spline " + name + ": " + std::to_string(fallbacks) +
                         " point(s) fell back to barycentric transfer (no neighbourhood within "
                         "the radius)";
  // The report's static record: both steps capped, their largest residual in the warning.
  const json& st = rep["solver"]["static"];
  CHECK(st["steps"] == 2);
  CHECK(st["not_converged"] == 2);
  CHECK(st["converged"] == 0);
  CHECK(st["max_residual"].get<double>() > 1e-8); // above the tolerance
  char res[32];
  std::snprintf(res, sizeof res, "%.3g", st["max_residual"].get<double>());
  const std::string w1 =
      "2 static step(s) stopped at 1 Newton iterations (integrator/static_iterations) before "
      "converging (relative residual up to " +
      std::string(res) + ", integrator/newton_tolerance = 1e-08)";
  CHECK(rep["warnings"] == json::array({w0, w1}));
  CHECK(r.err.find("actspline: warning: " + f + ": " + w0 + "\n") != std::string::npos);
  CHECK(r.err.find("actspline: warning: " + f + ": " + w1 + "\n") != std::string::npos);
  // The console summary after the result line counts them and the fallbacks.
  CHECK(r.out.find("  transfer: " + std::to_string(fallbacks) + " fallback(s); ") !=
        std::string::npos);
  CHECK(r.out.find("\n  2 warning(s), above\n") != std::string::npos);
  // --strict: the same run, its warnings an exit status.
  const Result strict = run_cli("run " + f + " --strict --out " + out.string());
  CHECK(strict.status == 4);
  CHECK(strict.err.find("actspline: --strict: 2 warning(s); exit status 4\n") != std::string::npos);
  // A clean run has none.
  const Result c = run_cli("run " + write("clean.json", bar().dump()) + " --out " +
                           (temp_dir() / "clean").string());
  CHECK(c.status == 0);
  const json clean = json::parse(slurp(temp_dir() / "clean" / "report.json"));
  CHECK(clean["warnings"] == json::array());
  CHECK(c.err.find("warning") == std::string::npos);
  // Its summary says what the report says: the spline's strain (3 significant digits), the
  // inverted elements, no warnings.
  std::istringstream lines(c.out);
  std::string line;
  std::getline(lines, line); // "...: N steps of dt s in T s; wrote DIR/report.json"
  std::getline(lines, line);
  const std::string strain_at = ": strain ";
  REQUIRE(line.find(strain_at) != std::string::npos);
  const double strain = std::stod(line.substr(line.find(strain_at) + strain_at.size()));
  const double want = clean["metrics"]["splines"][0]["strain"];
  CHECK(strain == doctest::Approx(want).epsilon(5e-3));
  CHECK(c.out.find(", 0 inverted element(s)\n") != std::string::npos);
  CHECK(c.out.find("\n  no warnings\n") != std::string::npos);
}

TEST_CASE("every lesson scene is valid") {
  int scenes = 0;
  for (auto& e : fs::recursive_directory_iterator(fs::path(ACTSPLINE_SOURCE_DIR) / "lessons")) {
    if (e.path().extension() != ".json") continue;
    const json j = read_json(e.path().string());
    if (j.contains("glyphs")) continue;                 // letter data (app/glyphs), not a scene
    if (e.path().filename() == "checks.json") continue; // the README's numbers (test_lessons)
    CAPTURE(e.path().string());
    if (is_sweep_file(j)) { // a saved sweep: every one of its runs is a valid scene
      SweepOptions o = read_sweep_file(e.path().string());
      o.dry_run = true;
      CHECK_NOTHROW(sweep(o));
      continue;
    }
    CHECK(error_of(j, e.path().string()) == "");
    ++scenes;
  }
  CHECK(scenes >= 2);
}

TEST_CASE("the resource estimate counts what the generators build, before they build it") {
  // Every generated mesh type: the estimate's vertex and element counts are the mesh's own
  // (app/resources.cpp from the generators' documented formulas), and the spline points are the
  // splines' segments + 1.
  const std::vector<std::pair<int, json>> meshes = {
      {2, {{"type", "rectangle"}, {"nx", 7}, {"ny", 3}}},
      {2, {{"type", "capsule"}, {"nx", 6}, {"ny", 4}}},
      {2, {{"type", "capsule"}, {"nx", 5}, {"ny", 5}}},
      {2, {{"type", "snake"}, {"n_along", 9}, {"n_across", 2}}},
      {3, {{"type", "box"}, {"nx", 4}, {"ny", 2}, {"nz", 3}}},
      {3, {{"type", "cylinder"}, {"n_along", 5}, {"n_radial", 3}}},
      {2,
       {{"type", "inline"},
        {"vertices", {{0, 0}, {1, 0}, {1, 1}, {0, 1}}},
        {"elements", {{0, 1, 2}, {0, 2, 3}}}}}};
  for (const auto& [dim, mesh] : meshes) {
    CAPTURE(mesh.dump());
    json j = bar();
    j["dimension"] = dim;
    j["mesh"] = mesh;
    j["splines"] = dim == 3 ? json::parse(R"([{"control_points": [[0.2, 0, 0], [0.8, 0, 0]],
                                                "segments": 7}])")
                            : json::parse(R"([{"control_points": [[0.2, 0.01], [0.8, 0.01]],
                                                "segments": 7}])");
    const int d = resolve(j, "scene.json");
    const ResourceEstimate e = estimate_resources(j, d, "scene.json");
    CHECK(e.exact_counts);
    CHECK(e.spline_points == 8);
    if (d == 2) {
      const auto s = build_scene<2>(j, "scene.json");
      CHECK(e.vertices == s.mesh->n_vertices());
      CHECK(e.elements == s.mesh->n_elements());
    } else {
      const auto s = build_scene<3>(j, "scene.json");
      CHECK(e.vertices == s.mesh->n_vertices());
      CHECK(e.elements == s.mesh->n_elements());
    }
  }
}

TEST_CASE("a scene too large for --max-memory is refused with its pointer before it is built") {
  // The reproducer: rectangle 100000 x 1000 ran 14 s to 3.9 GB and ended in std::bad_alloc,
  // which named no field. Now the estimate refuses it at once (--max-memory 12G: the message
  // does not depend on the machine's memory).
  json j = bar();
  j["mesh"]["nx"] = 100000, j["mesh"]["ny"] = 1000;
  const std::string f = write("huge.json", j.dump());
  const Result r =
      run_cli("run " + f + " --max-memory 12G --out " + (temp_dir() / "huge").string());
  CHECK(r.status == 2);
  CHECK(r.err == "actspline: " + f +
                     ": /mesh: the scene would have 2e+08 elements, 1e+08 vertices and 11 spline "
                     "points and need about 410 GiB of memory, more than --max-memory 12 GiB; "
                     "lower /mesh/nx or /mesh/ny or raise --max-memory\n");
  CHECK_FALSE(fs::exists(temp_dir() / "huge")); // refused before the output directory is made

  // Splines can be the large part: 300 splines of 100000 segments.
  json s = bar();
  s["splines"][0]["segments"] = 100000;
  s["splines"] = json::array({s["splines"][0], s["splines"][0], s["splines"][0]});
  const int d = resolve(s, "s.json");
  const ResourceEstimate e = estimate_resources(s, d, "s.json");
  CHECK(e.spline_points == 3 * 100001);
  CHECK(e.pointer == "/splines");
  CHECK_THROWS_WITH(check_resources(e, std::uint64_t(100) << 20, "s.json"),
                    "s.json: /splines: the scene would have 40 elements, 33 vertices and 3e+05 "
                    "spline points and need about 300 MiB of memory, more than --max-memory 100 "
                    "MiB; lower the splines' segments or raise --max-memory");
  // The lesson scenes fit in 64 MiB by the estimate (the smallest limit they would need).
  for (const char* lesson : {"01-contracting-bar/bar.json", "02-bending-snake/snake_bend.json"}) {
    const std::string path = std::string(ACTSPLINE_SOURCE_DIR) + "/lessons/" + lesson;
    json l = read_json(path);
    const int dl = resolve(l, path);
    CHECK_NOTHROW(check_resources(estimate_resources(l, dl, path), std::uint64_t(64) << 20, path));
  }
}

TEST_CASE("--max-memory reads sizes in bytes, K, M, G or T and refuses anything else") {
  CHECK(parse_memory_size("1024") == 1024);
  CHECK(parse_memory_size("512M") == std::uint64_t(512) << 20);
  CHECK(parse_memory_size("8G") == std::uint64_t(8) << 30);
  CHECK(parse_memory_size("8gib") == std::uint64_t(8) << 30);
  CHECK(parse_memory_size("2T") == std::uint64_t(2) << 40);
  for (const char* bad :
       {"", "0", "-1", "1e9", "8X", " 8G", "8G ", "99999999999999999999", "9000000T"})
    CHECK_THROWS_WITH(parse_memory_size(bad),
                      (std::string("--max-memory must be a size in bytes with an optional K, M, G "
                                   "or T suffix (powers of 1024), e.g. 512M or 8G (got '") +
                       bad + "')")
                          .c_str());
  const Result r = run_cli("run x.json --max-memory 8Q");
  CHECK(r.status == 2);
  CHECK(r.err.rfind("actspline: --max-memory: must be a size in bytes", 0) == 0);
}
