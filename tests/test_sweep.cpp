// Parameter sweeps (app/sweep.hpp, `actspline sweep`): values split as a shell user writes them,
// every combination validated before anything runs, the 1D balance of lesson 01 reproduced
// along kappa, results independent of how many runs go at once, and each row's command
// reproducing its run.
#include "app/scene_io.hpp"
#include "app/sweep.hpp"

#include <doctest/doctest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <unistd.h>

namespace fs = std::filesystem;
using namespace actspline::app;

namespace {

fs::path temp_dir() {
  static const fs::path dir = [] {
    const fs::path d =
        fs::temp_directory_path() / ("actspline_sweep_" + std::to_string(::getpid()));
    fs::remove_all(d);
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

std::string slurp(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Lesson 01's bar, coarser and shorter: a free bar with a centreline spline at alpha = 0.9,
// damped so that it settles within the run.
json bar() {
  return json::parse(R"({
    "dimension": 2,
    "mesh": {"type": "rectangle", "length": 1.0, "height": 0.1, "nx": 20, "ny": 2},
    "material": {"youngs": 1e5, "poisson": 0.3, "density": 1000, "thickness": 0.1,
                 "rayleigh_stiffness": 0.01},
    "splines": [{"body": {"offset": 0, "from": 0, "to": 1, "count": 2}, "basis": "linear",
                 "segments": 20, "kappa": 1000,
                 "transfer": {"scheme": "consistent", "radius": 0.06, "radius_unit": "m"},
                 "activation": {"type": "constant", "alpha": 0.9}}],
    "integrator": {"type": "implicit-euler", "dt": 0.002},
    "duration": 1.0,
    "outputs": {"series_every": 25}
  })");
}

std::string run_cli(const std::string& args) {
  const std::string cmd = std::string(ACTSPLINE_BINARY) + " " + args + " >/dev/null 2>&1";
  return std::to_string(std::system(cmd.c_str()));
}

} // namespace

TEST_CASE("--vary splits at commas outside brackets and strings, and names what is wrong") {
  const Vary v = parse_vary("/splines/0/kappa=250,1e3,4000");
  CHECK(v.pointer == "/splines/0/kappa");
  CHECK(v.values == std::vector<std::string>{"250", "1e3", "4000"});
  const Vary a = parse_vary("/gravity=[0,-9.81],[0,0]");
  CHECK(a.values == std::vector<std::string>{"[0,-9.81]", "[0,0]"});
  const Vary s = parse_vary(R"(/material/model="linear","a,\"b")");
  CHECK(s.values == std::vector<std::string>{R"("linear")", R"("a,\"b")"});
  // Several pointers before the '=': one parameter set in each of them.
  const Vary both =
      parse_vary("/splines/0/activation/frequency,/splines/1/activation/frequency=-1,1");
  CHECK(both.pointer == "/splines/0/activation/frequency");
  CHECK(both.also == std::vector<std::string>{"/splines/1/activation/frequency"});
  CHECK(both.values == std::vector<std::string>{"-1", "1"});
  CHECK_THROWS_WITH(parse_vary("splines/0/kappa=1"),
                    "--vary \"splines/0/kappa=1\": expected /json/pointer=v1,v2,...");
  CHECK_THROWS_WITH(parse_vary("/splines/0/kappa="),
                    "--vary \"/splines/0/kappa=\": expected /json/pointer=v1,v2,...");
  CHECK_THROWS_WITH(parse_vary("/a=1,,2"), "--vary /a: an empty value in '1,,2' (values are "
                                           "separated by single commas)");
}

TEST_CASE("a sweep of kappa follows the 1D balance -kappa (1 - alpha) / (E A + kappa), in any "
          "number of parallel runs") {
  const std::string scene = write("bar.json", bar().dump());
  SweepOptions o;
  o.scene_file = scene;
  o.vary = {parse_vary("/splines/0/kappa=250,1000,4000"),
            parse_vary("/splines/0/activation/alpha=0.9,0.8")};
  o.metric = "/metrics/splines/0/middle_half_strain";
  o.jobs = 1;
  o.out_dir = (temp_dir() / "serial").string();
  const json serial = sweep(o);
  o.jobs = 2;
  o.out_dir = (temp_dir() / "parallel").string();
  const json parallel = sweep(o);
  REQUIRE(serial["runs"].size() == 6);
  CHECK(serial["warnings"] == json::array());
  const double EA = 1e5 * 0.1 * 0.1;
  for (size_t k = 0; k < 6; ++k) {
    const json& r = serial["runs"][k];
    CAPTURE(r["values"].dump());
    CHECK(r["status"] == "ok");
    // The last pointer varies fastest.
    const double kappa = r["values"]["/splines/0/kappa"],
                 alpha = r["values"]["/splines/0/activation/alpha"];
    CHECK(kappa == std::vector<double>{250, 1000, 4000}[k / 2]);
    CHECK(alpha == std::vector<double>{0.9, 0.8}[k % 2]);
    const double predicted = -kappa * (1 - alpha) / (EA + kappa);
    CHECK(r["metric"].get<double>() == doctest::Approx(predicted).epsilon(0.02));
    // Runs share nothing: two at once give the same numbers as one after the other.
    CHECK(parallel["runs"][k]["metrics"] == r["metrics"]);
  }
  // The table: a header and a row per run; the outputs the help promises.
  std::istringstream csv(slurp(temp_dir() / "serial" / "sweep.csv"));
  std::string header, line;
  std::getline(csv, header);
  CHECK(header.rfind("run,/splines/0/kappa,/splines/0/activation/alpha,status,warnings,"
                     "/metrics/splines/0/middle_half_strain,",
                     0) == 0);
  int rows = 0;
  while (std::getline(csv, line)) ++rows;
  CHECK(rows == 6);
  for (const char* f : {"sweep.json", "metric.png", "metric_over_time.png", "contact_sheet.png",
                        "runs/05/report.json"})
    CHECK(fs::exists(temp_dir() / "serial" / f));
}

TEST_CASE("each sweep row's command reproduces its run") {
  const std::string scene = write("bar_cmd.json", bar().dump());
  SweepOptions o;
  o.scene_file = scene;
  o.vary = {parse_vary("/splines/0/kappa=500,2000")};
  o.steps = 100;
  o.out_dir = (temp_dir() / "cmd").string();
  const json s = sweep(o);
  const json& row = s["runs"][1];
  std::string command = row["command"];
  REQUIRE(command.rfind("actspline run ", 0) == 0);
  // Into another directory: the same metrics.
  const std::string again = (temp_dir() / "cmd_again").string();
  command = command.substr(std::string("actspline ").size());
  command = command.substr(0, command.rfind(" --out ")) + " --out " + again;
  CHECK(run_cli(command) == "0");
  CHECK(read_json(again + "/report.json")["metrics"] == row["metrics"]);
}

TEST_CASE("a sweep refuses a bad value before running anything") {
  const std::string scene = write("bar_bad.json", bar().dump());
  SweepOptions o;
  o.scene_file = scene;
  o.vary = {parse_vary("/splines/0/kappa=500,2000"), parse_vary("/material/poisson=0.3,0.7")};
  o.out_dir = (temp_dir() / "bad").string();
  CHECK_THROWS_WITH(sweep(o), ("sweep run 01 (/splines/0/kappa=500, /material/poisson=0.7): " +
                               scene + ": /material/poisson: must be >= 0 and < 0.5 (got 0.7)")
                                  .c_str());
  CHECK_FALSE(fs::exists(temp_dir() / "bad"));
  o.vary = {parse_vary("/splines/0/kappa=1,2")};
  o.metric = "/metrics/~2";
  CHECK_THROWS_WITH(sweep(o), "--metric /metrics/~2: not a JSON pointer (a '~' must be followed "
                              "by 0 or 1)");
}

TEST_CASE("a sweep file: its scene relative to it, and one-line errors with their pointer") {
  fs::create_directories(temp_dir() / "demo");
  write("demo/bar.json", bar().dump());
  const std::string f = write("demo/kappa.sweep.json", R"({
    "description": "kappa", "scene": "bar.json",
    "vary": [{"pointer": "/splines/0/kappa", "values": [250, 1000]}],
    "set": ["/integrator/dt=0.004"], "metric": "/metrics/kinetic_energy", "steps": 5, "jobs": 1})");
  const SweepOptions o = read_sweep_file(f);
  CHECK(o.scene_file == (temp_dir() / "demo" / "bar.json").string());
  REQUIRE(o.vary.size() == 1);
  CHECK(o.vary[0].values == std::vector<std::string>{"250", "1000"});
  CHECK(o.sets == std::vector<std::string>{"/integrator/dt=0.004"});
  CHECK(o.metric == "/metrics/kinetic_energy");
  CHECK(o.steps == 5);
  CHECK(o.jobs == 1);
  CHECK(is_sweep_file(read_json(f)));
  CHECK_FALSE(is_sweep_file(bar()));
  auto error = [&](const std::string& text) {
    const std::string g = write("demo/bad.sweep.json", text);
    try {
      read_sweep_file(g);
    } catch (const std::exception& e) {
      return std::string(e.what()).substr(g.size() + 2);
    }
    return std::string();
  };
  CHECK(error(R"({"scene": "bar.json", "vary": [], "x": 1})") ==
        "/x: unknown key; allowed: description, scene, vary, set, metric, steps, jobs");
  CHECK(error(R"({"vary": [{"pointer": "/a", "values": [1]}]})") ==
        "/scene: must be the scene file's path (a string, relative to this file)");
  CHECK(error(R"({"scene": "bar.json", "vary": [{"pointer": "/a", "values": []}]})") ==
        "/vary/0: must be {\"pointer\": \"/json/pointer\", \"values\": [v1, v2, ...]} or "
        "{\"pointers\": [\"/a\", \"/b\"], \"values\": [...]} (got "
        "{\"pointer\":\"/a\",\"values\":[]})");
  CHECK(error(R"({"scene": "bar.json", "vary": [{"pointers": ["/a", 3], "values": [1]}]})") ==
        "/vary/0/pointers/1: must be a JSON pointer starting with '/'");
  CHECK(error(R"({"scene": "bar.json", "vary": [{"pointer": "a", "values": [1]}]})") ==
        "/vary/0/pointer: must be a JSON pointer starting with '/'");
  CHECK(error(R"({"scene": "bar.json", "vary": [{"pointer": "/a", "values": [1]}], "jobs": 0})") ==
        "/jobs: must be a whole number from 1 to 256 (got 0)");
  // From the command line: the file decides that it is a sweep.
  CHECK(run_cli("sweep " + f + " --out " + (temp_dir() / "demo_out").string()) == "0");
  const json s = read_json((temp_dir() / "demo_out" / "sweep.json").string());
  CHECK(s["runs"].size() == 2);
  CHECK(s["runs"][0]["metrics"]["time"].get<double>() == doctest::Approx(5 * 0.004));
}

TEST_CASE("a sweep of words, a failed run, and more runs than a contact sheet holds") {
  // Bare words are strings, as --set reads them; sweep.json stays valid JSON.
  const std::string scene = write("bar_words.json", bar().dump());
  SweepOptions o;
  o.scene_file = scene;
  o.vary = {parse_vary("/splines/0/basis=linear,catmull-rom")};
  o.steps = 5;
  o.out_dir = (temp_dir() / "words").string();
  sweep(o);
  const json words = read_json((temp_dir() / "words" / "sweep.json").string());
  CHECK(words["runs"][1]["values"]["/splines/0/basis"] == "catmull-rom");
  CHECK(words["vary"][0]["values"] == json::array({"linear", "catmull-rom"}));
  // A run that diverges: "failed" with its error, a gap in the chart, exit status 3.
  json j = bar();
  j["integrator"] = json::parse(R"({"type": "symplectic-euler", "dt": 1e-5})");
  const std::string unstable = write("bar_unstable.json", j.dump());
  const std::string out = (temp_dir() / "unstable").string();
  CHECK(run_cli("sweep " + unstable + " --vary /integrator/dt=1e-5,0.01 --steps 300 --out " +
                out) == std::to_string(3 << 8));
  const json u = read_json(out + "/sweep.json");
  CHECK(u["runs"][0]["status"] == "ok");
  CHECK(u["runs"][1]["status"] == "failed");
  CHECK(u["runs"][1]["error"].get<std::string>().find("diverging") != std::string::npos);
  CHECK(u["warnings"][0] ==
        "1 of 2 run(s) did not finish (status and error in sweep.csv and sweep.json)");
  // 40 runs: the table has them all, the contact sheet the first 36, and says so.
  o.vary = {parse_vary("/splines/0/kappa=" + [] {
    std::string v;
    for (int k = 1; k <= 40; ++k) {
      if (k > 1) v += ',';
      v += std::to_string(100 * k);
    }
    return v;
  }())};
  o.steps = 1;
  o.out_dir = (temp_dir() / "many").string();
  const json many = sweep(o);
  CHECK(many["runs"].size() == 40);
  CHECK(many["warnings"] == json::array({"contact_sheet.png shows the first 36 of 40 runs"}));
  CHECK(fs::exists(temp_dir() / "many" / "contact_sheet.png"));
}
