// Letters scenes (Figure 3) through the scene loader: the bodies and splines they generate, the
// rigid world they create only when asked, the controller's phases, and exact error messages.
#include "app/run.hpp"
#include "app/scene_io.hpp"
#include "src2d/rigid_world.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <filesystem>
#include <fstream>

using namespace actspline;
using namespace actspline::app;
namespace fs = std::filesystem;

namespace {

const std::string kLesson = std::string(ACTSPLINE_SOURCE_DIR) + "/lessons/03-sca-snakes/";

// One coarse snake that curls into a C, from the lesson's glyph file; no rigid world.
json one_snake() {
  json j = json::parse(R"({
    "dimension": 2,
    "letters": {
      "glyphs": "glyphs.json",
      "snakes": [{"letter": "C", "start": [0, 0], "heading": 90, "place": [0, 0.15]}],
      "n_along": 30, "n_across": 3, "arrive": 0.05, "blend": 0.5
    },
    "material": {"youngs": 2e5, "poisson": 0.3, "thickness": 0.05, "rayleigh_stiffness": 0.01},
    "friction": {"mu_axial": 0.1, "mu_normal": 0.3},
    "integrator": {"type": "implicit-euler", "dt": 0.004},
    "duration": 1.0
  })");
  return j;
}

// one_snake() without heading and start, 0.1 m before its place: the scene calibrates its
// heading; 2.5 s to crawl, curl and settle.
json calibrated_snake() {
  json j = one_snake();
  json& sn = j["letters"]["snakes"][0];
  sn.erase("start"), sn.erase("heading");
  sn["approach"] = 0.1;
  j["duration"] = 2.5;
  return j;
}

// The scene as a file next to the glyphs (the glyph path is relative to the scene file).
const std::string kFile = kLesson + "test-one-snake.json";

// Runs a scene (its controller every step) to its end; returns the letters report.
std::string run_scene(const Scene<2>& sc) {
  Simulation<2> sim = make_simulation(sc, kFile);
  for (long i = 0; i < sc.steps; ++i) {
    sc.control(sim);
    sim.step();
  }
  return sc.report(sim);
}

std::string error_of(json j) {
  try {
    resolve(j, kFile);
    make_simulation(build_scene<2>(j, kFile), kFile);
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

} // namespace

TEST_CASE("a letters scene builds one body and two side splines per snake") {
  json j = read_json(kLesson + "sca.json");
  resolve(j, kLesson + "sca.json");
  const Scene<2> sc = build_scene<2>(j, kLesson + "sca.json");
  const int snakes = int(j["letters"]["snakes"].size());
  REQUIRE(snakes == 3);
  CHECK(sc.spec.splines.size() == size_t(2 * snakes));
  // Every element belongs to one snake: the merged mesh has the same number per snake, and the
  // bodies' total area is the sum of equal parts.
  CHECK(sc.mesh->n_elements() % snakes == 0);
  CHECK(sc.mesh->n_vertices() % snakes == 0);
  // Each snake's splines are rigid copies: the same rest length.
  const double L0 =
      (sc.spec.splines[0].points.rightCols(40) - sc.spec.splines[0].points.leftCols(40))
          .colwise()
          .norm()
          .sum();
  for (const auto& s : sc.spec.splines) {
    const double L = (s.points.rightCols(40) - s.points.leftCols(40)).colwise().norm().sum();
    CHECK(L == doctest::Approx(L0).epsilon(1e-12));
    CHECK(s.activation.kind == Activation::Kind::External);
  }
  CHECK(bool(sc.control));
  CHECK(bool(sc.report));
}

TEST_CASE("a scene without rigid bodies never creates a Box2D world, one with them creates one") {
  const long before = src2d::box2d_worlds_created();
  {
    json j = one_snake();
    resolve(j, kFile);
    Simulation<2> sim = make_simulation(build_scene<2>(j, kFile), kFile);
    for (int i = 0; i < 5; ++i) sim.step();
    bool rigid = false;
    for (const auto& f : sim.force_fields())
      rigid = rigid || std::string(f->name()) == "rigid_world";
    CHECK_FALSE(rigid);
  }
  CHECK(src2d::box2d_worlds_created() == before);
  {
    json j = one_snake();
    j["rigid"] = json::parse(R"({"bodies": [{"shape": "circle", "radius": 0.05,
                                            "position": [0.5, 0.5]}]})");
    resolve(j, kFile);
    Simulation<2> sim = make_simulation(build_scene<2>(j, kFile), kFile);
    sim.step();
  }
  CHECK(src2d::box2d_worlds_created() == before + 1);
}

TEST_CASE("a snake crawls towards its place, then curls into its letter") {
  json j = one_snake();
  resolve(j, kFile);
  const Scene<2> sc = build_scene<2>(j, kFile);
  Simulation<2> sim = make_simulation(sc, kFile);
  const auto& m = sim.elasticity().masses();
  auto com = [&] { return Eigen::Vector2d(sim.x() * m / m.sum()); };
  const Eigen::Vector2d c0 = com(), place(0, 0.15);
  // Crawl until the controller switches to the pose (alpha no longer follows the wave): the
  // centre of mass has come closer to the place.
  const long steps = 1500;
  for (long i = 0; i < steps; ++i) {
    sc.control(sim);
    sim.step();
  }
  const json rep = json::parse(sc.report(sim));
  const json& s = rep["snakes"][0];
  INFO(s.dump());
  CHECK(s["crawl"]["arrived"] == true);
  CHECK(s["crawl"]["mean_speed"].get<double>() > 0);
  CHECK((com() - place).norm() < (c0 - place).norm());
  // After the blend the splines hold the letter's pose: the C contracts one side.
  const Eigen::VectorXd aL = sim.splines()[0].alpha;
  CHECK(aL.minCoeff() < 1.0);
  // The dynamic pose approaches the static equilibrium the controller found (friction only
  // slows it): within a quarter body width RMS after the run.
  CHECK(s["final_pose"]["rms_vs_equilibrium_widths"].get<double>() < 0.25);
}

TEST_CASE("the upright calibration: one correction turns a solo letter upright (the ground is the "
          "same in every direction), and the scene's run of a lone snake is its solo run") {
  json j = calibrated_snake();
  j["letters"]["curl_phase"] = 0.25;
  auto run = [&](const json& scene) {
    json k = scene;
    resolve(k, kFile);
    return json::parse(run_scene(build_scene<2>(k, kFile)))["snakes"][0];
  };
  const json s = run(j);
  INFO(s.dump());
  const json& cal = s["upright_calibration"];
  REQUIRE(cal["solo_tilts_deg"].size() >= 2);
  // The static pose's heading leaves the letter turned by degrees; the heading turned back by
  // that tilt brings it out upright, to round-off: the run is the same run turned.
  CHECK(std::abs(cal["solo_tilts_deg"][0].get<double>()) > 1.0);
  CHECK(std::abs(cal["solo_tilts_deg"][1].get<double>()) < 1e-6);
  CHECK(cal["converged"] == true);
  // Alone in the scene (no rigid world, no other snakes), the snake's run is its solo run: the
  // letter ends upright, so the translation-only error is the rigid (shape) one.
  CHECK(std::abs(s["final_pose"]["tilt_deg"].get<double>()) < 1e-6);
  CHECK(s["final_pose"]["upright_rms_widths"].get<double>() ==
        doctest::Approx(s["final_pose"]["rms_widths"].get<double>()).epsilon(1e-6));
  // Without the calibration the snake starts from the static pose's heading: its letter ends
  // with the first solo run's tilt, and the turn now counts in the translation-only error.
  json raw = j;
  raw["letters"]["calibrate"] = false;
  const json u = run(raw);
  CHECK(u["final_pose"]["tilt_deg"].get<double>() ==
        doctest::Approx(cal["solo_tilts_deg"][0].get<double>()).epsilon(1e-6));
  CHECK(u["final_pose"]["upright_rms_widths"].get<double>() >
        u["final_pose"]["rms_widths"].get<double>() + 0.05);
  CHECK(u["upright_calibration"]["calibrated"] == false);
  // The curl starts at the wave's curl phase (f = 1 Hz): t_curl = n + 0.25 s, to one step.
  const double t_curl = s["crawl"]["curl_time"];
  CHECK(s["crawl"]["arrived"] == true);
  CHECK(std::abs(std::remainder(t_curl - 0.25, 1.0)) < 0.004 + 1e-9);
}

TEST_CASE("the upright calibration says so when a solo snake never curls, and one Scene runs "
          "twice alike") {
  const json j = calibrated_snake();
  {
    // The scene's control and report keep state per run: a second run of the same Scene (the
    // studio and sweeps re-run scenes) starts afresh and reports the same.
    json k = j;
    resolve(k, kFile);
    const Scene<2> sc = build_scene<2>(k, kFile);
    CHECK(run_scene(sc) == run_scene(sc));
  }
  {
    // 0.3 s is too short to crawl 1 m: the solo run measures no letter, so the heading stays
    // the static pose's and the report warns.
    json k = j;
    k["letters"]["snakes"][0]["approach"] = 1.0;
    k["duration"] = 0.3;
    resolve(k, kFile);
    const Scene<2> sc = build_scene<2>(k, kFile);
    const json rep = json::parse(run_scene(sc));
    const json& cal = rep["snakes"][0]["upright_calibration"];
    CHECK(cal["solo_tilts_deg"].empty());
    CHECK(cal["converged"] == false);
    CHECK(cal["heading_deg"].get<double>() ==
          doctest::Approx(rep["snakes"][0]["pose_controller"]["upright_heading_deg"].get<double>())
              .epsilon(1e-12));
    REQUIRE(rep["warnings"].size() >= 1);
    const std::string w = rep["warnings"][0];
    CHECK(w.find("letters: the upright calibration of snake C left its heading at ") == 0);
    CHECK(w.find(" degrees: alone, it had not curled by the end of the run (reach the place "
                 "sooner, or lower /letters/max_crawl)") != std::string::npos);
  }
  {
    // Gravity or pins would not turn with the snake: the calibration refuses them.
    json k = j;
    k["gravity"] = json::array({0.0, -9.81});
    CHECK(error_of(k) ==
          kFile + ": /gravity: the letters' upright calibration (/letters/calibrate) needs a "
                  "ground that is the same in every direction; leave gravity out (friction has "
                  "its own /friction/gravity), or set /letters/calibrate to false");
    k["letters"]["calibrate"] = false;
    CHECK(error_of(k) == "");
  }
}

TEST_CASE("letters scenes reject bad input with the file, the pointer and what is allowed") {
  {
    json j = one_snake();
    j["letters"]["snakes"][0]["letter"] = "Q";
    const std::string e = error_of(j);
    CHECK(e.find(kFile + ": /letters/snakes/0/letter: ") == 0);
  }
  {
    json j = one_snake();
    j["letters"]["snakes"].push_back(
        json::parse(R"({"letter": "S", "start": [0.02, 0], "heading": 90, "place": [0, 1]})"));
    CHECK(error_of(j) == kFile + ": /letters/snakes/1/start: snake 1 overlaps snake 0 at rest; "
                                 "move its start");
  }
  {
    json j = one_snake();
    j["mesh"] = json::parse(R"({"type": "rectangle"})");
    CHECK(error_of(j) == kFile + ": /mesh: a letters scene generates its bodies; leave mesh out");
  }
  {
    json j = one_snake();
    j.erase("letters");
    CHECK(error_of(j) == kFile + ": /mesh: required (a mesh, or letters that generate the bodies)");
  }
}
