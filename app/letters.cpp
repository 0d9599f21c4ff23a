#include "app/letters.hpp"

#include "app/glyphs.hpp"
#include "app/scene_io.hpp"
#include "core/spatial_grid.hpp"
#include "src2d/crawl.hpp"
#include "src2d/pose.hpp"

#include <Eigen/Geometry>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <future>
#include <iomanip>
#include <map>
#include <numbers>
#include <optional>
#include <sstream>

namespace actspline::app {

namespace {

using Vec2 = Eigen::Vector2d;

double wrap(double a) { // to (-pi, pi]
  while (a > std::numbers::pi) a -= 2 * std::numbers::pi;
  while (a <= -std::numbers::pi) a += 2 * std::numbers::pi;
  return a;
}

double smoothstep(double w) {
  w = std::clamp(w, 0.0, 1.0);
  return w * w * (3 - 2 * w);
}

// Distance from point p to segment ab.
double segment_distance(const Vec2& p, const Vec2& a, const Vec2& b) {
  const Vec2 ab = b - a;
  const double L2 = ab.squaredNorm();
  const double s = L2 > 0 ? std::clamp((p - a).dot(ab) / L2, 0.0, 1.0) : 0.0;
  return (a + s * ab - p).norm();
}

// Proper intersection of segments ab and cd (touching counts).
bool segments_meet(const Vec2& a, const Vec2& b, const Vec2& c, const Vec2& d) {
  auto cross = [](const Vec2& u, const Vec2& v) { return u[0] * v[1] - u[1] * v[0]; };
  const double d1 = cross(b - a, c - a), d2 = cross(b - a, d - a);
  const double d3 = cross(d - c, a - c), d4 = cross(d - c, b - c);
  if (d1 == 0 && d2 == 0) // collinear: do their extents overlap?
    return std::max(std::min(a[0], b[0]), std::min(c[0], d[0])) <=
               std::min(std::max(a[0], b[0]), std::max(c[0], d[0])) &&
           std::max(std::min(a[1], b[1]), std::min(c[1], d[1])) <=
               std::min(std::max(a[1], b[1]), std::max(c[1], d[1]));
  return d1 * d2 <= 0 && d3 * d4 <= 0;
}

// Even-odd test: does p lie inside the closed outline made of the boundary edges E?
bool inside(const Vec2& p, const Eigen::Matrix2Xd& X, const std::vector<std::array<int, 2>>& E) {
  bool in = false;
  for (const auto& e : E) {
    const Vec2 a = X.col(e[0]), b = X.col(e[1]);
    if ((a[1] > p[1]) != (b[1] > p[1]) &&
        p[0] < a[0] + (p[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1]))
      in = !in;
  }
  return in;
}

struct Snake {
  std::string letter;
  Vec2 start, place;
  double heading0 = 0;       // [rad] at t = 0
  Vec2 line = Vec2::UnitY(); // the snake approaches its place along this direction
  int v0 = 0, v1 = 0;        // vertex range in the merged mesh
  int left = 0, right = 0;
  RowOperator<2> tracker; // centreline points p = tracker x
  std::vector<std::array<int, 2>> boundary;
  // The upright calibration: each solo run's heading and the tilt its letter came out with.
  bool calibrate = false;
  bool solo_curled = true; // false: the last solo run ended before its snake curled
  std::vector<double> solo_headings, solo_tilts; // [rad]
  // Run state.
  int phase = 0;         // 0 crawling, 1 curling
  bool arrived = false;  // within `arrive` of its place (it then crawls on to t_curl_at)
  double t_curl_at = -1; // when the curl starts: the next moment of the wave's curl phase
  double t_curl = -1, crawl_path = 0;
  Vec2 com_start = Vec2::Zero(), com_last = Vec2::Zero(), com_at_curl = Vec2::Zero();
  double min_distance = std::numeric_limits<double>::infinity();
};

struct Pose {
  src2d::PoseResult result;
  double seconds = 0;
  Eigen::Matrix2Xd target; // the glyph's polyline (glyph units)
  // The body heading (tail to head, at rest) from which the static pose shows the glyph
  // upright: the static solve starts along +x, and there the glyph appears turned by
  // tilt_static, so a body that starts curling with heading h shows it turned by tilt_static + h.
  double tilt_static = 0, upright_heading = 0; // [rad]
};

// Turn of the glyph (as drawn in its file) onto a centreline c: the rotation of the rigid
// alignment of the glyph, scaled to c's length, onto c [rad].
double tilt(const Eigen::Matrix2Xd& glyph, const Eigen::Matrix2Xd& c) {
  return src2d::align_arclength(src2d::scale_to_length(glyph, src2d::polyline_length(c)), c)
      .transform.angle();
}

struct State {
  std::vector<Snake> snakes;
  std::map<std::string, Pose> poses;
  src2d::CrawlWave wave;
  double steer_gain = 0, max_steer = 0, arrive = 0, blend = 0, max_crawl = 0, alpha_floor = 0;
  double curl_phase = 0;     // [periods] in [0, 1)
  double pose_tolerance = 0; // [body widths]
  double lookahead = 0.2;
  double width = 0;
  long last_step = -1;
  int distance_every = 10;
};

Vec2 com(const Simulation<2>& sim, const Snake& s) {
  const auto& m = sim.elasticity().masses();
  Vec2 c = Vec2::Zero();
  double M = 0;
  for (int j = s.v0; j < s.v1; ++j) c += m[j] * sim.x().col(j), M += m[j];
  return c / M;
}

Eigen::Matrix2Xd centreline(const Simulation<2>& sim, const Snake& s) {
  Eigen::Matrix2Xd p;
  s.tracker.apply(sim.x(), p);
  return p;
}

// Heading of the body: the chord of its centreline from u = 0.2 to u = 0.8 (the tips swing).
double heading(const Simulation<2>& sim, const Snake& s) {
  const Eigen::Matrix2Xd c = centreline(sim, s);
  const int n = int(c.cols()) - 1;
  const Vec2 d = c.col((4 * n) / 5) - c.col(n / 5);
  return std::atan2(d[1], d[0]);
}

void update_distances(const Simulation<2>& sim, State& st) {
  const auto& x = sim.x();
  // Each outline's bounding box: no two points of the outlines are closer than their boxes, so
  // a pair whose boxes are at least both snakes' smallest distance so far apart cannot lower
  // either and is skipped, and so is a vertex at least that far, or the nearest edge found so
  // far, from the other's box (the minima are the same as the full search's).
  std::vector<Eigen::AlignedBox2d> box(st.snakes.size());
  for (size_t a = 0; a < st.snakes.size(); ++a)
    for (const auto& e : st.snakes[a].boundary) box[a].extend(x.col(e[0]));
  for (size_t a = 0; a < st.snakes.size(); ++a)
    for (size_t b = 0; b < st.snakes.size(); ++b) {
      if (a == b) continue;
      const double cutoff = std::max(st.snakes[a].min_distance, st.snakes[b].min_distance);
      if (std::sqrt(box[a].squaredExteriorDistance(box[b])) >= cutoff) continue;
      // Distance between two outlines: the smallest vertex-to-edge distance either way.
      double d = std::numeric_limits<double>::infinity();
      for (const auto& ea : st.snakes[a].boundary) {
        const Vec2 p = x.col(ea[0]);
        if (std::sqrt(box[b].squaredExteriorDistance(p)) >= std::min(d, cutoff)) continue;
        for (const auto& eb : st.snakes[b].boundary)
          d = std::min(d, segment_distance(p, x.col(eb[0]), x.col(eb[1])));
      }
      st.snakes[a].min_distance = std::min(st.snakes[a].min_distance, d);
      st.snakes[b].min_distance = std::min(st.snakes[b].min_distance, d);
    }
}

void control(Simulation<2>& sim, State& st) {
  if (sim.steps() == 0 && st.last_step != -1) { // a new run of the same scene
    for (auto& s : st.snakes)
      s.phase = 0, s.arrived = false, s.t_curl_at = -1, s.t_curl = -1, s.crawl_path = 0,
      s.min_distance = std::numeric_limits<double>::infinity();
  }
  if (sim.steps() == 0)
    for (auto& s : st.snakes) s.com_start = s.com_last = com(sim, s);
  st.last_step = sim.steps();
  const double t = sim.time();
  for (auto& s : st.snakes) {
    const Vec2 c = com(sim, s);
    if (s.phase == 0) s.crawl_path += (c - s.com_last).norm();
    s.com_last = c;
    const auto& L = sim.splines()[s.left];
    const auto& R = sim.splines()[s.right];
    Eigen::VectorXd aL = src2d::crawl_alpha(st.wave, src2d::Side::Left, t, L.s_mid);
    Eigen::VectorXd aR = src2d::crawl_alpha(st.wave, src2d::Side::Right, t, R.s_mid);
    if (s.phase == 0) {
      // Steering: follow the line through the place along s.line (a carrot `lookahead` ahead of
      // the centre's projection on it, beyond the place too while the snake waits for its curl
      // phase), contracting the side towards which the carrot lies in proportion to the heading
      // error (a turn to the left shortens the left side).
      const double behind = (s.place - c).dot(s.line);
      const Vec2 carrot = s.place - (behind - st.lookahead) * s.line;
      const Vec2 to = carrot - c;
      const double err = wrap(std::atan2(to[1], to[0]) - heading(sim, s));
      const double b = std::clamp(st.steer_gain * err, -st.max_steer, st.max_steer);
      if (b > 0)
        aL.array() -= b;
      else
        aR.array() += b;
      // Arrived: the curl starts at the next moment the wave is at the curl phase, so that every
      // curl (and each solo run of the calibration) starts from the same shape of the wave.
      if (s.t_curl_at < 0 && (behind < st.arrive || t >= st.max_crawl)) {
        s.arrived = behind < st.arrive;
        const double f = st.wave.frequency;
        s.t_curl_at = (!s.arrived || f <= 0)
                          ? t
                          : (std::ceil(f * t - st.curl_phase - 1e-9) + st.curl_phase) / f;
      }
      if (s.t_curl_at >= 0 && t >= s.t_curl_at - 1e-9) {
        s.phase = 1, s.t_curl = t, s.com_at_curl = c;
      }
    }
    if (s.phase == 1) {
      const auto& pose = st.poses.at(s.letter).result;
      const double w = smoothstep((t - s.t_curl) / st.blend);
      aL = (1 - w) * aL + w * pose.alpha_left;
      aR = (1 - w) * aR + w * pose.alpha_right;
    }
    sim.set_alpha(s.left, aL.cwiseMax(st.alpha_floor).cwiseMin(1.0));
    sim.set_alpha(s.right, aR.cwiseMax(st.alpha_floor).cwiseMin(1.0));
  }
  if (sim.steps() % st.distance_every == 0) update_distances(sim, st);
}

constexpr double kDeg = 180 / std::numbers::pi;
// A calibration that did not bring the solo letter within this of upright is reported.
constexpr double kUprightTolerance = 0.2 / kDeg; // [rad]

bool calibration_converged(const Snake& s) {
  return s.solo_curled && !s.solo_tilts.empty() &&
         std::abs(s.solo_tilts.back()) < kUprightTolerance;
}

json calibration_json(const Snake& s) {
  json h = json::array(), t = json::array();
  for (double v : s.solo_headings) h.push_back(v * kDeg);
  for (double v : s.solo_tilts) t.push_back(v * kDeg);
  return {{"calibrated", s.calibrate},
          {"heading_deg", s.heading0 * kDeg},
          {"solo_headings_deg", h},
          {"solo_tilts_deg", t},
          {"converged", s.calibrate ? json(calibration_converged(s)) : json(nullptr)}};
}

json pose_json(const Pose& p) {
  const auto& r = p.result;
  json h = json::array();
  for (double e : r.rms_history) h.push_back(e);
  return {{"converged", r.converged},
          {"iterations", r.iterations},
          {"rms_widths", r.rms},
          {"max_widths", r.max},
          {"rms_rest_widths", r.rms_rest},
          {"max_rest_widths", r.max_rest},
          {"rest_length", r.rest_length},
          {"length", r.length},
          {"alpha_left_min", r.alpha_left.minCoeff()},
          {"alpha_right_min", r.alpha_right.minCoeff()},
          {"static_solves", r.static_solves},
          {"newton_iterations", r.newton_iterations},
          {"rms_history_widths", h},
          {"upright_heading_deg", p.upright_heading * kDeg},
          {"seconds", p.seconds}};
}

std::string report(const Simulation<2>& sim, State& st) {
  update_distances(sim, st);
  json out = json::array(), warnings = json::array();
  for (const auto& s : st.snakes) {
    const Pose& pose = st.poses.at(s.letter);
    // A controller that did not converge, or a snake that never reached its place, is a
    // doubtful answer: say so (console and report.json's warnings).
    if (!pose.result.converged) {
      std::ostringstream w;
      w << std::setprecision(3) << "letters: the pose controller of " << s.letter
        << " stopped after " << pose.result.iterations << " equilibria at " << pose.result.rms
        << " body widths RMS, above its tolerance /letters/pose_tolerance = " << st.pose_tolerance;
      warnings.push_back(w.str());
    }
    if (s.calibrate && !s.solo_curled) {
      std::ostringstream w;
      w << std::setprecision(3) << "letters: the upright calibration of snake " << s.letter
        << " left its heading at " << s.heading0 * kDeg
        << " degrees: alone, it had not curled by the end of the run (reach the place sooner, "
           "or lower /letters/max_crawl)";
      warnings.push_back(w.str());
    } else if (s.calibrate && !calibration_converged(s)) {
      std::ostringstream w;
      w << std::setprecision(3) << "letters: the upright calibration of snake " << s.letter
        << " stopped after " << s.solo_tilts.size() << " solo runs with its letter "
        << s.solo_tilts.back() * kDeg << " degrees from upright (tolerance "
        << kUprightTolerance * kDeg << ")";
      warnings.push_back(w.str());
    }
    if (s.phase == 1 && !s.arrived) {
      std::ostringstream w;
      w << std::setprecision(3) << "letters: snake " << s.letter
        << " did not reach its place within /letters/max_crawl = " << st.max_crawl << " s ("
        << (s.place - s.com_at_curl).norm() << " m short) and curled there";
      warnings.push_back(w.str());
    } else if (s.phase == 0) {
      std::ostringstream w;
      w << std::setprecision(3) << "letters: snake " << s.letter << " was still crawling"
        << (s.arrived ? " (arrived, waiting for /letters/curl_phase)" : "")
        << " when the run ended (t = " << sim.time() << " s, " << (s.place - s.com_last).norm()
        << " m from its place): no letter formed";
      warnings.push_back(w.str());
    }
    // The dynamic pose against the glyph, as the controller measures it: the target scaled to
    // the simulated centreline's length and rigidly aligned onto it.
    const Eigen::Matrix2Xd c = centreline(sim, s);
    const double len = src2d::polyline_length(c);
    const Eigen::Matrix2Xd scaled = src2d::scale_to_length(pose.target, len);
    const auto a = src2d::align_arclength(scaled, c);
    // ... and upright: translated only, so that a turned letter counts.
    const auto up = src2d::align_arclength(scaled, c, 200, false);
    // ... and against the controller's own equilibrium (how far friction and time left it).
    const auto b = src2d::align_arclength(pose.result.centreline, c);
    const double crawl_time = (s.phase == 1 ? s.t_curl : sim.time());
    const Vec2 along = (s.place - s.com_start).normalized();
    const Vec2 end = s.phase == 1 ? s.com_at_curl : s.com_last;
    json j = {{"letter", s.letter},
              {"spline_left", sim.splines()[s.left].name},
              {"spline_right", sim.splines()[s.right].name},
              {"pose_controller", pose_json(pose)},
              {"final_pose",
               {{"rms_widths", a.rms / st.width},
                {"max_widths", a.max / st.width},
                {"upright_rms_widths", up.rms / st.width},
                {"upright_max_widths", up.max / st.width},
                {"rms_vs_equilibrium_widths", b.rms / st.width},
                {"tilt_deg", tilt(pose.target, c) * kDeg},
                {"centreline_length", len}}},
              {"crawl",
               {{"arrived", s.arrived},
                {"curl_time", s.t_curl},
                {"crawl_time", crawl_time},
                {"path_length", s.crawl_path},
                {"mean_speed", crawl_time > 0 ? (end - s.com_start).dot(along) / crawl_time : 0.0},
                {"distance_to_place_at_curl", (s.place - end).norm()}}},
              {"upright_calibration", calibration_json(s)},
              {"min_distance_to_other_snakes", s.min_distance}};
    out.push_back(j);
  }
  json r = json{{"snakes", out},
                {"wave",
                 {{"frequency", st.wave.frequency},
                  {"amplitude", st.wave.amplitude},
                  {"wavelength", st.wave.wavelength},
                  {"wave_speed", st.wave.speed()}}}};
  if (!warnings.empty()) r["warnings"] = warnings;
  return r.dump();
}

// Points the snake at heading h [rad], its start `approach` metres before its place on the line.
void aim(Snake& s, double h, double approach) {
  s.heading0 = h;
  s.line = Vec2(std::cos(h), std::sin(h));
  s.start = s.place - approach * s.line;
}

struct Bodies {
  std::shared_ptr<const Mesh<2>> mesh;
  std::vector<SplineSpec<2>> splines;
  Eigen::Matrix2Xd axis; // rest body axis of each vertex (tail to head)
};

// Every snake's copy of the pose problem's body, moved to its start at its heading, in one mesh;
// fills each snake's vertex range, spline indices, outline and centreline tracker.
Bodies place_bodies(const src2d::PoseProblem& problem, double length, std::vector<Snake>& snakes,
                    const std::string& file, const std::string& ptr) {
  const Mesh<2>& m0 = *problem.mesh;
  const int nv = m0.n_vertices(), ne = m0.n_elements(), ns = int(snakes.size());
  Bodies b;
  Eigen::Matrix2Xd X(2, nv * ns);
  b.axis.resize(2, nv * ns);
  Simplex<2>::Elements T(3, ne * ns);
  const Vec2 mid(0.5 * length, 0.0); // body centre in the body's own frame
  std::vector<Eigen::Matrix2Xd> centrelines;
  for (int k = 0; k < ns; ++k) {
    Snake& s = snakes[k];
    const Eigen::Matrix2d R = Eigen::Rotation2Dd(s.heading0).toRotationMatrix();
    auto place = [&](const Eigen::Matrix2Xd& P) {
      return Eigen::Matrix2Xd((R * (P.colwise() - mid)).colwise() + s.start);
    };
    X.middleCols(k * nv, nv) = place(m0.rest());
    b.axis.middleCols(k * nv, nv) = (R * Vec2::UnitX()).replicate(1, nv);
    T.middleCols(k * ne, ne) = m0.elements().array() + k * nv;
    s.v0 = k * nv, s.v1 = (k + 1) * nv;
    s.boundary.clear();
    for (const auto& e : m0.boundary_facets()) s.boundary.push_back({e[0] + k * nv, e[1] + k * nv});
    for (int side = 0; side < 2; ++side) {
      SplineSpec<2> sp = problem.spec.splines[side == 0 ? problem.left : problem.right];
      sp.name = s.letter + (side == 0 ? " left" : " right");
      sp.points = place(sp.points);
      sp.activation.kind = Activation::Kind::External;
      (side == 0 ? s.left : s.right) = int(b.splines.size());
      b.splines.push_back(std::move(sp));
    }
    centrelines.push_back(place(problem.centreline));
  }
  try {
    b.mesh = std::make_shared<const Mesh<2>>(X, T);
  } catch (const Error& e) {
    throw SceneError(file, ptr, e.what());
  }
  const SpatialGrid<2> grid(*b.mesh);
  BindOptions bary;
  bary.scheme = Transfer::Barycentric;
  bary.snap_outside = true;
  for (int k = 0; k < ns; ++k)
    snakes[k].tracker =
        bind<2>(*b.mesh, grid, centrelines[k], bary, snakes[k].letter + " centreline").B;
  return b;
}

// The upright calibration's solo run: snake s alone (no rigid world, no other snakes) through
// the scene's whole run with its controller, the scene's integrator and ground friction; returns
// the tilt its letter ends with [rad], or nothing when the snake had not curled by the end (its
// tilt then says nothing about the letter). A run that fails is a SceneError naming the snake.
std::optional<double> solo_tilt(const State& st, const Snake& s, const src2d::PoseProblem& problem,
                                double length, const LettersSolo& solo, const std::string& file,
                                const std::string& ptr) {
  State one = st;
  one.snakes = {s};
  one.last_step = -1;
  Bodies b = place_bodies(problem, length, one.snakes, file, ptr);
  SimulationSpec<2> spec = solo.spec;
  spec.splines = std::move(b.splines);
  try {
    Simulation<2> sim(b.mesh, spec);
    if (solo.friction) {
      GroundFriction<2>::Options fo = *solo.friction;
      fo.axis = b.axis;
      sim.add_force_field(
          std::make_shared<GroundFriction<2>>(sim.mesh(), sim.elasticity().masses(), fo));
    }
    for (long k = 0; k < solo.steps; ++k) {
      control(sim, one);
      sim.step();
    }
    if (one.snakes[0].phase != 1) return std::nullopt;
    return tilt(one.poses.at(s.letter).target, centreline(sim, one.snakes[0]));
  } catch (const Error& e) {
    std::ostringstream w;
    w << std::setprecision(4) << "the upright calibration's solo run " << s.solo_tilts.size() + 1
      << " of snake " << s.letter << " (heading " << s.heading0 * kDeg
      << " deg) failed: " << e.what()
      << "; give the snake a heading, or set /letters/calibrate to false";
    throw SceneError(file, ptr, w.str());
  }
}

} // namespace

LettersSetup build_letters(const json& scene, const std::string& file, const Material& material,
                           const LettersSolo& solo) {
  const json& L = scene["letters"];
  const std::string ptr = "/letters";
  auto st = std::make_shared<State>();

  // One snake body, as the pose controller sees it; every snake is a rigid copy of it.
  src2d::SnakePoseBody body;
  body.shape.length = L["length"], body.shape.width = L["width"];
  body.shape.head_length = L["head_length"], body.shape.tail_length = L["tail_length"];
  body.shape.tip_width = L["tip_width"];
  body.n_along = L["n_along"], body.n_across = L["n_across"];
  body.material = material;
  body.kappa = L["kappa"], body.offset = L["offset"];
  body.from = L["from"], body.to = L["to"], body.segments = L["segments"];
  body.bind = bind_options(L["transfer"]);
  if (!(body.from < body.to)) throw SceneError(file, ptr + "/to", "must be > from");
  src2d::PoseProblem problem;
  try {
    problem = src2d::snake_pose_problem(body);
    problem.spec.tangent = L["pose_tangent"] == "warped" ? Tangent::Warped : Tangent::Exact;
  } catch (const Error& e) {
    throw SceneError(file, ptr, e.what());
  }
  st->width = body.shape.width;
  st->wave.frequency = L["frequency"], st->wave.amplitude = L["amplitude"];
  st->wave.wavelength = L["wavelength"];
  st->steer_gain = L["steer_gain"], st->max_steer = L["max_steer"];
  st->arrive = L["arrive"], st->blend = L["blend"], st->max_crawl = L["max_crawl"];
  st->curl_phase = L["curl_phase"];
  const double alpha_min = L["alpha_min"];
  st->alpha_floor = std::min(alpha_min, 1.0 - st->wave.amplitude - st->max_steer);
  st->alpha_floor = std::max(st->alpha_floor, 0.05);

  // Glyphs and poses (one controller, reused for every distinct letter).
  const std::string glyph_file =
      (std::filesystem::path(file).parent_path() / L["glyphs"].get<std::string>()).string();
  const auto glyphs = read_glyphs(glyph_file);
  src2d::PoseOptions po;
  po.tolerance = L["pose_tolerance"], po.max_iterations = L["pose_iterations"];
  st->pose_tolerance = po.tolerance;
  po.alpha_min = alpha_min;
  std::unique_ptr<src2d::PoseController> controller;
  try {
    controller = std::make_unique<src2d::PoseController>(problem);
  } catch (const Error& e) {
    throw SceneError(file, ptr, e.what());
  }
  const json& snakes = L["snakes"];
  for (size_t k = 0; k < snakes.size(); ++k) {
    const std::string letter = snakes[k]["letter"];
    if (st->poses.count(letter)) continue;
    const auto& glyph = [&]() -> const src2d::Glyph& {
      try {
        return find_glyph(glyphs, letter, glyph_file);
      } catch (const SceneError& e) {
        throw SceneError(file, ptr + "/snakes/" + std::to_string(k) + "/letter", e.what());
      }
    }();
    Pose p;
    const auto t0 = std::chrono::steady_clock::now();
    try {
      p.result = controller->solve(glyph, po);
    } catch (const Error& e) {
      throw SceneError(file, ptr + "/snakes/" + std::to_string(k) + "/letter",
                       std::string("pose controller: ") + e.what());
    }
    p.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    p.target = glyph.polyline();
    p.tilt_static = tilt(p.target, p.result.centreline);
    p.upright_heading = wrap(-p.tilt_static);
    st->poses.emplace(letter, std::move(p));
  }

  // The snakes: where each starts and along which line it approaches its place.
  const bool calibrate = L["calibrate"];
  for (size_t k = 0; k < snakes.size(); ++k) {
    const json& sj = snakes[k];
    Snake s;
    s.letter = sj["letter"];
    s.place = Vec2(sj["place"][0].get<double>(), sj["place"][1].get<double>());
    // Heading: the one from which the static pose comes out upright (the pose's tilt undone),
    // then calibrated by solo runs, unless the scene gives a heading or a start.
    const double upright = st->poses.at(s.letter).upright_heading;
    aim(s, sj.contains("heading") ? sj["heading"].get<double>() / kDeg : upright, sj["approach"]);
    if (sj.contains("start")) {
      s.start = Vec2(sj["start"][0].get<double>(), sj["start"][1].get<double>());
      s.line = (s.place - s.start).normalized();
    }
    s.calibrate = calibrate && !sj.contains("heading") && !sj.contains("start");
    st->snakes.push_back(std::move(s));
  }
  // The upright calibration: turn each snake's heading back by the tilt its solo letter ends
  // with, until that is within tolerance (at most three solo runs; the last heading is the one
  // whose tilt was measured). Snakes of the same letter and approach have the same solo run
  // (turned and moved), so each pair is run once. The snakes' calibrations are independent:
  // each runs on its own thread (its own State copy and Simulation).
  const double length = body.shape.length;
  State proto = *st; // the controller's settings and poses, no snakes
  proto.snakes.clear();
  auto calibrate_one = [&proto, &problem, length, &solo, &file](Snake s, double approach,
                                                                std::string at) {
    for (int run = 0; run < 3; ++run) {
      const std::optional<double> tau = solo_tilt(proto, s, problem, length, solo, file, at);
      s.solo_headings.push_back(s.heading0);
      s.solo_curled = tau.has_value();
      if (!tau) break; // it never curled: the heading stays, and the report warns
      s.solo_tilts.push_back(*tau);
      if (std::abs(*tau) < kUprightTolerance) {
        aim(s, wrap(s.heading0 - *tau), approach);
        break;
      }
      if (run < 2) aim(s, wrap(s.heading0 - *tau), approach);
    }
    return s;
  };
  std::map<std::pair<std::string, double>, size_t> first; // (letter, approach) -> snake
  std::vector<std::pair<size_t, std::future<Snake>>> tasks;
  for (size_t k = 0; k < snakes.size(); ++k) {
    const Snake& s = st->snakes[k];
    if (!s.calibrate || first.count({s.letter, snakes[k]["approach"]})) continue;
    first[{s.letter, snakes[k]["approach"]}] = k;
    tasks.emplace_back(k, std::async(std::launch::async, calibrate_one, s,
                                     snakes[k]["approach"].get<double>(),
                                     ptr + "/snakes/" + std::to_string(k)));
  }
  for (auto& [k, task] : tasks) st->snakes[k] = task.get(); // (rethrows a solo run's error)
  for (size_t k = 0; k < snakes.size(); ++k) {
    Snake& s = st->snakes[k];
    if (!s.calibrate) continue;
    const Snake& twin = st->snakes[first.at({s.letter, snakes[k]["approach"]})];
    if (&twin == &s) continue;
    s.solo_headings = twin.solo_headings, s.solo_tilts = twin.solo_tilts;
    s.solo_curled = twin.solo_curled;
    aim(s, twin.heading0, snakes[k]["approach"]);
  }

  // The merged mesh: every snake's copy moved to its start.
  LettersSetup out;
  Bodies b = place_bodies(problem, length, st->snakes, file, ptr + "/snakes");
  const Eigen::Matrix2Xd& X = b.mesh->rest();
  const int ns = int(st->snakes.size());
  // Bodies must not overlap at rest (one would bind the other's splines and friction).
  for (int k = 0; k < ns; ++k)
    for (int a = k + 1; a < ns; ++a) {
      const auto& A = st->snakes[k];
      const auto& B = st->snakes[a];
      bool meet = inside(X.col(B.v0), X, A.boundary) || inside(X.col(A.v0), X, B.boundary);
      for (size_t i = 0; i < A.boundary.size() && !meet; ++i)
        for (const auto& eb : B.boundary)
          if (segments_meet(X.col(A.boundary[i][0]), X.col(A.boundary[i][1]), X.col(eb[0]),
                            X.col(eb[1]))) {
            meet = true;
            break;
          }
      if (meet && B.calibrate)
        throw SceneError(file, ptr + "/snakes/" + std::to_string(a),
                         "snake " + std::to_string(a) + " overlaps snake " + std::to_string(k) +
                             " at rest at the heading of the upright calibration; move its place "
                             "or shorten its approach");
      if (meet)
        throw SceneError(file, ptr + "/snakes/" + std::to_string(a) + "/start",
                         "snake " + std::to_string(a) + " overlaps snake " + std::to_string(k) +
                             " at rest; move its start");
    }
  out.mesh = b.mesh;
  out.splines = std::move(b.splines);
  out.axis = b.axis;
  out.control = [st](Simulation<2>& sim) { control(sim, *st); };
  out.report = [st](const Simulation<2>& sim) { return report(sim, *st); };
  return out;
}

} // namespace actspline::app
