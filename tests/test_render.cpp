// Stage figures (render/): the images have the size asked for, show what each stage should show
// where it should show it, are deterministic, and drawing them never changes the simulation.
#include "app/figure.hpp"
#include "app/run.hpp"
#include "app/scene_io.hpp"
#include "render/stages.hpp"

#include "tests/png_image.hpp"

#include <doctest/doctest.h>

#include <cairo.h>

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <unistd.h>

using namespace actspline;
namespace fs = std::filesystem;

namespace {

fs::path temp_dir() {
  static const fs::path dir = [] {
    fs::path d =
        fs::temp_directory_path() / ("actspline_test_render_" + std::to_string(::getpid()));
    fs::create_directories(d);
    return d;
  }();
  return dir;
}

const std::string kBar = std::string(ACTSPLINE_SOURCE_DIR) + "/lessons/01-contracting-bar/bar.json";

// Lesson 01 (a free bar, 40 x 4, spline on the centreline, alpha 1 -> 0.9 over 0.2 s) after
// round(t / dt) steps, with its scene.
struct Run {
  app::json j;
  Scene<2> scene;
  Simulation<2> sim;
  explicit Run(double t) : j(load()), scene(app::build_scene<2>(j, kBar)), sim(make()) {
    const long n = std::lround(t / scene.spec.dt);
    for (long i = 0; i < n; ++i) sim.step();
  }
  static app::json load() {
    app::json j = app::read_json(kBar);
    app::resolve(j, kBar);
    return j;
  }
  Simulation<2> make() { return app::make_simulation(scene, kBar); }
  Snapshot<2> snap() const { return snapshot(sim, "bar"); }
};

using test::Image;
using test::near;

// True if some pixel within `r` pixels of (x, y) is within `tol` of colour c.
bool colour_near(const Image& im, double x, double y, int r, unsigned c, int tol) {
  for (int dy = -r; dy <= r; ++dy)
    for (int dx = -r; dx <= r; ++dx) {
      const int px = int(std::lround(x)) + dx, py = int(std::lround(y)) + dy;
      if (px >= 0 && py >= 0 && px < im.width() && py < im.height() && near(im.at(px, py), c, tol))
        return true;
    }
  return false;
}

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string out(const std::string& name) {
  return (temp_dir() / name).string();
}

} // namespace

TEST_CASE("figures have the requested size, and an automatic height follows the body") {
  const Run run(0.05);
  const auto s = run.snap();
  for (auto stage : {render::Stage::Binding, render::Stage::All}) {
    render::FigureOptions opt;
    opt.width = 640, opt.height = 360;
    const std::string p = out(std::string("size_") + render::stage_letter(stage) + ".png");
    render::render_figure(s, stage, opt, p);
    const Image im(p);
    REQUIRE(im.ok());
    CHECK(im.width() == 640);
    CHECK(im.height() == 360);
  }
  render::FigureOptions opt;
  opt.width = 1000; // height 0: from the body's 10:1 shape, plus title and legend bands
  const auto [w, h] = render::figure_size(s, render::Stage::Update, opt);
  CHECK(w == 1000);
  CHECK(h > 150);
  CHECK(h < 500);
  render::render_figure(s, render::Stage::Update, opt, out("auto.png"));
  const Image im(out("auto.png"));
  CHECK(im.width() == w);
  CHECK(im.height() == h);
}

TEST_CASE("stage b: an arrow-coloured mark at every spline point") {
  const Run run(0.1); // mid-contraction: forces from ~1e-12 N (the centre) to 13.5 N (the ends)
  const auto s = run.snap();
  render::FigureOptions opt;
  opt.width = 1400;
  const std::string p = out("forces.png");
  render::render_figure(s, render::Stage::Forces, opt, p);
  const Image im(p);
  REQUIRE(im.ok());
  const render::View v = render::stage_view(s, render::Stage::Forces, opt);
  const auto& sp = s.splines.at(0);
  REQUIRE(sp.p.cols() == 41);
  int found = 0;
  for (Eigen::Index i = 0; i < sp.p.cols(); ++i) {
    const bool ok =
        colour_near(im, v.px(sp.p(0, i)), v.py(sp.p(1, i)), 4, render::kArrowColour, 24);
    if (!ok) MESSAGE("no arrow colour near spline point " << i);
    found += ok;
  }
  CHECK(found == sp.p.cols());
  // ... and nowhere far from the spline: the mesh corners carry no arrow colour.
  CHECK_FALSE(colour_near(im, v.px(0.01), v.py(0.09), 3, render::kArrowColour, 24));
  CHECK_FALSE(colour_near(im, v.px(0.5), v.py(0.01), 3, render::kArrowColour, 24));
}

TEST_CASE("stage b as SVG: one arrow path per spline point") {
  const Run run(0.1);
  const auto s = run.snap();
  render::FigureOptions opt;
  opt.format = render::Format::Svg;
  const std::string p = out("forces.svg");
  render::render_figure(s, render::Stage::Forces, opt, p);
  const std::string svg = slurp(p);
  REQUIRE(svg.find("<svg") != std::string::npos);
  // Every arrow (or dot, for a force below the scale's f0) is one filled path in the arrow colour;
  // nothing else uses that colour (the scale bar's arrow is dark grey).
  const std::string fill = "fill:rgb(0%,61.960784%,45.098039%)";
  int arrows = 0;
  for (size_t at = svg.find("<path"); at != std::string::npos; at = svg.find("<path", at + 1)) {
    const size_t end = svg.find('>', at);
    if (svg.substr(at, end - at).find(fill) != std::string::npos) ++arrows;
  }
  CHECK(arrows == int(s.splines.at(0).p.cols()));
}

TEST_CASE("stage d: after contraction the ghost shows at the ends, not in the middle") {
  render::FigureOptions opt;
  opt.width = 1400;
  opt.energy = false;
  const unsigned ghost = render::kGhostColour;
  // The free bar contracts symmetrically about its centre: at t = 1 s the ends have moved inwards
  // by ~0.026 m each (whole-spline strain ~ -0.053), the middle has not moved.
  const Run contracted(1.0), rest(0.0);
  for (const Run* r : {&rest, &contracted}) {
    const auto s = r->snap();
    const std::string p = out(r == &rest ? "update0.png" : "update1.png");
    render::render_figure(s, render::Stage::Update, opt, p);
    const Image im(p);
    REQUIRE(im.ok());
    const render::View v = render::stage_view(s, render::Stage::Update, opt);
    const double y = 0.0375; // between the centreline spline and a row of mesh edges
    const bool left = near(im.at(int(v.px(0.008)), int(v.py(y))), ghost, 6);
    const bool right = near(im.at(int(v.px(0.992)), int(v.py(y))), ghost, 6);
    const bool middle = near(im.at(int(v.px(0.5125)), int(v.py(y))), ghost, 6);
    CHECK_FALSE(middle);
    if (r == &rest) {
      CHECK_FALSE(left); // at rest the body covers its ghost
      CHECK_FALSE(right);
    } else {
      CHECK(left);
      CHECK(right);
    }
  }
}

TEST_CASE("the same snapshot gives the same file, in every format") {
  const Run run(0.1);
  const auto s = run.snap();
  for (auto f : {render::Format::Png, render::Format::Svg, render::Format::Pdf}) {
    render::FigureOptions opt;
    opt.format = f;
    opt.width = 700;
    const std::string a = out(std::string("det_a") + render::extension(f));
    const std::string b = out(std::string("det_b") + render::extension(f));
    render::render_figure(s, render::Stage::All, opt, a);
    render::render_figure(s, render::Stage::All, opt, b);
    // Cairo numbers SVG surfaces with a process-wide counter (<g id="surface234">): a second
    // figure in the same process differs only there; separate runs of the command are identical.
    const std::regex surface_id("surface[0-9]+");
    const std::string ta = std::regex_replace(slurp(a), surface_id, "surface"),
                      tb = std::regex_replace(slurp(b), surface_id, "surface");
    CHECK(ta.size() > 1000);
    CHECK(ta == tb);
  }
}

TEST_CASE("drawing figures between steps leaves the run bit for bit unchanged") {
  Run plain(0.0), drawn(0.0);
  render::FigureOptions opt;
  opt.width = 400;
  for (int i = 0; i < 150; ++i) {
    plain.sim.step();
    drawn.sim.step();
    if (i % 50 == 0)
      render::render_figure(drawn.snap(), render::Stage::All, opt, out("between.png"));
  }
  CHECK(plain.sim.x() == drawn.sim.x());
  CHECK(plain.sim.v() == drawn.sim.v());
  CHECK(plain.sim.time() == drawn.sim.time());
  CHECK(app::metrics(plain.sim).dump() == app::metrics(drawn.sim).dump());
  CHECK(app::state(plain.sim).dump() == app::state(drawn.sim).dump());
}

TEST_CASE("the snapshot holds the forces of the current state: F_act = W^T f sums to zero") {
  const Run run(0.1);
  const auto s = run.snap();
  const auto& sp = s.splines.at(0);
  CHECK(sp.f.colwise().norm().maxCoeff() > 1.0);
  CHECK(s.F_act.rowwise().sum().norm() < 1e-9 * s.F_act.cwiseAbs().sum());
  CHECK(sp.control.size() == 2); // the lesson's body spline: two control points
  CHECK((sp.p0.col(0) - s.X0.col(0)).norm() > 0);
}

TEST_CASE("actspline figure: writes the stage files, rejects bad options") {
  const std::string dir = out("cli");
  const std::string base = std::string(ACTSPLINE_BINARY) + " figure " + kBar + " --time 0.02";
  CHECK(std::system((base + " --stage all --size 800x0 --out " + dir + " >/dev/null").c_str()) ==
        0);
  const Image im(dir + "/bar-fig2-t0.020s.png"); // named by stage and time
  REQUIRE(im.ok());
  CHECK(im.width() == 800);
  CHECK(std::system((base + " --stage c --format svg --out " + dir + " >/dev/null").c_str()) == 0);
  CHECK(fs::exists(dir + "/bar-c-t0.020s.svg"));
  // A time past the scene's end is refused, as run refuses such a figure time.
  CHECK(std::system((std::string(ACTSPLINE_BINARY) + " figure " + kBar + " --time 5 --out " + dir +
                     " 2>/dev/null")
                        .c_str()) == 2 << 8);
  CHECK(std::system((base + " --stage e --out " + dir + " 2>/dev/null").c_str()) != 0);
  CHECK(std::system((base + " --size 10x10 --out " + dir + " 2>/dev/null").c_str()) != 0);
}

TEST_CASE("text stays at 11 px or more in every 2D layout at its default size") {
  // The four panels of a 1200 px figure in a 2 x 2 grid are 600 px wide; lines and marks scale
  // with the panel, text does not go below 11 px (issue 14: 7 px captions were unreadable).
  const Run run(0.05);
  const auto s = run.snap();
  render::smallest_text_drawn(); // start counting
  struct Case {
    render::Stage stage;
    int width;
    const char* what;
  };
  for (const Case& c : {Case{render::Stage::All, 1200, "four panels, one column (the bar is wide)"},
                        Case{render::Stage::Binding, 1200, "stage a"},
                        Case{render::Stage::Update, 800, "a frame (outputs/frames default)"},
                        Case{render::Stage::Forces, 600, "stage b, a 600 px panel"}}) {
    CAPTURE(c.what);
    render::FigureOptions opt;
    opt.width = c.width;
    render::render_figure(s, c.stage, opt, out("text.png"));
    CHECK(render::smallest_text_drawn() >= 11.0);
  }
  // A square window makes the four-panel figure a 2 x 2 grid of 600 px panels.
  render::FigureOptions grid;
  grid.width = 1200;
  grid.world = {-0.1, -0.5, 1.1, 0.7};
  render::render_figure(s, render::Stage::All, grid, out("text_grid.png"));
  CHECK(render::smallest_text_drawn() >= 11.0);
  std::vector<Snapshot<2>> moments = {s, s};
  render::FigureOptions tl;
  tl.width = 1200;
  render::render_timelapse(moments, render::Stage::Update, tl, out("text_timelapse.png"));
  CHECK(render::smallest_text_drawn() >= 11.0);
}

TEST_CASE("a time-lapse leaves out moments drawn on top of one it shows, never the first or last") {
  const Run early(0.0), mid(0.1), late(2.0);
  const auto a = early.snap(), b = mid.snap(), c = late.snap();
  render::FigureOptions opt;
  opt.width = 1200;
  // The bar's ends move in by millimetres by t = 0.1 s, many pixels at this scale; a repeated
  // moment moves 0 px.
  CHECK(render::distinct_moments({a, b, c}, opt) == std::vector<int>{0, 1, 2});
  CHECK(render::distinct_moments({a, a, b, b, b, c}, opt) == std::vector<int>{0, 2, 5});
  // Every moment the same: the first and the last are kept (where it starts and ends).
  CHECK(render::distinct_moments({a, a, a}, opt) == std::vector<int>{0, 2});
  CHECK(render::distinct_moments({a}, opt) == std::vector<int>{0});
  // Two moments 1 px apart are one; a smaller figure merges more.
  Snapshot<2> nudged = c;
  nudged.x.array() += 1e-5; // 0.01 mm: far below a pixel
  CHECK(render::distinct_moments({a, c, nudged}, opt) == std::vector<int>{0, 2});
}

TEST_CASE("frames of one animation share one legend band, and so one view") {
  // A legend whose text wraps to more lines makes a taller band: here a spline renamed with a
  // long name (stage a's caption names it). With min_band set to the taller one, as
  // outputs/frames does, both frames map the world to the same pixels.
  const Run run(0.1);
  const auto a = run.snap();
  auto b = a;
  std::string name;
  for (int k = 0; k < 40; ++k) name += "centre ";
  b.splines[0].name = name;
  render::FigureOptions opt;
  opt.width = 800;
  opt.world = {-0.05, -0.1, 1.05, 0.2};
  const double band_a = render::legend_band(a, render::Stage::Binding, opt),
               band_b = render::legend_band(b, render::Stage::Binding, opt);
  MESSAGE("legend bands: ", band_a, " px and ", band_b, " px");
  REQUIRE(band_b > band_a); // the premise: without a shared band the views would differ
  CHECK(render::stage_view(a, render::Stage::Binding, opt).scale !=
        render::stage_view(b, render::Stage::Binding, opt).scale);
  opt.min_band = band_b;
  opt.height = render::figure_size(a, render::Stage::Binding, opt).second;
  const render::View va = render::stage_view(a, render::Stage::Binding, opt),
                     vb = render::stage_view(b, render::Stage::Binding, opt);
  CHECK(va.scale == vb.scale);
  CHECK(va.ox == vb.ox);
  CHECK(va.oy == vb.oy);
}
