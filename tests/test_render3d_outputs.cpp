// Outputs of 3D runs (app/outputs, app/figure): figures, frames, time-lapse, Figure 1 and charts
// are made for 3D scenes as asked, never change the run, share one camera across frames; the
// `figure` command draws 3D scenes from the view asked for; bad 3D output values stop the scene
// with one line naming the pointer; state.json holds the mesh.
#include "app/outputs.hpp"
#include "app/run.hpp"
#include "app/scene_io.hpp"
#include "render/stages3d.hpp"

#include "tests/png_image.hpp"
#include "tests/report_support.hpp"

#include <doctest/doctest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <unistd.h>

using namespace actspline;
using actspline::test::comparable;
namespace fs = std::filesystem;

namespace {

struct TempDir {
  fs::path path;
  TempDir() {
    path = fs::temp_directory_path() /
           ("actspline_test_render3d_outputs_" + std::to_string(::getpid()));
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~TempDir() {
    std::error_code ec;
    if (!std::getenv("ACTSPLINE_KEEP_TEST_OUTPUT")) fs::remove_all(path, ec);
  }
};

fs::path temp_dir() {
  static const TempDir dir;
  return dir.path;
}

std::string slurp(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

using test::Image;
using test::near;

// The small tet cylinder of test_render3d (240 tets), alpha 0.8 from the start.
app::json cylinder(const app::json& outputs) {
  app::json j = app::json::parse(R"({
    "name": "cyl",
    "dimension": 3,
    "mesh": { "type": "cylinder", "length": 1.0, "radius": 0.05, "n_along": 10, "n_radial": 2 },
    "material": { "youngs": 1e5, "poisson": 0.3, "density": 1000, "rayleigh_stiffness": 0.01 },
    "splines": [ { "name": "axis", "body": { "offset": [0, 0], "from": 0, "to": 1, "count": 2 },
                   "segments": 20, "kappa": 1000,
                   "transfer": { "scheme": "consistent", "radius": 2, "radius_unit": "edges" },
                   "activation": { "type": "constant", "alpha": 0.8 } } ],
    "integrator": { "type": "implicit-euler", "dt": 0.002 },
    "duration": 0.2
  })");
  j.erase("name");
  j["outputs"] = outputs;
  return j;
}

app::json run_cylinder(const app::json& outputs, long steps, const fs::path& dir) {
  app::json j = cylinder(outputs);
  app::resolve(j, "cyl.json");
  const app::LoadedScene<3> scene = app::build_scene<3>(j, "cyl.json");
  app::RunOptions o;
  o.out_dir = dir.string(), o.steps = steps;
  return app::run<3>(scene, "cyl.json", o);
}

bool skipped_has(const app::json& report, const std::string& stage) {
  for (const auto& s : report["skipped"])
    if (s["stage"] == stage) return true;
  return false;
}

std::string error_of(const app::json& outputs, int dimension = 3) {
  app::json j = cylinder(outputs);
  if (dimension == 2) {
    j = app::read_json(std::string(ACTSPLINE_SOURCE_DIR) + "/lessons/01-contracting-bar/bar.json");
    j["outputs"] = outputs;
  }
  try {
    app::resolve(j, "s.json");
    if (dimension == 2)
      app::build_scene<2>(j, "s.json");
    else
      app::build_scene<3>(j, "s.json");
  } catch (const app::SceneError& e) {
    return e.what();
  }
  return "";
}

} // namespace

TEST_CASE("3D run: figures, frames, flipbook, time-lapse, Figure 1 and charts, and the state is "
          "unchanged") {
  const app::json outputs = app::json::parse(R"({
    "camera": { "azimuth": 20, "elevation": 15 },
    "figures": [ { "stage": "all", "times": [0.04], "size": [600, 0] },
                 { "stage": "d", "times": 0.04, "view": "section", "format": "svg" },
                 { "stage": "d", "times": 0.04, "camera": { "azimuth": 90 } } ],
    "frames": { "every": 10, "size": [320, 0], "video": "none" },
    "timelapse": { "every_s": 0.02, "size": [500, 0] },
    "figure1": { "times": [0.0, 0.06], "size": [600, 0] },
    "charts": { "every": 5, "size": [480, 300] }
  })");
  const fs::path plain = temp_dir() / "plain", drawn = temp_dir() / "drawn";
  const app::json a = run_cylinder(app::json::object(), 40, plain);
  const long before = render::surfaces_created();
  const app::json b = run_cylinder(outputs, 40, drawn);
  CHECK(render::surfaces_created() > before);
  CHECK(slurp(plain / "state.json") == slurp(drawn / "state.json"));
  CHECK(comparable(a).dump() == comparable(b).dump());
  CHECK_FALSE(skipped_has(b, "rendering"));
  for (const char* f : {"figures/cyl-fig2-t0.040s.png", "figures/cyl-d-section-t0.040s.svg",
                        "figures/cyl-d-az90el15-t0.040s.png", "timelapse.png", "figure1.png",
                        "flipbook.html", "charts/lengths.png", "charts/energies.png"})
    CHECK_MESSAGE(fs::exists(drawn / f), f);
  // Frames: floor(40 / 10) + 1, all of one size (one camera, one box for the animation).
  std::set<std::pair<int, int>> sizes;
  int count = 0;
  for (const auto& e : fs::directory_iterator(drawn / "frames")) {
    const Image im(e.path().string());
    REQUIRE(im.ok());
    sizes.insert({im.width(), im.height()});
    ++count;
  }
  CHECK(count == 5);
  CHECK(sizes.size() == 1);
  CHECK(sizes.begin()->first == 320);
  CHECK(b["rendering"]["figure1"]["moments"].size() == 2);
  CHECK(b["rendering"]["timelapse"]["moments"] == 5); // t = 0, 0.02, ..., 0.08
}

TEST_CASE("3D frames share one camera: frame 0 is drawn in the box of the whole animation") {
  // An extending spline (alpha 1.3) lengthens the body beyond its rest box. Frames are drawn
  // after the run under one camera that fits every frame, so the first frame shows the body at
  // rest smaller than a figure of the same moment, which fits that moment alone.
  app::json j = cylinder(app::json::parse(R"({
    "camera": { "azimuth": 0, "elevation": 0 },
    "figures": [ { "stage": "d", "times": 0, "size": [400, 0] } ],
    "frames": { "every": 20, "size": [400, 0], "video": "none", "flipbook": false } })"));
  j["splines"][0]["activation"]["alpha"] = 1.3;
  app::resolve(j, "cyl.json");
  const app::LoadedScene<3> scene = app::build_scene<3>(j, "cyl.json");
  app::RunOptions o;
  o.out_dir = (temp_dir() / "grow").string(), o.steps = 60;
  app::run<3>(scene, "cyl.json", o);
  // The body's width in pixels: the longest run of non-white pixels on the fullest row.
  auto body_width = [](const Image& im) {
    int best = 0;
    for (int y = 35; y < im.height() * 2 / 3; ++y) {
      int lo = -1, hi = -1;
      for (int x = 0; x < im.width(); ++x)
        if (!near(im.at(x, y), 0xFFFFFF, 12)) {
          if (lo < 0) lo = x;
          hi = x;
        }
      if (lo >= 0) best = std::max(best, hi - lo);
    }
    return best;
  };
  const Image first((temp_dir() / "grow/frames/frame_00000.png").string());
  const Image last((temp_dir() / "grow/frames/frame_00003.png").string());
  const Image alone((temp_dir() / "grow/figures/cyl-d-t0.000s.png").string());
  REQUIRE(first.ok());
  REQUIRE(last.ok());
  REQUIRE(alone.ok());
  const int w_first = body_width(first), w_last = body_width(last), w_alone = body_width(alone);
  INFO("body widths: frame 0 " << w_first << " px, last frame " << w_last << " px, figure at t = 0 "
                               << w_alone << " px");
  CHECK(w_alone > 300);
  CHECK(w_last > w_first + 5);  // the body grew on screen: one scale for both frames
  CHECK(w_first + 5 < w_alone); // frame 0 is fitted to the animation's box, not its own
}

TEST_CASE("a 3D run without outputs creates no Cairo surface and says rendering was skipped") {
  const long before = render::surfaces_created();
  const app::json r = run_cylinder(app::json::object(), 5, temp_dir() / "none");
  CHECK(render::surfaces_created() == before);
  CHECK(skipped_has(r, "rendering"));
  CHECK_FALSE(r.contains("rendering"));
}

TEST_CASE("state.json holds the rest positions and elements: they rebuild the run's mesh") {
  const fs::path dir = temp_dir() / "state";
  run_cylinder(app::json::object(), 3, dir);
  const app::json st = app::json::parse(slurp(dir / "state.json"));
  app::json j = cylinder(app::json::object());
  app::resolve(j, "cyl.json");
  const app::LoadedScene<3> scene = app::build_scene<3>(j, "cyl.json");
  const Mesh<3>& m = *scene.mesh;
  REQUIRE(st["elements"].size() == size_t(m.n_elements()));
  REQUIRE(st["rest_positions"].size() == size_t(m.n_vertices()));
  REQUIRE(st["positions"].size() == size_t(m.n_vertices()));
  for (int e = 0; e < m.n_elements(); ++e)
    for (int k = 0; k < 4; ++k) CHECK(st["elements"][e][k].get<int>() == m.elements()(k, e));
  double worst = 0;
  for (int v = 0; v < m.n_vertices(); ++v)
    for (int d = 0; d < 3; ++d)
      worst = std::max(worst, std::abs(st["rest_positions"][v][d].get<double>() - m.rest()(d, v)));
  CHECK(worst == 0.0);
}

TEST_CASE("bad 3D output values stop the scene with one line naming the JSON pointer") {
  const std::string f = "s.json: ";
  CHECK(error_of({{"camera", {{"projection", "fisheye"}}}}) ==
        f + "/outputs/camera/projection: must be one of: ortho, persp (got \"fisheye\")");
  CHECK(error_of({{"camera", {{"elevation", 95}}}}) ==
        f + "/outputs/camera/elevation: must be >= -90 and <= 90 deg (got 95)");
  CHECK(error_of({{"view", {{"section", {{"normal", {0, 0, 0}}}}}}}) ==
        f + "/outputs/view/section/normal: must not be zero (any length > 0)");
  CHECK(error_of({{"view", {{"look", "x-ray"}}}}) ==
        f + "/outputs/view/look: must be one of: auto, surface, see-through, section (got "
            "\"x-ray\")");
  CHECK(error_of({{"figure1", {{"times", {0.1}}}}}) ==
        f + "/outputs/figure1/times: must list two or more moments (got 1)");
  CHECK(error_of({{"figure1", {{"times", {0.1, 5}}}}}) ==
        f + "/outputs/figure1/times/1: must be <= the scene's duration 0.2 s (got 5)");
  CHECK(error_of({{"figures", {{{"times", 0.1}, {"window", {0, 0, 1, 1}}}}}}) ==
        f + "/outputs/figures/0/window: a window is for 2D scenes; in 3D set the camera "
            "(distance zooms)");
  CHECK(error_of({{"vtk", {{"every", 0}}}}) ==
        f + "/outputs/vtk/every: must be >= 1 and <= 1e+09 (got 0)");
  CHECK(error_of({{"view", {{"look", "section"}}}}, 2) ==
        f + "/outputs/view/look: section needs a 3D scene (this one is 2D)");
  CHECK(error_of({{"camera", {{"azimuth", 10}}}, {"vtk", {{"every", 5}}}}).empty());
}

TEST_CASE("actspline figure draws 3D scenes: --view turns the camera, bad views are refused") {
  const fs::path dir = temp_dir() / "cli";
  fs::create_directories(dir);
  const fs::path scene = dir / "cyl.json";
  {
    std::ofstream out(scene);
    out << cylinder(app::json::object()).dump(1);
  }
  const std::string base =
      std::string(ACTSPLINE_BINARY) + " figure " + scene.string() + " --time 0.02 --stage d";
  auto run = [&](const std::string& args, const std::string& sub) {
    return std::system(
        (base + " " + args + " --out " + (dir / sub).string() + " >/dev/null 2>&1").c_str());
  };
  REQUIRE(run("--size 500x0 --view 0,0", "front") == 0);
  REQUIRE(run("--size 500x0 --view 90,0,persp", "end") == 0);
  REQUIRE(run("--size 500x0 --section 0.5,0,0,0,0,1", "cut") == 0);
  const Image front((dir / "front/cyl-d-t0.020s.png").string()),
      end((dir / "end/cyl-d-t0.020s.png").string());
  REQUIRE(front.ok());
  REQUIRE(end.ok());
  CHECK(front.width() == 500);
  // From the front the cylinder is a long bar (wider than high); seen along its axis a disc.
  CHECK(front.height() < end.height());
  CHECK(fs::exists(dir / "cut/cyl-d-t0.020s.png"));
  CHECK(run("--view 0", "bad") != 0);
  CHECK(run("--view 0,95", "bad") != 0);
  CHECK(run("--view 0,0,fisheye", "bad") != 0);
  CHECK(run("--look x-ray", "bad") != 0);
  CHECK(run("--section 0,0,0,0,0,0", "bad") != 0);
}

TEST_CASE("Figure 1 of a 2D run: the moments side by side in one image") {
  const std::string bar =
      std::string(ACTSPLINE_SOURCE_DIR) + "/lessons/01-contracting-bar/bar.json";
  app::json j = app::read_json(bar);
  j["outputs"] = {{"figure1", {{"times", {0.0, 0.1, 0.2}}, {"size", {900, 0}}}}};
  app::resolve(j, bar);
  const app::LoadedScene<2> scene = app::build_scene<2>(j, bar);
  app::RunOptions o;
  o.out_dir = (temp_dir() / "fig1_2d").string(), o.steps = 200;
  const app::json r = app::run<2>(scene, bar, o);
  const Image im((temp_dir() / "fig1_2d/figure1.png").string());
  REQUIRE(im.ok());
  CHECK(im.width() == 900);
  CHECK(r["rendering"]["figure1"]["moments"].size() == 3);
  // The bar is wide: three panels one under the other, each with ink.
  const int top = 48, ph = (im.height() - top) / 3;
  CHECK(ph > 100);
  for (int k = 0; k < 3; ++k) {
    long ink = 0;
    for (int y = top + k * ph; y < top + (k + 1) * ph; y += 2)
      for (int x = 0; x < im.width(); x += 2) ink += !near(im.at(x, y), 0xFFFFFF, 10);
    CHECK(ink > 500);
  }
}
