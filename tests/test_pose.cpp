// Letters as data and the pose controller (the paper's Figure 3, snakes spelling "SCA"):
// polyline geometry is exact where it should be, the glyph reader rejects bad input in one line,
// the geometric first guess is the bent-strip strain, contraction-only bounds hold, and the
// controller bends a strip into a C and the lesson-02 snake into S, C and A.
#include "app/glyphs.hpp"
#include "src2d/letters.hpp"
#include "src2d/pose.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <random>
#include <sstream>
#include <vector>

using namespace actspline;
using namespace actspline::src2d;
namespace fs = std::filesystem;

namespace {

constexpr double kPi = std::numbers::pi;

/// n points on the circle of radius R centred at c, from angle a0 to a1 (a1 < a0: clockwise).
Eigen::Matrix2Xd arc(double R, double a0, double a1, int n,
                     Eigen::Vector2d c = Eigen::Vector2d::Zero()) {
  Eigen::Matrix2Xd P(2, n);
  for (int i = 0; i < n; ++i) {
    const double a = a0 + (a1 - a0) * i / (n - 1);
    P.col(i) = c + R * Eigen::Vector2d(std::cos(a), std::sin(a));
  }
  return P;
}

/// A straight strip [0, L] x [-h/2, h/2] with side splines at y = +-d from x = x0 to L - x0 and
/// the centreline y = 0 tracked: the generic PoseProblem, built by hand.
PoseProblem strip(double L, double h, double d, double x0, int nx, int ny, int segments,
                  double kappa) {
  const TriMesh tm = rectangle(L, h, nx, ny);
  PoseProblem p;
  p.mesh = std::make_shared<const Mesh<2>>(tm.X, tm.T);
  p.spec.material.youngs = 2e5;
  p.spec.material.poisson = 0.3;
  p.spec.material.thickness = 0.05;
  for (int side = 0; side < 2; ++side) {
    SplineSpec<2> s;
    s.name = side == 0 ? "left" : "right";
    s.points.resize(2, segments + 1);
    for (int i = 0; i <= segments; ++i)
      s.points.col(i) = Eigen::Vector2d(x0 + (L - 2 * x0) * i / segments, side == 0 ? d : -d);
    s.bind.scheme = Transfer::Consistent;
    s.bind.radius = 1.5;
    s.kappa = kappa;
    p.spec.splines.push_back(s);
  }
  p.centreline.resize(2, 2 * nx + 1);
  for (int i = 0; i <= 2 * nx; ++i) p.centreline.col(i) = Eigen::Vector2d(L * i / (2 * nx), 0);
  p.width = h;
  return p;
}

fs::path temp_file(const std::string& name, const std::string& text) {
  const fs::path d =
      fs::temp_directory_path() / ("actspline_test_pose_" + std::to_string(::getpid()));
  fs::create_directories(d);
  const fs::path p = d / name;
  std::ofstream(p) << text;
  return p;
}

std::string reader_error(const std::string& text) {
  try {
    app::parse_glyphs(app::json::parse(text), "g.json");
  } catch (const app::SceneError& e) {
    return e.what();
  }
  return "(accepted)";
}

const std::string kGlyphFile =
    std::string(ACTSPLINE_SOURCE_DIR) + "/lessons/03-sca-snakes/glyphs.json";

} // namespace

TEST_CASE("curvature of a resampled circle is 1/R, positive counter-clockwise") {
  for (double R : {0.05, 0.3, 2.0}) {
    // A fine polygon on the circle (300 degrees), resampled evenly in arc length.
    const Eigen::Matrix2Xd ccw = resample(arc(R, 0.2, 0.2 + 5 * kPi / 3, 6000), 151);
    const Eigen::VectorXd k = curvature(ccw);
    CHECK((k.array() * R - 1).abs().maxCoeff() < 1e-5);
    const Eigen::Matrix2Xd cw = resample(arc(R, 1.0, 1.0 - 5 * kPi / 3, 6000), 151);
    CHECK((curvature(cw).array() * R + 1).abs().maxCoeff() < 1e-5);
    // Arc-length resampling: equal spacing, same length.
    const Eigen::VectorXd s = arc_lengths(ccw);
    const Eigen::VectorXd ds = s.tail(150) - s.head(150);
    CHECK(ds.maxCoeff() - ds.minCoeff() < 1e-7 * R);
    // 150 chords of an arc of 300 degrees.
    CHECK(polyline_length(ccw) ==
          doctest::Approx(150 * 2 * R * std::sin(5 * kPi / 3 / 300)).epsilon(1e-6));
  }
  // The total turning of the chord angles is the arc's angle.
  const Eigen::VectorXd a = chord_angles(resample(arc(1, 0, 1.9 * kPi, 500), 300));
  CHECK(a[a.size() - 1] - a[0] == doctest::Approx(1.9 * kPi).epsilon(1e-2));
  CHECK(polyline_length(scale_to_length(arc(1, 0, 1, 50), 7.5)) == doctest::Approx(7.5));
}

TEST_CASE("rigid alignment recovers a known rotation and translation exactly") {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1, 1);
  Eigen::Matrix2Xd P(2, 40);
  for (int i = 0; i < 40; ++i) P.col(i) = Eigen::Vector2d(0.1 * i + 0.05 * u(rng), 0.3 * u(rng));
  for (double th : {0.0, 0.7, -2.9, 3.1}) {
    Rigid2 truth;
    truth.R << std::cos(th), -std::sin(th), std::sin(th), std::cos(th);
    truth.t = Eigen::Vector2d(u(rng), u(rng)) * 5;
    const Eigen::Matrix2Xd Q = truth.apply(P);
    const Rigid2 fit = fit_rigid(P, Q);
    CHECK((fit.R - truth.R).cwiseAbs().maxCoeff() < 1e-12);
    CHECK((fit.t - truth.t).cwiseAbs().maxCoeff() < 1e-12);
    CHECK(std::abs(std::remainder(fit.angle() - th, 2 * kPi)) < 1e-12);
    // With arc-length correspondence (both curves resampled), the distance left is zero.
    const Alignment al = align_arclength(P, Q, 300);
    CHECK(al.rms < 1e-12);
    CHECK(al.max < 1e-12);
  }
  // A reflection is not a rotation: the mirrored curve stays apart.
  Eigen::Matrix2Xd M = P;
  M.row(1) *= -1;
  CHECK(align_arclength(P, M, 100).rms > 0.05);
}

TEST_CASE("translation-only alignment: a shift costs nothing, a turn by theta costs "
          "2 sin(theta / 2) times the RMS distance from the centroid") {
  // 200 points evenly spaced on a circle's arc (equal chords: the alignment's resampling keeps
  // them); turned about its own centroid c, each point moves by 2 sin(theta / 2) |p - c|, and
  // the centroids still coincide, so the best translation is zero and the RMS distance is
  // 2 sin(theta / 2) RMS |p - c|.
  const Eigen::Matrix2Xd P = arc(0.4, 0.3, 4.2, 200);
  const Eigen::Vector2d c = P.rowwise().mean();
  const double rms_radius =
      std::sqrt((P.colwise() - c).colwise().squaredNorm().sum() / double(P.cols()));
  for (double th : {0.0, 2 * kPi / 180, 0.3}) {
    Rigid2 turn;
    turn.R << std::cos(th), -std::sin(th), std::sin(th), std::cos(th);
    turn.t = c - turn.R * c + Eigen::Vector2d(1.5, -0.7); // about c, then shifted
    const Eigen::Matrix2Xd Q = turn.apply(P);
    const Alignment fixed_angle = align_arclength(P, Q, 200, false);
    CHECK(fixed_angle.transform.R == Eigen::Matrix2d::Identity());
    CHECK(fixed_angle.rms == doctest::Approx(2 * std::sin(th / 2) * rms_radius).epsilon(1e-9));
    CHECK(align_arclength(P, Q, 200).rms < 1e-12); // the rigid fit undoes the turn
  }
}

TEST_CASE("the glyph reader rejects bad input with one line: file, pointer, what is allowed") {
  CHECK(reader_error("[1, 2]") == "g.json: a glyph file must be a JSON object with \"glyphs\"");
  CHECK(reader_error(R"({"letters": {}})") ==
        "g.json: /letters: unknown key; a glyph file allows: description, glyphs");
  CHECK(reader_error(R"({"description": "x"})") == "g.json: /glyphs: is required");
  CHECK(reader_error(R"({"glyphs": {}})") ==
        "g.json: /glyphs: must be a non-empty object: name -> glyph (got {})");
  CHECK(reader_error(R"({"glyphs": {"S": {"points": [[0, 0], [1, 0]], "basis": "bezier"}}})") ==
        "g.json: /glyphs/S/basis: must be one of: linear, catmull-rom (got \"bezier\")");
  CHECK(reader_error(R"({"glyphs": {"S": {"point": [[0, 0], [1, 0]]}}})") ==
        "g.json: /glyphs/S/point: unknown key; a glyph allows: description, basis, points");
  CHECK(reader_error(R"({"glyphs": {"S": {"basis": "linear"}}})") ==
        "g.json: /glyphs/S/points: is required");
  CHECK(reader_error(R"({"glyphs": {"S": {"points": [[0, 0]]}}})") ==
        "g.json: /glyphs/S/points: must be an array of at least 2 points [x, y] in glyph units "
        "(got [[0,0]])");
  CHECK(reader_error(R"({"glyphs": {"C": {"points": [[0, 0], [1, 0], [1, "a"]]}}})") ==
        "g.json: /glyphs/C/points/2: must be a point [x, y] of two numbers (got [1,\"a\"])");
  CHECK(reader_error(R"({"glyphs": {"C": {"points": [[0, 0], [1, 0, 2]]}}})") ==
        "g.json: /glyphs/C/points/1: must be a point [x, y] of two numbers (got [1,0,2])");
  CHECK(reader_error(R"({"glyphs": {"A/B": {"points": [[0, 0], [0, 0]]}}})") ==
        "g.json: /glyphs/A~1B/points/1: must differ from the previous point (a stroke has no "
        "zero-length part) (got [0,0])");
  CHECK(reader_error(R"({"glyphs": {"S": 3}})") ==
        "g.json: /glyphs/S: a glyph must be an object with \"points\" (got 3)");

  // Through a file: the file's path leads the message; a missing glyph lists what there is.
  const fs::path f =
      temp_file("bad.json", R"({"glyphs": {"S": {"points": [[0, 0], [1, 0]], "basis": 2}}})");
  std::string msg;
  try {
    app::read_glyphs(f.string());
  } catch (const app::SceneError& e) {
    msg = e.what();
  }
  CHECK(msg == f.string() + ": /glyphs/S/basis: must be one of: linear, catmull-rom (got 2)");
  const auto ok = app::read_glyphs(
      temp_file("ok.json", R"({"glyphs": {"I": {"points": [[0, 0], [0, 1]]}}})").string());
  CHECK_THROWS_WITH_AS(app::find_glyph(ok, "Q", "ok.json"),
                       "ok.json: /glyphs/Q: no such glyph; the file has: I", app::SceneError);
  CHECK_THROWS_WITH_AS(app::read_glyphs("/nonexistent/g.json"),
                       "/nonexistent/g.json: cannot open the file", app::SceneError);
}

TEST_CASE("the shipped glyphs S, C, A are single strokes a 1 m snake can reach without contact") {
  const auto glyphs = app::read_glyphs(kGlyphFile);
  for (const std::string name : {"S", "C", "A"}) {
    CAPTURE(name);
    REQUIRE(glyphs.count(name) == 1);
    // Scaled to the lesson-02 body: 1 m long, 0.08 m wide.
    const Eigen::Matrix2Xd P = scale_to_length(glyphs.at(name).polyline(600), 1.0);
    const double width = 0.08;
    // Reachable: no radius tighter than 1.1 body widths, measured over quarter-width steps
    // (contraction-only splines at 60% of the half-width with alpha >= 0.3 reach about 1.05
    // widths on this body at kappa = 1500 N, see the lesson README).
    const Eigen::VectorXd k = curvature(resample(P, 51));
    CHECK(k.cwiseAbs().maxCoeff() < 1 / (1.1 * width));
    // No self-contact: parts of the stroke more than 2 widths apart along it stay more than
    // 1.25 widths apart in the plane (the body is one width wide).
    const Eigen::Matrix2Xd Q = resample(P, 400);
    const Eigen::VectorXd s = arc_lengths(Q);
    double closest = 1e9;
    for (int i = 0; i < 400; ++i)
      for (int j = i + 1; j < 400; ++j)
        if (s[j] - s[i] > 2 * width) closest = std::min(closest, (Q.col(i) - Q.col(j)).norm());
    CHECK(closest > 1.25 * width);
  }
}

TEST_CASE("the first guess is the bent-strip strain: 1 - kappa d on the concave side, 1 convex") {
  const double d = 0.025;
  PoseController c(strip(1.0, 0.08, d, 0.05, 40, 4, 30, 1000));
  CHECK(c.offsets(0).array().abs().maxCoeff() == doctest::Approx(d).epsilon(1e-9));
  for (double kappa : {3.0, -5.0}) { // a left (counter-clockwise) and a right (clockwise) arc
    CAPTURE(kappa);
    const double R = 1 / std::abs(kappa), th = c.rest_length() * std::abs(kappa);
    const Eigen::Matrix2Xd target =
        kappa > 0 ? arc(R, -kPi / 2, -kPi / 2 + th, 2000) : arc(R, kPi / 2, kPi / 2 - th, 2000);
    const auto [left, right] = c.first_guess(target);
    const Eigen::VectorXd& concave = kappa > 0 ? left : right;
    const Eigen::VectorXd& convex = kappa > 0 ? right : left;
    CHECK((concave.array() - (1 - std::abs(kappa) * d)).abs().maxCoeff() < 1e-4);
    CHECK((convex.array() - 1).abs().maxCoeff() == 0);
    // Allowing extension, the convex side gets 1 + kappa d.
    PoseOptions ext;
    ext.alpha_max = 1.5;
    const auto [l2, r2] = c.first_guess(target, ext);
    const Eigen::VectorXd& convex2 = kappa > 0 ? r2 : l2;
    CHECK((convex2.array() - (1 + std::abs(kappa) * d)).abs().maxCoeff() < 1e-4);
  }
  // A curvature the splines cannot give is clamped at alpha_min.
  PoseOptions o;
  o.alpha_min = 0.6;
  const auto [left, right] = c.first_guess(arc(0.04, 0, 1.0 / 0.04, 4000), o);
  CHECK(left.minCoeff() == o.alpha_min);
  CHECK(right.minCoeff() == 1.0);
}

TEST_CASE("the controller bends a strip into a C (one arc) within 0.05 widths, contraction only") {
  // Strip 1 m x 0.08 m, side splines at +-0.025 m over 0.05..0.95 m; target: one circular arc
  // of 240 degrees over the whole centreline (curvature 4.19 / m).
  const PoseProblem p = strip(1.0, 0.08, 0.025, 0.05, 40, 4, 30, 1000);
  PoseController c(p);
  const double turn = 4 * kPi / 3, R = c.rest_length() / turn;
  PoseOptions o;
  o.tolerance = 0.05;
  o.alpha_min = 0.3;
  const PoseResult r = c.solve(arc(R, -kPi / 2, -kPi / 2 + turn, 1000), o);
  MESSAGE("strip C: iterations " << r.iterations << ", rms " << r.rms << " widths, max " << r.max
                                 << ", rms vs rest-length arc " << r.rms_rest << ", length "
                                 << r.length);
  CHECK(r.converged);
  CHECK(r.rms <= o.tolerance);
  CHECK(r.max < 4 * o.tolerance);
  REQUIRE(r.rms_history.size() == size_t(r.iterations + 1));
  CHECK(r.rms < r.rms_history.front()); // the refinement improved on the first guess
  // Contraction only, within bounds; the concave (left) side does the work.
  for (const Eigen::VectorXd* a : {&r.alpha_left, &r.alpha_right}) {
    CHECK(a->maxCoeff() <= 1.0);
    CHECK(a->minCoeff() >= o.alpha_min);
  }
  CHECK(r.alpha_left.mean() < 1 - turn / c.rest_length() * 0.025); // beyond the first guess
  CHECK(r.alpha_right.minCoeff() == 1.0);
  // The simulated centreline's curvature in the middle is the arc's, for the simulated length.
  const Eigen::VectorXd k = curvature(resample(r.centreline, 101));
  CHECK(k.segment(30, 41).mean() == doctest::Approx(turn / r.length).epsilon(0.05));
  // The static pose is the rest state of the implicit dynamics with the same alpha.
  const RelaxResult dyn = relax_dynamic(p, r.alpha_left, r.alpha_right, r.x);
  MESSAGE("strip C dynamic rest: settled " << dyn.settled << " after " << dyn.time << " s, rms "
                                           << dyn.rms << " widths, max " << dyn.max);
  CHECK(dyn.settled);
  CHECK(dyn.rms < 0.01);
}

namespace {

/// Poses the snake as S, C and A; prints what the report needs; returns the results.
std::vector<PoseResult> spell(const SnakePoseBody& body, const PoseOptions& o, bool dynamic) {
  const auto glyphs = app::read_glyphs(kGlyphFile);
  const PoseProblem p = snake_pose_problem(body);
  PoseController c(p);
  std::vector<PoseResult> out;
  for (const std::string name : {"S", "C", "A"}) {
    const PoseResult r = c.solve(app::find_glyph(glyphs, name, kGlyphFile), o);
    std::ostringstream h;
    for (double e : r.rms_history) h << " " << e;
    MESSAGE(name << " (kappa " << body.kappa << " N, offset " << body.offset << "): converged "
                 << r.converged << ", saturated " << r.saturated << ", iterations " << r.iterations
                 << ", rms " << r.rms << " widths, max " << r.max << "; vs rest length rms "
                 << r.rms_rest << " max " << r.max_rest << "; centreline length " << r.length
                 << " of " << r.rest_length << "; alpha left [" << r.alpha_left.minCoeff() << ", "
                 << r.alpha_left.maxCoeff() << "] right [" << r.alpha_right.minCoeff() << ", "
                 << r.alpha_right.maxCoeff() << "]; static solves " << r.static_solves
                 << ", Newton steps " << r.newton_iterations << "; rms history" << h.str());
    for (const Eigen::VectorXd* a : {&r.alpha_left, &r.alpha_right}) {
      CHECK(a->maxCoeff() <= o.alpha_max);
      CHECK(a->minCoeff() >= o.alpha_min);
    }
    if (dynamic) {
      const RelaxResult d = relax_dynamic(p, r.alpha_left, r.alpha_right, r.x);
      MESSAGE(name << " implicit Euler relaxed to rest: settled " << d.settled << " after "
                   << d.time << " s, centreline vs static pose rms " << d.rms << " widths, max "
                   << d.max);
      CHECK(d.settled);
      CHECK(d.rms < 0.01);
    }
    out.push_back(r);
  }
  return out;
}

} // namespace

TEST_CASE("measure: the lesson-02 snake spells S, C and A within 0.05 widths" *
          doctest::test_suite("measure")) {
  // Body of lesson 02, splines of SnakePoseBody (3000 N at 40% of the half-width).
  PoseOptions o; // tolerance 0.05 widths RMS, alpha in [0.3, 1]
  for (const PoseResult& r : spell(SnakePoseBody{}, o, true)) {
    CHECK(r.converged);
    CHECK(r.rms <= o.tolerance);
    CHECK(r.iterations <= o.max_iterations);
  }
  // Allowing the convex side to extend (alpha up to 1.3) keeps the centreline's length.
  o.alpha_max = 1.3;
  for (const PoseResult& r : spell(SnakePoseBody{}, o, false)) {
    CHECK(r.converged);
    CHECK(std::abs(r.length / r.rest_length - 1) < 0.03);
  }
}

TEST_CASE("measure: with lesson 02's splines (400 N at 60%) a missed letter is a saturated one" *
          doctest::test_suite("measure")) {
  SnakePoseBody body;
  body.kappa = 400;
  body.offset = 0.6;
  for (const PoseResult& r : spell(body, PoseOptions{}, false)) {
    CHECK(r.rms < r.rms_history.front()); // it still improves on the first guess
    if (!r.converged) CHECK(r.saturated);
  }
}
