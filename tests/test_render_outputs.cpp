// Figure outputs of a run (app/outputs.hpp): they are made only when asked for, never change the
// run, and have the count, size and content asked for.
#include "app/outputs.hpp"
#include "app/run.hpp"
#include "app/scene_io.hpp"
#include "render/charts.hpp"
#include "render/stages.hpp"

#include "tests/png_image.hpp"
#include "tests/report_support.hpp"

#include <doctest/doctest.h>

#include <cairo.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <unistd.h>

using namespace actspline;
using actspline::test::comparable;
namespace fs = std::filesystem;

namespace {

// A directory of this process's own, removed when the process ends.
struct TempDir {
  fs::path path;
  TempDir() {
    path =
        fs::temp_directory_path() / ("actspline_test_render_outputs_" + std::to_string(::getpid()));
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
};

fs::path temp_dir() {
  static const TempDir dir;
  return dir.path;
}

const std::string kBar = std::string(ACTSPLINE_SOURCE_DIR) + "/lessons/01-contracting-bar/bar.json";

// Lesson 01 with its figure outputs replaced by `outputs`.
app::json bar_scene(const app::json& outputs) {
  app::json j = app::read_json(kBar);
  j["outputs"] = {{"series_every", 10}};
  j["outputs"].update(outputs);
  return j;
}

// Lesson 01 for `steps` steps with `outputs`, written to `dir`.
app::json run_bar(const app::json& outputs, long steps, const fs::path& dir) {
  app::json j = bar_scene(outputs);
  app::resolve(j, kBar);
  const app::LoadedScene<2> scene = app::build_scene<2>(j, kBar);
  app::RunOptions o;
  o.out_dir = dir.string(), o.steps = steps;
  return app::run<2>(scene, kBar, o);
}

std::string slurp(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::set<std::string> files_under(const fs::path& dir) {
  std::set<std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.is_regular_file()) out.insert(fs::relative(e.path(), dir).string());
  return out;
}

using test::Image;
using test::near;

int count_occurrences(const std::string& text, const std::string& what) {
  int n = 0;
  for (size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}

// The report without what legitimately differs between two runs (timings) or between a run with
// figures and one without (what was rendered and what was skipped for it).
bool skipped_has(const app::json& report, const std::string& stage) {
  for (const auto& s : report["skipped"])
    if (s["stage"] == stage) return true;
  return false;
}

const app::json kAll = app::json::parse(R"({
  "figures": [ { "stage": "all", "times": [0.0, 0.04], "size": [600, 0] },
               { "stage": "b", "times": 0.06, "format": "svg" } ],
  "frames": { "every": 20, "size": [320, 120] },
  "timelapse": { "every_s": 0.02, "size": [500, 0] },
  "charts": { "every": 5, "size": [480, 300] }
})");

} // namespace

TEST_CASE("the report and state of a run are the same with and without figure outputs") {
  const fs::path plain = temp_dir() / "same_plain", drawn = temp_dir() / "same_drawn";
  const app::json a = run_bar(app::json::object(), 100, plain);
  const app::json b = run_bar(kAll, 100, drawn);
  CHECK(slurp(plain / "state.json") == slurp(drawn / "state.json"));
  CHECK(comparable(a).dump() == comparable(b).dump());
  CHECK(a["series"].size() == 11); // the lesson's series_every = 10 is untouched
  CHECK(b.contains("rendering"));
  CHECK_FALSE(skipped_has(b, "rendering"));
  CHECK(fs::exists(drawn / "figures" / "bar-fig2-t0.000s.png"));
  CHECK(fs::exists(drawn / "figures" / "bar-fig2-t0.040s.png"));
  CHECK(fs::exists(drawn / "figures" / "bar-b-t0.060s.svg"));
  CHECK(fs::exists(drawn / "timelapse.png"));
  CHECK(b["rendering"]["render_ms"]["frame"].get<double>() > 0);
  CHECK(b["rendering"]["render_ms"]["figure"].get<double>() > 0);
  // No temporary file is left behind by the atomic writes.
  for (const auto& f : files_under(drawn)) CHECK(f.find(".tmp") == std::string::npos);
}

TEST_CASE("a run without outputs draws nothing and says that rendering was skipped") {
  const fs::path dir = temp_dir() / "none";
  const long before = render::surfaces_created();
  const app::json r = run_bar(app::json::object(), 30, dir);
  CHECK(render::surfaces_created() == before);
  CHECK(skipped_has(r, "rendering"));
  CHECK_FALSE(r.contains("rendering"));
  CHECK(files_under(dir) == std::set<std::string>{"report.json", "state.json"});
}

TEST_CASE("frames every k steps: floor(steps / k) + 1 files (step 0 included), all one size") {
  for (const auto& [steps, every] : {std::pair{100L, 25}, std::pair{90L, 25}}) {
    const fs::path dir = temp_dir() / ("frames_" + std::to_string(steps));
    const app::json r = run_bar(
        {{"frames", {{"every", every}, {"size", {320, 120}}, {"video", "none"}}}}, steps, dir);
    const long expected = steps / every + 1;
    int count = 0;
    for (const auto& e : fs::directory_iterator(dir / "frames")) {
      ++count;
      const Image im(e.path());
      REQUIRE(im.ok());
      CHECK(im.width() == 320);
      CHECK(im.height() == 120);
    }
    CHECK(count == expected);
    CHECK(r["rendering"]["frames"]["count"] == expected);
    CHECK(fs::exists(dir / "frames" / "frame_00000.png"));
  }
}

TEST_CASE("the flipbook embeds one image per frame and reaches for nothing on the network") {
  const fs::path dir = temp_dir() / "flipbook";
  const app::json r = run_bar({{"frames", {{"every", 10}, {"size", {200, 0}}}}}, 50, dir);
  const std::string html = slurp(dir / "flipbook.html");
  CHECK(count_occurrences(html, "data:image/png;base64,") == 6);
  CHECK(count_occurrences(html, "<img") == 1); // one image element, its source set by the slider
  CHECK(html.find("type=\"range\"") != std::string::npos);
  CHECK(html.find("id=\"play\"") != std::string::npos);
  CHECK(html.find("http://") == std::string::npos);
  CHECK(html.find("https://") == std::string::npos);
  CHECK(html.find("src=\"") == std::string::npos); // no external script, image or style
  // The first embedded image is the first frame, byte for byte.
  const std::string first = app::base64(slurp(dir / "frames" / "frame_00000.png"));
  CHECK(html.find("data:image/png;base64," + first + "\"") != std::string::npos);
  // Video: made with ffmpeg where it is installed; otherwise the report says it was not.
  if (app::have_ffmpeg())
    CHECK(fs::exists(dir / "animation.mp4"));
  else
    CHECK(skipped_has(r, "video"));
}

TEST_CASE("base64 follows RFC 4648") {
  CHECK(app::base64("") == "");
  CHECK(app::base64("f") == "Zg==");
  CHECK(app::base64("fo") == "Zm8=");
  CHECK(app::base64("foo") == "Zm9v");
  CHECK(app::base64("foobar") == "Zm9vYmFy");
  CHECK(app::base64(std::string("\xff\x00\x10", 3)) == "/wAQ");
}

TEST_CASE("a time-lapse shows the older moments a single frame does not") {
  app::json j = app::read_json(kBar);
  app::resolve(j, kBar);
  const Scene<2> scene = app::build_scene<2>(j, kBar);
  Simulation<2> sim = app::make_simulation(scene, kBar);
  const Snapshot<2> rest = snapshot(sim, "bar");
  for (int i = 0; i < 300; ++i) sim.step(); // the ends have moved in by ~1 cm
  const Snapshot<2> now = snapshot(sim, "bar");
  render::FigureOptions opt;
  opt.width = 800, opt.height = 260;
  const fs::path both = temp_dir() / "tl_both.png", single = temp_dir() / "tl_single.png";
  render::render_timelapse({rest, now}, render::Stage::Update, opt, both.string());
  render::render_timelapse({now}, render::Stage::Update, opt, single.string());
  const Image a(both), b(single);
  REQUIRE(a.ok());
  REQUIRE(b.ok());
  REQUIRE(a.width() == b.width());
  REQUIRE(a.height() == b.height());
  long differ = 0;
  for (int y = 0; y < a.height(); ++y)
    for (int x = 0; x < a.width(); ++x) differ += !near(a.at(x, y), b.at(x, y), 8);
  CHECK(differ > 200);
  // Both images fit the same box (the rest shape is part of it), so near the rest bar's left end,
  // which the contracted bar has left, some pixels are faint blue in one and white in the other.
  int faint_only_in_both = 0;
  for (int x = 0; x < a.width() / 8; ++x) {
    const int y = a.height() / 3;
    if (!near(a.at(x, y), 0xFFFFFF, 4) && near(b.at(x, y), 0xFFFFFF, 4)) ++faint_only_in_both;
  }
  CHECK(faint_only_in_both > 0);
}

TEST_CASE("charts: PNGs of the requested size with lines in the palette colours") {
  const fs::path dir = temp_dir() / "charts";
  const app::json r = run_bar({{"charts", {{"every", 5}, {"size", {640, 360}}}}}, 120, dir);
  for (const char* name : {"lengths", "energies", "momentum"}) {
    const Image im(dir / "charts" / (std::string(name) + ".png"));
    REQUIRE(im.ok());
    CHECK(im.width() == 640);
    CHECK(im.height() == 360);
    long ink = 0, first_colour = 0;
    for (int y = 0; y < im.height(); ++y)
      for (int x = 0; x < im.width(); ++x) {
        const unsigned c = im.at(x, y);
        ink += !near(c, 0xFFFFFF, 10);
        first_colour += near(c, render::chart_colour(0), 30);
      }
    CHECK(ink > 640 * 360 / 100); // axes, labels and lines: not blank
    CHECK(ink < 640 * 360 / 2);   // and not a black page (the background is white)
    CHECK(first_colour > 100);    // the first series is drawn
  }
  CHECK(r["rendering"]["charts"]["samples"] == 120 / 5 + 1);

  // The log-log helper for benchmarks: markers on log axes; SVG too.
  std::vector<render::Line> lines = {{"implicit Euler", {1e-4, 1e-3, 1e-2}, {0.5, 0.05, 0.004}}};
  render::ChartOptions co;
  co.title = "run time against error", co.x_label = "error", co.y_label = "run time [s]";
  co.width = 500, co.height = 400;
  render::render_loglog(lines, co, (temp_dir() / "loglog.png").string());
  const Image im(temp_dir() / "loglog.png");
  REQUIRE(im.ok());
  CHECK(im.width() == 500);
  CHECK(im.height() == 400);
  co.format = render::Format::Svg;
  render::render_loglog(lines, co, (temp_dir() / "loglog.svg").string());
  CHECK(slurp(temp_dir() / "loglog.svg").find("<svg") != std::string::npos);
  CHECK_THROWS_AS(render::render_loglog({{"no positive point", {0.0}, {-1.0}}}, co,
                                        (temp_dir() / "bad.svg").string()),
                  std::runtime_error);
}

TEST_CASE("bad output values stop the scene with one line naming the JSON pointer") {
  auto error = [](const app::json& outputs) -> std::string {
    app::json j = bar_scene(outputs);
    try {
      app::resolve(j, kBar);
      app::build_scene<2>(j, kBar);
    } catch (const app::SceneError& e) {
      return e.what();
    }
    return "";
  };
  const std::string f = kBar + ": ";
  CHECK(error({{"frames", {{"every", 0}}}}) ==
        f + "/outputs/frames/every: must be >= 1 and <= 1e+09 (got 0)");
  CHECK(error({{"figures", {{{"times", {0.1, 5}}}}}}) ==
        f + "/outputs/figures/0/times/1: must be <= the scene's duration 2 s (got 5)");
  CHECK(error({{"figures", {{{"times", 1}, {"format", "jpg"}}}}}) ==
        f + "/outputs/figures/0/format: must be one of: png, svg, pdf (got \"jpg\")");
  CHECK(error({{"charts", {{"size", {640, 0}}}}}) ==
        f + "/outputs/charts/size/1: height must be >= 64 and <= 20000 px (got 0)");
  CHECK(error({{"frames", {{"every", 5}, {"format", "svg"}, {"flipbook", true}}}}) ==
        f + "/outputs/frames/flipbook: a flipbook embeds PNG frames: set format to png, or "
            "flipbook to false");
  CHECK(error({{"timelapse", app::json::object()}}) ==
        f + "/outputs/timelapse/every_s: missing (number required)");
  CHECK(error({{"frames", {{"every", 5}, {"format", "svg"}}}}).empty()); // SVG frames, no video
}
