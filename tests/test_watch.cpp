// Watch mode (app/watch.hpp, `actspline watch`): a save re-runs the scene and the page shows
// the new result; a bad edit shows its one-line error and keeps the last good result, whose
// files the failed attempt never touched.
#include "app/run.hpp"
#include "app/scene_io.hpp"
#include "app/watch.hpp"

#include <doctest/doctest.h>

#include <chrono>
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <unistd.h>

namespace fs = std::filesystem;
using actspline::app::json;

namespace {

std::string slurp(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

json bar(double alpha) {
  json j = json::parse(R"({
    "dimension": 2,
    "mesh": {"type": "rectangle", "length": 1.0, "height": 0.1, "nx": 10, "ny": 2},
    "material": {"youngs": 1e5, "poisson": 0.3, "rayleigh_stiffness": 0.01},
    "splines": [{"body": {"offset": 0, "from": 0, "to": 1, "count": 2}, "basis": "linear",
                 "segments": 10, "kappa": 1000,
                 "activation": {"type": "constant", "alpha": 0.9}}],
    "integrator": {"type": "implicit-euler", "dt": 0.002},
    "duration": 0.2
  })");
  j["splines"][0]["activation"]["alpha"] = alpha;
  return j;
}

/// Waits (at most 60 s) until watch.json reports `runs` runs with a final status.
json wait_for(const fs::path& dir, long runs) {
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (std::chrono::steady_clock::now() < until) {
    if (fs::exists(dir / "watch.json")) {
      const json w = json::parse(slurp(dir / "watch.json"), nullptr, false);
      if (!w.is_discarded() && w["runs"] == runs && w["status"] != "running") return w;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  FAIL("watch did not report run " << runs << " within 60 s");
  return {};
}

void save(const fs::path& p, const std::string& text) {
  // As an editor saves: a new file renamed over the old one.
  const fs::path tmp = p.string() + ".new";
  std::ofstream(tmp) << text;
  fs::rename(tmp, p);
}

} // namespace

TEST_CASE("watch: a save re-runs the scene, a bad edit shows its error and keeps the last good "
          "result") {
  const fs::path dir =
      fs::temp_directory_path() / ("actspline_watch_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const fs::path scene = dir / "bar.json", out = dir / "out";
  save(scene, bar(0.9).dump());
  const std::string cmd = std::string(ACTSPLINE_BINARY) + " watch " + scene.string() + " --out " +
                          out.string() + " --poll 0.02 --max-runs 3 >" +
                          (dir / "log.txt").string() + " 2>&1 & echo $! >" + (dir / "pid").string();
  REQUIRE(std::system(cmd.c_str()) == 0);
  // However this case ends, the watcher does not outlive it.
  struct Reaper {
    fs::path pid_file;
    ~Reaper() {
      std::ifstream in(pid_file);
      long pid = 0;
      if (!(in >> pid) || pid <= 0) return;
      // Only if that pid is still this watcher (it ends by itself after its runs).
      const std::string cmdline = slurp("/proc/" + std::to_string(pid) + "/cmdline");
      if (cmdline.find("watch") != std::string::npos &&
          cmdline.find(pid_file.parent_path().string()) != std::string::npos)
        ::kill(pid_t(pid), SIGTERM);
    }
  } reaper{dir / "pid"};

  const json w1 = wait_for(out, 1);
  CHECK(w1["status"] == "ok");
  CHECK(w1["good_run"] == 1);
  const std::string slot1 = w1["good_dir"];
  const json r1 = actspline::app::read_json((out / slot1 / "report.json").string());
  // The scene draws no figures: watch adds the four panels at the end.
  REQUIRE(w1["images"].size() == 1);
  CHECK(fs::exists(out / w1["images"][0].get<std::string>()));

  // A stronger contraction: the page shows the new run and its summary.
  save(scene, bar(0.8).dump());
  const json w2 = wait_for(out, 2);
  CHECK(w2["status"] == "ok");
  CHECK(w2["good_run"] == 2);
  const std::string slot2 = w2["good_dir"];
  CHECK(slot2 != slot1);
  const json r2 = actspline::app::read_json((out / slot2 / "report.json").string());
  const double s1 = r1["metrics"]["splines"][0]["strain"],
               s2 = r2["metrics"]["splines"][0]["strain"];
  CHECK(s2 < s1); // alpha 0.8 shortens the bar more than 0.9
  const std::string page2 = slurp(out / "watch.html");
  CHECK(page2.find("run 2: ok") != std::string::npos);
  CHECK(page2.find(actspline::app::summary(r2).substr(0, 40)) != std::string::npos);

  // A bad edit: its one-line message on the page; the last good run stays, untouched.
  const std::string before = slurp(out / slot2 / "report.json");
  save(scene, "{\n  \"dimension\": 2, // a note\n}\n");
  const json w3 = wait_for(out, 3);
  CHECK(w3["status"] == "error");
  const std::string err = w3["error"];
  CHECK(err == scene.string() + ":2:19: malformed JSON: JSON has no comments (// or /* */): "
                                "remove it, or say it in the scene's \"description\" string");
  CHECK(w3["good_run"] == 2);
  CHECK(w3["good_dir"] == slot2);
  const std::string page3 = slurp(out / "watch.html");
  CHECK(page3.find("run 3: error: ") != std::string::npos);
  CHECK(page3.find("Showing run 2, the last good one") != std::string::npos);
  CHECK(page3.find(slot2 + "/") != std::string::npos);
  CHECK(slurp(out / slot2 / "report.json") == before);
}

TEST_CASE("the watch page escapes what it shows") {
  const std::string page = actspline::app::watch_page("<b>.json", "error", "a \"<script>\" & more",
                                                      "", {}, "run-a", false, 1, 0);
  CHECK(page.find("<script>") == std::string::npos);
  CHECK(page.find("a &quot;&lt;script&gt;&quot; &amp; more") != std::string::npos);
  CHECK(page.find("&lt;b&gt;.json") != std::string::npos);
}
