// The arm of Figure 1 (lesson 04): the Gmsh mesh is good and the same on every run, the bones
// stay rigid and the joints hold under gravity at dt = 1/60 s, the biceps flexes the elbow and
// the triceps extends it, the limits hold under a maximal contraction, a free-floating arm keeps
// its momentum, and the joint-angle controller reaches its targets.
#include "app/scene_io.hpp"
#include "core/gmsh.hpp"
#include "src3d/arm.hpp"
#include "src3d/arm_control.hpp"
#include "tests/support.hpp"

#include <doctest/doctest.h>

#include <Eigen/Dense>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <tuple>

using namespace actspline;
using actspline::test::rigid_fit;
using actspline::test::rigidity_error;
namespace fs = std::filesystem;

namespace {

const std::string kArm = std::string(ACTSPLINE_SOURCE_DIR) + "/lessons/04-arm/arm.json";
constexpr double kDeg = 180 / 3.14159265358979323846;

// One mesh cache for the test processes (each test case is its own ctest process).
std::string cache_dir() {
  const fs::path dir = fs::temp_directory_path() / "actspline-test-arm-cache";
  fs::create_directories(dir);
  return dir.string();
}

// The lesson's scene with overrides, built (mesh from the cache).
app::LoadedScene<3> arm_scene(const std::vector<std::string>& sets = {}) {
  ::setenv("ACTSPLINE_CACHE", cache_dir().c_str(), 1);
  app::json j = app::read_json(kArm);
  app::apply_overrides(j, sets, kArm);
  REQUIRE(app::resolve(j, kArm) == 3);
  return app::build_scene<3>(j, kArm);
}

int spline_index(const SimulationSpec<3>& spec, const std::string& name) {
  for (size_t s = 0; s < spec.splines.size(); ++s)
    if (spec.splines[s].name == name) return int(s);
  FAIL("no spline " << name);
  return -1;
}

// Every muscle relaxed (alpha = 1) but the given ones.
void set_alphas(Simulation<3>& sim, const std::map<std::string, double>& alphas) {
  for (size_t s = 0; s < sim.splines().size(); ++s) {
    const auto it = alphas.find(sim.splines()[s].name);
    sim.set_alpha(int(s), Eigen::VectorXd::Constant(1, it == alphas.end() ? 1.0 : it->second));
  }
}

int bone_index(const Simulation<3>& sim, const std::string& name) {
  const auto& sk = *sim.skeleton();
  for (int b = 0; b < sk.n_bones(); ++b)
    if (sk.spec(b).name == name) return b;
  FAIL("no bone " << name);
  return -1;
}

} // namespace

TEST_CASE("arm mesh: about 7000 good tets, the same on every run, and Gmsh's file reads back") {
  const src3d::ArmShape shape;
  // Meshed afresh twice (no cache): bit for bit the same.
  const src3d::ArmMesh a = src3d::arm(shape, ""), b = src3d::arm(shape, "");
  MESSAGE("arm: ", a.mesh.T.cols(), " tets, ", a.mesh.X.cols(), " vertices, min dihedral ",
          a.quality.min_dihedral, " deg, 1st percentile ", a.quality.p01_dihedral,
          " deg, worst radius ratio ", a.quality.worst_radius_ratio, ", meshed in ", a.mesh_seconds,
          " s");
  CHECK(a.mesh.T.cols() > 6000);
  CHECK(a.mesh.T.cols() < 8000);
  CHECK(a.mesh.X == b.mesh.X);
  CHECK(a.mesh.T == b.mesh.T);
  CHECK(a.region == b.region);
  // Quality thresholds: no sliver below 5 degrees, 99% of the angles above 20, radius ratio
  // above 0.05 (Gmsh's optimiser; the scene is rejected below 1 degree or 0.01).
  CHECK(a.quality.min_dihedral > 5.0);
  CHECK(a.quality.p01_dihedral > 20.0);
  CHECK(a.quality.worst_radius_ratio > 0.05);
  // Every region is there: tissue and the three bones.
  for (int r = 0; r < 4; ++r) CHECK(std::count(a.region.begin(), a.region.end(), r) > 20);
  // A finer size gives more tets (the parameter changes the mesh).
  src3d::ArmShape fine = shape;
  fine.size = 0.022;
  CHECK(src3d::arm(fine, "").mesh.T.cols() > a.mesh.T.cols());

  // The cache holds the file Gmsh wrote (MSH 2.2); core's reader gives the same mesh, regions
  // from its physical tags.
  const fs::path dir = fs::temp_directory_path() / "actspline-test-arm-fresh-cache";
  fs::remove_all(dir);
  // (Kept whatever the meshing took: on a fast machine it may take less than the default 1 s.)
  const src3d::ArmMesh cached = src3d::arm(shape, dir.string(), 0.0);
  REQUIRE_FALSE(cached.cache_file.empty());
  std::ifstream in(cached.cache_file);
  std::string head;
  std::getline(in, head);
  CHECK(head == "$MeshFormat");
  const GmshMesh<3> g = read_gmsh<3>(cached.cache_file);
  CHECK(g.X == a.mesh.X);
  CHECK(g.T == a.mesh.T);
  std::vector<int> region(g.region.size());
  for (size_t e = 0; e < region.size(); ++e) region[e] = g.region[e] - 1; // physical groups 1..4
  CHECK(region == a.region);
  const src3d::ArmMesh again = src3d::arm(shape, dir.string());
  CHECK(again.from_cache);
  CHECK(again.mesh.X == a.mesh.X);
  fs::remove_all(dir);
}

TEST_CASE("tet quality: the regular tet's angles and radius ratio, a sliver is rejected") {
  src3d::TetMesh t;
  t.X.resize(3, 5);
  t.X << 1, 1, -1, -1, 0, //
      1, -1, 1, -1, 0,    //
      1, -1, -1, 1, 0;
  t.T.resize(4, 1);
  t.T << 0, 1, 2, 3;
  const src3d::TetQuality q = src3d::tet_quality(t);
  // Regular tetrahedron: every dihedral angle is acos(1/3), radius ratio 3 r_in / r_circ = 1.
  CHECK(q.min_dihedral == doctest::Approx(std::acos(1.0 / 3) * kDeg).epsilon(1e-12));
  CHECK(q.max_dihedral == doctest::Approx(std::acos(1.0 / 3) * kDeg).epsilon(1e-12));
  CHECK(q.worst_radius_ratio == doctest::Approx(1.0).epsilon(1e-12));
  CHECK_NOTHROW(src3d::check_quality(q));
  // A flat tet: the fourth vertex 1 mm above the triangle of the other three (a cap).
  t.X.col(3) << 0.0, 0.0, -0.999;
  t.X.col(0) << 1, 0, -1;
  t.X.col(1) << -1, 0, -1;
  t.X.col(2) << 0, 1, -1;
  const src3d::TetQuality s = src3d::tet_quality(t);
  CHECK(s.worst_radius_ratio < 0.01);
  CHECK(s.worst_tet == 0);
  std::ostringstream msg;
  msg << "arm: tet 0 is degenerate (radius ratio " << s.worst_radius_ratio
      << ", smallest dihedral angle " << s.min_dihedral
      << " deg; the limits are 0.01 and 1 deg): try another size";
  CHECK_THROWS_WITH(src3d::check_quality(s), msg.str().c_str());
}

TEST_CASE("arm: bones rigid to 1e-6 and joints within 1 mm under gravity, no energy from nowhere") {
  // The muscles relaxed: the arm falls from the T pose and swings on its joints (dt = 1/60 s).
  const auto scene = arm_scene();
  Simulation<3> sim = app::make_simulation(scene, kArm);
  set_alphas(sim, {});
  const auto& sk = *sim.skeleton();
  const int hum = bone_index(sim, "humerus"), fore = bone_index(sim, "forearm");
  const Eigen::Vector3d shoulder = sk.spec(hum).joint.pivot, elbow = sk.spec(fore).joint.pivot;
  double rigid = 0, drift = 0, min_elev = 0;
  for (int i = 0; i < 60; ++i) {
    sim.step();
    for (int b = 0; b < sk.n_bones(); ++b)
      rigid = std::max(rigid, rigidity_error(sim.mesh(), sim.x(), sk.vertices(b)));
    // Each joint's pivot seen from the parent and from the child (rigid fits of their vertices).
    for (auto [parent, child, pivot] :
         {std::tuple{0, hum, shoulder}, std::tuple{hum, fore, elbow}}) {
      const auto [Rp, tp] = rigid_fit(sim.mesh(), sim.x(), sk.vertices(parent));
      const auto [Rc, tc] = rigid_fit(sim.mesh(), sim.x(), sk.vertices(child));
      drift = std::max(drift, (Rp * pivot + tp - (Rc * pivot + tc)).norm());
    }
    min_elev = std::min(min_elev, std::asin(sk.bone_axis(hum).normalized().y()) * kDeg);
  }
  MESSAGE("arm under gravity, 1 s: rigidity ", rigid, ", joint drift ", drift,
          " m, lowest elevation ", min_elev, " deg");
  CHECK(min_elev < -5.0); // it did swing
  CHECK(rigid < 1e-6);
  CHECK(drift < 1e-3);
  CHECK(sim.skeleton()->cone_angle_now(hum) <= 100 / kDeg + 1e-3);
}

TEST_CASE("arm: the biceps alone flexes the elbow, the triceps alone extends it") {
  const auto scene = arm_scene();
  Simulation<3> sim = app::make_simulation(scene, kArm);
  const int fore = bone_index(sim, "forearm");
  const auto& sk = *sim.skeleton();
  set_alphas(sim, {{"biceps", 0.6}});
  for (int i = 0; i < 60; ++i) sim.step();
  const double flexed = sk.angle(fore) * kDeg;
  set_alphas(sim, {{"triceps", 0.6}});
  for (int i = 0; i < 60; ++i) sim.step();
  const double extended = sk.angle(fore) * kDeg;
  MESSAGE("elbow: ", flexed, " deg after 1 s of biceps (alpha 0.6), ", extended,
          " deg after 1 s more of triceps (alpha 0.6)");
  CHECK(flexed > 30.0);
  CHECK(extended < flexed - 20.0);
  CHECK(extended >= -1e-3); // the hinge's lower limit (0) holds
}

TEST_CASE("arm: joint limits hold under a maximal contraction") {
  // The lesson's limits (elbow 0..145, shoulder cone 100 degrees) are not reached by its
  // muscles at alpha 0.3 within 1.5 s (132 and 87 degrees measured); tighter limits are: the
  // biceps at 0.3 pulls the elbow past 60 degrees and the latissimus at 0.3 swings the humerus
  // more than 30 degrees off its cone axis if nothing stops them.
  const auto scene = arm_scene({"/bones/2/joint/max_angle=60", "/bones/1/joint/cone_angle=30"});
  Simulation<3> sim = app::make_simulation(scene, kArm);
  const int hum = bone_index(sim, "humerus"), fore = bone_index(sim, "forearm");
  const auto& sk = *sim.skeleton();
  set_alphas(sim, {{"biceps", 0.3}, {"latissimus", 0.3}});
  double elbow = 0, cone = 0;
  for (int i = 0; i < 90; ++i) {
    sim.step();
    elbow = std::max(elbow, sk.angle(fore) * kDeg);
    cone = std::max(cone, sk.cone_angle_now(hum) * kDeg);
  }
  MESSAGE("maximal contraction: elbow at most ", elbow, " deg (limit 60), shoulder cone ", cone,
          " deg (limit 30)");
  CHECK(elbow > 59.0); // it pressed against the limit
  CHECK(cone > 29.0);
  CHECK(elbow <= 60.0 + 0.05);
  CHECK(cone <= 30.0 + 0.05);
}

TEST_CASE("free-floating arm with active muscles keeps its linear momentum") {
  // Root unpinned (no pins, the girdle on a free joint), no gravity, exact solves.
  const auto scene = arm_scene(
      {"/pins=[]", "/gravity=[0,0,0]", "/bones/0/joint/type=free", "/integrator/refactor=always"});
  Simulation<3> sim = app::make_simulation(scene, kArm);
  set_alphas(sim, {{"biceps", 0.6}, {"deltoid", 0.6}, {"pectoral", 0.8}});
  double m = sim.masses().sum(), p = 0, vmax = 0;
  const auto& sk = *sim.skeleton();
  for (int b = 0; b < sk.n_bones(); ++b) m += sk.mass(b);
  for (int i = 0; i < 30; ++i) {
    sim.step();
    Eigen::Vector3d P = sim.v() * sim.masses();
    for (int b = 0; b < sk.n_bones(); ++b) P += sk.mass(b) * sim.bone_velocities()[size_t(b)].lin;
    p = std::max(p, P.norm());
    vmax = std::max(vmax, sim.v().colwise().norm().maxCoeff());
  }
  MESSAGE("free arm: max |p| = ", p, " kg m/s, m = ", m, " kg, max vertex speed ", vmax, " m/s");
  REQUIRE(vmax > 1e-2); // the muscles moved it
  CHECK(p <= 1e-10 * m * vmax);
}

TEST_CASE("arm controller: the arm held out with the elbow at 90 degrees, within 1 degree") {
  const auto scene = arm_scene();
  const SimulationSpec<3>& spec = scene.spec;
  using A = src3d::JointControl::Angle;
  src3d::ArmController ctl(
      scene.mesh, spec,
      {{bone_index(app::make_simulation(scene, kArm), "humerus"), A::Elevation,
        spline_index(spec, "deltoid"), spline_index(spec, "latissimus")},
       {2, A::Hinge, spline_index(spec, "biceps"), spline_index(spec, "triceps")}});
  const src3d::ArmControlResult r = ctl.solve({0.0, 90.0});
  MESSAGE("controller: elevation ", r.angle[0], " deg, elbow ", r.angle[1], " deg after ",
          r.iterations, " equilibria (", r.steps, " relaxation steps); drives ", r.drive[0], ", ",
          r.drive[1]);
  CHECK(r.converged);
  CHECK(r.settled);
  CHECK(std::abs(r.angle[0] - 0.0) <= 1.0);
  CHECK(std::abs(r.angle[1] - 90.0) <= 1.0);
  // The angles are those of the controller's own state (not a stale measurement).
  const std::vector<double> now = ctl.angles();
  CHECK(now[0] == doctest::Approx(r.angle[0]));
  CHECK(now[1] == doctest::Approx(r.angle[1]));
  // The biceps did the bending, the deltoid the holding.
  CHECK(r.alpha[size_t(spline_index(spec, "biceps"))].mean() < 0.9);
  CHECK(r.alpha[size_t(spline_index(spec, "triceps"))].mean() == 1.0);
  CHECK(r.alpha[size_t(spline_index(spec, "deltoid"))].mean() < 1.0);
}

TEST_CASE("arm controller: bad joints are rejected with a message") {
  const auto scene = arm_scene();
  using A = src3d::JointControl::Angle;
  const int d = spline_index(scene.spec, "deltoid");
  // The humerus is on a ball joint: it has no hinge angle.
  CHECK_THROWS_WITH(src3d::ArmController(scene.mesh, scene.spec, {{1, A::Hinge, d, d + 1}}),
                    "arm control: bone humerus has no hinge angle");
  CHECK_THROWS_WITH(src3d::ArmController(scene.mesh, scene.spec,
                                         {{1, A::Elevation, d, d + 1}, {2, A::Hinge, d, d + 3}}),
                    "arm control: spline deltoid drives two joints");
}
