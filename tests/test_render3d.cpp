// 3D figures (render/camera, render/mesh3d, render/stages3d): the camera projects where its
// angles say, the painter puts near faces over far ones, culling keeps the faces that look at
// the eye, a section cuts the tets it should with the area it should, and the figures show
// what each stage should show where it should, deterministically, without changing the run.
#include "app/run.hpp"
#include "app/scene_io.hpp"
#include "render/canvas.hpp"
#include "render/mesh3d.hpp"
#include "render/stages3d.hpp"
#include "render/style.hpp"
#include "src3d/generators.hpp"

#include "tests/png_image.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <set>
#include <sstream>
#include <unistd.h>

using namespace actspline;
using render::Vec3;
namespace fs = std::filesystem;

namespace {

struct TempDir {
  fs::path path;
  TempDir() {
    path = fs::temp_directory_path() / ("actspline_test_render3d_" + std::to_string(::getpid()));
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~TempDir() { // ACTSPLINE_KEEP_TEST_OUTPUT=1 keeps the figures to look at
    std::error_code ec;
    if (!std::getenv("ACTSPLINE_KEEP_TEST_OUTPUT")) fs::remove_all(path, ec);
  }
};

std::string out(const std::string& name) {
  static const TempDir dir;
  return (dir.path / name).string();
}

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

using test::Image;
using test::near;

// A small version of the paper's cylinder (1 m, radius 5 cm, 10 slices of 2 x 2 cells: 240
// tets) with one spline on its axis at alpha = 0.8 from the start.
app::json cylinder_scene() {
  return app::json::parse(R"({
    "dimension": 3,
    "mesh": { "type": "cylinder", "length": 1.0, "radius": 0.05, "n_along": 10, "n_radial": 2 },
    "material": { "youngs": 1e5, "poisson": 0.3, "density": 1000, "rayleigh_stiffness": 0.01 },
    "splines": [ { "name": "axis", "body": { "offset": [0, 0], "from": 0, "to": 1, "count": 2 },
                   "segments": 20, "kappa": 1000,
                   "transfer": { "scheme": "consistent", "radius": 2, "radius_unit": "edges" },
                   "activation": { "type": "constant", "alpha": 0.8 } } ],
    "integrator": { "type": "implicit-euler", "dt": 0.002 },
    "duration": 1.0,
    "outputs": {}
  })");
}

struct Run3 {
  app::json j;
  app::LoadedScene<3> scene;
  Simulation<3> sim;
  explicit Run3(long steps, app::json jj = cylinder_scene())
      : j(resolved(std::move(jj))), scene(app::build_scene<3>(j, "cylinder.json")),
        sim(app::make_simulation(scene, "cylinder.json")) {
    for (long i = 0; i < steps; ++i) sim.step();
  }
  static app::json resolved(app::json j) {
    app::resolve(j, "cylinder.json");
    return j;
  }
  Snapshot<3> snap() const { return snapshot(sim, "cylinder"); }
};

// One long-running contraction shared by the figure tests (150 steps = 0.3 s).
const Run3& contracted() {
  static const Run3 r(150);
  return r;
}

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

unsigned to_hex(render::Rgb c) {
  return (unsigned(std::lround(c.r * 255)) << 16) | (unsigned(std::lround(c.g * 255)) << 8) |
         unsigned(std::lround(c.b * 255));
}

std::shared_ptr<const Mesh<3>> box_mesh(double lx, double ly, double lz, int nx, int ny, int nz) {
  const auto m = src3d::box(lx, ly, lz, nx, ny, nz);
  return std::make_shared<const Mesh<3>>(m.X, m.T);
}

double polygon_area(const render::CutPolygon& c) {
  Vec3 a = Vec3::Zero();
  for (int k = 1; k + 1 < c.n; ++k) a += (c.p[k] - c.p[0]).cross(c.p[k + 1] - c.p[0]);
  return 0.5 * a.norm();
}

} // namespace

TEST_CASE("camera: points project where the azimuth, elevation and up axis say") {
  auto proj = [](double az, double el, char up) {
    render::Camera c;
    c.azimuth = az, c.elevation = el, c.up = up;
    return render::orient(c); // target at the origin, 1 px per metre, no offset
  };
  SUBCASE("azimuth 0, elevation 0, y up: x to the right, y up, +z towards the eye") {
    const auto p = proj(0, 0, 'y');
    CHECK(p.project(Vec3(1, 0, 0)).x() == doctest::Approx(1));
    CHECK(p.project(Vec3(0, 1, 0)).y() == doctest::Approx(-1));          // device y runs down
    CHECK(p.project(Vec3(0, 0, 1)).z() < p.project(Vec3(0, 0, -1)).z()); // nearer: less deep
    CHECK(p.project(Vec3(0, 0, 1)).x() == doctest::Approx(0).epsilon(1e-12));
  }
  SUBCASE("azimuth 90 looks from +x: -z is to the right") {
    const auto p = proj(90, 0, 'y');
    CHECK(p.project(Vec3(0, 0, -1)).x() == doctest::Approx(1));
    CHECK(p.project(Vec3(1, 0, 0)).z() < p.project(Vec3(-1, 0, 0)).z());
  }
  SUBCASE("elevation 90 looks straight down: the image is the x-z plane, -z up") {
    const auto p = proj(0, 90, 'y');
    CHECK(p.project(Vec3(1, 0, 0)).x() == doctest::Approx(1));
    CHECK(p.project(Vec3(0, 0, -1)).y() == doctest::Approx(-1));
    CHECK(p.project(Vec3(0, 1, 0)).z() < p.project(Vec3(0, -1, 0)).z());
  }
  SUBCASE("z up, azimuth 0: seen from -y, z is up and x to the right") {
    const auto p = proj(0, 0, 'z');
    CHECK(p.project(Vec3(1, 0, 0)).x() == doctest::Approx(1));
    CHECK(p.project(Vec3(0, 0, 1)).y() == doctest::Approx(-1));
    CHECK(p.project(Vec3(0, -1, 0)).z() < p.project(Vec3(0, 1, 0)).z());
  }
  SUBCASE("the camera's axes are orthonormal and right-handed at any angle") {
    for (double az : {-170.0, -30.0, 0.0, 45.0, 200.0})
      for (double el : {-90.0, -20.0, 0.0, 35.0, 90.0})
        for (char up : {'y', 'z'}) {
          const auto p = proj(az, el, up);
          CHECK(p.right.norm() == doctest::Approx(1));
          CHECK(p.up.norm() == doctest::Approx(1));
          CHECK(p.toward.norm() == doctest::Approx(1));
          CHECK(std::abs(p.right.dot(p.up)) < 1e-12);
          CHECK((p.right.cross(p.up) - p.toward).norm() < 1e-12);
        }
  }
}

TEST_CASE(
    "camera: perspective enlarges what is nearer by dist / depth, and fitting fills the rect") {
  render::Camera c;
  c.azimuth = 0, c.elevation = 0, c.projection = render::Projection::Persp, c.distance = 2.0;
  render::Fit box;
  box.box.add(Vec3(-0.5, -0.5, -0.5)), box.box.add(Vec3(0.5, 0.5, 0.5));
  const auto p = render::fit_camera(c, box, 0, 0, 400, 400, 0);
  const double cx = p.project(box.box.centre()).x();
  const double at_target = p.project(Vec3(0.1, 0, 0)).x() - cx;
  const double nearer = p.project(Vec3(0.1, 0, 1.0)).x() - cx; // depth 1 instead of 2
  CHECK(at_target > 0);
  CHECK(nearer == doctest::Approx(2 * at_target));
  // Orthographic projection does not: depth leaves x alone.
  c.projection = render::Projection::Ortho;
  const auto o = render::fit_camera(c, box, 0, 0, 400, 400, 0);
  CHECK(o.project(Vec3(0.1, 0, 1.0)).x() == doctest::Approx(o.project(Vec3(0.1, 0, -1)).x()));

  // Auto-fit (distance 0): every corner of the box inside the rect less its margin, and the
  // box touches the margin on at least one side.
  for (auto proj : {render::Projection::Ortho, render::Projection::Persp}) {
    render::Camera a;
    a.azimuth = 37, a.elevation = 21, a.projection = proj;
    render::Fit b; // the box alone: its corners fit
    b.box.add(Vec3(0, -0.05, -0.05)), b.box.add(Vec3(1, 0.05, 0.05));
    const double X = 10, Y = 20, W = 600, H = 300, m = 15;
    const auto f = render::fit_camera(a, b, X, Y, W, H, m);
    double x0 = 1e9, y0 = 1e9, x1 = -1e9, y1 = -1e9;
    for (int k = 0; k < 8; ++k) {
      const Vec3 q = f.project(Vec3(k & 1 ? 1 : 0, k & 2 ? 0.05 : -0.05, k & 4 ? 0.05 : -0.05));
      x0 = std::min(x0, q.x()), x1 = std::max(x1, q.x());
      y0 = std::min(y0, q.y()), y1 = std::max(y1, q.y());
    }
    CHECK(x0 >= X + m - 1e-6);
    CHECK(x1 <= X + W - m + 1e-6);
    CHECK(y0 >= Y + m - 1e-6);
    CHECK(y1 <= Y + H - m + 1e-6);
    const bool tight = std::abs(x0 - (X + m)) < 1e-6 || std::abs(y0 - (Y + m)) < 1e-6;
    CHECK(tight);
    // With points (here: the axis' two ends) those fill the rect, the corners may stick out.
    b.points = {Vec3(0, 0, 0), Vec3(1, 0, 0)};
    const auto g = render::fit_camera(a, b, X, Y, W, H, m);
    const Vec3 e0 = g.project(b.points[0]), e1 = g.project(b.points[1]);
    CHECK(std::min(e0.x(), e1.x()) == doctest::Approx(X + m));
    CHECK(std::max(e0.x(), e1.x()) == doctest::Approx(X + W - m));
  }
}

TEST_CASE("painter: a near triangle is drawn over a far one, whatever the list order") {
  for (bool near_first : {true, false}) {
    render::Face far, close;
    far.xy = {10, 10, 90, 10, 50, 90}; // the same place, different depths
    close.xy = {10, 10, 90, 10, 50, 90};
    far.depth = 5, far.colour = render::hex(0x0000FF);
    close.depth = 1, close.colour = render::hex(0xFF0000);
    const std::vector<render::Face> faces =
        near_first ? std::vector<render::Face>{close, far} : std::vector<render::Face>{far, close};
    const std::string p = out(near_first ? "painter_a.png" : "painter_b.png");
    render::Canvas c(render::Format::Png, 100, 100, p);
    c.rect(0, 0, 100, 100);
    c.fill(render::hex(0xFFFFFF), 1.0);
    render::paint_faces(c, faces, false, 1.0);
    c.finish();
    const Image im(p);
    REQUIRE(im.ok());
    CHECK(near(im.at(50, 40), 0xFF0000, 2));
    CHECK(near(im.at(5, 95), 0xFFFFFF, 2)); // outside both
  }
}

TEST_CASE("culling: a cube seen from a corner shows three faces, the far three are culled") {
  const auto cube = box_mesh(1, 1, 1, 1, 1, 1);
  REQUIRE(cube->boundary_facets().size() == 12); // six faces, two triangles each
  const auto S = render::make_surface(cube->boundary_facets(), cube->elements());
  for (int sign : {1, -1}) {
    render::Camera cam;
    // Seen along the diagonal (1, 1, 1) (or its opposite): azimuth 45, elevation 35.26.
    cam.azimuth = sign > 0 ? 45 : -135, cam.elevation = sign * 35.264;
    const auto P = render::orient(cam);
    REQUIRE((P.toward - sign * Vec3(1, 1, 1).normalized()).norm() < 1e-4);
    const auto V = render::view_surface(S, cube->rest(), P);
    std::set<std::string> faces;
    int front = 0;
    for (size_t f = 0; f < S.tri.size(); ++f) {
      if (!V.front[f]) continue;
      ++front;
      const Vec3 n = V.normal[f];
      CHECK(n.dot(P.toward) > 0);
      for (int axis = 0; axis < 3; ++axis)
        if (std::abs(n[axis]) > 0.99)
          faces.insert(std::string(n[axis] > 0 ? "+" : "-") + "xyz"[axis]);
    }
    CHECK(front == 6);
    CHECK(faces == (sign > 0 ? std::set<std::string>{"+x", "+y", "+z"}
                             : std::set<std::string>{"-x", "-y", "-z"}));
    // Its outline is a hexagon: six silhouette edges; the three edges between visible faces
    // meet at 90 degrees and are feature edges.
    const auto K = render::classify_edges(S, V, 40);
    int sil = 0, feat = 0;
    for (auto k : K)
      sil += k == render::EdgeKind::Silhouette, feat += k == render::EdgeKind::Feature;
    CHECK(sil == 6);
    CHECK(feat == 6); // three between the visible faces, three between the hidden ones
  }
}

TEST_CASE(
    "surface topology: each facet's element holds it, and a closed surface has V - E + F = 2") {
  const auto m = box_mesh(1, 0.2, 0.1, 6, 2, 1);
  const auto S = render::make_surface(m->boundary_facets(), m->elements());
  std::set<int> verts;
  for (size_t f = 0; f < S.tri.size(); ++f) {
    const int e = S.element[f];
    REQUIRE(e >= 0);
    for (int v : S.tri[f]) {
      verts.insert(v);
      bool in = false;
      for (int k = 0; k < 4; ++k) in = in || m->elements()(k, e) == v;
      CHECK(in);
    }
  }
  for (const auto& ef : S.edge_faces) CHECK(ef[1] >= 0); // no border on a closed surface
  CHECK(int(verts.size()) - int(S.edges.size()) + int(S.tri.size()) == 2);
}

TEST_CASE("section: a plane through a box cuts the tets it crosses, with the box's section area") {
  const double lx = 1, ly = 0.2, lz = 0.1;
  const auto m = box_mesh(lx, ly, lz, 4, 2, 1);
  const auto& X = m->rest();
  const auto& T = m->elements();
  SUBCASE("x = 0.3 cuts exactly the 12 tets of the second column of cubes") {
    const auto cuts = render::section(X, T, Vec3(0.3, 0, 0), Vec3(1, 0, 0));
    std::set<int> cut;
    double area = 0;
    for (const auto& c : cuts) {
      cut.insert(c.element);
      area += polygon_area(c);
      for (int k = 0; k < c.n; ++k) CHECK(c.p[k].x() == doctest::Approx(0.3));
    }
    std::set<int> expected; // the tets whose corners all lie in the column 0.25 <= x <= 0.5
    for (Eigen::Index e = 0; e < T.cols(); ++e) {
      bool in = true;
      for (int k = 0; k < 4; ++k)
        in = in && X(0, T(k, e)) >= 0.25 - 1e-12 && X(0, T(k, e)) <= 0.5 + 1e-12;
      if (in) expected.insert(int(e));
    }
    CHECK(expected.size() == 12);
    CHECK(cut == expected);
    CHECK(area == doctest::Approx(ly * lz));
  }
  SUBCASE("an oblique plane: the cut's area is the box's section, lz times the chord") {
    const auto cuts = render::section(X, T, Vec3(0.5, 0, 0), Vec3(1, 1, 0));
    double area = 0;
    for (const auto& c : cuts) area += polygon_area(c);
    CHECK(area == doctest::Approx(lz * ly * std::sqrt(2.0))); // x + y = 0.5 over |y| <= ly / 2
  }
  SUBCASE("clipping keeps the part of a triangle behind the plane") {
    std::array<Vec3, 4> q;
    const int n = render::clip_triangle(Vec3(0, 0, 0), Vec3(2, 0, 0), Vec3(0, 2, 0), Vec3(1, 0, 0),
                                        Vec3(1, 0, 0), q);
    REQUIRE(n == 4); // the quad x <= 1 of the triangle
    Eigen::Vector3d a = Vec3::Zero();
    for (int k = 1; k + 1 < n; ++k) a += (q[k] - q[0]).cross(q[k + 1] - q[0]);
    CHECK(0.5 * a.norm() == doctest::Approx(2.0 - 0.5));
    CHECK(render::clip_triangle(Vec3(2, 0, 0), Vec3(3, 0, 0), Vec3(2, 1, 0), Vec3(1, 0, 0),
                                Vec3(1, 0, 0), q) == 0);
  }
}

TEST_CASE(
    "3D figures: every stage is drawn (not blank), and the same snapshot gives the same file") {
  const auto s = contracted().snap();
  const std::regex surface_id("surface[0-9]+");
  for (auto f : {render::Format::Png, render::Format::Svg, render::Format::Pdf}) {
    render::FigureOptions opt;
    opt.format = f;
    opt.width = 700;
    const std::string a = out(std::string("det_a") + render::extension(f));
    const std::string b = out(std::string("det_b") + render::extension(f));
    render::render_figure(s, render::Stage::All, opt, a);
    render::render_figure(s, render::Stage::All, opt, b);
    const std::string ta = std::regex_replace(slurp(a), surface_id, "surface"),
                      tb = std::regex_replace(slurp(b), surface_id, "surface");
    CHECK(ta.size() > 5000);
    CHECK(ta == tb);
  }
  // Every panel of the PNG carries ink: a figure of white panels would pass the comparison.
  render::FigureOptions opt;
  opt.width = 700;
  const auto [W, H] = render::figure_size(s, render::Stage::All, opt);
  render::render_figure(s, render::Stage::All, opt, out("ink.png"));
  const Image im(out("ink.png"));
  REQUIRE(im.ok());
  CHECK(im.width() == W);
  CHECK(im.height() == H);
  for (int k = 0; k < 4; ++k) { // the cylinder is long: four panels one under the other
    long ink = 0;
    const int y0 = int(H * (0.05 + 0.95 * k / 4.0)), y1 = int(H * (0.05 + 0.95 * (k + 1) / 4.0));
    for (int y = y0; y < y1; y += 2)
      for (int x = 0; x < W; x += 2) ink += !near(im.at(x, y), 0xFFFFFF, 10);
    CHECK(ink > (y1 - y0) * W / 4 / 50); // more than 2% of the panel
  }
}

TEST_CASE("3D: drawing figures between steps leaves the run bit for bit unchanged") {
  Run3 plain(0), drawn(0);
  render::FigureOptions opt;
  opt.width = 400;
  for (int i = 0; i < 30; ++i) {
    plain.sim.step();
    drawn.sim.step();
    if (i % 10 == 0) {
      render::render_figure(drawn.snap(), render::Stage::All, opt, out("between.png"));
      opt.look = render::Look::Section;
      render::render_figure(drawn.snap(), render::Stage::Update, opt, out("between_cut.png"));
      opt.look = render::Look::Auto;
    }
  }
  CHECK(plain.sim.x() == drawn.sim.x());
  CHECK(plain.sim.v() == drawn.sim.v());
  CHECK(plain.sim.time() == drawn.sim.time());
  CHECK(app::state(plain.sim).dump() == app::state(drawn.sim).dump());
}

TEST_CASE("3D stage b: an arrow-coloured mark at every spline point, none far from the spline") {
  const auto s = contracted().snap();
  render::FigureOptions opt;
  opt.width = 1000;
  render::render_figure(s, render::Stage::Forces, opt, out("forces3d.png"));
  const Image im(out("forces3d.png"));
  REQUIRE(im.ok());
  const auto P = render::stage_projector(s, render::Stage::Forces, opt);
  const auto& sp = s.splines.at(0);
  int found = 0;
  for (Eigen::Index i = 0; i < sp.p.cols(); ++i) {
    const Vec3 d = P.project(sp.p.col(i));
    const bool ok = colour_near(im, d.x(), d.y(), 4, render::kArrowColour, 24);
    if (!ok) MESSAGE("no arrow colour near spline point " << i);
    found += ok;
  }
  CHECK(found == sp.p.cols());
  // A point of the body's surface half-way along, far from the axis: no arrow there.
  const Vec3 d = P.project(Vec3(0.5, -0.05, 0.0));
  CHECK_FALSE(colour_near(im, d.x(), d.y(), 2, render::kArrowColour, 24));
}

TEST_CASE(
    "3D stage d: after contraction the ghost shows beyond the body's ends, not in the middle") {
  render::FigureOptions opt;
  opt.width = 1000;
  opt.energy = false;
  opt.camera.azimuth = 0, opt.camera.elevation = 0; // side view: x to the right, y up
  const Run3 rest(0);
  const auto& moved = contracted();
  for (const Run3* r : {&rest, &moved}) {
    const auto s = r->snap();
    const std::string p = out(r == &rest ? "ghost0.png" : "ghost1.png");
    render::render_figure(s, render::Stage::Update, opt, p);
    const Image im(p);
    REQUIRE(im.ok());
    const auto P = render::stage_projector(s, render::Stage::Update, opt);
    // Where the left end was and where it is now (the body contracts about its middle).
    const double x0 = s.X0.row(0).minCoeff(), x1 = s.x.row(0).minCoeff();
    const double x = r == &rest ? 0.01 : x0 + 0.5 * (x1 - x0);
    if (r == &moved) REQUIRE(x1 - x0 > 0.02); // the ends moved in by more than 2 cm
    auto ghost_at = [&](double wx) {
      const Vec3 d = P.project(Vec3(wx, 0.02, 0.05));
      return near(im.at(int(d.x()), int(d.y())), render::kGhostColour, 6);
    };
    CHECK_FALSE(ghost_at(0.5));
    CHECK(ghost_at(x) == (r == &moved));
  }
}

TEST_CASE("see-through: the spline inside shows through a 30% surface, not through an opaque one") {
  const auto s = contracted().snap();
  render::FigureOptions opt;
  opt.width = 1000;
  opt.energy = false;
  opt.look = render::Look::SeeThrough;
  // Slightly from above, so that the ridge of the octagonal cylinder nearest the eye (an edge
  // line) is not drawn over the axis.
  opt.camera.azimuth = 0, opt.camera.elevation = 12;
  const auto P = render::stage_projector(s, render::Stage::Update, opt);
  const Vec3 mid = P.project(s.splines.at(0).p.col(10)); // the middle spline point
  unsigned pix[2];
  for (int k = 0; k < 2; ++k) {
    opt.opacity = k == 0 ? 0.3 : 1.0;
    const std::string p = out(k == 0 ? "see30.png" : "see100.png");
    render::render_figure(s, render::Stage::Update, opt, p);
    const Image im(p);
    REQUIRE(im.ok());
    pix[k] = im.at(int(mid.x()), int(mid.y()));
  }
  // The spline is purple (alpha 0.8: contracting), the body light blue: through a 30% surface
  // the pixel is nearer the purple than the opaque body's pixel is, by far.
  const unsigned purple = to_hex(render::alpha_colour(0.8, 0.2));
  auto dist = [](unsigned a, unsigned c) {
    int d = 0;
    for (int sh = 0; sh <= 16; sh += 8)
      d += std::abs(int((a >> sh) & 0xFF) - int((c >> sh) & 0xFF));
    return d;
  };
  CHECK(dist(pix[0], purple) + 100 < dist(pix[1], purple));
  CHECK(dist(pix[0], purple) < dist(pix[0], pix[1]));
}

TEST_CASE(
    "section: the cut shows each tet's energy colour, and a spline crossing the plane is ringed") {
  const auto s = contracted().snap();
  render::FigureOptions opt;
  opt.width = 1000;
  opt.look = render::Look::Section;
  SUBCASE("the plane through the axis, seen square on: pixel colour = its cut tet's energy") {
    opt.camera.azimuth = 0, opt.camera.elevation = 0;
    opt.cut_point_set = true, opt.cut_point = Vec3(0.5, 0, 0), opt.cut_normal = Vec3(0, 0, 1);
    render::render_figure(s, render::Stage::Update, opt, out("cut_z.png"));
    const Image im(out("cut_z.png"));
    REQUIRE(im.ok());
    const auto P = render::stage_projector(s, render::Stage::Update, opt);
    const auto cuts = render::section(s.x, s.T, opt.cut_point, opt.cut_normal);
    REQUIRE(cuts.size() > 10);
    const double emax = s.energy_density.maxCoeff();
    // The plane runs through mesh vertices: the tets that only touch it have cuts of zero area
    // (on their edges, under the mesh lines). Look at the centres of the cuts that have room.
    double amax = 0;
    for (const auto& c : cuts) amax = std::max(amax, polygon_area(c));
    int checked = 0, matched = 0;
    for (const auto& c : cuts) {
      Vec3 centre = Vec3::Zero();
      for (int k = 0; k < c.n; ++k) centre += c.p[k] / c.n;
      if (polygon_area(c) < 0.3 * amax) continue;
      if (std::abs(centre.y()) < 0.015) continue; // keep clear of the spline drawn on the cut
      const Vec3 d = P.project(centre);
      ++checked;
      const unsigned want = to_hex(render::energy_colour(s.energy_density[c.element], emax));
      const bool ok = near(im.at(int(d.x()), int(d.y())), want, 4);
      if (!ok)
        MESSAGE("cut of element " << c.element << " at (" << centre.transpose() << "): pixel "
                                  << std::hex << im.at(int(d.x()), int(d.y())) << ", its colour "
                                  << want << std::dec << ", corners " << c.n);
      matched += ok;
    }
    CHECK(checked > 10);
    CHECK(matched == checked);
  }
  SUBCASE("a cross-section at mid-length, seen along the axis: a ring where the spline crosses") {
    opt.camera.azimuth = 90, opt.camera.elevation = 0;
    opt.cut_point_set = true, opt.cut_point = Vec3(0.5, 0, 0), opt.cut_normal = Vec3(1, 0, 0);
    render::render_figure(s, render::Stage::Update, opt, out("cut_x.png"));
    const Image im(out("cut_x.png"));
    REQUIRE(im.ok());
    const auto P = render::stage_projector(s, render::Stage::Update, opt);
    const Vec3 d = P.project(Vec3(0.5, 0, 0));
    CHECK(near(im.at(int(d.x()), int(d.y())), 0x111111, 12)); // the ring's centre dot
    const Vec3 e = P.project(Vec3(0.5, 0.03, 0.0));           // in the cut, off the axis
    CHECK_FALSE(near(im.at(int(e.x()), int(e.y())), 0x111111, 40));
  }
}

TEST_CASE("bones: drawn where the snapshot has them (surface and joint), absent otherwise") {
  auto s = contracted().snap();
  render::FigureOptions opt;
  opt.width = 1000;
  opt.camera.azimuth = 0, opt.camera.elevation = 0;
  const auto P = render::stage_projector(s, render::Stage::Forces, opt);
  render::render_figure(s, render::Stage::Forces, opt, out("nobone.png"));
  // A bone: the tets with every corner in 0.6 <= x <= 0.8 (its facets: their boundary).
  Simplex<3>::Elements Tb(4, 0);
  for (Eigen::Index e = 0; e < s.T.cols(); ++e) {
    bool in = true;
    for (int k = 0; k < 4; ++k)
      in = in && s.X0(0, s.T(k, e)) >= 0.6 - 1e-9 && s.X0(0, s.T(k, e)) <= 0.8 + 1e-9;
    if (in) Tb.conservativeResize(4, Tb.cols() + 1), Tb.col(Tb.cols() - 1) = s.T.col(e);
  }
  REQUIRE(Tb.cols() > 0);
  // The region's boundary: faces of one region tet only, turned away from its fourth corner.
  std::map<std::array<int, 3>, int> count;
  for (Eigen::Index e = 0; e < Tb.cols(); ++e)
    for (int k = 0; k < 4; ++k) {
      std::array<int, 3> f;
      for (int j = 0, m = 0; j < 4; ++j)
        if (j != k) f[m++] = Tb(j, e);
      std::sort(f.begin(), f.end());
      ++count[f];
    }
  BoneSnapshot<3> b;
  for (Eigen::Index e = 0; e < Tb.cols(); ++e)
    for (int k = 0; k < 4; ++k) {
      std::array<int, 3> f;
      for (int j = 0, m = 0; j < 4; ++j)
        if (j != k) f[m++] = Tb(j, e);
      std::array<int, 3> key = f;
      std::sort(key.begin(), key.end());
      if (count[key] != 1) continue;
      const Vec3 a = s.x.col(f[0]), n = (Vec3(s.x.col(f[1])) - a).cross(Vec3(s.x.col(f[2])) - a);
      if (n.dot(Vec3(s.x.col(Tb(k, e))) - a) > 0) std::swap(f[1], f[2]);
      b.facets.push_back(f);
    }
  b.name = "bone";
  b.joint = "hinge";
  b.pivot = Vec3(0.6, 0, 0);
  b.axis = Vec3(0, 0, 1);
  b.R.setIdentity(), b.t.setZero();
  s.bones.push_back(b);
  render::render_figure(s, render::Stage::Forces, opt, out("bone.png"));
  const Image with(out("bone.png")), without(out("nobone.png"));
  REQUIRE(with.ok());
  REQUIRE(without.ok());
  const Vec3 j = P.project(b.pivot);
  CHECK(near(with.at(int(j.x()), int(j.y())), 0x333333, 12)); // the joint's dot
  CHECK_FALSE(near(without.at(int(j.x()), int(j.y())), 0x333333, 30));
  // On the bone, off the axis (where the spline runs): the body is bluish (blue above red), the
  // bone beige (red above blue), and under 30% of the body it stays so.
  const Vec3 q = P.project(Vec3(0.7, 0.02, 0.0));
  const unsigned on = with.at(int(q.x()), int(q.y())), off = without.at(int(q.x()), int(q.y()));
  auto red_minus_blue = [](unsigned c) { return int((c >> 16) & 0xFF) - int(c & 0xFF); };
  CHECK(red_minus_blue(render::kBoneColour) > 40);
  CHECK(red_minus_blue(on) > 10);
  CHECK(red_minus_blue(off) < -10);
}

TEST_CASE("Figure 1: moments side by side under one camera, the contracted one shorter") {
  const Run3 rest(0);
  const auto a = rest.snap(), b = contracted().snap();
  render::FigureOptions opt;
  opt.width = 1000;
  opt.camera.azimuth = 0, opt.camera.elevation = 0;
  opt.look = render::Look::Surface;
  render::render_moments({a, b}, opt, out("figure1.png"));
  const Image im(out("figure1.png"));
  REQUIRE(im.ok());
  CHECK(im.width() == 1000);
  // Extent of the body's colour in each half, on the row through the image's middle band: one
  // camera and one box, so the rest body spans more than the contracted one.
  auto span = [&](int x0, int x1) {
    int lo = -1, hi = -1;
    for (int y = im.height() / 4; y < im.height() * 3 / 4; y += 3)
      for (int x = x0; x < x1; ++x)
        if (near(im.at(x, y), render::kSkinColour, 60) && !near(im.at(x, y), 0xFFFFFF, 20)) {
          if (lo < 0 || x < lo) lo = x;
          if (x > hi) hi = x;
        }
    return hi - lo;
  };
  const int wa = span(0, 500), wb = span(500, 1000);
  CHECK(wa > 200);
  CHECK(wb > 200);
  CHECK(wa > wb + 10); // ~5% shorter over ~450 px
}

TEST_CASE("bones: the core fills them in the snapshot, closed, outward and where the joints are") {
  app::json j = cylinder_scene();
  j["gravity"] = {0, -9.81, 0};
  j["pins"] = app::json::parse(R"([{ "box": { "min": [-1, -1, -1], "max": [0.001, 1, 1] } }])");
  j["bones"] = app::json::parse(R"([
    { "name": "upper", "box": { "min": [0.1, -0.04, -0.04], "max": [0.4, 0.04, 0.04] },
      "joint": { "type": "ball", "pivot": [0.02, 0, 0] } },
    { "name": "lower", "parent": "upper",
      "box": { "min": [0.6, -0.04, -0.04], "max": [0.9, 0.04, 0.04] },
      "joint": { "type": "hinge", "pivot": [0.5, 0, 0], "axis": [0, 0, 1] } } ])");
  const Run3 r(100, j);
  const Snapshot<3> s = r.snap();
  const Skeleton<3>& sk = *r.sim.skeleton();
  REQUIRE(s.bones.size() == 2);
  CHECK(s.bones[0].name == "upper");
  CHECK(s.bones[0].joint == "ball");
  CHECK(s.bones[1].joint == "hinge");
  CHECK(s.bones[1].parent == 0);
  CHECK(r.sim.max_displacement() > 0.01); // it swung: the transforms are not the identity
  for (int b = 0; b < 2; ++b) {
    const auto& bs = s.bones[b];
    INFO("bone " << bs.name);
    CHECK(bs.elements == sk.spec(b).elements);
    CHECK(bs.vertices == sk.vertices(b));
    CHECK((bs.pivot - sk.pivot(b)).norm() < 1e-12);
    CHECK((bs.axis - sk.hinge_axis(b)).norm() < 1e-12);
    CHECK((bs.pivot0 - sk.spec(b).joint.pivot).norm() < 1e-9); // stage a draws it there
    for (int v : bs.vertices)
      CHECK((Vec3(s.x.col(v)) - (bs.R * Vec3(s.X0.col(v)) + bs.t)).norm() < 1e-9);
    // Closed: every edge of the facets is used twice, once in each direction.
    std::map<std::pair<int, int>, int> directed;
    for (const auto& f : bs.facets)
      for (int k = 0; k < 3; ++k) ++directed[{f[k], f[(k + 1) % 3]}];
    REQUIRE(!bs.facets.empty());
    bool closed = true;
    for (const auto& [e, n] : directed)
      closed = closed && n == 1 && directed.count({e.second, e.first}) == 1;
    CHECK(closed);
    // Outward: the divergence theorem gives the region's volume, positive, now and at rest.
    double vol = 0, vol0 = 0, tets = 0;
    for (const auto& f : bs.facets) {
      const Vec3 a = s.x.col(f[0]), bb = s.x.col(f[1]), c = s.x.col(f[2]);
      const Vec3 a0 = s.X0.col(f[0]), b0 = s.X0.col(f[1]), c0 = s.X0.col(f[2]);
      vol += a.dot(bb.cross(c)) / 6, vol0 += a0.dot(b0.cross(c0)) / 6;
    }
    for (int e : bs.elements) {
      Eigen::Matrix<double, 3, 4> Xe;
      for (int k = 0; k < 4; ++k) Xe.col(k) = s.X0.col(s.T(k, e));
      tets += Mesh<3>::signed_measure(Xe);
    }
    CHECK(vol0 == doctest::Approx(tets).epsilon(1e-9));
    CHECK(vol == doctest::Approx(tets).epsilon(1e-9)); // rigid
  }
  // Drawn: the hinge's joint dot where the projector puts the pivot, in stage b (see-through).
  render::FigureOptions opt;
  opt.width = 900;
  opt.camera.azimuth = 0, opt.camera.elevation = 0;
  const auto P = render::stage_projector(s, render::Stage::Forces, opt);
  render::render_figure(s, render::Stage::Forces, opt, out("real_bones.png"));
  const Image im(out("real_bones.png"));
  REQUIRE(im.ok());
  const Vec3 pv = P.project(s.bones[1].pivot);
  CHECK(colour_near(im, pv.x(), pv.y(), 1, 0x333333, 12));
}
